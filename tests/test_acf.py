"""Empirical autocovariance over segments, Bartlett's covariance, and the ACF fit (core/acf.py)."""
import numpy as np
import pytest

from baroins_cli.core.acf import autocovariance, bartlett_cov, fit_acf, gm_acf
from baroins_cli.core.gauss_markov import GaussMarkov2


def _direct(segs, L, mean):
    """Lag products by a double loop: the definition."""
    sums = np.zeros(L + 1)
    pairs = np.zeros(L + 1)
    for s in segs:
        x = np.asarray(s) - mean
        for k in range(min(L, len(x) - 1) + 1):
            sums[k] += np.dot(x[: len(x) - k], x[k:])
            pairs[k] += len(x) - k
    return sums, pairs


def test_segmented_autocovariance_matches_definition_and_never_spans_a_gap():
    rng = np.random.default_rng(0)
    segs = [rng.standard_normal(n) + 3.0 for n in (50, 7, 120)]
    acv = autocovariance(segs, 0.1, 30, estimator="unbiased")
    mean = np.concatenate(segs).mean()
    sums, pairs = _direct(segs, 30, mean)
    assert acv.mean_m == pytest.approx(mean, rel=1e-12)
    np.testing.assert_array_equal(acv.pairs, pairs)
    np.testing.assert_allclose(acv.acov_m2, sums / pairs, rtol=1e-10, atol=1e-12)
    b = autocovariance(segs, 0.1, 30, estimator="biased")
    np.testing.assert_allclose(b.acov_m2, sums / 177, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(acv.lag_s, np.arange(31) * 0.1)
    # concatenating the segments would create products across the joins: different numbers
    joined = autocovariance([np.concatenate(segs)], 0.1, 30)
    assert not np.allclose(joined.acov_m2[1:], acv.acov_m2[1:])


def test_bartlett_cov_matches_monte_carlo_for_ar1():
    """Var and covariance of the sample autocovariance of an AR(1): formula vs 400 replicas."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(1)
    beta, dt, n, reps = 0.5, 0.1, 4000, 400
    a = np.exp(-beta * dt)
    e = rng.standard_normal((reps, n + 500)) * np.sqrt(1 - a * a)
    x = lfilter([1.0], [1.0, -a], e, axis=1)[:, 500:]
    lags = np.array([1, 5, 20])
    est = np.array([[np.dot(r[: n - k], r[k:]) / (n - k) for k in lags] for r in x])
    C = bartlett_cov(1.0, beta, 0.0, 0.0, dt, lags, n - np.arange(0, 21), n)
    mc = np.cov(est.T)
    # 400 replicas: the sample variance is within ~15 % (2 sigma of a chi2 with 400 dof)
    np.testing.assert_allclose(np.diag(mc), np.diag(C), rtol=0.2)
    corr_mc = mc[0, 1] / np.sqrt(mc[0, 0] * mc[1, 1])
    corr_b = C[0, 1] / np.sqrt(C[0, 0] * C[1, 1])
    assert corr_mc == pytest.approx(corr_b, abs=0.1)


def test_fit_recovers_exact_model_autocovariance():
    """Noise-free input (the model's own ACF plus white noise at lag 0): exact recovery."""
    m = GaussMarkov2(100.0, 0.04, 0.17)
    dt, L = 0.1, 600
    lag = np.arange(L + 1) * dt
    acov = m.acf(lag)
    acov[0] += 25.0
    from baroins_cli.core.acf import Autocovariance

    acv = Autocovariance(lag_s=lag, acov_m2=acov, pairs=72000 - np.arange(L + 1), n_samples=72000,
                         dt_s=dt, estimator="unbiased", mean_m=0.0)
    f = fit_acf(acv, max_lag_s=60.0)
    assert f.sigma2_m2 == pytest.approx(100.0, rel=1e-6)
    assert f.beta_per_s == pytest.approx(0.04, rel=1e-6)
    assert f.omega_rad_per_s == pytest.approx(0.17, rel=1e-6)
    assert f.white_var_m2 == pytest.approx(25.0, rel=1e-5)
    assert f.quality["estimator"] == "gls"
    assert f.quality["rms_z"] < 1e-4
    # first order on a first-order ACF
    acov1 = 4.0 * np.exp(-0.2 * lag)
    acv1 = Autocovariance(lag_s=lag, acov_m2=acov1, pairs=acv.pairs, n_samples=72000, dt_s=dt,
                          estimator="unbiased", mean_m=0.0)
    f1 = fit_acf(acv1, max_lag_s=30.0, first_order=True)
    assert f1.omega_rad_per_s == 0.0
    assert f1.beta_per_s == pytest.approx(0.2, rel=1e-6)
    assert f1.white_var_m2 == pytest.approx(0.0, abs=1e-6)


def test_gm_acf_is_the_shaping_filter_acf():
    m = GaussMarkov2(7.0, 0.3, 1.1)
    tau = np.linspace(0, 20, 50)
    np.testing.assert_allclose(gm_acf(tau, 7.0, 0.3, 1.1), m.acf(tau), rtol=1e-14)
