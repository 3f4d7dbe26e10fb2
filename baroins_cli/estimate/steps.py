"""The steps of an identification plan after the search (estimate/plans.py strings them
together for fuse and for fit).  Each takes a Calibration and returns a new one; none modifies
what it is given.

* :func:`vet_delay` -- a reference latency the log cannot tell from none is not applied;
* :func:`guard_scale`, :func:`vet_scale` -- the scale only inside what baro and reference alone
  allow (their two slopes, :func:`scale_bracket`), their midpoint where the likelihood cannot
  pin it, 1 where the log cannot tell it from the standard atmosphere;
* :func:`widen_scale_for_drift` -- the scale's interval with the reference drifting as much as
  the log allows;
* :func:`refit_given_held` -- the others identified again beside the values the steps left;
* :func:`refine_on_all_epochs` -- Newton steps on many more epochs for the rows that ask
  (``Param.refine``);
* :func:`gm_needs_correlation_times`, :func:`note_reported_accuracy` -- fit's.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..core.stats import CHI2_3_95
from . import params as T
from .identify import FLAT_FACTOR, Problem, identify
from .intervals import Z95, AT_BOUND_TOL, bound_reach_quadratic
from .search import newton

#: baro-reference slopes this close: the scale is known from them
BRACKET_TIGHT = 0.005
#: an identified scale further than this outside the slopes was made by the INS model
BRACKET_SLACK = 0.01
#: the slow disagreement of baro and reference: their difference averaged over this window
SLOW_WINDOW_S = 10.0
#: a vetted value that moved by more than this share of its sd (and 1e-9) moved the others
MOVED_SD = 0.5
#: Newton's difference step in the refinements (log coordinates: 1 %)
REFINE_STEP = 0.01
#: a refinement's note ("refined on the baro's innovations ..."): a later one replaces it
_REFINED_BARO = "refined on the baro"


def _row_names(pred) -> list[str]:
    return [p.name for p in T.PARAMS if pred(p)]


def _process_gone(est) -> bool:
    """A variance row with shape rows (the correlated baro error) at its lower bound: no such
    process in the log."""
    for p in T.PARAMS:
        e = est.get(p.name)
        if p.absent and e is not None and at_floor(e.value, p):
            return True
    return False


def at_floor(v: float, row) -> bool:
    """v is the row's lower bound (to rounding)."""
    return v <= row.lo * (1 + 1e-9)


# ------------------------------------------------------------------------------ the delay
def vet_delay(cal: T.Calibration) -> T.Calibration:
    """A reference latency the log cannot tell from none is not applied."""
    row = T.PARAM["ref_delay_s"]
    e = cal.estimates.get(row.name)
    if e is None or e.ci95 is None or e.value == row.neutral:
        return cal
    if e.source == T.IDENTIFIED and not (e.ci95[0] <= row.neutral <= e.ci95[1]):
        return cal
    return cal.with_({row.name: T.ParamEstimate(
        row.neutral, e.ci95, "default", e.determined,
        f"the log's {e.value:.3f} s (95 % {e.ci95[0]:.3f}-{e.ci95[1]:.3f}) is consistent with "
        f"no latency: 0 is used")}, values={row.name: row.neutral})


# ------------------------------------------------------------------------------ the scale
def scale_bracket(t_s, z_m, t_ref_s, z_ref_m) -> tuple[float, float] | None:
    """The two least-squares slopes of baro on reference and of reference on baro (errors in
    both): the scale the log shows lies between them whatever the INS.  None with too little
    height change.  Used as a guard: a likelihood scale outside it absorbed an INS misfit."""
    t_ref = np.asarray(t_ref_s, float)
    z_ref = np.asarray(z_ref_m, float)
    ok = np.isfinite(t_ref) & np.isfinite(z_ref)
    t_ref, z_ref = t_ref[ok], z_ref[ok]
    if len(t_ref) < 10:
        return None
    o = np.argsort(t_ref, kind="stable")
    t_ref, z_ref = t_ref[o], z_ref[o]
    sel = (t_s >= t_ref[0]) & (t_s <= t_ref[-1])
    if sel.sum() < 10:
        return None
    y = np.asarray(z_m, float)[sel]
    x = np.interp(np.asarray(t_s, float)[sel], t_ref, z_ref)
    x = x - x.mean()
    y = y - y.mean()
    sxx, syy, sxy = float(x @ x), float(y @ y), float(x @ y)
    if sxx <= 0 or sxy <= 0:
        return None
    return sxy / sxx, syy / sxy


