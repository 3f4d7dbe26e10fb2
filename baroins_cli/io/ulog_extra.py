"""PX4 ULog: references, the inputs of the baro's physics terms and the vehicle's state.

Topics -> streams (series.py kinds; ``timestamp_sample``, the measurement's own time, where
the topic has it, else ``timestamp``):

==================================== ======== ===============================================
topic                                kind     conversion
==================================== ======== ===============================================
vehicle_mocap_odometry               mocap 0  alt_m = -z (``position[2]`` in PX4 >= 1.14),
vehicle_visual_odometry              mocap 10 NED/FRD frames only; alt_std_m from the z
estimator_visual_odometry_aligned[i] mocap    variance (pose_covariance[11] or
                                     20+i     position_variance[2]; 0: unknown)
distance_sensor[i]                   range i  current_distance, min/max_distance (m),
                                              signal_quality (-1 unknown -> NaN), orientation
actuator_motors                      thrust 0 mean of the motors' control[0..11] (0..1)
vehicle_thrust_setpoint[i]           thrust   instance 0 (multicopter): -xyz[2];
                                     1+i      a fixed-wing instance: xyz[0]
actuator_controls_0                  thrust 5 control[3] (throttle), PX4 before 1.14
airspeed_validated                   airspeed true_airspeed_m_s where a sensor is selected
airspeed[i]                          airspeed true_airspeed_m_s (instance 10+i)
vehicle_local_position               velocity vx, vy, vz (NED) where valid; else the GPS's
                                              vel_n/e/d_m_s (3D fixes)
wind / wind_estimate                 wind     windspeed_north, windspeed_east
vehicle_land_detected                state    landed
actuator_armed / vehicle_status      state    armed (vehicle_status: arming_state == 2)
==================================== ======== ===============================================
"""
from __future__ import annotations

import numpy as np

VISION_TOPICS = ("vehicle_mocap_odometry", "vehicle_visual_odometry",
                 "estimator_visual_odometry_aligned")
EXTRA_TOPICS = VISION_TOPICS + (
    "distance_sensor", "actuator_motors", "vehicle_thrust_setpoint", "actuator_controls_0",
    "airspeed_validated", "airspeed", "wind", "wind_estimate", "vehicle_land_detected",
    "actuator_armed", "vehicle_status")
_VISION_BASE = {"vehicle_mocap_odometry": 0, "vehicle_visual_odometry": 10,
                "estimator_visual_odometry_aligned": 20}
#: vehicle_odometry frames whose z points down (PX4 <= 1.13 local_frame: NED 0, FRD 1;
#: >= 1.14 pose_frame: NED 1, FRD 2)
_DOWN_FRAMES = {"local_frame": (0, 1), "pose_frame": (1, 2)}
ARMING_STATE_ARMED = 2


#: the ULog reader's helpers (io/ulog.py hands them over: it imports this module, so this
#: one does not import it): _add(fs, kind, instance, origin, t_us, cols, notes) and
#: _field(topic data, name)
_add = _field = None


def read_extra(fs, topics: dict, ulog, options, add, field) -> None:
    """Every stream of this module's table the log has (as ``options`` wants), and the
    log's parameters in ``fs.meta["params"]``; ``add`` and ``field``: the reader's stream
    builder and numeric-field getter."""
    global _add, _field
    _add, _field = add, field
    try:
        params = {str(k): float(v) for k, v in ulog.initial_parameters.items()
                  if isinstance(v, (int, float, np.integer, np.floating))}
    except (AttributeError, TypeError, ValueError):
        params = {}
    if params:
        fs.meta["params"] = params
    for kind, read in (("mocap", _vision), ("range", _range), ("thrust", _thrust),
                       ("airspeed", _airspeed), ("velocity", _velocity), ("wind", _wind),
                       ("state", _state)):
        if options.wants(kind):
            read(fs, topics)


def _time(d):
    """(times in us, how): timestamp_sample where the topic has it, else timestamp."""
    ts = _field(d, "timestamp_sample")
    if ts is not None and np.asarray(ts).dtype.kind in "iu" and (np.asarray(ts) > 0).any():
        return ts, "timestamp_sample (the measurement's own time)"
    return d.data["timestamp"], "timestamp"


