"""fuse against simulated truth (tests/fuse_truth.py: an independent generator), copter and
paper profiles, several seeds.  Errors are raw (truth and baro share the datum here)."""
from dataclasses import replace

import numpy as np
import pytest

from baroins_cli.align import Gap
from baroins_cli.core.status import Status
from baroins_cli.report.fuse_summary import consistency
from baroins_cli.pipeline.fuse import fuse_aligned as fuse_inputs
from fuse_truth import config_for, make_flight

DUR = {"copter": 600.0, "paper": 1200.0}
SEEDS = (0, 1, 2)
# consistency pools more flights for the paper profile: its errors decorrelate slowly
CONSISTENCY_SEEDS = {"copter": (0, 1, 2, 3), "paper": tuple(range(8))}


def _with_bias(cfg, init_std_mps2, psd_m2_per_s5):
    """cfg with other accelerometer-bias values, still not counted as given: the
    self-calibration identifies the bias PSD from there, as it does for a default."""
    acc = replace(cfg.accelerometer, bias_init_std_mps2=init_std_mps2,
                  bias_psd_m2_per_s5=psd_m2_per_s5)
    return replace(cfg, accelerometer=acc)


def rms(e):
    e = np.asarray(e)
    return float(np.sqrt(np.mean(e[np.isfinite(e)] ** 2)))


@pytest.fixture(scope="module")
def runs():
    """(profile, seed) -> {model: FusionResult} on unbiased flights; the config matches the
    simulation exactly (consistency is testable)."""
    out = {}
    for prof in ("copter", "paper"):
        for seed in CONSISTENCY_SEEDS[prof]:
            # different seeds per profile: equal lengths would give identical noise draws
            fl = make_flight(prof, DUR[prof], seed=seed + (100 if prof == "paper" else 0))
            cfg = config_for(prof)
            if prof == "paper":
                cfg = _with_bias(cfg, 1e-3, 1e-12)
            out[prof, seed] = {m: fuse_inputs(fl.inputs, cfg, model=m)
                               for m in ("paper", "paper+bias", "loop3")}
    return out


@pytest.mark.parametrize("prof,limit", [("copter", 0.5), ("paper", 0.1)])
@pytest.mark.parametrize("seed", SEEDS)
def test_fused_far_below_baro_and_smoothed_below_filtered(runs, prof, limit, seed):
    r = runs[prof, seed]["paper"]
    e_baro = rms(r.alt_baro_m - r.alt_truth_m)
    e_fused = rms(r.alt_fused_m - r.alt_truth_m)
    e_filt = rms(r.alt_filtered_m - r.alt_truth_m)
    assert r.smoothed
    assert e_fused < limit * e_baro, (e_fused, e_baro)
    assert e_fused < 0.8 * e_filt, (e_fused, e_filt)
    assert e_filt < e_baro
    # the free INS drifts away (the unstable channel) while the fused one does not
    assert abs(r.alt_ins_free_m[-1] - r.alt_truth_m[-1]) > 10 * e_fused


@pytest.mark.parametrize("prof", ["copter", "paper"])
@pytest.mark.parametrize("seed", SEEDS)
def test_paper_beats_loop3(runs, prof, seed):
    r = runs[prof, seed]
    loop3 = rms(r["loop3"].alt_fused_m - r["loop3"].alt_truth_m)
    assert not r["loop3"].smoothed
    # causal against causal, and the smoothed best estimate
    assert rms(r["paper"].alt_filtered_m - r["paper"].alt_truth_m) < loop3
    assert rms(r["paper"].alt_fused_m - r["paper"].alt_truth_m) < 0.6 * loop3