def slow_residual_std(t_s, z_m, t_ref_s, z_ref_m, slope: float,
                      window_s: float = SLOW_WINDOW_S) -> float:
    """Std of baro minus ``slope`` x reference (offset removed), averaged over ``window_s``: the
    slow disagreement (baro error, reference drift) that can tilt the baro-reference slopes."""
    from ..core.interp import finite_by_time

    t_ref, z_ref = finite_by_time(t_ref_s, z_ref_m)
    t = np.asarray(t_s, float)
    sel = (t >= t_ref[0]) & (t <= t_ref[-1])
    if sel.sum() < 10:
        return math.inf
    t = t[sel]
    r = np.asarray(z_m, float)[sel] - slope * np.interp(t, t_ref, z_ref)
    r = r - r.mean()
    # moving average over the window (by time: the baro may be sampled unevenly)
    c = np.concatenate([[0.0], np.cumsum(r)])
    lo = np.searchsorted(t, t - 0.5 * window_s)
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    avg = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)
    return float(np.std(avg))


def plausible_bracket(br) -> bool:
    """Baro and reference slopes inside the scale's bounds (air temperature)."""
    row = T.PARAM["scale"]
    return not (br[1] < row.lo or br[0] > row.hi)


def guarded_scale(e: T.ParamEstimate | None, br: tuple | None) -> T.ParamEstimate | None:
    """An identified scale outside the baro-reference slopes (``scale_bracket``, +-BRACKET_SLACK)
    was made by the INS model, not the weather: the replacement estimate (1, undetermined), or
    None when ``e`` stands."""
    if e is None or e.source != T.IDENTIFIED:
        return None
    if br is not None and br[0] - BRACKET_SLACK <= e.value <= br[1] + BRACKET_SLACK:
        return None
    txt = "no height change" if br is None else f"{br[0]:.3f}-{br[1]:.3f}"
    return T.ParamEstimate(1.0, e.ci95, T.UNDETERMINED, False,
                           f"the likelihood's {e.value:.4f} is outside what baro and reference "
                           f"alone allow ({txt}): the INS model, not the weather, made it; 1 is used")


def guard_scale(cal: T.Calibration, br: tuple | None) -> T.Calibration:
    """The calibration with :func:`guarded_scale`'s replacement, if any."""
    g = guarded_scale(cal.estimates.get("scale"), br)
    return cal if g is None else cal.with_({"scale": g}, values={"scale": 1.0})


def vet_scale(cal: T.Calibration, br, tau, z, t_ref, alt_ref) -> T.Calibration:
    """The scale fuse applies: the likelihood's only inside what baro and reference alone allow
    (:func:`guard_scale`); where the likelihood cannot pin it but the two slopes agree, their
    midpoint; and 1 wherever the log cannot tell it from the standard atmosphere."""
    row = T.PARAM["scale"]
    cal = guard_scale(cal, br)
    e = cal.estimates.get("scale")
    if (e is not None and e.source.startswith("default") and br is not None
            and br[1] - br[0] <= BRACKET_TIGHT and row.lo <= br[0] and br[1] <= row.hi):
        # the likelihood could not pin it, but baro against reference does, whatever the INS;
        # as far as the slow disagreement of the two (baro error, reference drift: the std
        # of their 10 s averages) over the height range lets it
        mid = 0.5 * (br[0] + br[1])
        span = float(np.ptp(z)) if len(z) else 0.0
        slow = slow_residual_std(tau, z, t_ref, alt_ref, mid)
        hw = BRACKET_TIGHT + 2.0 * slow / max(span, 1e-9)
        e = T.ParamEstimate(mid, (mid - hw, mid + hw), T.IDENTIFIED, True,
                            f"from the slopes of baro on reference and back ({br[0]:.4f}-{br[1]:.4f})")
        cal = cal.with_({"scale": e}, values={"scale": mid})
    if (e is not None and e.source == T.IDENTIFIED and e.ci95 is not None
            and e.ci95[0] <= row.neutral <= e.ci95[1] and e.value != row.neutral):
        # a scale the log does not tell from the standard atmosphere's: applying it would
        # add its error (a reference's slow drift along a climb looks like one) for nothing
        cal = cal.with_({"scale": T.ParamEstimate(
            row.neutral, e.ci95, "default", True,
            f"the log's {e.value:.4f} (95 % {e.ci95[0]:.4f}-{e.ci95[1]:.4f}) is consistent "
            f"with 1, the standard atmosphere: 1 is used")}, values={"scale": row.neutral})
    return cal


