"""Flight segments of a log for the report: the log split at logging gaps longer than
``filter.max_gap_s`` and, where the log records the vehicle's state
(``AlignedInputs.state``), at arming, disarming, take-off and landing.

numpy only (no plotting): report/interactive.py draws one tab per segment, the tests check
the splits against logs built to have them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Segment:
    """Rows ``[i0, i1)`` of the output (fused.csv rows), ``t0_s .. t1_s`` on the log clock."""

    i0: int
    i1: int
    t0_s: float
    t1_s: float
    label: str          # "flight 1", "on ground", "segment 2" ...
    why: str            # what split it from the previous one: "start", "gap 12.3 s", "armed" ...

    @property
    def duration_s(self) -> float:
        return self.t1_s - self.t0_s


def _state_at(t, t_state, values):
    """The state recorded at or before each t (the first state before its first record)."""
    idx = np.searchsorted(np.asarray(t_state, float), t, side="right") - 1
    return np.asarray(values, bool)[np.clip(idx, 0, len(values) - 1)]


def split(t_s, max_gap_s: float, gaps=(), state=None, min_rows: int = 2) -> list[Segment]:
    """The segments of the output epochs ``t_s`` (sorted seconds).

    Split where consecutive epochs are more than ``max_gap_s`` apart, where a logging gap of
    ``gaps`` (align.Gap: ``start_s``, ``end_s``) longer than ``max_gap_s`` lies between two
    epochs, and, when the state is given (align.StateSeries: ``t_s`` with bool ``armed``
    and/or ``landed`` from that time on), where the armed or landed state changes.  A piece
    of fewer than ``min_rows`` epochs between two state changes is joined to the piece before
    it (a state that flickers); one that gaps cut off stays a segment of its own.  Labels:
    with a state, "flight N" for an armed, not-landed piece and "on ground" / "disarmed" for
    the others; without one, "segment N" (just "whole log" when nothing splits it).
    """
    t = np.asarray(t_s, float)
    n = len(t)
    if n == 0:
        return []
    cuts: dict[int, str] = {}
    if n > 1:
        dt = np.diff(t)
        for i in np.flatnonzero(dt > max_gap_s):
            cuts[int(i) + 1] = f"gap {dt[i]:.1f} s"
    for g in gaps or ():
        a, b = float(g.start_s), float(g.end_s)
        if b - a <= max_gap_s:
            continue
        i = int(np.searchsorted(t, 0.5 * (a + b)))
        if 0 < i < n and i not in cuts:
            cuts[i] = f"gap {b - a:.1f} s"
    armed = None if state is None else state.armed
    landed = None if state is None else state.landed
    have_state = state is not None and len(state.t_s) and (armed is not None or landed is not None)
    if have_state:
        arm = _state_at(t, state.t_s, armed) if armed is not None else np.ones(n, bool)
        land = _state_at(t, state.t_s, landed) if landed is not None else np.zeros(n, bool)
        for i in np.flatnonzero((arm[1:] != arm[:-1]) | (land[1:] != land[:-1])):
            j = int(i) + 1
            what = ("armed" if arm[j] else "disarmed") if arm[j] != arm[j - 1] else \
                ("landed" if land[j] else "took off")
            cuts[j] = cuts[j] + ", " + what if j in cuts else what
    bounds = [0] + sorted(cuts) + [n]
    pieces = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        # a piece of fewer than min_rows epochs between two state changes (no gap around
        # it) joins the one before; one cut off by gaps stays alone (it is not flight data
        # of its neighbour: joining it would put the gap inside that segment)
        gap_before = cuts.get(a, "").startswith("gap")
        gap_after = cuts.get(b, "").startswith("gap") or b == n
        if pieces and b - a < min_rows and not (gap_before or gap_after):
            pa, _, pw = pieces[-1]
            pieces[-1] = (pa, b, pw)
        else:
            pieces.append((a, b, cuts.get(a, "start")))
    out, k = [], 0
    for a, b, why in pieces:
        if have_state:
            flying = bool(arm[a:b].any() and not land[a:b].all())
            if flying:
                k += 1
                label = f"flight {k}"
            else:
                label = "on ground" if arm[a:b].any() else "disarmed"
        else:
            label = "whole log" if len(pieces) == 1 else f"segment {len(out) + 1}"
        out.append(Segment(a, b, float(t[a]), float(t[b - 1]), label, why))
    return out


def status_spans(t_s, words, kinds=("rejected", "reanchored", "gap")) -> dict:
    """kind -> (start_s, end_s) arrays of the runs of epochs with that status word, each run
    widened by half an epoch on either side (so that one epoch is a visible strip)."""
    t = np.asarray(t_s, float)
    w = np.asarray(words).astype(str)
    out = {}
    if len(t) == 0:
        return {k: (np.zeros(0), np.zeros(0)) for k in kinds}
    dt = np.diff(t)
    half = 0.5 * (float(np.median(dt)) if len(dt) else 0.0)
    for k in kinds:
        m = np.concatenate([[False], w == k, [False]])
        d = np.diff(m.astype(np.int8))
        s, e = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
        out[k] = (t[s] - half, t[e] + half)
    return out


def minmax_decimate(t, y, t0: float, t1: float, columns: int):
    """Min/max per pixel column: of the finite samples of y inside [t0, t1], for each of
    ``columns`` equal time bins the sample with the least and the one with the greatest value,
    in time order (a line through them looks, at that width, like the line through all the
    samples: every peak is kept).  Returns (t, y) with at most 2 * columns points (plus the
    breaks); where consecutive kept samples are more than 3 bins (and 5 median spacings)
    apart a NaN is put between them, so the line breaks over a hole instead of bridging it."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    m = np.isfinite(y) & (t >= t0) & (t <= t1)
    t, y = t[m], y[m]
    if len(t) <= 2 * columns or t1 <= t0:
        return _break_holes(t, y, (t1 - t0) / max(columns, 1) * 3)
    width = (t1 - t0) / columns
    b = np.minimum(((t - t0) / width).astype(np.int64), columns - 1)
    start = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    end = np.r_[start[1:], len(t)]
    order = np.lexsort((y, b))               # within each bin: ascending y (bins are contiguous)
    i_min, i_max = order[start], order[end - 1]
    keep = np.unique(np.concatenate([i_min, i_max]))
    return _break_holes(t[keep], y[keep], 3 * width)


