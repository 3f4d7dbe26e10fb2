"""The air and the barometer's own physics: wind, thrust, air-relative velocity, the vehicle's
armed/landed state, and the baro errors that follow them (docs/design.md ``[baro_error]``).

Static pressure at the baro (the config's model; signs as ArduPilot's
``BARO1_THST_SCALE`` / ``BARO1_WCF_*``)::

    p_raw = p_clean + thrust_pa * thrust_norm + sum_dir wcf_dir * 0.5 * rho * V_dir^2

- ``p_clean`` the ISA pressure of the baro's altitude without these terms (true altitude +
  Gauss-Markov + white + scale error, ``simulator._simulate_baro``);
- ``thrust_norm`` the normalised collective thrust, 0..1 (``thrust_norm``);
- ``V_dir`` the positive part of the body-frame (FRD) air-relative velocity along a direction:
  fwd = max(Vx, 0), bck = max(-Vx, 0), rgt = max(Vy, 0), lft = max(-Vy, 0), dn = max(Vz, 0),
  up = max(-Vz, 0), with V = C_nb^T (v_ned - wind_ned) at the true attitude;
- ``rho`` the air density at the baro, p_true / (R T_air), with the ISA air temperature at the
  true altitude and R = ISA_EXP g0 / L (the ISA altitude formula's own gas constant, so that
  dh/dp = -1 / (rho g0) exactly at the baro).

A negative coefficient lowers the pressure, so the baro height rises: about
-dp / (rho g0) metres.  The simulator converts exactly: each pressure term's altitude error is
the ISA altitude of the pressure with it minus that without it (thrust first, then the static-port
term), so the terms sum to the total.  Then two altitude offsets::

    ground:       ground_offset_m * exp(-hag_m / ground_height_m)
    temperature:  temp_coef_m_per_c * (T_baro_c - T_baro_c at the first baro sample)

``hag_m`` the true height above the (flat) ground at home; ``T_baro_c`` the baro's own
temperature, the ISA air temperature at its altitude plus its warming since power-on (the log's
start): ``temp_rise_c * (1 - exp(-(t - t0) / temp_tau_s))``.

Every term is 0 by default (and nothing here runs), so flights without them are unchanged byte
for byte.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io.common import ISA_EXP, ISA_LAPSE_K_PER_M, pressure_to_alt_m
from .sensors import isa_pressure_pa, isa_temperature_c

G0_MPS2 = 9.80665
#: the specific gas constant of the ISA formulas (ISA_EXP = R L / g0), J/(kg K)
R_AIR = ISA_EXP * G0_MPS2 / ISA_LAPSE_K_PER_M
#: sea-level standard density (equivalent airspeed = TAS sqrt(rho / RHO0)), kg/m^3
RHO0_KGPM3 = 1.225
#: body directions of the static-port terms: (name, axis, sign)
WCF_DIRECTIONS = (("fwd", 0, 1.0), ("bck", 0, -1.0), ("rgt", 1, 1.0), ("lft", 1, -1.0),
                  ("dn", 2, 1.0), ("up", 2, -1.0))
#: height above ground below which the vehicle is on the ground, m
ON_GROUND_M = 0.01
#: ArduCopter's land detector: landed after this long on the ground, s
LAND_DETECT_S = 1.0
#: the grid the vehicle state is found on, Hz
STATE_RATE_HZ = 50.0


class WindField:
    """The air's NED velocity as a smooth function of profile time: a mean wind blowing from
    ``from_deg`` (meteorological: the direction it comes from, clockwise from north) at
    ``speed_mps``, plus gusts on each horizontal axis as a sum of 8 sinusoids of random phase
    whose frequencies spread log-uniformly over 0.1..3 / (2 pi tau_s) (std ``gust_mps`` per
    axis).  No vertical wind."""

    N_TONES = 8

    def __init__(self, speed_mps: float, from_deg: float, gust_mps: float = 0.0,
                 tau_s: float = 20.0, rng: np.random.Generator | None = None):
        a = np.radians(from_deg)
        self.mean = np.array([-speed_mps * np.cos(a), -speed_mps * np.sin(a), 0.0])
        self.gust_mps = float(gust_mps)
        if self.gust_mps > 0:
            rng = rng if rng is not None else np.random.default_rng(0)
            lo, hi = np.log(0.1 / (2 * np.pi * tau_s)), np.log(3.0 / (2 * np.pi * tau_s))
            self.freq_hz = np.exp(rng.uniform(lo, hi, (2, self.N_TONES)))
            self.phase = rng.uniform(0.0, 2 * np.pi, (2, self.N_TONES))
            self.amp = self.gust_mps * np.sqrt(2.0 / self.N_TONES)

    def __call__(self, t_s) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        w = np.broadcast_to(self.mean, t.shape + (3,)).copy()
        if self.gust_mps > 0:
            for j in range(2):
                ang = (2 * np.pi * t[..., None] * self.freq_hz[j]) + self.phase[j]
                w[..., j] += self.amp * np.cos(ang).sum(axis=-1)
        return w


def thrust_norm(p, traj, t_s, ev) -> np.ndarray:
    """Normalised collective thrust, 0..1, at log times ``t_s`` (``ev`` =
    ``traj.evaluate(t_s)``): ``thrust_hover`` times the throttle of the vibration model
    (``imu.throttle``: thrust / weight for a multirotor, 1 at cruise for a plane, idle on the
    ground with the motors on, 0 with them off), clipped to 0..1."""
    from .imu import throttle

    return np.clip(p.air.thrust_hover * throttle(traj, t_s, ev), 0.0, 1.0)


def air_body_mps(traj, t_s, ev) -> np.ndarray:
    """(n, 3) air-relative velocity in body FRD axes, m/s: C_nb^T (v_ned - wind_ned)."""
    va = ev["vel_ned_mps"] - traj.wind_ned(t_s)
    return np.einsum("nji,nj->ni", ev["C_nb"], va)


def air_density_kgpm3(alt_rel_m, ground_pressure_pa: float) -> np.ndarray:
    """ISA air density at ``alt_rel_m`` above the ground-pressure level, kg/m^3."""
    pr = isa_pressure_pa(alt_rel_m, ground_pressure_pa)
    return pr / (R_AIR * (isa_temperature_c(alt_rel_m, ground_pressure_pa) + 273.15))


def dynamic_pressure_dirs_pa(air_body, rho) -> dict:
    """0.5 rho V_dir^2 for each body direction of :data:`WCF_DIRECTIONS`, Pa."""
    out = {}
    for name, axis, sign in WCF_DIRECTIONS:
        v = np.maximum(sign * air_body[:, axis], 0.0)
        out[name] = 0.5 * rho * v * v
    return out


def baro_temperature_c(p, t_s, alt_rel_m, ground_pressure_pa: float) -> np.ndarray:
    """The baro's own temperature: ISA air temperature at its altitude plus its warming since
    the log's start, temp_rise_c (1 - exp(-(t - t0) / temp_tau_s))."""
    temp = isa_temperature_c(alt_rel_m, ground_pressure_pa)
    ph = p.physics
    if ph.temp_rise_c:
        dt = np.maximum(np.asarray(t_s, dtype=float) - p.t0_s, 0.0)
        temp = temp + ph.temp_rise_c * -np.expm1(-dt / ph.temp_tau_s)
    return temp


