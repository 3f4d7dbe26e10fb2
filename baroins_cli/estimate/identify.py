"""Self-calibration: the noise model identified from the log itself by maximum likelihood of the
filter's own innovations (baro against the INS prediction; a reference, when there is one,
enters as an extra measurement with its own noise and datum, but is not needed).

The likelihood is that of the engine's linear system (estimate/engine.py; one pass at the baro
rate per evaluation).  Parameters the config sets are held as given; the others are maximised
in the coordinates of their rows of the parameter table (estimate/params.py: natural log, or
linear), with bounds, by L-BFGS-B from a few starting points (estimate/search.py).  Intervals
come from the observed information (estimate/intervals.py); a parameter whose interval spans
more than a factor ``FLAT_FACTOR`` (a flat likelihood) is *undetermined*: it takes its row's
fallback, and the result says so.  A parameter at a bound is determined (the log shows it is
at most / at least that), with a one-sided interval, unless its row says a bound is not to be
trusted.

Long logs are decimated for the identification by the plan that calls it (estimate/plans.py):
the likelihood of a subset of baro samples, with the INS increments integrated between them,
is a likelihood of the same model.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace

import numpy as np

from . import params as T
from .engine import Policy, Prior, loglik
from .intervals import (CHI2_95_HALF, Z95, at_bounds, bound_reach, curvature_sd,
                        profile_intervals)
from .search import best_of, starting_points

#: 95 % interval wider than this factor: undetermined (log coordinates)
FLAT_FACTOR = 30.0
#: fuse's likelihood: innovations beyond 3 sigma count in |nu|, not nu^2
HUBER_NIS = 9.0
#: what the optimiser is told where the likelihood is not finite (L-BFGS-B needs a number)
NLL_UNUSABLE = 1e30
#: a log-coordinate half-width beyond this would overflow exp(): the interval is clipped there
EXP_MAX = 700.0
#: a log-coordinate sd beyond this is unbounded: its interval's width is infinite
SD_UNBOUNDED = 50.0
#: fewer epochs than this (or no run of 5): too short to identify anything
MIN_EPOCHS = 20
MIN_RUN = 5


@dataclass(frozen=True)
class Problem:
    """What the likelihood is of: the runs (estimate/engine.Epochs), their reference samples
    (or None), the prior, the state layout and the Huber threshold."""

    runs: list
    refs: list | None
    prior: Prior
    layout: object
    huber_nis: float = HUBER_NIS

    @property
    def has_ref(self) -> bool:
        return self.refs is not None and any(len(r) for r in self.refs)

    @property
    def regressors(self) -> set:
        """The names of the baro regressors every run carries (the terms' data)."""
        sets = [set(r.regressors or ()) for r in self.runs]
        return set.intersection(*sets) if sets else set()

    @property
    def n_epochs(self) -> int:
        return int(sum(len(r) for r in self.runs))

    @property
    def n_ref(self) -> int:
        return int(sum(len(r) for r in self.refs)) if self.has_ref else 0

    def loglik(self, p) -> float:
        """The log-likelihood of NoiseParams p over the runs of MIN_RUN epochs or more."""
        policy = Policy(huber_nis=self.huber_nis)
        tot = 0.0
        for i, r in enumerate(self.runs):
            if len(r) < MIN_RUN:
                continue
            ref = self.refs[i] if (self.has_ref and self.refs is not None) else None
            tot += loglik(r, p, self.prior, self.layout, policy, ref)
        return tot


def model_rows(free, layout, has_ref: bool, bounds: dict | None = None, regressors=()):
    """(the rows to identify, the rows asked for) of the names ``free``: those of the table
    (with ``bounds``' (lo, hi, log) replacing a row's), less those the model lacks (the bias
    walk without the bias state), the log cannot show (the reference's without one) or whose
    term's regressors (``regressors``: the names the runs carry) the log lacks."""
    over = bounds or {}
    rows = [replace(T.PARAM[k], lo=over[k][0], hi=over[k][1], log=over[k][2]) if k in over
            else T.PARAM[k] for k in free if k in T.PARAM]
    asked = [r.name for r in rows]
    rows = [r for r in rows if T.observable(r, layout, has_ref)
            and (r.term is None or r.term.available(regressors))]
    return rows, asked


def held_estimates(start, defaults, asked, rows, layout) -> dict:
    """The config keys not asked for, as the config gives them; one asked for that the log
    cannot show, at its default (its row's ``unobservable`` note)."""
    names = {r.name for r in rows}
    held = {p.name: T.ParamEstimate(getattr(start, p.name), None, T.CONFIG, True)
            for p in T.PARAMS if p.in_config and p.identified and p.name not in asked
            and T.in_model(p, layout)}
    for p in T.PARAMS:
        if p.in_config and p.name in asked and p.name not in names and p.needs == T.REFERENCE:
            held[p.name] = T.ParamEstimate(getattr(defaults, p.name), None, T.UNDETERMINED,
                                           False, p.unobservable)
    return held


def identify(runs, start, free, *, layout, prior: Prior = Prior(), refs=None,
             defaults=None, starts: int = 3, coarse: tuple | None = None,
             huber_nis: float = HUBER_NIS, bounds: dict | None = None,
             profile: tuple = ()) -> T.Calibration:
    """Maximum-likelihood estimates of the ``free`` parameters of ``start`` from the runs.

    Parameters
    ----------
    runs : the epochs (already decimated for speed if need be), one Epochs per gap-free run
    start : NoiseParams with every parameter set (the held ones at their given values, the
        free ones at a starting guess)
    free : names of NoiseParams fields to identify
    layout : the model's state layout (estimate/layout.py)
    refs : per run, the reference samples mapped to its epochs (or None: no reference)
    defaults : the fallback for undetermined parameters (default: ``start``)
    coarse : (runs, refs) of a sparser subset (fit, on every sample of a long log): the best
        start climbs there first (a fraction of the cost per evaluation), then is finished on
        ``runs``; fuse identifies long logs on one subset instead
    huber_nis : innovations beyond this NIS count in |nu| (robust to INS faults); log S is
        weighed so that clean Gaussian data give unbiased variances at any threshold
        (engine._ll_term); ``fit`` passes 25 (5 sigma), which leaves its likelihood that of
        Gaussian data on all but one sample in 10^6
    bounds : parameter -> (lower, upper, log?) replacing its row's (fit lowers the reference's
        white noise floor: a near-perfect reference held at 5 mm absorbs the INS's short-term
        error and pulls A ~25 % low)
    profile : parameters whose 95 % interval is the profile likelihood's (the others
        re-optimised at each trial value; the CHI2_95_HALF drop) instead of the curvature's;
        fit asks for it, fuse does not (the few dozen extra evaluations are fit's alone)
    """
    defaults = defaults or start
    prob = Problem(runs, refs, prior, layout, huber_nis)
    rows, asked = model_rows(free, layout, prob.has_ref, bounds, prob.regressors)
    cal = T.Calibration(params=start, n_epochs=prob.n_epochs, n_ref=prob.n_ref)
    held = held_estimates(start, defaults, asked, rows, layout)
    if not rows or not any(len(r) >= MIN_RUN for r in runs) or prob.n_epochs < MIN_EPOCHS:
        return _too_short(cal, held, rows, start, defaults)
    climb = _Climb(prob, rows, start)
    coarse_f = None
    if coarse is not None:
        cp = Problem(coarse[0], coarse[1], prior, layout, huber_nis)
        c_n = max(cp.n_epochs + (sum(len(r) for r in coarse[1]) if coarse[1] else 0), 1)
        coarse_f = (_Climb(cp, rows, start, climb.count).nll, c_n)
    v0 = [getattr(start, r.name) for r in rows]
    u0 = np.array([r.to_u(v) for r, v in zip(rows, v0)])
    cands = starting_points(rows, v0, u0, climb.lo, climb.hi, starts,
                            [p for p in T.PARAMS if p.grid is not None])
    best = best_of(climb.nll, cands, climb.lo, climb.hi, max(prob.n_epochs + prob.n_ref, 1),
                   starts, coarse_f)
    u_hat = np.clip(best.x, climb.lo, climb.hi)
    f_hat = climb.nll(u_hat)
    est, used = _estimates(climb, rows, u_hat, f_hat, defaults, profile)
    est = {**held, **est}
    return replace(cal, params=replace(start, **used), estimates=est,
                   ml={r.name: r.from_u(u_hat[j]) for j, r in enumerate(rows)},
                   loglik=-f_hat, evaluations=climb.count[0], converged=bool(best.success))


def _too_short(cal, held, rows, start, defaults) -> T.Calibration:
    """Too little to identify anything: the free ones at their defaults, undetermined."""
    if not rows:
        return replace(cal, estimates=held)
    est = dict(held)
    for r in rows:
        est[r.name] = T.ParamEstimate(getattr(defaults, r.name), None, T.UNDETERMINED, False,
                                      "the log is too short")
    return replace(cal, estimates=est, message="too few baro epochs to identify the noise "
                   "model: defaults used",
                   params=replace(start, **{r.name: getattr(defaults, r.name) for r in rows}))


class _Climb:
    """The negative log-likelihood over the free rows' coordinates (evaluations counted in
    ``count``, shared with a coarse subset's)."""

    def __init__(self, prob: Problem, rows, start, count=None):
        self.prob, self.rows, self.start = prob, rows, start
        self.count = count if count is not None else [0]
        self._lock = threading.Lock()
        self.lo = np.array([r.u_bounds()[0] for r in rows])
        self.hi = np.array([r.u_bounds()[1] for r in rows])

    def params_of(self, u):
        return replace(self.start, **{r.name: r.from_u(ui) for r, ui in zip(self.rows, u)})

    def nll(self, u) -> float:
        with self._lock:
            self.count[0] += 1
        tot = self.prob.loglik(self.params_of(u))
        if not math.isfinite(tot):
            return NLL_UNUSABLE
        return -tot


def _estimates(climb: _Climb, rows, u_hat, f_hat, defaults, profile) -> tuple[dict, dict]:
    """Each free row's estimate at the best u_hat: (name -> ParamEstimate, name -> value
    used)."""
    nll, lo_u, hi_u = climb.nll, climb.lo, climb.hi
    at_lo, at_hi = at_bounds(u_hat, lo_u, hi_u)
    names = [r.name for r in rows]
    inner = [j for j in range(len(rows)) if not (at_lo[j] or at_hi[j])]
    gone = {r.name for j, r in enumerate(rows) if at_lo[j] and r.absent}
    inner = [j for j in inner if rows[j].shape_of not in gone]   # no process: no shape
    sd, info = curvature_sd(nll, u_hat, f_hat, inner, lo_u, hi_u, [r.log for r in rows])
    edge = {j: rows[j].from_u(bound_reach(nll, u_hat, f_hat, j, lo_u, hi_u, bool(at_lo[j])))
            for j in range(len(rows)) if at_lo[j] or at_hi[j]}
    prof = {}
    if profile and info is not None:
        prof = profile_intervals(nll, f_hat, u_hat, lo_u, hi_u, info, sd,
                                 [names.index(k) for k in profile if k in names])
    est, used = {}, {}
    for j, row in enumerate(rows):
        est[row.name] = _classify(row, u_hat[j], sd[j], _side(at_lo[j], at_hi[j]),
                                  edge.get(j), prof.get(j), getattr(defaults, row.name))
        used[row.name] = est[row.name].value
    _absent_process(est, used, rows, defaults, {r.name for j, r in enumerate(rows) if at_lo[j]})
    _adopt_loose(est, used, rows, u_hat, nll)
    return est, used


def _side(lo: bool, hi: bool) -> str | None:
    return "lower" if lo else ("upper" if hi else None)


def _interval(row, u, sd) -> tuple[tuple, float]:
    """(the 95 % interval inside the bounds, its width: a factor (log) or 1 / inf (linear:
    within / beyond the row's flat half-width))."""
    if row.log:
        hw = min(Z95 * sd, EXP_MAX)
        ci = (math.exp(u - hw), math.exp(u + hw))
        width = math.exp(2 * Z95 * sd) if sd < SD_UNBOUNDED else math.inf
    else:
        ci = ((u - Z95 * sd) / row.u_per_unit, (u + Z95 * sd) / row.u_per_unit)
        width = 1.0 if Z95 * sd / row.u_per_unit < row.flat_halfwidth else math.inf
    return (max(ci[0], row.lo), min(ci[1], row.hi)), width


def _classify(row, u, sd, side, edge, prof, dv) -> T.ParamEstimate:
    """One free row's estimate at its best u (sd its curvature's; ``side`` "lower"/"upper" at a
    bound, with ``edge`` the value the likelihood lets it reach; ``prof`` its profile interval
    in u, or None; ``dv`` its default)."""
    lo, hi = row.lo, row.hi
    v = row.from_u(u)
    ci, width = _interval(row, u, sd)
    if side is not None and (edge in (lo, hi) or row.at_bound == T.UNTRUSTED):
        # (an untrusted bound: the data that teach it disagree beyond physics, e.g. a scale
        # at its bound: the reference and the baro disagree beyond any weather)
        return T.ParamEstimate(dv, (lo, hi), T.UNDETERMINED, False,
                               f"the likelihood is flat over its whole range; the default "
                               f"{dv:.3g} is used")
    if side is not None and not (row.log and _span(row, edge, side) > FLAT_FACTOR):
        ci = (lo, edge) if side == "lower" else (edge, hi)
        return T.ParamEstimate(v, ci, T.IDENTIFIED, True, f"at its {side} bound", bound=side)
    if width > FLAT_FACTOR or side is not None:
        pre = ""
        if side is not None:
            # at a bound, the log reaching a factor over FLAT_FACTOR from it: undetermined
            ci = (lo, edge) if side == "lower" else (edge, hi)
            pre = (f"at its {side} bound, but the log allows a factor "
                   f"{_span(row, edge, side):.3g} from it: ")
        e = _fallback(row, v, sd, ci, dv, pre, side)
        return e if side is None else replace(e, bound=side)
    if prof is not None:
        ci = (max(row.from_u(prof[0]), lo), min(row.from_u(prof[1]), hi))
        return T.ParamEstimate(v, ci, T.IDENTIFIED, True, "profile-likelihood interval")
    return T.ParamEstimate(v, ci, T.IDENTIFIED, True)


def _span(row, edge, side) -> float:
    """The factor a one-sided interval spans: from the bound to the likelihood's reach."""
    return (edge / row.lo) if side == "lower" else (row.hi / edge)


def _fallback(row, v, sd, ci, dv, pre="", side=None) -> T.ParamEstimate:
    """An undetermined row (the log bounds it only loosely): its fallback rule's value -- the
    default if the log allows it, else the nearest value it allows, unless the rule says
    otherwise (``pre``: the note's beginning; ``side``: the bound it is at, or None)."""
    if row.fallback == T.NEUTRAL:     # no value the log cannot vouch for
        note = row.flat_note.format(pct=100 * Z95 * sd / row.u_per_unit, lo=ci[0], hi=ci[1],
                                    neutral=row.neutral)
        return T.ParamEstimate(row.neutral, ci, T.UNDETERMINED, False, note)
    d0 = dv
    rule = row.lower_fallback if side == "lower" and row.lower_fallback else row.fallback
    if rule == T.DEFAULT_AT_MOST_BEST:
        # the safe side: (a correlated baro error the log cannot see is taken no larger than
        # the likelihood's best: fused then follows the baro at low frequency)
        dv = min(dv, v)
    why = None
    if rule == T.BEST_IF_DEFAULT_EXCLUDED and not ci[0] <= dv <= ci[1]:
        # the log bounds it away from the default: its best, not the edge of what it allows
        # (a 15-min paper flight, constant bias: a bias walk at the interval's top left the
        # smoother 1.25x the true-parameter one, its best 0.99x)
        dv, why = v, f" (the likelihood's best; the default {dv:.3g} is outside it)"
    dv = min(max(dv, ci[0]), ci[1])
    if why is None:
        why = "" if dv == d0 else " (the default clipped into it)"
    return T.ParamEstimate(dv, ci, T.UNDETERMINED, False,
                           pre + f"the likelihood is flat (95 % interval {ci[0]:.3g}-"
                           f"{ci[1]:.3g}); {dv:.3g} is used" + why)


def _absent_process(est, used, rows, defaults, at_lower) -> None:
    """With no process to speak of (a variance row at its lower bound, ``at_lower``, and used
    there), its shape rows mean nothing: their defaults (in place)."""
    for row in rows:
        parent = T.PARAM.get(row.shape_of) if row.shape_of else None
        e = est.get(parent.name) if parent is not None else None
        if (e is None or parent.name not in at_lower
                or used.get(parent.name, e.value) > parent.lo * (1 + 1e-9)):
            continue
        dv = getattr(defaults, row.name)
        est[row.name] = T.ParamEstimate(dv, None, T.UNDETERMINED, False,
                                        f"{parent.absent}: the default is used")
        used[row.name] = dv


def _adopt_loose(est, used, rows, u_hat, nll) -> None:
    """An undetermined row takes its fallback only where the log does not reject it (the
    likelihood may be flat along one side only: a variance the log bounds from above): where
    the fallback fits worse by more than CHI2_95_HALF, the likelihood's best is kept (in place;
    rows whose ``adopt_loose`` is False always keep their fallback)."""
    for j, row in enumerate(rows):
        k = row.name
        e = est[k]
        if e.determined or e.ci95 is None or not row.adopt_loose:
            continue
        trial = dict(used)
        trial[k] = e.value
        keep_ml = dict(used)
        keep_ml[k] = row.from_u(u_hat[j])
        f_def = nll(np.array([r.to_u(trial[r.name]) for r in rows]))
        f_ml = nll(np.array([r.to_u(keep_ml[r.name]) for r in rows]))
        if f_def - f_ml > CHI2_95_HALF:
            used[k] = keep_ml[k]
            est[k] = T.ParamEstimate(keep_ml[k], e.ci95, T.UNDETERMINED, False,
                                     f"loosely determined (95 % interval {e.ci95[0]:.3g}-"
                                     f"{e.ci95[1]:.3g}): the maximum-likelihood value is kept, "
                                     f"the default fits the log worse")
