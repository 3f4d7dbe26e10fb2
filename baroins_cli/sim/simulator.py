"""``simulate()``: a flight with known truth as an in-memory FlightSeries plus truth arrays.

Signal path (all vectorised; an hour at 400 Hz takes seconds):

1. Truth trajectory (``trajectory.py``): NED position/velocity/acceleration in closed form,
   attitude from the vehicle model, WGS-84 normal gravity g(lat, h_true) at the home latitude
   (or each sample's true latitude with ``true_lat_gravity``).  Earth rotation
   (Coriolis, Eotvos) and transport rate are not modelled, as in ``core.ins``.
2. IMU: body specific force f_b = C_nb^T (a - g_ned) at each IMU time, plus a constant body
   bias b, plus ``const_acc_error_mps2`` along NED down (rotated into the body with the true
   attitude), plus white noise of density ``acc_noise_density`` (std = density sqrt(rate)).
   So the true down specific-force error is (C_nb b)_z + const_acc_error (+ noise); truth
   column ``acc_bias_down_mps2``.  Gyros: body rates from the Euler rates, plus white noise.
3. Attitude: the true ZYX Euler angles at the attitude rate plus white noise ``att_noise_rad``.
4. Baro: indicated altitude (AMSL) = true altitude + second-order Gauss-Markov error (exact
   discretisation, ``sensors.gauss_markov2_fast``) + white noise.  Pressure by ISA with the
   ground pressure (that of the standard atmosphere at the home altitude):
   p = p_g (1 - L h_rel / T0)^(1/0.190263), h_rel = indicated altitude - home altitude, so
   ``io.common.pressure_to_alt_m(p, p_g)`` returns h_rel exactly.
5. Reference (GPS-like): true altitude + white noise + random walk, at its own rate; GPS
   velocity = true velocity + white noise ``gps_vel_noise_mps``.
6. Truth stream (SIM-like): true altitude and vertical speed at the truth rate.

Clock: log time in seconds since boot; the profile starts at ``t0_s`` (default 1 s).  Sample
times are whole microseconds, so they survive every format exactly.

Realism options (``SimParams``, all off by default, so the flights above are unchanged byte
for byte): profiles ``plane`` (catapult or air start, sustained coordinated turns,
climbs/descents) and ``quadplane``; a touchdown impact (``touchdown_g``); motor vibration,
a fast internal IMU logged as instantaneous samples or interval means, and clipping
(``imu.py``); a Gauss-Markov attitude error and delay; a baro scale error
(indicated - home = baro_scale (true - home) + errors); GPS horizontal noise.  Named
combinations: ``presets.py``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import pandas as pd

from ..core.gauss_markov import GaussMarkov2
from ..errors import UsageError
from ..series import FlightSeries, Stream
from . import trajectory as tj
from .parameters import PARAMETERS, parameter_fields
from .sensors import (gauss_markov2_fast, isa_pressure_pa, isa_standard_pressure_pa,
                      isa_temperature_c, random_walk)

SIM_VERSION = "V0.1"
PROFILES = PARAMETERS["profile"].choices
PATTERNS = PARAMETERS["pattern"].choices
#: the profiles' own rest before the take-off and after the landing, s
REST_DEFAULTS_S = {"copter": (25.0, 5.0), "plane": (20.0, 10.0), "quadplane": (20.0, 8.0)}
#: the plane's speeds on the legs pattern, m/s (cruise 22)
PLANE_LEG_SPEEDS_MPS = (16.0, 22.0, 28.0, 19.0, 25.0)
#: accepted spellings of a profile
PROFILE_ALIASES = {"aircraft": "plane", "fixedwing": "plane", "fixed-wing": "plane"}
IMU_MODES = PARAMETERS["imu_mode"].choices


def _group(cls):
    """A SimParams field holding one group of parameters (default: the group's defaults); the
    group's prefix + a field's name is that parameter's flat keyword."""
    return field(default_factory=cls, metadata={"prefix": cls.PREFIX})


def _check_range(value: float, lo: float, hi: float, option: str, unit: str) -> None:
    if not (np.isfinite(value) and lo <= value <= hi):
        raise UsageError(f"{option} {value:g} is out of range; give {lo:g} to {hi:g}{unit}")


class _Group:
    """A group of SimParams whose fields are the group's entries of ``parameters.toml``
    (``parameter_fields``): ``check(prefix)`` raises UsageError for a value out of its range,
    naming the flat keyword (``prefix`` + the field's name) or the simulate option: first the
    table's non-negative values, then its plain ranges, then the group's other rules."""

    #: field name -> its Parameter (set by ``parameter_fields``)
    PARAMETERS: ClassVar[dict] = {}

    def check(self, prefix: str) -> None:
        for name, p in self.PARAMETERS.items():
            v = getattr(self, name)
            if p.non_negative and not (np.isfinite(v) and v >= 0):
                raise UsageError(f"{prefix}{name} = {v:g} must be a finite number >= 0")
        for name, p in self.PARAMETERS.items():
            if p.range is not None:
                _check_range(getattr(self, name), *p.range, p.flag, f" {p.unit}" if p.unit else "")
        self.check_rules(prefix)

    def check_rules(self, prefix: str) -> None:
        """The group's other rules (none)."""


def _check_positive(v: float, message: str) -> None:
    if not (v > 0 and np.isfinite(v)):
        raise UsageError(message)


@parameter_fields("site")
class Site(_Group):
    """Where the flight starts: home latitude/longitude (WGS-84) and altitude AMSL."""

    def check_rules(self, prefix: str) -> None:
        if not (-90.0 < self.lat_deg < 90.0):
            raise UsageError(f"--lat {self.lat_deg:g} must be between -90 and 90 degrees")


@parameter_fields("log")
class LogSampling(_Group):
    """How each stream is logged: its rate, Hz, how the IMU's samples are made, and the
    delays of the time stamps, s.

    ``imu_mode``: "direct" (samples at the log rate, noise at the log rate), "instant" (a
    sensor at ``imu_internal_rate_hz``, every m-th sample logged: aliasing), "average" (the
    mean over each logging interval of the internal samples: delta-velocity / dt).
    ``att_delay_s``: the logged attitude is the truth that long ago; ``gps_delay_s``: a fix
    stamped t is the position at t - gps_delay_s (receivers: 0.1-0.3 s).  ``ctrl_rate_hz``: the
    thrust, airspeed and wind records (CTUN, ARSP, XKF2; VFR_HUD, WIND; ULog topics), when the
    flight logs them (``SimParams.logs_physics``).
    """

    RATES: ClassVar[tuple] = ("imu_rate_hz", "att_rate_hz", "baro_rate_hz", "gps_rate_hz",
                              "truth_rate_hz", "ctrl_rate_hz")

    def check_rules(self, prefix: str) -> None:
        for name in self.RATES:
            v = getattr(self, name)
            if not (np.isfinite(v) and 0.1 <= v <= 2000.0):
                raise UsageError(f"{prefix}{name} = {v:g} is out of range; give a rate between "
                                 f"0.1 and 2000 Hz")
        if self.imu_mode not in IMU_MODES:
            raise UsageError(f"--imu-mode {self.imu_mode!r} is unknown; use one of "
                             f"{', '.join(IMU_MODES)}")
        if self.imu_mode != "direct" and not (
                np.isfinite(self.imu_internal_rate_hz)
                and self.imu_rate_hz <= self.imu_internal_rate_hz <= 20000.0):
            raise UsageError(f"{prefix}imu_internal_rate_hz = {self.imu_internal_rate_hz:g} must "
                             f"be between the IMU log rate ({self.imu_rate_hz:g} Hz) and 20000 Hz")


@parameter_fields("imu")
class ImuErrors(_Group):
    """The accelerometer's and gyro's errors.

    ``acc_bias_mps2`` constant, body FRD; ``acc_noise_density`` m/s^2/sqrt(Hz) per axis (PSD
    A = density^2, m^2/s^3); ``const_acc_error_mps2`` along NED down; ``acc_range_g`` the
    range it clips at (0: no clipping), e.g. 16 for +-16 g.
    """

    def check_rules(self, prefix: str) -> None:
        if len(self.acc_bias_mps2) != 3:
            raise UsageError("--acc-bias needs three values X,Y,Z in m/s^2, e.g. 0.02,-0.01,0.05")
        if self.acc_range_g and self.acc_range_g < 2.0:
            raise UsageError(f"--acc-range {self.acc_range_g:g} g is below 2 g; give the "
                             f"sensor's range, e.g. 16 (0 = no clipping)")


@parameter_fields("vib", prefix="vib_")
class Vibration(_Group):
    """Motor vibration (body frame): RMS on z at throttle 1 (0: none), the x/y ratio, the
    first harmonic's frequency at throttle 1 and its throttle exponent, the harmonics'
    relative amplitudes."""

    def check_rules(self, prefix: str) -> None:
        h = self.harmonics
        if not (len(h) >= 1 and all(np.isfinite(x) and x >= 0 for x in h) and sum(h) > 0):
            raise UsageError("--vib-harmonics needs relative amplitudes >= 0, e.g. 1,0.5")


@parameter_fields("att", prefix="att_")
class AttitudeErrors(_Group):
    """The logged attitude's errors: white noise and a first-order Gauss-Markov error (std
    rad per axis, time constant s)."""

    def check_rules(self, prefix: str) -> None:
        _check_positive(self.gm_tau_s, f"{prefix}gm_tau_s = {self.gm_tau_s:g} must be > 0 s")


@parameter_fields("baro", prefix="baro_")
class BaroErrors(_Group):
    """The baro's errors: a second-order Gauss-Markov error (std ``sigma_m``, so sigma2 =
    sigma_m^2; beta, omega), white noise (std) and a scale error (indicated - home = scale
    (true - home) + errors)."""

    def check_rules(self, prefix: str) -> None:
        _check_positive(self.beta_per_s, f"--baro-beta {self.beta_per_s:g} must be > 0 (1/s)")
        if not (self.omega_rad_per_s >= 0 and np.isfinite(self.omega_rad_per_s)):
            raise UsageError(f"--baro-omega {self.omega_rad_per_s:g} must be >= 0 (rad/s)")
        if not (np.isfinite(self.scale) and 0.5 <= self.scale <= 1.5):
            raise UsageError(f"--baro-scale {self.scale:g} must be between 0.5 and 1.5 "
                             f"(1 = a standard atmosphere)")


@parameter_fields("gps", prefix="gps_")
class GpsErrors(_Group):
    """The reference's (GPS-like) errors: white noise and random-walk intensity of the
    altitude, velocity and horizontal (north, east) white noise."""


@parameter_fields("physics")
class BaroPhysics(_Group):
    """The baro's own physics (``physics.py``; docs/design.md ``[baro_error]``, the config's own
    names and signs): propwash ``thrust_pa`` (Pa at full normalised thrust), the static-port
    error per body direction ``wcf_fwd`` .. ``wcf_dn`` (static-pressure error / dynamic
    pressure), the ground effect (an altitude offset ``ground_offset_m`` at the ground that
    decays as exp(-hag / ``ground_height_m``)), the temperature drift (an altitude offset of
    ``temp_coef_m_per_c`` per degree of the baro's own temperature since the first sample) and
    that temperature's warming since power-on (``temp_rise_c`` over ``temp_tau_s``).  All 0:
    none."""

    #: the error terms (the warming alone changes only the logged temperature)
    COEFFICIENTS: ClassVar[tuple] = ("thrust_pa", "wcf_fwd", "wcf_bck", "wcf_rgt", "wcf_lft",
                                     "wcf_up", "wcf_dn", "ground_offset_m", "temp_coef_m_per_c")

    @property
    def active(self) -> bool:
        """Any error term or the warming is set."""
        return any(getattr(self, k) for k in self.COEFFICIENTS) or self.temp_rise_c != 0


@parameter_fields("air")
class Air(_Group):
    """The air and what the vehicle does in it: a mean wind of ``wind_mps`` blowing from
    ``wind_from_deg`` (clockwise from north) with gusts of std ``wind_gust_mps`` per horizontal
    axis and time scale ``wind_gust_tau_s`` (``physics.WindField``); the copter's quadratic
    drag per unit mass ``drag_per_m`` (1/m: its rotors tilt against the air-relative velocity;
    0: none); ``thrust_hover`` the normalised thrust at hover (copter) or cruise (plane) that
    the logged thrust_norm is scaled to."""

    @property
    def active(self) -> bool:
        """Wind, gusts or drag are set."""
        return bool(self.wind_mps or self.wind_gust_mps or self.drag_per_m)


@parameter_fields("events")
class Events(_Group):
    """What happens at the ends of a flight: the landing impact (peak deceleration g, 0: a
    soft landing; duration s); the plane profile's catapult (peak forward acceleration, g),
    or a start mid-flight instead; the time at rest (disarmed, landed, the IMU still) before
    the take-off and after the landing, ``rest_before_s`` and ``rest_after_s`` (None: the
    profile's own, copter 25 / 5, plane 20 / 10, quadplane 20 / 8)."""

    def check_rules(self, prefix: str) -> None:
        for name, lo in (("rest_before_s", 5.0), ("rest_after_s", 3.0)):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and lo <= v <= 3600.0):
                raise UsageError(f"--{name[:-2].replace('_', '-')} {v:g} s must be between "
                                 f"{lo:g} and 3600 s")
        if not (0.005 <= self.touchdown_s <= 1.0):
            raise UsageError(f"{prefix}touchdown_s = {self.touchdown_s:g} s must be between "
                             f"0.005 and 1 s")
        if not (0.5 <= self.catapult_g <= 50.0):
            raise UsageError(f"{prefix}catapult_g = {self.catapult_g:g} must be between 0.5 "
                             f"and 50 g")


