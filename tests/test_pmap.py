"""estimate/derivatives.pmap: the likelihood's evaluations two at a time, the serial loop's results in
order, and safe in a forked child (batch's forkserver warms up with a fuse, then forks its
workers: an inherited pool has no threads, and a map on it would wait forever)."""
from __future__ import annotations

import multiprocessing as mp
import os

import numpy as np
import pytest

from baroins_cli.estimate import derivatives as C


def test_pmap_is_the_serial_loop():
    xs = [np.array([i, 2.0 * i]) for i in range(9)]
    f = lambda x: float(np.sum(x ** 2))          # noqa: E731
    assert C.pmap(f, xs) == [f(x) for x in xs]
    assert C.pmap(f, xs[:1]) == [f(xs[0])]


def test_forward_gradient_matches_the_closed_form():
    f = lambda x: float(x[0] ** 2 + 3.0 * x[1])   # noqa: E731
    v, g = C.forward_gradient(f, np.array([1.0, 2.0]), np.array([-5.0, -5.0]),
                              np.array([5.0, 2.00005]))
    assert v == 7.0
    assert g[0] == pytest.approx(2.0, abs=2e-4)   # forward step 1e-4
    assert g[1] == pytest.approx(3.0, abs=1e-9)   # backward at the upper bound: still exact


def _child(q):
    q.put(C.pmap(lambda x: x + 1, [1, 2, 3]))


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")
def test_pmap_after_fork():
    C.pmap(lambda x: x, [1, 2, 3])                # the parent's pool exists now
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(q,))
    p.start()
    p.join(30)
    alive = p.is_alive()
    if alive:
        p.kill()
    assert not alive, "pmap hung in a forked child"
    assert q.get(timeout=5) == [2, 3, 4]