def widen_scale_for_drift(cal: T.Calibration, prob: Problem, defaults) -> T.Calibration:
    """The scale is learnt from the reference's height changes, so its interval depends on how
    far the reference may drift; when the log does not determine that drift (a random walk
    over a few minutes) or bounds it from above only (at its floor), the scale is identified
    again with the drift at the top of its interval (the safe side: a GPS drifting along a
    climb looks like a scale).  Where that fit cannot pin the scale, it is undetermined; where
    it can, the estimate stays the joint optimum's and its interval becomes the hull of both:
    with the reference drifting that much the scale is taught by the INS alone, whose model
    (A, bias walk) is surest of itself exactly where the log says least, so that fit's value
    is a bound on the assumption, not a better estimate (on a simulated 30-min paper flight it
    moved the scale from 1.0005 to 0.9956, 0.5 % outside what baro and GPS allow, at a lower
    likelihood: 14 m at 3 km, fused 8 m where 1 gives 0.9 m)."""
    e, rw = cal.estimates.get("scale"), cal.estimates.get("ref_rw_psd_m2_per_s")
    at_floor = rw is not None and rw.bound == "lower"
    if (e is None or rw is None or e.source != T.IDENTIFIED or (rw.determined and not at_floor)
            or rw.ci95 is None or not prob.refs):
        return cal
    hi = min(float(rw.ci95[1]), T.PARAM["ref_rw_psd_m2_per_s"].hi)
    if hi <= rw.value:
        return cal
    p = replace(cal.params, ref_rw_psd_m2_per_s=hi)
    c2 = identify(prob.runs, p, ["scale"], layout=prob.layout, prior=prob.prior, refs=prob.refs,
                  defaults=replace(defaults or p, ref_rw_psd_m2_per_s=hi), starts=1)
    e2 = c2.estimates.get("scale")
    if e2 is None or e2.ci95 is None:
        return cal
    if e2.source != T.IDENTIFIED:
        # with that drift the log does not determine the scale at all: it is undetermined
        # (the baro/reference slopes may still give it, vet_scale)
        return cal.with_({"scale": replace(
            e2, note=(e2.note + "; " if e2.note else "") + f"with the reference's drift at the "
            f"top of its interval ({hi:.2g} m^2/s; the log does not determine it)")},
            values={"scale": 1.0})
    lo_hi = (min(e.ci95[0], e2.ci95[0]), max(e.ci95[1], e2.ci95[1])) if e.ci95 else e2.ci95
    return cal.with_({"scale": replace(
        e, ci95=lo_hi, note=(e.note + "; " if e.note else "") + f"interval widened to take in "
        f"the scale with the reference's drift at the top of its interval ({hi:.2g} m^2/s, the "
        f"log does not determine it: {e2.value:.4f})")})


