"""MAVLink tlog: references, the inputs of the baro's physics terms and the vehicle's state.

Messages -> streams (series.py kinds).  Motion capture, vision and rangefinders often come
from another component (a companion computer) or system (the ground station's mocap bridge):
those are taken from any source, stamped with the receive time mapped onto the vehicle's boot
clock (their own clock is the sender's); the vehicle's own messages keep its boot clock.

========================= ========= ==========================================================
message                   kind      conversion
========================= ========= ==========================================================
ATT_POS_MOCAP (138)       mocap 0   alt_m = -z (NED); alt_std_m from covariance[11]
                                    (upper triangle, z-z; NaN first: unknown)
ODOMETRY (331)            mocap 1   estimator_type MOCAP (6) -> motion capture, else vision;
                                    -z in NED/FRD frames, +z in ENU/FLU; pose_covariance[11];
                                    the autopilot's own ODOMETRY (its estimate) is skipped
                                    unless its estimator_type is vision, VIO, mocap or lidar
VISION_POSITION_ESTIMATE  mocap 10  alt_m = -z; covariance[11]
DISTANCE_SENSOR (132)     range     current/min/max_distance cm -> m, orientation,
                                    signal_quality (0 unknown -> NaN, 1 invalid -> 0)
VFR_HUD.throttle          thrust 0  per cent -> 0..1
SERVO_OUTPUT_RAW          thrust 1  the motor channels (SERVOn_FUNCTION 33-40 in PARAM_VALUE,
                                    else 1-4; a plane: 3) normalised by MOT_PWM_MIN/MAX, else
                                    1000-2000 us; only without VFR_HUD
VFR_HUD.airspeed          airspeed  fixed-wing and VTOL vehicles only (on a multicopter it is
                                    the autopilot's ground-speed-minus-wind estimate)
LOCAL_POSITION_NED        velocity  vx, vy, vz (NED); else GLOBAL_POSITION_INT cm/s
WIND (168, ArduPilot)     wind      direction (where the wind comes from, deg), speed ->
                                    the NED vector it blows towards; speed_z (up) -> down
HEARTBEAT                 state     armed = base_mode & 128 (MAV_MODE_FLAG_SAFETY_ARMED)
EXTENDED_SYS_STATE        state     landed = landed_state == 1 (ON_GROUND); 0 undefined: NaN
PARAM_VALUE               meta      ``meta["params"]``: the last value of each parameter
========================= ========= ==========================================================
"""
from __future__ import annotations

import numpy as np

HEARTBEAT, PARAM_VALUE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT = 0, 22, 32, 33
SERVO_OUTPUT_RAW, VFR_HUD, VISION_POSITION_ESTIMATE, DISTANCE_SENSOR = 36, 74, 102, 132
ATT_POS_MOCAP, WIND, EXTENDED_SYS_STATE, ODOMETRY = 138, 168, 245, 331
MAV_MODE_FLAG_SAFETY_ARMED = 128
LANDED_ON_GROUND = 1
ESTIMATOR_MOCAP = 6
ESTIMATOR_EXTERNAL = (2, 3, 6, 7)          # vision, VIO, mocap, lidar
#: MAV_FRAME values whose z points up (ENU / FLU)
UP_FRAMES = (4, 15, 17, 19, 21)
#: HEARTBEAT types with wings: fixed wing 1, VTOL types 19-25
WINGED_TYPES = (1, 19, 20, 21, 22, 23, 24, 25)
MOTOR_FUNCTIONS = tuple(range(33, 41))


def read_extra(rec, vmask, out, options) -> None:
    """Every stream of the table above (``rec``: the framed records, ``vmask``: the chosen
    vehicle's records, ``out``: the reader's _Streams)."""
    fs = out.fs
    sysid = fs.meta.get("sysid")
    same_sys = rec.sysid == sysid if sysid is not None else vmask
    params = _params(rec, vmask)
    if params:
        fs.meta["params"] = params
    if options.wants("mocap"):
        _mocap(rec, vmask, out)
    if options.wants("range"):
        _range(rec, same_sys, vmask, out)
    if options.wants("thrust"):
        _thrust(rec, vmask, out, params)
    if options.wants("airspeed"):
        _airspeed(rec, vmask, out)
    if options.wants("velocity"):
        _velocity(rec, vmask, out)
    if options.wants("wind"):
        _wind(rec, vmask, out)
    if options.wants("state"):
        _state(rec, vmask, out)


