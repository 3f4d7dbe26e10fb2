"""Small numba kernels for the fit: dense Cholesky, triangular solves, 4x4 expm.

They avoid BLAS/LAPACK calls on small and medium matrices, whose thread pools behave very
badly on an oversubscribed machine (a 300x300 Cholesky taking 0.4 s instead of 2 ms).
Results equal scipy's to rounding (tests/test_fit_mle.py, tests/test_acf.py).
"""
from __future__ import annotations

import numpy as np

from ._jit import njit


@njit(cache=True)
def cholesky_lower(A):
    """Lower Cholesky factor L (A = L L'); raises ValueError when A is not positive definite."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= 0.0:
            raise ValueError("matrix is not positive definite")
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return L


@njit(cache=True)
def _solve_triangular(L, B, transposed):
    """X with L X = B (forward substitution) or, ``transposed``, L' X = B (back substitution);
    L lower triangular (n, n), B (n, m).  Each row sums in the textbook order."""
    n, m = B.shape
    X = np.empty((n, m))
    for c in range(m):
        for j in range(n):
            i = n - 1 - j if transposed else j
            t = B[i, c]
            if transposed:
                for k in range(i + 1, n):
                    t -= L[k, i] * X[k, c]
            else:
                for k in range(i):
                    t -= L[i, k] * X[k, c]
            X[i, c] = t / L[i, i]
    return X


@njit(cache=True)
def solve_lower(L, B):
    """X with L X = B, L lower triangular (n, n), B (n, m)."""
    return _solve_triangular(L, B, False)


@njit(cache=True)
def solve_upper_t(L, B):
    """X with L' X = B, L lower triangular (n, n), B (n, m)."""
    return _solve_triangular(L, B, True)


@njit(cache=True)
def _matmul(A, B):
    n = A.shape[0]
    C = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            a = A[i, k]
            for j in range(n):
                C[i, j] += a * B[k, j]
    return C


@njit(cache=True)
def expm_small(A):
    """Matrix exponential of a small matrix: scaling and squaring with an order-20 Taylor sum."""
    n = A.shape[0]
    nrm = 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += abs(A[i, j])
        nrm = max(nrm, s)
    sq = 0
    if nrm > 0.25:
        sq = int(np.ceil(np.log2(nrm / 0.25)))
    S = A / (2.0 ** sq)
    E = np.eye(n)
    T = np.eye(n)
    for k in range(1, 21):
        T = _matmul(T, S) / k
        E = E + T
    for _ in range(sq):
        E = _matmul(E, E)
    return E


@njit(cache=True)
def gm2_discretize(beta, alpha, q, dt):
    """Exact (Phi, Q) of the 2-state Gauss-Markov shaping filter over dt (Van Loan)."""
    g1 = 1.0
    g2 = alpha - 2.0 * beta
    M = np.zeros((4, 4))
    # M = [[-F, G q G'], [0, F']] * dt
    M[0, 1] = -1.0 * dt
    M[1, 0] = alpha * alpha * dt
    M[1, 1] = 2.0 * beta * dt
    M[0, 2] = g1 * g1 * q * dt
    M[0, 3] = g1 * g2 * q * dt
    M[1, 2] = g2 * g1 * q * dt
    M[1, 3] = g2 * g2 * q * dt
    M[2, 3] = -alpha * alpha * dt
    M[3, 2] = 1.0 * dt
    M[3, 3] = -2.0 * beta * dt
    E = expm_small(M)
    Phi = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            Phi[i, j] = E[2 + j, 2 + i]          # E22' = Phi
    Q = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            s = 0.0
            for k in range(2):
                s += Phi[i, k] * E[k, 2 + j]
            Q[i, j] = s
    Qs = 0.5 * (Q + Q.T)
    return Phi, Qs
