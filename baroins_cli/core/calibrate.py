"""Self-calibration: the noise model identified from the log itself by maximum likelihood of the
filter's own innovations (baro against the INS prediction; a reference, when there is one,
enters as an extra measurement with its own noise and datum, but is not needed).

The likelihood is that of core/vertical.py's linear system (one filter pass at the baro rate
per evaluation).  Parameters the config sets are held as given; the others are maximised in
natural-log coordinates (the scale factor linearly) with bounds, by L-BFGS-B from a few
starting points.  Intervals come from the observed information (a numerical Hessian of the
log-likelihood in those coordinates); a parameter whose interval spans more than a factor
``FLAT_FACTOR`` (a flat likelihood) is *undetermined*: it falls back to its default, and the
result says so.  A parameter at a bound is determined (the log shows it is at most / at least
that), with a one-sided interval.

Long logs are decimated for the identification (about ``MAX_EPOCHS`` epochs, chosen by
core/runs.py ``cal_subset``: half spread evenly, half in short full-rate bursts, so that white
noise and a fast-decorrelating error stay distinguishable); the likelihood of a subset of baro
samples, with the INS increments integrated between them, is a likelihood of the same model;
the final filter then runs on every sample.  The climbs start from the best two of a set of
starting points (the given one, a noisier and a quieter INS, a grid over the baro's correlated
and white shares, which holds a nearly white-only and a far noisier baro).
"""
from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass, field, replace

import numpy as np

from .vertical import Epochs, NoiseParams, Policy, Prior, Reference, loglik

# parameter -> (lower, upper, log coordinates?)
BOUNDS = {
    "accel_psd_m2_per_s3": (1e-7, 1e2, True),
    "bias_psd_m2_per_s5": (1e-12, 1e-2, True),
    "sigma2_m2": (1e-4, 1e3, True),
    "beta_per_s": (1e-3, 2.0, True),
    "omega_rad_per_s": (1e-3, 3.0, True),
    "white_noise_std_m": (2e-3, 30.0, True),
    "scale": (0.9, 1.1, False),          # air 30 degC colder .. warmer than ISA
    "ref_white_std_m": (5e-3, 50.0, True),
    "ref_rw_psd_m2_per_s": (1e-8, 1.0, True),
    "ref_delay_s": (-0.2, 1.0, False),   # the reference's latency
    # the baro's physics (core/physics.py): linear coefficients of known regressors
    "thrust_pa": (-2000.0, 2000.0, False),
    "wcf_fwd": (-2.0, 2.0, False), "wcf_bck": (-2.0, 2.0, False),
    "wcf_rgt": (-2.0, 2.0, False), "wcf_lft": (-2.0, 2.0, False),
    "wcf_up": (-2.0, 2.0, False), "wcf_dn": (-2.0, 2.0, False),
    "ground_offset_m": (-10.0, 10.0, False),
    "temp_coef_m_per_c": (-2.0, 2.0, False),
}
#: linear coordinates: u = value x LIN_U (default LIN_SCALE): a unit of u about a like change of
#: the likelihood for every parameter (the scale in 2 %, 100 Pa of propwash, 0.1 of a wcf ...)
LIN_U = {"thrust_pa": 0.01, "ground_offset_m": 5.0, "temp_coef_m_per_c": 20.0,
         **{f"wcf_{d}": 10.0 for d in ("fwd", "bck", "rgt", "lft", "up", "dn")}}
#: the physics coefficients: adopted only where the likelihood-ratio test says so
PHYSICS = tuple(k for k in LIN_U)
CHI2_1_95 = 3.841
# linear parameters: undetermined when their 95 % half-width exceeds this
LIN_FLAT = {"scale": 0.02, "ref_delay_s": 0.05, "thrust_pa": 1e9, "ground_offset_m": 1e9,
            "temp_coef_m_per_c": 1e9, **{f"wcf_{d}": 1e9 for d in ("fwd", "bck", "rgt", "lft",
                                                                 "up", "dn")}}