@pytest.mark.parametrize("prof", ["copter", "paper"])
@pytest.mark.parametrize("model", ["paper", "paper+bias"])
def test_consistency_when_the_model_matches(runs, prof, model):
    """Error RMS / predicted-std RMS within 0.8-1.25 and the mean NIS inside its 95 % band,
    pooled over the seeds (one flight holds only ~flight/correlation-time independent
    errors; under a correct model the NIS band test passes with probability 0.95)."""
    from scipy.stats import chi2

    e2f = s2f = e2s = s2s = 0.0
    nis = []
    for seed in CONSISTENCY_SEEDS[prof]:
        r = runs[prof, seed][model]
        e2f += np.mean((r.alt_filtered_m - r.alt_truth_m) ** 2)
        s2f += np.mean(r.alt_filtered_std_m ** 2)
        e2s += np.mean((r.alt_fused_m - r.alt_truth_m) ** 2)
        s2s += np.mean(r.alt_fused_std_m ** 2)
        c = consistency(r)
        assert 0.9 < c["mean_nis"] < 1.1, (seed, c)
        assert 0.93 < c["share_nis_inside_95"] < 0.97
        st = r.epoch["status"]
        nis.append(r.epoch["nis"][(st == Status.OK) & np.isfinite(r.epoch["K"][:, 0])])
    nis = np.concatenate(nis)
    N = len(nis)
    assert chi2.ppf(0.025, N) / N <= nis.mean() <= chi2.ppf(0.975, N) / N, nis.mean()
    assert 0.8 < np.sqrt(e2f / s2f) < 1.25, np.sqrt(e2f / s2f)
    assert 0.8 < np.sqrt(e2s / s2s) < 1.25, np.sqrt(e2s / s2s)


@pytest.mark.parametrize("prof,bias,init", [("copter", 0.1, 0.2), ("paper", 5e-4, 1e-3)])
def test_bias_model_wins_when_the_accelerometer_is_biased(prof, bias, init):
    for seed in (0, 1):
        fl = make_flight(prof, DUR[prof], seed=seed, acc_bias_mps2=bias)
        cfg = config_for(prof)
        cfg = _with_bias(cfg, init, 1e-12 if prof == "paper" else 1e-8)
        p = fuse_inputs(fl.inputs, cfg, model="paper")
        b = fuse_inputs(fl.inputs, cfg, model="paper+bias")
        ef = rms(p.alt_filtered_m - p.alt_truth_m), rms(b.alt_filtered_m - b.alt_truth_m)
        es = rms(p.alt_fused_m - p.alt_truth_m), rms(b.alt_fused_m - b.alt_truth_m)
        assert ef[1] < 0.5 * ef[0], ef
        assert es[1] < es[0], es
        # the bias is estimated: f carries -bias, so the INS acceleration -f - g is off by +bias
        assert b.epoch["bias_mps2"][-1] == pytest.approx(bias, abs=0.2 * bias)
        # the unmodelled bias shows in the paper model's NIS
        assert consistency(p)["mean_nis"] > consistency(b)["mean_nis"]


def test_baro_delay_is_compensated():
    fl = make_flight("copter", 600.0, seed=4, amps=(15.0, 3.0), periods=(60.0, 7.0),
                     sigma2=0.04, white=0.1)
    inp = fl.inputs
    d = 0.3
    # the baro stamped t measures the altitude at t - d
    inp.t_baro_s = inp.t_baro_s + d
    cfg0 = config_for(params=fl.params)
    cfg1 = config_for(params=fl.params, baro_delay_s=d)
    r0, r1 = fuse_inputs(inp, cfg0), fuse_inputs(inp, cfg1)
    np.testing.assert_allclose(r1.t_s, inp.t_baro_s[: len(r1.t_s)] - d)
    truth0 = np.interp(r0.t_s, fl.t_s, fl.alt_true_m)
    truth1 = np.interp(r1.t_s, fl.t_s, fl.alt_true_m)
    assert rms(r1.alt_fused_m - truth1) < 0.5 * rms(r0.alt_fused_m - truth0)
    assert rms(r1.alt_filtered_m - truth1) < 0.7 * rms(r0.alt_filtered_m - truth0)


