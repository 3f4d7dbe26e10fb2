"""The output guard: the fused altitude may not leave the baro by more than the model's own
baro error allows, for longer than a few of its correlation times.

Under the model, fused - baro = (fused - truth) - (baro error), whose std is at most the fused
std plus the baro error's (sigma2 of the correlated part, the white part averaged down over a
window).  A departure beyond GUARD_SIGMA of that, held longer than a few correlation times of the
baro error, is no excursion of the model's: the INS (or the model) has gone wrong there.  The
caller then identifies again on the safe side, and where that does not help restarts the filter
from the baro (estimate/fuse.py).
"""
from __future__ import annotations

import math

import numpy as np

#: the departure allowed, in std of (fused - baro) under the model
GUARD_SIGMA = 5.0
#: a departure must last this many correlation times of the baro error ...
GUARD_TIMES = 3.0
#: ... and between these many seconds
GUARD_MIN_S = 5.0
GUARD_MAX_S = 60.0
#: the window over which fused - baro is averaged (the baro's white noise taken out), s
GUARD_WINDOW_S = 2.0


def _moving_mean(t: np.ndarray, x: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(mean of x within +-window_s/2 of each sample, the number of samples there)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.searchsorted(t, t - 0.5 * window_s, side="left")
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    n = np.maximum(hi - lo, 1)
    return (c[hi] - c[lo]) / n, n


def departures(t_s, fused_m, fused_std_m, baro_m, sigma2_m2: float, rate_per_s: float,
               white_std_m: float) -> list[tuple[int, int]]:
    """Index ranges [start, stop) of the epochs where the fused altitude has left the baro
    beyond the model's bound (see the module doc).

    t_s, fused_m, fused_std_m, baro_m : (m,) epochs (baro_m the baro with its scale undone:
    the altitude it says); sigma2_m2, rate_per_s : the correlated baro error's variance and
    fastest rate max(beta, omega); white_std_m : the baro's white noise."""
    t = np.asarray(t_s, float)
    f = np.asarray(fused_m, float)
    b = np.asarray(baro_m, float)
    m = len(t)
    if m < 3:
        return []
    d = f - b
    ok = np.isfinite(d)
    if not ok.all():
        d = np.where(ok, d, 0.0)
    dm, n = _moving_mean(t, d, GUARD_WINDOW_S)
    okm, _ = _moving_mean(t, ok.astype(float), GUARD_WINDOW_S)
    sd_f = np.nan_to_num(np.asarray(fused_std_m, float), nan=0.0)
    bound = GUARD_SIGMA * (math.sqrt(max(sigma2_m2, 0.0)) + sd_f + white_std_m / np.sqrt(n)) + 0.01
    out_of = (np.abs(dm) > bound) & (okm > 0.5)
    # a few correlation times of the baro error, where its correlated part is what the bound
    # allows (a white baro lets no departure last)
    hold = GUARD_MIN_S
    if sigma2_m2 > white_std_m ** 2 and rate_per_s > 0:
        hold = min(max(GUARD_TIMES / rate_per_s, GUARD_MIN_S), GUARD_MAX_S)
    runs = []
    if not out_of.any():
        return runs
    edges = np.diff(np.r_[0, out_of.astype(np.int8), 0])
    for a, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        if t[e - 1] - t[a] >= hold:
            runs.append((int(a), int(e)))
    return runs