# ------------------------------------------------------------------------------ refits
def refit_given_held(cal: T.Calibration, prob: Problem, free, defaults, ml) -> T.Calibration:
    """The identification ends with some parameters not at the likelihood's joint best: a
    time constant the log cannot pin takes its default, a vetted value (the scale, the delay)
    is replaced by what the reference vouches for.  The others were found beside the values
    left behind (a large slow error and a scale trade off along a climb), so they are
    identified again with those held (``ml``: the vetted rows' values at the joint best).
    Without it a short log keeps, say, a 4 m^2 correlated error beside the default time
    constants that the log rejects, and its std is many times its error."""
    est = cal.estimates
    gone = _process_gone(est)
    shape_default = [k for k in _row_names(lambda p: p.shape_of) if k in free and k in est
                     and not gone and est[k].source.startswith("default")]
    vetted = _row_names(lambda p: p.vetted)

    def far(k):
        # moved by more than half its own sd: the others were found beside another value
        d = abs(getattr(cal.params, k) - ml[k])
        ci = est[k].ci95
        sd = ((ci[1] - ci[0]) / (2 * Z95) if ci is not None and math.isfinite(ci[1] - ci[0])
              else 0.0)
        return d > 1e-9 and d > MOVED_SD * sd
    moved = [k for k in vetted if k in free and k in est and far(k)]
    if not shape_default and not moved:
        return cal
    free2 = [k for k in free if k not in moved and k not in vetted and k not in shape_default
             and k in est and est[k].source != T.CONFIG]
    if not free2:
        return cal
    c2 = identify(prob.runs, cal.params, free2, layout=prob.layout, prior=prob.prior,
                  refs=prob.refs, defaults=defaults, starts=3)
    why = " and ".join(([", ".join(shape_default) + " at the default"] if shape_default else [])
                       + [f"{k} at {getattr(cal.params, k):.4g}" for k in moved])
    new = {k: replace(e, note=(e.note + "; " if e.note else "") + f"given {why}")
           for k, e in ((k, c2.estimates.get(k)) for k in free2) if e is not None}
    ml2 = dict(cal.ml)
    ml2.update({k: v for k, v in c2.ml.items() if k in free2})
    return replace(cal.with_(new), params=c2.params, ml=ml2, loglik=c2.loglik,
                   evaluations=cal.evaluations + c2.evaluations)


# ------------------------------------------------------------------------------ the safe side
#: chi2(3) 95 %: the correlated baro error's three rows (its variance and shape rows)
SAFE_GM_LR = CHI2_3_95
#: a correlated baro error completing fewer than this many e-folds or radians over the log is
#: slow: over it, it looks like the INS's own drift (a bias, a random walk)
SAFE_SLOW_RATE_T = 6.0


def _gm_rows() -> list[str]:
    """The correlated baro error's rows: its variance (``absent``) and its shape rows."""
    return _row_names(lambda p: p.absent or p.shape_of)


def _gm_in_doubt(cal: T.Calibration, duration_s: float) -> bool:
    """The correlated baro error as identified is one the log may not tell from INS drift: one
    of its rows undetermined or at a bound, or slower than the log."""
    es = [cal.estimates.get(k) for k in _gm_rows()]
    if any(e is not None and (e.source != T.IDENTIFIED or not e.determined
                              or e.bound is not None) for e in es):
        return True
    p = cal.params
    return max(p.beta_per_s, p.omega_rad_per_s) * duration_s < SAFE_SLOW_RATE_T


def safe_side(cal: T.Calibration, prob: Problem, free, defaults, duration_s: float,
              force: bool = False) -> tuple[T.Calibration, bool]:
    """When the log cannot tell the INS's drift from a slow baro error, the explanation that
    keeps the fused altitude with the baro at low frequency: no correlated baro error, unless
    the likelihood rejects that (a likelihood-ratio test, SAFE_GM_LR; ``force``: whatever it
    says).  Returns (the calibration, whether it changed).  Without it a 51-s flight indoors
    (mocap truth) read its INS drift as a 0.5-m baro error at beta 0.001 and the fused
    altitude followed the INS away from the baro (1.9x the baro's error)."""
    var = next(p for p in T.PARAMS if p.absent)
    est = cal.estimates
    floor = var.lo
    s2 = est.get(var.name)
    if (var.name not in free or s2 is None or s2.source == T.CONFIG or cal.loglik is None
            or at_floor(s2.value, var) or not (force or _gm_in_doubt(cal, duration_s))):
        return cal, False
    gm = _gm_rows()
    free0 = [k for k in free if k not in gm and k in est and est[k].source != T.CONFIG]
    c0 = identify(prob.runs, replace(cal.params, **{var.name: floor}), free0,
                  layout=prob.layout, prior=prob.prior, refs=prob.refs, defaults=defaults,
                  starts=3)
    if c0.loglik is None:
        return cal, False
    lr = 2.0 * (cal.loglik - c0.loglik)
    if lr >= SAFE_GM_LR and not force:
        return cal, False
    why = (f"the log cannot tell a slow baro error from the INS's drift (likelihood ratio "
           f"{max(lr, 0.0):.2f} < {SAFE_GM_LR}): none is assumed, the safe side (the fused "
           f"altitude follows the baro at low frequency)")
    new = {k: c0.estimates[k] for k in free0 if k in c0.estimates}
    new[var.name] = T.ParamEstimate(floor, s2.ci95, T.UNDETERMINED, False, why)
    params = c0.params
    for k in _row_names(lambda p: p.shape_of == var.name):
        e = est.get(k)
        if e is not None and e.source != T.CONFIG:
            dv = getattr(defaults or cal.params, k)
            new[k] = T.ParamEstimate(dv, None, T.UNDETERMINED, False,
                                     f"no correlated baro error assumed (see {var.name})")
            params = replace(params, **{k: dv})
    ml = {**cal.ml, **c0.ml}
    out = replace(cal.with_(new), params=params, ml=ml, loglik=c0.loglik,
                  evaluations=cal.evaluations + c0.evaluations)
    return out.with_note(why), True


