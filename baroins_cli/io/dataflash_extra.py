"""ArduPilot DataFlash: references, the inputs of the baro's physics terms and the state.

Messages -> streams (series.py kinds):

=========== ========= =========================================================================
message     kind      conversion
=========== ========= =========================================================================
VISP        mocap 10  alt_m = -PZ (NED, down); the time is CTimeMS (the sample's own time on the
                      autopilot clock) where it is within 2 s of TimeUS, else TimeUS; alt_std_m
                      = PErr; position resets (Rst) noted
VISO        mocap 20  the position deltas PosDX..Z (body axes) rotated to down by ATT and
                      summed: visual odometry, a drifting height
RFND        range     Dist (m; ``C`` formats cm / 100 as pymavlink), Stat (4 = good: else
                      quality 0), Orient, Quality (-1 unknown -> NaN); 3.x ``Dist1``/``Dist2``
                      (instances 0/1, down); min/max from RNGFND1_MIN/MAX (m) or *_MIN_CM (cm)
MOTB        thrust 0  ThrOut (0..1)
CTUN        thrust 1  ThO (Copter >= 3.4, 0..1) or ThrOut (Copter 3.2-3.3: 0..1000; Plane: %):
                      the scale from the values (max <= 1.5: as is; <= 110: / 100; else / 1000)
RCOU        thrust 2  the motor channels (SERVOn_FUNCTION 33-40, else 1-4 on a copter; the
                      throttle channel 3 on a plane) normalised with MOT_PWM_MIN/MAX, else
                      SERVOn/RC3 MIN/MAX
ARSP        airspeed  Airspeed (m/s) where U (in use) is set; instance from I
XKF1/NKF1/  velocity  VN, VE, VD of the primary core (the onboard estimate's); without an
EKF1                  EKF, GPS Spd and GCrs (ground speed and course) and VZ (3D fixes)
XKF2/NKF2/  wind      VWN, VWE of core 0
EKF2
EV, ARM     state     EV ids ARMED 10, DISARMED 11, AUTO_ARMED 15, LAND_COMPLETE 18,
                      NOT_LANDED 28 (LAND_COMPLETE_MAYBE 17 is not landed yet); ARM.ArmState;
                      before the first event the opposite of its change; a 2014 EV without a
                      time field takes the time of the last timed record before it
=========== ========= =========================================================================
"""
from __future__ import annotations

import numpy as np

#: ArduPilot LogEvent ids (libraries/AP_Logger/AP_Logger.h, LogEvent)
EV_ARMED, EV_DISARMED, EV_AUTO_ARMED = 10, 11, 15
EV_LAND_COMPLETE, EV_NOT_LANDED = 18, 28
#: RangeFinder::Status Good
RFND_GOOD = 4
#: SERVOn_FUNCTION values of motors 1-8, and of the throttle (planes)
MOTOR_FUNCTIONS = tuple(range(33, 41))
THROTTLE_FUNCTION = 70
#: a VISP corrected time further than this from its TimeUS is not trusted (s)
CTIME_MAX_S = 2.0


def read_extra(b) -> None:
    """Every stream of the table above the log has and the options want (``b``: the
    DataFlash reader's _Builder, after its own kinds)."""
    opt = b.opt
    for kind, read in (("mocap", _vision), ("range", _range), ("thrust", _thrust),
                       ("airspeed", _airspeed), ("velocity", _velocity), ("wind", _wind),
                       ("state", _state)):
        if opt.wants(kind):
            read(b)


def _col(names, blk, c):
    return blk[names.index(c)] if c in names else None