@parameter_fields("")
class SimParams:
    """Everything that defines a simulated flight (units in names), by what it describes.

    The flat keywords of :func:`simulate` (``baro_sigma_m``, ``imu_rate_hz``...) are each
    group's prefix plus its field's name (``baro.sigma_m``; :data:`FLAT_KEYWORDS`);
    :meth:`from_flat` builds a SimParams from them, and they read as attributes too
    (``p.baro_sigma_m`` is ``p.baro.sigma_m``).  Every realism option (the vibration, clipping,
    touchdown, attitude error and delay, baro scale, GPS horizontal noise and latency) is off
    by default, so the flights without them are unchanged byte for byte.

    Its own fields (``profile``, ``duration_s``, ``seed``, ``t0_s``, ``true_lat_gravity``,
    ``pattern``, ``log_physics``) and every group's come from ``parameters.toml``, with their
    defaults, ranges and help.  ``pattern``: "default" (the profile's flight) or "legs"
    (copter and plane: hover and cruise legs at several speeds,
    ``trajectory.copter_legs_profile`` / ``plane_profile(speeds_mps=...)``).
    """

    site: Site = _group(Site)
    log: LogSampling = _group(LogSampling)
    imu: ImuErrors = _group(ImuErrors)
    vib: Vibration = _group(Vibration)
    att: AttitudeErrors = _group(AttitudeErrors)
    baro: BaroErrors = _group(BaroErrors)
    gps: GpsErrors = _group(GpsErrors)
    events: Events = _group(Events)
    physics: BaroPhysics = _group(BaroPhysics)
    air: Air = _group(Air)

    @classmethod
    def from_flat(cls, **kw) -> "SimParams":
        """The SimParams of flat keywords (``baro_sigma_m=10.0``); the others at defaults."""
        top, groups = {}, {}
        for k, v in kw.items():
            if k not in FLAT_KEYWORDS:
                raise TypeError(f"SimParams has no parameter {k!r}")
            group, name = FLAT_KEYWORDS[k]
            (groups.setdefault(group, {}) if group else top)[name] = v
        return cls(**top, **{g: _GROUPS[g][0](**f) for g, f in groups.items()})

    def flat(self) -> dict:
        """Every parameter by its flat keyword (what :meth:`from_flat` takes back)."""
        return {k: getattr(self, k) for k in FLAT_KEYWORDS}

    @property
    def logs_physics(self) -> bool:
        """The flight logs thrust, airspeed, wind and the armed/landed state (and its truth
        the baro physics terms): asked for (``log_physics``), or any baro-physics term, wind,
        drag, the legs pattern or a rest time is set.  False for every flight without them,
        which are then written byte for byte as before."""
        return (self.log_physics or self.physics.active or self.air.active
                or self.pattern != "default" or self.events.rest_before_s is not None
                or self.events.rest_after_s is not None)

    def __getattr__(self, name):
        # only reached when normal lookup fails: the flat keywords of the groups' fields
        group, field_name = FLAT_KEYWORDS.get(name, ("", name))
        if not group:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(getattr(self, group), field_name)

    def check(self) -> None:
        """Raise UsageError, saying what to give, for a parameter out of its range."""
        mind = {"copter": tj.COPTER_MIN_DURATION_S, "paper": tj.PAPER_MIN_DURATION_S,
                "plane": tj.PLANE_MIN_DURATION_S,
                "quadplane": tj.QUADPLANE_MIN_DURATION_S}.get(self.profile,
                                                              tj.PAPER_MIN_DURATION_S)
        if self.pattern not in PATTERNS:
            raise UsageError(f"--pattern {self.pattern!r} is unknown; use one of "
                             f"{', '.join(PATTERNS)}")
        if self.pattern == "legs":
            if self.profile not in ("copter", "plane"):
                raise UsageError(f"--pattern legs is for the copter and plane profiles, not "
                                 f"{self.profile!r}")
            if self.profile == "copter":
                mind = tj.COPTER_LEGS_MIN_DURATION_S
        rest_default = REST_DEFAULTS_S.get(self.profile)
        for given, default in zip((self.events.rest_before_s, self.events.rest_after_s),
                                  rest_default or (None, None)):
            if given is not None:
                if rest_default is None:
                    raise UsageError(f"--rest-before/--rest-after are for the copter, plane and "
                                     f"quadplane profiles, not {self.profile!r}")
                mind += max(given - default, 0.0)
        if not (self.duration_s >= mind):
            raise UsageError(f"--duration {self.duration_s:g} s is too short for the "
                             f"{self.profile} profile; give at least {mind:g} s")
        for name, (_, prefix) in _GROUPS.items():
            getattr(self, name).check(prefix)
        if self.events.air_start and self.profile != "plane":
            raise UsageError(f"--air-start is for the plane profile, not {self.profile!r}")
        if self.events.touchdown_g and self.profile == "paper":
            raise UsageError("--touchdown-g is for the copter, plane and quadplane profiles")