def _vision(fs, topics: dict) -> None:
    for topic in VISION_TOPICS:
        for d in topics.get(topic, []):
            z = _field(d, "z")
            var = _field(d, "pose_covariance[11]")
            frame_key = "local_frame"
            if z is None:
                z = _field(d, "position[2]")
                var = _field(d, "position_variance[2]")
                frame_key = "pose_frame"
            if z is None:
                continue
            z = np.asarray(z, np.float64)
            notes = []
            frame = _field(d, frame_key)
            if frame is not None:
                good = np.isin(np.asarray(frame), _DOWN_FRAMES[frame_key])
                if not good.any():
                    fs.meta.setdefault("notes", []).append(
                        f"{topic}[{d.multi_id}]: frame {int(np.median(frame))} is not NED/FRD "
                        f"(z not down): not used")
                    continue
                z = np.where(good, z, np.nan)
            t, how = _time(d)
            cols = {"alt_m": -z}
            if var is not None:
                v = np.asarray(var, np.float64)
                sd = np.where(v > 0, np.sqrt(np.abs(v)), np.nan)
                if np.isfinite(sd).any():
                    cols["alt_std_m"] = sd
            notes.append(f"alt_m = -z ({topic}: height in the external frame, NED z down)")
            notes.append(f"time: {how}")
            _add(fs, "mocap", _VISION_BASE[topic] + d.multi_id, f"{topic}[{d.multi_id}]", t,
                 cols, notes)
    if fs.all("mocap"):
        fs.primary["mocap"] = min(s.instance for s in fs.all("mocap"))


def _range(fs, topics: dict) -> None:
    for d in topics.get("distance_sensor", []):
        dist = _field(d, "current_distance")
        if dist is None:
            continue
        cols = {"dist_m": dist}
        for src, dst in (("min_distance", "min_m"), ("max_distance", "max_m"),
                         ("orientation", "orient")):
            v = _field(d, src)
            if v is not None:
                cols[dst] = v
        q = _field(d, "signal_quality")
        if q is not None:
            q = np.asarray(q, np.float64)
            cols["quality"] = np.where(q < 0, np.nan, q)       # -1: unknown
        _add(fs, "range", d.multi_id, f"distance_sensor[{d.multi_id}]", d.data["timestamp"],
             cols, ["dist_m = current_distance (m)"])


def _thrust(fs, topics: dict) -> None:
    for d in topics.get("actuator_motors", [])[:1]:
        ctl = [_field(d, f"control[{i}]") for i in range(12)]
        ctl = [np.asarray(c, np.float64) for c in ctl if c is not None]
        if not ctl:
            continue
        m = np.column_stack(ctl)
        used = np.nanmax(np.abs(np.nan_to_num(m)), axis=0) > 0      # motors that ever run
        if not used.any():
            continue
        with np.errstate(invalid="ignore"):
            mean = np.nanmean(m[:, used], axis=1)
        t, _ = _time(d)
        _add(fs, "thrust", 0, "actuator_motors", t, {"thrust_norm": mean},
             [f"thrust_norm: mean of the {int(used.sum())} motors' outputs (0..1)"])
    for d in topics.get("vehicle_thrust_setpoint", []):
        xyz = [_field(d, f"xyz[{i}]") for i in range(3)]
        if any(x is None for x in xyz):
            continue
        x, z = np.asarray(xyz[0], np.float64), np.asarray(xyz[2], np.float64)
        mc = np.nanmax(np.abs(np.nan_to_num(z)), initial=0.0) >= np.nanmax(
            np.abs(np.nan_to_num(x)), initial=0.0)
        t, _ = _time(d)
        _add(fs, "thrust", 1 + d.multi_id, f"vehicle_thrust_setpoint[{d.multi_id}]", t,
             {"thrust_norm": -z if mc else x},
             ["thrust_norm = -xyz[2] (multicopter thrust setpoint)" if mc else
              "thrust_norm = xyz[0] (fixed-wing thrust setpoint)"])
    for d in topics.get("actuator_controls_0", [])[:1]:
        c3 = _field(d, "control[3]")
        if c3 is None:
            continue
        t, _ = _time(d)
        _add(fs, "thrust", 5, "actuator_controls_0", t, {"thrust_norm": c3},
             ["thrust_norm = control[3] (the throttle, 0..1)"])
    th = fs.all("thrust")
    if th:
        fs.primary["thrust"] = min(s.instance for s in th)


