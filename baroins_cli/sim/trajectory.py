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

from ..core.gravity import G0_MPS2, gravity_mps2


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
    yaw: QuinticChain           # the copter model's yaw; the aircraft model's heading at standstill
    attitude_model: str         # "copter" | "aircraft"
    duration_s: float
    home_alt_m: float
    lat_deg: float
    lon_deg: float
    t0_s: float = 0.0
    true_lat_gravity: bool = False
    # fixed-wing / QuadPlane profiles: horizontal motion from heading and speed (a
    # HeadingSpeedPath replaces ``north``/``east``), airborne speed band (m/s) of the "plane"
    # attitude, angle of attack, and the speed band over which a "quadplane" blends from the
    # thrust-aligned hover attitude to the plane's
    horizontal: object = None
    airborne_mps: tuple = (35.0, 55.0)
    aoa_rad: float = 0.04363323129985824
    hover_blend_mps: tuple = (8.0, 16.0)
    # profile-time events (s): motors on/off, touchdown, catapult; used by the vibration model
    motors_on_s: float = -1.0
    motors_off_s: float = 1e12
    events: tuple = ()
    # the air (all off by default: no wind, no drag): ``wind`` a callable of profile time
    # returning the (n, 3) NED velocity of the air, m/s (a ``WindField``); ``drag_per_m`` the
    # copter's quadratic drag per unit mass, 1/m (the rotors then tilt against the air-relative
    # velocity: thrust = f - d with d = -drag |v_air| v_air); ``cruise_mps`` > 0: a winged
    # profile's throttle follows the drag of its speed, (V / cruise_mps)^2
    wind: object = None
    drag_per_m: float = 0.0
    cruise_mps: float = 0.0

    def wind_ned(self, t_s) -> np.ndarray:
        """The NED air velocity (n, 3), m/s, at log times ``t_s`` (zeros without wind)."""
        t = np.asarray(t_s, dtype=float)
        if self.wind is None:
            return np.zeros(t.shape + (3,))
        return self.wind(t - self.t0_s)

    def evaluate(self, t_s) -> dict:
        """Truth at log times ``t_s``.

        Returns a dict of arrays: ``pos_ned_m``, ``vel_ned_mps``, ``acc_ned_mps2`` (n, 3);
        ``alt_m`` (AMSL, up), ``vz_mps`` (up), ``lat_deg``, ``lon_deg``, ``g_mps2``; ``f_ned_mps2`` (n, 3) the specific
        force a - g; ``C_nb`` (n, 3, 3) body-to-NED rotation; ``roll_rad``, ``pitch_rad``,
        ``yaw_rad`` (yaw wrapped to (-pi, pi]).  With drag, also ``thrust_ned_mps2`` (n, 3): the
        rotors' part of the specific force (f minus the drag's).
        """
        t = np.asarray(t_s, dtype=float) - self.t0_s
        if self.horizontal is not None:
            pn, vn, an, pe, ve, ae, heading = self.horizontal(t)
        else:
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
        extra = {}
        if self.attitude_model == "copter":
            yaw = self.yaw(t)[0]
            if self.drag_per_m > 0:
                va = vel - self.wind(t) if self.wind is not None else vel
                thrust = f + self.drag_per_m * np.linalg.norm(va, axis=1)[:, None] * va
                extra["thrust_ned_mps2"] = thrust
                C = _thrust_aligned(thrust, yaw)
            else:
                C = _thrust_aligned(f, yaw)
        elif self.attitude_model == "aircraft":
            C = _coordinated(f, vel, self.yaw(t)[0])
        elif self.attitude_model == "plane":
            heading = self._crab(t, vel, heading, self.airborne_mps)
            C = euler_to_dcm(*_plane_euler(f, vel, heading, self.airborne_mps, self.aoa_rad))
        elif self.attitude_model == "quadplane":
            # a QuadPlane holds its nose level in hover and transition (the pusher gives the
            # forward force): pitch = flight path + AoA from the blend band, roll coordinated
            heading = self._crab(t, vel, heading, self.hover_blend_mps)
            C = euler_to_dcm(*_plane_euler(f, vel, heading, self.hover_blend_mps, self.aoa_rad,
                                           roll_always=True))
        else:  # pragma: no cover - profiles are ours
            raise ValueError(self.attitude_model)
        roll, pitch, yaw = dcm_to_euler(C)
        return {
            "pos_ned_m": pos, "vel_ned_mps": vel, "acc_ned_mps2": acc,
            "alt_m": alt, "vz_mps": -vd, "g_mps2": g, "lat_deg": lat, "lon_deg": lon, "f_ned_mps2": f, "C_nb": C,
            "roll_rad": roll, "pitch_rad": pitch, "yaw_rad": yaw, **extra,
        }

    def _crab(self, t, vel, heading, band_mps):
        """A winged vehicle's heading in wind: its track turned into the air-relative
        velocity's direction once airborne (the ``band_mps`` blend of its ground speed), so
        that it flies without sideslip through the air; the track itself without wind."""
        if self.wind is None:
            return heading
        va = vel - self.wind(t)
        airborne = _smoothstep(np.hypot(vel[:, 0], vel[:, 1]), *band_mps)
        crab = wrap_pi(np.arctan2(va[:, 1], va[:, 0]) - heading)
        return heading + airborne * crab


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


