"""The scalar building blocks of the generated filter kernels (core/_kf_unrolled.py).

``_phi_q``: the exact closed-form (Phi, Q) of one prediction step; ``_ins_step``: one
trapezoid step of the INS vertical mechanisation.  They sit here, below both
:mod:`.fusion` (the caller of the kernels) and :mod:`._kf_unrolled` (the kernels), so the
generated code imports no module that imports it.
"""
from __future__ import annotations

import math

import numpy as np

from . import gauss_markov as _gm, kalman as _kalman
from ._jit import FASTMATH as _FASTMATH, njit

__all__ = ["_FASTMATH", "_ins_step", "_phi_q", "njit", "baro_phi", "baro_pinf", "stationary_q",
           "ins_phi_q", "baro_phi_q"]

# The closed forms of gauss_markov.py and kalman.py, compiled.  inline="always" inlines them
# into each caller's IR, so a kernel compiled with fast-math (these) and one without
# (estimate/engine.py) each keep their own arithmetic: one source, the callers' bits.
baro_pinf = njit(inline="always")(_gm.baro_pinf)
baro_phi = njit(inline="always")(_gm.baro_phi)
stationary_q = njit(inline="always")(_gm.stationary_q)
ins_phi_q = njit(inline="always")(_kalman.ins_phi_q)


@njit(inline="always")
def baro_phi_q(dt, beta, omega, sigma2, out):
    """Exact (Phi, Q) of the shaping filter over dt from sigma2 (alpha^2 = beta^2 + omega^2):
    out = [p00 p01 p10 p11 q00 q01 q11]."""
    a2 = beta * beta + omega * omega
    i00, i01, i11 = baro_pinf(sigma2, beta, math.sqrt(a2), a2)
    p00, p01, p10, p11 = baro_phi(dt, beta, omega, a2)
    out[0] = p00
    out[1] = p01
    out[2] = p10
    out[3] = p11
    out[4], out[5], out[6] = stationary_q(p00, p01, p10, p11, i00, i01, i11)


@njit(cache=True, fastmath=_FASTMATH)
def _phi_q(dt, nx, ni, A, Sb, beta, omega, a2, Pinf, Phi, Q):
    """(Phi, Q) of the error state over dt into Phi, Q (nx, nx): the INS block and the baro
    block, both in closed form; Pinf is the baro P_inf (kalman.baro_stationary_cov)."""
    ins_phi_q(dt, nx, ni, A, Sb, Phi, Q)
    p00, p01, p10, p11 = baro_phi(dt, beta, omega, a2)
    Phi[ni, ni] = p00
    Phi[ni, ni + 1] = p01
    Phi[ni + 1, ni] = p10
    Phi[ni + 1, ni + 1] = p11
    q00, q01, q11 = stationary_q(p00, p01, p10, p11, Pinf[0, 0], Pinf[0, 1], Pinf[1, 1])
    Q[ni, ni] = q00
    Q[ni, ni + 1] = q01
    Q[ni + 1, ni] = q01
    Q[ni + 1, ni + 1] = q11


@njit(cache=True, fastmath=_FASTMATH)
def _ins_step(h, v, fa, fb, dt, bhat, g0, c1, c2, gconst):
    hm = h + 0.5 * v * dt
    if gconst > 0.0:
        g = gconst
    else:
        g = g0 * (1.0 - c1 * hm + c2 * hm * hm)
    a = -0.5 * (fa + fb) - g - bhat
    vn = v + a * dt
    hn = h + 0.5 * (v + vn) * dt
    return hn, vn