def _vision(b) -> None:
    parts, names, _ = b._blocks("VISP", ["CTimeMS", "PZ", "PErr", "Rst"], ["PZ"], inst_cols=())
    for key, blk, n in parts[:1]:
        ok = np.ones(n, bool)
        t = blk[0]
        ct = _col(names, blk, "CTimeMS")
        how = "TimeUS (when the autopilot logged it)"
        if ct is not None:
            cts = ct * 1e-3
            good = np.isfinite(cts) & (cts > 0) & (np.abs(cts - t) <= CTIME_MAX_S)
            if good.mean() > 0.5:
                t[good] = cts[good]
                how = "CTimeMS (the sample's own time on the autopilot clock)"
        pz = blk[names.index("PZ")]
        b._check(ok, pz, 50_000.0)
        np.negative(pz, out=pz)
        notes = ["alt_m = -VISP.PZ (height in the vision frame, NED z down)", f"time: {how}"]
        rst = _col(names, blk, "Rst")
        if rst is not None and np.isfinite(rst).all() and np.ptp(rst) > 0:
            notes.append(f"{int(np.count_nonzero(np.diff(rst)))} position reset(s) (VISP.Rst)")
        floats = {}
        pe = _col(names, blk, "PErr")
        if pe is not None:
            floats["alt_std_m"] = np.where(pe > 0, pe, np.nan)
        b._emit("mocap", 10, "VISP", np.vstack([t, pz]), ["t", "alt_m"], ok, notes=notes,
                floats=floats)
    _viso(b)


def _viso(b) -> None:
    """VISO position deltas rotated to NED down with the attitude, summed (a height that
    drifts: visual odometry)."""
    parts, names, _ = b._blocks("VISO", ["PosDX", "PosDY", "PosDZ"], ["PosDX", "PosDY", "PosDZ"],
                                inst_cols=())
    att = b.fs.get("attitude")
    if not parts or att is None or len(att) < 2:
        return
    key, blk, n = parts[0]
    t = blk[0]
    ta = att.t_s
    r = np.interp(t, ta, att.column("roll_rad"))
    p = np.interp(t, ta, att.column("pitch_rad"))
    dz = (-np.sin(p) * blk[1] + np.sin(r) * np.cos(p) * blk[2] + np.cos(r) * np.cos(p) * blk[3])
    ok = np.isfinite(dz) & (np.abs(dz) < 100.0)
    alt = -np.cumsum(np.where(ok, dz, 0.0))
    b._emit("mocap", 20, "VISO", np.vstack([t, alt]), ["t", "alt_m"], ok,
            notes=["alt_m: VISO position deltas rotated to down with ATT and summed (visual "
                   "odometry: its height drifts)", "time: TimeUS"])


def _range(b) -> None:
    p = b.params
    cols = b.log.numeric_columns("RFND")
    if "Dist" in cols:
        fmt = b.log.format("RFND")
        cm = fmt is not None and fmt.format[fmt.columns.index("Dist")] in "Hh"
        parts, names, _ = b._blocks("RFND", ["Dist", "Stat", "Orient", "Quality"], ["Dist"],
                                    inst_cols=("Instance", "I"))
        for key, blk, n in parts:
            inst = key or 0
            d = blk[names.index("Dist")] * (0.01 if cm else 1.0)
            ok = np.isfinite(d) & (d >= 0) & (d < 1000.0)
            qual = _col(names, blk, "Quality")
            q = np.full(n, np.nan) if qual is None else np.where(qual < 0, np.nan, qual)
            stat = _col(names, blk, "Stat")
            if stat is not None:
                q = np.where(stat != RFND_GOOD, 0.0, q)
            orient = _col(names, blk, "Orient")
            floats = {"quality": q, **_range_limits(p, inst, n)}
            if orient is not None:
                floats["orient"] = orient
            b._emit("range", inst, b._origin("RFND", key), np.vstack([blk[0], d]),
                    ["t", "dist_m"], ok, floats=floats,
                    notes=["dist_m = RFND.Dist" + (" (cm / 100)" if cm else " (m)")])
        return
    for j, c in enumerate(("Dist1", "Dist2")):
        if c not in cols:
            continue
        parts, names, _ = b._blocks("RFND", [c], [c], inst_cols=())
        for key, blk, n in parts[:1]:
            d = blk[1]
            ok = np.isfinite(d) & (d >= 0) & (d < 1000.0)
            b._emit("range", j, f"RFND.{c}", blk, ["t", "dist_m"], ok,
                    floats=_range_limits(p, j, n), notes=[f"dist_m = RFND.{c} (m)"])