def wrap_pi(a):
    """Angles wrapped to [-pi, pi), rad."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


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


def _coordinated(f_ned, vel_ned, yaw_rest_rad):
    """Aircraft attitude: yaw = track, pitch = flight path + AoA, roll for zero sideslip.
    Standing still (ground speed < 0.5 m/s) the nose points along ``yaw_rest_rad`` (the
    profile's yaw chain: the runway heading before the take-off roll, the roll-out's track
    after it), not wherever an undefined track would put it."""
    vh = np.hypot(vel_ned[:, 0], vel_ned[:, 1])
    moving = vh > 0.5
    track = np.where(moving, np.arctan2(vel_ned[:, 1], vel_ned[:, 0]), yaw_rest_rad)
    yaw = np.unwrap(track)
    gamma = np.arctan2(-vel_ned[:, 2], np.maximum(vh, 1e-9))
    airborne = _smoothstep(vh, 35.0, 55.0)           # rotation between 35 and 55 m/s
    pitch = airborne * (gamma + np.radians(2.5))
    roll = _coordinated_roll(f_ned, yaw, pitch) * airborne
    return euler_to_dcm(roll, pitch, yaw)


def _coordinated_roll(f_ned, yaw, pitch):
    """The roll that leaves no lateral specific force: f' = Ry(pitch)^T Rz(yaw)^T f,
    roll = atan2(f'_y, -f'_z)."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    fx = cy * f_ned[:, 0] + sy * f_ned[:, 1]
    fy = -sy * f_ned[:, 0] + cy * f_ned[:, 1]
    fz = f_ned[:, 2]
    cp, sp = np.cos(pitch), np.sin(pitch)
    fz2 = sp * fx + cp * fz
    return np.arctan2(fy, -fz2)


def _plane_euler(f_ned, vel_ned, heading, airborne_mps, aoa_rad, roll_always=False):
    """Fixed-wing attitude on a heading/speed path: yaw = heading (= track, no wind), pitch =
    flight-path angle + angle of attack once airborne, roll for zero lateral specific force
    (coordinated: f_body_y = 0).  In a steady level turn at bank ``roll`` and pitch ``theta``:
    tan(roll) = V r / (g cos theta) and f_body_z = -g cos(theta) / cos(roll)."""
    vh = np.hypot(vel_ned[:, 0], vel_ned[:, 1])
    gamma = np.arctan2(-vel_ned[:, 2], np.maximum(vh, 1e-9))
    airborne = _smoothstep(vh, *airborne_mps)
    pitch = airborne * (gamma + aoa_rad)
    roll = _coordinated_roll(f_ned, heading, pitch)
    if not roll_always:
        roll = roll * airborne
    return roll, pitch, heading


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


class _Legs:
    """The copter's knot lists (north, east, altitude above home up, yaw), each leg appended
    to all four at once."""

    def __init__(self, ground_s: float):
        self.h = [(0.0, 0.0), (ground_s, 0.0)]          # altitude above home (up)
        self.n = [(0.0, 0.0), (ground_s, 0.0)]
        self.e = [(0.0, 0.0), (ground_s, 0.0)]
        self.yaw = [(0.0, 0.0), (ground_s, 0.0)]
        self.t = ground_s

    def leg(self, T, dh=0.0, dn=0.0, de=0.0, dyaw=0.0, hold=0.0):
        t1 = self.t + T
        self.h.append((t1, self.h[-1][1] + dh))
        self.n.append((t1, self.n[-1][1] + dn))
        self.e.append((t1, self.e[-1][1] + de))
        self.yaw.append((t1, self.yaw[-1][1] + dyaw))
        self.t = t1
        if hold > 0:
            self.leg(hold)