def _refine_candidate(e) -> bool:
    if e.source == T.IDENTIFIED:
        return e.determined and e.bound is None
    # flat where the reference's share decided, the baro's innovations may pin it
    return e.source == T.UNDETERMINED and e.ci95 is not None and e.bound is None


def _refine_rows(est, phase: str) -> list[str]:
    rows = sorted((p for p in T.PARAMS if p.refine is not None and p.refine[0] == phase),
                  key=lambda p: p.refine[1])
    return [p.name for p in rows if p.name in est and _refine_candidate(est[p.name])]


def refine_on_all_epochs(cal: T.Calibration, prob: Problem, joint: Problem | None = None,
                         every: bool = False) -> T.Calibration:
    """Newton steps on the baro's innovations for the EVERY_EPOCH rows (those identified inside
    their bounds) on every epoch of the log (``prob``), the others held; their intervals from
    its curvature.  With ``joint`` (the log at joint_stride's epochs, with the reference
    samples or none; ``every``: it is ``prob`` itself), the JOINT rows (the baro error) are
    refined with them there first (the reference's own parameters held), and the intervals of
    the EVERY_EPOCH rows on every epoch then widened by what the others' uncertainty adds to
    theirs on the joint epochs.  About 20 passes over the log (~0.5 s on an hour at 50 Hz),
    and 60 over the joint epochs.

    The white noise and the accelerometer's set the size of the innovations the fused output
    rests on: a long log's subset leaves them 2 % off (the mean NIS of an hour's 10^5 updates
    is then far outside its +-0.6 % band), and a reference's own misfit (its lag, its drift)
    pulls them from the values that make the baro's innovations consistent.  The baro error's
    size and time constants are refined with them first, on many more epochs evenly spread
    over the log: the identification's subset holds a fraction of what a long log says about
    them (on a 2-h aircraft flight omega's interval was 2.3x as wide as the exact
    likelihood's), and A identified with them held has the interval of A given them, too
    narrow where they trade off (the INS's slow drift and the baro error's slow part look
    alike).  Without the reference a short log's baro alone mistook the slow error's shape (a
    300-s catapult flight: beta 0.026 /s for a true 0.04, filter 1.13x the true-parameter one)."""
    est = cal.estimates
    names = _refine_rows(est, T.EVERY_EPOCH)
    gm = _refine_rows(est, T.JOINT)
    if any(p.absent and at_floor(getattr(cal.params, p.name), p) for p in T.PARAMS):
        gm = []          # no correlated baro error: its time constants mean nothing
    inflate = {}
    if gm and joint is not None:
        # the undetermined noise parameters at the likelihood's best, not at their fallbacks:
        # the baro error is refined where it was identified (along a flat A the two trade off:
        # a 155-s copter's baro error given A's default 0.01 was sigma2 8.6, beta 0.18 against
        # the joint best's 14.3, 0.11 and a true 11.6, 0.14); the fallbacks are used after
        at_ml = {k: cal.ml[k] for k in _row_names(lambda p: p.hold_at_best)
                 if k in est and k in cal.ml and est[k].source.startswith("default")}
        same = joint.runs is prob.runs
        where = "at every epoch" if same else f"at {joint.n_epochs} epochs over the log"
        note = (f"refined with the reference {where}" if joint.refs is not None
                else f"refined on the baro's innovations {where}")
        cal_j, inflate, at = _refine(cal, joint, gm + names, {}, note,
                                     replace(cal.params, **at_ml))
        if any(k in gm for k in at):
            # the baro error's size or a time constant ran to a bound in the joint
            # refinement: the identification's estimate stands
            inflate = {}
        else:
            cal = cal_j
            if every:
                return cal
    if names:
        cal, _, _ = _refine(cal, prob, names, inflate,
                            "refined on the baro's innovations at every epoch")
    return cal