def _range_limits(p: dict, inst: int, n: int) -> dict:
    """min_m / max_m columns of rangefinder ``inst`` (0-based) from the parameters."""
    out = {}
    for which, col in (("MIN", "min_m"), ("MAX", "max_m")):
        for key, scale in ((f"RNGFND{inst + 1}_{which}", 1.0),
                           (f"RNGFND{inst + 1}_{which}_CM", 0.01),
                           ((f"RNGFND_{which}_CM", 0.01) if inst == 0 else (None, 0))):
            v = p.get(key) if key else None
            if v is not None and np.isfinite(v) and v > 0:
                out[col] = np.full(n, float(v) * scale)
                break
    return out


def _thrust(b) -> None:
    parts, names, _ = b._blocks("MOTB", ["ThrOut"], ["ThrOut"], inst_cols=())
    for key, blk, n in parts[:1]:
        ok = np.isfinite(blk[1])
        b._emit("thrust", 0, "MOTB.ThrOut", blk, ["t", "thrust_norm"], ok,
                notes=["thrust_norm = MOTB.ThrOut (the motors' throttle, 0..1)"])
    for col in ("ThO", "ThrOut"):
        parts, names, _ = b._blocks("CTUN", [col], [col], inst_cols=())
        if not parts:
            continue
        key, blk, n = parts[0]
        v = blk[1]
        ok = np.isfinite(v)
        top = float(np.max(np.abs(v[ok]))) if ok.any() else 0.0
        scale, why = (1.0, "0..1") if top <= 1.5 else ((0.01, "per cent") if top <= 110.0
                                                       else (0.001, "per mille"))
        blk[1] *= scale
        b._emit("thrust", 1, f"CTUN.{col}", blk, ["t", "thrust_norm"], ok,
                notes=[f"thrust_norm = CTUN.{col} ({why}, from its range)"])
        break
    if not b.fs.all("thrust"):
        _rcou(b)
    th = b.fs.all("thrust")
    if th:
        b.fs.primary["thrust"] = min(s.instance for s in th)


def _rcou(b) -> None:
    """The mean motor output from RCOU, normalised by the PWM range of the parameters."""
    p = b.params
    cols = b.log.numeric_columns("RCOU")
    if not cols:
        return
    prefix = "C" if "C1" in cols else "Ch"
    funcs = {i: p.get(f"SERVO{i}_FUNCTION") for i in range(1, 17)}
    motors = [i for i, f in funcs.items() if f is not None and int(f) in MOTOR_FUNCTIONS]
    plane = b.fs.meta.get("vehicle") == "plane"
    if not motors:
        thr = [i for i, f in funcs.items() if f is not None and int(f) == THROTTLE_FUNCTION]
        motors = thr or ([3] if plane else [1, 2, 3, 4])
    chans = [f"{prefix}{i}" for i in motors if f"{prefix}{i}" in cols]
    if not chans:
        return
    lo, hi = p.get("MOT_PWM_MIN") or 0.0, p.get("MOT_PWM_MAX") or 0.0
    src = "MOT_PWM_MIN/MAX"
    if not (hi > lo > 0):
        i = motors[0]
        lo, hi = p.get(f"SERVO{i}_MIN") or p.get("RC3_MIN") or 0.0, \
            p.get(f"SERVO{i}_MAX") or p.get("RC3_MAX") or 0.0
        src = f"SERVO{i}_MIN/MAX" if p.get(f"SERVO{i}_MIN") else "RC3_MIN/MAX"
    if not (hi > lo > 0):
        lo, hi, src = 1000.0, 2000.0, "1000-2000 us (no PWM range in the parameters)"
    parts, names, _ = b._blocks("RCOU", chans, chans, inst_cols=())
    for key, blk, n in parts[:1]:
        pwm = blk[1:]
        ok = np.isfinite(pwm).all(axis=0) & (pwm > 0).all(axis=0)
        v = (np.mean(pwm, axis=0) - lo) / (hi - lo)
        b._emit("thrust", 2, "RCOU", np.vstack([blk[0], v]), ["t", "thrust_norm"], ok,
                notes=[f"thrust_norm: mean of RCOU {', '.join(chans)} normalised by {src}"])


