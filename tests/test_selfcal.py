"""Self-calibration, the fault policy (docs/method.md): the innovation likelihood against a second,
dense implementation; the total-state filter (estimate/engine.py) against the feedback filter of
core/fusion.py;
identification, gaps, faults, calibrated.toml and the warnings, against simulated truth."""
import math
from dataclasses import replace

import numpy as np
import pytest

from baroins_cli.estimate import engine as V
from baroins_cli.estimate.layout import layout_for_bias as L
from baroins_cli.estimate.params import NoiseParams
from baroins_cli.core.kalman import FilterModel
from baroins_cli.core.gauss_markov import GaussMarkov2
from baroins_cli.pipeline.fuse import fuse
from baroins_cli.pipeline.fuse import fuse_aligned as fuse_inputs
from fuse_truth import config_for, make_flight


def rms(e):
    e = np.asarray(e, float)
    return float(np.sqrt(np.mean(e[np.isfinite(e)] ** 2)))


# ----------------------------------------------------------------------------- second implementation
def _model_of(p, with_bias):
    """The error-state FilterModel of core/kalman.py with NoiseParams p (full matrices)."""
    return FilterModel(name="paper+bias" if with_bias else "paper",
                       baro=GaussMarkov2(p.sigma2_m2, p.beta_per_s, p.omega_rad_per_s),
                       white_noise_std_m=p.white_noise_std_m,
                       accel_psd_m2_per_s3=p.accel_psd_m2_per_s3,
                       bias_psd_m2_per_s5=p.bias_psd_m2_per_s5 if with_bias else 0.0)


def _dense_loglik(ep, p, prior, with_bias, ref=None, smooth=False):
    """Plain numpy Kalman filter of the same linear system: Phi and Q by Van Loan on the full
    matrices (core/kalman.FilterModel), dense H, the likelihood summed over the updates; with
    smooth, a textbook RTS over the stored moments."""
    mdl = _model_of(p, with_bias)
    ni = 3 if with_bias else 2
    has_ref = ref is not None and len(ref)
    x, P = V.initial(ep, p, prior, L(with_bias), float(ref.z_m[0]) if has_ref else None)
    n = len(x)
    H = np.zeros(n)
    H[0], H[ni] = p.scale, 1.0
    ll = 0.0
    xs_p, Ps_p, xs_f, Ps_f, Phis = [], [], [], [], []
    for k in range(len(ep)):
        if k:
            Phi4, Q4 = mdl.discretize(ep.dt_s[k])   # error-state model: -b enters dv
            Phi = np.eye(n)
            Q = np.zeros((n, n))
            m = mdl.n_states
            Phi[:m, :m] = Phi4
            Q[:m, :m] = Q4
            if has_ref:
                Q[-1, -1] = p.ref_rw_psd_m2_per_s * ep.dt_s[k]
            x = Phi @ x
            x[0] += ep.dh_m[k]
            x[1] += ep.dv_mps[k]
            P = Phi @ P @ Phi.T + Q
            Phis.append(Phi)
        xs_p.append(x.copy())
        Ps_p.append(P.copy())
        nu = ep.z_m[k] - (ep.pivot + p.scale * (x[0] - ep.pivot) + x[ni])
        S = H @ P @ H + p.white_noise_std_m ** 2
        if k:   # (no update at the first epoch: the prior is the first baro sample's)
            ll += -0.5 * (math.log(2 * math.pi * S) + nu * nu / S)
            K = P @ H / S
            x = x + K * nu
            P = P - np.outer(K, K) * S
        if has_ref:
            for j in np.flatnonzero(ref.k == k):
                Hr = np.zeros(n)
                Hr[0], Hr[1], Hr[-1] = 1.0, ref.dt_s[j], 1.0
                nur = ref.z_m[j] - Hr @ x
                Sr = Hr @ P @ Hr + p.ref_white_std_m ** 2
                ll += -0.5 * (math.log(2 * math.pi * Sr) + nur * nur / Sr)
                Kr = P @ Hr / Sr
                x = x + Kr * nur
                P = P - np.outer(Kr, Kr) * Sr
        xs_f.append(x.copy())
        Ps_f.append(P.copy())
    if not smooth:
        return ll
    xs, Ps = [xs_f[-1]], [Ps_f[-1]]
    for k in range(len(ep) - 2, -1, -1):
        C = Ps_f[k] @ Phis[k].T @ np.linalg.inv(Ps_p[k + 1])
        xs.insert(0, xs_f[k] + C @ (xs[0] - xs_p[k + 1]))
        Ps.insert(0, Ps_f[k] + C @ (Ps[0] - Ps_p[k + 1]) @ C.T)
    return np.array(xs), np.array(Ps)


