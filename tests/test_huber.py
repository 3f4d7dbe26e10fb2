"""The robust (Huber) innovation likelihood is Fisher-consistent: for Gaussian innovations its
score in the variance has expectation zero, so identified variances are unbiased."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

from baroins_cli.estimate.engine import _ll_term


def _score_log_s(nis, huber, kappa, h=1e-6):
    """d/d(log S) of one term at S = 1 for an innovation with nu^2 = nis (central difference)."""
    up = _ll_term(math.exp(h), nis * math.exp(-h), huber, kappa)
    dn = _ll_term(math.exp(-h), nis * math.exp(h), huber, kappa)
    return (up - dn) / (2 * h)


def _expect(fn, huber):
    """E[fn(x)] for x = u^2, u ~ N(0, 1) (chi2(1) without its singularity at 0)."""
    r = math.sqrt(huber)
    f = lambda u: fn(u * u) * 2.0 * stats.norm.pdf(u)    # noqa: E731
    return integrate.quad(f, 0.0, r, limit=200)[0] + integrate.quad(f, r, np.inf, limit=200)[0]


@pytest.mark.parametrize("huber", [4.0, 9.0, 25.0])
def test_expected_variance_score_is_zero(huber):
    kappa = math.erf(math.sqrt(0.5 * huber))
    assert abs(_expect(lambda x: _score_log_s(x, huber, kappa), huber)) < 1e-7
    # without the weight the score is biased by (1 - kappa) / 2: variances come out low
    e1 = _expect(lambda x: _score_log_s(x, huber, 1.0), huber)
    assert e1 == pytest.approx(-0.5 * (1 - kappa), rel=1e-4, abs=1e-9)


def test_variance_estimate_unbiased_on_gaussian_draws():
    # maximise sum of terms over one common variance s for N(0, 1) draws: s_hat ~ 1
    rng = np.random.default_rng(11)
    nu2 = rng.standard_normal(200_000) ** 2
    huber = 9.0
    kappa = math.erf(math.sqrt(0.5 * huber))
    grid = np.linspace(0.98, 1.02, 401)

    def total(s, k):
        return sum(_ll_term(s, x / s, huber, k) for x in nu2[:20000]) + 0.0

    # the closed-form score for a common variance: kappa n = sum rho'(x/s) x/s
    def score(s, k):
        x = nu2 / s
        return k * len(x) - np.sum(np.where(x > huber, np.sqrt(huber * x), x))
    s_k = grid[np.argmin(np.abs([score(s, kappa) for s in grid]))]
    s_1 = grid[np.argmin(np.abs([score(s, 1.0) for s in grid]))]
    assert abs(s_k - np.mean(nu2)) < 2e-3        # the plain variance of the same draws
    assert s_1 < s_k - 1.5e-3                      # 0.27 % low without the weight
    # the kernel's term and the closed-form score agree (the score is its derivative)
    s0 = 1.01
    d = (total(s0 * 1.0001, kappa) - total(s0 / 1.0001, kappa)) / (2 * math.log(1.0001))
    x = nu2[:20000] / s0
    closed = -0.5 * (kappa * len(x) - np.sum(np.where(x > huber, np.sqrt(huber * x), x)))
    assert d == pytest.approx(closed, rel=1e-4, abs=1e-3)