def _params(rec, vmask) -> dict:
    arr, _ = rec.decode(PARAM_VALUE, vmask)
    out = {}
    for pid, v in zip(arr["param_id"], arr["param_value"]) if len(arr) else ():
        name = pid.split(b"\x00")[0].decode("ascii", errors="replace").strip()
        if name and np.isfinite(v):
            out[name] = float(v)
    return out


def _times(rec, idx, vmask, arr, out, field: str | None, scale: float, notes: list):
    """Each record's time on the vehicle's boot clock: its own ``field`` for the vehicle's
    records (time_boot_ms, time_usec), the receive time mapped onto the boot clock for the
    others (and for the vehicle's records without a time field)."""
    clock = out.clock
    t = clock.recv_to_boot(idx)
    own = vmask[idx]
    if field is not None and own.any():
        if field == "time_usec":
            tv = clock.usec_time(arr[own], idx[own], "", [])
        else:
            tv = arr[field][own].astype(np.float64) * scale
        t = t.copy()
        t[own] = tv
    if (~own).any():
        notes.append("time: the receive time mapped onto the vehicle's boot clock (another "
                     "component's messages carry its own clock)")
    elif field is None:
        notes.append("time: the receive time mapped onto the boot clock (no vehicle time)")
    return t


def _add(out, kind, instance, origin, idx, t, cols: dict, notes: list):
    """One stream of the session's records, sorted by time: a receive time mapped onto the
    boot clock jitters, and a sample a few ms out of order is no damage (the vehicle's own
    clock is screened where the main streams are read)."""
    from ..series import Stream

    sel = out.clock.in_session(idx)
    t = np.asarray(t, np.float64)[sel]
    cols = {k: np.asarray(v, dtype=np.float64)[sel] for k, v in cols.items()}
    ok = np.isfinite(t)
    o = np.flatnonzero(ok)[np.argsort(t[ok], kind="stable")]
    if len(o) == 0:
        return None
    s = Stream(kind=kind, instance=instance, origin=origin,
               data={"t_s": t[o], **{k: v[o] for k, v in cols.items()}}, notes=list(notes))
    out.fs.add(s)
    return s


def _best_source(rec, idx):
    """The records of the sending source with the most of them."""
    if len(idx) == 0:
        return idx
    src = rec.sysid[idx] * 256 + rec.compid[idx]
    vals, counts = np.unique(src, return_counts=True)
    return idx[src == vals[np.argmax(counts)]]


def _decode_any(rec, mid):
    """(payloads, record indices) of good ``mid`` records from the one source sending most."""
    allm = np.ones(rec.n, bool)
    arr, idx = rec.decode(mid, allm)
    if len(idx) == 0:
        return arr, idx
    keep = np.isin(idx, _best_source(rec, idx))
    return arr[keep], idx[keep]


def _cov(arr, name: str, k: int):
    c = arr[name]
    if c.ndim != 2 or c.shape[1] <= k:
        return None
    v = c[:, k].astype(np.float64)
    first = c[:, 0].astype(np.float64)
    v = np.where(np.isfinite(first) & (v > 0), np.sqrt(np.abs(v)), np.nan)
    return v if np.isfinite(v).any() else None