def _epochs(m=300, seed=0, dt=0.1):
    rng = np.random.default_rng(seed)
    t = np.cumsum(np.r_[0.0, dt * (1 + 0.2 * rng.random(m - 1))])   # uneven intervals
    z = 5.0 * np.sin(t / 7.0) + rng.normal(0, 0.3, m)
    dtv = np.diff(t, prepend=t[0])
    return V.Epochs(t_s=t, z_m=z, dt_s=dtv, dh_m=rng.normal(0, 0.01, m), dv_mps=rng.normal(0, 0.05, m),
                    q_extra=np.zeros((m, 3)), r_mult=np.ones(m), v0_mps=0.3, v0_var=0.01,
                    pivot_m=1.5)


P_TEST = NoiseParams(accel_psd_m2_per_s3=0.02, bias_psd_m2_per_s5=1e-5, sigma2_m2=2.0,
                       beta_per_s=0.05, omega_rad_per_s=0.2, white_noise_std_m=0.4, scale=1.04,
                       ref_white_std_m=0.7, ref_rw_psd_m2_per_s=1e-3)


@pytest.mark.parametrize("with_bias", [False, True])
@pytest.mark.parametrize("with_ref", [False, True])
def test_loglik_equals_the_dense_filter(with_bias, with_ref):
    ep = _epochs()
    prior = V.Prior()
    ref = None
    if with_ref:
        rng = np.random.default_rng(3)
        tr = np.sort(rng.uniform(ep.t_s[0], ep.t_s[-1], 60))
        ref = V.Reference.map_to(ep.t_s, tr, 100.0 + 5.0 * np.sin(tr / 7.0) + rng.normal(0, 0.7, 60))
    ours = V.loglik(ep, P_TEST, prior, L(with_bias), V.Policy(), ref)
    dense = _dense_loglik(ep, P_TEST, prior, with_bias, ref)
    assert ours == pytest.approx(dense, rel=1e-9, abs=1e-7)


def test_first_order_baro_error_omega_zero():
    """omega = 0 (first-order Gauss-Markov, as fit writes with first_order): finite, and the
    limit of small omega."""
    ep = _epochs()
    p0 = replace(P_TEST, omega_rad_per_s=0.0)
    a = V.loglik(ep, p0, V.Prior(), L(True), V.Policy())
    b = V.loglik(ep, replace(P_TEST, omega_rad_per_s=1e-7), V.Prior(), L(True), V.Policy())
    assert math.isfinite(a) and a == pytest.approx(b, rel=1e-9)


