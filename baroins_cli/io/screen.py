"""Plausibility screening: one rule set for every reader (DataFlash, tlog, ULog, CSV).

:func:`screen_series` runs on every FlightSeries that :func:`baroins_cli.io.read_log` returns
(and again, once, in :func:`baroins_cli.align.align` for a FlightSeries built another way).
It drops samples whose values are physically impossible and flags accelerometer samples held
at the sensor's range limit; both are counted in the damage report (``Damage.records_rejected``
and one note per stream).

Rules (a sample is one row of a stream; a dropped row is dropped from that stream only):

=============== ==================================================================
column          kept when
=============== ==================================================================
t_s             finite and ``|t| <= 1e11 s`` (every clock a log uses: boot, UNIX)
acc_*_mps2      ``|f| <= 1000 m/s^2`` (about 100 g; no IMU logs beyond +-32 g)
acc_down_mps2   ``|f| <= 1000 m/s^2``
gyr_*_radps     ``|w| <= 100 rad/s``
roll/pitch_rad  ``|a| <= 2 pi`` (loggers write -pi..pi; 2 pi leaves room for wrap)
yaw_rad         ``|a| <= 4 pi``
q_w..q_z        each ``|q| <= 1.5`` and the norm within 0.5 .. 1.5
alt_m, ins_alt  ``|h| <= 50 km`` (baro, ref, truth, onboard, ins)
pressure_pa     ``100 Pa < p < 200 kPa`` (31 km up .. 10 m under water)
temperature_c   ``|T| <= 200`` (a bad temperature drops the sample's temperature only:
                NaN, the altitude is kept)
*vz_mps         ``|v| <= 1000 m/s``
=============== ==================================================================

Non-finite values in an optional column (gyro, temperature, vz) are set to NaN, not dropped;
a NaN in a required column (acc, attitude, alt) drops the row as before (align does).

Baro spikes: a baro sample further from the median of the 11 samples around it than
``100 m + 300 m/s x 5 sample intervals`` is dropped (no aircraft this tool serves climbs
300 m/s; a step -- a real altitude change held for more than 5 samples -- passes).  One bad
pressure or altitude can thus never reach the filter, whatever its value.

Saturation: on each accelerometer axis, samples exactly equal to the axis's largest
(smallest) value are flagged when that extreme is beyond 2 g and reached at least 3 times
(a clipping sensor repeats its full-scale value; a raw int16 limit such as 32767 mg is the
same case).  They stay in the stream; the IMU stream gets a boolean column
``acc_saturated`` (True: some axis of that sample is at its range limit), and
:class:`~baroins_cli.align.AlignedInputs` carries it as ``acc_saturated`` on its clock.
"""
from __future__ import annotations

import numpy as np

from ..core.gravity import G0_MPS2

MAX_T_S = 1e11
MAX_ACC_MPS2 = 1000.0
MAX_GYR_RADPS = 100.0
MAX_ALT_M = 50_000.0
MAX_VZ_MPS = 1000.0
P_MIN_PA, P_MAX_PA = 100.0, 2.0e5
MAX_TEMP_C = 200.0
#: a saturated extreme must be beyond this (2 g): at rest a sensor reads 1 g
SAT_MIN_MPS2 = 2 * G0_MPS2
SAT_MIN_REPEATS = 3
#: baro spike rule: deviation from the 11-sample running median beyond
#: SPIKE_BASE_M + SPIKE_RATE_MPS * 5 median sample intervals
SPIKE_BASE_M = 100.0
SPIKE_RATE_MPS = 300.0
SPIKE_HALF = 5

ACC_COLS = ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2")
_REQUIRED_LIMITS = {
    "acc_x_mps2": MAX_ACC_MPS2, "acc_y_mps2": MAX_ACC_MPS2, "acc_z_mps2": MAX_ACC_MPS2,
    "acc_down_mps2": MAX_ACC_MPS2,
    "roll_rad": 2 * np.pi, "pitch_rad": 2 * np.pi, "yaw_rad": 4 * np.pi,
    "alt_m": MAX_ALT_M, "ins_alt_m": MAX_ALT_M,
}
_OPTIONAL_LIMITS = {
    "gyr_x_radps": MAX_GYR_RADPS, "gyr_y_radps": MAX_GYR_RADPS, "gyr_z_radps": MAX_GYR_RADPS,
    "vz_mps": MAX_VZ_MPS, "ins_vz_mps": MAX_VZ_MPS, "temperature_c": MAX_TEMP_C,
}
_QUAT = ("q_w", "q_x", "q_y", "q_z")