CONFIG_KEY = {   # parameter -> (config section, key)
    "accel_psd_m2_per_s3": ("accelerometer", "psd_m2_per_s3"),
    "bias_psd_m2_per_s5": ("accelerometer", "bias_psd_m2_per_s5"),
    "sigma2_m2": ("baro_error", "sigma2_m2"),
    "beta_per_s": ("baro_error", "beta_per_s"),
    "omega_rad_per_s": ("baro_error", "omega_rad_per_s"),
    "white_noise_std_m": ("baro_error", "white_noise_std_m"),
    "scale": ("baro_error", "scale"),
    **{k: ("baro_error", k) for k in ("thrust_pa", "wcf_fwd", "wcf_bck", "wcf_rgt", "wcf_lft",
                                      "wcf_up", "wcf_dn", "ground_offset_m", "temp_coef_m_per_c")},
}
MAX_EPOCHS = 2000
BRACKET_TIGHT = 0.005      # baro-reference slopes this close: the scale is known from them
FLAT_FACTOR = 30.0          # 95 % interval wider than this factor: undetermined
HUBER_NIS = 9.0             # likelihood: innovations beyond 3 sigma count in |nu|, not nu^2


_POOL = None
_POOL_LOCK = threading.Lock()


def _forget_pool() -> None:
    """In a forked child the pool's threads do not exist: a new pool is made on first use
    (batch's forkserver warms up with a fuse, then forks its workers)."""
    global _POOL, _POOL_LOCK
    _POOL = None
    _POOL_LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def release_pool() -> None:
    """Stop pmap's worker thread (idle between calls; the next pmap makes a new one).
    The console entry calls it before deciding how to exit: the pool's thread is not a
    daemon, and a live non-daemon thread sends it down the slow interpreter shutdown."""
    global _POOL
    with _POOL_LOCK:
        pool, _POOL = _POOL, None
    if pool is not None:
        pool.shutdown(wait=True)


def pmap(f, points) -> list:
    """[f(x) for x in points], in two halves at once on a machine with two cores or more: the
    likelihood pass releases the GIL (the kernels of vertical._KF are nogil), so a gradient's
    or a Hessian's stencil costs about half.  The second half goes to one worker thread, the first is the
    caller's: one hand-over per call instead of one per point (the hour log's identification
    5-8 % less CPU than two workers taking the points one by one).  Results are those of the
    serial loop, in order; an error is the first the serial loop would meet."""
    global _POOL
    points = list(points)
    if len(points) < 2 or (os.cpu_count() or 1) < 2:
        return [f(x) for x in points]
    with _POOL_LOCK:
        if _POOL is None:
            from concurrent.futures import ThreadPoolExecutor
            _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="baroins-ll")
        pool = _POOL
    half = (len(points) + 1) // 2
    tail = pool.submit(lambda: [f(x) for x in points[half:]])
    try:
        head = [f(x) for x in points[:half]]
    except BaseException:
        from concurrent.futures import wait
        wait([tail])                # it may still be running f: never leave it behind
        raise
    return head + tail.result()


def forward_gradient(f, x, lo, hi, eps: float = 1e-4):
    """(f(x), forward-difference gradient) with absolute step ``eps``, backward where x + eps
    leaves the upper bound (scipy's 2-point scheme for L-BFGS-B), the n + 1 evaluations by
    :func:`pmap`."""
    x = np.asarray(x, float)
    h = np.where(x + eps <= hi, eps, -eps)
    steps = np.diag(h)
    fs = pmap(f, [x] + [x + steps[i] for i in range(len(x))])
    return fs[0], (np.array(fs[1:]) - fs[0]) / h


def central_grad_hess(f, u, f0, h, with_hess: bool = True):
    """Central-difference gradient and (with ``with_hess``) Hessian of f at u (f0 = f(u)),
    step h[i] on axis i: the stencil +-h on each axis, then the four corners of each pair,
    evaluated at once by :func:`pmap`.  Returns (g, H or None)."""
    u = np.asarray(u, float)
    n = len(u)

    def pt(*steps):
        x = u.copy()
        for i, st in steps:
            x[i] += st
        return x

    pairs = [(i, k) for i in range(n) for k in range(i)] if with_hess else []
    stencil = [pt((i, h[i])) for i in range(n)] + [pt((i, -h[i])) for i in range(n)]
    for i, k in pairs:
        stencil += [pt((i, h[i]), (k, h[k])), pt((i, h[i]), (k, -h[k])),
                    pt((i, -h[i]), (k, h[k])), pt((i, -h[i]), (k, -h[k]))]
    fv = pmap(f, stencil)
    fp, fm = np.array(fv[:n]), np.array(fv[n:2 * n])
    g = (fp - fm) / (2 * np.asarray(h))
    if not with_hess:
        return g, None
    H = np.zeros((n, n))
    for i in range(n):
        H[i, i] = (fp[i] - 2 * f0 + fm[i]) / h[i] ** 2
    for q, (i, k) in enumerate(pairs):
        a, b, c, d = fv[2 * n + 4 * q: 2 * n + 4 * q + 4]
        H[i, k] = H[k, i] = (a - b - c + d) / (4 * h[i] * h[k])
    return g, H