#: the copter's manoeuvre block: ~70 s of box legs with simultaneous climbs/descents and yaw
#: turns
COPTER_BLOCK = (
    dict(T=7.0, dn=25.0, hold=2.0),                       # pitch forward/back
    dict(T=7.0, de=25.0, dh=10.0, hold=2.0),              # roll right, climb
    dict(T=6.0, dyaw=np.pi / 2, hold=1.0),                # yaw turn in hover
    dict(T=7.0, dn=-25.0, dh=-15.0, hold=2.0),            # back, descend
    dict(T=7.0, de=-25.0, dh=5.0, hold=2.0),              # roll left
    dict(T=5.0, dn=12.0, de=12.0, hold=1.0),              # diagonal dash
    dict(T=5.0, dn=-12.0, de=-12.0, dyaw=-np.pi / 2, hold=3.0),
)


def _copter_blocks(legs: _Legs, D: float, land_T: float, end_rest: float) -> None:
    """The manoeuvre block's legs, repeated until the landing has to start; the first two
    legs (pitch, then roll) always fly."""
    block = COPTER_BLOCK
    i = 0
    while True:
        b = block[i % len(block)]
        need = b["T"] + b.get("hold", 0.0)
        # keep room to fly home (8 s) and land
        if i >= 2 and legs.t + need + 8.0 + land_T + end_rest > D:
            break
        legs.leg(**b)
        i += 1


def _copter_landing(legs: _Legs, D: float, land_T: float, end_rest: float,
                    touchdown_g: float, touchdown_s: float) -> tuple[list, float]:
    """Back over home, land (an impact when ``touchdown_g`` > 0), rest to the end: the down
    knots (with velocities at an impact) and the time of touchdown."""
    h, n, e = legs.h, legs.n, legs.e
    remaining = D - end_rest - land_T - legs.t
    home_T = max(min(remaining - 1.0, 8.0), 4.0)
    legs.leg(home_T, dn=-n[-1][1], de=-e[-1][1], dh=0.0, hold=max(remaining - home_T, 0.5))
    land = max(D - end_rest - legs.t, 6.0)
    vz_knot = {}
    if touchdown_g > 0:
        v_td, dh_td = _touchdown_knots(touchdown_g, touchdown_s)
        legs.leg(land - touchdown_s, dh=dh_td - h[-1][1])
        vz_knot[len(h) - 1] = -v_td
        legs.leg(touchdown_s, dh=-h[-1][1])
    else:
        legs.leg(land, dh=-h[-1][1])
    t_td = legs.t
    if legs.t < D:
        legs.leg(D - legs.t + 1.0)
    if vz_knot:
        down = [(tk, -hk, -vz_knot.get(i, 0.0)) for i, (tk, hk) in enumerate(h)]
    else:
        down = [(tk, -hk) for tk, hk in h]
    return down, t_td


def copter_profile(duration_s: float, lat_deg: float, lon_deg: float = 8.55,
                   home_alt_m: float = 488.0, t0_s: float = 0.0, *,
                   ground_s: float = 25.0, touchdown_g: float = 0.0,
                   touchdown_s: float = 0.05, end_rest_s: float = 5.0) -> Trajectory:
    """Small multirotor: on the ground ``ground_s`` s (>= 20, for noise estimation), take-off
    from rest, climbs, hovers, box manoeuvres with roll and pitch and yaw turns, descent,
    landing, a few seconds at rest.

    The manoeuvre block repeats until the landing has to start; the flight fills
    ``duration_s``.  ``touchdown_g`` > 0: the descent arrives at the ground with a vertical
    speed that a quintic brakes to rest in ``touchdown_s`` at a peak deceleration of
    touchdown_g g (an impact); 0: a soft landing (zero speed at contact).  ``end_rest_s``: the
    time on the ground after the landing (the motors stop 1 s after touchdown).
    """
    D = float(duration_s)
    end_rest = float(end_rest_s)
    land_T = 15.0
    legs = _Legs(ground_s)
    # take-off: 0 -> 10 m in 6 s, 2 s hover, -> 25 m in 8 s, 4 s hover
    if D >= 100.0:
        legs.leg(6.0, dh=10.0, hold=2.0)
        legs.leg(8.0, dh=15.0, hold=4.0)
    else:                                     # short flights: one climb to 15 m
        legs.leg(7.0, dh=15.0, hold=2.0)
    _copter_blocks(legs, D, land_T, end_rest)
    down, t_td = _copter_landing(legs, D, land_T, end_rest, touchdown_g, touchdown_s)
    extra = {}
    if touchdown_g > 0:
        extra["events"] = (("touchdown", t_td - touchdown_s, t_td),)
    return Trajectory(QuinticChain.from_knots(legs.n), QuinticChain.from_knots(legs.e),
                      QuinticChain.from_knots(down), QuinticChain.from_knots(legs.yaw),
                      "copter", D, home_alt_m, lat_deg, lon_deg, t0_s,
                      motors_on_s=ground_s - 3.0, motors_off_s=t_td + 1.0, **extra)


