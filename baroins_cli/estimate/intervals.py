"""95 % intervals of the likelihood's best: from its curvature (the observed information), from
the profile likelihood, and for a parameter held at a bound, how far the likelihood lets it move
away from it.  Everything here works in the optimiser's u coordinates (estimate/params.py).
"""
from __future__ import annotations

import math

import numpy as np

from ..core.stats import CHI2_95_HALF, Z95_2DP as Z95, Z95_6DP as Z95_ROOT  # noqa: F401
from .derivatives import central_grad_hess
#: a coordinate this close to its bound (u units) is at it
AT_BOUND_TOL = 1e-3
#: curvature steps: 5 % in log coordinates, 0.1 of a linear unit
STEP_LOG = 0.05
STEP_LINEAR = 0.1
#: an eigenvalue of the information below this is a flat direction (sd > 4.5 in log units)
FLAT_EIGENVALUE = 0.05
#: the bound scan: steps of this many u units, at most BOUND_SCAN_STEPS of them
BOUND_SCAN_STEP = 0.5
BOUND_SCAN_STEPS = 40
#: profile likelihood: the other parameters this correlated with the profiled one (in the
#: curvature's covariance) are re-optimised at each trial value; the rest follow the quadratic
#: prediction (their re-optimisation would move the likelihood by far less than its 0.01
#: tolerance)
PROFILE_CORR = 0.05


