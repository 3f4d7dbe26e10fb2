"""Foundation: config schema, gravity, Gauss-Markov shaping filter, CLI skeleton."""
import numpy as np
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.config import ConfigError, dump_config, load_config
from baroins_cli.core import gravity
from baroins_cli.core.gauss_markov import GaussMarkov2


def test_help_and_version():
    r = CliRunner().invoke(cli, ["--help"])
    assert r.exit_code == 0
    for name in ("inspect", "fit", "fuse", "batch", "simulate"):
        assert name in r.output
    r = CliRunner().invoke(cli, ["--version"])
    assert r.exit_code == 0 and "0.1.0" in r.output


def test_config_unknown_key_names_nearest(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[baro_error]\nsigma2_m = 3.0\n")
    with pytest.raises(ConfigError, match=r"baro_error\.sigma2_m .*did you mean baro_error\.sigma2_m2"):
        load_config(p)
    p.write_text("[filtr]\nmodel='paper'\n")
    with pytest.raises(ConfigError, match=r"\[filter\]"):
        load_config(p)


def test_config_round_trip(tmp_path):
    cfg = load_config("configs/paper.toml")
    assert cfg["baro_error"]["beta_per_s"] == 0.04
    assert cfg["baro_error"]["omega_rad_per_s"] == 0.17
    assert cfg["baro_error"]["sigma2_m2"] == 100.0
    p = tmp_path / "rt.toml"
    p.write_text(dump_config(cfg))
    assert load_config(p) == cfg


def test_config_bad_values(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[filter]\nmodel = 'kalman'\n")
    with pytest.raises(ConfigError, match="paper, paper\\+bias, loop3"):
        load_config(p)
    p.write_text("[baro_error]\nbeta_per_s = 'fast'\n")
    with pytest.raises(ConfigError, match="must be a number"):
        load_config(p)


def test_gravity_somigliana_known_values():
    # WGS-84 normal gravity: 9.7803253359 at the equator, 9.8321849378 at the poles (TR8350.2)
    assert gravity.gravity_mps2(0.0) == pytest.approx(9.7803253359, abs=1e-9)
    assert gravity.gravity_mps2(90.0) == pytest.approx(9.8321849378, abs=1e-8)
    # free-air gradient about -3.086e-6 /s^2
    assert gravity.gravity_gradient_per_s2(45.0) == pytest.approx(-3.086e-6, rel=2e-3)
    # the corrected erratum: time constant sqrt(R/2g) about 570 s
    tau = np.sqrt(gravity.effective_radius_m(45.0) / (2 * gravity.gravity_mps2(45.0)))
    assert 560 < tau < 580


def test_gauss_markov_acf_exact():
    from scipy.linalg import expm

    gm = GaussMarkov2(100.0, 0.04, 0.17)
    P = gm.stationary_cov()
    assert P[0, 0] == pytest.approx(100.0, rel=1e-12)
    for tau in (0.0, 0.5, 3.0, 10.0, 37.0):
        assert (expm(gm.F() * tau) @ P)[0, 0] == pytest.approx(float(gm.acf(tau)), abs=1e-9)


def test_van_loan_against_quadrature():
    from scipy.integrate import quad_vec
    from scipy.linalg import expm

    gm = GaussMarkov2(100.0, 0.04, 0.17)
    dt = 0.7
    Phi, Q = gm.discretize(dt)
    L = gm.G() * np.sqrt(gm.q_psd)
    Qn, _ = quad_vec(lambda s: expm(gm.F() * s) @ L @ L.T @ expm(gm.F() * s).T, 0, dt, epsabs=1e-13)
    np.testing.assert_allclose(Phi, expm(gm.F() * dt), atol=1e-14)
    np.testing.assert_allclose(Q, Qn, rtol=1e-9, atol=1e-12)
    # the paper's printed Q drops the (alpha - 2 beta) cross term: ours has it
    assert abs(Q[0, 1]) > 1e-3
    # stationarity: Phi P Phi^T + Q = P
    P = gm.stationary_cov()
    np.testing.assert_allclose(Phi @ P @ Phi.T + Q, P, rtol=1e-10, atol=1e-10)


def test_free_inertial_cosh_law():
    """A constant specific-force error dA grows as dA R/(2g) (cosh(t sqrt(2g/R)) - 1)."""
    from baroins_cli.core.ins import free_inertial

    lat = 45.0
    t = np.arange(0.0, 1500.0 + 1e-9, 0.5)
    g0 = gravity.gravity_mps2(lat, 0.0)
    dA = 1e-4 * 9.80665  # 100 micro-g
    h_true, _ = free_inertial(t, np.full_like(t, -g0), 0.0, 0.0, lat)
    h_err, _ = free_inertial(t, np.full_like(t, -g0 - dA), 0.0, 0.0, lat)
    dh = h_err - h_true
    expected = gravity.free_inertial_error_m(dA, t, lat)
    sel = t > 100
    np.testing.assert_allclose(dh[sel], expected[sel], rtol=0.01)


def test_simulate_first_order_limit():
    """omega = 0: the process is first-order Gauss-Markov, ACF sigma2 exp(-beta tau); P_inf singular."""
    from baroins_cli.core.gauss_markov import simulate

    gm = GaussMarkov2(4.0, 0.5, 0.0)
    x = simulate(gm, 200_000, 0.1, np.random.default_rng(0))[:, 0]
    assert np.isfinite(x).all()
    # lag-1 s autocorrelation of a first-order process: exp(-0.5); std error ~ 1/sqrt(n dt beta)
    r = np.mean(x[:-10] * x[10:]) / np.var(x)
    assert r == pytest.approx(np.exp(-0.5), abs=0.03)
    assert np.var(x) == pytest.approx(4.0, rel=0.08)