@pytest.mark.parametrize("mode", ["deweight", "skip"])
def test_ground_effect_near_takeoff_and_landing(mode):
    """Propwash near the ground pulls the baro down by 3 m below 2 m height: de-weighting or
    skipping inside the band lowers the error there.  Hops of 60 s: a few s near the ground."""
    fl = make_flight("copter", 300.0, seed=5, h0=10.0, amps=(10.0, 0.0), periods=(60.0, 10.0),
                     sigma2=0.25, white=0.2)
    inp = fl.inputs
    hb_true = np.interp(inp.t_baro_s, fl.t_s, fl.alt_true_m)
    near = hb_true - 10.0 < 2.0
    inp.alt_baro_m = inp.alt_baro_m - 3.0 * near
    cfg_off = config_for(params=fl.params)
    cfg_on = config_for(params=fl.params, ground_effect_band_m=2.5, ground_effect_mode=mode,
                        ground_effect_scale=1e4)
    off, on = fuse_inputs(inp, cfg_off), fuse_inputs(inp, cfg_on)
    st = on.epoch["status"]
    assert (st == (Status.SKIPPED if mode == "skip" else Status.DEWEIGHTED)).sum() > 100
    sel = near & (np.arange(len(near)) > 20)
    e_off = rms((off.alt_filtered_m - off.alt_truth_m)[sel])
    e_on = rms((on.alt_filtered_m - on.alt_truth_m)[sel])
    assert e_on < 0.7 * e_off, (e_on, e_off)


def test_gaps_predict_without_invented_updates():
    fl = make_flight("copter", 300.0, seed=6)
    inp = fl.inputs
    # a 10 s baro gap and a 3 s IMU gap
    tb = inp.t_baro_s
    keep_b = (tb < 100) | (tb > 110)
    inp.t_baro_s, inp.alt_baro_m = tb[keep_b], inp.alt_baro_m[keep_b]
    t = inp.t_s
    keep_i = (t < 200) | (t > 203)
    inp.t_s, inp.f_down_mps2 = t[keep_i], inp.f_down_mps2[keep_i]
    inp.gaps = [Gap("baro", float(tb[~keep_b][0] - 0.05), float(tb[~keep_b][-1] + 0.05)),
                Gap("imu", float(t[~keep_i][0] - 0.01), float(t[~keep_i][-1] + 0.01))]
    cfg = config_for("copter", smooth=False)
    r = fuse_inputs(inp, cfg)
    # no rows (no invented updates) inside the baro gap; each gap splits the log: the filter
    # restarts from the baro after it (status gap, the initial std again)
    assert not ((r.t_s > 100.01) & (r.t_s < 109.99)).any()
    i = np.searchsorted(r.t_s, 110.0)
    st = r.status_names()
    assert st[i] == "gap" and r.status[i] == Status.GAP
    assert r.alt_filtered_std_m[i] > 1.2 * r.alt_filtered_std_m[i - 10]
    assert r.track.n_runs == 3
    # baro samples inside the IMU gap: the baro itself, never NaN
    in_gap = (r.t_s > 200.0) & (r.t_s < 203.0)
    assert in_gap.any() and (st[in_gap] == "gap").all()
    np.testing.assert_allclose(r.alt_fused_m[in_gap], r.alt_baro_m[in_gap], atol=1e-9)
    assert np.isfinite(r.alt_fused_m).all() and np.isfinite(r.alt_fused_std_m).all()
    assert rms((r.alt_filtered_m - r.alt_truth_m)[r.t_s > 220]) < 2.5
    assert consistency(r)["mean_nis"] < 1.5
    # resampled output: NaN inside the baro gap
    cfg2 = config_for("copter", smooth=False, output_rate_hz=5.0)
    r2 = fuse_inputs(inp, cfg2)
    inside = (r2.t_s > 101) & (r2.t_s < 109)
    assert inside.any() and np.isnan(r2.alt_fused_m[inside]).all()
    assert np.isfinite(r2.alt_fused_m[~inside & (r2.t_s < 99)]).all()


