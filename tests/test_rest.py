"""Rest detection and the zero-velocity updates (core/rest.py, estimate/engine.py), and the output
guard (core/guard.py): against closed forms and simulated truth."""
import numpy as np
import pandas as pd
import pytest

from baroins_cli.align import align
from baroins_cli.core import rest as R
from baroins_cli.core.guard import departures
from baroins_cli.pipeline.fuse import fuse_aligned as fuse_inputs
from baroins_cli.series import FlightSeries, Stream

G = 9.80665


def _imu(t, acc_std, rng, gyro_std=0.001, bias=(0.0, 0.0, 0.0)):
    n = len(t)
    a = rng.normal(0.0, 1.0, (n, 3)) * np.asarray(acc_std)[:, None].T if np.ndim(acc_std) else \
        rng.normal(0.0, acc_std, (n, 3))
    a[:, 2] -= G
    a += np.asarray(bias)
    g = rng.normal(0.0, gyro_std, (n, 3))
    return pd.DataFrame({"t_s": t, "acc_x_mps2": a[:, 0], "acc_y_mps2": a[:, 1],
                         "acc_z_mps2": a[:, 2], "gyr_x_radps": g[:, 0], "gyr_y_radps": g[:, 1],
                         "gyr_z_radps": g[:, 2]})


def _series(imu, baro, att=None):
    if att is None:
        t = imu.t_s.to_numpy()[::4]
        att = pd.DataFrame({"t_s": t, "roll_rad": np.zeros(len(t)), "pitch_rad": np.zeros(len(t)),
                            "yaw_rad": np.zeros(len(t))})
    return FlightSeries("csv", [Stream("imu", 0, "IMU", imu), Stream("attitude", 0, "ATT", att),
                                Stream("baro", 0, "BARO", baro)], meta={"lat_deg": 47.0})


def _cfg(**baro):
    """Every noise key set: the filter runs with this model as given."""
    be = {"sigma2_m2": 1e-4, "beta_per_s": 0.04, "omega_rad_per_s": 0.17,
          "white_noise_std_m": 0.1, **baro}
    return {"baro_error": be, "accelerometer": {"psd_m2_per_s3": 1e-3, "bias_psd_m2_per_s5": 1e-8},
            "filter": {"model": "paper+bias"}}


def test_quiet_stretches_found_and_split_at_vibration():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 50.0, 0.01)
    std = np.where((t > 20) & (t < 30), 0.6, 0.01)       # motors on for 10 s
    imu = _imu(t, 0.0, rng)
    for c in ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2"):
        imu[c] += rng.normal(0, 1, len(t)) * std
    acc = imu[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()
    gyr = imu[["gyr_x_radps", "gyr_y_radps", "gyr_z_radps"]].to_numpy()
    st = R.quiet_stretches(t, acc, gyr)
    assert len(st) == 2
    # the moving window (2 s, centred) ends a stretch within a window of the change
    assert st[0].t0_s == pytest.approx(0.0) and 19.0 <= st[0].t1_s <= 20.0
    assert 30.0 <= st[1].t0_s <= 31.0 and st[1].t1_s == pytest.approx(t[-1])
    # the pose: the mean specific force over the ends, gravity down the body z axis
    assert st[0].acc_first_mps2[2] == pytest.approx(-G, abs=0.01)


def test_steady_climb_and_hover_are_not_rest():
    """An IMU cannot tell rest from uniform motion: a quiet IMU under a climbing baro, or a
    hover far above the log's first and last baro levels, is not at rest."""
    tau = np.arange(0.0, 60.0, 0.1)
    climb = 1.0 * tau                                       # 1 m/s
    st = [R.QuietStretch(0.0, 60.0, (0, 0, -G), (0, 0, -G))]
    assert R.rest_plan(tau, climb, st, 0.1).n_still == 0
    # hover at 20 m between a take-off and a landing at 0 (no state logged): not rest; the
    # ground before and after is
    z = np.r_[np.zeros(100), 20.0 * np.ones(400), np.zeros(100)]
    st = [R.QuietStretch(0.0, 9.9, (0, 0, -G), (0, 0, -G)),
          R.QuietStretch(10.0, 49.9, (0, 0, -G), (0, 0, -G)),
          R.QuietStretch(50.0, 59.9, (0, 0, -G), (0, 0, -G))]
    plan = R.rest_plan(tau, z, st, 0.1)
    still = plan.still.astype(bool)
    assert still[1:99].all() and not still[101:499].any() and still[501:599].all()
    # with the log's own state, as positive evidence only: landed on a roof 20 m up (the
    # state says ground there) is rest; a state that says airborne (a bench board that
    # reports itself armed) does not veto the first stretch at the log's first level
    ground = np.zeros(len(tau), bool)
    ground[100:500] = True
    plan = R.rest_plan(tau, z, st, 0.1, ground=ground)
    still = plan.still.astype(bool)
    assert still[1:99].all() and still[101:499].all() and still[501:599].all()
    # the climb stays moving whatever the state says
    assert R.rest_plan(tau, climb, st[:1], 0.1, ground=np.ones(len(tau), bool)).n_still == 0


def test_board_at_rest_holds_still_whatever_its_imu_and_baro_do():
    """A board at rest for 200 s with a biased accelerometer (0.5 m/s^2) and a baro that drifts
    by 1.5 m: the fused altitude holds still (std < 1 cm) where the baro's std is 0.45 m, and
    its level is the baro's mean less the identified drift's."""
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 200.0, 0.01)
    imu = _imu(t, 0.01, rng, bias=(0.3, -0.2, 0.5))
    tb = np.arange(0.0, 200.0, 0.1)
    drift = 1.5 * (tb / 200.0) ** 2
    zb = 100.0 + drift + rng.normal(0.0, 0.1, len(tb))
    inp = align(_series(imu, pd.DataFrame({"t_s": tb, "alt_m": zb})))
    res = fuse_inputs(inp, _cfg(sigma2_m2=1.0, beta_per_s=0.005, omega_rad_per_s=0.0))
    f = res.alt_fused_m
    assert np.std(zb) > 0.4
    assert np.std(f) < 0.01
    assert (res.status_names() == "ok").all()
    assert np.nanmax(np.abs(res.vz_fused_mps)) < 0.01


