"""Numerical derivatives of the negative log-likelihood, and the evaluation of many points at
once: each likelihood pass releases the GIL (the engine's kernels are nogil), so a gradient's
or a Hessian's stencil goes to two threads on a machine with two cores or more.
"""
from __future__ import annotations

import os
import threading

import numpy as np

#: forward-difference step of the optimiser's gradient (u coordinates: 1e-4 relative in log)
GRADIENT_STEP = 1e-4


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


def forward_gradient(f, x, lo, hi, eps: float = GRADIENT_STEP):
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
