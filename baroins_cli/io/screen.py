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
roll/pitch_rad  finite (NaN: the align's business); any size is wrapped into -pi..pi
yaw_rad         optional: wrapped, and set to NaN (the row kept) where not an angle
q_w..q_z        each ``|q| <= 1.5`` and the norm within 0.5 .. 1.5
alt_m, ins_alt  ``|h| <= 50 km`` (baro, ref, truth, onboard, ins)
pressure_pa     ``100 Pa < p < 200 kPa`` (31 km up .. 10 m under water)
temperature_c   ``|T| <= 200`` (a bad temperature drops the sample's temperature only:
                NaN, the altitude is kept)
*vz_mps         ``|v| <= 1000 m/s``
=============== ==================================================================

Non-finite values in an optional column (gyro, temperature, vz, yaw) are set to NaN, not
dropped; a NaN in a required column (acc, roll/pitch, alt) drops the row as before (align does).

Angles: a roll, pitch or yaw of any size is a valid angle (an unwrapped yaw grows by 2 pi a
turn; a yaw logged in degrees or 0..2 pi is still a yaw, and yaw does not enter the vertical
channel at all), so angles are wrapped into -pi..pi, never rejected for their size.  Only a
value beyond ``MAX_ANGLE_RAD`` (1e9 rad, where a double keeps no fraction of a turn worth
having) or infinite is not an angle: such a roll or pitch drops its row, such a yaw becomes
NaN.

Baro and reference spikes: a baro or reference (GPS) sample further from the median of the
11 samples around it than ``100 m + 300 m/s x 5 sample intervals`` is dropped (no aircraft
this tool serves climbs 300 m/s; a step -- a real altitude change held for more than 5
samples -- passes).  One bad pressure or altitude can thus never reach the filter, whatever
its value (smaller reference jumps are the reference-quality gate's).

Lone glitches (a Hampel test against the neighbours): an accelerometer sample in range but
alone far from the samples around it (one -200 m/s^2 in a hover), or an attitude sample alone
far from its neighbours (one roll of 3 rad), moves the fused altitude by metres.  A sample is
such a glitch when it lies further than ``max(HAMPEL_K sigma, floor)`` from the median of
the ``2 HAMPEL_HALF`` samples around it (sigma = 1.4826 x their median absolute deviation;
floor ``HAMPEL_ACC_MPS2`` = 5 g on each accelerometer axis and on acc_down, ``HAMPEL_DOWN``
= 0.5 on each component of the attitude's down vector, i.e. about 30 deg) while every one of
those neighbours lies within half that distance of it: a real impact, launch or landing shows
in several samples and in the samples around it, and is kept.  A real impact lasts 20 ms or
more, so below ``HAMPEL_EVENT_HZ`` (100 Hz) one sample may hold all of it (a 25 Hz log of an
8 g touchdown); there the accelerometer's floor is also the deviation that would change the
velocity by ``HAMPEL_DV_MPS`` (3 m/s, more than a landing's) over one sample interval.  At
100 Hz and above the floor is ``HAMPEL_ACC_FAST_MPS2`` (0.5 g) instead, the sample standing
``HAMPEL_FAST_STANDOUT`` (4) times further from the median than the furthest neighbour.
Below 100 Hz a sample that this fast rule finds is repaired too, unless the log shows the
event elsewhere: another accelerometer or gyro axis of the same sample (``_seen_elsewhere``)
or the baro's vertical speed changing at it by the sample's velocity increment
(``_baro_confirms``).  A lone baro sample (the same test: floor ``HAMPEL_BARO_M``
and 8 times the stream's white noise, standout 4, neighbours on both sides) is dropped.  On
the dev set's logs none is touched (docs/robustness.md).  A glitch is replaced from its neighbours (linear
interpolation; the attitude's roll and pitch unwrapped, a quaternion renormalised), as a
saturated sample is, and counted (``Damage.samples_repaired`` and a note).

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
#: beyond this an angle has no useful fraction of a turn left in a double: not an angle
MAX_ANGLE_RAD = 1e9
ANGLE_COLS = ("roll_rad", "pitch_rad", "yaw_rad")

#: lone-glitch (Hampel) test: half window, sigmas, floors (see the module docstring)
HAMPEL_HALF = 5
HAMPEL_K = 8.0
HAMPEL_ACC_MPS2 = 5 * 9.80665
#: at 100 Hz and above (a real impact spans several samples) the floor of a lone
#: accelerometer glitch is 0.5 g: one sample 1-2 g off in a quiet hover moved the fused RMS
#: by 6-14 % (the poison fuzz); it must still be HAMPEL_K sigma of its neighbours' spread away
#: (0 samples repaired on the dev set, the sample logs and 30 preset flights)
HAMPEL_ACC_FAST_MPS2 = 0.5 * 9.80665
#: ... and it must lie this many times further from its neighbours' median than the furthest
#: of them (a SITL quadplane's transition holds a sample 3 g off among neighbours 1 g apart)
HAMPEL_FAST_STANDOUT = 4.0
HAMPEL_DOWN = 0.5
#: a lone baro altitude this far (and HAMPEL_K sigma) from its neighbours'
#: median, standing HAMPEL_FAST_STANDOUT times further out than the furthest of them, is
#: dropped: one +55 m baro sample (a poison the 300 m/s spike rule lets through) moved the
#: identification and the fused RMS by +7 %
HAMPEL_BARO_M = 5.0
HAMPEL_EVENT_HZ = 95.0       # (100 Hz, with room for a clock's jitter)
HAMPEL_DV_MPS = 3.0
#: below HAMPEL_EVENT_HZ a sample that the fast rule finds alone is kept only when another
#: channel of the same IMU sample shows the event too: further than HAMPEL_OTHER_K sigma of
#: its own neighbours and than its floor (a tumble of log0041 at 25 Hz moved acc_x 4 m/s^2
#: with acc_y 7 m/s^2; a quadplane's transition at 4 Hz moved every axis and the gyro)
HAMPEL_OTHER_K = 4.0
#: ... or when the baro's vertical speed changes at it as its velocity increment says (a
#: touchdown ends a descent; a glitch changes nothing): the baro samples this many seconds
#: either side (_baro_confirms)
HAMPEL_BARO_WINDOW_S = 4.0
#: ... a change the baro resolves: this many sigmas of its fitted speed change
HAMPEL_BARO_RESOLVE = 4.0
HAMPEL_OTHER_ACC_MPS2 = 0.05 * 9.80665
#: ... and, on another accelerometer axis, at least this share of the sample's own deviation
HAMPEL_OTHER_SHARE = 0.25
#: ... on a gyro axis, at least this (11.5 deg/s).  A vibrating airframe's gyro passes 4 sigma
#: of its 10 neighbours often enough to pass for an event; a real knock turns it faster.  In
#: the poison fuzz (seed 14) a 50 Hz IMU's acc_z sample 1 g off was kept because gyr_z stood
#: 0.123 rad/s out, 1.3x its 4 sigma (CSV run 494, RMS -8.7 %), and one 2 g off because acc_x
#: stood 1.03 m/s^2 out, 1/19 of the sample's deviation (CSV run 969, +13.4 %).  The real
#: events of the slow logs show more: 25 Hz plane touchdowns 1.05-1.32 rad/s, a copter's
#: 0.28, a tlog quadplane's 0.67-0.69 rad/s (and acc_y 1/5 of acc_z), log0041's crash acc_x
#: +14.0 m/s^2 with acc_y -11.4 (docs/robustness.md)
HAMPEL_OTHER_GYR_RADPS = 0.2

ACC_COLS = ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2")
GYR_COLS = ("gyr_x_radps", "gyr_y_radps", "gyr_z_radps")
_REQUIRED_LIMITS = {
    "acc_x_mps2": MAX_ACC_MPS2, "acc_y_mps2": MAX_ACC_MPS2, "acc_z_mps2": MAX_ACC_MPS2,
    "acc_down_mps2": MAX_ACC_MPS2,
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


def screen_stream(s, baro=None) -> tuple[int, list[str], int, int]:
    """Screen one Stream in place; (rows dropped, reasons, samples flagged saturated, lone
    glitches repaired) -- see the module docstring.  ``baro``: (t_s, alt_m) of the log's
    screened baro, which judges a slow IMU's lone samples (None: they are kept)."""
    n = len(s)
    if n == 0:
        return 0, [], 0, 0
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
    if s.kind in ("baro", "ref") and "alt_m" in cols:
        # (the reference too: one GPS altitude of 0 or -500 m among 500 m moved the fused
        # altitude's RMS by +30 .. +200 % through the identification: docs/robustness.md)
        drop(_baro_spikes(t, cols["alt_m"], bad), f"{s.kind} spike (far from its neighbours)")
        if s.kind == "baro":
            # (a reference's lone samples are its quality gate's: their reported accuracy)
            drop(_baro_lone(cols["alt_m"], bad), "baro lone sample (Hampel test)")
    fixed = _set_nan_or_wrap(cols, drop, why)
    sat = saturated_mask(cols) if s.kind == "imu" else None
    n_rep = _repair_glitches(s.kind, cols, fixed, bad, sat, baro)
    if n_rep:
        why[f"{n_rep} lone sample(s) far from their neighbours replaced from them "
            f"(Hampel test)"] = n_rep
    nb = int(bad.sum())
    if nb or fixed or (sat is not None and sat.any()):
        s.data = _screened_data(s, fixed, ~bad if nb else None, sat)
    reasons = [f"{k} ({v})" if not k[0].isdigit() else k for k, v in why.items()]
    n_sat = 0 if sat is None else int(sat[~bad].sum())
    return nb, reasons, n_sat, n_rep


def _set_nan_or_wrap(cols: dict, drop, why: dict) -> dict:
    """The columns changed in place of dropping rows: angles wrapped (a yaw that is not an
    angle set to NaN; another angle that is not one drops its rows), optional columns beyond
    their limits set to NaN."""
    fixed = {}
    for c in ANGLE_COLS:
        if c in cols:
            v, n_wrapped, not_angle = wrap_angles(cols[c])
            if not_angle.any():
                if c == "yaw_rad":
                    why[f"yaw_rad not an angle (infinite or beyond {MAX_ANGLE_RAD:g} rad) set "
                        f"to NaN"] = int(not_angle.sum())
                else:
                    drop(not_angle, f"{c} not an angle (infinite or beyond "
                                    f"{MAX_ANGLE_RAD:g} rad)")
            if n_wrapped or not_angle.any():
                fixed[c] = v                  # (wrapping is no damage: no note)
    for c, lim in _OPTIONAL_LIMITS.items():
        if c in cols:
            v = cols[c]
            m = np.isfinite(v) & ~_abs_ok(v, lim) | np.isinf(v)
            if m.any():
                v = v.copy()
                v[m] = np.nan
                fixed[c] = v
                why[f"{c} beyond +-{lim:g} set to NaN"] = int(m.sum())
    return fixed


def _screened_data(s, fixed: dict, keep: np.ndarray | None, sat: np.ndarray | None) -> dict:
    """The stream's columns with the fixed ones replaced, the rows ``keep`` (None: all) and
    the saturation flags when some sample is saturated."""
    data = {}
    for c in s.columns:
        v = fixed.get(c)
        if v is None:
            v = _native(s, c)
        data[c] = v[keep] if keep is not None else v
    if sat is not None and sat.any():
        data["acc_saturated"] = sat[keep] if keep is not None else sat
    return data


def lone_glitches(x: np.ndarray, floor: float, skip: np.ndarray | None = None,
                  quiet_floor: float | None = None, standout: float = 0.0) -> np.ndarray:
    """Mask of samples of x that are lone glitches by the Hampel test of the module
    docstring (``floor``: the least distance from the neighbours' median that counts;
    ``quiet_floor`` (default ``floor``): the neighbours must lie within half of
    max(HAMPEL_K sigma, quiet_floor) of their median; ``standout``: the sample must also lie
    this many times further from that median than the furthest neighbour; ``skip``: samples
    never flagged).
    NaN is never a glitch.  Cost: one pass, plus a median of 10 values per candidate (a sample further than
    ``floor`` from the mean of its two neighbours: a handful in a whole log)."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    w = 2 * HAMPEL_HALF + 1
    out = np.zeros(n, bool)
    if n < w:
        return out
    cand = _far_from_both(x, 0.5 * floor)
    if skip is not None and len(cand):
        cand = cand[~skip[cand]]
    if len(cand) == 0:
        return out
    lo = np.clip(cand - HAMPEL_HALF, 0, n - w)
    win = x[lo[:, None] + np.arange(w)[None, :]]
    self_col = cand - lo
    keep = np.ones(win.shape, bool)
    keep[np.arange(len(cand)), self_col] = False
    others = win[keep].reshape(len(cand), w - 1)
    with np.errstate(invalid="ignore"):
        med = np.median(others, axis=1)
        dev_o = np.abs(others - med[:, None])
        sig = 1.4826 * np.median(dev_o, axis=1)
        thr = np.maximum(HAMPEL_K * sig, floor)
        far = np.abs(x[cand] - med) > thr
        qthr = thr if quiet_floor is None else np.maximum(HAMPEL_K * sig, quiet_floor)
        quiet = np.max(dev_o, axis=1) <= 0.5 * qthr        # NaN neighbours: not quiet
        if standout > 0:
            quiet &= np.abs(x[cand] - med) > standout * np.max(dev_o, axis=1)
    out[cand[far & quiet]] = True
    return out


def _far_from_both(x: np.ndarray, d_min: float) -> np.ndarray:
    """Indices of samples further than d_min from both neighbours (an end: from its one
    neighbour): the candidates of a lone glitch, which lies beyond the threshold of the
    neighbours' median while they lie within half of it.  A few passes over x, no
    temporaries of floats beyond one (an hour at 400 Hz: 1.4 M samples an axis)."""
    d = np.diff(x)
    lo, hi = d.min(), d.max()                # NaN when any is: then the full test
    if -d_min <= lo and hi <= d_min:
        return np.zeros(0, np.int64)         # no step that large: no candidate (usual)
    np.abs(d, out=d)
    with np.errstate(invalid="ignore"):
        big = d > d_min
    both = big[:-1] & big[1:]
    cand = np.flatnonzero(both) + 1
    ends = [i for i, ok in ((0, big[0]), (len(x) - 1, big[-1])) if ok]
    return np.concatenate([ends[:1] if ends and ends[0] == 0 else [], cand,
                           [len(x) - 1] if ends and ends[-1] == len(x) - 1 else []]
                          ).astype(np.int64)


def _neighbours(cols, fixed, c, lo, sel):
    """Column c (repaired where it was already) and the neighbours of each sample: the
    window starting at lo less the sample itself (``sel``: (samples, window) mask)."""
    x = np.asarray(fixed.get(c, cols[c]), dtype=float)
    w = sel.shape[1]
    return x, x[lo[:, None] + np.arange(w)[None, :]][sel].reshape(len(lo), w - 1)


def _seen_elsewhere(cols, fixed, col, idx) -> np.ndarray:
    """Mask (over all samples; True at those of idx) of the samples idx of column col that
    another accelerometer or gyro axis shows too: further than max(HAMPEL_OTHER_K sigma,
    its floor) from the median of its own 10 neighbours (sigma = 1.4826 x their median
    absolute deviation; floors HAMPEL_OTHER_ACC_MPS2, HAMPEL_OTHER_GYR_RADPS) and, an
    accelerometer axis, by HAMPEL_OTHER_SHARE of the sample's own deviation or more."""
    n = len(cols[col])
    out = np.zeros(n, bool)
    w = 2 * HAMPEL_HALF + 1
    lo = np.clip(idx - HAMPEL_HALF, 0, n - w)
    sel = np.ones((len(idx), w), bool)
    sel[np.arange(len(idx)), idx - lo] = False
    v, nb = _neighbours(cols, fixed, col, lo, sel)
    with np.errstate(invalid="ignore"):
        own = np.abs(v[idx] - np.median(nb, axis=1))
    for c, fl in [(a, HAMPEL_OTHER_ACC_MPS2) for a in ACC_COLS] + \
                 [(g, HAMPEL_OTHER_GYR_RADPS) for g in GYR_COLS]:
        if c == col or c not in cols:
            continue
        x, others = _neighbours(cols, fixed, c, lo, sel)
        with np.errstate(invalid="ignore"):
            med = np.median(others, axis=1)
            sig = 1.4826 * np.median(np.abs(others - med[:, None]), axis=1)
            dev = np.abs(x[idx] - med)
            far = dev > np.maximum(HAMPEL_OTHER_K * sig, fl)
            if c in ACC_COLS:
                far &= dev >= HAMPEL_OTHER_SHARE * own
            out[idx[far]] = True
    return out


def _baro_confirms(t, v, idx, dt, baro) -> np.ndarray:
    """Mask (True at those of idx) of a slow IMU's lone samples idx on column v that the baro
    confirms as a real event (a touchdown ends a descent; a glitch changes nothing).

    v must carry gravity (its median beyond 0.5 g; else no sample is confirmed).  The
    sample's upward velocity increment is p = (v_i - its neighbours' median) x dt x
    sign(median) (a specific force along an axis that reads +g at rest is upwards).  Over
    the baro samples within HAMPEL_BARO_WINDOW_S of it (not the 0.25 s around it: a baro's
    lag), the baro less the height the other IMU samples give (their specific force along v
    less |median| as gravity, integrated from the sample) is fitted by a + b tau + c tau^2 +
    k max(tau, 0), tau = t - t_i: k is the speed change at the sample that the IMU's other
    samples do not explain (the quadratic takes a slow baro error, a tilt).  Confirmed:
    |p| >= HAMPEL_BARO_RESOLVE sigma of k (from the baro's white noise, 1.4826 x the median
    absolute deviation of its steps / sqrt 2) and k beyond |p|/2 in p's direction.  Without
    a baro, or with fewer than 3 baro samples each side, a sample on the gravity axis is kept
    (nothing to tell by)."""
    n = len(v)
    keep = np.zeros(n, bool)
    step = max(1, n // 20000)
    g_med = float(np.nanmedian(v[::step]))
    if not abs(g_med) > HAMPEL_ACC_FAST_MPS2:
        return keep                          # a horizontal axis: the baro cannot tell
    tb = ab = None
    if baro is not None:
        ok = np.isfinite(baro[0]) & np.isfinite(baro[1])
        tb, ab = baro[0][ok], baro[1][ok]
    if tb is None or len(ab) < 2 * HAMPEL_HALF + 1:
        keep[idx] = True
        return keep
    sg = np.sign(g_med)
    d = np.diff(ab)
    noise = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / np.sqrt(2.0)
    w = 2 * HAMPEL_HALF + 1
    W = HAMPEL_BARO_WINDOW_S
    for i in idx:
        lo = int(np.clip(i - HAMPEL_HALF, 0, n - w))
        p = (v[i] - float(np.median(np.delete(v[lo:lo + w], i - lo)))) * dt * sg
        j0, j1 = np.searchsorted(tb, [t[i] - W, t[i] + W])
        tau = tb[j0:j1] - t[i]
        sel = np.abs(tau) >= 0.25
        tau, z = tau[sel], ab[j0:j1][sel]
        if (tau < 0).sum() < 3 or (tau > 0).sum() < 3:
            keep[i] = True                   # no baro around it: nothing to tell by
            continue
        # the other IMU samples' height from the sample on (their increments, this one 0)
        k0, k1 = np.searchsorted(t, [t[i] - W, t[i] + W])
        if not k0 <= i < k1:                 # (a bad stamp nearby, dropped later)
            keep[i] = True
            continue
        a_up = v[k0:k1] * sg - abs(g_med)
        a_up[~np.isfinite(a_up)] = 0.0       # (a bad row nearby: no increment)
        a_up[i - k0] = 0.0
        vel = np.cumsum(a_up) * dt
        vel -= vel[i - k0]
        h = np.cumsum(vel) * dt
        h -= h[i - k0]
        z = z - np.interp(tau + t[i], t[k0:k1], h)
        X = np.column_stack([np.ones_like(tau), tau, tau * tau, np.maximum(tau, 0.0)])
        try:
            cov = np.linalg.inv(X.T @ X)
        except np.linalg.LinAlgError:
            keep[i] = True
            continue
        kink = float((cov @ (X.T @ z))[3])
        if abs(p) >= HAMPEL_BARO_RESOLVE * noise * np.sqrt(cov[3, 3]):
            keep[i] = kink * np.sign(p) > 0.5 * abs(p)
    return keep


def _interp_over(t, v, m):
    """v with the samples m replaced by linear interpolation over the others (in place)."""
    good = ~m & np.isfinite(v)
    if good.sum() >= 2:
        v[m] = np.interp(t[m], t[good], v[good])
    return v


def _repair_acc(kind, t, cols, fixed, bad, sat, baro) -> int:
    """_repair_glitches of an IMU or acc_down stream: the accelerometer's lone glitches (the
    floors of the module docstring by the IMU's rate), repaired in ``fixed``; how many."""
    names = ACC_COLS if kind == "imu" else ("acc_down_mps2",)
    if not all(c in cols for c in names):
        return 0
    skip = bad if sat is None else (bad | sat)
    floor = HAMPEL_ACC_MPS2
    step = max(1, len(t) // 20000)            # the typical interval from a subsample
    d = np.diff(t[::step])
    d = d[d > 0]
    dt = float(np.median(d)) / step if len(d) else 0.0
    quiet_floor, standout = HAMPEL_ACC_MPS2, 0.0
    slow = dt > 1.0 / HAMPEL_EVENT_HZ
    if slow:
        # a slow log: one sample may hold a whole real impact (module docstring)
        floor = max(floor, HAMPEL_DV_MPS / dt)
    elif dt > 0:
        floor = quiet_floor = HAMPEL_ACC_FAST_MPS2
        standout = HAMPEL_FAST_STANDOUT
    total = np.zeros(len(t), bool)
    for c in names:
        v = fixed.get(c, cols[c])
        m = lone_glitches(v, floor, skip, quiet_floor=quiet_floor, standout=standout)
        if slow and kind == "imu":
            # ... or the fast rule's lone sample that no other channel of the IMU shows
            # (module docstring: a real event shakes the whole body)
            f = lone_glitches(v, HAMPEL_ACC_FAST_MPS2, skip,
                              quiet_floor=HAMPEL_ACC_FAST_MPS2,
                              standout=HAMPEL_FAST_STANDOUT)
            if f.any():
                f &= ~_seen_elsewhere(cols, fixed, c, np.flatnonzero(f))
            if f.any():
                f &= ~_baro_confirms(t, v, np.flatnonzero(f), dt, baro)
            m |= f
        if m.any():
            fixed[c] = _interp_over(t, np.array(v, dtype=float), m)
            total |= m
    return int(total.sum())


def _repair_glitches(kind, cols, fixed, bad, sat, baro=None) -> int:
    """Find the lone glitches of an IMU, acc_down or attitude stream, put the repaired
    columns in ``fixed`` (column -> array); the number of samples repaired."""
    t = cols.get("t_s")
    if t is None or len(t) < 2 * HAMPEL_HALF + 1:
        return 0
    if kind in ("imu", "acc_down"):
        return _repair_acc(kind, t, cols, fixed, bad, sat, baro)
    if kind != "attitude":
        return 0
    quat = all(q in cols for q in _QUAT)
    if not quat and not ("roll_rad" in cols and "pitch_rad" in cols):
        return 0
    from .common import down_vector_body

    att = {c: fixed.get(c, cols[c]) for c in ("roll_rad", "pitch_rad") + _QUAT if c in cols}
    if "roll_rad" in att and "pitch_rad" in att:
        # no candidate, no down vector (the usual case, and cheap): a down-vector component
        # moves by at most |d roll| + |d pitch|, so a lone glitch of HAMPEL_DOWN moves the
        # angles by at least half of it from both neighbours
        da = np.zeros(len(t) - 1)
        for c in ("roll_rad", "pitch_rad"):
            step = np.diff(np.asarray(att[c], dtype=float))
            da += np.abs(np.mod(step + np.pi, 2 * np.pi) - np.pi)
        with np.errstate(invalid="ignore"):
            big = ~(da <= 0.25 * HAMPEL_DOWN)               # NaN counts as a candidate
        if not (big[:-1] & big[1:]).any() and not big[0] and not big[-1]:
            return 0
    with np.errstate(invalid="ignore", divide="ignore"):
        d = down_vector_body(att)
    m = np.zeros(len(t), bool)
    for j in range(3):
        m |= lone_glitches(d[:, j], HAMPEL_DOWN, bad)
    if not m.any():
        return 0
    for c in ("roll_rad", "pitch_rad"):
        if c in att:
            v = np.array(att[c], dtype=float)
            fin = np.isfinite(v)
            u = v.copy()
            u[fin] = np.unwrap(v[fin])
            fixed[c] = _interp_over(t, u, m)
    if quat:
        q = np.column_stack([np.array(att[c], dtype=float) for c in _QUAT])
        # one hemisphere (q and -q are one rotation) before interpolating, then unit norm
        flip = np.r_[False, np.einsum("ij,ij->i", q[1:], q[:-1]) < 0]
        sign = np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)
        qs = q * sign[:, None]
        for j in range(4):
            _interp_over(t, qs[:, j], m)
        qs[m] /= np.linalg.norm(qs[m], axis=1)[:, None]
        qs *= sign[:, None]
        for j, c in enumerate(_QUAT):
            fixed[c] = qs[:, j]
    return int(m.sum())


def wrap_angles(a) -> tuple[np.ndarray, int, np.ndarray]:
    """(angles wrapped into [-pi, pi), how many were outside, mask of values that are no
    angle: infinite or beyond MAX_ANGLE_RAD, returned as NaN).  NaN stays NaN."""
    a = np.asarray(a, dtype=float)
    with np.errstate(invalid="ignore"):
        mag = np.abs(a)
        out = mag > np.pi                      # False for NaN
        if not out.any():
            return a, 0, np.zeros(len(a), bool)
        bad = mag > MAX_ANGLE_RAD              # inf too
        v = a.copy()
        m = out & ~bad
        v[m] = np.mod(a[m] + np.pi, 2 * np.pi) - np.pi
        v[bad] = np.nan
    return v, int(m.sum()), bad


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


def _baro_lone(alt, already_bad) -> np.ndarray:
    """Mask of lone baro samples: the Hampel test of the module docstring with
    the floor HAMPEL_BARO_M and the standout HAMPEL_FAST_STANDOUT, over the finite samples.
    The floor is also HAMPEL_K times the stream's own white noise (1.4826 x the median
    absolute deviation of its steps, / sqrt 2): ten neighbours' spread alone is a poor
    estimate of a noisy baro's (the paper's 10 m white noise left one sample 17 m off among
    ten within 4 m on a valid simulated log).  The first and last HAMPEL_HALF samples are
    never dropped."""
    out = np.zeros(len(alt), bool)
    idx = np.flatnonzero(np.isfinite(alt) & ~already_bad)
    if len(idx) < 2 * HAMPEL_HALF + 1:
        return out
    a = alt[idx]
    d = np.diff(a)
    noise = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / np.sqrt(2.0)
    floor = max(HAMPEL_BARO_M, HAMPEL_K * noise)
    m = lone_glitches(a, floor, quiet_floor=floor, standout=HAMPEL_FAST_STANDOUT)
    # a sample without neighbours on both sides may begin a real step (a log cut short there)
    m[:HAMPEL_HALF] = m[-HAMPEL_HALF:] = False
    out[idx[m]] = True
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
    # the baro first: its screened samples judge a slow IMU's lone samples (_baro_confirms);
    # the counts and notes in the streams' order
    done = {id(s): screen_stream(s) for s in fs.streams if s.kind == "baro"}
    baro = None
    b = fs.get("baro")
    if b is not None and len(b) and b.has("alt_m"):
        baro = (np.asarray(b.t_s, dtype=float), np.asarray(b.column("alt_m"), dtype=float))
    for s in list(fs.streams):
        res = done.get(id(s))
        nb, reasons, n_sat, n_rep = res if res is not None else screen_stream(s, baro)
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
        fs.damage.samples_repaired += n_rep
        if len(s) == 0:
            fs.streams.remove(s)