def _break_holes(t, y, hole_s: float):
    """A NaN between consecutive samples further apart than hole_s and than 5 times their
    median spacing (samples sparser than the pixel columns are not holes)."""
    if len(t) < 2 or not np.isfinite(hole_s) or hole_s <= 0:
        return t, y
    hole_s = max(hole_s, 5.0 * float(np.median(np.diff(t))))
    j = np.flatnonzero(np.diff(t) > hole_s) + 1
    if not len(j):
        return t, y
    mid = 0.5 * (t[j - 1] + t[j])
    return np.insert(t, j, mid), np.insert(y, j, np.nan)


def band_decimate(t, lo, hi, t0: float, t1: float, columns: int):
    """An envelope (lo <= hi) per pixel column: the least lo and the greatest hi of each bin
    at the bin's mean time (NaN bins dropped)."""
    t = np.asarray(t, float)
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    m = np.isfinite(lo) & np.isfinite(hi) & (t >= t0) & (t <= t1)
    t, lo, hi = t[m], lo[m], hi[m]
    if len(t) <= columns or t1 <= t0:
        return t, lo, hi
    width = (t1 - t0) / columns
    b = np.minimum(((t - t0) / width).astype(np.int64), columns - 1)
    start = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    cnt = np.diff(np.r_[start, len(t)])
    return (np.add.reduceat(t, start) / cnt, np.minimum.reduceat(lo, start),
            np.maximum.reduceat(hi, start))


def dur_text(sec, long: bool = False) -> str:
    """A duration: for a cell or a tab "42 s", "12.5 min", "1.52 h"; ``long`` (the report's
    header and segment table) "42.0 s", "3 min 05 s (185 s)", "1 h 02 min 05 s (3725 s)"."""
    if sec is None:
        return ""
    sec = float(sec)
    if sec < 120:
        return f"{sec:.1f} s" if long else f"{sec:.0f} s"
    if long:
        h, rem = divmod(int(round(sec)), 3600)
        m, s_ = divmod(rem, 60)
        return (f"{h} h {m:02d} min {s_:02d} s" if h else f"{m} min {s_:02d} s") + f" ({sec:.0f} s)"
    if sec < 7200:
        return f"{sec / 60:.1f} min"
    return f"{sec / 3600:.2f} h"