COPTER_LEGS_MIN_DURATION_S = 170.0
#: the hover-and-cruise legs' forward speeds, m/s, cycling
COPTER_LEG_SPEEDS_MPS = (4.0, 8.0, 12.0, 6.0, 10.0)


def copter_legs_profile(duration_s: float, lat_deg: float, lon_deg: float = 8.55,
                        home_alt_m: float = 488.0, t0_s: float = 0.0, *, ground_s: float = 25.0,
                        touchdown_g: float = 0.0, touchdown_s: float = 0.05,
                        end_rest_s: float = 5.0, speeds_mps: tuple = COPTER_LEG_SPEEDS_MPS,
                        low_hover_m: float = 0.5, cruise_alt_m: float = 20.0) -> Trajectory:
    """Multirotor hover and cruise legs (the baro's propwash, static-port error and ground
    effect): ``ground_s`` s at rest; take-off to ``low_hover_m`` and a 6 s hover there (in
    ground effect); a climb to ``cruise_alt_m``; then pairs of legs flown nose first at the
    next speed of ``speeds_mps``, north and back south: accelerate (at most 2.5 m/s^2),
    cruise 10 s at that speed while climbing or descending 6 m, brake, hover, turn 180 deg in
    the hover; after each pair a throttle band (5 m up in 3 s and back down).  A pair ends
    where it began; pairs repeat while there is time, the rest of it a hover.  Then down to ``low_hover_m`` for another 6 s, land (``touchdown_g`` > 0: an
    impact, as ``copter_profile``), ``end_rest_s`` s at rest.  North, altitude and yaw are
    knot chains with velocities at the knots, so each cruise is at constant speed.
    """
    D = float(duration_s)
    h = [(0.0, 0.0, 0.0), (ground_s, 0.0, 0.0)]         # (t, altitude above home, vz up)
    n = [(0.0, 0.0, 0.0), (ground_s, 0.0, 0.0)]         # (t, north, vn)
    yaw = [(0.0, 0.0), (ground_s, 0.0)]
    t = ground_s

    def move(chain, T, y1, v1=0.0, start=None):
        t_a = max(t if start is None else start, chain[-1][0])
        if chain[-1][0] < t_a:
            chain.append((t_a,) + tuple(chain[-1][1:]))
        chain.append((t_a + T, y1, v1) if len(chain[-1]) == 3 else (t_a + T, y1))

    move(h, 3.0, low_hover_m)
    t += 3.0 + 6.0                                       # the low hover
    move(h, 8.0, cruise_alt_m)
    t += 8.0 + 5.0
    land_block = 12.0 + 6.0 + 3.0 + end_rest_s
    dz, j = 6.0, 0
    while True:
        v = float(speeds_mps[j % len(speeds_mps)])
        Ta = max(3.0, IMPACT_PEAK * v / 2.5)
        Tc = 10.0
        need = 2 * (2 * Ta + Tc + 3.0 + 5.0 + 2.0) + 9.0
        if j >= 1 and t + need + land_block > D:
            break
        for dirn in (1.0, -1.0):
            move(n, Ta, n[-1][1] + dirn * v * Ta / 2, dirn * v)
            move(n, Tc, n[-1][1] + dirn * v * Tc, dirn * v)
            move(h, Tc, h[-1][1] + dz, start=t + Ta)
            move(n, Ta, n[-1][1] + dirn * v * Ta / 2, 0.0)
            t += 2 * Ta + Tc + 3.0
            move(yaw, 5.0, yaw[-1][1] + np.pi * dirn, start=t)
            t += 5.0 + 2.0
            dz = -dz
        # a throttle band in the hover: 5 m up in 3 s and back (peak +-3.2 m/s^2, so the
        # thrust swings by about a third either way)
        move(h, 3.0, h[-1][1] + 5.0, start=t)
        move(h, 3.0, h[-1][1] - 5.0, start=t + 4.0)
        t += 9.0
        j += 1
    t = max(t, D - land_block)                           # a hover with the time left
    move(h, 12.0, low_hover_m, start=t)
    t += 12.0 + 6.0
    land = max(D - end_rest_s - t, 3.0)
    events = ()
    if touchdown_g > 0:
        v_td, dh_td = _touchdown_knots(touchdown_g, touchdown_s)
        move(h, land - touchdown_s, min(dh_td, low_hover_m), -v_td, start=t)
        move(h, touchdown_s, 0.0, 0.0)
        events = (("touchdown", t + land - touchdown_s, t + land),)
    else:
        move(h, land, 0.0, start=t)
    t_td = t + land
    for chain in (h, n, yaw):
        if chain[-1][0] < D + 1.0:
            chain.append((D + 1.0,) + tuple(chain[-1][1:]))
    down = QuinticChain.from_knots([(tk, -hk, -vk) for tk, hk, vk in h])
    east = QuinticChain.from_knots([(0.0, 0.0), (D + 1.0, 0.0)])
    return Trajectory(QuinticChain.from_knots(n), east, down, QuinticChain.from_knots(yaw),
                      "copter", D, home_alt_m, lat_deg, lon_deg, t0_s,
                      motors_on_s=ground_s - 3.0, motors_off_s=t_td + 1.0, events=events)


