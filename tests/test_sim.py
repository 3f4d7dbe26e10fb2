"""Simulator physics and statistics: truth consistency, the cosh law, the baro error's ACF.

Every expected number here comes from a closed form (Gauss-Markov autocovariance, the
free-inertial cosh law, WGS-84 gravity) or a second implementation (the plain-loop
``core.gauss_markov.simulate``, ``core.ins.free_inertial``), never from the simulator itself.
"""
import numpy as np
import pytest

from baroins_cli.core.gauss_markov import GaussMarkov2, simulate as gm_simulate_loop
from baroins_cli.core.gravity import free_inertial_error_m, gravity_mps2
from baroins_cli.core.ins import free_inertial
from baroins_cli.errors import UsageError
from baroins_cli.sim import simulate
from baroins_cli.sim.sensors import gauss_markov2_fast, isa_pressure_pa
from baroins_cli.sim.trajectory import QuinticChain, euler_to_dcm, euler_to_quat, dcm_to_euler
from baroins_cli.io.common import pressure_to_alt_m

QUIET = dict(acc_bias_mps2=(0.0, 0.0, 0.0), acc_noise_density=0.0, att_noise_rad=0.0,
             gyro_noise_density=0.0)


def _f_down_from_imu(r):
    """The simulator's IMU path, undone: rotate the logged body specific force to NED down
    with the true attitude."""
    tr = r.truth
    C = euler_to_dcm(tr.roll_rad, tr.pitch_rad, tr.yaw_rad)
    imu = r.series.get("imu").data
    acc = imu[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()
    return np.einsum("nj,nj->n", C[:, 2, :], acc)


# ------------------------------------------------------------------------------------------
# trajectory building blocks
# ------------------------------------------------------------------------------------------
def test_quintic_chain_hits_knots_and_is_c2():
    c = QuinticChain.from_knots([(0.0, 0.0, 0.0), (2.0, 3.0, 1.0), (5.0, 1.0, 0.0), (6.0, 1.0, 0.0)])
    y, yd, ydd = c(np.array([0.0, 2.0, 5.0, 6.0]))
    np.testing.assert_allclose(y, [0.0, 3.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(yd, [0.0, 1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ydd, 0.0, atol=1e-12)          # zero acceleration at knots
    # derivatives are those of the position (central differences, h = 1e-5)
    t = np.linspace(0.1, 5.9, 200)
    h = 1e-5
    yp, ydp, _ = c(t + h)
    ym, ydm, _ = c(t - h)
    y, yd, ydd = c(t)
    np.testing.assert_allclose((yp - ym) / (2 * h), yd, atol=1e-7)
    np.testing.assert_allclose((ydp - ydm) / (2 * h), ydd, atol=1e-6)


def test_euler_dcm_quat_round_trip():
    rng = np.random.default_rng(0)
    r, p, y = rng.uniform(-3, 3, 50), rng.uniform(-1.5, 1.5, 50), rng.uniform(-3.1, 3.1, 50)
    r2, p2, y2 = dcm_to_euler(euler_to_dcm(r, p, y))
    np.testing.assert_allclose([r2, p2, y2], [r, p, y], atol=1e-12)
    q = euler_to_quat(r, p, y)
    w, x, yq, z = q.T
    # quaternion -> DCM (Hamilton, body to NED) agrees with the Euler DCM
    C = euler_to_dcm(r, p, y)
    np.testing.assert_allclose(C[:, 2, 0], 2 * (x * z - w * yq), atol=1e-12)
    np.testing.assert_allclose(C[:, 0, 1], 2 * (x * yq - w * z), atol=1e-12)


# ------------------------------------------------------------------------------------------
# IMU physics
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("profile,duration", [("copter", 120.0), ("paper", 600.0)])
def test_at_rest_specific_force_is_minus_gravity(profile, duration):
    r = simulate(profile, duration_s=duration, seed=3, **QUIET)
    p = r.params
    imu = r.series.get("imu").data
    rest = (imu["t_s"] < p.t0_s + 15.0).to_numpy()           # both profiles start >= 25 s at rest
    g = gravity_mps2(p.lat_deg, p.home_alt_m)
    np.testing.assert_allclose(imu.loc[rest, "acc_z_mps2"], -g, atol=1e-12)
    np.testing.assert_allclose(imu.loc[rest, ["acc_x_mps2", "acc_y_mps2"]], 0.0, atol=1e-12)
    assert 9.7 < g < 9.9


@pytest.mark.parametrize("duration", [80.0, 100.0, 300.0])
def test_copter_profile_shape(duration):
    r = simulate("copter", duration_s=duration, seed=0)
    tr = r.truth
    h = tr.alt_imu_m - r.params.home_alt_m
    t = tr.t_imu_s - r.params.t0_s
    assert t[-1] == pytest.approx(duration, abs=0.01)
    assert np.all(np.abs(h[t < 25.0]) < 1e-12)              # >= 20 s on the ground first
    assert np.all(np.abs(h[t > duration - 4.0]) < 1e-9)     # landed at the end
    assert h.max() > 20.0
    assert np.degrees(np.abs(tr.roll_rad)).max() > 10.0     # manoeuvres with roll and pitch
    assert np.degrees(np.abs(tr.pitch_rad)).max() > 10.0
    # continuous acceleration: jerk bounded (no steps) at the IMU rate
    acc = np.gradient(tr.vz_imu_mps, tr.t_imu_s)
    assert np.abs(np.diff(acc)).max() < 0.1


def test_paper_profile_shape():
    r = simulate("paper", duration_s=3600.0, seed=0, imu_rate_hz=50.0)
    h = r.truth.alt_imu_m
    assert h.max() > 3000.0                                  # thousands of metres
    assert r.params.baro_sigma_m == 10.0 and r.params.baro_white_m == 10.0
    assert r.params.baro_beta_per_s == 0.04 and r.params.baro_omega_rad_per_s == 0.17
    assert abs(h[-1] - r.params.home_alt_m) < 1e-6           # landed
    assert r.series.get("baro").rate_hz == pytest.approx(10.0)


def test_aircraft_heading_holds_at_standstill(tmp_path):
    """After the roll-out the nose keeps the roll-out's track: it used to swing back to the
    runway heading in one sample when the ground speed fell below 0.5 m/s (a yaw-rate spike of
    262 rad/s on this flight, which the reader rightly dropped as impossible: 'log damage: 2
    records rejected' on a log of our own)."""
    from baroins_cli.io import read_log
    from baroins_cli.sim.writers import write_sim

    r = simulate("paper", duration_s=1608.0, seed=5081, imu_rate_hz=50.0, att_rate_hz=10.0)
    tr = r.truth
    yaw_rate = np.diff(np.unwrap(tr.yaw_rad)) / np.diff(tr.t_imu_s)
    assert np.max(np.abs(yaw_rate)) < 0.1            # the profile turns at ~0.03 rad/s
    gyr = np.column_stack([r.series.get("imu").data[f"gyr_{a}_radps"] for a in "xyz"])
    assert np.max(np.abs(gyr)) < 0.5
    path = tmp_path / "paper.bin"
    write_sim(r, path, truth=False)
    assert read_log(path).damage.records_rejected == 0


def test_imu_errors_are_what_was_asked():
    bias = (0.05, -0.02, 0.1)
    r = simulate("copter", duration_s=120.0, seed=5, acc_bias_mps2=bias, acc_noise_density=0.0,
                 att_noise_rad=0.0, const_acc_error_mps2=0.003)
    tr = r.truth
    imu = r.series.get("imu").data[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()
    C = euler_to_dcm(tr.roll_rad, tr.pitch_rad, tr.yaw_rad)
    err_body = imu - tr.f_body_true_mps2
    expected = np.asarray(bias) + C[:, 2, :] * 0.003         # body bias + C^T [0, 0, dA]
    np.testing.assert_allclose(err_body, expected, atol=1e-12)
    np.testing.assert_allclose(_f_down_from_imu(r) - tr.f_down_true_mps2,
                               tr.acc_error_down_mps2, atol=1e-12)
    # noise density: std per sample = density * sqrt(rate); chi-square sd of the std ~ 1/sqrt(2N)
    r = simulate("copter", duration_s=120.0, seed=5, acc_noise_density=0.05, imu_rate_hz=200.0)
    n = r.truth.acc_noise_body_mps2
    assert n.std(axis=0) == pytest.approx(np.full(3, 0.05 * np.sqrt(200.0)), rel=5 / np.sqrt(2 * len(n)))


@pytest.mark.parametrize("profile,duration,rate,tol_m", [("copter", 300.0, 200.0, 1e-3),
                                                          ("paper", 1500.0, 50.0, 0.05)])
def test_error_free_imu_integrates_to_truth(profile, duration, rate, tol_m):
    """With no sensor errors the free-inertial channel (core.ins) reproduces the true
    altitude: the specific force is exactly a - g(lat, h_true) along down.  The residual is the
    mechanisation's own trapezoid error (O(dt^2) per step, amplified by the unstable channel)."""
    r = simulate(profile, duration_s=duration, seed=0, imu_rate_hz=rate, **QUIET)
    tr = r.truth
    fd = _f_down_from_imu(r)
    np.testing.assert_allclose(fd, tr.f_down_true_mps2, atol=1e-12)
    h, v = free_inertial(tr.t_imu_s, fd, tr.alt_imu_m[0], tr.vz_imu_mps[0], lat_deg=r.params.lat_deg)
    assert np.abs(h - tr.alt_imu_m).max() < tol_m


@pytest.mark.parametrize("profile", ["paper", "copter"])
def test_constant_specific_force_error_follows_cosh_law(profile):
    """A constant error dA along down, through the simulator's IMU path (rotated into the body
    by the true attitude, rotated back by the true attitude), makes the free-inertial altitude
    drift by -dA R/(2g) (cosh(t sqrt(2g/R)) - 1) (docs/design.md, corrected erratum), within 1 %
    over 1500 s.  The closed form linearises gravity about one height (the home altitude);
    the aircraft climbing to ~3 km changes sqrt(2g/R) by ~0.1 %, which costs ~0.04 % here."""
    dA = 1e-4                                                 # ~10 ug
    r = simulate(profile, duration_s=1500.0, seed=0, imu_rate_hz=50.0, const_acc_error_mps2=dA,
                 **QUIET)
    tr = r.truth
    fd = _f_down_from_imu(r)
    h, _ = free_inertial(tr.t_imu_s, fd, tr.alt_imu_m[0], tr.vz_imu_mps[0], lat_deg=r.params.lat_deg)
    dh = h - tr.alt_imu_m
    pred = free_inertial_error_m(-dA, tr.t_imu_s - tr.t_imu_s[0], r.params.lat_deg,
                                 r.params.home_alt_m)
    assert pred[-1] < -150.0                                   # the channel has really diverged
    big = np.abs(pred) > 1.0
    assert np.all(np.abs(dh[big] - pred[big]) <= 0.01 * np.abs(pred[big]))
    assert abs(dh[-1] / pred[-1] - 1.0) < 0.01


# ------------------------------------------------------------------------------------------
# barometer error
# ------------------------------------------------------------------------------------------
def test_fast_gauss_markov_equals_loop_reference():
    m = GaussMarkov2(100.0, 0.04, 0.17)
    a = gm_simulate_loop(m, 20000, 0.1, np.random.default_rng(11))
    b = gauss_markov2_fast(m, 20000, 0.1, np.random.default_rng(11))
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


def _acov(x, maxlag):
    """Biased (divide by N) sample autocovariance, lags 0..maxlag, by FFT."""
    x = x - x.mean()
    n = len(x)
    f = np.fft.rfft(x, 2 * n)
    return np.fft.irfft(f * np.conj(f))[: maxlag + 1] / n


def test_baro_error_autocorrelation_matches_model():
    """Empirical autocovariance of a long record vs sigma2 e^{-beta tau} cos(omega tau).

    Tolerance from Bartlett's formula for the autocovariance estimator of a Gaussian process,
    Var(c_k) ~ (1/N) sum_m [gamma(m)^2 + gamma(m+k) gamma(m-k)]  (Priestley 1981, eq. 5.3.21;
    Box & Jenkins), evaluated with the model gamma.  Each lag must lie within 4.5 sd; with
    61 tested lags (strongly correlated) the chance of a false failure is far below 1e-3, and
    the seed is fixed.  The estimator's O(1/N) bias (mean removal, 1/N divisor) is ~1e-4
    sigma2 here, negligible.  The record: 20 hours at 10 Hz, the paper's parameters.
    """
    m = GaussMarkov2(100.0, 0.04, 0.17)
    dt = 0.1
    n = 720_000
    x = gauss_markov2_fast(m, n, dt, np.random.default_rng(2024))[:, 0]
    lags = np.arange(0, 601, 10)                              # 0..60 s every 1 s
    c = _acov(x, lags[-1])[lags]
    gamma = m.acf(lags * dt)
    M = 4000                                                  # 400 s: gamma ~ e^-16 sigma2
    mm = np.arange(-M, M + 1)
    g = m.acf(mm * dt)
    var = np.array([(np.sum(g ** 2) + np.sum(m.acf((mm + k) * dt) * m.acf((mm - k) * dt))) / n
                    for k in lags])
    z = (c - gamma) / np.sqrt(var)
    assert np.all(np.abs(z) < 4.5), (lags[np.argmax(np.abs(z))], z.max(), z.min())
    # and the tolerance is tight enough to matter: a 15 % error in omega would fail
    wrong = GaussMarkov2(100.0, 0.04, 0.17 * 1.15).acf(lags * dt)
    assert np.any(np.abs((c - wrong) / np.sqrt(var)) > 4.5)


def test_baro_error_starts_stationary():
    """x[0] is drawn from P_inf: across many seeds its variance is sigma2 (sd sqrt(2/N))."""
    m = GaussMarkov2(100.0, 0.04, 0.17)
    x0 = np.array([gauss_markov2_fast(m, 1, 0.1, np.random.default_rng(s))[0, 0] for s in range(3000)])
    assert x0.var() == pytest.approx(100.0, rel=4.5 * np.sqrt(2 / 3000))


def test_simulated_baro_is_truth_plus_gauss_markov_plus_white():
    r = simulate("paper", duration_s=900.0, seed=7, imu_rate_hz=50.0)
    p = r.params
    tr = r.truth
    baro = r.series.get("baro").data
    np.testing.assert_allclose(baro["alt_m"] - tr.alt_baro_true_m, tr.baro_error_m, atol=1e-9)
    np.testing.assert_allclose(tr.baro_error_m, tr.baro_gm_m + tr.baro_white_m, atol=1e-12)
    # the correlated part is the exact-discretisation process, from its own seeded stream
    rng_gm = np.random.default_rng(p.seed).spawn(8)[3]
    gm = GaussMarkov2(p.baro_sigma_m ** 2, p.baro_beta_per_s, p.baro_omega_rad_per_s)
    ref = gauss_markov2_fast(gm, len(tr.t_baro_s), 1.0 / p.baro_rate_hz, rng_gm)[:, 0]
    np.testing.assert_allclose(tr.baro_gm_m, ref, atol=1e-12)
    n = len(tr.baro_white_m)
    assert tr.baro_white_m.std() == pytest.approx(p.baro_white_m, rel=5 / np.sqrt(2 * n))
    # pressure: ISA with the ground pressure, inverted exactly by io.common
    h_rel = pressure_to_alt_m(baro["pressure_pa"], r.ground_pressure_pa)
    np.testing.assert_allclose(h_rel, baro["alt_m"] - p.home_alt_m, atol=1e-6)
    # standard atmosphere at the home altitude as the ground pressure
    assert r.ground_pressure_pa == pytest.approx(isa_pressure_pa(p.home_alt_m, 101325.0))


def test_reference_noise():
    r = simulate("copter", duration_s=600.0, seed=1, gps_noise_m=1.5, gps_rw_m_per_sqrt_s=0.0,
                 gps_rate_hz=5.0, imu_rate_hz=20.0)
    e = r.truth.ref_error_m
    ref = r.series.get("ref").data
    np.testing.assert_allclose(ref["alt_m"] - np.interp(ref["t_s"], r.truth.t_imu_s, r.truth.alt_imu_m),
                               e, atol=1e-9)
    assert e.std() == pytest.approx(1.5, rel=5 / np.sqrt(2 * len(e)))
    assert r.series.get("ref").rate_hz == pytest.approx(5.0)
    dv = ref["vz_mps"] - np.interp(ref["t_s"], r.truth.t_imu_s, r.truth.vz_imu_mps)
    assert dv.std() == pytest.approx(0.1, rel=5 / np.sqrt(2 * len(dv)))   # default velocity noise
    # random walk: the variance of k-step increments grows as rw^2 k dt (white part removed)
    r = simulate("copter", duration_s=3000.0, seed=1, gps_noise_m=0.0, gps_rw_m_per_sqrt_s=0.1,
                 gps_rate_hz=1.0, imu_rate_hz=10.0, att_rate_hz=1.0, truth_rate_hz=1.0)
    e = r.truth.ref_error_m
    d = e[100:] - e[:-100]
    assert d.var() == pytest.approx(0.01 * 100, rel=0.35)    # ~29 independent 100-s windows


def test_deterministic_and_seed_dependent():
    a = simulate("copter", duration_s=100.0, seed=4)
    b = simulate("copter", duration_s=100.0, seed=4)
    c = simulate("copter", duration_s=100.0, seed=5)
    for kind in ("imu", "attitude", "baro", "ref", "truth"):
        assert a.series.get(kind).data.equals(b.series.get(kind).data)
    assert not np.allclose(a.truth.baro_error_m, c.truth.baro_error_m)
    np.testing.assert_array_equal(a.truth.alt_imu_m, c.truth.alt_imu_m)  # same flight


def test_bad_parameters_say_what_to_do():
    with pytest.raises(UsageError, match="at least 80 s"):
        simulate("copter", duration_s=30.0)
    with pytest.raises(UsageError, match="unknown profile 'glider'"):
        simulate("glider")
    with pytest.raises(UsageError, match="did you mean 'baro_sigma_m'"):
        simulate("copter", duration_s=100.0, baro_sigma=3.0)
    with pytest.raises(UsageError, match="between 0.1 and 2000 Hz"):
        simulate("copter", duration_s=100.0, imu_rate_hz=0.0)
    with pytest.raises(UsageError, match="must be > 0"):
        simulate("copter", duration_s=100.0, baro_beta_per_s=-1.0)


def test_true_latitude_gravity_option():
    """Default gravity is at the home latitude (the mechanisation's model); the option uses
    each sample's latitude, and the difference is exactly g(lat_true, h) - g(lat0, h)."""
    a = simulate("paper", duration_s=900.0, seed=0, imu_rate_hz=10.0, **QUIET)
    b = simulate("paper", duration_s=900.0, seed=0, imu_rate_hz=10.0, true_lat_gravity=True, **QUIET)
    ev = b.trajectory.evaluate(b.truth.t_imu_s)
    expected = -(gravity_mps2(ev["lat_deg"], ev["alt_m"]) - gravity_mps2(a.params.lat_deg, ev["alt_m"]))
    np.testing.assert_allclose(b.truth.f_down_true_mps2 - a.truth.f_down_true_mps2, expected, atol=1e-12)
    assert np.abs(expected).max() > 1e-5                      # the aircraft does travel north


def test_params_grouped_and_flat_keywords():
    """SimParams groups its parameters; the flat keywords build and read the same values."""
    from baroins_cli.sim.simulator import FLAT_KEYWORDS, SimParams, default_params

    p = default_params("plane", baro_sigma_m=3.0, gps_delay_s=0.2, vib_harmonics=[1, 0.3],
                       touchdown_g=5.0)
    assert p.baro.sigma_m == p.baro_sigma_m == 3.0
    assert p.log.gps_delay_s == 0.2 and p.vib.harmonics == (1.0, 0.3)
    assert p.events.touchdown_g == 5.0 and p.site.lat_deg == 45.0
    assert SimParams.from_flat(**p.flat()) == p
    assert set(p.flat()) == set(FLAT_KEYWORDS) and len(FLAT_KEYWORDS) == 66
    assert SimParams.from_flat() == SimParams()
    with pytest.raises(TypeError, match="baro_sigma"):
        SimParams.from_flat(baro_sigma=1.0)
    with pytest.raises(AttributeError):
        p.baro_sigma


def test_parameter_table_is_the_one_source():
    """sim/parameters.toml holds every flat keyword (its group, default and option): the
    fields, the bounds and simulate's options all come from it."""
    from baroins_cli.commands.simulate import command
    from baroins_cli.sim.parameters import PARAMETERS
    from baroins_cli.sim.simulator import _GROUPS, FLAT_KEYWORDS, SimParams, default_params

    prefixes = {"": "", **{g: prefix for g, (_, prefix) in _GROUPS.items()}}
    assert FLAT_KEYWORDS == {k: (p.group, k[len(prefixes[p.group]):])
                             for k, p in PARAMETERS.items()}
    assert SimParams().flat() == {k: p.default for k, p in PARAMETERS.items()}
    options = {o.name: o for o in command.params}
    for k, p in PARAMETERS.items():
        if p.flag:
            assert options[k].opts == [p.flag] and options[k].help == p.option_help()
    assert options["wind_mps"].help == "Mean wind, m/s [0]."
    assert options["imu_rate_hz"].help == "IMU rate, Hz [copter 200, paper 100]."
    # each profile's own values (the paper's aircraft: navigation-grade IMU, 10 m baro) from
    # the table's `profiles`, the others at the copter's
    paper = default_params("paper")
    assert (paper.duration_s, paper.log.imu_rate_hz, paper.imu.acc_noise_density,
            paper.imu.acc_bias_mps2, paper.baro.sigma_m, paper.site.lon_deg) == (
        3600.0, 100.0, 5e-4, (3e-4, -2e-4, 5e-4), 10.0, 77.6)
    plane, quad = default_params("plane"), default_params("quadplane")
    assert (plane.duration_s, quad.duration_s) == (1800.0, 900.0)
    assert plane.flat() == {**SimParams().flat(), "profile": "plane", "duration_s": 1800.0}
    assert options["vib_rms_mps2"].help.endswith("[0: none].")
    with pytest.raises(UsageError, match=r"^--wind 50 is out of range; give 0 to 40 m/s$"):
        default_params(wind_mps=50.0)
    with pytest.raises(UsageError, match=r"^wind_mps = -1 must be a finite number >= 0$"):
        default_params(wind_mps=-1.0)
    with pytest.raises(UsageError, match=r"^--thrust-hover 0 is out of range; give 0.05 to 1$"):
        default_params(thrust_hover=0.0)
