"""Timestamp screening shared by every reader: a bad stamp costs its own sample, no more.

The ordering rules of the readers (samples earlier than an already-seen one are dropped, a
reboot splits the log) look at the running maximum of a stream's clock.  One garbage stamp
ahead of the others (2^64 - 1 us, 1e18 us, a flipped high bit) would then drop every sample
until the clock caught up with it: 12 199 IMU samples for one bad stamp in a tlog.  So the
stamps are screened *before* any ordering rule:

1. :func:`lone_stamps`: a sample out of order with both its neighbours while they are in
   order with each other (``t[i-1] <= t[i+1] < t[i]`` or ``t[i] < t[i-1] <= t[i+1]``) is
   one bad stamp, whatever its size;
2. the spike rule the DataFlash reader always had (a stamp far, more than
   max(2 s, 20 median intervals), from both neighbours and from the median of the 11 around
   it: a run of up to 5 bad stamps; a logging pause or a reboot is a step and passes);
3. then the ordering: non-decreasing (samples earlier than a kept one dropped) and, at a
   forward jump of more than an hour, the longest piece kept.

:func:`time_ok` is the three together (every reader's stream clocks); :func:`time_spikes`
the first two only (the tlog reader's boot clock, whose reboots go backwards on purpose).
Duplicated stamps and uneven steps are valid and kept.
"""
from __future__ import annotations

import numpy as np

#: a forward jump longer than this (1 h) splits a stream: the longest piece is kept
TIME_JUMP_S = 3600.0


def _median(x: np.ndarray) -> float:
    """``np.median`` of a 1-D float array without NaN, bit for bit (``np.median`` imports
    ``numpy.ma``: ~20 ms of a process that only reads a log)."""
    k = len(x) // 2
    if len(x) % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, [k - 1, k])
    return float((part[k - 1] + part[k]) / 2.0)


def lone_stamps(t: np.ndarray) -> np.ndarray:
    """Mask of stamps out of order with both neighbours whose neighbours agree (rule 1).

    At a back-step ``t[b] > t[b+1]`` either ``t[b]`` is too late (``t[b-1] <= t[b+1]``) or
    ``t[b+1]`` too early (``t[b+2] >= t[b]``); when both hold (one sample either way makes
    the clock non-decreasing) the one further from where its neighbours put it goes.  The
    ends count as agreeing.  Non-finite stamps are left to the caller."""
    t = np.asarray(t, dtype=float)
    n = len(t)
    out = np.zeros(n, bool)
    if n < 2:
        return out
    d = np.diff(t)
    b = np.flatnonzero(d < 0)                    # back-steps (NaN compares False)
    if len(b) == 0:
        return out
    step = d[d > 0]
    h = _median(step[:: max(1, len(step) // 20000)]) if len(step) else 0.0
    prev = np.where(b >= 1, t[np.maximum(b - 1, 0)], -np.inf)
    nxt2 = np.where(b + 2 < n, t[np.minimum(b + 2, n - 1)], np.inf)
    hi, lo = t[b], t[b + 1]
    late = prev <= lo                            # t[b] too late: the others are in order
    early = nxt2 >= hi                           # t[b+1] too early
    # where both explain the step: drop the one further from its neighbours' prediction
    pred_hi = np.where(b >= 1, (prev + lo) / 2.0, lo - h)
    pred_lo = np.where(b + 2 < n, (hi + nxt2) / 2.0, hi + h)
    with np.errstate(invalid="ignore"):
        late_worse = np.abs(hi - pred_hi) >= np.abs(lo - pred_lo)
    drop_hi = late & (~early | late_worse)
    drop_lo = early & ~drop_hi
    out[b[drop_hi]] = True
    out[b[drop_lo] + 1] = True
    return out


def _spike_threshold(tt: np.ndarray) -> float:
    """max(2 s, 20 typical intervals), the interval from every step-th sample (a median over
    20 000 is plenty)."""
    step = max(1, len(tt) // 20000)
    d = np.diff(tt[::step])
    pos = d[d > 0]
    return max(2.0, 20.0 * _median(pos) / step) if len(pos) else 2.0


def time_ok(t_s: np.ndarray, jump_s: float = TIME_JUMP_S) -> np.ndarray:
    """Mask of plausible stamps of one stream: rules 1-3 of the module docstring (finite
    stamps only)."""
    from .dfscan import time_ok_kernel

    t = np.asarray(t_s, dtype=float)
    allfin = len(t) > 0 and bool(np.isfinite(t.min()) and np.isfinite(t.max()))
    if allfin:
        ok = None
        tt = t                       # the usual case: no mask to build
    else:
        ok = np.isfinite(t)
        if not ok.any():
            return ok
        tt = t[ok]
    keep = time_ok_kernel(tt, _spike_threshold(tt), jump_s)
    if not keep.all():
        # something fails: the lone stamps first, then the rules again on the rest (a
        # clean clock, the usual case, costs the one pass of the kernel)
        lone = lone_stamps(tt)
        if lone.any():
            sub = ~lone
            keep = np.zeros(len(tt), bool)
            ts = np.ascontiguousarray(tt[sub])
            keep[sub] = time_ok_kernel(ts, _spike_threshold(ts), jump_s)
    if ok is None:
        return keep
    ok[ok] = keep
    return ok


def time_spikes(t_s: np.ndarray) -> np.ndarray:
    """Mask of bad stamps by rules 1 and 2 only (no ordering: a clock that restarts stays)."""
    t = np.asarray(t_s, dtype=float)
    bad = ~np.isfinite(t)
    idx = np.flatnonzero(~bad)
    if len(idx) < 3:
        return bad
    tt = t[idx]
    lone = lone_stamps(tt)
    bad[idx[lone]] = True
    idx = idx[~lone]
    tt = t[idx]
    if len(tt) < 3:
        return bad
    thr = _spike_threshold(tt)
    d = np.diff(tt)
    far = np.abs(d) > thr
    cand = np.flatnonzero(np.r_[True, far] & np.r_[far, True])
    for i in cand.tolist():
        lo, hi = max(0, i - 5), min(len(tt), i + 6)
        if abs(tt[i] - _median(tt[lo:hi])) > thr:
            bad[idx[i]] = True
    return bad