def paper_profile(duration_s: float, lat_deg: float, lon_deg: float = 77.6,
                  home_alt_m: float = 300.0, t0_s: float = 0.0, *, ground_s: float = 30.0,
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
    # the heading at rest: the runway's until the take-off roll is under way, the roll-out's
    # track once it has begun (the track is the heading while moving; the chain only fills the
    # standstills, so the nose does not swing back to the runway heading after landing)
    h_end = float(wrap_pi(trk[-1]))
    yaw = QuinticChain.from_knots([(0.0, heading0_rad), (ground_s + 35.0, heading0_rad),
                                   (td, h_end), (D + 1.0, h_end)])
    return Trajectory(north, east, down, yaw, "aircraft", D, home_alt_m, lat_deg, lon_deg, t0_s)


# --------------------------------------------------------------------------------------------
# fixed-wing / QuadPlane: heading + speed paths, sustained turns, catapult, touchdown impact
# --------------------------------------------------------------------------------------------
G_STD = G0_MPS2
PLANE_MIN_DURATION_S = 240.0
QUADPLANE_MIN_DURATION_S = 240.0
#: a quintic rest-to-rest move of dy over T (zero rate and zero second derivative at both
#: knots) peaks in rate at 1.875 dy / T
MINJERK_PEAK = 1.875
#: a quintic that changes the velocity by dv over T with displacement (v0 + v1) T / 2 and zero
#: acceleration at both knots has a(s) = -6 s (1 - s) dv / T: a peak of 1.5 dv / T at s = 1/2
IMPACT_PEAK = 1.5


class HeadingSpeedPath:
    """Horizontal motion from a heading chain psi(t) (rad, with its rate: the turn rate) and a
    ground-speed chain V(t) (m/s, with V').  Velocity and acceleration are closed form:
    v = V (cos psi, sin psi), a = V' (cos psi, sin psi) + V psi' (-sin psi, cos psi), so a
    steady turn (psi linear between two knots of equal rate) has a constant bank exactly.
    Position is the integral of v on a ``dt_s`` grid (Euler-Maclaurin, O(h^5) per step) and
    cubic Hermite in between (sub-millimetre; only lat/lon use it).
    """

    def __init__(self, heading: QuinticChain, speed: QuinticChain, t_end_s: float,
                 dt_s: float = 0.02):
        self.heading, self.speed = heading, speed
        self.dt_s = float(dt_s)
        tg = np.arange(0.0, t_end_s + 2 * dt_s, dt_s)
        vn, ve, an, ae, _ = self._va(tg)
        h = self.dt_s
        incr_n = 0.5 * h * (vn[1:] + vn[:-1]) + h * h / 12.0 * (an[:-1] - an[1:])
        incr_e = 0.5 * h * (ve[1:] + ve[:-1]) + h * h / 12.0 * (ae[:-1] - ae[1:])
        self._t = tg
        self._pn = np.concatenate([[0.0], np.cumsum(incr_n)])
        self._pe = np.concatenate([[0.0], np.cumsum(incr_e)])
        self._vn, self._ve = vn, ve

    def _va(self, t):
        psi, r, _ = self.heading(t)
        V, Vd, _ = self.speed(t)
        c, s = np.cos(psi), np.sin(psi)
        return V * c, V * s, Vd * c - V * r * s, Vd * s + V * r * c, psi

    def _pos(self, t, p, v):
        h = self.dt_s
        i = np.clip((t / h).astype(np.int64), 0, len(self._t) - 2)
        s = np.clip((t - self._t[i]) / h, 0.0, 1.0)
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * p[i] + (s3 - 2 * s2 + s) * h * v[i]
                + (-2 * s3 + 3 * s2) * p[i + 1] + (s3 - s2) * h * v[i + 1])

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        vn, ve, an, ae, psi = self._va(t)
        pn = self._pos(t, self._pn, self._vn)
        pe = self._pos(t, self._pe, self._ve)
        return pn, vn, an, pe, ve, ae, psi