@dataclass(frozen=True)
class ParamEstimate:
    """One parameter: the value used, its 95 % interval, and where the value comes from."""

    value: float
    ci95: tuple | None
    source: str               # "config" | "identified" | "default (undetermined)"
    determined: bool
    note: str = ""


@dataclass
class Calibration:
    """The result of :func:`calibrate`: the parameters used and how they were found."""

    params: NoiseParams
    estimates: dict = field(default_factory=dict)     # name -> ParamEstimate
    loglik: float | None = None
    n_epochs: int = 0
    decimation: int = 1
    n_ref: int = 0
    evaluations: int = 0
    converged: bool = True
    message: str = ""
    ml: dict = field(default_factory=dict)    # name -> the likelihood's joint best (free ones)
    #: physics coefficient -> (estimate, (lo95, hi95) or None, adopted, likelihood ratio): the
    #: likelihood's estimate whether adopted or not (runs._adopt_physics)
    physics: dict = field(default_factory=dict)

    def identified(self) -> list[str]:
        return [k for k, e in self.estimates.items() if e.source == "identified"]


REF_ONLY = ("scale", "ref_white_std_m", "ref_rw_psd_m2_per_s", "ref_delay_s")   # need a reference
LIN_SCALE = 50.0     # linear coordinates (the scale factor) in units of 2 %: curvatures alike


def _span(lo, edge, hi, at_lo) -> float:
    """The factor a one-sided interval spans: from the bound to the likelihood's reach."""
    return (edge / lo) if at_lo else (hi / edge)


def _to_u(name, v, B=BOUNDS):
    lo, hi, lg = B[name]
    v = min(max(v, lo), hi)
    return math.log(v) if lg else v * LIN_U.get(name, LIN_SCALE)


def _from_u(name, u, B=BOUNDS):
    lo, hi, lg = B[name]
    v = math.exp(u) if lg else u / LIN_U.get(name, LIN_SCALE)
    return min(max(v, lo), hi)


def _u_bounds(name, B=BOUNDS):
    lo, hi, lg = B[name]
    s = LIN_U.get(name, LIN_SCALE)
    return (math.log(lo), math.log(hi)) if lg else (lo * s, hi * s)


