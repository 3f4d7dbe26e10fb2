"""Kalman innovations likelihood (core/mle.py) against a dense Gaussian likelihood."""
import numpy as np
import pytest
from scipy.linalg import toeplitz
from scipy.stats import multivariate_normal

from baroins_cli.core.gauss_markov import GaussMarkov2
from baroins_cli.core.mle import _stationary_cov, fit_mle, loglik


@pytest.mark.parametrize("omega", [0.17, 0.0])
def test_stationary_cov_closed_form_matches_lyapunov(omega):
    m = GaussMarkov2(100.0, 0.04, omega)
    np.testing.assert_allclose(_stationary_cov(m), m.stationary_cov(), rtol=1e-10, atol=1e-12)
    assert _stationary_cov(m)[0, 0] == pytest.approx(100.0, rel=1e-12)


@pytest.mark.parametrize("omega", [0.9, 0.0])
def test_kalman_loglik_equals_dense_gaussian_over_two_segments(omega):
    """Segments are independent draws: the likelihood is the sum of two dense normal logpdfs."""
    s2, b, r, dt = 4.0, 0.3, 0.5, 0.25
    m = GaussMarkov2(s2, b, omega)
    rng = np.random.default_rng(3)
    y1 = rng.standard_normal(80) * 2.0
    y2 = rng.standard_normal(45) * 2.0
    y = np.concatenate([y1, y2])
    starts = np.array([0, 80], dtype=np.int64)
    ends = np.array([80, 125], dtype=np.int64)
    got = loglik(y, starts, ends, s2, b, omega, r, dt)
    want = 0.0
    for seg in (y1, y2):
        C = toeplitz(m.acf(np.arange(len(seg)) * dt)) + r * np.eye(len(seg))
        want += multivariate_normal(np.zeros(len(seg)), C).logpdf(seg)
    assert got == pytest.approx(want, rel=1e-10)


def test_mle_recovers_simulated_parameters():
    from baroins_cli.core.gauss_markov import simulate

    m = GaussMarkov2(4.0, 0.2, 0.8)
    rng = np.random.default_rng(5)
    n = 30000
    x = simulate(m, n, 0.1, rng)[:, 0] + 1.0 * rng.standard_normal(n)
    g = fit_mle([x[:14000], x[14100:]], 0.1, (3.0, 0.3, 0.6, 2.0))
    assert g.converged
    # within 4 standard errors (a real bug lands far outside; coverage is checked on 20 seeds
    # in test_fit_stats.py)
    for name, truth in (("sigma2_m2", 4.0), ("beta_per_s", 0.2), ("omega_rad_per_s", 0.8),
                        ("white_var_m2", 1.0)):
        est = {"sigma2_m2": g.sigma2_m2, "beta_per_s": g.beta_per_s,
               "omega_rad_per_s": g.omega_rad_per_s, "white_var_m2": g.white_var_m2}[name]
        assert abs(est - truth) < 4 * g.se[name], (name, est, g.se[name])
        lo, hi = g.ci[name]
        assert lo < est < hi
    assert g.beta_per_s == pytest.approx(0.2, rel=0.25)
    assert g.white_var_m2 == pytest.approx(1.0, rel=0.05)


@pytest.mark.parametrize("beta,omega,dt", [(0.04, 0.17, 0.1), (0.5, 3.0, 0.4), (0.2, 0.0, 1.0), (2.0, 30.0, 0.01)])
def test_numba_van_loan_equals_gauss_markov_discretize(beta, omega, dt):
    from baroins_cli.core._nb import gm2_discretize

    m = GaussMarkov2(3.0, beta, omega)
    phi, q = gm2_discretize(m.beta_per_s, m.alpha_per_s, m.q_psd, dt)
    phi_ref, q_ref = m.discretize(dt)
    np.testing.assert_allclose(phi, phi_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(q, q_ref, rtol=1e-10, atol=1e-14 * 3.0)


def test_numba_cholesky_and_solves_equal_scipy():
    from scipy.linalg import cholesky, solve_triangular

    from baroins_cli.core._nb import cholesky_lower, solve_lower, solve_upper_t

    rng = np.random.default_rng(2)
    X = rng.standard_normal((60, 40))
    A = X @ X.T + 0.5 * np.eye(60)
    L = cholesky_lower(A)
    np.testing.assert_allclose(L, cholesky(A, lower=True), rtol=1e-10, atol=1e-12)
    B = rng.standard_normal((60, 3))
    np.testing.assert_allclose(solve_lower(L, B), solve_triangular(L, B, lower=True), rtol=1e-9)
    np.testing.assert_allclose(solve_upper_t(L, B), solve_triangular(L.T, B, lower=False), rtol=1e-9)
    with pytest.raises(ValueError):
        cholesky_lower(-A)
