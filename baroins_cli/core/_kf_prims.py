"""The scalar building blocks of the generated filter kernels (core/_kf_unrolled.py).

``_phi_q``: the exact closed-form (Phi, Q) of one prediction step; ``_ins_step``: one
trapezoid step of the INS vertical mechanisation.  They sit here, below both
:mod:`.fusion` (the caller of the kernels) and :mod:`._kf_unrolled` (the kernels), so the
generated code imports no module that imports it.
"""
from __future__ import annotations

import numpy as np

from ._jit import FASTMATH as _FASTMATH, njit

__all__ = ["_FASTMATH", "_ins_step", "_phi_q", "njit"]


@njit(cache=True, fastmath=_FASTMATH)
def _phi_q(dt, nx, ni, A, Sb, beta, omega, a2, Pinf, Phi, Q):
    for r in range(nx):
        for c in range(nx):
            Phi[r, c] = 0.0
            Q[r, c] = 0.0
    Phi[0, 0] = 1.0
    Phi[1, 1] = 1.0
    Phi[0, 1] = dt
    dt2 = dt * dt
    dt3 = dt2 * dt
    Q[0, 0] = A * dt3 / 3.0
    Q[0, 1] = A * dt2 / 2.0
    Q[1, 1] = A * dt
    if ni == 3:
        Phi[2, 2] = 1.0
        Phi[0, 2] = -dt2 / 2.0
        Phi[1, 2] = -dt
        Q[0, 0] += Sb * dt3 * dt2 / 20.0
        Q[0, 1] += Sb * dt2 * dt2 / 8.0
        Q[1, 1] += Sb * dt3 / 3.0
        Q[0, 2] = -Sb * dt3 / 6.0
        Q[1, 2] = -Sb * dt2 / 2.0
        Q[2, 2] = Sb * dt
        Q[2, 0] = Q[0, 2]
        Q[2, 1] = Q[1, 2]
    Q[1, 0] = Q[0, 1]
    e = np.exp(-beta * dt)
    c = np.cos(omega * dt)
    s = np.sin(omega * dt) / omega if omega > 0 else dt
    p00 = e * (c + beta * s)
    p01 = e * s
    p10 = -a2 * e * s
    p11 = e * (c - beta * s)
    Phi[ni, ni] = p00
    Phi[ni, ni + 1] = p01
    Phi[ni + 1, ni] = p10
    Phi[ni + 1, ni + 1] = p11
    # Q = Pinf - Pb Pinf Pb^T (stationary process)
    m00 = p00 * Pinf[0, 0] + p01 * Pinf[1, 0]
    m01 = p00 * Pinf[0, 1] + p01 * Pinf[1, 1]
    m10 = p10 * Pinf[0, 0] + p11 * Pinf[1, 0]
    m11 = p10 * Pinf[0, 1] + p11 * Pinf[1, 1]
    Q[ni, ni] = Pinf[0, 0] - (m00 * p00 + m01 * p01)
    q01 = Pinf[0, 1] - (m00 * p10 + m01 * p11)
    Q[ni, ni + 1] = q01
    Q[ni + 1, ni] = q01
    Q[ni + 1, ni + 1] = Pinf[1, 1] - (m10 * p10 + m11 * p11)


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