class _Plan:
    """Knot lists for a heading/speed/altitude plan, appended leg by leg."""

    def __init__(self, t0, psi0, v0, alt0, vz0=0.0):
        self.t = t0
        self.psi = [(t0, psi0, 0.0)]
        self.V = [(t0, v0, 0.0)]
        self.h = [(t0, alt0, vz0)]
        self.turns = []            # (t_start_steady, t_end_steady, bank_rad_target)

    @property
    def V_now(self):
        return self.V[-1][1]

    def hold(self, T):
        self.t += T

    def speed(self, T, v1, t_start=None):
        t0 = max(self.t if t_start is None else t_start, self.V[-1][0])
        if self.V[-1][0] < t0:
            self.V.append((t0, self.V[-1][1], 0.0))
        self.V.append((t0 + T, v1, 0.0))

    def alt(self, T, h1, vz1=0.0, t_start=None):
        t0 = max(self.t if t_start is None else t_start, self.h[-1][0])
        if self.h[-1][0] < t0:
            self.h.append((t0, self.h[-1][1], self.h[-1][2]))
        self.h.append((t0 + T, h1, vz1))

    def turn(self, dpsi_rad, bank_rad, entry_s=2.0):
        """A sustained coordinated turn of ``dpsi_rad`` at constant rate g tan(bank) / V."""
        V = self.V_now
        r = G_STD * np.tan(abs(bank_rad)) / V * np.sign(dpsi_rad)
        steady = abs(dpsi_rad / r) - entry_s
        if steady < 1.0:
            steady = 1.0
            r = dpsi_rad / (steady + entry_s)
        t0, p0 = self.t, self.psi[-1][1]
        if self.psi[-1][0] < t0:
            self.psi.append((t0, p0, 0.0))
        p1 = p0 + r * entry_s / 2
        self.psi.append((t0 + entry_s, p1, r))
        p2 = p1 + r * steady
        self.psi.append((t0 + entry_s + steady, p2, r))
        self.psi.append((t0 + 2 * entry_s + steady, p2 + r * entry_s / 2, 0.0))
        self.turns.append((t0 + entry_s, t0 + entry_s + steady, bank_rad))
        self.t = t0 + 2 * entry_s + steady

    def end(self, t_end):
        for k in (self.psi, self.V, self.h):
            if k[-1][0] < t_end:
                k.append((t_end, k[-1][1], 0.0))


def _touchdown_knots(touchdown_g, touchdown_s):
    """(v_td, dh): the vertical speed at contact (m/s, down) and the height (m) lost while a
    quintic brakes it to rest in ``touchdown_s`` with a peak deceleration of touchdown_g g."""
    v_td = touchdown_g * G_STD * touchdown_s / IMPACT_PEAK
    return v_td, 0.5 * v_td * touchdown_s


#: turn pattern of the fixed-wing profiles: (heading change deg, bank deg, straight s after)
TURNS = ((180.0, 30.0, 25.0), (-90.0, 25.0, 40.0), (360.0, 40.0, 20.0), (90.0, 20.0, 35.0),
         (-270.0, 35.0, 25.0), (135.0, 30.0, 30.0))
#: altitude changes (m) flown during the straight legs, cycling
ALT_STEPS = (40.0, -30.0, 60.0, -50.0, 20.0, -40.0)