def calibrate(runs: list[Epochs], start: NoiseParams, free: list[str], *, with_bias: bool,
              prior: Prior = Prior(), refs: list[Reference] | None = None,
              defaults: NoiseParams | None = None, starts: int = 3,
              coarse: tuple | None = None, huber_nis: float = HUBER_NIS,
              bounds: dict | None = None, profile: tuple = ()) -> Calibration:
    """Maximum-likelihood estimates of the ``free`` parameters of ``start`` from the runs.

    Parameters
    ----------
    runs : the epochs (already decimated for speed if need be), one Epochs per gap-free run
    start : NoiseParams with every parameter set (the held ones at their given values, the
        free ones at a starting guess)
    free : names of NoiseParams fields to identify
    with_bias : the bias state is in the model
    refs : per run, the reference samples mapped to its epochs (or None: no reference)
    defaults : the fallback for undetermined parameters (default: ``start``)
    coarse : (runs, refs) of a sparser subset (fit, on every sample of a long log): the best
        start climbs there first (a fraction of the cost per evaluation), then is finished on
        ``runs``; fuse identifies long logs on one subset instead (core/runs.cal_subset)
    huber_nis : innovations beyond this NIS count in |nu| (robust to INS faults); log S is
        weighed so that clean Gaussian data give unbiased variances at any threshold
        (vertical._ll_term); ``fit`` passes 25 (5 sigma), which leaves its likelihood that of
        Gaussian data on all but one sample in 10^6
    bounds : parameter -> (lower, upper, log?) replacing BOUNDS' entry (fit lowers the
        reference's white noise floor: a near-perfect reference held at 5 mm absorbs the INS's
        short-term error and pulls A ~25 % low)
    profile : parameters whose 95 % interval is the profile likelihood's (the others
        re-optimised at each trial value; the 1.92 drop of chi2(1)) instead of the curvature's;
        fit asks for it, fuse does not (the few dozen extra evaluations are fit's alone)
    """
    from scipy.optimize import minimize

    defaults = defaults or start
    has_ref = refs is not None and any(len(r) for r in refs)
    B = {**BOUNDS, **(bounds or {})}
    free = [f for f in free if f in B]
    asked = list(free)
    if not has_ref:
        free = [f for f in free if f not in REF_ONLY]
    if not with_bias:
        free = [f for f in free if f != "bias_psd_m2_per_s5"]
    policy = Policy(huber_nis=huber_nis)
    n_ep = int(sum(len(r) for r in runs))
    n_ref = int(sum(len(r) for r in refs)) if has_ref else 0
    runs_ok = [(i, r) for i, r in enumerate(runs) if len(r) >= 5]
    cal = Calibration(params=start, n_epochs=n_ep, n_ref=n_ref)
    held = {k: ParamEstimate(getattr(start, k), None, "config", True) for k in CONFIG_KEY
            if k not in asked and not (k == "bias_psd_m2_per_s5" and not with_bias)}
    if "scale" in asked and "scale" not in free:      # only a reference shows the scale
        held["scale"] = ParamEstimate(getattr(defaults, "scale"), None, "default (undetermined)",
                                      False, "no usable reference: the scale is not observable")
    if not free or not runs_ok or n_ep < 20:
        cal.estimates = held
        if free:
            cal.message = "too few baro epochs to identify the noise model: defaults used"
            for k in free:
                cal.estimates[k] = ParamEstimate(getattr(defaults, k), None,
                                                 "default (undetermined)", False,
                                                 "the log is too short")
            cal.params = replace(start, **{k: getattr(defaults, k) for k in free})
        return cal

    nevals = [0]
    count_lock = threading.Lock()

    def params_of(u):
        return replace(start, **{k: _from_u(k, ui, B) for k, ui in zip(free, u)})

    def make_nll(rs, rf):
        ok_ = [(i, r) for i, r in enumerate(rs) if len(r) >= 5]

        def f(u):
            with count_lock:
                nevals[0] += 1
            p = params_of(u)
            tot = 0.0
            for i, r in ok_:
                ref = rf[i] if (has_ref and rf is not None) else None
                tot += loglik(r, p, prior, with_bias, policy, ref)
            if not math.isfinite(tot):
                return 1e30
            return -tot
        return f

    nll = make_nll(runs, refs)

    bnds = [_u_bounds(k, B) for k in free]
    u0 = np.array([_to_u(k, getattr(start, k), B) for k in free])
    cands = [u0]
    # a few other starting points: noisier and quieter INS, white-only baro
    for a_mult, s2_mult in ((100.0, 0.01), (0.01, 1.0), (1.0, 0.0001))[:max(0, starts - 1)]:
        u = u0.copy()
        for j, k in enumerate(free):
            if k == "accel_psd_m2_per_s3":
                u[j] = _to_u(k, getattr(start, k) * a_mult, B)
            if k == "sigma2_m2":
                u[j] = _to_u(k, getattr(start, k) * s2_mult, B)
        cands.append(np.clip(u, [b[0] for b in bnds], [b[1] for b in bnds]))
    # a coarse grid over the baro's correlated and white shares (one evaluation each: the
    # climbs start from the best of all): a GM error taken for white noise, or the reverse,
    # is a local optimum the climb does not leave
    if starts > 1 and "sigma2_m2" in free and "white_noise_std_m" in free:
        js, jw = free.index("sigma2_m2"), free.index("white_noise_std_m")
        for s2 in (1e-2, 1.0, 1e2):
            for w in (0.05, 0.5, 5.0):
                u = u0.copy()
                u[js], u[jw] = _to_u("sigma2_m2", s2, B), _to_u("white_noise_std_m", w, B)
                cands.append(u)
    best = None
    scale_n = max(n_ep + n_ref, 1)

    def fit(u, maxiter, f=None, n=None):
        f = f or nll
        n = n or scale_n
        lo_b = np.array([b[0] for b in bnds])
        hi_b = np.array([b[1] for b in bnds])

        def fg(x):
            v, g = forward_gradient(f, x, lo_b, hi_b)
            return v / n, g / n
        return minimize(fg, u, jac=True, method="L-BFGS-B", bounds=bnds,
                        options={"maxiter": maxiter, "ftol": 1e-8, "gtol": 1e-5})

    # the best starting point to convergence; the second best a few steps, and on only if it
    # got below the first (another basin)
    f_starts = pmap(nll, cands)
    order = np.argsort(f_starts)
    u_first = cands[order[0]]
    if coarse is not None:
        c_runs, c_refs = coarse
        c_n = max(sum(len(r) for r in c_runs) + (sum(len(r) for r in c_refs) if c_refs else 0), 1)
        u_first = fit(u_first, 200, make_nll(c_runs, c_refs), c_n).x
    trial = [fit(u_first, 200)]
    if len(cands) > 1 and starts > 1:
        # the second best too, a few steps, and on to convergence only if it got below the
        # first (another, deeper basin)
        r2 = fit(cands[order[1]], 15)
        if r2.fun < trial[0].fun - 1e-9:
            r2 = fit(r2.x, 200)
        trial.append(r2)
    best = min(trial, key=lambda r: r.fun)
    if os.environ.get("BAROINS_DEBUG_CAL"):
        print("FITS", [(r.nit, r.nfev, r.fun) for r in trial])
    u_hat = np.clip(best.x, [b[0] for b in bnds], [b[1] for b in bnds])
    f_hat = nll(u_hat)
    cal.converged = bool(best.success)
    if os.environ.get("BAROINS_DEBUG_CAL"):
        print("CAL", free, [round(_from_u(k, x, B), 6) for k, x in zip(free, best.x)], best.fun, best.message, best.nit)
    # observed information (central differences) over the parameters inside their bounds,
    # the ones at a bound held there; step 0.05 in log coordinates (5 %)
    n = len(free)
    lo_u = np.array([b[0] for b in bnds])
    hi_u = np.array([b[1] for b in bnds])
    at_lo = u_hat <= lo_u + 1e-3
    at_hi = u_hat >= hi_u - 1e-3
    inner = [j for j in range(n) if not (at_lo[j] or at_hi[j])]
    if "sigma2_m2" in free and at_lo[free.index("sigma2_m2")]:
        inner = [j for j in inner if free[j] not in ("beta_per_s", "omega_rad_per_s")]
    sd = np.full(n, np.inf)
    info = None        # (free indices, their information) of the parameters with a finite sd
    if inner:
        h = np.array([0.05 if B[free[j]][2] else 0.1 for j in inner])
        for i, j in enumerate(inner):       # keep the stencil inside the bounds
            h[i] = max(min(h[i], 0.5 * (u_hat[j] - lo_u[j]), 0.5 * (hi_u[j] - u_hat[j])), 1e-6)

        def nll_inner(v):
            u = u_hat.copy()
            u[inner] = v
            return nll(u)

        _, Hs = central_grad_hess(nll_inner, u_hat[inner], f_hat, h)
        # directions of (near) zero or negative curvature: the parameter that carries most of
        # each is flat; drop it and invert the information of the others (conditional on it)
        keep = list(range(len(inner)))
        while keep:
            Hk = Hs[np.ix_(keep, keep)]
            w, V = np.linalg.eigh(Hk)
            if os.environ.get("BAROINS_DEBUG_CAL"):
                print("HESS eig", w, [free[inner[i]] for i in keep])
            bad = np.flatnonzero(w <= 0.05)   # sd > 4.5 in log units: flat beyond doubt
            if not len(bad):
                cov = (V / w) @ V.T
                for i, kk in enumerate(keep):
                    sd[inner[kk]] = math.sqrt(max(cov[i, i], 0.0))
                info = ([inner[kk] for kk in keep], Hk)
                break
            worst = int(np.argmax(np.abs(V[:, bad[0]])))
            keep.pop(worst)
    # a parameter at a bound: how far the likelihood lets it move away (chi2(1) 95 %: 1.92)
    edge = {}
    for j in range(n):
        if not (at_lo[j] or at_hi[j]):
            continue
        step = 0.5 * (1 if at_lo[j] else -1)
        u = u_hat.copy()
        reach = hi_u[j] if at_lo[j] else lo_u[j]
        for _ in range(40):
            u[j] += step
            if (at_lo[j] and u[j] >= hi_u[j]) or (at_hi[j] and u[j] <= lo_u[j]):
                u[j] = hi_u[j] if at_lo[j] else lo_u[j]
                break
            if nll(u) - f_hat > 1.92:
                reach = u[j]
                break
        else:
            reach = u[j]
        edge[j] = _from_u(free[j], reach, B)
    prof = {}
    if profile and info is not None:
        prof = _profile_intervals(nll, f_hat, u_hat, lo_u, hi_u, info, sd,
                                  [free.index(k) for k in profile if k in free])
    est = dict(held)
    used = {}
    for j, k in enumerate(free):
        lo, hi, lg = B[k]
        v = _from_u(k, u_hat[j], B)
        if lg:
            hw = min(1.96 * sd[j], 700.0)
            ci = (math.exp(u_hat[j] - hw), math.exp(u_hat[j] + hw))
            width = math.exp(2 * 1.96 * sd[j]) if sd[j] < 50 else math.inf
        else:
            ls = LIN_U.get(k, LIN_SCALE)
            ci = ((u_hat[j] - 1.96 * sd[j]) / ls, (u_hat[j] + 1.96 * sd[j]) / ls)
            # a scale known to worse than +-2 % would only add the reference's errors
            width = 1.0 if 1.96 * sd[j] / ls < LIN_FLAT[k] else math.inf
        ci = (max(ci[0], lo), min(ci[1], hi))
        if (at_lo[j] or at_hi[j]) and (edge[j] in (lo, hi) or k == "scale"):
            # (a scale at its bound: the reference and the baro disagree beyond any weather;
            # the reference is not to be trusted for it)
            dv = getattr(defaults, k)
            est[k] = ParamEstimate(dv, (lo, hi), "default (undetermined)", False,
                                   f"the likelihood is flat over its whole range; the default "
                                   f"{dv:.3g} is used")
            used[k] = dv
        elif (at_lo[j] or at_hi[j]) and not (lg and _span(lo, edge[j], hi, at_lo[j]) > FLAT_FACTOR):
            side = "lower" if at_lo[j] else "upper"
            ci = (lo, edge[j]) if at_lo[j] else (edge[j], hi)
            est[k] = ParamEstimate(v, ci, "identified", True, f"at its {side} bound")
            used[k] = v
        elif width > FLAT_FACTOR or at_lo[j] or at_hi[j]:
            pre = ""
            if at_lo[j] or at_hi[j]:
                # at a bound, the log reaching a factor over FLAT_FACTOR from it: undetermined
                ci = (lo, edge[j]) if at_lo[j] else (edge[j], hi)
                pre = (f"at its {'lower' if at_lo[j] else 'upper'} bound, but the log allows a "
                       f"factor {_span(lo, edge[j], hi, at_lo[j]):.3g} from it: ")
            # the log bounds it only loosely: the default if the log allows it, else the
            # nearest value it allows
            dv = getattr(defaults, k)
            if k == "scale":     # no scale the reference cannot vouch for
                est[k] = ParamEstimate(1.0, ci, "default (undetermined)", False,
                                       f"known to no better than +-{100 * 1.96 * sd[j] / LIN_SCALE:.0f} % "
                                       f"(95 % interval {ci[0]:.3f}-{ci[1]:.3f}): 1 is used")
                used[k] = 1.0
                continue
            if k == "sigma2_m2" or (k == "omega_rad_per_s" and at_lo[j]):
                # the safe side: a correlated baro error the log cannot see is taken no larger
                # than the likelihood's best (fused then follows the baro at low frequency);
                # an oscillation the log bounds near zero is none (the first-order error)
                dv = min(dv, v)
            why = None
            if k == "bias_psd_m2_per_s5" and not ci[0] <= dv <= ci[1]:
                # a bias walk the log bounds away from the default: its best, not the edge of
                # what it allows (a 15-min paper flight, constant bias: 1.4e-9 at the interval's
                # top left the smoother 1.25x the true-parameter one, its best 0.99x); nothing in
                # the innovations prefers the edge, and the smoother pays for it over the log
                dv, why = v, f" (the likelihood's best; the default {dv:.3g} is outside it)"
            dv = min(max(dv, ci[0]), ci[1])
            if why is None:
                why = "" if dv == getattr(defaults, k) else " (the default clipped into it)"
            est[k] = ParamEstimate(dv, ci, "default (undetermined)", False,
                                   pre + f"the likelihood is flat (95 % interval {ci[0]:.3g}-"
                                   f"{ci[1]:.3g}); {dv:.3g} is used" + why)
            used[k] = dv
        elif j in prof:
            a, b = prof[j]
            ci = (max(_from_u(k, a, B), lo), min(_from_u(k, b, B), hi))
            est[k] = ParamEstimate(v, ci, "identified", True, "profile-likelihood interval")
            used[k] = v
        else:
            est[k] = ParamEstimate(v, ci, "identified", True)
            used[k] = v
    # with no correlated baro error to speak of, its time constants mean nothing
    s2 = est.get("sigma2_m2")
    if s2 is not None and "sigma2_m2" in free and at_lo[free.index("sigma2_m2")] \
            and used.get("sigma2_m2", s2.value) <= B["sigma2_m2"][0] * (1 + 1e-9):
        for k in ("beta_per_s", "omega_rad_per_s"):
            if k in free:
                dv = getattr(defaults, k)
                est[k] = ParamEstimate(dv, None, "default (undetermined)", False,
                                       "no correlated baro error in this log (sigma2 at its lower "
                                       "bound): the default is used")
                used[k] = dv
    # an undetermined parameter takes its fallback only where the log does not reject it: the
    # likelihood may be flat along one side only (a variance the log bounds from above)
    for j, k in enumerate(free):
        e = est[k]
        if e.determined or e.ci95 is None or k == "scale":   # no scale the reference cannot vouch for
            continue
        trial = dict(used)
        trial[k] = e.value
        keep_ml = dict(used)
        keep_ml[k] = _from_u(k, u_hat[j], B)
        f_def = nll(np.array([_to_u(q, trial[q], B) for q in free]))
        f_ml = nll(np.array([_to_u(q, keep_ml[q], B) for q in free]))
        if f_def - f_ml > 1.92:
            used[k] = keep_ml[k]
            est[k] = ParamEstimate(keep_ml[k], e.ci95, "default (undetermined)", False,
                                   f"loosely determined (95 % interval {e.ci95[0]:.3g}-"
                                   f"{e.ci95[1]:.3g}): the maximum-likelihood value is kept, the "
                                   f"default fits the log worse")
    cal.params = replace(start, **used)
    cal.estimates = est
    cal.ml = {k: _from_u(k, u_hat[j], B) for j, k in enumerate(free)}
    cal.loglik = -f_hat
    cal.evaluations = nevals[0]
    return cal