def _mocap(rec, vmask, out) -> None:
    arr, idx = _decode_any(rec, ATT_POS_MOCAP)
    if len(arr):
        notes = ["alt_m = -z (ATT_POS_MOCAP, NED)"]
        t = _times(rec, idx, vmask, arr, out, "time_usec", 1e-6, notes)
        cols = {"alt_m": -arr["z"].astype(np.float64)}
        sd = _cov(arr, "covariance", 11)
        if sd is not None:
            cols["alt_std_m"] = sd
        _add(out, "mocap", 0, "ATT_POS_MOCAP", idx, t, cols, notes)
    arr, idx = _decode_any(rec, ODOMETRY)
    if len(arr):
        et = arr["estimator_type"].astype(np.int64)
        own = vmask[idx]
        ext = ~own | np.isin(et, ESTIMATOR_EXTERNAL)
        arr, idx, et = arr[ext], idx[ext], et[ext]
        if len(arr):
            mocap = np.median(et) == ESTIMATOR_MOCAP
            up = np.isin(arr["frame_id"].astype(np.int64), UP_FRAMES)
            z = arr["z"].astype(np.float64)
            notes = ["alt_m = -z (NED/FRD frames; +z in ENU/FLU)"]
            t = _times(rec, idx, vmask, arr, out, "time_usec", 1e-6, notes)
            cols = {"alt_m": np.where(up, z, -z)}
            sd = _cov(arr, "pose_covariance", 11)
            if sd is not None:
                cols["alt_std_m"] = sd
            _add(out, "mocap", 1, "ODOMETRY (mocap)" if mocap else "ODOMETRY (vision)", idx, t,
                    cols, notes)
    arr, idx = _decode_any(rec, VISION_POSITION_ESTIMATE)
    if len(arr):
        notes = ["alt_m = -z (VISION_POSITION_ESTIMATE, NED)"]
        t = _times(rec, idx, vmask, arr, out, None, 1e-6, notes)
        cols = {"alt_m": -arr["z"].astype(np.float64)}
        sd = _cov(arr, "covariance", 11)
        if sd is not None:
            cols["alt_std_m"] = sd
        _add(out, "mocap", 10, "VISION_POSITION_ESTIMATE", idx, t, cols, notes)
    if out.fs.all("mocap"):
        out.fs.primary["mocap"] = min(s.instance for s in out.fs.all("mocap"))


def _range(rec, same_sys, vmask, out) -> None:
    arr, idx = rec.decode(DISTANCE_SENSOR, same_sys)
    if len(arr) == 0:
        return
    sid = arr["id"].astype(np.int64)
    for k, i in enumerate(np.unique(sid)[:4]):
        m = sid == i
        a, ix = arr[m], idx[m]
        notes = ["dist_m = current_distance (cm -> m)"]
        t = _times(rec, ix, vmask, a, out, "time_boot_ms", 1e-3, notes)
        q = a["signal_quality"].astype(np.float64)
        q = np.where(q == 0, np.nan, np.where(q == 1, 0.0, q))
        _add(out, "range", k, f"DISTANCE_SENSOR[{int(i)}]", ix, t,
                {"dist_m": a["current_distance"] * 0.01, "min_m": a["min_distance"] * 0.01,
                 "max_m": a["max_distance"] * 0.01, "quality": q,
                 "orient": a["orientation"].astype(np.float64)}, notes)


def _thrust(rec, vmask, out, params: dict) -> None:
    arr, idx = rec.decode(VFR_HUD, vmask)
    if len(arr):
        notes = ["thrust_norm = VFR_HUD.throttle / 100"]
        t = _times(rec, idx, vmask, arr, out, None, 1.0, notes)
        _add(out, "thrust", 0, "VFR_HUD.throttle", idx, t,
                {"thrust_norm": arr["throttle"].astype(np.float64) * 0.01}, notes)
        return
    arr, idx = rec.decode(SERVO_OUTPUT_RAW, vmask)
    if len(arr) == 0:
        return
    port0 = arr["port"] == 0
    arr, idx = arr[port0], idx[port0]
    if len(arr) == 0:
        return
    funcs = {i: params.get(f"SERVO{i}_FUNCTION") for i in range(1, 17)}
    motors = [i for i, f in funcs.items() if f is not None and int(f) in MOTOR_FUNCTIONS]
    if not motors:
        motors = [3] if out.fs.meta.get("vehicle") in ("fixed_wing",) else [1, 2, 3, 4]
    lo, hi = params.get("MOT_PWM_MIN") or 0.0, params.get("MOT_PWM_MAX") or 0.0
    if not (hi > lo > 0):
        lo, hi = 1000.0, 2000.0
    pwm = np.column_stack([arr[f"servo{i}_raw"].astype(np.float64) for i in motors])
    ok = (pwm > 0).all(axis=1)
    v = np.where(ok, (pwm.mean(axis=1) - lo) / (hi - lo), np.nan)
    notes = [f"thrust_norm: mean of servo {', '.join(map(str, motors))} outputs, "
             f"({lo:.0f}..{hi:.0f} us) -> 0..1"]
    t = _times(rec, idx, vmask, arr, out, "time_usec", 1e-6, notes)
    _add(out, "thrust", 1, "SERVO_OUTPUT_RAW", idx, t, {"thrust_norm": v}, notes)


