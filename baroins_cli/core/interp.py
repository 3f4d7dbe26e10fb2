"""Arrays on a sensor's clock: float conversion and gap-aware interpolation, once (align,
fuse's output rows and its reference columns, the filter's and fit's inputs use them).

A sensor's *gap* is an interval between consecutive samples longer than
:func:`gap_threshold`: the config's ``filter.max_gap_s`` or ``GAP_INTERVALS`` typical sample
intervals, whichever is longer (a 1 Hz GPS is not gapped at 1 s).  Nothing is interpolated
across a gap.  core/gm_fit.py's baro error uses the same rule (it had its own, 3 intervals, until
2026-12-17: fit's ACF numbers moved in their last digits).
"""
from __future__ import annotations

import numpy as np

#: a gap is longer than this many median sample intervals (and than filter.max_gap_s)
GAP_INTERVALS = 5.0


def float_arrays(*arrays, contiguous: bool = False) -> tuple:
    """Each argument as a float64 array (C-contiguous with ``contiguous``: what the compiled
    kernels take), in order."""
    conv = np.ascontiguousarray if contiguous else np.asarray
    return tuple(conv(a, dtype=float) for a in arrays)


def finite_by_time(t, v) -> tuple[np.ndarray, np.ndarray]:
    """The samples (t, v) where both are finite, sorted by time (stable: equal times keep
    their order)."""
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    o = np.argsort(t, kind="stable")
    return t[o], v[o]


def median_dt(t) -> float:
    """Median sample interval of an increasing clock, seconds (0 for fewer than 2 samples)."""
    if t is None or len(t) < 2:
        return 0.0
    return float(np.median(np.diff(t)))


def gap_threshold(t, max_gap_s: float) -> float:
    """The interval of clock ``t`` above which it has a gap: max(max_gap_s, 5 x its median
    sample interval), seconds."""
    return max(max_gap_s, GAP_INTERVALS * median_dt(t))


def interp_no_bridge(t_new, t, v, max_gap_s: float) -> np.ndarray:
    """Linear interpolation of v(t) at t_new; NaN outside [t0, t_end] and inside gaps > max_gap_s.

    ``v`` is (n,) or (n, k) (k columns, each by ``np.interp``; the result (m, k)).  ``t`` must
    increase.  Strictly inside an interval longer than ``max_gap_s`` the result is NaN; exact
    samples at its ends are kept, except the last sample when the last interval is such a gap.
    """
    t_new = np.asarray(t_new, float)
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    if len(t) == 0:
        return np.full((len(t_new),) + v.shape[1:], np.nan)
    if len(t) == 1:
        out = np.full((len(t_new),) + v.shape[1:], np.nan)
        out[np.abs(t_new - t[0]) <= max_gap_s / 2] = v[0]
        return out
    if v.ndim == 1:
        out = np.interp(t_new, t, v, left=np.nan, right=np.nan)
    else:
        out = np.empty((len(t_new), v.shape[1]))
        for i in range(v.shape[1]):
            out[:, i] = np.interp(t_new, t, v[:, i], left=np.nan, right=np.nan)
    gi = np.flatnonzero(np.diff(t) > max_gap_s)        # intervals (t[i], t[i+1]) too long
    if len(gi):
        out[_in_intervals(t_new, t[gi], t[gi + 1], last=gi[-1] == len(t) - 2)] = np.nan
    return out


def _in_intervals(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, last: bool) -> np.ndarray:
    """Mask of x strictly inside any (lo[i], hi[i]) (sorted, disjoint); with ``last`` also
    x == hi[-1].  One pass over x when x is sorted (the usual case: a sensor clock)."""
    if len(x) > 1 and not (x[1:] >= x[:-1]).all():
        j = np.searchsorted(lo, x, side="left") - 1      # the interval starting before x
        ok = j >= 0
        jj = np.clip(j, 0, None)
        m = ok & (x > lo[jj]) & (x < hi[jj])
        if last:
            m |= x == hi[-1]
        return m
    a = np.searchsorted(x, lo, side="right")            # first x > lo
    b = np.searchsorted(x, hi, side="left")             # first x >= hi
    if last:
        b[-1] = np.searchsorted(x, hi[-1], side="right")
    d = np.zeros(len(x) + 1, np.int32)
    np.add.at(d, a, 1)
    np.add.at(d, b, -1)
    return np.cumsum(d[:-1]) > 0