def _cruise(plan: _Plan, t_stop: float, v_climb=2.5, speeds_mps=()):
    """Turns and altitude changes until ``t_stop`` (profile time); with ``speeds_mps``, each
    straight leg also changes the speed to the next of them (over at most 10 s, at most
    0.1 g), done before the next turn begins."""
    j = 0
    while True:
        dpsi, bank, straight = TURNS[j % len(TURNS)]
        V = plan.V_now
        r = G_STD * np.tan(np.radians(bank)) / V
        need = abs(np.radians(dpsi)) / r + 2.0 + straight
        if plan.t + need > t_stop:
            break
        plan.turn(np.radians(dpsi), np.radians(bank))
        # straight leg with a climb or descent (min-jerk peak rate ~ v_climb)
        # a climb or descent from the end of the turn (min-jerk peak rate v_climb), which
        # may run on into the next turn (a climbing turn)
        dh = ALT_STEPS[j % len(ALT_STEPS)]
        T = max(MINJERK_PEAK * abs(dh) / v_climb, 5.0)
        if max(plan.t, plan.h[-1][0]) + T < t_stop:
            plan.alt(T, plan.h[-1][1] + dh, t_start=plan.t)
        if speeds_mps:
            v1 = float(speeds_mps[j % len(speeds_mps)])
            Tv = min(max(MINJERK_PEAK * abs(v1 - plan.V_now) / (0.1 * G_STD), 4.0),
                     straight - 1.0)
            plan.speed(Tv, v1)
        plan.hold(straight)
        j += 1
    if plan.t < t_stop:
        plan.hold(t_stop - plan.t)


def _final_descent(plan, events, descent_s, t_td, touchdown_g, touchdown_s):
    """The last descent_s before touchdown at t_td: to the ground, or (touchdown_g > 0) to a
    touchdown of that many g over touchdown_s (an event); the plan's clock moves to t_td."""
    if touchdown_g > 0:
        v_td, dh = _touchdown_knots(touchdown_g, touchdown_s)
        plan.alt(descent_s - touchdown_s, dh, -v_td, t_start=plan.t)
        plan.alt(touchdown_s, 0.0, 0.0, t_start=t_td - touchdown_s)
        events.append(("touchdown", t_td - touchdown_s, t_td))
    else:
        plan.alt(descent_s, 0.0, 0.0, t_start=plan.t)
    plan.t = t_td


def _winged_curves(plan, D, heading0_rad):
    """(horizontal path, down, yaw, zero) curves of a winged flight's plan over [0, D + 1]:
    heading and speed along the path, altitude as NED down, constant heading for the body yaw."""
    path = HeadingSpeedPath(QuinticChain.from_knots(plan.psi), QuinticChain.from_knots(plan.V),
                            D + 1.0)
    down = QuinticChain.from_knots([(t, -h, -vz) for t, h, vz in plan.h])
    yaw = QuinticChain.from_knots([(0.0, heading0_rad), (D + 1.0, heading0_rad)])
    zero = QuinticChain.from_knots([(0.0, 0.0), (D + 1.0, 0.0)])
    return path, down, yaw, zero


