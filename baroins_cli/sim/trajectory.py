"""Truth trajectories in NED with continuous acceleration, and the attitude that flies them.

Every position channel (north, east, down) is a chain of quintic Hermite segments between
knots ``(t_k, y_k, v_k)`` with zero acceleration at every knot: position, velocity and
acceleration are continuous everywhere (jerk is piecewise smooth).  Position, velocity and
acceleration are evaluated in closed form, so the kinematic acceleration fed to the IMU model is
exact, not a finite difference.

Attitude (ZYX Euler, body FRD to NED) follows from the motion:

- ``copter``: the thrust-aligned multirotor.  The specific force f = a - g (NED) is carried by
  the rotors along body -z (no drag), so body z is -f/|f| and the yaw is a profile channel;
  roll and pitch are whatever tilt produces the commanded horizontal acceleration.
- ``aircraft``: coordinated flight.  Yaw is the track angle of the velocity, pitch is the
  flight-path angle plus a small angle of attack once airborne, and roll banks so that the
  lateral specific force is zero (``f_body_y = 0``, no sideslip).

Gravity is WGS-84 normal gravity at the true altitude (``core.gravity``) and, by default, at
the home latitude -- the model of the vertical mechanisation, which holds one latitude, so the
truth is exactly consistent with it.  ``true_lat_gravity=True`` uses the true latitude of each
sample instead: the paper flight's north-south travel (~0.7 deg) then changes g by up to
~3e-4 m/s^2, which an INS holding one latitude sees as a slowly varying specific-force error.
Earth rotation and transport rate are neglected, as in the vertical mechanisation of
``core.ins`` (v' = -f_down - g(h)), so the truth is exactly consistent with it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.gravity import gravity_mps2


# --------------------------------------------------------------------------------------------
# quintic knot chains
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class QuinticChain:
    """A scalar trajectory through knots (t_s, y, v) with zero acceleration at each knot.

    Before the first knot and after the last the value is extended at constant velocity.
    """

    t_s: np.ndarray
    y: np.ndarray
    v: np.ndarray

    @classmethod
    def from_knots(cls, knots):
        k = np.asarray(knots, dtype=float)
        if k.ndim != 2 or k.shape[1] not in (2, 3):
            raise ValueError("knots must be rows of (t, y) or (t, y, v)")
        if k.shape[1] == 2:
            k = np.column_stack([k, np.zeros(len(k))])
        if np.any(np.diff(k[:, 0]) <= 0):
            raise ValueError("knot times must be strictly increasing")
        return cls(k[:, 0].copy(), k[:, 1].copy(), k[:, 2].copy())

    def __call__(self, t_s):
        """(y, y', y'') at times t_s (arrays of the shape of t_s)."""
        t = np.asarray(t_s, dtype=float)
        tk, yk, vk = self.t_s, self.y, self.v
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
        t0, t1 = tk[i], tk[i + 1]
        T = t1 - t0
        s = (t - t0) / T
        sc = np.clip(s, 0.0, 1.0)
        y0, y1, v0, v1 = yk[i], yk[i + 1], vk[i], vk[i + 1]
        s2, s3 = sc * sc, sc * sc * sc
        s4, s5 = s3 * sc, s3 * s2
        # quintic Hermite basis with zero end accelerations
        h0 = 1 - 10 * s3 + 15 * s4 - 6 * s5
        h1 = sc - 6 * s3 + 8 * s4 - 3 * s5
        h4 = -4 * s3 + 7 * s4 - 3 * s5
        h5 = 10 * s3 - 15 * s4 + 6 * s5
        dh0 = -30 * s2 + 60 * s3 - 30 * s4
        dh1 = 1 - 18 * s2 + 32 * s3 - 15 * s4
        dh4 = -12 * s2 + 28 * s3 - 15 * s4
        ddh0 = -60 * sc + 180 * s2 - 120 * s3
        ddh1 = -36 * sc + 96 * s2 - 60 * s3
        ddh4 = -24 * sc + 84 * s2 - 60 * s3
        y = y0 * h0 + T * v0 * h1 + T * v1 * h4 + y1 * h5
        # h5 = 1 - h0, so its derivatives are minus those of h0
        yd = ((y0 - y1) * dh0 + T * v0 * dh1 + T * v1 * dh4) / T
        ydd = ((y0 - y1) * ddh0 + T * v0 * ddh1 + T * v1 * ddh4) / (T * T)
        # constant-velocity extension outside the knot span
        before = t < tk[0]
        after = t > tk[-1]
        if np.any(before) or np.any(after):
            y = np.where(before, yk[0] + vk[0] * (t - tk[0]), y)
            y = np.where(after, yk[-1] + vk[-1] * (t - tk[-1]), y)
            yd = np.where(before, vk[0], np.where(after, vk[-1], yd))
            ydd = np.where(before | after, 0.0, ydd)
        return y, yd, ydd


# --------------------------------------------------------------------------------------------
# trajectory + attitude
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Trajectory:
    """A truth flight: NED position chains relative to home, a yaw chain, an attitude model.

    ``home_alt_m`` is the AMSL altitude of the NED origin; altitude = home_alt_m - down.
    ``true_lat_gravity``: gravity at each sample's latitude instead of the home latitude.
    ``t0_s`` is the log-clock time (seconds since boot) of profile time 0.
    """

    north: QuinticChain
    east: QuinticChain
    down: QuinticChain
    yaw: QuinticChain           # used by the copter model; the aircraft model's initial heading
    attitude_model: str         # "copter" | "aircraft"
    duration_s: float
    home_alt_m: float
    lat_deg: float
    lon_deg: float
    t0_s: float = 0.0
    true_lat_gravity: bool = False

    def evaluate(self, t_s) -> dict:
        """Truth at log times ``t_s``.

        Returns a dict of arrays: ``pos_ned_m``, ``vel_ned_mps``, ``acc_ned_mps2`` (n, 3);
        ``alt_m`` (AMSL, up), ``vz_mps`` (up), ``lat_deg``, ``lon_deg``, ``g_mps2``; ``f_ned_mps2`` (n, 3) the specific
        force a - g; ``C_nb`` (n, 3, 3) body-to-NED rotation; ``roll_rad``, ``pitch_rad``,
        ``yaw_rad`` (yaw wrapped to (-pi, pi]).
        """
        t = np.asarray(t_s, dtype=float) - self.t0_s
        pn, vn, an = self.north(t)
        pe, ve, ae = self.east(t)
        pd, vd, ad = self.down(t)
        pos = np.stack([pn, pe, pd], axis=-1)
        vel = np.stack([vn, ve, vd], axis=-1)
        acc = np.stack([an, ae, ad], axis=-1)
        alt = self.home_alt_m - pd
        lat, lon = ned_to_latlon(pn, pe, self.lat_deg, self.lon_deg)
        g = gravity_mps2(lat if self.true_lat_gravity else self.lat_deg, alt)
        f = acc.copy()
        f[:, 2] -= g
        if self.attitude_model == "copter":
            yaw = self.yaw(t)[0]
            C = _thrust_aligned(f, yaw)
        elif self.attitude_model == "aircraft":
            C = _coordinated(f, vel, float(self.yaw(np.array([0.0]))[0][0]))
        else:  # pragma: no cover - profiles are ours
            raise ValueError(self.attitude_model)
        roll, pitch, yaw = dcm_to_euler(C)
        return {
            "pos_ned_m": pos, "vel_ned_mps": vel, "acc_ned_mps2": acc,
            "alt_m": alt, "vz_mps": -vd, "g_mps2": g, "lat_deg": lat, "lon_deg": lon, "f_ned_mps2": f, "C_nb": C,
            "roll_rad": roll, "pitch_rad": pitch, "yaw_rad": yaw,
        }


EARTH_A_M = 6378137.0
EARTH_E2 = 0.00669437999013


def ned_to_latlon(n_m, e_m, lat0_deg: float, lon0_deg: float):
    """Flat-earth NED offsets to geodetic lat/lon (deg) with WGS-84 radii of curvature at the
    origin (metre-level over tens of km; what matters here is that it is consistent)."""
    phi = np.radians(lat0_deg)
    s2 = np.sin(phi) ** 2
    rn = EARTH_A_M / np.sqrt(1 - EARTH_E2 * s2)                   # prime vertical
    rm = EARTH_A_M * (1 - EARTH_E2) / (1 - EARTH_E2 * s2) ** 1.5   # meridian
    lat = lat0_deg + np.degrees(np.asarray(n_m) / rm)
    lon = lon0_deg + np.degrees(np.asarray(e_m) / (rn * np.cos(phi)))
    return lat, lon


def euler_to_dcm(roll, pitch, yaw) -> np.ndarray:
    """Body-to-NED rotation matrices (n, 3, 3) from ZYX Euler angles (rad)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    C = np.empty(np.shape(roll) + (3, 3))
    C[..., 0, 0] = cp * cy
    C[..., 0, 1] = sr * sp * cy - cr * sy
    C[..., 0, 2] = cr * sp * cy + sr * sy
    C[..., 1, 0] = cp * sy
    C[..., 1, 1] = sr * sp * sy + cr * cy
    C[..., 1, 2] = cr * sp * sy - sr * cy
    C[..., 2, 0] = -sp
    C[..., 2, 1] = sr * cp
    C[..., 2, 2] = cr * cp
    return C


def dcm_to_euler(C):
    """ZYX Euler angles (roll, pitch, yaw), rad, from body-to-NED matrices (n, 3, 3)."""
    roll = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    pitch = -np.arcsin(np.clip(C[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(C[..., 1, 0], C[..., 0, 0])
    return roll, pitch, yaw


def euler_to_quat(roll, pitch, yaw) -> np.ndarray:
    """Body-to-NED quaternions (n, 4) [w, x, y, z] (PX4 vehicle_attitude.q convention)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ], axis=-1)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _thrust_aligned(f_ned, yaw):
    """Body axes with z_b = -f/|f| and x_b in the vertical plane of the heading ``yaw``."""
    zb = _unit(-f_ned)
    xc = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    yb = _unit(np.cross(zb, xc))
    xb = np.cross(yb, zb)
    return np.stack([xb, yb, zb], axis=-1)     # columns = body axes in NED