def at_bounds(u, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """(at its lower bound, at its upper bound) per coordinate."""
    return u <= lo + AT_BOUND_TOL, u >= hi - AT_BOUND_TOL


def curvature_sd(nll, u_hat, f_hat, inner, lo_u, hi_u, log) -> tuple[np.ndarray, tuple | None]:
    """The sd of each coordinate from the observed information (central differences) over the
    ``inner`` ones (those inside their bounds, the others held); ``log`` per coordinate chooses
    the step (STEP_LOG / STEP_LINEAR, kept inside the bounds).  Directions of (near) zero or
    negative curvature: the parameter that carries most of each is flat (sd inf); it is dropped
    and the information of the others inverted (conditional on it).  Returns (sd, info): info
    (free indices, their information) of the parameters with a finite sd, or None."""
    n = len(u_hat)
    sd = np.full(n, np.inf)
    if not inner:
        return sd, None
    h = np.array([STEP_LOG if log[j] else STEP_LINEAR for j in inner])
    for i, j in enumerate(inner):       # keep the stencil inside the bounds
        h[i] = max(min(h[i], 0.5 * (u_hat[j] - lo_u[j]), 0.5 * (hi_u[j] - u_hat[j])), 1e-6)

    def nll_inner(v):
        u = u_hat.copy()
        u[inner] = v
        return nll(u)

    _, Hs = central_grad_hess(nll_inner, u_hat[inner], f_hat, h)
    keep = list(range(len(inner)))
    while keep:
        Hk = Hs[np.ix_(keep, keep)]
        w, V = np.linalg.eigh(Hk)
        bad = np.flatnonzero(w <= FLAT_EIGENVALUE)
        if not len(bad):
            cov = (V / w) @ V.T
            for i, kk in enumerate(keep):
                sd[inner[kk]] = math.sqrt(max(cov[i, i], 0.0))
            return sd, ([inner[kk] for kk in keep], Hk)
        worst = int(np.argmax(np.abs(V[:, bad[0]])))
        keep.pop(worst)
    return sd, None


def bound_reach(nll, u_hat, f_hat, j, lo_u, hi_u, lower: bool) -> float:
    """How far from its bound coordinate j (held there) may move before the likelihood, the
    others at their best, drops by CHI2_95_HALF: scanned in BOUND_SCAN_STEP steps; the opposite
    bound when it never does (u units)."""
    step = BOUND_SCAN_STEP * (1 if lower else -1)
    u = u_hat.copy()
    reach = hi_u[j] if lower else lo_u[j]
    for _ in range(BOUND_SCAN_STEPS):
        u[j] += step
        if (lower and u[j] >= hi_u[j]) or (not lower and u[j] <= lo_u[j]):
            u[j] = hi_u[j] if lower else lo_u[j]
            break
        if nll(u) - f_hat > CHI2_95_HALF:
            reach = u[j]
            break
    else:
        reach = u[j]
    return reach


def bound_reach_quadratic(g_j, v_j, lo_j, hi_j, x_j, lower: bool) -> float:
    """How far from its bound the likelihood lets a parameter held there move (u units): the
    profile likelihood, quadratic with the slope g_j (the others at their best, so the partial
    derivative is the profile's) and the curvature 1/v_j (v_j its variance, the others free),
    drops by CHI2_95_HALF there."""
    s = abs(g_j)
    t = v_j * (-s + math.sqrt(s * s + 2 * CHI2_95_HALF / v_j))
    return min(x_j + t, hi_j) if lower else max(x_j - t, lo_j)


def _profile_drop(nll, f_hat, u_hat, lo_u, hi_u, j, nuis):
    """drop(t): the likelihood drop with coordinate j moved by t and the others at their best
    (``nuis``: the correlated ones' Newton block, the rest on the quadratic prediction); see
    :func:`profile_intervals`."""
    idx, s, slope, r_set, Hrr, hr = nuis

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

    return drop


def _profile_end(drop, sd_j, sign, lim) -> float | None:
    """The end of the interval on the ``sign`` side (``lim``: the signed distance to that
    bound): the secant rule on r(t) = sqrt(2 drop(t)); None when the profile misbehaves."""
    t0 = sign * min(Z95_ROOT * sd_j, abs(lim))
    r0 = math.sqrt(2 * drop(t0))
    if r0 <= 0.1 * Z95_ROOT:
        return None
    t1 = t0 * Z95_ROOT / r0
    if abs(t1) >= abs(lim):
        t1 = sign * abs(lim)
        r1 = math.sqrt(2 * drop(t1))
        if r1 < Z95_ROOT:          # within the bound the likelihood allows it
            return t1
    else:
        r1 = math.sqrt(2 * drop(t1))
    if abs(r1 - Z95_ROOT) < 0.02:
        return t1
    if not r1 > r0 if abs(t1) > abs(t0) else not r1 < r0:
        return None
    t2 = t0 + (Z95_ROOT - r0) * (t1 - t0) / (r1 - r0)
    if abs(t2) >= abs(lim):
        t2 = sign * abs(lim)
    return t2


def profile_intervals(nll, f_hat, u_hat, lo_u, hi_u, info, sd, which):
    """Profile-likelihood 95 % intervals (in the parameters' u coordinates) of the free
    indices ``which``: the end where the log-likelihood, maximised over the other parameters,
    has dropped by CHI2_95_HALF.  The others start from the curvature's conditional prediction
    and take Newton steps on their curvature block with central-difference gradients; the end
    is found by the secant rule on the signed root r(t) = sqrt(2 drop), which is linear in t
    when the likelihood is quadratic in some monotone reparametrisation.  An end beyond the
    bound is the bound.  Returns {index: (lo_u, hi_u)}; a parameter whose profile misbehaves (r
    not increasing) keeps its curvature interval (left out)."""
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
        drop = _profile_drop(nll, f_hat, u_hat, lo_u, hi_u, j, (idx, s, slope, r_set, Hrr, hr))
        ends = []
        for sign in (-1.0, 1.0):
            lim = (lo_u[j] - u_hat[j]) if sign < 0 else (hi_u[j] - u_hat[j])
            end = _profile_end(drop, sd[j], sign, lim)
            if end is None:
                ends = None
                break
            ends.append(end)
        if ends:
            out[j] = (u_hat[j] + ends[0], u_hat[j] + ends[1])
    return out
