"""The inputs of the baro's physics terms, on the log's clock (align's side).

From a FlightSeries (readers' stream kinds ``thrust``, ``airspeed``, ``velocity``, ``wind``,
``state``, ``range``, ``attitude``, ``baro``) to the arrays of
:class:`baroins_cli.align.AlignedInputs`:

======================= =================================================================
field                   what
======================= =================================================================
t_thrust_s, thrust_norm normalised collective thrust or throttle, 0..1 (clipped)
t_air_s, air_body_mps   (n, 3) air-relative velocity in body FRD axes, m/s: the ground
                        velocity minus the wind estimate (NED, no vertical wind unless the
                        log has one) rotated into the body by the attitude; x replaced by an
                        airspeed sensor where the log has one and the air comes from ahead
                        (a pitot reads 0 for air from behind), an equivalent airspeed turned
                        into the true one (rho from the baro pressure, ISA temperature); an
                        airspeed sensor without velocities: x from it, y and z from the
                        stream or 0
baro_temp_c,            the chosen baro's own temperature and pressure on t_baro_s (NaN where
baro_pressure_pa        a sample has none)
state                   the vehicle's state from that time on (align.StateSeries: t_s, armed,
                        landed; every source merged, each held until the next); None for a
                        state the log never records
t_hag_s, hag_m          height above ground from a downward rangefinder: distance x the
                        cosine of the tilt (the attitude's down vector), only where in range
                        (min/max distance, signal quality) and tilted less than 45 deg
======================= =================================================================

Every array is finite, on increasing times.  None when the log does not record it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: a rangefinder tilted further than this (rad) is not used (its beam meets the ground at a
#: slant, obstacles, a wall indoors)
MAX_TILT_RAD = np.deg2rad(45.0)
#: MAV_SENSOR_ORIENTATION: pointing down
ORIENT_DOWN = 25
#: a sample within this share of its maximum distance (twice of its minimum, + 1 cm) is out
#: of range: a sensor reports its limit for "nothing seen" / "too close"
RANGE_MARGIN = 0.01


@dataclass
class HeightAboveGround:
    """A downward rangefinder's samples (:func:`height_above_ground`): every sample
    tilt-corrected (``t_range_s``, ``hag_all_m``) with the mask of those in range
    (``in_range``), and the ones in range (``t_hag_s``, ``hag_m``; None with fewer than 2)."""

    t_hag_s: np.ndarray | None = None
    hag_m: np.ndarray | None = None
    in_range: np.ndarray | None = None
    t_range_s: np.ndarray | None = None
    hag_all_m: np.ndarray | None = None


def _increasing(t, *cols):
    """Finite rows (every column) with strictly increasing time."""
    t = np.asarray(t, float)
    ok = np.isfinite(t)
    for c in cols:
        c = np.asarray(c, float)
        ok &= np.isfinite(c) if c.ndim == 1 else np.isfinite(c).all(axis=1)
    t = t[ok]
    cols = [np.asarray(c, float)[ok] for c in cols]
    if len(t) > 1:
        o = np.argsort(t, kind="stable")
        t = t[o]
        cols = [c[o] for c in cols]
        keep = np.r_[True, np.diff(t) > 0]
        t = t[keep]
        cols = [c[keep] for c in cols]
    return (t, *cols)


def _latest(t, v):
    """Finite samples sorted by time, the last of those at the same time kept (a state
    changed twice at one time is in its second state)."""
    from .core.interp import finite_by_time

    t, v = finite_by_time(t, v)
    keep = np.r_[np.diff(t) > 0, True] if len(t) else np.zeros(0, bool)
    return t[keep], v[keep]


def thrust(fs, notes: list, sources: dict):
    """(t, thrust_norm) of the primary thrust stream, clipped to 0..1."""
    s = fs.get("thrust")
    if s is None or not s.has("thrust_norm"):
        return None, None
    t, v = _increasing(s.t_s, s.column("thrust_norm"))
    if len(t) < 2:
        return None, None
    out = np.clip(v, 0.0, 1.0)
    n_clip = int(np.count_nonzero(out != v))
    if n_clip:
        notes.append(f"{n_clip} thrust samples outside 0..1 clipped ({s.origin})")
    sources["thrust"] = s.origin
    return t, out


def _body_axes(att, t):
    """(3, 3, n) rotation body -> NED at times t from an attitude stream (quaternion when it
    has one, else ZYX Euler with the yaw unwrapped); None without yaw."""
    ta = att.t_s
    if all(att.has(c) for c in ("q_w", "q_x", "q_y", "q_z")):
        q = np.column_stack([att.column(c) for c in ("q_w", "q_x", "q_y", "q_z")])
        ta, q = _increasing(ta, q)
        if len(ta) < 2:
            return None
        # the sign of a quaternion is free: make neighbours agree before interpolating
        flip = np.r_[False, np.cumsum(np.sum(q[1:] * q[:-1], axis=1) < 0) % 2 == 1]
        q[flip] *= -1.0
        qi = np.column_stack([np.interp(t, ta, q[:, i]) for i in range(4)])
        qi /= np.linalg.norm(qi, axis=1)[:, None]
        w, x, y, z = qi.T
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    if not all(att.has(c) for c in ("roll_rad", "pitch_rad", "yaw_rad")):
        return None
    ta, r, p, y = _increasing(ta, att.column("roll_rad"), att.column("pitch_rad"),
                              att.column("yaw_rad"))
    if len(ta) < 2:
        return None
    r, p, y = (np.interp(t, ta, np.unwrap(a)) for a in (r, p, y))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]])


def air_velocity(fs, notes: list, sources: dict):
    """(t, (n, 3) air-relative velocity in body FRD, m/s) -- see the module docstring."""
    vel, wind, att = fs.get("velocity"), fs.get("wind"), fs.get("attitude")
    asp = fs.get("airspeed")
    t = v_body = None
    if vel is not None and att is not None and len(vel) >= 2:
        tv, vn, ve, vd = _increasing(vel.t_s, *(vel.column(c) for c in ("vn_mps", "ve_mps",
                                                                        "vd_mps")))
        R = _body_axes(att, tv) if len(tv) >= 2 else None
        if R is not None:
            v = np.column_stack([vn, ve, vd])
            how = "ground velocity"
            if wind is not None and len(wind) >= 1:
                tw, wn, we = _increasing(wind.t_s, wind.column("wn_mps"), wind.column("we_mps"))
                if len(tw):
                    wd = (np.interp(tv, wind.t_s, wind.column("wd_mps"))
                          if wind.has("wd_mps") else np.zeros(len(tv)))
                    v = v - np.column_stack([np.interp(tv, tw, wn), np.interp(tv, tw, we),
                                             np.nan_to_num(wd)])
                    how = "ground velocity minus the wind estimate"
                    sources["wind"] = wind.origin
            else:
                notes.append("no wind estimate in the log: air-relative velocity taken as the "
                             "ground velocity")
            v_body = np.einsum("jin,nj->ni", R, v)      # R^T v: NED -> body
            t = tv
            sources["velocity"] = vel.origin
            sources["air"] = f"{how}, rotated into the body ({vel.origin})"
    if asp is not None and len(asp) >= 2:
        ta, a = _increasing(asp.t_s, asp.column("airspeed_mps"))
        if len(ta) >= 2 and any("equivalent airspeed" in n for n in asp.notes):
            a, how = _eas_to_tas(fs, ta, a)
            notes.append(f"{asp.origin}: equivalent airspeed -> true airspeed ({how})")
        if len(ta) >= 2:
            if t is None:
                t = ta
                cols = [a] + [np.nan_to_num(np.interp(ta, asp.t_s, asp.column(c)))
                              if asp.has(c) else np.zeros(len(ta))
                              for c in ("air_vy_mps", "air_vz_mps")]
                v_body = np.column_stack(cols)
                sources["air"] = f"airspeed sensor along body x ({asp.origin})"
            else:
                # a pitot sees the air from ahead only (it reads 0 for air from behind): x
                # from it there, the rotated estimate where the air comes from behind
                inside = (t >= ta[0]) & (t <= ta[-1]) & (v_body[:, 0] >= 0.0)
                v_body = v_body.copy()
                v_body[inside, 0] = np.interp(t[inside], ta, a)
                sources["air"] += (f"; x from the airspeed sensor ({asp.origin}) where the air "
                                   f"comes from ahead")
            sources["airspeed"] = asp.origin
    if t is None:
        return None, None
    return t, v_body


#: sea-level density of the standard atmosphere, kg/m^3; the dry-air gas constant, J/(kg K)
RHO0_KGPM3 = 1.225
R_AIR = 287.053


def _eas_to_tas(fs, t, eas):
    """True airspeed from an equivalent airspeed: x sqrt(rho0 / rho), rho from the baro's
    pressure and the standard atmosphere's temperature at that pressure (the baro's own
    temperature is its board's, warmer than the air).  Unchanged without a pressure."""
    from .io.common import ISA_EXP, ISA_P0_PA, ISA_T0_K

    b = fs.get("baro")
    if b is None or not b.has("pressure_pa"):
        return eas, "no baro pressure: left as equivalent airspeed"
    tb, p = _increasing(b.t_s, b.column("pressure_pa"))
    if len(tb) < 2:
        return eas, "no baro pressure: left as equivalent airspeed"
    pi = np.interp(t, tb, p)
    temp = ISA_T0_K * (pi / ISA_P0_PA) ** ISA_EXP
    rho = pi / (R_AIR * temp)
    return eas * np.sqrt(RHO0_KGPM3 / rho), "rho from the baro pressure, ISA temperature"


