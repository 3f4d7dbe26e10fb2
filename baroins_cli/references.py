"""Reference altitudes: what a log offers, how good each one is, and the one fit and fuse use.

A log can carry several altitudes that are independent of its barometer: a GPS (or an RTK
receiver), motion capture or external vision, a downward rangefinder (height above the ground,
not an altitude), a simulator's truth, a CSV's ``ref_alt_m``.  This module lists them as
:class:`Candidate` objects, judges each with one quality gate (:func:`assess`, shared by fit,
fuse's scores and the AMSL datum), and chooses the one to use (:func:`choose`):

- by quality in ``auto``: motion capture, then external vision, then an RTK fix, then a plain
  GPS or a CSV reference, then (only when nothing else) the simulator's truth; a rangefinder
  only when ``[input] ref_source = "rangefinder"`` (it measures the height above the ground);
- the one ``[input] ref_source`` names otherwise.

The quality gate drops single samples (not finite, repeated times, a reported accuracy worse
than 3x the log's median, jumps) and fails a whole reference (``verdict``) that cannot be
trusted: an altitude exactly constant or exactly zero while the baro moves (an ArduSub GPS with
a 3D fix and altitude 0 on every sample), fewer than 10 samples left, or most samples dropped.
Jumps are found against the baro: ``d = reference - baro`` is smooth (the baro's error is
slow), so a step of ``d`` between consecutive samples larger than 8 robust std of its steps
(and 3 m) is an edge; the samples whose level (the sum of the edges before them) differs from
the level holding most samples are dropped: a spike, an excursion of any length and the short
side of a step all go.  Without a baro, a sample far from the line through its two neighbours
is a jump (fit's older rule).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: reference kinds, best first (the auto choice; ``rangefinder`` never in auto)
RANK = {"mocap": 0, "vision": 1, "rtk": 2, "gps": 3, "csv": 3, "truth": 4, "rangefinder": 9}
#: what each kind is, for people
KIND_WORDS = {
    "mocap": "motion capture",
    "vision": "external vision (motion capture or visual odometry)",
    "rtk": "GPS with an RTK fix",
    "gps": "GPS",
    "csv": "reference altitude (CSV ref_alt_m)",
    "truth": "simulator truth",
    "rangefinder": "downward rangefinder (height above the ground)",
}
#: kinds good enough to score against as truth when the log has no simulator truth
TRUTH_GRADE = ("mocap", "vision")
#: a GPS sample at or above this fix type is an RTK solution (5 float, 6 fixed: ArduPilot
#: GPS.Status, MAVLink GPS_FIX_TYPE, PX4 fix_type)
RTK_FIX = 5
#: a reference whose samples hold an RTK fix this often is an RTK reference
RTK_SHARE = 0.8

#: a sample reporting a vertical accuracy worse than this many times the median is dropped
ACC_GATE = 3.0
#: a jump: a step of reference - baro beyond this many robust std of its steps and
#: JUMP_MIN_BARO_M (the baro's own dynamic errors reach a metre in a fast descent: a SITL
#: QuadPlane diving at 24 m/s reads 0.9 m low for a second), or without a baro a sample further
#: than JUMP_SIGMAS robust std and JUMP_MIN_M from the line through its neighbours
JUMP_SIGMAS = 8.0
JUMP_MIN_M = 1.0
JUMP_MIN_BARO_M = 3.0
#: fewest samples a usable reference keeps
MIN_KEPT = 10
#: a reference that loses more than this share of its valid samples to the gate fails
MAX_DROPPED_SHARE = 0.5
#: constant / zero / stuck tests: the baro must span more than this (m) and this many times the
#: reference's span over the reference's time range (a vehicle at rest fails nothing: a baro's
#: own error moves it 2-3 m in seconds on a bad day); never applied to a simulator's truth,
#: which is exactly constant at rest
STUCK_BARO_SPAN_M = 5.0
STUCK_SPAN_RATIO = 10.0
#: a reference repeating its previous value this often while the baro moves is stuck
STUCK_REPEAT_SHARE = 0.9


@dataclass
class Quality:
    """What the gate found in one reference (:func:`assess`).

    kept : bool mask on the reference's samples (False: not scored, not used by fit)
    verdict : None when the reference may be used, else one line saying why not
    dropped : reason -> samples dropped (``invalid``, ``accuracy``, ``jump``, ``range``)
    """

    kept: np.ndarray
    verdict: str | None = None
    dropped: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    std_median_m: float | None = None

    @property
    def n(self) -> int:
        return int(len(self.kept))

    @property
    def n_kept(self) -> int:
        return int(self.kept.sum()) if self.verdict is None else 0

    def as_dict(self) -> dict:
        return {"samples": self.n, "kept": self.n_kept, "dropped": dict(self.dropped),
                "verdict": self.verdict, "reported_accuracy_median_m": self.std_median_m,
                "notes": list(self.notes)}


@dataclass
class Candidate:
    """One reference altitude the log offers, on the log's clock.

    kind : one of RANK; origin : where it came from (``GPS[0]``, ``ATT_POS_MOCAP``...)
    t_s, alt_m : its samples (up, m), sorted; std_m : its reported accuracy or None
    amsl : True when its altitudes are above mean sea level (it can place the baro there)
    quality : the gate's result (None until :func:`assess_all` ran)
    latency_declared_s : the latency the log's own settings declare for it (EKF2_EV_DELAY,
        VISO_DELAY_MS, EKF2_GPS_DELAY, GPS_DELAY_MS), or None; never applied to t_s here
    latency_note : how its times were stamped (sample time, receive time...)
    """

    kind: str
    origin: str
    t_s: np.ndarray
    alt_m: np.ndarray
    std_m: np.ndarray | None = None
    amsl: bool = True
    quality: Quality | None = None
    latency_declared_s: float | None = None
    latency_note: str = ""
    notes: list = field(default_factory=list)
    #: a height summed from increments (visual odometry deltas): it drifts, so an absolute
    #: one of the same kind goes first
    drifts: bool = False

    @property
    def words(self) -> str:
        return KIND_WORDS.get(self.kind, self.kind)

    def describe(self, used: bool = False) -> dict:
        q = self.quality.as_dict() if self.quality is not None else {}
        return {"kind": self.kind, "what": self.words, "source": self.origin, "amsl": self.amsl,
                "used": bool(used), **q, "latency_declared_s": self.latency_declared_s,
                "latency_note": self.latency_note}


# --------------------------------------------------------------------------------------------
# the gate

def _mad(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return 0.0
    return float(np.median(np.abs(x - np.median(x))))


def _line_residual(t, z):
    w = (t[1:-1] - t[:-2]) / (t[2:] - t[:-2])
    r = np.zeros(len(z))
    r[1:-1] = z[1:-1] - (z[:-2] + w * (z[2:] - z[:-2]))
    r[0], r[-1] = r[1], r[-2]
    return r


def _jumps_by_line(t, z) -> np.ndarray:
    """Mask of jumps without a baro: far from the line through the two neighbours (the worst
    first, one at a time, at most a tenth of the samples)."""
    keep = np.ones(len(z), bool)
    if len(z) < 7:
        return ~keep
    thr = max(JUMP_SIGMAS * 1.4826 * _mad(_line_residual(t, z)), JUMP_MIN_M)
    for _ in range(len(z) // 10):
        idx = np.flatnonzero(keep)
        if len(idx) < 7:
            break
        r = _line_residual(t[idx], z[idx])
        j = int(np.argmax(np.abs(r)))
        if abs(r[j]) <= thr:
            break
        keep[idx[j]] = False
    return ~keep


def _baro_at(t, t_b, alt_b):
    """The baro at times t: the median of the 5 baro samples around each (one baro spike
    cannot make a reference jump), computed at t only (an hour's baro at 50 Hz is 180 000
    samples, its reference 18 000)."""
    k = np.searchsorted(t_b, t)
    idx = np.clip(k[:, None] + np.arange(-2, 3)[None, :], 0, len(t_b) - 1)
    return np.median(alt_b[idx], axis=1)


def _jumps_by_baro(t, z, t_b, alt_b) -> np.ndarray | None:
    """Mask of jumps against the baro (see the module docstring), or None when the baro does
    not cover the reference."""
    if t_b is None or len(t_b) < 10:
        return None
    inside = (t >= t_b[0]) & (t <= t_b[-1])
    if inside.sum() < 7:
        return None
    b = _baro_at(t, t_b, alt_b)
    d = z - b
    idx = np.flatnonzero(inside)
    dd = np.diff(d[idx])
    dt = np.diff(t[idx])
    med_dt = float(np.median(dt)) if len(dt) else 0.0
    # a step across a logging pause says nothing (the baro drifts meanwhile)
    linked = dt <= max(5.0 * med_dt, 2.0)
    step = dd[linked]
    if len(step) < 5:
        return None
    thr = max(JUMP_SIGMAS * 1.4826 * _mad(step), JUMP_MIN_BARO_M)
    edge = linked & (np.abs(dd) > thr)
    out = np.zeros(len(t), bool)
    if not edge.any():
        return out
    level = np.concatenate([[0.0], np.cumsum(np.where(edge, dd, 0.0))])
    # group the samples by level (within half the threshold of the most common level)
    best, best_n = 0.0, -1
    for lv in np.unique(np.round(level / (0.5 * thr))):
        n = int(np.sum(np.abs(level - lv * 0.5 * thr) <= 0.5 * thr))
        if n > best_n:
            best, best_n = lv * 0.5 * thr, n
    # the main level: the median level of the samples near the most common one
    near = np.abs(level - best) <= 0.5 * thr
    main = float(np.median(level[near]))
    out[idx[np.abs(level - main) > 0.5 * thr]] = True
    return out


def _span(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    if len(v) < 2:
        return 0.0
    lo, hi = np.percentile(v, [2.0, 98.0])
    return float(hi - lo)


def assess(t_s, alt_m, std_m=None, *, t_baro_s=None, alt_baro_m=None,
           in_range: np.ndarray | None = None, kind: str = "gps") -> Quality:
    """The quality gate of one reference (see the module docstring).

    Parameters
    ----------
    t_s, alt_m : its samples (any order; the mask follows the order given)
    std_m : its reported accuracy per sample (m; NaN or <= 0 where none), or None
    t_baro_s, alt_baro_m : the baro (increasing times), for the jump and stuck tests
    in_range : optional mask of samples inside the sensor's valid range (a rangefinder)
    kind : the reference's kind (RANK); a simulator's ``truth`` is judged on its valid
        samples only (never stuck, no jumps)
    """
    t = np.asarray(t_s, float)
    z = np.asarray(alt_m, float)
    n = len(t)
    kept = np.isfinite(t) & np.isfinite(z)
    if n > 1:                       # repeated or backward times: the first one stays
        order = np.argsort(t, kind="stable")
        ts = t[order]
        rep = np.zeros(n, bool)
        rep[order[1:]] = ~(np.diff(ts) > 0)
        kept &= ~rep
    dropped: dict = {}
    notes: list = []
    n_inv = int(n - kept.sum())
    if n_inv:
        dropped["invalid"] = n_inv
    if in_range is not None:
        out = kept & ~np.asarray(in_range, bool)
        if out.any():
            dropped["range"] = int(out.sum())
            kept &= ~out
    med = None
    if std_m is not None:
        a = np.asarray(std_m, float)
        a = np.where(a > 0, a, np.nan)
        if np.isfinite(a[kept]).any():
            med = float(np.nanmedian(a[kept]))
            bad = kept & (a > ACC_GATE * med)
            if bad.any():
                dropped["accuracy"] = int(bad.sum())
                kept &= ~bad
            med = float(np.nanmedian(a[kept])) if np.isfinite(a[kept]).any() else med
    q = Quality(kept=kept, dropped=dropped, notes=notes, std_median_m=med)
    n_valid = int(n - n_inv - dropped.get("range", 0))
    idx = np.flatnonzero(kept)
    if len(idx) < MIN_KEPT:
        if len(idx) < n:      # (a short reference is short, not bad: fit says so itself)
            q.verdict = (f"only {len(idx)} valid samples (of {n}); at least {MIN_KEPT} are "
                         f"needed")
        return q
    o = idx[np.argsort(t[idx], kind="stable")]
    tk, zk = t[o], z[o]
    tb = None if t_baro_s is None else np.asarray(t_baro_s, float)
    ab = None if alt_baro_m is None else np.asarray(alt_baro_m, float)
    if kind == "truth":          # a simulator's truth: exact, nothing to judge
        return q
    verdict = _stuck(tk, zk, tb, ab)
    if verdict:
        q.verdict = verdict
        return q
    jump = _jumps_by_baro(tk, zk, tb, ab)
    how = "against the baro"
    if jump is None:
        jump, how = _jumps_by_line(tk, zk), "against its neighbours"
    if jump.any():
        dropped["jump"] = int(jump.sum())
        kept[o[jump]] = False
        floor = JUMP_MIN_BARO_M if how == "against the baro" else JUMP_MIN_M
        notes.append(f"{int(jump.sum())} samples dropped as jumps ({how}: beyond "
                     f"{JUMP_SIGMAS:g} robust std, at least {floor:g} m)")
    n_left = int(kept.sum())
    if n_left < MIN_KEPT:
        q.verdict = f"only {n_left} samples of {n} pass the quality gate (at least {MIN_KEPT})"
    elif n_valid > 0 and n_left < (1.0 - MAX_DROPPED_SHARE) * n_valid:
        q.verdict = (f"the quality gate dropped {n_valid - n_left} of {n_valid} samples "
                     f"({', '.join(f'{k} {v}' for k, v in dropped.items())}): not a reference "
                     f"to trust")
    return q


def _stuck(t, z, t_b, alt_b) -> str | None:
    """A reference that does not follow the height: exactly zero, exactly constant or
    repeating itself while the baro moves (None when it passes, or without a baro)."""
    if t_b is None or alt_b is None or len(t_b) < 10:
        return None
    m = (t_b >= t[0]) & (t_b <= t[-1])
    if m.sum() < 10:
        return None
    b_span = _span(alt_b[m])
    r_span = _span(z)
    if not (b_span > STUCK_BARO_SPAN_M and b_span > STUCK_SPAN_RATIO * r_span):
        return None
    n = len(z)
    if np.all(z == 0.0):
        return (f"its altitude is exactly 0 on all {n} samples while the baro spans "
                f"{b_span:.1f} m (a receiver that reports a fix but no altitude)")
    if np.all(z == z[0]):
        return (f"its altitude is constant ({z[0]:.3f} m) on all {n} samples while the baro "
                f"spans {b_span:.1f} m")
    rep = float(np.mean(z[1:] == z[:-1]))
    if rep >= STUCK_REPEAT_SHARE:
        return (f"it repeats its previous value on {100 * rep:.0f} % of its {n} samples while "
                f"the baro spans {b_span:.1f} m (stuck)")
    return None


def assess_all(cands: list[Candidate], t_baro_s=None, alt_baro_m=None) -> None:
    """Run the gate on every candidate (in place)."""
    for c in cands:
        if c.quality is None:
            c.quality = assess(c.t_s, c.alt_m, c.std_m, t_baro_s=t_baro_s, alt_baro_m=alt_baro_m,
                               kind=c.kind)


# --------------------------------------------------------------------------------------------
# the choice

@dataclass
class Choice:
    """The reference used (or None) and why, with every candidate."""

    used: Candidate | None
    how: str
    candidates: list

    def describe(self) -> list[dict]:
        return [c.describe(used=c is self.used) for c in self.candidates]


def choose(cands: list[Candidate], ref_source: str = "auto") -> Choice:
    """The reference to use: ``ref_source`` names a kind (``gps`` also takes an RTK fix, a
    ``csv`` reference and, as before, any GPS-like source), ``auto`` the best usable one by
    RANK (the simulator's truth only when nothing else is there, a rangefinder never)."""
    if not cands:
        return Choice(None, "the log has no reference altitude", [])
    if ref_source != "auto":
        want = {"gps": ("gps", "rtk", "csv"), "csv": ("csv", "gps", "rtk")}.get(ref_source,
                                                                             (ref_source,))
        pool = [c for c in cands if c.kind in want]
        if not pool:
            have = ", ".join(sorted({c.kind for c in cands}))
            return Choice(None, f"[input] ref_source = \"{ref_source}\" but the log has no such "
                                f"reference (it has: {have})", cands)
        pool.sort(key=lambda c: (c.quality is not None and c.quality.verdict is not None,
                                 want.index(c.kind), -len(c.t_s)))
        return Choice(pool[0], f"[input] ref_source = \"{ref_source}\"", cands)
    pool = [c for c in cands if c.kind != "rangefinder"]
    if not pool:
        return Choice(None, "only a rangefinder (height above the ground): set [input] "
                            "ref_source = \"rangefinder\" to use it as the reference", cands)
    good = [c for c in pool if c.quality is None or c.quality.verdict is None]
    others = [c for c in good if c.kind != "truth"]
    pick_from = others or good or pool
    best = sorted(pick_from, key=lambda c: (RANK.get(c.kind, 5), c.drifts,
                                            -(c.quality.n_kept if c.quality else len(c.t_s))))[0]
    if len(pool) == 1:
        how = f"the only reference: {best.words}"
    elif best.quality is not None and best.quality.verdict is not None:
        how = "every reference fails its quality gate"
    else:
        how = (f"the best by quality ({best.words}; order: motion capture, vision, RTK, GPS, "
               f"CSV, then the simulator's truth)")
    return Choice(best, how, cands)


# --------------------------------------------------------------------------------------------
# the onboard estimate's independence

#: ArduPilot EK3_SRCn_POSZ values -> the reference kinds they use
_EK3_POSZ = {2: ("rangefinder",), 3: ("gps", "rtk"), 6: ("mocap", "vision")}
#: EK2_ALT_SOURCE values
_EK2_ALT = {1: ("rangefinder",), 2: ("gps", "rtk")}
#: PX4 EKF2_HGT_MODE (older) / EKF2_HGT_REF (newer) values
_PX4_HGT = {1: ("gps", "rtk"), 2: ("rangefinder",), 3: ("mocap", "vision")}
_PX4_HGT_WORD = {1: "GNSS", 2: "range sensor", 3: "vision"}
_AP_WORD = {2: "RangeFinder", 3: "GPS", 6: "ExternalNav"}


def _p(params: dict, key: str):
    v = params.get(key)
    try:
        return None if v is None else int(round(float(v)))
    except (TypeError, ValueError):
        return None


def onboard_independence(params: dict | None, ref_kind: str | None) -> tuple[bool, str]:
    """(independent, note): False with the reason when the vehicle's own EKF used the
    reference's source for its height (so its RMS against that reference is no comparison):
    ArduPilot ``EK3_SRCn_POSZ`` (the active EKF3) / ``EK2_ALT_SOURCE``, PX4
    ``EKF2_HGT_REF`` / ``EKF2_HGT_MODE`` and the aiding bits ``EKF2_EV_CTRL`` (vertical
    position) and ``EKF2_GPS_CTRL`` (vertical position)."""
    if not params or not ref_kind or ref_kind in ("truth", "csv"):
        return True, ""
    word = KIND_WORDS.get(ref_kind, ref_kind)
    hits = []
    ekf_type = _p(params, "AHRS_EKF_TYPE")
    if ekf_type in (3, None) and _p(params, "EK3_ENABLE") != 0:
        for n in (1, 2, 3):
            v = _p(params, f"EK3_SRC{n}_POSZ")
            if v is not None and ref_kind in _EK3_POSZ.get(v, ()):
                if n == 1:
                    hits.append(f"EK3_SRC1_POSZ = {v} ({_AP_WORD[v]})")
                else:          # a source set the pilot can switch to in flight
                    hits.append(f"EK3_SRC{n}_POSZ = {v} ({_AP_WORD[v]}, selectable in flight)")
    if ekf_type == 2 or (ekf_type is None and "EK2_ALT_SOURCE" in params and not hits):
        v = _p(params, "EK2_ALT_SOURCE")
        if v is not None and ref_kind in _EK2_ALT.get(v, ()):
            hits.append(f"EK2_ALT_SOURCE = {v}")
    for key in ("EKF2_HGT_REF", "EKF2_HGT_MODE"):
        v = _p(params, key)
        if v is not None:
            if ref_kind in _PX4_HGT.get(v, ()):
                hits.append(f"{key} = {v} ({_PX4_HGT_WORD[v]})")
            break
    ev = _p(params, "EKF2_EV_CTRL")
    if ev is not None and ev & 2 and ref_kind in ("mocap", "vision") and not hits:
        hits.append(f"EKF2_EV_CTRL = {ev} (vertical position fusion on)")
    gc = _p(params, "EKF2_GPS_CTRL")
    if gc is not None and gc & 2 and ref_kind in ("gps", "rtk") and not hits:
        hits.append(f"EKF2_GPS_CTRL = {gc} (GNSS height fusion on)")
    if not hits:
        return True, ""
    return False, (f"the onboard EKF used the {word} for its height ({'; '.join(hits)}): its "
                   f"altitude is not independent of that reference, so its score against it "
                   f"is no comparison")


# --------------------------------------------------------------------------------------------
# the AMSL datum

def datum_offset(t_rows, alt_rows, target, *, min_rows: int = 3) -> tuple[float, float | None, int]:
    """(offset, its std, rows): ``alt + offset`` sits on the target's datum, the offset the
    mean of ``target - alt`` over the rows where both are finite.  Its std from batch means
    (20 contiguous blocks, at most) and from the lag-1 autocorrelation of the residual, the
    larger: a slow reference error is not averaged away by many rows.  (nan, None, 0) when
    fewer than ``min_rows`` rows have both."""
    a = np.asarray(alt_rows, float)
    g = np.asarray(target, float)
    ok = np.isfinite(a) & np.isfinite(g)
    n = int(ok.sum())
    if n < min_rows:
        return math.nan, None, n
    d = g[ok] - a[ok]
    off = float(np.mean(d))
    e = d - off
    if n < 10:
        return off, float(np.std(e) / math.sqrt(n)) if n > 1 else None, n
    var = float(np.mean(e * e))
    if var == 0.0:
        return off, 0.0, n
    rho = float(np.mean(e[1:] * e[:-1]) / var)
    rho = min(max(rho, 0.0), 0.999)
    n_eff = max(1.0, n * (1.0 - rho) / (1.0 + rho))
    sd_ar = math.sqrt(var / n_eff)
    nb = min(20, n // 10)
    blocks = np.array_split(e, nb)
    means = np.array([b.mean() for b in blocks])
    sd_b = float(np.std(means, ddof=1) / math.sqrt(nb)) if nb > 1 else sd_ar
    return off, max(sd_ar, sd_b), n