def _window(inp, t0):
    from baroins_cli.align import AlignedInputs, TruthSeries

    a = inp.t_s >= t0
    b = inp.t_baro_s >= t0
    c = inp.truth.t_s >= t0
    return AlignedInputs(t_s=inp.t_s[a], f_down_mps2=inp.f_down_mps2[a], t_baro_s=inp.t_baro_s[b],
                         alt_baro_m=inp.alt_baro_m[b], lat_deg=inp.lat_deg,
                         truth=TruthSeries(inp.truth.t_s[c], inp.truth.alt_m[c]))


def test_start_in_motion_does_not_lock_the_gate_out():
    """A window starting in a 4 m/s climb: the INS starts from the baro slope, and even from
    a wrong start (v0 forced to -10 m/s) the engine's re-anchoring recovers instead of
    rejecting forever."""
    from dataclasses import replace

    from baroins_cli.estimate import engine as E
    from baroins_cli.estimate.epochs import RunInputs, build_epochs
    from baroins_cli.estimate.feedback import filter_model, initial_vz_from_baro
    from baroins_cli.estimate.layout import StateLayout
    from baroins_cli.pipeline.settings import fuse_settings

    fl = make_flight("copter", 400.0, seed=8, amps=(75.0, 0.0), periods=(120.0, 10.0))
    inp = _window(fl.inputs, 30.0)
    cfg = config_for("copter", init_vz_std_mps=0.5)
    v_true = np.interp(inp.t_baro_s[0], fl.t_s, fl.vz_true_mps)
    assert v_true > 3.5
    v0, v0_var = initial_vz_from_baro(inp.t_baro_s, inp.alt_baro_m,
                                      filter_model(fuse_settings(cfg)), inp.t_s,
                                      inp.f_down_mps2, inp.lat_deg)
    assert abs(v0 - v_true) < 3 * np.sqrt(v0_var) and v0_var < 1.0
    r = fuse_inputs(inp, cfg)
    late = r.t_s > 60
    assert rms((r.alt_fused_m - r.alt_truth_m)[late]) < 1.2
    assert (r.epoch["status"] == 2).mean() < 0.01
    # forced wrong start (v0 = -10 m/s, 14 m/s off, 0.05 m/s prior), fuse's gate and
    # re-anchoring (estimate/engine.py): the INS is re-anchored to the baro and recovers
    st = fuse_settings(config_for("copter", init_vz_std_mps=0.05))
    m = len(inp.t_baro_s)
    ri = RunInputs(tau=inp.t_baro_s, z=inp.alt_baro_m, t_imu=inp.t_s, f_down=inp.f_down_mps2,
                   ins_alt=None, ins_vz=None, lat_deg=inp.lat_deg, alt_offset_m=0.0,
                   imu_gaps=[], baro_gap_s=1.0, r_mult=np.ones(m))
    ep = replace(build_epochs(ri, np.arange(m), st.params), v0_mps=-10.0, v0_var=0.0)
    layout = StateLayout.of("paper+bias")
    policy = E.Policy(gate_nis=15.1, max_reject=st.max_reject)
    tr = E.run(ep, st.params, st.prior, layout, policy, smooth=False)
    h_true = np.interp(tr.t_s, fl.t_s, fl.alt_true_m)
    assert 1 <= (tr.status == Status.REANCHORED).sum() <= 3
    assert (tr.status == Status.REJECTED).sum() < 300
    assert rms((tr.Xf[:, 0] - h_true)[tr.t_s > 100]) < 2.5
    tr_no = E.run(ep, st.params, st.prior, layout, replace(policy, max_reject=10 ** 9),
                  smooth=False)
    assert (tr_no.status == Status.REJECTED).mean() > 0.5   # never re-anchored: locked out