#: profile likelihood: the other parameters this correlated with the profiled one (in the
#: curvature's covariance) are re-optimised at each trial value; the rest follow the quadratic
#: prediction (their re-optimisation would move the likelihood by far less than its 0.01 tolerance)
PROFILE_CORR = 0.05
CHI2_95 = 1.959964        # sqrt of chi2(1)'s 95 % point (3.841)


def _profile_intervals(nll, f_hat, u_hat, lo_u, hi_u, info, sd, which):
    """Profile-likelihood 95 % intervals (in the parameters' u coordinates) of the free
    indices ``which``: the end where the log-likelihood, maximised over the other parameters,
    has dropped by 1.92.  The others start from the curvature's conditional prediction and
    take Newton steps on their curvature block with central-difference gradients; the end is
    found by the secant rule on the signed root r(t) = sqrt(2 drop), which is linear in t when
    the likelihood is quadratic in some monotone reparametrisation.  An end beyond the bound is
    the bound.  Returns {index: (lo_u, hi_u)}; a parameter whose profile misbehaves (r not
    increasing) keeps its curvature interval (left out)."""
    idx, H = info
    idx = list(idx)
    cov = np.linalg.inv(H)
    sdk = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    corr = cov / np.outer(sdk, sdk)
    out = {}
    for j in which:
        if j not in idx:
            continue
        a = idx.index(j)
        s = [i for i in range(len(idx)) if i != a]
        Hss = H[np.ix_(s, s)]
        slope = -np.linalg.solve(Hss, H[s, a]) if s else np.zeros(0)
        r_set = [q for q in range(len(s)) if abs(corr[a, s[q]]) >= PROFILE_CORR]
        Hrr = Hss[np.ix_(r_set, r_set)] if r_set else None
        hr = np.array([0.2 / math.sqrt(max(Hss[q, q], 1e-12)) for q in r_set])

        def drop(t):
            u = u_hat.copy()
            u[j] = u_hat[j] + t
            for q, i in enumerate(s):
                u[idx[i]] = u_hat[idx[i]] + slope[q] * t
            u = np.clip(u, lo_u, hi_u)
            f = nll(u)
            for _ in range(3):          # Newton on the correlated nuisance block
                if not r_set:
                    break
                g = np.zeros(len(r_set))
                for q, rq in enumerate(r_set):
                    ii = idx[s[rq]]
                    up, um = u.copy(), u.copy()
                    up[ii] += hr[q]
                    um[ii] -= hr[q]
                    g[q] = (nll(up) - nll(um)) / (2 * hr[q])
                un = u.copy()
                step = -np.linalg.solve(Hrr, g)
                for q, rq in enumerate(r_set):
                    un[idx[s[rq]]] += step[q]
                un = np.clip(un, lo_u, hi_u)
                fn = nll(un)
                if not fn < f:
                    break
                gain = f - fn
                u, f = un, fn
                if gain < 0.01:
                    break
            return max(f - f_hat, 0.0)

        ends = []
        for sign in (-1.0, 1.0):
            lim = (lo_u[j] - u_hat[j]) if sign < 0 else (hi_u[j] - u_hat[j])
            t0 = sign * min(CHI2_95 * sd[j], abs(lim))
            r0 = math.sqrt(2 * drop(t0))
            if r0 <= 0.1 * CHI2_95:
                ends = None
                break
            t1 = t0 * CHI2_95 / r0
            if abs(t1) >= abs(lim):
                t1 = sign * abs(lim)
                r1 = math.sqrt(2 * drop(t1))
                if r1 < CHI2_95:          # within the bound the likelihood allows it
                    ends.append(t1)
                    continue
            else:
                r1 = math.sqrt(2 * drop(t1))
            if abs(r1 - CHI2_95) < 0.02:
                ends.append(t1)
                continue
            if not r1 > r0 if abs(t1) > abs(t0) else not r1 < r0:
                ends = None
                break
            t2 = t0 + (CHI2_95 - r0) * (t1 - t0) / (r1 - r0)
            if abs(t2) >= abs(lim):
                t2 = sign * abs(lim)
            ends.append(t2)
        if ends:
            out[j] = (u_hat[j] + ends[0], u_hat[j] + ends[1])
    return out