def _airspeed(rec, vmask, out) -> None:
    hb, hidx = rec.decode(HEARTBEAT, vmask)
    if len(hb) == 0 or not np.isin(hb["type"].astype(np.int64), WINGED_TYPES).any():
        return
    arr, idx = rec.decode(VFR_HUD, vmask)
    if len(arr):
        notes = ["airspeed_mps = VFR_HUD.airspeed (a winged vehicle): the equivalent airspeed "
                 "(ArduPilot's)"]
        t = _times(rec, idx, vmask, arr, out, None, 1.0, notes)
        _add(out, "airspeed", 0, "VFR_HUD.airspeed", idx, t,
                {"airspeed_mps": arr["airspeed"].astype(np.float64)}, notes)


def _velocity(rec, vmask, out) -> None:
    arr, idx = rec.decode(LOCAL_POSITION_NED, vmask)
    if len(arr):
        _add(out, "velocity", 0, "LOCAL_POSITION_NED", idx, arr["time_boot_ms"] * 1e-3,
                {"vn_mps": arr["vx"], "ve_mps": arr["vy"], "vd_mps": arr["vz"]},
                ["vx, vy, vz (NED)"])
        return
    arr, idx = rec.decode(GLOBAL_POSITION_INT, vmask)
    if len(arr):
        _add(out, "velocity", 1, "GLOBAL_POSITION_INT", idx, arr["time_boot_ms"] * 1e-3,
                {"vn_mps": arr["vx"] * 0.01, "ve_mps": arr["vy"] * 0.01,
                 "vd_mps": arr["vz"] * 0.01}, ["vx, vy, vz cm/s (NED) -> m/s"])


def _wind(rec, vmask, out) -> None:
    arr, idx = rec.decode(WIND, vmask)
    if len(arr) == 0:
        return
    frm = np.deg2rad(arr["direction"].astype(np.float64))     # where it comes from
    spd = arr["speed"].astype(np.float64)
    notes = ["WIND: direction (from, deg) and speed -> the NED vector it blows towards"]
    t = _times(rec, idx, vmask, arr, out, None, 1.0, notes)
    _add(out, "wind", 0, "WIND", idx, t,
            {"wn_mps": -spd * np.cos(frm), "we_mps": -spd * np.sin(frm),
             "wd_mps": -arr["speed_z"].astype(np.float64)}, notes)


def _state(rec, vmask, out) -> None:
    hb, idx = rec.decode(HEARTBEAT, vmask)
    if len(hb):
        notes = ["armed = HEARTBEAT.base_mode & MAV_MODE_FLAG_SAFETY_ARMED"]
        t = _times(rec, idx, vmask, hb, out, None, 1.0, notes)
        a = ((hb["base_mode"].astype(np.int64) & MAV_MODE_FLAG_SAFETY_ARMED) > 0)
        _add(out, "state", 0, "HEARTBEAT", idx, t,
                {"armed": a.astype(np.float64), "landed": np.full(len(a), np.nan)}, notes)
    ex, idx = rec.decode(EXTENDED_SYS_STATE, vmask)
    if len(ex):
        ls = ex["landed_state"].astype(np.int64)
        notes = ["landed = EXTENDED_SYS_STATE.landed_state == ON_GROUND"]
        t = _times(rec, idx, vmask, ex, out, None, 1.0, notes)
        _add(out, "state", 1, "EXTENDED_SYS_STATE", idx, t,
                {"armed": np.full(len(ls), np.nan),
                 "landed": np.where(ls == 0, np.nan, (ls == LANDED_ON_GROUND).astype(float))},
                notes)