def _smoothstep(x, lo, hi):
    s = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


def _coordinated(f_ned, vel_ned, yaw0_rad):
    """Aircraft attitude: yaw = track, pitch = flight path + AoA, roll for zero sideslip."""
    vh = np.hypot(vel_ned[:, 0], vel_ned[:, 1])
    moving = vh > 0.5
    track = np.where(moving, np.arctan2(vel_ned[:, 1], vel_ned[:, 0]), yaw0_rad)
    yaw = np.unwrap(track)
    gamma = np.arctan2(-vel_ned[:, 2], np.maximum(vh, 1e-9))
    airborne = _smoothstep(vh, 35.0, 55.0)           # rotation between 35 and 55 m/s
    pitch = airborne * (gamma + np.radians(2.5))
    # f' = Ry(pitch)^T Rz(yaw)^T f ; roll = atan2(f'_y, -f'_z)
    cy, sy = np.cos(yaw), np.sin(yaw)
    fx = cy * f_ned[:, 0] + sy * f_ned[:, 1]
    fy = -sy * f_ned[:, 0] + cy * f_ned[:, 1]
    fz = f_ned[:, 2]
    cp, sp = np.cos(pitch), np.sin(pitch)
    fz2 = sp * fx + cp * fz
    roll = np.arctan2(fy, -fz2) * airborne
    return euler_to_dcm(roll, pitch, yaw)