def plane_profile(duration_s: float, lat_deg: float, lon_deg: float = 8.55,
                  home_alt_m: float = 488.0, t0_s: float = 0.0, *, air_start: bool = False,
                  catapult_g: float = 10.0, touchdown_g: float = 0.0, touchdown_s: float = 0.05,
                  cruise_mps: float = 22.0, heading0_rad: float = 0.3,
                  ground_s: float = 20.0, rest_s: float = 10.0,
                  speeds_mps: tuple = ()) -> Trajectory:
    """Small fixed-wing UAV: sustained coordinated turns (bank 20-40 deg, ``TURNS``) and
    climbs/descents at ``cruise_mps``, then an approach, a touchdown (an impact of peak
    ``touchdown_g`` g over ``touchdown_s`` when > 0), a ground slide and rest.

    ``air_start=False``: ``ground_s`` s at rest on the catapult, then a launch to 18 m/s with a
    peak forward acceleration of ``catapult_g`` g (min-jerk: over 1.875 * 18 / (catapult_g g)
    s), and a climb to 120 m.  ``air_start=True``: the log begins mid-flight, 150 m above home,
    at cruise speed and climbing at 1.5 m/s.  ``rest_s``: the time at rest after the ground
    slide.  ``speeds_mps``: the cruise's straight legs change speed, cycling through these
    (the hover-and-cruise legs of the baro's static-port error); the throttle then follows the
    drag of the speed, (V / cruise_mps)^2.
    """
    D = float(duration_s)
    V = float(cruise_mps)
    if air_start:
        plan = _Plan(0.0, heading0_rad, V, 150.0, 1.5)
        plan.alt(12.0, 170.0, 0.0)
        motors_on, events = -1.0, []
    else:
        plan = _Plan(0.0, heading0_rad, 0.0, 0.0)
        plan.hold(ground_s)
        v_launch = 18.0
        Tc = MINJERK_PEAK * v_launch / (max(catapult_g, 0.5) * G_STD)
        plan.speed(Tc, v_launch)
        plan.hold(Tc)
        events = [("catapult", ground_s, ground_s + Tc)]
        motors_on = ground_s - 3.0
        plan.speed(5.0, V)
        plan.alt(2.0, 0.0, 0.0, t_start=plan.t)
        plan.alt(40.0, 120.0, 0.0, t_start=plan.t + 2.0)
        plan.hold(4.0)
    # landing budget: approach 60 s, touchdown, slide, rest
    v_land = 17.0
    slide_s, approach_s = 4.0, 120.0
    t_td = D - rest_s - slide_s
    _cruise(plan, t_td - approach_s - 10.0, speeds_mps=tuple(speeds_mps))
    plan.speed(10.0, v_land)
    plan.hold(10.0)
    _final_descent(plan, events, approach_s, t_td, touchdown_g, touchdown_s)
    plan.speed(slide_s, 0.0)
    plan.end(D + 1.0)
    path, down, yaw, zero = _winged_curves(plan, D, heading0_rad)
    return Trajectory(zero, zero, down, yaw, "plane", D, home_alt_m, lat_deg, lon_deg, t0_s,
                      horizontal=path, airborne_mps=(11.0, 15.0), aoa_rad=np.radians(3.0),
                      motors_on_s=motors_on, motors_off_s=t_td + 1.0,
                      events=tuple(events + [("turn", a, b, bank) for a, b, bank in plan.turns]),
                      cruise_mps=V if speeds_mps else 0.0)


def quadplane_profile(duration_s: float, lat_deg: float, lon_deg: float = 8.55,
                      home_alt_m: float = 488.0, t0_s: float = 0.0, *, touchdown_g: float = 0.0,
                      touchdown_s: float = 0.05, cruise_mps: float = 22.0,
                      heading0_rad: float = 0.3, ground_s: float = 20.0,
                      rest_s: float = 8.0) -> Trajectory:
    """QuadPlane: ``ground_s`` s at rest, vertical take-off to 30 m, transition (0 -> cruise
    in 12 s while climbing to 80 m), sustained turns and climbs/descents, back-transition,
    hover, vertical descent, touchdown (impact of peak ``touchdown_g`` g when > 0), rest.
    The attitude blends from thrust-aligned (hover) to coordinated flight between 8 and 16 m/s.
    """
    D = float(duration_s)
    V = float(cruise_mps)
    plan = _Plan(0.0, heading0_rad, 0.0, 0.0)
    plan.hold(ground_s)
    plan.alt(8.0, 30.0, 0.0)
    plan.hold(11.0)
    plan.speed(12.0, V)
    plan.alt(25.0, 80.0, 0.0, t_start=plan.t)
    plan.hold(26.0)
    descent_s = 14.0
    t_td = D - rest_s
    t_back = t_td - descent_s - 4.0 - 14.0
    _cruise(plan, t_back - 20.0)
    plan.alt(20.0, 30.0, 0.0, t_start=plan.t)      # descend to 30 m, then back-transition
    plan.hold(20.0)
    plan.speed(12.0, 0.0)
    plan.hold(14.0 + 4.0)
    events = []
    _final_descent(plan, events, descent_s, t_td, touchdown_g, touchdown_s)
    plan.end(D + 1.0)
    path, down, yaw, zero = _winged_curves(plan, D, heading0_rad)
    return Trajectory(zero, zero, down, yaw, "quadplane", D, home_alt_m, lat_deg, lon_deg, t0_s,
                      horizontal=path, airborne_mps=(11.0, 15.0), aoa_rad=np.radians(3.0),
                      hover_blend_mps=(8.0, 16.0), motors_on_s=ground_s - 3.0,
                      motors_off_s=t_td + 1.0,
                      events=tuple(events + [("turn", a, b, bank) for a, b, bank in plan.turns]))