def at_times(s, col: str, t: np.ndarray) -> np.ndarray | None:
    """Column ``col`` of stream ``s`` at exactly the times ``t`` (the same samples, matched
    by time; NaN where none), or None when the stream lacks it or it is never finite."""
    if s is None or not s.has(col) or len(t) == 0:
        return None
    ts = np.asarray(s.t_s, float)
    v = np.asarray(s.column(col), float)
    o = np.argsort(ts, kind="stable")
    ts, v = ts[o], v[o]
    i = np.clip(np.searchsorted(ts, t), 0, len(ts) - 1)
    out = np.where(np.abs(ts[i] - t) <= 1e-9 * np.maximum(1.0, np.abs(t)), v[i], np.nan)
    return out if np.isfinite(out).any() else None


def state(fs, sources: dict):
    """(t, armed, landed): every state stream merged on the union of their times, each
    column held from its sample on (and back to the first time from its first sample)."""
    streams = [s for s in fs.all("state") if len(s)]
    if not streams:
        return None, None, None
    t = np.unique(np.concatenate([s.t_s for s in streams]))
    t = t[np.isfinite(t)]
    out = {}
    for col in ("armed", "landed"):
        srcs = [s for s in streams if s.has(col) and np.isfinite(s.column(col)).any()]
        if not srcs:
            out[col] = None
            continue
        s = max(srcs, key=lambda x: np.isfinite(x.column(col)).sum())
        ts, v = _latest(s.t_s, s.column(col))
        k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)
        out[col] = v[k] > 0.5
        sources[f"state_{col}"] = s.origin
    if out["armed"] is None and out["landed"] is None:
        return None, None, None
    return t, out["armed"], out["landed"]


