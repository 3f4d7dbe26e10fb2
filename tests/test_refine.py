"""The last stage of fuse's identification (estimate/steps.refine_on_all_epochs): Newton steps
inside bounds against closed forms, the reach of a parameter held at its bound against the
quadratic profile it assumes, and on a simulated 2-h aircraft flight its intervals against the
simulator's truth and the exact likelihood of the simulator's own baro error."""
import math

import numpy as np
import pytest

from baroins_cli.estimate import intervals, search


def test_bound_reach_is_where_the_quadratic_profile_rises_by_1_92():
    for g, v in ((0.0, 0.3), (0.7, 0.05), (3.0, 2.0), (-1.5, 0.4)):
        up = intervals.bound_reach_quadratic(g, v, -5.0, 5.0, 0.0, lower=True)
        t = up - 0.0
        assert abs(abs(g) * t + t * t / (2 * v) - 1.92) < 1e-9
        down = intervals.bound_reach_quadratic(g, v, -5.0, 5.0, 0.0, lower=False)
        assert abs(down + t) < 1e-12            # the mirror image
    # no further than the other bound
    assert intervals.bound_reach_quadratic(0.0, 100.0, -1.0, 1.0, 0.0, lower=True) == 1.0


def _quadratic(a, H):
    H = np.asarray(H, float)
    return lambda u: 0.5 * (u - a) @ H @ (u - a)


def test_newton_finds_the_optimum_inside_the_bounds():
    H = [[4.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 1.0]]
    a = np.array([0.3, -0.2, 0.1])
    lo, hi = np.full(3, -2.0), np.full(3, 2.0)
    u, f, g, Hn, at = search.newton(_quadratic(a, H), np.zeros(3), lo, hi, np.full(3, 0.01))
    np.testing.assert_allclose(u, a, atol=1e-6)
    np.testing.assert_allclose(Hn, H, atol=1e-6)
    assert at == [] and f < 1e-10


def test_newton_holds_a_parameter_at_its_bound_and_steps_the_others_on_their_block():
    """Optimum of the first coordinate below its bound: held there, the second at its
    conditional optimum a1 - H10 / H11 (lo0 - a0); the gradient there is the profile's slope."""
    H = np.array([[2.0, 0.8], [0.8, 1.0]])
    a = np.array([-1.0, 0.5])
    lo, hi = np.array([0.0, -3.0]), np.array([3.0, 3.0])
    u, f, g, Hn, at = search.newton(_quadratic(a, H), np.array([0.5, 0.0]), lo, hi, np.full(2, 0.01))
    assert at == [0] and u[0] == 0.0
    assert abs(u[1] - (a[1] - H[1, 0] / H[1, 1] * (0.0 - a[0]))) < 1e-6
    assert g[0] > 0 and abs(g[1]) < 1e-6
    # the profile of u0 (u1 re-optimised): slope g0, curvature 1/[H^-1]_00; its 1.92 rise
    v = np.linalg.inv(H)[0, 0]
    reach = intervals.bound_reach_quadratic(g[0], v, lo[0], hi[0], u[0], lower=True)
    prof = lambda t: 0.5 * (t - a[0]) ** 2 / v
    assert abs(prof(reach) - prof(0.0) - 1.92) < 1e-6


@pytest.mark.slow
def test_aircraft_flight_intervals_hold_the_truth_and_match_the_exact_likelihood():
    """The paper's 2-h aircraft flight (seed 22): identified on the subset alone with the
    baro error held, A ran to its 1e-7 bound and its interval, from a difference stencil that
    the bound clipped, was [1e-7, 1.31e-7] against a true 2.5e-7; the baro error's intervals
    (in log width) were 2.3x (omega), 2.0x (beta) and 1.6x (sigma2) those of the exact
    likelihood of the simulator's own baro error over the whole log (benchmarks/fit_coverage's
    oracle).  Now A's is [1e-7, 5.3e-7] and the three are within 1.07x of the oracle's."""
    from benchmarks.calibration_coverage import CASES
    from benchmarks.fit_coverage import oracle
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.sim.simulator import simulate

    kw = dict(CASES["aircraft2h"])
    prof = kw.pop("profile")
    res = simulate(prof, kw.pop("duration_s"), seed=22, **kw)
    cal = fuse(res.series).summary["calibration"]["parameters"]
    a = cal["accelerometer.psd_m2_per_s3"]
    assert a["ci95"][0] <= res.params.acc_noise_density ** 2 <= a["ci95"][1], a
    orc = oracle(res)
    for k in ("beta_per_s", "omega_rad_per_s", "sigma2_m2"):
        e = cal[f"baro_error.{k}"]
        lo, hi = e["ci95"]
        olo, ohi = orc[k]["ci95"]
        assert lo <= orc[k]["true"] <= hi, (k, e)
        assert math.log(hi / lo) < 1.2 * math.log(ohi / olo), (k, e, orc[k])


def test_short_log_keeps_the_baro_error_of_the_joint_best():
    """A 155-s copter (10 Hz baro: 1550 epochs, all of them in the identification) whose A the
    log cannot pin: refined again given A's fallback (0.01), its baro error became sigma2 8.6,
    beta 0.18 (true 11.6, 0.143; the joint best 14.3, 0.11) and fused 2.05 m against a 3.54 m
    baro; a log identified on every epoch is now left as the identification found it, and the
    joint refinement of longer logs holds undetermined parameters at the likelihood's best."""
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.sim.simulator import simulate

    res = simulate("copter", 155.0, seed=8726, imu_rate_hz=25.0, att_rate_hz=10.0,
                   baro_rate_hz=10.0, baro_sigma_m=3.41, baro_white_m=0.97,
                   baro_beta_per_s=0.143, baro_omega_rad_per_s=0.107, acc_noise_density=0.0267)
    run = fuse(res.series)
    r = run.result
    h = np.interp(r.t_s, res.truth.t_imu_s, res.truth.alt_imu_m)

    def rms(e):
        return float(np.sqrt(np.nanmean((e - np.nanmean(e)) ** 2)))
    assert rms(r.alt_fused_m - h) < 0.55 * rms(r.alt_baro_m - h)
    cal = run.summary["calibration"]["parameters"]
    assert cal["accelerometer.psd_m2_per_s3"]["source"].startswith("default")
    for k, v in (("sigma2_m2", 3.41 ** 2), ("beta_per_s", 0.143)):
        lo, hi = cal[f"baro_error.{k}"]["ci95"]
        assert lo <= v <= hi, (k, cal[f"baro_error.{k}"])


@pytest.mark.slow
def test_bias_walk_bounded_below_its_default_takes_the_likelihoods_best():
    """A 15-min paper flight (seed 9 of benchmarks/paper_flights.py; constant accelerometer
    bias) whose log bounds the bias walk to [1.5e-12, 1.5e-9], below the default 1e-8: the
    default clipped to the interval's top left the smoother 1.25x the true-parameter one
    (0.967 vs 0.773 m); the likelihood's best inside it gives 0.99x."""
    from benchmarks.unkind_presets import compare
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.sim.simulator import simulate

    res = simulate("paper", 900.0, seed=9)
    r = compare(res)
    assert r["filter_ok"] and r["smoother_ok"] and r["below_baro"], r
    e = fuse(res.series).summary["calibration"]["parameters"]["accelerometer.bias_psd_m2_per_s5"]
    assert e["source"].startswith("default") and e["ci95"][1] < 1e-8
    assert e["ci95"][0] <= e["value"] < 0.5 * e["ci95"][1], e