def _abs_ok(v: np.ndarray, limit: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.abs(v) <= limit          # False for NaN and inf


def screen_stream(s) -> tuple[int, list[str], int]:
    """Screen one Stream in place; (rows dropped, reasons, samples flagged saturated) -- see
    the module docstring."""
    n = len(s)
    if n == 0:
        return 0, [], 0
    cols = {c: s.column(c) for c in s.columns if s.is_numeric(c)}
    t = cols.get("t_s")
    bad = np.zeros(n, bool)
    why: dict[str, int] = {}

    def drop(mask, reason):
        new = mask & ~bad
        k = int(new.sum())
        if k:
            why[reason] = why.get(reason, 0) + k
            bad[:] |= mask

    if t is not None:
        drop(~_abs_ok(t, MAX_T_S), "time not finite or beyond 1e11 s")
    if "pressure_pa" in cols:
        p = cols["pressure_pa"]
        with np.errstate(invalid="ignore"):
            out = np.isfinite(p) & ~((p > P_MIN_PA) & (p < P_MAX_PA)) | np.isinf(p)
        drop(out, f"pressure_pa outside {P_MIN_PA:g}..{P_MAX_PA:g} Pa")
    for c, lim in _REQUIRED_LIMITS.items():
        if c in cols:
            v = cols[c]
            fin = np.isfinite(v)
            # NaN rows are the align's business (a CSV may leave cells empty); inf and
            # out-of-range values are impossible
            drop(fin & ~_abs_ok(v, lim) | np.isinf(v), f"{c} beyond +-{lim:g}")
    if all(q in cols for q in _QUAT):
        q = np.column_stack([cols[c] for c in _QUAT])
        fin = np.isfinite(q).all(axis=1)
        with np.errstate(invalid="ignore", over="ignore"):
            nrm = np.sqrt((q * q).sum(axis=1))
            ok = (np.abs(q) <= 1.5).all(axis=1) & (nrm >= 0.5) & (nrm <= 1.5)
        drop(fin & ~ok | np.isinf(q).any(axis=1), "quaternion norm outside 0.5..1.5")
    if s.kind == "baro" and "alt_m" in cols:
        drop(_baro_spikes(t, cols["alt_m"], bad), "baro spike (far from its neighbours)")
    fixed = {}
    for c, lim in _OPTIONAL_LIMITS.items():
        if c in cols:
            v = cols[c]
            m = np.isfinite(v) & ~_abs_ok(v, lim) | np.isinf(v)
            if m.any():
                v = v.copy()
                v[m] = np.nan
                fixed[c] = v
                why[f"{c} beyond +-{lim:g} set to NaN"] = int(m.sum())
    sat = saturated_mask(cols) if s.kind == "imu" else None
    nb = int(bad.sum())
    if nb or fixed or (sat is not None and sat.any()):
        keep = ~bad
        data = {}
        for c in s.columns:
            v = fixed.get(c)
            if v is None:
                v = _native(s, c)
            data[c] = v[keep] if nb else v
        if sat is not None and sat.any():
            data["acc_saturated"] = sat[keep] if nb else sat
        s.data = data
    reasons = [f"{k} ({v})" for k, v in why.items()]
    n_sat = 0 if sat is None else int(sat[~bad].sum())
    return nb, reasons, n_sat


def _native(s, c):
    """The column with its own dtype (ints stay ints: fix, n_sats)."""
    if s._frame is None:
        return np.asarray(s._cols[c])
    return s._frame[c].to_numpy()


def _baro_spikes(t, alt, already_bad) -> np.ndarray:
    """Mask of isolated baro spikes (see the module docstring)."""
    n = len(alt)
    out = np.zeros(n, bool)
    ok = np.isfinite(alt) & ~already_bad
    if t is not None:
        ok &= np.isfinite(t)
    idx = np.flatnonzero(ok)
    if len(idx) < 2 * SPIKE_HALF + 1:
        return out
    a = alt[idx]
    w = 2 * SPIKE_HALF + 1
    dt = 0.0
    if t is not None:
        d = np.diff(t[idx])
        d = d[d > 0]
        dt = float(np.median(d)) if len(d) else 0.0
    thr = SPIKE_BASE_M + SPIKE_RATE_MPS * SPIKE_HALF * min(dt, 10.0)
    # pad with the median of the first/last w samples (an end value may be a spike itself)
    pad = np.concatenate([np.full(SPIKE_HALF, np.median(a[:w])), a,
                          np.full(SPIKE_HALF, np.median(a[-w:]))])
    win = np.lib.stride_tricks.sliding_window_view(pad, w)
    # a window's median lies within its range: only windows spanning more than thr can hold
    # a spike (most of a flight: none), so the medians are taken there only
    cand = np.flatnonzero(win.max(axis=1) - win.min(axis=1) > thr)
    if len(cand) == 0:
        return out
    med = np.median(win[cand], axis=1)
    far = np.abs(a[cand] - med) > thr
    out[idx[cand[far]]] = True
    return out


def saturated_mask(cols: dict) -> np.ndarray | None:
    """Per-sample True where any accelerometer axis sits at its repeated extreme beyond 2 g."""
    if not all(c in cols for c in ACC_COLS):
        return None
    n = len(cols[ACC_COLS[0]])
    sat = np.zeros(n, bool)
    for c in ACC_COLS:
        v = cols[c]
        lo, hi = np.min(v), np.max(v)
        if not (np.isfinite(lo) and np.isfinite(hi) and -MAX_ACC_MPS2 <= lo and hi <= MAX_ACC_MPS2):
            fin = np.isfinite(v) & (np.abs(v) <= MAX_ACC_MPS2)     # (rows dropped anyway)
            if not fin.any():
                continue
            lo, hi = np.min(v[fin]), np.max(v[fin])
        for ext in (hi, lo):
            if abs(ext) < SAT_MIN_MPS2:
                continue
            m = v == ext
            if int(m.sum()) >= SAT_MIN_REPEATS:
                sat |= m
    return sat


def screen_series(fs) -> None:
    """Screen every stream of fs in place (once); counts into fs.damage."""
    if getattr(fs, "screened", False):
        return
    fs.screened = True
    for s in list(fs.streams):
        nb, reasons, n_sat = screen_stream(s)
        if nb:
            fs.damage.records_rejected += nb
        if reasons:
            txt = "; ".join(reasons)
            s.notes.append(f"screened: {txt}")
            fs.damage.notes.append(f"{s.origin}: implausible values: {txt}")
        if n_sat:
            txt = (f"{n_sat} sample(s) at the accelerometer's range limit (saturated), "
                   f"flagged in acc_saturated")
            s.notes.append(txt)
            fs.damage.notes.append(f"{s.origin}: {txt}")
        if len(s) == 0:
            fs.streams.remove(s)