def _down_cos(att, t):
    """cos(tilt) (the body z axis against NED down: the z component of the down vector in
    body axes) at times t, from the attitude's quaternion, else its roll and pitch."""
    if all(att.has(c) for c in ("q_w", "q_x", "q_y", "q_z")):
        w, x, y, z = (att.column(c) for c in ("q_w", "q_x", "q_y", "q_z"))
        dz = (w * w - x * x - y * y + z * z) / (w * w + x * x + y * y + z * z)
    elif att.has("roll_rad") and att.has("pitch_rad"):
        dz = np.cos(att.column("roll_rad")) * np.cos(att.column("pitch_rad"))
    else:
        return None
    ta, dz = _increasing(att.t_s, dz)
    if len(ta) < 2:
        return None
    return np.interp(t, ta, dz, left=np.nan, right=np.nan)


def height_above_ground(fs, params: dict | None, notes: list, sources: dict) -> HeightAboveGround:
    """A downward rangefinder's height above ground (tilt-corrected, in range); the mask of
    the samples in range and every corrected sample for the reference gate."""
    out = HeightAboveGround()
    cands = [s for s in fs.all("range") if len(s) >= 2]
    down = [s for s in cands if not s.has("orient") or
            np.nanmedian(s.column("orient")) == ORIENT_DOWN]
    if not down:
        if cands:
            notes.append("the log's rangefinder(s) do not point down: no height above ground")
        return out
    s = min(down, key=lambda x: (fs.primary.get("range") != x.instance, x.instance))
    t, d = _increasing(s.t_s, s.column("dist_m"))
    if len(t) < 2:
        return out
    ok = d > 0
    lo = at_times(s, "min_m", t)
    hi = at_times(s, "max_m", t)
    p = params or {}
    if lo is None:
        lo = np.full(len(t), _range_param(p, "MIN"))
    if hi is None:
        hi = np.full(len(t), _range_param(p, "MAX"))
    with np.errstate(invalid="ignore"):
        ok &= ~(np.isfinite(lo) & (d <= lo * (1.0 + 2 * RANGE_MARGIN) + 0.01))
        ok &= ~(np.isfinite(hi) & (d >= hi * (1.0 - RANGE_MARGIN)))
    qual = at_times(s, "quality", t)
    if qual is not None:
        ok &= ~(np.isfinite(qual) & (qual <= 0))
    att = fs.get("attitude")
    hag = d.copy()
    if att is not None and len(att) >= 2:
        c = _down_cos(att, t)
        if c is not None:
            with np.errstate(invalid="ignore"):
                ok &= np.isfinite(c) & (c >= np.cos(MAX_TILT_RAD))
            hag = d * np.where(np.isfinite(c), c, 1.0)
            sources["range"] = f"{s.origin} (tilt-corrected with {att.origin})"
    if "range" not in sources:
        sources["range"] = f"{s.origin} (no attitude: not tilt-corrected)"
        notes.append("the rangefinder's distance is not tilt-corrected (the log has no "
                     "attitude)")
    n_out = int((~ok).sum())
    if n_out:
        notes.append(f"{n_out} of {len(t)} rangefinder samples out of range, invalid or tilted "
                     f"beyond {np.rad2deg(MAX_TILT_RAD):.0f} deg: not used as height above "
                     f"ground")
    out.t_range_s, out.hag_all_m, out.in_range = t, hag, ok
    if ok.sum() >= 2:
        out.t_hag_s, out.hag_m = t[ok], hag[ok]
    return out


def _range_param(p: dict, which: str) -> float:
    """The first rangefinder's min/max distance (m) from ArduPilot or PX4 parameters, NaN
    when the log has none (RNGFND1_MIN in m, RNGFND1_MIN_CM / RNGFND_MIN_CM in cm)."""
    for key, scale in ((f"RNGFND1_{which}", 1.0), (f"RNGFND1_{which}_CM", 0.01),
                       (f"RNGFND_{which}_CM", 0.01)):
        v = p.get(key)
        if v is not None and np.isfinite(v) and v > 0:
            return float(v) * scale
    return float("nan")
