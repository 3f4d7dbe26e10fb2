"""Allan deviation and the accelerometer white-noise PSD (core/allan.py)."""
import numpy as np
import pytest

from baroins_cli.core.allan import allan_noise, overlapping_adev


def test_adev_of_white_noise_is_sqrt_psd_over_tau():
    rng = np.random.default_rng(0)
    dt, A = 0.01, 4e-4
    y = np.sqrt(A / dt) * rng.standard_normal(200_000)
    tau, adev, nt = overlapping_adev(y, dt, m_values=[1, 10, 100])
    # AVAR = A / tau for white noise of PSD A; ~0.3 % / 1 % / 3 % sampling error here
    np.testing.assert_allclose(adev ** 2 * tau, A, rtol=0.08)
    assert list(nt) == [200_000 - 1, 200_000 - 19, 200_000 - 199]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_psd_recovered_within_20_percent_with_bias_random_walk(seed):
    """Stationary IMU: gravity + white noise of PSD A + a bias random walk (PSD K^2)."""
    rng = np.random.default_rng(seed)
    dt, dur, A, K2 = 0.02, 120.0, 2.5e-3, 1e-5
    n = int(dur / dt)
    bias = np.cumsum(np.sqrt(K2 * dt) * rng.standard_normal(n))
    y = -9.81 + np.sqrt(A / dt) * rng.standard_normal(n) + bias
    r = allan_noise(y, dt)
    assert r.psd_m2_per_s3 == pytest.approx(A, rel=0.2)
    assert r.psd_ci[0] < r.psd_m2_per_s3 < r.psd_ci[1]
    assert r.bias_instability_mps2 == pytest.approx(r.adev_mps2.min() / 0.664)


def test_pure_white_noise_has_its_adev_minimum_at_the_long_taus():
    rng = np.random.default_rng(4)
    r = allan_noise(0.05 * rng.standard_normal(3000), 0.02)
    # no floor in white noise: the minimum sits in the last third of the taus (log scale)
    assert r.bias_instability_tau_s >= r.tau_s[-1] ** (2 / 3) * r.tau_s[0] ** (1 / 3)
    assert r.psd_m2_per_s3 == pytest.approx(0.05 ** 2 * 0.02, rel=0.2)