@pytest.mark.parametrize("with_bias", [False, True])
def test_smoother_equals_the_dense_rts(with_bias):
    ep = _epochs(m=120, seed=1)
    tr = V.run(ep, P_TEST, V.Prior(), L(with_bias), V.Policy(), smooth=True)
    xs, Ps = _dense_loglik(ep, P_TEST, V.Prior(), with_bias, smooth=True)
    np.testing.assert_allclose(tr.Xs, xs, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(tr.Ps, Ps, rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("with_bias", [False, True])
def test_sum_of_smoothed_altitude_covariances_equals_the_joint_posterior(with_bias):
    """The smoother's sum over all epoch pairs of the altitude errors' covariance (what the
    variance of their mean needs) equals the same sum from the joint posterior of all states,
    the inverse of the batch information matrix (a second method: no recursion at all)."""
    ep = _epochs(m=60, seed=2)
    p = P_TEST
    tr = V.run(ep, p, V.Prior(), L(with_bias), V.Policy(), smooth=True)
    mdl = _model_of(p, with_bias)
    ni = 3 if with_bias else 2
    _, P0 = V.initial(ep, p, V.Prior(), L(with_bias), None)
    n, m = len(P0), len(ep)
    J = np.zeros((n * m, n * m))
    J[:n, :n] += np.linalg.inv(P0)
    H = np.zeros(n)
    H[0], H[ni] = p.scale, 1.0
    for k in range(m):
        if k:
            Phi, Q = mdl.discretize(ep.dt_s[k])
            G = np.hstack([-Phi, np.eye(n)])          # x_k - Phi x_{k-1} ~ N(u, Q)
            sl = slice((k - 1) * n, (k + 1) * n)
            J[sl, sl] += G.T @ np.linalg.inv(Q) @ G
        if k:                                         # the filter takes no update at k = 0
            J[k * n:(k + 1) * n, k * n:(k + 1) * n] += np.outer(H, H) / p.white_noise_std_m ** 2
    C = np.linalg.inv(J)
    hh = C[0::n, 0::n]
    np.testing.assert_allclose(np.diag(hh), tr.Ps[:, 0, 0], rtol=1e-6)
    assert tr.sum_cov_hh_m2 == pytest.approx(hh.sum(), rel=1e-6)
    assert tr.sum_cov_hh_m2 > np.trace(hh) * 1.5     # neighbours' errors are correlated


@pytest.mark.parametrize("model", ["paper", "paper+bias"])
def test_total_state_filter_equals_the_feedback_filter(model):
    """Same noise model, no gate, no calibration: the altitude of the linear total-state filter
    equals that of the paper's feedback filter (core/fusion.py) up to the gravity linearisation
    (gravity at the baro altitude instead of the INS's own: micrometres)."""
    from baroins_cli.core.fusion import run_filter
    from baroins_cli.estimate.feedback import filter_model
    from baroins_cli.pipeline.settings import fuse_settings

    fl = make_flight("copter", 200.0, seed=11)
    cfg = config_for("copter", smooth=False, gate_probability=0.0, calibrate="off", model=model)
    r = fuse_inputs(fl.inputs, cfg)
    inp = fl.inputs
    from baroins_cli.core.fusion import FilterOptions
    from baroins_cli.pipeline.settings import noise_params

    ep = r.track.tracks[0]
    # the same start: the initial speed the total-state filter took from the baro
    mdl = filter_model(fuse_settings(cfg))
    from baroins_cli.estimate.epochs import RunInputs, build_epochs
    ri = RunInputs(tau=inp.t_baro_s, z=inp.alt_baro_m, t_imu=inp.t_s, f_down=inp.f_down_mps2,
                   ins_alt=None, ins_vz=None, lat_deg=inp.lat_deg, alt_offset_m=inp.baro_to_amsl_m,
                   imu_gaps=[], baro_gap_s=1.0, r_mult=np.ones(len(inp.t_baro_s)))
    eps = build_epochs(ri, np.arange(len(inp.t_baro_s)), noise_params(cfg))
    mdl = replace(mdl, init_vz_std_mps=math.sqrt(mdl.init_vz_std_mps ** 2 + eps.v0_var))
    a = run_filter(mdl, inp.t_s, inp.t_baro_s, inp.alt_baro_m, f_down_mps2=inp.f_down_mps2,
                   options=FilterOptions(v0_mps=eps.v0_mps, lat_deg=inp.lat_deg,
                                         gravity_alt_offset_m=inp.baro_to_amsl_m))
    assert len(ep.t_s) == len(a.t_s)
    # gravity at the baro altitude (2 m baro noise: ~6e-6 m/s^2) instead of the INS's own:
    # below a millimetre over 200 s; the gains do not depend on the data at all
    np.testing.assert_allclose(r.alt_filtered_m, a.Xf[:, 0], atol=1e-3)
    np.testing.assert_allclose(r.epoch["innovation_m"][1:], a.innovation_m[1:], atol=1e-3)
    np.testing.assert_allclose(r.K[1:], a.K[1:], rtol=1e-6, atol=1e-9)


def test_initial_speed_is_not_read_from_a_noisy_baro_at_rest():
    """The 2-s start slope is taken only when it stands out of the window's own scatter, not
    just out of the guessed model: a parked aircraft's 10 m baro read with a UAV's 0.5 m start
    guess gave a 'significant' 6.3 m/s (the filter then 20 m off for two minutes)."""
    from baroins_cli.estimate.epochs import initial_speed

    guess = NoiseParams(accel_psd_m2_per_s3=2.5e-3, bias_psd_m2_per_s5=1e-8, sigma2_m2=4.0,
                          beta_per_s=0.04, omega_rad_per_s=0.17, white_noise_std_m=0.5)
    t = np.arange(0.0, 2.05, 0.1)
    dt = np.diff(t, prepend=t[0])
    zero = np.zeros_like(t)
    rng = np.random.default_rng(3)
    taken = 0
    for _ in range(200):
        z = 300.0 + 10.0 * rng.standard_normal(len(t))        # at rest, 10 m white noise
        v0, var = initial_speed(t, z, dt, zero, zero, guess)
        taken += v0 != 0.0
    assert taken <= 4                  # a 3-sigma test: ~0.3 % false starts (was most of them)
    # a log that starts climbing at 5 m/s with a quiet baro still starts at its speed
    z = 300.0 + 5.0 * t + 0.3 * rng.standard_normal(len(t))
    v0, var = initial_speed(t, z, dt, zero, zero, guess)
    assert abs(v0 - 5.0) < 3.0 * math.sqrt(var) and math.sqrt(var) < 1.0


# ----------------------------------------------------------------------------- identification
def test_no_config_identifies_the_paper_flight():
    """sample_logs/paper_short.bin with no config: fused RMS below half the baro's (the issue's
    must-show; the defaults gave 264.7 m against a 14.3 m baro) and the baro model recovered."""
    run = fuse("sample_logs/paper_short.bin")
    sc = run.summary["scores"]["rms_m"]
    assert sc["fused"] < 0.5 * sc["baro"], sc
    cal = run.summary["calibration"]["parameters"]
    truth = {"baro_error.sigma2_m2": 100.0, "baro_error.beta_per_s": 0.04,
             "baro_error.omega_rad_per_s": 0.17, "baro_error.white_noise_std_m": 10.0}
    for k, v in truth.items():
        lo, hi = cal[k]["ci95"]
        assert cal[k]["source"] == "identified" and lo <= v <= hi, (k, cal[k])


def test_scale_is_not_taught_by_the_ins_when_the_reference_drift_is_unknown():
    """A 30-min paper flight whose GPS drift the log does not determine: the scale identified
    again with the drift at the top of its interval (3 km of climb taught by the INS alone)
    said 0.9956 [0.9915, 0.9992], at a lower likelihood than the joint optimum's 1.0005, where
    baro against GPS allows 1.0007-1.0009: applied, it put 14 m of error at 3 km (smoothed
    7.9 m RMS against the true-parameter smoother's 0.99 m).  Its interval is now the hull of
    both, the estimate the joint one's, and 1 (inside it) is used."""
    from baroins_cli.sim import presets
    from baroins_cli.sim.simulator import simulate

    res = simulate("paper", 1800.0, seed=1, imu_rate_hz=50.0, att_rate_hz=50.0,
                   acc_bias_mps2=(0.0, 0.0, 0.0))
    run = fuse(res.series)
    true = fuse(res.series, presets.true_config(res.params))
    h = np.interp(run.result.t_s, res.truth.t_imu_s, res.truth.alt_imu_m)
    rms = lambda e: float(np.sqrt(np.nanmean(np.asarray(e) ** 2)))
    sc = run.summary["calibration"]["parameters"]["baro_error.scale"]
    assert sc["value"] == 1.0 and sc["ci95"][0] < 0.996, sc
    assert rms(run.result.alt_fused_m - h) < 1.2 * rms(true.result.alt_fused_m - h)
    assert rms(run.result.alt_filtered_m - h) < 1.15 * rms(true.result.alt_filtered_m - h)


PRESET_CASES = [("copter_avg400", "uav", 1), ("copter_vibe25", "uav", 2), ("plane_air", "uav", 3),
                ("quadplane", "uav", 4), ("plane_catapult", "sitl", 5),
                ("copter_avg400", "sitl", 6),
                ("quadplane", "sitl", 1),
                # a 300-s catapult flight whose baro error the baro's innovations alone (the
                # GPS left out of the joint refinement) put at sigma2 5.9 m^2 and beta 0.026 /s
                # (true 4 and 0.04): filter 1.13x, smoother 1.22x
                ("plane_catapult", "uav", 202)]


@pytest.mark.slow
@pytest.mark.parametrize("name,baro,seed", PRESET_CASES)
def test_unkind_simulated_flights_no_config(name, baro, seed):
    """The simulator's unkind flights (vibration, aliasing, 10 Hz attitude, touchdown impacts,
    air start), no config: never worse than the baro; filter and smoother close to the same
    filter and smoother given the true baro model and the logged samples' effective A."""
    from baroins_cli.sim import presets

    res = presets.flight(name, seed=seed, duration_s=300.0, baro=baro)
    run = fuse(res.series)
    r = run.result
    h = np.interp(r.t_s, res.truth.t_imu_s, res.truth.alt_imu_m)
    cfg = presets.true_config(res.params)
    t = fuse(res.series, cfg).result
    e_b = rms(r.alt_baro_m - h)
    assert rms(r.alt_fused_m - h) < e_b and rms(r.alt_filtered_m - h) < 1.05 * e_b
    assert rms(r.alt_filtered_m - h) <= 1.15 * rms(t.alt_filtered_m - h) + 0.01
    assert rms(r.alt_fused_m - h) <= 1.20 * rms(t.alt_fused_m - h) + 0.01
    assert np.isfinite(r.alt_fused_m).all()
    assert 0.85 < run.summary["consistency"]["mean_nis"] < 1.15


def test_injected_accelerometer_spike_does_not_move_the_altitude():
    """A -250 m/s^2 spike for 30 ms (a hard landing logged by a clipping IMU) in the middle of a
    flight: the fused altitude stays with the baro (spike noise / re-anchoring), not 20x off."""
    fl = make_flight("copter", 200.0, seed=12)
    cfg = {"filter": {"model": "paper+bias"}}
    clean = fuse(fl.inputs, cfg).result
    inp = fl.inputs
    f = inp.f_down_mps2.copy()
    hit = (inp.t_s > 100.0) & (inp.t_s < 100.03)
    f[hit] -= 250.0
    bad = fuse(type(inp)(**{**inp.__dict__, "f_down_mps2": f}), cfg).result
    e_clean = rms(clean.alt_fused_m - clean.alt_truth_m)
    e_bad = rms(bad.alt_fused_m - bad.alt_truth_m)
    e_baro = rms(bad.alt_baro_m - bad.alt_truth_m)
    assert e_bad < 1.5 * e_clean + 0.05 and e_bad < e_baro, (e_bad, e_clean, e_baro)
    near = (bad.t_s > 99) & (bad.t_s < 105)
    assert np.max(np.abs(bad.alt_fused_m - bad.alt_truth_m)[near]) < 3 * e_baro


def test_calibrated_toml_reads_back_unchanged(tmp_path):
    from baroins_cli.config import load_config
    from baroins_cli.pipeline.fuse import run_fuse

    out1, out2 = tmp_path / "a", tmp_path / "b"
    s1 = run_fuse("sample_logs/copter_short.bin", load_config(None), out1, plots=False)
    assert s1["calibration"]["identified"]
    cfg = load_config(out1 / "calibrated.toml")
    s2 = run_fuse("sample_logs/copter_short.bin", cfg, out2, plots=False)
    assert s2["calibration"]["identified"] == []
    assert all(e["source"] == "config" for e in s2["calibration"]["parameters"].values())
    assert s2["parameters"]["baro_error"] == s1["parameters"]["baro_error"]
    assert s2["parameters"]["accelerometer"] == s1["parameters"]["accelerometer"]
    assert (out1 / "fused.csv").read_bytes() == (out2 / "fused.csv").read_bytes()


def test_calibrate_off_uses_the_defaults():
    from baroins_cli.config import defaults

    run = fuse("sample_logs/copter_short.bin", {"filter": {"calibrate": "off"}})
    assert run.summary["calibration"]["identified"] == []
    assert run.summary["parameters"]["baro_error"] == defaults()["baro_error"]


def test_inconsistent_model_gives_one_warning_line(tmp_path):
    from click.testing import CliRunner
    from baroins_cli.cli import cli

    cfg = tmp_path / "wrong.toml"
    cfg.write_text("[baro_error]\nwhite_noise_std_m = 0.02\nsigma2_m2 = 0.01\n"
                   "[accelerometer]\npsd_m2_per_s3 = 1e-6\n[filter]\ncalibrate = \"off\"\n")
    r = CliRunner().invoke(cli, ["fuse", "sample_logs/copter_short.bin", "-c", str(cfg), "-o",
                                  str(tmp_path / "o"), "--no-plots"])
    assert r.exit_code == 0, r.output
    warn = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert warn and all(len(w) < 400 for w in warn)
    import json
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["warnings"] and "NIS" in " ".join(s["warnings"])


def test_gap_splits_the_log_and_the_fused_altitude_is_never_nan(real_logs):
    path = real_logs / "bin/ap_copter367_chibios_dualbaro_log0041.bin"
    run = fuse(path)
    r = run.result
    # its GPS climbs 10 m where the baro climbs 26: no air temperature explains it, so the GPS
    # is left out of the identification (it made the model trust itself, fused 1.07x the baro)
    assert "left out of the identification" in run.summary["calibration"]["message"]
    assert run.summary["calibration"]["parameters"]["baro_error.scale"]["value"] == 1.0
    names = r.status_names()
    assert "gap" in set(names)
    assert r.track.n_runs >= 2
    has_baro = np.isfinite(r.alt_baro_m)
    assert np.isfinite(r.alt_fused_m[has_baro]).all()
    assert np.isfinite(r.alt_fused_std_m[has_baro]).all()
    # nothing is drawn across the 21 s logging pause: no row inside it
    dt = np.diff(r.t_s)
    assert dt.max() > 20.0


# ----------------------------------------------------------------------------- the dev set
TRUTH_LOGS = ["bin/sitl_copter47dev_simtruth_climb9m_00000009.BIN",
              "bin/sitl_plane47dev_simtruth_climb70m_00000012.BIN",
              "bin/damaged_sitl_copter463_junkblocks_00000001.BIN",
              "truth/sitl_copter408_longclimb259m_219s.bin",
              "truth/sitl_copter410dev_mission_196s_climb48m_land.bin",
              "truth/sitl_copter410dev_mission_200s_climb44m_land.bin",
              "truth/sitl_plane460dev_fixedwing_imu200hz_climb32m.bin",
              "truth/sitl_quadplane460dev_transition_dive_climb46m.bin",
              "truth/sitl_quadplane460dev_vtol_imu333hz_climb65m.bin",
              "ulg/px4_sitl_groundtruth_sample_logging_tagged.ulg"]


@pytest.mark.slow
def test_dev_set_with_truth_no_config(real_logs):
    """Every dev-set log with simulator truth, no config: fused error std (mean removed) below
    the baro's on every one, below the onboard EKF's on at least 7 of 9 (the issue)."""
    below_onboard, n = 0, 0
    for rel in TRUTH_LOGS:
        sc = fuse(real_logs / rel).summary["scores"]
        assert sc["against"] == "truth", rel
        r = sc["rms_m"]
        assert r["fused"] < r["baro"], (rel, r)
        if r.get("onboard") is not None:
            n += 1
            below_onboard += r["fused"] < r["onboard"]
    assert n >= 9 and below_onboard >= 7, (below_onboard, n)


REF_LOGS = ["bin/ap_copter33dev_2014_pxf_gpsflight_218.BIN",
            "bin/ap_copter344rc1_pixhawk_nkf1_log0036.bin",
            "bin/ap_copter367_chibios_dualbaro_log0041.bin",   # its GPS: 10 m of climb for 26
            "tlog/sitl_quadplane310dev_vtol.tlog",
            "ulg/px4_cubeorange_vtol_sample_log_small.ulg",
            "csv/px4_ecl_replay_iris_gps.csv"]


@pytest.mark.slow
@pytest.mark.parametrize("rel", REF_LOGS)
def test_dev_set_against_reference_no_worse_than_the_baro(real_logs, rel):
    run = fuse(real_logs / rel)
    sc = run.summary["scores"]
    assert sc["against"] == "reference"
    # the smoother never reports more variance than the filter (the tlog's two baro states,
    # omega at its bound, once made its rounding blow the std up to 1e47)
    r_ = run.result
    ok = np.isfinite(r_.alt_filtered_std_m)
    assert np.isfinite(r_.alt_fused_std_m).all()
    assert (r_.alt_fused_std_m[ok] <= r_.alt_filtered_std_m[ok] * (1 + 1e-5) + 1e-9).all()
    r = sc["rms_m"]
    assert r["fused"] <= 1.05 * r["baro"], r


def test_slow_residual_std_of_baro_against_reference():
    """Baro = 1.05 x reference + a slow 0.4 m sine (period 200 s) + fast white noise: the std of
    the 10 s averages of baro - 1.05 x reference is the sine's, 0.4 / sqrt(2), within the
    window's attenuation sinc(10/200) and the noise left after averaging."""
    from baroins_cli.estimate.steps import slow_residual_std

    rng = np.random.default_rng(7)
    t = np.arange(0.0, 2000.0, 0.1)
    ref = 30.0 * np.sin(t / 150.0)
    z = 1.05 * ref + 0.4 * np.sin(2 * np.pi * t / 200.0) + rng.normal(0, 0.5, len(t))
    tr = t[::2]
    got = slow_residual_std(t, z, tr, ref[::2], 1.05)
    want = 0.4 / math.sqrt(2) * np.sinc(10.0 / 200.0)
    assert got == pytest.approx(want, rel=0.03)
    assert slow_residual_std(t, z, tr[:5], ref[:10:2], 1.05) == math.inf    # too short