def _refine(cal, prob: Problem, names, inflate, note, base=None):
    """One refinement of ``names`` on ``prob``'s runs (see :func:`refine_on_all_epochs`), the
    others at their values in ``base`` (default ``cal.params``) meanwhile; the variances of the
    parameters in ``inflate`` multiplied by its factors, ``note`` appended to theirs.  Returns
    (the new calibration; per EVERY_EPOCH row refined, the factor by which its variance with
    the others free exceeds that with the others held: the next refinement's ``inflate``; the
    parameters that ended at a bound)."""
    if not names:
        return cal, {}, []
    base = cal.params if base is None else base
    rows = [T.PARAM[k] for k in names]
    assert all(r.log for r in rows)

    def nll(u):
        # not clipped into the bounds: the difference stencil of a parameter at its bound
        # reaches past it (all of these are positive scales, in log coordinates)
        tot = prob.loglik(replace(base, **{k: math.exp(x) for k, x in zip(names, u)}))
        return -tot if math.isfinite(tot) else math.inf

    n = len(names)
    u = np.array([r.to_u(getattr(cal.params, r.name)) for r in rows])
    lo = np.array([r.u_bounds()[0] for r in rows])
    hi = np.array([r.u_bounds()[1] for r in rows])
    res = newton(nll, u, lo, hi, np.full(n, REFINE_STEP))
    if res is None:
        return cal, {}, []
    u, _, g, H, at = res
    fr = [j for j in range(n) if j not in at]
    cov_all = np.linalg.inv(H)
    var = np.full(n, np.nan)
    if fr:
        var[fr] = np.diag(np.linalg.inv(H[np.ix_(fr, fr)]))
    for j, k in enumerate(names):
        var[j] *= inflate.get(k, 1.0)
    wide = [k for j, k in enumerate(names)
            if j in fr and math.exp(2 * Z95 * math.sqrt(var[j])) > FLAT_FACTOR]
    for j in at:          # held at a bound that the log allows it far from: flat too
        lower = u[j] <= lo[j] + AT_BOUND_TOL
        r = bound_reach_quadratic(g[j], cov_all[j, j] * inflate.get(names[j], 1.0), lo[j],
                                  hi[j], u[j], lower)
        if abs(r - u[j]) > math.log(FLAT_FACTOR):
            wide.append(names[j])
    if wide:      # still flat: the others alone (and these as they were)
        rest = [k for k in names if k not in wide]
        return (_refine(cal, prob, rest, inflate, note, base) if rest else (cal, {}, []))
    out = {}
    nf = [j for j, k in enumerate(names) if T.PARAM[k].refine[0] == T.EVERY_EPOCH and j in fr]
    if len(nf) < len(fr) and nf:
        sub = np.diag(np.linalg.inv(H[np.ix_(nf, nf)]))
        for q, j in enumerate(nf):
            out[names[j]] = float(var[j] / sub[q])
    new = _refined_estimates(cal.estimates, rows, u, g, cov_all, var, (lo, hi, at),
                             inflate, note)
    return (cal.with_(new, values={k: e.value for k, e in new.items()}), out,
            [names[j] for j in at])