def body_rates_radps(t_s, roll, pitch, yaw_unwrapped):
    """Body angular rates (p, q, r), rad/s, from Euler angles by numerical differentiation."""
    dr = np.gradient(roll, t_s)
    dp = np.gradient(pitch, t_s)
    dy = np.gradient(yaw_unwrapped, t_s)
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    p = dr - dy * sp
    q = dp * cr + dy * cp * sr
    r = -dp * sr + dy * cp * cr
    return np.stack([p, q, r], axis=-1)


# --------------------------------------------------------------------------------------------
# profiles
# --------------------------------------------------------------------------------------------
COPTER_MIN_DURATION_S = 80.0
PAPER_MIN_DURATION_S = 500.0


def copter_profile(duration_s: float, lat_deg: float, lon_deg: float = 8.55,
                   home_alt_m: float = 488.0, t0_s: float = 0.0,
                   ground_s: float = 25.0) -> Trajectory:
    """Small multirotor: on the ground ``ground_s`` s (>= 20, for noise estimation), take-off
    from rest, climbs, hovers, box manoeuvres with roll and pitch and yaw turns, descent,
    landing, a few seconds at rest.

    The manoeuvre block repeats until the landing has to start; the flight fills
    ``duration_s``.
    """
    D = float(duration_s)
    end_rest = 5.0
    land_T = 15.0
    h = [(0.0, 0.0), (ground_s, 0.0)]          # altitude above home (up)
    n = [(0.0, 0.0), (ground_s, 0.0)]
    e = [(0.0, 0.0), (ground_s, 0.0)]
    yaw = [(0.0, 0.0), (ground_s, 0.0)]
    t = ground_s
    # take-off: 0 -> 10 m in 6 s, 2 s hover, -> 25 m in 8 s, 4 s hover
    def leg(T, dh=0.0, dn=0.0, de=0.0, dyaw=0.0, hold=0.0):
        nonlocal t
        t1 = t + T
        h.append((t1, h[-1][1] + dh))
        n.append((t1, n[-1][1] + dn))
        e.append((t1, e[-1][1] + de))
        yaw.append((t1, yaw[-1][1] + dyaw))
        t = t1
        if hold > 0:
            leg(hold)

    if D >= 100.0:
        leg(6.0, dh=10.0, hold=2.0)
        leg(8.0, dh=15.0, hold=4.0)
    else:                                     # short flights: one climb to 15 m
        leg(7.0, dh=15.0, hold=2.0)
    # the manoeuvre block: ~70 s of box legs with simultaneous climbs/descents and yaw turns
    block = [
        dict(T=7.0, dn=25.0, hold=2.0),                       # pitch forward/back
        dict(T=7.0, de=25.0, dh=10.0, hold=2.0),              # roll right, climb
        dict(T=6.0, dyaw=np.pi / 2, hold=1.0),                # yaw turn in hover
        dict(T=7.0, dn=-25.0, dh=-15.0, hold=2.0),            # back, descend
        dict(T=7.0, de=-25.0, dh=5.0, hold=2.0),              # roll left
        dict(T=5.0, dn=12.0, de=12.0, hold=1.0),              # diagonal dash
        dict(T=5.0, dn=-12.0, de=-12.0, dyaw=-np.pi / 2, hold=3.0),
    ]
    i = 0
    while True:
        b = block[i % len(block)]
        need = b["T"] + b.get("hold", 0.0)
        # keep room to fly home (8 s) and land; the first two legs (pitch, then roll) always fly
        if i >= 2 and t + need + 8.0 + land_T + end_rest > D:
            break
        leg(**b)
        i += 1
    # back over home, then land
    remaining = D - end_rest - land_T - t
    home_T = max(min(remaining - 1.0, 8.0), 4.0)
    leg(home_T, dn=-n[-1][1], de=-e[-1][1], dh=0.0, hold=max(remaining - home_T, 0.5))
    land = max(D - end_rest - t, 6.0)
    leg(land, dh=-h[-1][1])
    if t < D:
        leg(D - t + 1.0)
    down = [(tk, -hk) for tk, hk in h]
    return Trajectory(QuinticChain.from_knots(n), QuinticChain.from_knots(e),
                      QuinticChain.from_knots(down), QuinticChain.from_knots(yaw),
                      "copter", D, home_alt_m, lat_deg, lon_deg, t0_s)


