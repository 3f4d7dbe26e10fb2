"""Second-order Gauss-Markov baro error: shaping filter, exact discretisation, autocorrelation.

phi(tau) = sigma2 * exp(-beta |tau|) * cos(omega tau)

Shaping filter (paper eq. 3-4; Gelb):
    x1' = x2 + w
    x2' = -alpha^2 x1 - 2 beta x2 + (alpha - 2 beta) w,   alpha = sqrt(beta^2 + omega^2)
    w white, PSD q = 2 beta sigma2.
x1 is the baro error (m), x2 its "rate-like" second state (m/s).  The stationary covariance
P_inf (continuous Lyapunov) has P_inf[0,0] = sigma2 and expm(F tau) P_inf [0,0] = phi(tau)
exactly.

Discretisation (docs/design.md errata): Phi = expm(F dt) and Q by Van Loan's method, not the
paper's first-order Phi (whose (4,4) element lacks the 1) or its W/Q (which drop the
(alpha - 2 beta) factor on the cross term).

References: C. F. Van Loan, "Computing integrals involving the matrix exponential",
IEEE TAC 23(3), 1978; Brown & Hwang, Introduction to Random Signals and Applied Kalman
Filtering, 3rd ed., sec. 3.9 and 5.3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GaussMarkov2:
    """Parameters of the baro error model (units in names)."""

    sigma2_m2: float
    beta_per_s: float
    omega_rad_per_s: float

    @property
    def alpha_per_s(self) -> float:
        return float(np.hypot(self.beta_per_s, self.omega_rad_per_s))

    @property
    def q_psd(self) -> float:
        """PSD of the driving white noise w, m^2/s."""
        return 2.0 * self.beta_per_s * self.sigma2_m2

    def F(self) -> np.ndarray:
        a = self.alpha_per_s
        return np.array([[0.0, 1.0], [-a * a, -2.0 * self.beta_per_s]])

    def G(self) -> np.ndarray:
        return np.array([[1.0], [self.alpha_per_s - 2.0 * self.beta_per_s]])

    def acf(self, tau_s) -> np.ndarray:
        tau = np.abs(np.asarray(tau_s, dtype=float))
        return self.sigma2_m2 * np.exp(-self.beta_per_s * tau) * np.cos(self.omega_rad_per_s * tau)

    def stationary_cov(self) -> np.ndarray:
        """P_inf solving F P + P F^T + G q G^T = 0 (closed form of the 2x2 Lyapunov solve)."""
        from scipy.linalg import solve_continuous_lyapunov

        G = self.G()
        return solve_continuous_lyapunov(self.F(), -(G @ G.T) * self.q_psd)

    def discretize(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact (Phi, Q) over dt_s seconds."""
        return van_loan(self.F(), self.G() * np.sqrt(self.q_psd), dt_s)


# -- the closed forms, once: plain scalar Python, compiled into the filters' kernels by
# core/_kf_prims.py (inlined there, so each kernel's own floating-point flags apply) and
# called as they are by kalman.baro_stationary_cov.

def baro_pinf(sigma2, beta, alpha, alpha2):
    """Closed-form P_inf of the shaping filter: (P00, P01, P11) of
    sigma2 [[1, -beta], [-beta, (alpha^2 + c^2) / 2]], c = alpha - 2 beta
    (from F P + P F^T + G q G^T = 0; :meth:`GaussMarkov2.stationary_cov` solves it).

    ``alpha2`` is alpha^2 as the caller computes it (``alpha * alpha``, or beta^2 + omega^2):
    the two filters round it differently, and their outputs are kept bit for bit.
    """
    c = alpha - 2.0 * beta
    return sigma2, -beta * sigma2, sigma2 * 0.5 * (alpha2 + c * c)


def baro_phi(dt, beta, omega, alpha2):
    """Exact Phi = expm(F dt) of the shaping filter, (p00, p01, p10, p11): the damped
    oscillator e^{-beta t}[cos(omega t) I + sin(omega t)/omega (F + beta I)]."""
    e = math.exp(-beta * dt)
    c = math.cos(omega * dt)
    s = math.sin(omega * dt) / omega if omega > 0 else dt
    return e * (c + beta * s), e * s, -alpha2 * e * s, e * (c - beta * s)


def stationary_q(p00, p01, p10, p11, i00, i01, i11):
    """Q = P_inf - Phi P_inf Phi^T, (q00, q01, q11): exact for a stationary process."""
    m00 = p00 * i00 + p01 * i01
    m01 = p00 * i01 + p01 * i11
    m10 = p10 * i00 + p11 * i01
    m11 = p10 * i01 + p11 * i11
    return (i00 - (m00 * p00 + m01 * p01), i01 - (m00 * p10 + m01 * p11),
            i11 - (m10 * p10 + m11 * p11))


def van_loan(F: np.ndarray, L: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of x' = F x + L w, w unit-PSD white noise, over dt_s.

    Returns Phi = expm(F dt) and Q = int_0^dt expm(F s) L L^T expm(F s)^T ds.

    Parameters
    ----------
    F : (n, n) array
    L : (n, m) array -- noise input matrix scaled so that w has unit PSD (L = G sqrt(Qc))
    dt_s : float, seconds, > 0
    """
    from scipy.linalg import expm

    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -F
    M[:n, n:] = L @ L.T
    M[n:, n:] = F.T
    E = expm(M * dt_s)
    Phi = E[n:, n:].T
    Q = Phi @ E[:n, n:]
    Q = 0.5 * (Q + Q.T)
    return Phi, Q


def simulate(model: GaussMarkov2, n: int, dt_s: float, rng: np.random.Generator) -> np.ndarray:
    """n samples of the stationary process x1 at spacing dt_s (exact discretisation).

    Returns an (n, 2) array of both states; column 0 is the baro error in metres.
    """
    Phi, Q = model.discretize(dt_s)
    P = model.stationary_cov()
    Lq = _psd_sqrt(Q)
    Lp = _psd_sqrt(P)
    w = rng.standard_normal((n, 2)) @ Lq.T
    x = np.empty((n, 2))
    x[0] = Lp @ rng.standard_normal(2)
    # a linear recurrence x[k] = Phi x[k-1] + w[k]; a plain loop (baro rates are low)
    p00, p01, p10, p11 = Phi.ravel()
    x0, x1 = x[0]
    out0 = x[:, 0]
    out1 = x[:, 1]
    for k in range(1, n):
        x0, x1 = p00 * x0 + p01 * x1 + w[k, 0], p10 * x0 + p11 * x1 + w[k, 1]
        out0[k] = x0
        out1[k] = x1
    return x


def _psd_sqrt(A: np.ndarray) -> np.ndarray:
    """L with L L^T = A for a symmetric positive *semi*-definite A: the Cholesky factor when A is
    positive definite, else an eigen-decomposition square root (omega = 0 makes P_inf and Q
    singular: the two-state form of the first-order process is not minimal)."""
    try:
        return np.linalg.cholesky(A + 1e-300 * np.eye(len(A)))
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    return V * np.sqrt(np.clip(w, 0.0, None))