def _refined_estimates(est, rows, u, g, cov_all, var, bounds, inflate, note) -> dict:
    """The refined rows' estimates: at a bound, the quadratic reach of the likelihood;
    inside, the curvature's interval (widened by ``inflate``); ``note`` replaces an earlier
    refinement's on the baro."""
    lo, hi, at = bounds
    new = {}
    for j, row in enumerate(rows):
        k = row.name
        x = u[j]
        v = row.from_u(x)
        if j in at:
            lower = x <= lo[j] + AT_BOUND_TOL
            reach = row.from_u(bound_reach_quadratic(g[j], cov_all[j, j] * inflate.get(k, 1.0),
                                                     lo[j], hi[j], x, lower))
            ci = (row.lo, reach) if lower else (reach, row.hi)
            why = f"{note}, at its {'lower' if lower else 'upper'} bound"
        else:
            s = math.sqrt(var[j])
            ci = (max(math.exp(x - Z95 * s), row.lo), min(math.exp(x + Z95 * s), row.hi))
            why = note + (" (its interval widened by the baro error's uncertainty)"
                          if inflate.get(k, 1.0) > 1.0 else "")
        earlier = est[k].note.split("; " + _REFINED_BARO)[0]
        if earlier.startswith(_REFINED_BARO):
            earlier = ""
        new[k] = T.ParamEstimate(v, ci, T.IDENTIFIED, True,
                                 (earlier + "; " if earlier else "") + why)
    return new


# ------------------------------------------------------------------------------ fit's
#: a record shorter than this many correlation times 1/beta does not determine the baro's
#: Gauss-Markov part (sigma2, beta, omega): its likelihood is far from quadratic there, and
#: intervals from the curvature would not keep their coverage
MIN_CORR_TIMES = 10.0


def fall_back(cal: T.Calibration, k: str, default: float, note: str) -> T.Calibration:
    """Parameter ``k`` is undetermined: its ``default`` is used, ``note`` says why."""
    return cal.with_({k: T.ParamEstimate(default, cal.estimates[k].ci95, T.UNDETERMINED, False,
                                         note)}, values={k: default})


def gm_needs_correlation_times(cal: T.Calibration, defaults, duration_s: float) -> T.Calibration:
    """The baro's Gauss-Markov parameters (the rows the variance row's ``absent`` process holds)
    fall back to ``defaults`` on a record shorter than MIN_CORR_TIMES correlation times, and
    all of them when the variance or the decay rate is undetermined."""
    gm = ("sigma2_m2", "beta_per_s", "omega_rad_per_s")
    b = cal.estimates.get("beta_per_s")
    if b is not None and b.determined and duration_s * b.value < MIN_CORR_TIMES:
        n_ct = duration_s * b.value
        for k in gm:
            e = cal.estimates.get(k)
            if e is None or not e.determined:
                continue
            cal = fall_back(cal, k, getattr(defaults, k),
                            f"the record spans {n_ct:.1f} correlation times 1/beta "
                            f"(< {MIN_CORR_TIMES:g}): the correlated baro error is not "
                            f"determined (likelihood's value {e.value:.3g})")
    # sigma2, beta and omega describe one process: with its variance or its time constant
    # undetermined, the others mean nothing on their own
    lost = [k for k in gm[:2] if k in cal.estimates and not cal.estimates[k].determined]
    for k in gm:
        e = cal.estimates.get(k)
        if lost and e is not None and e.determined:
            cal = fall_back(cal, k, getattr(defaults, k),
                            f"{' and '.join(lost)} undetermined: the correlated baro "
                            f"error is not determined (likelihood's value {e.value:.3g})")
    return cal


def note_reported_accuracy(cal: T.Calibration, std_median_m: float | None) -> T.Calibration:
    """With the receiver's accuracy weighting the reference samples (their median reported
    accuracy ``std_median_m``), say that the reference white noise is that of a sample at the
    median reported accuracy."""
    rw = cal.estimates.get("ref_white_std_m")
    if not std_median_m or rw is None or not rw.determined:
        return cal
    # the receiver's accuracy weights the samples; their scale is the likelihood's
    return cal.with_({"ref_white_std_m": replace(rw, note=(
        (rw.note + "; " if rw.note else "") + f"at the median reported vertical accuracy "
        f"{std_median_m:.3g} m (the receiver's figure x {rw.value / std_median_m:.2f}); "
        f"each sample weighted by its reported accuracy"))})
