"""The search for the likelihood's best: starting points, L-BFGS-B climbs from the best of them,
and Newton steps (the refinements of estimate/steps.py).  In the optimiser's u coordinates.
"""
from __future__ import annotations

import itertools

import numpy as np

from .derivatives import central_grad_hess, forward_gradient, pmap
from .intervals import AT_BOUND_TOL

#: starting points beside the given one (the length of every row's ``start_factors``)
ALT_STARTS = 3
#: L-BFGS-B: iterations of a climb to convergence, of the second start's trial, and its
#: tolerances (on the likelihood per epoch)
MAXITER = 200
TRIAL_ITER = 15
FTOL = 1e-8
GTOL = 1e-5
#: Newton: at most this many steps, each clipped to this many u units; converged below
#: NEWTON_DONE; a step that moved the start farther than NEWTON_FAR gets its curvature anew
NEWTON_STEPS = 6
NEWTON_MAX_STEP = 0.3
NEWTON_DONE = 2e-3
NEWTON_FAR = 0.05


def starting_points(rows, v0, u0, lo_b, hi_b, starts: int, grid_rows) -> list[np.ndarray]:
    """The starts of the climbs over the free ``rows`` (values ``v0``, coordinates ``u0``): u0
    itself, then up to ALT_STARTS - with ``starts`` in all - with each row's value times its
    ``start_factors`` (a noisier and a quieter INS, a white-only baro), then with more than one
    start a coarse grid over ``grid_rows`` (the table's rows with a ``grid``) when every one of
    them is free (a correlated error taken for white noise, or the reverse, is a local optimum
    a climb does not leave)."""
    cands = [u0]
    for i in range(min(max(0, starts - 1), ALT_STARTS)):
        u = u0.copy()
        for j, row in enumerate(rows):
            if row.start_factors is not None:
                u[j] = row.to_u(v0[j] * row.start_factors[i])
        cands.append(np.clip(u, lo_b, hi_b))
    names = [r.name for r in rows]
    if starts > 1 and grid_rows and all(r.name in names for r in grid_rows):
        js = [names.index(r.name) for r in grid_rows]
        for values in itertools.product(*(rows[j].grid for j in js)):
            u = u0.copy()
            for j, v in zip(js, values):
                u[j] = rows[j].to_u(v)
            cands.append(u)
    return cands


def climb(f, u, maxiter: int, lo_b, hi_b, n: float):
    """One L-BFGS-B climb of f (the negative log-likelihood, divided by ``n``: per epoch) from u,
    forward-difference gradients by pmap."""
    from scipy.optimize import minimize

    bnds = list(zip(lo_b, hi_b))

    def fg(x):
        v, g = forward_gradient(f, x, lo_b, hi_b)
        return v / n, g / n
    return minimize(fg, u, jac=True, method="L-BFGS-B", bounds=bnds,
                    options={"maxiter": maxiter, "ftol": FTOL, "gtol": GTOL})


def best_of(nll, cands, lo_b, hi_b, n: float, starts: int, coarse=None):
    """The likelihood's best from the starting points: the best start to convergence (first on
    the ``coarse`` (nll, n) of a sparser subset, when given); the second best a few steps, and
    on to convergence only if it got below the first (another, deeper basin).  Returns the
    winning scipy result."""
    f_starts = pmap(nll, cands)
    order = np.argsort(f_starts)
    u_first = cands[order[0]]
    if coarse is not None:
        c_nll, c_n = coarse
        u_first = climb(c_nll, u_first, MAXITER, lo_b, hi_b, c_n).x
    trial = [climb(nll, u_first, MAXITER, lo_b, hi_b, n)]
    if len(cands) > 1 and starts > 1:
        r2 = climb(nll, cands[order[1]], TRIAL_ITER, lo_b, hi_b, n)
        if r2.fun < trial[0].fun - 1e-9:
            r2 = climb(nll, r2.x, MAXITER, lo_b, hi_b, n)
        trial.append(r2)
    return min(trial, key=lambda r: r.fun)


def _held(u, g, lo, hi):
    """The coordinates at a bound with the likelihood rising away from it."""
    return [j for j in range(len(u)) if (u[j] <= lo[j] + AT_BOUND_TOL and g[j] > 0)
            or (u[j] >= hi[j] - AT_BOUND_TOL and g[j] < 0)]


def _positive(H) -> bool:
    return bool(np.all(np.isfinite(H)) and not np.any(np.linalg.eigvalsh(H) <= 0))


def newton(nll, u, lo, hi, h):
    """Newton steps from u inside [lo, hi] (a parameter that reaches a bound with the
    likelihood rising away from it is held there, the others stepped on their own block).
    Returns (u, f, g, H, at) with the gradient and Hessian at the end and ``at`` the indices
    held at a bound, or None when the curvature is not positive there."""
    f0 = nll(u)
    u_start = u.copy()
    g, H = central_grad_hess(nll, u, f0, h)
    if not _positive(H):
        return None
    n = len(u)
    fresh = True          # g is the gradient at u
    for _ in range(NEWTON_STEPS):
        at = _held(u, g, lo, hi)
        fr = [j for j in range(n) if j not in at]
        if not fr:
            break
        step = np.zeros(n)
        step[fr] = np.clip(-np.linalg.solve(H[np.ix_(fr, fr)], g[fr]), -NEWTON_MAX_STEP,
                           NEWTON_MAX_STEP)
        un = np.clip(u + step, lo, hi)
        fn = nll(un)
        while fn > f0 and np.max(np.abs(un - u)) > 1e-4:
            un = u + 0.5 * (un - u)
            fn = nll(un)
        if fn > f0:
            break
        u, f0 = un, fn
        fresh = False
        if np.max(np.abs(step)) < NEWTON_DONE:
            break
        g, _ = central_grad_hess(nll, u, f0, h, with_hess=False)
        fresh = True
    at_bound = np.any(u <= lo + AT_BOUND_TOL) or np.any(u >= hi - AT_BOUND_TOL)
    if np.max(np.abs(u - u_start)) > NEWTON_FAR or (at_bound and not fresh):
        # moved far (or ended at a bound): the curvature and gradient where it ended
        g, H = central_grad_hess(nll, u, f0, h)
        if not _positive(H):
            return None
    return u, f0, g, H, _held(u, g, lo, hi)