#: SimParams' groups: attribute -> (class, prefix of its flat keywords)
_GROUPS = {f.name: (f.default_factory, f.metadata["prefix"])
           for f in dataclasses.fields(SimParams) if "prefix" in f.metadata}
#: flat keyword -> (group attribute, or "" for SimParams' own fields; field name)
FLAT_KEYWORDS = {f.name: ("", f.name) for f in dataclasses.fields(SimParams)
                 if f.name not in _GROUPS}
for _group_name, (_cls, _prefix) in _GROUPS.items():
    FLAT_KEYWORDS.update({_prefix + f.name: (_group_name, f.name) for f in dataclasses.fields(_cls)})


#: each profile's own values where they are not the defaults (the copter's: a small UAV's MEMS
#: IMU, matching configs/uav.toml: sigma2 = 4, white 0.5 m, A = 2.5e-3), flat keywords: the
#: ``profiles`` of parameters.toml
PROFILE_DEFAULTS = {name: {k: p.profiles[name] for k, p in PARAMETERS.items() if name in p.profiles}
                    for name in PROFILES}


def default_params(profile: str = "copter", **overrides) -> SimParams:
    """SimParams of a profile with ``overrides``, flat keywords (None values are ignored)."""
    profile = PROFILE_ALIASES.get(profile, profile)
    if profile not in PROFILES:
        raise UsageError(f"unknown profile {profile!r}; use one of {', '.join(PROFILES)}")
    kw = dict(PROFILE_DEFAULTS[profile])
    kw.update({k: v for k, v in overrides.items() if v is not None})
    kw["profile"] = profile
    bad = sorted(set(kw) - set(FLAT_KEYWORDS))
    if bad:
        import difflib
        hint = difflib.get_close_matches(bad[0], FLAT_KEYWORDS, n=1)
        raise UsageError(f"unknown simulator parameter {bad[0]!r}"
                         + (f"; did you mean {hint[0]!r}?" if hint else ""))
    if "acc_bias_mps2" in kw:
        kw["acc_bias_mps2"] = tuple(float(x) for x in kw["acc_bias_mps2"])
    if "vib_harmonics" in kw:
        kw["vib_harmonics"] = tuple(float(x) for x in kw["vib_harmonics"])
    p = SimParams.from_flat(**kw)
    p.check()
    return p