@dataclass(frozen=True)
class BaroPhysicsErrors:
    """The baro physics terms at the baro times, each an altitude error, m (indicated - what
    it would read without the term): ``thrust_m``, ``wcf_m``, ``ground_m``, ``temp_m`` and
    ``total_m``; their inputs: ``thrust_norm``, ``air_body_mps`` (n, 3), ``rho_kgpm3``,
    ``dp_thrust_pa``, ``dp_wcf_pa``, ``hag_m`` and ``temperature_c`` (the baro's own)."""

    thrust_m: np.ndarray
    wcf_m: np.ndarray
    ground_m: np.ndarray
    temp_m: np.ndarray
    total_m: np.ndarray
    thrust_norm: np.ndarray
    air_body_mps: np.ndarray
    rho_kgpm3: np.ndarray
    dp_thrust_pa: np.ndarray
    dp_wcf_pa: np.ndarray
    hag_m: np.ndarray
    temperature_c: np.ndarray


def baro_physics_errors(p, traj, t_baro, eb, alt_clean_m, ground_pressure_pa: float
                        ) -> BaroPhysicsErrors:
    """The terms of the module docstring at the baro times ``t_baro`` (``eb`` the trajectory
    there; ``alt_clean_m`` the indicated AMSL altitude without them)."""
    ph, home = p.physics, p.site.home_alt_m
    h_true = eb["alt_m"] - home
    rho = air_density_kgpm3(h_true, ground_pressure_pa)
    thr = thrust_norm(p, traj, t_baro, eb)
    air = air_body_mps(traj, t_baro, eb)
    q = dynamic_pressure_dirs_pa(air, rho)
    dp_thr = ph.thrust_pa * thr
    dp_wcf = sum(getattr(ph, "wcf_" + name) * q[name] for name, _, _ in WCF_DIRECTIONS)
    zeros = np.zeros(len(t_baro))
    e_thr, e_wcf = zeros, zeros
    if ph.thrust_pa or np.any(dp_wcf):
        p_clean = isa_pressure_pa(alt_clean_m - home, ground_pressure_pa)
        a0 = pressure_to_alt_m(p_clean, ground_pressure_pa)
        a1 = pressure_to_alt_m(p_clean + dp_thr, ground_pressure_pa) if ph.thrust_pa else a0
        a2 = pressure_to_alt_m(p_clean + dp_thr + dp_wcf, ground_pressure_pa)
        e_thr, e_wcf = a1 - a0, a2 - a1
    hag = h_true
    e_gnd = (ph.ground_offset_m * np.exp(-np.maximum(hag, 0.0) / ph.ground_height_m)
             if ph.ground_offset_m else zeros)
    temp = baro_temperature_c(p, t_baro, h_true, ground_pressure_pa)
    e_temp = (ph.temp_coef_m_per_c * (temp - temp[0]) if ph.temp_coef_m_per_c and len(temp)
              else zeros)
    return BaroPhysicsErrors(e_thr, e_wcf, e_gnd, e_temp, e_thr + e_wcf + e_gnd + e_temp, thr,
                             air, rho, dp_thr, np.asarray(dp_wcf, dtype=float), hag, temp)