def _airspeed(b) -> None:
    parts, names, _ = b._blocks("ARSP", ["Airspeed", "U"], ["Airspeed"], inst_cols=("I",))
    for key, blk, n in parts:
        ok = np.isfinite(blk[1]) & (np.abs(blk[1]) < 300.0)
        use = _col(names, blk, "U")
        if use is not None:
            ok &= use > 0
        if not ok.any():
            continue
        b._emit("airspeed", key or 0, b._origin("ARSP", key), blk, ["t", "airspeed_mps"], ok,
                member=ok, notes=["airspeed_mps = ARSP.Airspeed where in use (U): the "
                                  "equivalent airspeed"])


def _velocity(b) -> None:
    onb = b.fs.get("onboard")
    core = None if onb is None else onb.instance % 10
    for msg in ("XKF1", "NKF1", "EKF1"):
        parts, names, _ = b._blocks(msg, ["VN", "VE", "VD"], ["VN", "VE", "VD"], inst_cols=("C",))
        if not parts:
            continue
        pick = next((p for p in parts if (p[0] or 0) == (core or 0)), parts[0])
        key, blk, n = pick
        ok = np.ones(n, bool)
        for j in (1, 2, 3):
            b._check(ok, blk[j], 1000.0)
        b._emit("velocity", 0, b._origin(msg, key), blk, ["t", "vn_mps", "ve_mps", "vd_mps"], ok,
                notes=[f"{msg}.VN, VE, VD (NED, the EKF's)"])
        return
    # no EKF: the GPS's ground speed and course, and its VZ (down)
    parts, names, _ = b._blocks("GPS", ["Spd", "GCrs", "VZ", "Status"], ["Spd", "GCrs", "VZ"],
                                inst_cols=("I",))
    for key, blk, n in parts[:1]:
        spd, crs, vz = blk[1], np.deg2rad(blk[2]), blk[3]
        ok = np.isfinite(spd) & np.isfinite(crs) & (np.abs(spd) < 1000.0)
        b._check(ok, vz, 1000.0)
        st = _col(names, blk, "Status")
        fix = np.ones(n, bool) if st is None else st >= 3
        out = np.vstack([blk[0], spd * np.cos(crs), spd * np.sin(crs), vz])
        b._emit("velocity", 1, b._origin("GPS", key), out, ["t", "vn_mps", "ve_mps", "vd_mps"],
                ok, member=fix, notes=["GPS Spd, GCrs, VZ (no EKF in the log): NED velocity"])


def _wind(b) -> None:
    for msg in ("XKF2", "NKF2", "EKF2"):
        parts, names, _ = b._blocks(msg, ["VWN", "VWE"], ["VWN", "VWE"], inst_cols=("C",))
        if not parts:
            continue
        key, blk, n = parts[0]
        ok = np.ones(n, bool)
        for j in (1, 2):
            b._check(ok, blk[j], 200.0)
        b._emit("wind", 0, b._origin(msg, key), blk, ["t", "wn_mps", "we_mps"], ok,
                notes=[f"{msg}.VWN, VWE (the EKF's wind, NED)"])
        return


def _clock_records(b):
    """(file offsets, times s) of the most frequent timed message (IMU, ATT, BARO, GPS), sorted
    by offset; None without one."""
    for ref in ("IMU", "ATT", "BARO", "GPS"):
        cols = b.log.numeric_columns(ref)
        tcol = "T" if ref == "GPS" and "T" in cols else next(
            (c for c in ("TimeUS", "TimeMS") if c in cols), None)
        if tcol is None:
            continue
        parts = b.log.blocks(ref, [tcol])
        if not parts:
            continue
        scale = 1e-6 if tcol == "TimeUS" else 1e-3
        tt = np.concatenate([blk[0] for _, blk, _ in parts]) * scale
        oo = np.concatenate([o for _, _, o in parts])
        o = np.argsort(oo, kind="stable")
        return oo[o], tt[o]
    return None