@dataclass(frozen=True)
class ImuEffects:
    """What vibration and the sensor's range did to the logged IMU samples (IMU clock):
    ``vib_body_mps2`` (n, 3) the logged vibration (window means in ``average`` mode; before
    clipping; zeros without vibration); ``clipped`` (n, 3) bool, the logged sample's window
    held a saturated sample on that axis (None: no range); ``throttle`` (n,) the throttle
    the vibration follows (None: no vibration)."""

    vib_body_mps2: np.ndarray
    clipped: np.ndarray | None
    throttle: np.ndarray | None


@dataclass(frozen=True)
class AttitudeError:
    """The logged attitude minus the true attitude (roll, pitch, yaw; noise + Gauss-Markov +
    delay), rad, (n_att, 3), at the attitude log times ``t_s``."""

    t_s: np.ndarray
    error_rad: np.ndarray


@dataclass(frozen=True)
class SimTruth:
    """Truth arrays of a simulated flight (log clock, seconds; altitudes AMSL, up).

    IMU clock: ``t_imu_s``, ``alt_imu_m``, ``vz_imu_mps``, ``f_down_true_mps2`` (error-free
    specific force along NED down), ``acc_error_down_mps2`` (the constant part of the down
    specific-force error: (C_nb b)_z + const error; noise excluded), ``acc_noise_body_mps2``
    (n, 3) the white noise added, ``roll_rad``/``pitch_rad``/``yaw_rad`` (true attitude),
    ``f_body_true_mps2`` (n, 3).
    Baro clock: ``t_baro_s``, ``alt_baro_true_m``, ``vz_baro_mps``, ``baro_error_m`` (total:
    indicated - true), ``baro_gm_m`` (correlated part), ``baro_white_m`` (white part).
    Reference clock: ``t_ref_s``, ``ref_error_m``.

    With the realism options: ``imu_effects`` (:class:`ImuEffects`: vibration, clipping,
    throttle) when the IMU is not logged directly or vibrates or clips; ``att_error``
    (:class:`AttitudeError`) with an attitude Gauss-Markov error or delay;
    ``baro_scale_error_m`` (baro clock) (baro_scale - 1)(true - home) with a baro scale
    error.  In ``average`` mode ``f_down_true_mps2`` and ``f_body_true_mps2`` are the window
    means (what an error-free averaging IMU logs).

    When the flight logs the baro's physics (``SimParams.logs_physics``): ``baro_physics``
    (``physics.BaroPhysicsErrors``, baro clock: each term's altitude error and its inputs,
    included in ``baro_error_m``), ``air`` (``physics.AirSamples`` at the control-log rate:
    thrust, air-relative velocity, wind) and ``state`` (``physics.VehicleState``: armed,
    landed); None otherwise.
    """

    t_imu_s: np.ndarray
    alt_imu_m: np.ndarray
    vz_imu_mps: np.ndarray
    f_down_true_mps2: np.ndarray
    f_body_true_mps2: np.ndarray
    acc_error_down_mps2: np.ndarray
    acc_noise_body_mps2: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    yaw_rad: np.ndarray
    t_baro_s: np.ndarray
    alt_baro_true_m: np.ndarray
    vz_baro_mps: np.ndarray
    baro_error_m: np.ndarray
    baro_gm_m: np.ndarray
    baro_white_m: np.ndarray
    t_ref_s: np.ndarray
    ref_error_m: np.ndarray
    imu_effects: ImuEffects | None = None
    att_error: AttitudeError | None = None
    baro_scale_error_m: np.ndarray | None = None
    baro_physics: object = None
    air: object = None
    state: object = None