def _airspeed(fs, topics: dict) -> None:
    for d in topics.get("airspeed_validated", [])[:1]:
        tas = _field(d, "true_airspeed_m_s")
        if tas is None:
            continue
        v = np.asarray(tas, np.float64)
        sel = _field(d, "selected_airspeed_index")
        valid = _field(d, "airspeed_sensor_measurement_valid")
        ok = np.isfinite(v)
        if sel is not None:
            ok &= np.asarray(sel) > 0          # 0: none, -1: ground speed minus the wind
        if valid is not None:
            ok &= np.asarray(valid).astype(bool)
        if not ok.any():
            continue
        _add(fs, "airspeed", 0, "airspeed_validated", d.data["timestamp"],
             {"airspeed_mps": np.where(ok, v, np.nan)},
             ["airspeed_mps = true_airspeed_m_s (a sensor selected)"])
    for d in topics.get("airspeed", []):
        tas = _field(d, "true_airspeed_m_s")
        if tas is None:
            continue
        t, _ = _time(d)
        _add(fs, "airspeed", 10 + d.multi_id, f"airspeed[{d.multi_id}]", t,
             {"airspeed_mps": tas}, ["airspeed_mps = true_airspeed_m_s"])
    a = fs.all("airspeed")
    if a:        # the validated one unless a raw sensor is logged far more often (a profile
        # that logs airspeed_validated at 1 Hz)
        fs.primary["airspeed"] = max(a, key=lambda s: (len(s) > 4 * len(a[0]), -s.instance)
                                     ).instance


def _velocity(fs, topics: dict) -> None:
    for d in topics.get("vehicle_local_position", [])[:1]:
        v = [_field(d, c) for c in ("vx", "vy", "vz")]
        if any(x is None for x in v):
            continue
        v = [np.asarray(x, np.float64) for x in v]
        ok = np.ones(len(v[0]), bool)
        for flag in ("v_xy_valid", "v_z_valid"):
            f = _field(d, flag)
            if f is not None:
                ok &= np.asarray(f).astype(bool)
        if not ok.any():
            continue
        _add(fs, "velocity", 0, f"vehicle_local_position[{d.multi_id}]", d.data["timestamp"],
             {"vn_mps": np.where(ok, v[0], np.nan), "ve_mps": np.where(ok, v[1], np.nan),
              "vd_mps": np.where(ok, v[2], np.nan)}, ["vx, vy, vz (NED, the EKF's)"])
    if fs.all("velocity"):
        return
    for topic in ("vehicle_gps_position", "sensor_gps"):     # no estimate: the GPS's
        for d in topics.get(topic, [])[:1]:
            v = [_field(d, c) for c in ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s")]
            if any(x is None for x in v):
                continue
            fix = _field(d, "fix_type")
            ok = np.ones(len(v[0]), bool) if fix is None else np.asarray(fix) >= 3
            _add(fs, "velocity", 1, f"{topic}[{d.multi_id}]", d.data["timestamp"],
                 {c: np.where(ok, np.asarray(x, np.float64), np.nan)
                  for c, x in zip(("vn_mps", "ve_mps", "vd_mps"), v)},
                 ["vel_n/e/d_m_s (the GPS's, no vehicle_local_position)"])
            return


def _wind(fs, topics: dict) -> None:
    for topic in ("wind", "wind_estimate"):
        for d in topics.get(topic, [])[:1]:
            wn, we = _field(d, "windspeed_north"), _field(d, "windspeed_east")
            if wn is None or we is None:
                continue
            _add(fs, "wind", 0, f"{topic}[{d.multi_id}]", d.data["timestamp"],
                 {"wn_mps": wn, "we_mps": we}, ["windspeed_north, windspeed_east (NED)"])
            return


def _state(fs, topics: dict) -> None:
    for d in topics.get("vehicle_land_detected", [])[:1]:
        landed = _field(d, "landed")
        if landed is not None:
            _add(fs, "state", 0, "vehicle_land_detected", d.data["timestamp"],
                 {"armed": np.full(len(landed), np.nan),
                  "landed": np.asarray(landed).astype(np.float64)}, ["landed"])
    armed = None
    for d in topics.get("actuator_armed", [])[:1]:
        a = _field(d, "armed")
        if a is not None:
            armed = (d.data["timestamp"], np.asarray(a).astype(np.float64), "actuator_armed")
    if armed is None:
        for d in topics.get("vehicle_status", [])[:1]:
            a = _field(d, "arming_state")
            if a is not None:
                armed = (d.data["timestamp"],
                         (np.asarray(a) == ARMING_STATE_ARMED).astype(np.float64),
                         "vehicle_status.arming_state")
    if armed is not None:
        t, a, origin = armed
        _add(fs, "state", 1, origin, t, {"armed": a, "landed": np.full(len(a), np.nan)},
             ["armed"])