def guard_scale(e: ParamEstimate | None, br: tuple | None) -> ParamEstimate | None:
    """An identified scale outside the baro-reference slopes (``scale_bracket``, +-0.01) was
    made by the INS model, not the weather: the replacement estimate (1, undetermined), or None
    when ``e`` stands."""
    if e is None or e.source != "identified":
        return None
    if br is not None and br[0] - 0.01 <= e.value <= br[1] + 0.01:
        return None
    txt = "no height change" if br is None else f"{br[0]:.3f}-{br[1]:.3f}"
    return ParamEstimate(1.0, e.ci95, "default (undetermined)", False,
                         f"the likelihood's {e.value:.4f} is outside what baro and reference "
                         f"alone allow ({txt}): the INS model, not the weather, made it; 1 is used")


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


def slow_residual_std(t_s, z_m, t_ref_s, z_ref_m, slope: float, window_s: float = 10.0) -> float:
    """Std of baro minus ``slope`` x reference (offset removed), averaged over ``window_s``: the
    slow disagreement (baro error, reference drift) that can tilt the baro-reference slopes."""
    t_ref = np.asarray(t_ref_s, float)
    z_ref = np.asarray(z_ref_m, float)
    ok = np.isfinite(t_ref) & np.isfinite(z_ref)
    t_ref, z_ref = t_ref[ok], z_ref[ok]
    o = np.argsort(t_ref, kind="stable")
    t_ref, z_ref = t_ref[o], z_ref[o]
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