def paper_profile(duration_s: float, lat_deg: float, lon_deg: float = 77.6,
                  home_alt_m: float = 300.0, t0_s: float = 0.0, ground_s: float = 30.0,
                  heading0_rad: float = 0.3) -> Trajectory:
    """Aircraft: stationary, take-off roll to 80 m/s, climb to ~3.5 km, an hour-scale cruise
    with altitude steps and turns (coordinated, banked), descent and landing roll-out.

    Horizontal knots every 30 s carry velocity vectors (speed and track), so the path is a
    smooth waypoint chain; altitude knots carry climb rates.
    """
    D = float(duration_s)
    V = 80.0
    knots_t = [0.0, ground_s]
    trk = [heading0_rad, heading0_rad]
    spd = [0.0, 0.0]
    alt = [(0.0, 0.0, 0.0), (ground_s, 0.0, 0.0)]
    # take-off roll: 0 -> 60 m/s in 35 s along the runway; climb out
    t = ground_s + 35.0
    knots_t.append(t); trk.append(heading0_rad); spd.append(60.0)
    alt.append((t, 0.0, 0.0))
    climb_end = t + min(0.25 * D, 500.0)
    descent_T = min(0.2 * D, 480.0)
    rollout_T = 40.0
    cruise_end = D - 15.0 - rollout_T - descent_T
    # climb to ~3.5 km AMSL, limited to a peak climb rate of 8 m/s (min-jerk peak 1.875 dh/T)
    top = min(3500.0 - home_alt_m, 60.0 + 8.0 * (climb_end - t - 20.0) / 1.875)
    alt.append((t + 20.0, 60.0, 5.0))
    alt.append((climb_end, top, 0.0))
    # cruise altitude steps
    tc = climb_end
    steps = [900.0, -600.0, 400.0, -900.0, 700.0]
    j = 0
    while tc + 500.0 < cruise_end:
        tc += 200.0 + 100.0 * (j % 2)
        alt.append((tc, alt[-1][1], 0.0))
        tc += 150.0
        if tc >= cruise_end:
            break
        alt.append((tc, alt[-1][1] + steps[j % len(steps)], 0.0))
        j += 1
    if alt[-1][0] < cruise_end:
        alt.append((cruise_end, alt[-1][1], 0.0))
    td = D - 15.0 - rollout_T      # touchdown time
    alt.append((td - 20.0, 20.0, -1.0))
    alt.append((td, 0.0, 0.0))
    alt.append((D + 1.0, 0.0, 0.0))
    # horizontal: knots every 30 s with turns of up to 30 deg per knot
    turn_pattern = np.radians([0, 20, 30, 30, 20, 0, 0, -25, -30, -25, 0, 0, 15, 15, 0, 0])
    tk = t
    m = 0
    while tk + 30.0 < td - 60.0:
        tk += 30.0
        knots_t.append(tk)
        trk.append(trk[-1] + turn_pattern[m % len(turn_pattern)])
        spd.append(V if tk < td - 300.0 else 70.0)
        m += 1
    knots_t.append(td - 30.0); trk.append(trk[-1]); spd.append(65.0)
    knots_t.append(td); trk.append(trk[-1]); spd.append(60.0)
    knots_t.append(td + rollout_T); trk.append(trk[-1]); spd.append(0.0)
    knots_t.append(D + 1.0); trk.append(trk[-1]); spd.append(0.0)
    kt = np.array(knots_t)
    vn = np.array(spd) * np.cos(trk)
    ve = np.array(spd) * np.sin(trk)
    pn = np.concatenate([[0.0], np.cumsum(np.diff(kt) * 0.5 * (vn[1:] + vn[:-1]))])
    pe = np.concatenate([[0.0], np.cumsum(np.diff(kt) * 0.5 * (ve[1:] + ve[:-1]))])
    north = QuinticChain(kt, pn, vn)
    east = QuinticChain(kt, pe, ve)
    a = np.array(alt)
    down = QuinticChain(a[:, 0], -a[:, 1], -a[:, 2])
    yaw = QuinticChain.from_knots([(0.0, heading0_rad), (D + 1.0, heading0_rad)])
    return Trajectory(north, east, down, yaw, "aircraft", D, home_alt_m, lat_deg, lon_deg, t0_s)