@dataclass(frozen=True)
class SimResult:
    """A simulated flight: the sensor data (``series``), the truth, and what made them."""

    series: FlightSeries
    truth: SimTruth
    params: SimParams
    trajectory: tj.Trajectory = field(repr=False)
    ground_pressure_pa: float = 0.0

    @property
    def firmware(self) -> str:
        return f"baroins-sim {SIM_VERSION} {self.params.profile}"

    def truth_frame(self) -> pd.DataFrame:
        """The truth table written beside a log (``<name>.truth.csv``), on the baro clock."""
        tr = self.truth
        p = self.params
        C = tj.euler_to_dcm(*_interp_att(tr, tr.t_baro_s))
        bias_down = C[:, 2, :] @ np.asarray(p.imu.acc_bias_mps2) + p.imu.const_acc_error_mps2
        df = pd.DataFrame({
            "time_s": tr.t_baro_s,
            "alt_m": tr.alt_baro_true_m,
            "vz_mps": tr.vz_baro_mps + 0.0,
            "baro_error_m": tr.baro_error_m,
            "baro_gm_error_m": tr.baro_gm_m,
            "baro_white_error_m": tr.baro_white_m,
            "acc_bias_down_mps2": bias_down,
            "acc_bias_x_mps2": np.full(len(tr.t_baro_s), p.imu.acc_bias_mps2[0]),
            "acc_bias_y_mps2": np.full(len(tr.t_baro_s), p.imu.acc_bias_mps2[1]),
            "acc_bias_z_mps2": np.full(len(tr.t_baro_s), p.imu.acc_bias_mps2[2]),
            "const_acc_error_down_mps2": np.full(len(tr.t_baro_s), p.imu.const_acc_error_mps2),
        })
        if tr.baro_scale_error_m is not None:
            df["baro_scale_error_m"] = tr.baro_scale_error_m
        if tr.baro_physics is not None:
            df = pd.concat([df, _physics_truth_columns(tr)], axis=1)
        clipped = tr.imu_effects.clipped if tr.imu_effects is not None else None
        if clipped is not None:
            # clipped IMU samples (any axis) in (previous baro time, this baro time]
            c = np.concatenate([[0], np.cumsum(clipped.any(axis=1))])
            k = np.searchsorted(tr.t_imu_s, tr.t_baro_s, side="right")
            df["acc_clipped_n"] = np.diff(np.concatenate([[0], c[k]]))
        return df


def _physics_truth_columns(tr: SimTruth) -> pd.DataFrame:
    """The baro physics terms (m; included in baro_error_m) and their inputs on the baro
    clock: thrust, body air-relative velocity, air density, height above ground, the baro's
    temperature, the wind and the armed/landed state (1/0)."""
    bp = tr.baro_physics
    t = tr.t_baro_s
    wind = np.column_stack([np.interp(t, tr.air.t_s, tr.air.wind_ned_mps[:, j])
                            for j in range(2)])
    armed, landed = tr.state.at(t)
    return pd.DataFrame({
        "baro_thrust_err_m": bp.thrust_m, "baro_wcf_err_m": bp.wcf_m,
        "baro_ground_err_m": bp.ground_m, "baro_temp_err_m": bp.temp_m,
        "thrust_norm": bp.thrust_norm, "air_x_mps": bp.air_body_mps[:, 0],
        "air_y_mps": bp.air_body_mps[:, 1], "air_z_mps": bp.air_body_mps[:, 2],
        "rho_kgpm3": bp.rho_kgpm3, "hag_m": bp.hag_m, "baro_temp_c": bp.temperature_c,
        "wind_n_mps": wind[:, 0], "wind_e_mps": wind[:, 1],
        "armed": armed.astype(np.int64), "landed": landed.astype(np.int64)})


def _interp_att(tr: SimTruth, t_s):
    yaw_u = np.unwrap(tr.yaw_rad)
    return (np.interp(t_s, tr.t_imu_s, tr.roll_rad), np.interp(t_s, tr.t_imu_s, tr.pitch_rad),
            np.interp(t_s, tr.t_imu_s, yaw_u))


def sample_times_s(t0_s: float, duration_s: float, rate_hz: float) -> np.ndarray:
    """Sample times t0 + k/rate over [t0, t0 + duration), rounded to whole microseconds."""
    n = int(np.floor(duration_s * rate_hz + 1e-9))
    t_us = np.round((t0_s + np.arange(n) / rate_hz) * 1e6)
    return t_us / 1e6


@dataclass(frozen=True)
class ImuSamples:
    """The logged IMU samples and their truth (IMU clock ``t_s``).

    ``acc_mps2``/``gyr_radps`` (n, 3) logged; ``true`` the trajectory at ``t_s``
    (``Trajectory.evaluate``); ``f_body_true_mps2`` (n, 3) and ``f_down_true_mps2`` (n,) the
    error-free specific force (window means in ``average`` mode); ``acc_error_down_mps2`` the
    constant part of the down specific-force error; ``noise_body_mps2`` (n, 3) the white noise
    logged; ``effects`` what vibration and clipping did (None when logged directly without
    them).
    """

    t_s: np.ndarray
    true: dict
    acc_mps2: np.ndarray
    gyr_radps: np.ndarray
    f_body_true_mps2: np.ndarray
    f_down_true_mps2: np.ndarray
    acc_error_down_mps2: np.ndarray
    noise_body_mps2: np.ndarray
    effects: ImuEffects | None


@dataclass(frozen=True)
class AttitudeSamples:
    """The logged attitude (ZYX Euler, rad, yaw wrapped to [-pi, pi)) at ``t_s``, and its
    error when it has more than white noise (None otherwise)."""

    t_s: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    yaw_rad: np.ndarray
    error: AttitudeError | None


@dataclass(frozen=True)
class BaroSamples:
    """The logged baro at ``t_s`` (indicated altitude AMSL, ISA pressure and temperature),
    its truth ``true`` (``Trajectory.evaluate``) and errors, m: ``gm_m`` (correlated),
    ``white_m``, ``error_m`` (total, indicated - true), ``scale_error_m`` (None without a
    scale error); ``ground_pressure_pa`` the ISA pressure at the home altitude; ``physics``
    the baro physics terms (``physics.BaroPhysicsErrors``, included in ``error_m``; None when
    the flight does not log them)."""

    t_s: np.ndarray
    true: dict
    alt_m: np.ndarray
    pressure_pa: np.ndarray
    temperature_c: np.ndarray
    gm_m: np.ndarray
    white_m: np.ndarray
    error_m: np.ndarray
    scale_error_m: np.ndarray | None
    ground_pressure_pa: float
    physics: object = None


@dataclass(frozen=True)
class RefSamples:
    """The logged reference (GPS-like) at ``t_s``: altitude AMSL and its error, m, NED
    velocity (n, 3), m/s, and latitude/longitude, deg."""

    t_s: np.ndarray
    alt_m: np.ndarray
    error_m: np.ndarray
    vel_ned_mps: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray


def simulate(profile: str = "copter", duration_s: float | None = None, seed: int = 0,
             params: SimParams | None = None, **errors) -> SimResult:
    """Simulate a flight with known truth.

    Parameters
    ----------
    profile : {"copter", "paper", "plane", "quadplane"} ("aircraft" = "plane")
    duration_s : float, optional
        Flight length, seconds (default: the profile's, 300 s copter, 3600 s paper).
    seed : int
        Seed of every random draw (``np.random.default_rng(seed)``).
    params : SimParams, optional
        A complete parameter set (then ``profile``/``duration_s``/``errors`` are ignored).
    **errors
        Any flat keyword of :class:`SimParams` (:data:`FLAT_KEYWORDS`): rates
        (``imu_rate_hz``...), ``lat_deg``, ``acc_bias_mps2`` (x, y, z), ``acc_noise_density``,
        ``att_noise_rad``,
        ``baro_sigma_m``, ``baro_beta_per_s``, ``baro_omega_rad_per_s``, ``baro_white_m``,
        ``gps_noise_m``, ``gps_rw_m_per_sqrt_s``, ``const_acc_error_mps2``, and the realism
        options ``imu_mode``, ``vib_rms_mps2``, ``acc_range_g``, ``touchdown_g``,
        ``catapult_g``, ``air_start``, ``att_gm_rad``, ``baro_scale``, ``gps_hnoise_m``...

    Returns
    -------
    SimResult

    Examples
    --------
    >>> r = simulate("copter", duration_s=120, seed=1)
    >>> r.series.get("imu").data.columns[:4].tolist()
    ['t_s', 'acc_x_mps2', 'acc_y_mps2', 'acc_z_mps2']
    """
    if params is None:
        params = default_params(profile, duration_s=duration_s, seed=seed, **errors)
    else:
        params.check()
    p = params
    rng = np.random.default_rng(p.seed)
    # independent, reproducible streams per sensor (adding a sensor never changes the others)
    r_acc, r_gyr, r_att, r_gm, r_bw, r_ref, r_rw, r_gv = rng.spawn(8)
    r_vib, r_agm, r_gh = rng.spawn(3)         # the realism options' own streams
    (r_wind,) = rng.spawn(1)                  # the air's
    traj = make_trajectory(p, r_wind)
    if p.true_lat_gravity:
        traj = dataclasses.replace(traj, true_lat_gravity=True)
    imu = _simulate_imu(p, traj, r_acc, r_gyr, r_vib)
    att = _simulate_attitude(p, traj, r_att, r_agm)
    baro = _simulate_baro(p, traj, r_gm, r_bw)
    ref = _simulate_reference(p, traj, r_ref, r_rw, r_gv, r_gh)
    air = state = None
    if p.logs_physics:
        from . import physics
        air = physics.air_samples(p, traj, sample_times_s(p.t0_s, p.duration_s,
                                                          p.log.ctrl_rate_hz),
                                  baro.ground_pressure_pa)
        state = physics.vehicle_state(traj, p.t0_s, p.duration_s)
    fs = _flight_series(p, imu, att, baro, ref, _truth_table(p, traj), air, state)
    ev, eb = imu.true, baro.true
    truth = SimTruth(
        t_imu_s=imu.t_s, alt_imu_m=ev["alt_m"], vz_imu_mps=ev["vz_mps"],
        f_down_true_mps2=imu.f_down_true_mps2, f_body_true_mps2=imu.f_body_true_mps2,
        acc_error_down_mps2=imu.acc_error_down_mps2, acc_noise_body_mps2=imu.noise_body_mps2,
        roll_rad=ev["roll_rad"], pitch_rad=ev["pitch_rad"], yaw_rad=ev["yaw_rad"],
        t_baro_s=baro.t_s, alt_baro_true_m=eb["alt_m"], vz_baro_mps=eb["vz_mps"],
        baro_error_m=baro.error_m, baro_gm_m=baro.gm_m, baro_white_m=baro.white_m,
        t_ref_s=ref.t_s, ref_error_m=ref.error_m, imu_effects=imu.effects,
        att_error=att.error, baro_scale_error_m=baro.scale_error_m,
        baro_physics=baro.physics, air=air, state=state,
    )
    return SimResult(fs, truth, p, traj, baro.ground_pressure_pa)


def _simulate_imu(p: SimParams, traj: tj.Trajectory, r_acc, r_gyr, r_vib) -> ImuSamples:
    """Step 2 of the signal path: the IMU at its log rate.  Logged directly without vibration
    or clipping, here (C^T f + bias + the constant down error + white noise); otherwise by
    ``imu.simulate_imu``."""
    t_imu = sample_times_s(p.t0_s, p.duration_s, p.log.imu_rate_hz)
    ev = traj.evaluate(t_imu)
    C = ev["C_nb"]
    f_ned = ev["f_ned_mps2"]
    bias = np.asarray(p.imu.acc_bias_mps2, dtype=float)
    acc_err_down = C[:, 2, :] @ bias + p.imu.const_acc_error_mps2
    if p.log.imu_mode == "direct" and p.vib.rms_mps2 == 0 and p.imu.acc_range_g == 0:
        f_body = np.einsum("nji,nj->ni", C, f_ned)                     # C^T f
        const_body = C[:, 2, :] * p.imu.const_acc_error_mps2          # C^T [0, 0, dA]
        sd_acc = p.imu.acc_noise_density * np.sqrt(p.log.imu_rate_hz)
        noise = r_acc.standard_normal((len(t_imu), 3)) * sd_acc
        acc = f_body + bias + const_body + noise
        yaw_u = np.unwrap(ev["yaw_rad"])
        gyr = tj.body_rates_radps(t_imu, ev["roll_rad"], ev["pitch_rad"], yaw_u)
        sd_gyr = p.imu.gyro_noise_density * np.sqrt(p.log.imu_rate_hz)
        gyr = gyr + r_gyr.standard_normal(gyr.shape) * sd_gyr
        return ImuSamples(t_imu, ev, acc, gyr, f_body, f_ned[:, 2], acc_err_down, noise, None)
    from .imu import simulate_imu
    out = simulate_imu(p, traj, t_imu, ev, r_acc, r_gyr, r_vib)
    return ImuSamples(t_imu, ev, out["acc"], out["gyr"], out["f_body_true"], out["f_down_true"],
                      acc_err_down, out["noise"],
                      ImuEffects(out["vib"], out["clipped"], out["throttle"]))