@dataclass(frozen=True)
class AirSamples:
    """What the vehicle logs of the air and its thrust at the control-log times ``t_s``:
    ``thrust_norm``; ``air_body_mps`` (n, 3) the true air-relative velocity, body FRD;
    ``wind_ned_mps`` (n, 3); ``rho_kgpm3``; ``air_temp_c`` (ISA); ``alt_m`` the true AMSL
    altitude; ``vel_ned_mps`` (n, 3) the true ground velocity; ``yaw_rad`` the true heading."""

    t_s: np.ndarray
    thrust_norm: np.ndarray
    air_body_mps: np.ndarray
    wind_ned_mps: np.ndarray
    rho_kgpm3: np.ndarray
    air_temp_c: np.ndarray
    alt_m: np.ndarray
    vel_ned_mps: np.ndarray
    yaw_rad: np.ndarray

    @property
    def eas_factor(self) -> np.ndarray:
        """Equivalent / true airspeed, sqrt(rho / 1.225)."""
        return np.sqrt(self.rho_kgpm3 / RHO0_KGPM3)

    @property
    def pitot_tas_mps(self) -> np.ndarray:
        """What a forward pitot tube measures, as true airspeed: max(Vx, 0)."""
        return np.maximum(self.air_body_mps[:, 0], 0.0)


def air_samples(p, traj, t_s, ground_pressure_pa: float) -> AirSamples:
    """:class:`AirSamples` at log times ``t_s``."""
    ev = traj.evaluate(t_s)
    h = ev["alt_m"] - p.site.home_alt_m
    return AirSamples(t_s, thrust_norm(p, traj, t_s, ev), air_body_mps(traj, t_s, ev),
                      traj.wind_ned(t_s), air_density_kgpm3(h, ground_pressure_pa),
                      isa_temperature_c(h, ground_pressure_pa), ev["alt_m"], ev["vel_ned_mps"],
                      ev["yaw_rad"])


@dataclass(frozen=True)
class VehicleState:
    """The armed/landed state: at ``t_s`` (the first sample time and every change) the state
    ``armed`` / ``landed`` (bool) from that time on.  Armed while the motors run (profile
    ``motors_on_s`` .. ``motors_off_s``); not landed from the first instant the vehicle is
    :data:`ON_GROUND_M` above the ground, landed again :data:`LAND_DETECT_S` after it is back
    on it (ArduCopter's land detector)."""

    t_s: np.ndarray
    armed: np.ndarray
    landed: np.ndarray

    def at(self, t_s):
        """(armed, landed) bool arrays at times ``t_s`` (the state in force then)."""
        i = np.clip(np.searchsorted(self.t_s, np.asarray(t_s, dtype=float), side="right") - 1,
                    0, len(self.t_s) - 1)
        return self.armed[i], self.landed[i]


def vehicle_state(traj, t0_s: float, duration_s: float) -> VehicleState:
    """The :class:`VehicleState` of a flight, found on a :data:`STATE_RATE_HZ` grid of whole
    microseconds."""
    n = int(np.floor(duration_s * STATE_RATE_HZ + 1e-9))
    t = np.round((t0_s + np.arange(n) / STATE_RATE_HZ) * 1e6) / 1e6
    tp = t - traj.t0_s
    armed = (tp >= traj.motors_on_s) & (tp < traj.motors_off_s)
    ground = np.empty(n, dtype=bool)
    step = 50_000
    for a in range(0, n, step):
        ev = traj.evaluate(t[a:a + step])
        ground[a:a + step] = ev["alt_m"] - traj.home_alt_m < ON_GROUND_M
    landed = np.empty(n, dtype=bool)
    need = int(round(LAND_DETECT_S * STATE_RATE_HZ))
    state, run = bool(ground[0]) if n else True, 0
    for i in range(n):                       # a state machine; n is small (50 Hz)
        if not ground[i]:
            state, run = False, 0
        else:
            run += 1
            if not state and run >= need:
                state = True
        landed[i] = state
    change = np.ones(n, dtype=bool)
    change[1:] = (armed[1:] != armed[:-1]) | (landed[1:] != landed[:-1])
    return VehicleState(t[change], armed[change], landed[change])
