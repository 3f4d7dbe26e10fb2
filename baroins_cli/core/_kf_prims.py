"""The scalar building blocks of the generated filter kernels (core/_kf_unrolled.py).

``_phi_q``: the exact closed-form (Phi, Q) of one prediction step; ``_ins_step``: one
trapezoid step of the INS vertical mechanisation.  They sit here, below both
:mod:`.fusion` (the caller of the kernels) and :mod:`._kf_unrolled` (the kernels), so the
generated code imports no module that imports it.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import gauss_markov as _gm, kalman as _kalman
from ._jit import FASTMATH as _FASTMATH, njit

__all__ = ["_FASTMATH", "_ins_step", "_phi_q", "njit", "baro_phi", "baro_pinf", "stationary_q",
           "ins_phi_q", "baro_phi_q", "FeedbackInputs", "FeedbackOutputs", "SmootherInputs"]


class FeedbackInputs(NamedTuple):
    """The feedback filter's per-sample inputs (fusion.run_filter): the IMU clock, the specific
    force along down (or, external INS, its altitude and speed), the epochs, their baro, the
    updates allowed, and the extra INS process noise per epoch ((1, 3) zeros: none)."""

    t_imu: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    tau: np.ndarray
    zb: np.ndarray
    allow: np.ndarray
    qx: np.ndarray


class FeedbackOutputs(NamedTuple):
    """The feedback filter's per-epoch outputs (P^+ packed)."""

    Xp: np.ndarray
    Xf: np.ndarray
    Pf: np.ndarray
    K: np.ndarray
    nu: np.ndarray
    S: np.ndarray
    status: np.ndarray
    h_free: np.ndarray
    R: np.ndarray


class SmootherInputs(NamedTuple):
    """A feedback track as its smoother reads it (benchmarks/feedback_smoother.py)."""

    t: np.ndarray
    Xf: np.ndarray
    Xp: np.ndarray
    Pf: np.ndarray
    Pp: np.ndarray
    qx: np.ndarray


#: the feedback filter's parameter vector: indices
(FB_EXT, FB_A, FB_SB, FB_BETA, FB_OMEGA, FB_ALPHA2, FB_R, FB_G0, FB_C1, FB_C2, FB_GCONST,
 FB_FIXED, FB_K1, FB_K2, FB_K3, FB_V0, FB_HAS_QX) = range(17)
FB_N = 17
#: the smoother's: indices
SM_A, SM_SB, SM_BETA, SM_OMEGA, SM_ALPHA2, SM_USE_PP, SM_HAS_QX = range(7)
SM_N = 7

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
def _phi_q(dt, nx, ni, model, Pinf, Phi, Q):
    """(Phi, Q) of the error state over dt into Phi, Q (nx, nx): the INS block and the baro
    block, both in closed form; ``model`` = (A, Sb, beta, omega, alpha^2), Pinf the baro
    P_inf (kalman.baro_stationary_cov)."""
    A, Sb, beta, omega, a2 = model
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