def _simulate_attitude(p: SimParams, traj: tj.Trajectory, r_att, r_agm) -> AttitudeSamples:
    """Step 3: the true attitude (``att_delay_s`` ago) plus white noise and the optional
    first-order Gauss-Markov error, at the attitude rate."""
    t_att = sample_times_s(p.t0_s, p.duration_s, p.log.att_rate_hz)
    ea = traj.evaluate(t_att - p.log.att_delay_s if p.log.att_delay_s else t_att)
    att_noise = r_att.standard_normal((len(t_att), 3)) * p.att.noise_rad
    if p.att.gm_rad > 0:
        att_noise = att_noise + _gauss_markov1(len(t_att), 1.0 / p.log.att_rate_hz, p.att.gm_rad,
                                               p.att.gm_tau_s, r_agm)
    roll = ea["roll_rad"] + att_noise[:, 0]
    pitch = ea["pitch_rad"] + att_noise[:, 1]
    yaw = tj.wrap_pi(ea["yaw_rad"] + att_noise[:, 2])
    error = None
    if p.att.gm_rad > 0 or p.log.att_delay_s > 0:
        et_att = traj.evaluate(t_att) if p.log.att_delay_s else ea
        error = AttitudeError(t_att, np.column_stack([
            roll - et_att["roll_rad"], pitch - et_att["pitch_rad"],
            tj.wrap_pi(yaw - et_att["yaw_rad"])]))
    return AttitudeSamples(t_att, roll, pitch, yaw, error)


def _simulate_baro(p: SimParams, traj: tj.Trajectory, r_gm, r_bw) -> BaroSamples:
    """Step 4: the indicated altitude (true + Gauss-Markov + white + scale error, plus the baro
    physics terms of ``physics.py`` when the flight logs them) and its ISA pressure and
    temperature (the baro's own) at the baro rate."""
    t_baro = sample_times_s(p.t0_s, p.duration_s, p.log.baro_rate_hz)
    eb = traj.evaluate(t_baro)
    gm = GaussMarkov2(p.baro.sigma_m ** 2, p.baro.beta_per_s, p.baro.omega_rad_per_s)
    if p.baro.sigma_m > 0:
        baro_gm = gauss_markov2_fast(gm, len(t_baro), 1.0 / p.log.baro_rate_hz, r_gm)[:, 0]
    else:
        baro_gm = np.zeros(len(t_baro))
    baro_wn = r_bw.standard_normal(len(t_baro)) * p.baro.white_m
    baro_err = baro_gm + baro_wn
    scale_err = None
    if p.baro.scale != 1.0:
        scale_err = (p.baro.scale - 1.0) * (eb["alt_m"] - p.site.home_alt_m)
        baro_err = baro_err + scale_err
    baro_alt = eb["alt_m"] + baro_err
    p_ground = float(isa_standard_pressure_pa(p.site.home_alt_m))
    phys = None
    if p.logs_physics:
        from .physics import baro_physics_errors
        phys = baro_physics_errors(p, traj, t_baro, eb, baro_alt, p_ground)
        baro_alt = baro_alt + phys.total_m
        baro_err = baro_err + phys.total_m
        temp_c = phys.temperature_c
    else:
        temp_c = isa_temperature_c(eb["alt_m"] - p.site.home_alt_m, p_ground)
    pressure = isa_pressure_pa(baro_alt - p.site.home_alt_m, p_ground)
    return BaroSamples(t_baro, eb, baro_alt, pressure, temp_c, baro_gm, baro_wn, baro_err,
                       scale_err, p_ground, phys)


def _simulate_reference(p: SimParams, traj: tj.Trajectory, r_ref, r_rw, r_gv,
                        r_gh) -> RefSamples:
    """Step 5: the reference altitude (true ``gps_delay_s`` ago + white noise + random
    walk), velocity (+ white noise) and position (+ the optional horizontal noise)."""
    t_ref = sample_times_s(p.t0_s, p.duration_s, p.log.gps_rate_hz)
    er = traj.evaluate(np.maximum(t_ref - p.log.gps_delay_s, p.t0_s) if p.log.gps_delay_s else t_ref)
    ref_err = (r_ref.standard_normal(len(t_ref)) * p.gps.noise_m
               + random_walk(len(t_ref), 1.0 / p.log.gps_rate_hz, p.gps.rw_m_per_sqrt_s, r_rw))
    ref_alt = er["alt_m"] + ref_err
    ref_vel = er["vel_ned_mps"] + r_gv.standard_normal((len(t_ref), 3)) * p.gps.vel_noise_mps
    lat, lon = er["lat_deg"], er["lon_deg"]
    if p.gps.hnoise_m > 0:
        dn, de = (r_gh.standard_normal((2, len(t_ref))) * p.gps.hnoise_m)
        lat, lon = tj.ned_to_latlon(er["pos_ned_m"][:, 0] + dn, er["pos_ned_m"][:, 1] + de,
                                    p.site.lat_deg, p.site.lon_deg)
    return RefSamples(t_ref, ref_alt, ref_err, ref_vel, lat, lon)


def _truth_table(p: SimParams, traj: tj.Trajectory) -> pd.DataFrame:
    """Step 6: the SIM-like truth (altitude, attitude, NED position, velocity and
    acceleration) at the truth rate."""
    t_tr = sample_times_s(p.t0_s, p.duration_s, p.log.truth_rate_hz)
    et = traj.evaluate(t_tr)
    pos, vel, acc = et["pos_ned_m"], et["vel_ned_mps"], et["acc_ned_mps2"]
    return pd.DataFrame({
        "t_s": t_tr, "alt_m": et["alt_m"], "vz_mps": et["vz_mps"],
        "roll_rad": et["roll_rad"], "pitch_rad": et["pitch_rad"], "yaw_rad": et["yaw_rad"],
        "lat_deg": et["lat_deg"], "lon_deg": et["lon_deg"],
        "pn_m": pos[:, 0], "pe_m": pos[:, 1], "pd_m": pos[:, 2],
        "vn_mps": vel[:, 0], "ve_mps": vel[:, 1], "vd_mps": vel[:, 2],
        "an_mps2": acc[:, 0], "ae_mps2": acc[:, 1], "ad_mps2": acc[:, 2]})


