"""Statistical acceptance of the baro-error fit on simulated records with known truth.

20 seeded records with the paper's model: sigma = 10 m (sigma2 = 100 m^2), beta = 0.04 /s,
omega = 0.17 rad/s, plus 10 m white noise; 2 h at 10 Hz (GaussMarkov2.simulate, exact
discretisation).  Both estimators (the Bartlett-GLS ACF fit and the Kalman MLE) must be
accurate (median and worst relative error) and honest (95 % intervals cover the truth in at
least 17 of 20 records); and they must agree within their intervals.

For scale: a plain least-squares fit of the FFT autocorrelation over lags 0-60 s scatters by
about 11 % (beta), 2 % (omega), 7 % (sigma2) on such records.  Measured on these 20 seeds
(relative error std / median |error| / worst; coverage of the 95 % intervals):
  ACF GLS: beta 8.5 / 6.1 / 20 %, omega 1.3 / 0.8 / 2.5 %, sigma2 6.2 / 5.4 / 12 %; 17, 20, 19 of 20
  MLE:     beta 8.2 / 4.9 / 19 %, omega 1.3 / 0.8 / 2.6 %, sigma2 6.1 / 5.4 / 12 %; 17, 20, 19 of 20
Over 100 other seeds (100-199) the intervals covered beta 95 (ACF) and 94 (MLE) times, sigma2
95 times each, with mean standard errors (7.1 %, 6.1 %) matching the scatter (7.5 %, 6.1 %).
The GLS fit with Bartlett's covariance is close to efficient: the MLE is barely better.
"""
import numpy as np
import pytest

from baroins_cli.core.gauss_markov import GaussMarkov2, simulate
from baroins_cli.core.gm_fit import fit_error_model

TRUTH = {"sigma2_m2": 100.0, "beta_per_s": 0.04, "omega_rad_per_s": 0.17}
MEDIAN_MAX = {"sigma2_m2": 0.08, "beta_per_s": 0.10, "omega_rad_per_s": 0.03}
WORST_MAX = {"sigma2_m2": 0.20, "beta_per_s": 0.30, "omega_rad_per_s": 0.06}
SEEDS = range(20)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def fits():
    model = GaussMarkov2(100.0, 0.04, 0.17)
    out = []
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        n = 72_000                      # 2 h at 10 Hz
        err = simulate(model, n, 0.1, rng)[:, 0] + 10.0 * rng.standard_normal(n) + 37.0
        r = fit_error_model([err], 0.1, method="acf", max_lag_s=60.0, both=True)
        out.append((r.chosen, r.other))
    return out


@pytest.mark.parametrize("which", [0, 1], ids=["acf", "mle"])
def test_accuracy_and_coverage(fits, which):
    for name, truth in TRUTH.items():
        est = np.array([f[which].__getattribute__(name) for f in fits])
        rel = np.abs(est / truth - 1.0)
        assert np.median(rel) < MEDIAN_MAX[name], (name, np.median(rel))
        assert rel.max() < WORST_MAX[name], (name, rel.max())
        cover = sum(f[which].ci[name][0] <= truth <= f[which].ci[name][1] for f in fits)
        assert cover >= 17, (name, cover)
    # the white noise (10 m std) is pinned down much better than the correlated part
    w = np.array([f[which].white_noise_std_m for f in fits])
    assert np.all(np.abs(w / 10.0 - 1.0) < 0.02)
    cover_w = sum(f[which].ci["white_noise_std_m"][0] <= 10.0 <= f[which].ci["white_noise_std_m"][1]
                  for f in fits)
    assert cover_w >= 17
    assert all(f[which].order == 2 for f in fits)
    assert all(f[which].method == ("acf", "mle")[which] for f in fits)


def test_acf_and_mle_agree_within_their_intervals(fits):
    for acf, mle in fits:
        for name in list(TRUTH) + ["white_noise_std_m"]:
            a, m = getattr(acf, name), getattr(mle, name)
            assert acf.ci[name][0] <= m <= acf.ci[name][1], (name, a, m, acf.ci[name])
            assert mle.ci[name][0] <= a <= mle.ci[name][1], (name, a, m, mle.ci[name])


def test_intervals_reflect_the_real_scatter(fits):
    """The mean reported standard error is within a third of the observed scatter."""
    for which in (0, 1):
        for name, truth in TRUTH.items():
            est = np.array([getattr(f[which], name) for f in fits])
            se = np.array([f[which].se[name] for f in fits])
            spread = est.std(ddof=1)
            assert 0.67 * spread < se.mean() < 1.5 * spread, (which, name, se.mean(), spread)