def _event_times(b, msg: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(times s, ids) of EV records; a record without a time field gets the time of the
    last timed record before it in the file (IMU, ATT, BARO or GPS)."""
    tab = b.log.decode(msg, None)
    if not tab or "Id" not in tab:
        return None
    ids = np.asarray(tab["Id"], float)
    for tcol, scale in (("TimeUS", 1e-6), ("TimeMS", 1e-3)):
        if tcol in tab:
            return np.asarray(tab[tcol], float) * scale, ids
    clock = _clock_records(b)
    if clock is None:
        return None
    oo, tt = clock
    k = np.searchsorted(oo, np.asarray(tab["_offset"], np.int64), side="right") - 1
    return np.where(k >= 0, tt[np.clip(k, 0, None)], np.nan), ids


def _state(b) -> None:
    ev = _event_times(b, "EV")
    arm = b.log.decode("ARM", ["TimeUS", "ArmState"]) if b.log.count("ARM") else {}
    t_parts, a_parts, l_parts = [], [], []
    if ev is not None:
        t, ids = ev
        a = np.where(np.isin(ids, (EV_ARMED, EV_AUTO_ARMED)), 1.0,
                     np.where(ids == EV_DISARMED, 0.0, np.nan))
        ld = np.where(ids == EV_LAND_COMPLETE, 1.0, np.where(ids == EV_NOT_LANDED, 0.0, np.nan))
        t_parts.append(t), a_parts.append(a), l_parts.append(ld)
    if arm and "TimeUS" in arm and "ArmState" in arm:
        t = np.asarray(arm["TimeUS"], float) * 1e-6
        t_parts.append(t)
        a_parts.append((np.asarray(arm["ArmState"], float) > 0).astype(float))
        l_parts.append(np.full(len(t), np.nan))
    if not t_parts:
        return
    t = np.concatenate(t_parts)
    a = np.concatenate(a_parts)
    ld = np.concatenate(l_parts)
    ok = np.isfinite(t) & (np.isfinite(a) | np.isfinite(ld))
    t, a, ld = t[ok], a[ok], ld[ok]
    if len(t) == 0:
        return
    o = np.argsort(t, kind="stable")
    t, a, ld = t[o], a[o], ld[o]
    t0 = _first_time(b)
    lead = bool(np.isfinite(t0) and t0 < t[0])       # the log starts before the first event
    cols = {}
    for name, v in (("armed", a), ("landed", ld)):
        if not np.isfinite(v).any():
            cols[name] = np.full(len(t) + lead, np.nan)
            continue
        first = v[np.isfinite(v)][0]
        # before the first change: its opposite (an event at the log's first sample states
        # the state it starts in)
        filled = _ffill(np.r_[1.0 - first, v])
        cols[name] = filled if lead else filled[1:]
    tt = np.r_[t0, t] if lead else t
    b.fs.add(_stream("state", 0, "EV" + (" + ARM" if arm else ""), tt, cols,
                     ["armed / landed from the EV events (ARMED 10, DISARMED 11, "
                      "LAND_COMPLETE 18, NOT_LANDED 28)" + (" and ARM.ArmState" if arm else "")
                      + "; before the first change, its opposite"]))


def _ffill(v: np.ndarray) -> np.ndarray:
    idx = np.where(np.isfinite(v), np.arange(len(v)), 0)
    np.maximum.accumulate(idx, out=idx)
    return v[idx]


def _first_time(b) -> float:
    clock = _clock_records(b)
    return float(np.nanmin(clock[1])) if clock is not None and len(clock[1]) else float("nan")


def _stream(kind, inst, origin, t, cols, notes):
    from ..series import Stream

    return Stream(kind=kind, instance=inst, origin=origin, data={"t_s": t, **cols}, notes=notes)