def _flight_series(p: SimParams, imu: ImuSamples, att: AttitudeSamples, baro: BaroSamples,
                   ref: RefSamples, truth: pd.DataFrame, air=None, state=None) -> FlightSeries:
    """The simulated log: its meta (vehicle, firmware, site, ground pressure, profile, seed)
    and the five streams, imu, attitude, baro, ref and truth, each its kind's primary; with
    the baro's physics also thrust (``thrust_norm``), airspeed (``airspeed_mps`` along body x,
    ``air_vy_mps``, ``air_vz_mps``: the true air-relative velocity, body FRD) and state
    (``armed``, ``landed`` from each time on)."""
    fs = FlightSeries(format="sim", meta={
        "vehicle": p.profile if p.profile in ("copter", "quadplane") else "plane",
        "firmware": f"baroins-sim {SIM_VERSION} {p.profile}", "lat_deg": p.site.lat_deg,
        "lon_deg": p.site.lon_deg, "home_alt_m": p.site.home_alt_m,
        "ground_pressure_pa": baro.ground_pressure_pa, "profile": p.profile, "seed": p.seed,
    })
    acc, gyr, vel = imu.acc_mps2, imu.gyr_radps, ref.vel_ned_mps
    fs.add(Stream("imu", 0, "sim:IMU", pd.DataFrame({
        "t_s": imu.t_s, "acc_x_mps2": acc[:, 0], "acc_y_mps2": acc[:, 1], "acc_z_mps2": acc[:, 2],
        "gyr_x_radps": gyr[:, 0], "gyr_y_radps": gyr[:, 1], "gyr_z_radps": gyr[:, 2]})))
    fs.add(Stream("attitude", 0, "sim:ATT", pd.DataFrame({
        "t_s": att.t_s, "roll_rad": att.roll_rad, "pitch_rad": att.pitch_rad,
        "yaw_rad": att.yaw_rad})))
    fs.add(Stream("baro", 0, "sim:BARO", pd.DataFrame({
        "t_s": baro.t_s, "alt_m": baro.alt_m, "pressure_pa": baro.pressure_pa,
        "temperature_c": baro.temperature_c})))
    fs.add(Stream("ref", 0, "sim:GPS", pd.DataFrame({
        "t_s": ref.t_s, "alt_m": ref.alt_m, "vz_mps": -vel[:, 2],
        "fix": np.full(len(ref.t_s), 3, dtype=np.int64),
        "n_sats": np.full(len(ref.t_s), 14, dtype=np.int64),
        "lat_deg": ref.lat_deg, "lon_deg": ref.lon_deg,
        "vn_mps": vel[:, 0], "ve_mps": vel[:, 1]})))
    fs.add(Stream("truth", 0, "sim:SIM", truth))
    fs.primary = {k: 0 for k in ("imu", "attitude", "baro", "ref", "truth")}
    if air is not None:
        va = air.air_body_mps
        fs.add(Stream("thrust", 0, "sim:CTUN", {"t_s": air.t_s, "thrust_norm": air.thrust_norm}))
        fs.add(Stream("airspeed", 0, "sim:ARSP", {
            "t_s": air.t_s, "airspeed_mps": va[:, 0], "air_vy_mps": va[:, 1],
            "air_vz_mps": va[:, 2]}))
        fs.add(Stream("state", 0, "sim:EV", {"t_s": state.t_s, "armed": state.armed,
                                              "landed": state.landed}))
        fs.primary.update({k: 0 for k in ("thrust", "airspeed", "state")})
    return fs


def make_trajectory(p: SimParams, rng=None) -> tj.Trajectory:
    """The truth trajectory of a parameter set (``rng``: the wind gusts' draws; default one
    seeded by ``p.seed``)."""
    traj = _profile_trajectory(p)
    a = p.air
    if a.wind_mps or a.wind_gust_mps:
        from .physics import WindField
        rng = rng if rng is not None else np.random.default_rng([p.seed, 0x57])
        traj = dataclasses.replace(traj, wind=WindField(a.wind_mps, a.wind_from_deg,
                                                        a.wind_gust_mps, a.wind_gust_tau_s, rng))
    if a.drag_per_m and traj.attitude_model == "copter":
        traj = dataclasses.replace(traj, drag_per_m=a.drag_per_m)
    return traj


def _profile_trajectory(p: SimParams) -> tj.Trajectory:
    """The profile's trajectory, without the air."""
    s, ev = p.site, p.events
    where = (p.duration_s, s.lat_deg, s.lon_deg, s.home_alt_m, p.t0_s)
    landing = dict(touchdown_g=ev.touchdown_g, touchdown_s=ev.touchdown_s)
    rest = {}
    if ev.rest_before_s is not None:
        rest["ground_s"] = ev.rest_before_s
    if ev.rest_after_s is not None:
        rest["end_rest_s" if p.profile == "copter" else "rest_s"] = ev.rest_after_s
    if p.profile == "copter":
        if p.pattern == "legs":
            return tj.copter_legs_profile(*where, **landing, **rest)
        return tj.copter_profile(*where, **(landing if ev.touchdown_g else {}), **rest)
    if p.profile == "plane":
        legs = {"speeds_mps": PLANE_LEG_SPEEDS_MPS} if p.pattern == "legs" else {}
        return tj.plane_profile(*where, air_start=ev.air_start, catapult_g=ev.catapult_g,
                                **landing, **rest, **legs)
    if p.profile == "quadplane":
        return tj.quadplane_profile(*where, **landing, **rest)
    return tj.paper_profile(*where)


def _gauss_markov1(n: int, dt_s: float, sigma: float, tau_s: float, rng) -> np.ndarray:
    """(n, 3) stationary first-order Gauss-Markov sequences (exact discretisation)."""
    from scipy.signal import lfilter

    phi = np.exp(-dt_s / tau_s)
    w = rng.standard_normal((n, 3)) * sigma * np.sqrt(1.0 - phi * phi)
    w[0] = rng.standard_normal(3) * sigma
    return lfilter([1.0], [1.0, -phi], w, axis=0)


ned_to_latlon = tj.ned_to_latlon