def test_rest_level_is_the_generalised_least_squares_constant():
    """At rest the smoothed altitude is one constant h under z = h + x1 + n (x1 the correlated
    baro error, n white): the generalised least-squares estimate from every baro sample,
    (1' S^-1 z) / (1' S^-1 1), with variance 1 / (1' S^-1 1), S the model's covariance of
    x1 + n (a second implementation: dense, from the autocorrelation).  The first epoch's prior
    (its sample with 1 m init std) adds a weight of 1 % of one sample's."""
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 100.0, 0.01)
    imu = _imu(t, 0.01, rng, bias=(0.0, 0.0, 0.2))
    tb = np.arange(0.05, 100.0, 0.1)
    zb = 50.0 + rng.normal(0.0, 0.1, len(tb))
    inp = align(_series(imu, pd.DataFrame({"t_s": tb, "alt_m": zb})))
    s2, beta, omega, w = 0.01 ** 2, 0.04, 0.17, 0.1
    res = fuse_inputs(inp, _cfg(sigma2_m2=s2, beta_per_s=beta, omega_rad_per_s=omega,
                                white_noise_std_m=w))
    assert (res.status_names() == "ok").all()
    lag = np.abs(tb[:, None] - tb[None, :])
    S = s2 * np.exp(-beta * lag) * np.cos(omega * lag) + w ** 2 * np.eye(len(tb))
    one = np.ones(len(tb))
    Si1 = np.linalg.solve(S, one)
    h_gls = float(Si1 @ zb / (Si1 @ one))
    sd_gls = float(1.0 / np.sqrt(Si1 @ one))
    assert np.ptp(res.alt_fused_m) < 1e-6
    assert res.alt_fused_m[0] == pytest.approx(h_gls, abs=0.05 * sd_gls)
    assert np.median(res.alt_fused_std_m) == pytest.approx(sd_gls, rel=0.01)


def test_short_gap_at_rest_in_the_same_pose_is_bridged_and_a_baro_step_is_the_baros():
    """Rest, a 4-s logging gap, rest in the same pose: one level across it, although the baro
    was re-zeroed in the gap (a 1.3-m step)."""
    rng = np.random.default_rng(3)
    t = np.r_[np.arange(0.0, 60.0, 0.01), np.arange(64.0, 120.0, 0.01)]
    imu = _imu(t, 0.01, rng, bias=(0.1, 0.0, -0.3))
    tb = np.r_[np.arange(0.0, 60.0, 0.1), np.arange(64.0, 120.0, 0.1)]
    zb = 10.0 + np.where(tb > 62, -1.3, 0.0) + rng.normal(0.0, 0.1, len(tb))
    inp = align(_series(imu, pd.DataFrame({"t_s": tb, "alt_m": zb})))
    res = fuse_inputs(inp, _cfg(sigma2_m2=1.0, beta_per_s=0.002, omega_rad_per_s=0.0))
    f = res.alt_fused_m
    assert np.ptp(f) < 0.05
    # without the bridge (the second rest in another pose) the runs restart at the gap
    imu2 = imu.copy()
    imu2.loc[imu2.t_s > 62, "acc_x_mps2"] += 0.5
    res2 = fuse_inputs(align(_series(imu2, pd.DataFrame({"t_s": tb, "alt_m": zb}))),
                       _cfg(sigma2_m2=1.0, beta_per_s=0.002, omega_rad_per_s=0.0))
    assert np.ptp(res2.alt_fused_m) > 1.0


def test_guard_finds_a_long_departure_not_a_short_one():
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 100.0, 0.1)
    baro = rng.normal(0.0, 0.1, len(t))
    fused = np.zeros(len(t))
    fused[(t > 30) & (t < 50)] = 5.0          # 20 s, 50 sigma of the baro white noise off
    fused[(t > 70) & (t < 71)] = 5.0          # 1 s: an excursion shorter than GUARD_MIN_S
    d = departures(t, fused, np.full(len(t), 0.02), baro, 1e-4, 0.1, 0.1)
    assert len(d) == 1
    a, b = d[0]
    assert 29.0 <= t[a] <= 31.5 and 48.5 <= t[b - 1] <= 51.0
    # within the model's bound (a correlated baro error of 3 m std allows 5 m): none
    assert departures(t, fused, np.full(len(t), 0.02), baro, 9.0, 0.1, 0.1) == []
