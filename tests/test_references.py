"""Truth-grade references (motion capture, vision, rangefinder), the one
reference-quality gate shared by fit, the scores and the datum, the best reference by quality,
one AMSL datum, the onboard estimate's independence.

Known answers: injected faults at known samples (a spike, an excursion, a step, a constant
or zero altitude with a fix), the simulator's truth and its home altitude (488 m AMSL), a
second reader (pyulog) for the motion-capture topic, parameter tables from the firmware
documentation (EK3_SRC1_POSZ 6 = ExternalNav, EKF2_HGT_MODE 3 = vision).
"""
from __future__ import annotations

import dataclasses
import io
import json

import numpy as np
import pytest
from click.testing import CliRunner

from baroins_cli.align import align
from baroins_cli.cli import cli
from baroins_cli.io import read_log
from baroins_cli.references import (Candidate, assess, choose, datum_offset,
                                    onboard_independence)
from baroins_cli.series import FlightSeries, Stream

MOCAP_LOG = "realtruth/px4_mocap_square2.ulg"
SITL_TRUTH = "truth/sitl_copter410dev_mission_196s_climb48m_land.bin"


# --------------------------------------------------------------------------- the gate
def _flight(seed=0, n_ref=1500):
    """A 300-s climb-and-wave flight: baro 10 Hz (white 0.2 m), reference 5 Hz (0.3 m)."""
    rng = np.random.default_rng(seed)
    t_b = np.arange(0, 300, 0.1)
    h = lambda t: 20 * np.clip(t / 60, 0, 1) + 3 * np.sin(2 * np.pi * t / 45)   # noqa: E731
    baro = h(t_b) + 0.2 * rng.standard_normal(len(t_b)) + 5.0
    t_r = np.arange(n_ref) * 0.2
    ref = h(t_r) + 0.3 * rng.standard_normal(len(t_r)) + 500.0
    return t_b, baro, t_r, ref


def test_gate_drops_a_spike_an_excursion_and_the_short_side_of_a_step():
    t_b, baro, t_r, ref = _flight()
    bad = np.zeros(len(t_r), bool)
    ref[100] += 20.0                       # one sample: a 20-m GPS jump
    bad[100] = True
    ref[300:310] += 20.0                   # 2 s away and back
    bad[300:310] = True
    ref[1400:] -= 15.0                     # a step that stays (the short side: 100 samples)
    bad[1400:] = True
    q = assess(t_r, ref, t_baro_s=t_b, alt_baro_m=baro)
    assert q.verdict is None
    np.testing.assert_array_equal(~q.kept, bad)
    assert q.dropped == {"jump": int(bad.sum())}


def test_gate_keeps_a_clean_reference_whole_and_drops_by_reported_accuracy():
    t_b, baro, t_r, ref = _flight(seed=1)
    q = assess(t_r, ref, t_baro_s=t_b, alt_baro_m=baro)
    assert q.verdict is None and q.kept.all() and q.dropped == {}
    std = np.full(len(t_r), 0.8)
    std[[10, 20, 30]] = 5.0                 # > 3 x the median: a degraded receiver
    std[40] = 0.0                           # none reported: kept
    q = assess(t_r, ref, std, t_baro_s=t_b, alt_baro_m=baro)
    assert q.dropped == {"accuracy": 3} and not q.kept[[10, 20, 30]].any() and q.kept[40]
    assert q.std_median_m == pytest.approx(0.8)


def test_gate_fails_a_zero_constant_or_stuck_altitude_while_the_baro_moves():
    t_b, baro, t_r, _ = _flight(seed=2, n_ref=489)
    zero = assess(t_r, np.zeros(489), t_baro_s=t_b, alt_baro_m=baro)
    assert zero.verdict.startswith("its altitude is exactly 0 on all 489 samples")
    assert zero.n_kept == 0
    const = assess(t_r, np.full(489, 512.25), t_baro_s=t_b, alt_baro_m=baro)
    assert "constant (512.250 m) on all 489 samples" in const.verdict
    stuck = np.repeat(np.arange(49.0), 10)[:489]        # repeats itself 9 times in 10
    assert "stuck" in assess(t_r, 500 + stuck * 0.01, t_baro_s=t_b, alt_baro_m=baro).verdict
    # a simulator's truth at rest is exactly constant: never judged stuck
    assert assess(t_r, np.zeros(489), t_baro_s=t_b, alt_baro_m=baro, kind="truth").verdict is None
    # a vehicle at rest: the baro's noise and drift (3 m) is no height change
    rng = np.random.default_rng(3)
    rest = np.cumsum(0.02 * rng.standard_normal(len(t_b))) + 0.3 * rng.standard_normal(len(t_b))
    assert np.ptp(rest) < 5.0
    assert assess(t_r, np.zeros(489), t_baro_s=t_b, alt_baro_m=rest).verdict is None


def test_gate_without_a_baro_and_for_short_or_ruined_references():
    _, _, t_r, ref = _flight(seed=4)
    ref[50] += 30.0
    q = assess(t_r, ref)                     # no baro: the line through the neighbours
    assert list(np.flatnonzero(~q.kept)) == [50] and q.verdict is None
    short = assess(t_r[:8], ref[:8])         # short: no verdict (fit says "too short")
    assert short.verdict is None and short.kept.all()
    ruined = ref.copy()
    ruined[::2] = np.nan                     # half the samples not finite
    ruined[1::4] = np.nan
    q = assess(t_r, ruined)
    assert q.dropped["invalid"] == int(np.isnan(ruined).sum()) and q.verdict is None
    many = np.full(len(t_r), np.nan)
    many[:7] = 1.0
    assert assess(t_r, many).verdict.startswith("only 7 valid samples")


def test_choice_by_quality_and_by_ref_source():
    t = np.arange(100.0)

    def cand(kind, verdict=None, n=100):
        c = Candidate(kind, kind.upper(), t[:n], np.zeros(n))
        c.quality = assess(t[:n], np.linspace(0, 5, n))
        c.quality.verdict = verdict
        return c

    gps, mocap, truth, rng = cand("gps"), cand("mocap"), cand("truth"), cand("rangefinder")
    assert choose([gps, truth, mocap, rng]).used is mocap
    assert choose([truth, gps]).used is gps                     # truth only without another
    assert choose([truth]).used is truth
    assert choose([rng]).used is None                           # never in auto ...
    assert choose([rng, gps], "rangefinder").used is rng        # ... only when chosen
    bad = cand("rtk", "its altitude is exactly 0")
    assert choose([bad, gps]).used is gps                       # a failed one is passed over
    assert choose([bad]).used is bad and choose([bad]).how.startswith("the only")
    c = choose([gps], "mocap")
    assert c.used is None and 'ref_source = "mocap"' in c.how


# --------------------------------------------------------------------------- independence
@pytest.mark.parametrize("params,kind,independent,word", [
    ({"EKF2_HGT_MODE": 3}, "vision", False, "EKF2_HGT_MODE = 3 (vision)"),
    ({"EKF2_HGT_MODE": 3}, "gps", True, ""),
    ({"EKF2_HGT_MODE": 0}, "mocap", True, ""),
    ({"EKF2_HGT_REF": 1}, "rtk", False, "EKF2_HGT_REF = 1 (GNSS)"),
    ({"EKF2_HGT_REF": 0, "EKF2_GPS_CTRL": 7}, "gps", False, "EKF2_GPS_CTRL = 7"),
    ({"EKF2_HGT_REF": 0, "EKF2_GPS_CTRL": 5}, "gps", True, ""),
    ({"EKF2_HGT_REF": 0, "EKF2_EV_CTRL": 15}, "mocap", False, "EKF2_EV_CTRL = 15"),
    ({"AHRS_EKF_TYPE": 3, "EK3_SRC1_POSZ": 6}, "mocap", False, "EK3_SRC1_POSZ = 6 (ExternalNav)"),
    ({"AHRS_EKF_TYPE": 3, "EK3_SRC1_POSZ": 1}, "gps", True, ""),
    ({"AHRS_EKF_TYPE": 3, "EK3_SRC1_POSZ": 1, "EK3_SRC2_POSZ": 3}, "gps", False,
     "EK3_SRC2_POSZ = 3 (GPS, selectable in flight)"),
    ({"AHRS_EKF_TYPE": 2, "EK2_ALT_SOURCE": 2}, "gps", False, "EK2_ALT_SOURCE = 2"),
    ({"AHRS_EKF_TYPE": 2, "EK2_ALT_SOURCE": 0, "EK3_SRC1_POSZ": 3}, "gps", True, ""),
    ({"EKF2_HGT_MODE": 3}, "truth", True, ""),
])
def test_onboard_independence_from_the_firmware_parameters(params, kind, independent, word):
    ind, note = onboard_independence(params, kind)
    assert ind is independent
    assert word in note and (note == "") is independent


# --------------------------------------------------------------------------- datum
def test_datum_offset_and_its_std_on_known_errors():
    rng = np.random.default_rng(5)
    n = 20000
    alt = np.cumsum(rng.standard_normal(n)) * 0.01
    # white target noise: the std of the mean is sd / sqrt(n)
    target = alt + 123.0 + 0.5 * rng.standard_normal(n)
    off, sd, rows = datum_offset(np.arange(n), alt, target)
    assert rows == n and off == pytest.approx(123.0, abs=4 * 0.5 / np.sqrt(n))
    assert sd == pytest.approx(0.5 / np.sqrt(n), rel=0.35)
    # a slow target error (AR(1), 500-sample time constant): the std says so
    e = np.zeros(n)
    for i in range(1, n):
        e[i] = 0.998 * e[i - 1] + 0.05 * rng.standard_normal()
    off, sd2, _ = datum_offset(np.arange(n), alt, alt + 123.0 + e)
    true_sd = 0.05 / np.sqrt(1 - 0.998 ** 2) * np.sqrt((1 + 0.998) / (1 - 0.998) / n)
    assert sd2 == pytest.approx(true_sd, rel=0.6) and sd2 > 10 * sd
    assert np.isnan(datum_offset([0, 1], [0, 1], [np.nan, 1])[0])


@pytest.fixture(scope="module")
def sim_bin(tmp_path_factory):
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    d = tmp_path_factory.mktemp("refs")
    r = simulate("copter", duration_s=120, seed=26)
    write_sim(r, d / "f.bin")
    return r, d / "f.bin"


def _without_truth(path):
    fs = read_log(path)
    fs.streams = [s for s in fs.streams if s.kind != "truth"]
    return fs


def test_one_datum_on_a_simulated_flight_of_known_altitude(sim_bin):
    """Against the simulator's truth (AMSL): the AMSL column has no mean error and the scores'
    offset is the datum's, same sign; without the truth, against the GPS (a sim GPS with
    0.3-0.5 m of error): the AMSL column within the datum's own std of the truth."""
    from baroins_cli.pipeline.fuse import fuse

    r, path = sim_bin
    run = fuse(path)
    d, sc = run.summary["datum"], run.summary["scores"]
    assert d["source"] == "SIM" and d["against"] == "truth" and sc["against"] == "truth"
    assert sc["datum_offset_m"] == d["baro_to_amsl_m"]
    df = run.to_dataframe()
    m = df.alt_truth_m.notna()
    assert abs(np.mean(df.alt_fused_amsl_m[m] - df.alt_truth_m[m])) < 1e-9
    # the baro reads 0 at home, 488 m AMSL (the simulator's home)
    assert d["baro_to_amsl_m"] == pytest.approx(488.0, abs=3.0)
    run = fuse(_without_truth(path))
    d, sc = run.summary["datum"], run.summary["scores"]
    assert d["source"] == "GPS[0]" and d["against"] == "reference" and sc["against"] == "reference"
    assert sc["datum_offset_m"] == d["baro_to_amsl_m"]
    df = run.to_dataframe()
    t_true = r.truth.t_baro_s
    h_true = np.interp(df.time_s, t_true, r.truth.alt_baro_true_m)
    bias = float(np.mean(df.alt_fused_amsl_m - h_true))
    assert abs(bias) < max(3 * d["std_m"], 0.05)
    assert 0 < d["std_m"] < 1.0


def test_sitl_log_amsl_column_has_no_mean_error_against_the_truth(real_logs):
    """mean (AMSL - truth) was -0.49 m on a SITL log whose fused error std is
    3 mm (the offset was the median of GPS - raw baro): now 0, and the one offset in the
    datum and the scores agrees in sign and size."""
    from baroins_cli.pipeline.fuse import fuse

    run = fuse(real_logs / SITL_TRUTH)
    d, sc = run.summary["datum"], run.summary["scores"]
    assert d["source"] == "SIM" and sc["datum_offset_m"] == d["baro_to_amsl_m"]
    df = run.to_dataframe()
    m = df.alt_truth_m.notna()
    e = df.alt_fused_amsl_m[m] - df.alt_truth_m[m]
    assert abs(np.mean(e)) < 1e-9 and np.std(e) < 0.02
    assert d["std_m"] < 0.02


# --------------------------------------------------------------------------- bad references
def _zero_gps_tlog(r, tmp_path):
    """The ArduSub case from simulate output: a GPS with a 3D fix and altitude exactly 0."""
    from baroins_cli.sim.writers import write_sim

    series = FlightSeries(format=r.series.format, meta=dict(r.series.meta))
    for s in r.series.streams:
        if s.kind == "ref":
            d = dict(s.data)
            d["alt_m"] = np.zeros(len(s))
            s = Stream("ref", s.instance, s.origin, d, list(s.notes))
        series.add(s)
    series.primary = dict(r.series.primary)
    bad = dataclasses.replace(r, series=series)
    path = tmp_path / "zero_gps.tlog"
    write_sim(bad, path, truth=False)
    return path


@pytest.fixture(scope="module")
def zero_gps(tmp_path_factory):
    from baroins_cli.sim.simulator import simulate

    r = simulate("copter", duration_s=90, seed=23)
    return _zero_gps_tlog(r, tmp_path_factory.mktemp("zero"))


def test_a_gps_with_a_fix_and_zero_altitude_is_not_scored_nor_used(zero_gps):
    from baroins_cli.pipeline.fuse import fuse

    fs = _without_truth(zero_gps)
    ai = align(fs)
    assert ai.ref_kind in ("gps", "rtk") and ai.ref_verdict.startswith("its altitude is exactly 0")
    assert ai.reference() is None and not ai.ref_kept.any()
    run = fuse(fs)
    s = run.summary
    assert s["scores"] is None                               # scored nowhere
    assert s["reference"]["verdict"] == ai.ref_verdict and s["reference"]["scored"] is False
    assert any("is not scored and not used" in w for w in s["warnings"])
    assert s["datum"]["against"] == "pressure"               # not the failed GPS
    assert "alt_ref_m" not in run.to_dataframe()
    assert not run.result.calibration.n_ref                  # the self-calibration left it out


def test_fit_refuses_a_failed_reference_in_one_line(zero_gps, tmp_path):
    res = CliRunner().invoke(cli, ["fit", str(zero_gps), "-c", str(_no_truth_cfg(tmp_path))])
    assert res.exit_code == 3, res.output
    assert res.output.startswith("Error: ") and "cannot be used: its altitude is exactly 0" in \
        res.output and "Traceback" not in res.output


def _no_truth_cfg(tmp_path):
    p = tmp_path / "gps.toml"
    p.write_text('[input]\nref_source = "gps"\n')
    return p


def test_a_20_m_gps_jump_is_neither_scored_nor_used(sim_bin):
    """A 20-m GPS jump counted in the RMS and the +-2 sigma coverage.  Now the gate
    drops it: the scores are those of the clean log (same rows but the jump's)."""
    from baroins_cli.pipeline.fuse import fuse

    _, path = sim_bin
    clean = _without_truth(path)
    fs = _without_truth(path)
    ref = fs.get("ref")
    d = {c: ref.column(c) if ref.is_numeric(c) else ref.data[c].to_numpy() for c in ref.columns}
    t = d["t_s"]
    jump = (t >= 60.0) & (t < 62.0)
    d["alt_m"] = d["alt_m"] + np.where(jump, 20.0, 0.0)
    fs.streams[fs.streams.index(ref)] = Stream("ref", ref.instance, ref.origin, d, ref.notes)
    ai = align(fs)
    assert ai.ref_verdict is None
    np.testing.assert_array_equal(~ai.ref_kept, jump)
    a, b = fuse(clean).summary["scores"], fuse(fs).summary["scores"]
    assert b["dropped_reference"] == int(jump.sum()) == 10 and a["dropped_reference"] == 0
    assert b["rms_m"]["fused"] == pytest.approx(a["rms_m"]["fused"], rel=0.05)
    assert b["rms_m"]["fused"] < 1.0          # a 20-m jump in the RMS would make it > 1.4 m


# --------------------------------------------------------------------------- motion capture
def test_px4_mocap_topic_read_as_its_own_sample_times(real_logs):
    """estimator_visual_odometry_aligned: alt = -z, stamped with timestamp_sample (pyulog as
    the second reader); the reference and the truth; the onboard EKF not independent."""
    import pyulog

    path = real_logs / MOCAP_LOG
    u = pyulog.ULog(str(path), ["estimator_visual_odometry_aligned"])
    ev = next(d for d in u.data_list if d.multi_id == 0).data
    fs = read_log(path)
    m = fs.get("mocap")
    assert m.origin == "estimator_visual_odometry_aligned[0]" and m.instance == 20
    np.testing.assert_array_equal(m.t_s, ev["timestamp_sample"] * 1e-6)
    np.testing.assert_allclose(m.column("alt_m"), -ev["z"].astype(float), rtol=0, atol=0)
    ai = align(fs)
    assert ai.ref_kind == "vision" and ai.sources["truth"] == ai.sources["ref"] == m.origin
    assert ai.ref_latency_declared_s == pytest.approx(0.175)     # EKF2_EV_DELAY, not applied
    np.testing.assert_array_equal(ai.t_ref_s, m.t_s)
    assert ai.onboard_independent is False and "EKF2_HGT_MODE = 3" in ai.onboard_note
    assert ai.t_thrust_s is not None and ai.state.armed is not None and ai.state.landed is not None


def test_fuse_on_a_real_mocap_flight_scores_against_the_motion_capture(real_logs, tmp_path):
    path = real_logs / MOCAP_LOG
    out = tmp_path / "o"
    res = CliRunner().invoke(cli, ["fuse", str(path), "-o", str(out), "--no-plots"])
    assert res.exit_code == 0, res.output
    assert "note: the onboard EKF used the external vision" in res.output
    s = json.loads((out / "summary.json").read_text())
    sc = s["scores"]
    assert sc["against"] == "truth" and sc["kind"] == "vision"
    # measured: fused 0.032 m, baro 0.122 m (it was 0.175 m, 1.43x the baro, before the
    # motion capture was the self-calibration's reference)
    assert sc["rms_m"]["fused"] < 0.5 * sc["rms_m"]["baro"]
    assert s["reference"]["onboard_independent"] is False and s["reference"]["scored"] is True
    import pandas as pd

    df = pd.read_csv(out / "fused.csv")
    assert "alt_truth_m" in df and "alt_ref_m" in df


def test_inspect_lists_every_reference_with_its_quality(zero_gps):
    """The failed GPS is listed with its verdict; the simulator's truth, the one left, is
    used (marked *)."""
    res = CliRunner().invoke(cli, ["inspect", str(zero_gps)])
    assert res.exit_code == 0, res.output
    assert "reference candidates (* = used):" in res.output
    lines = res.output.splitlines()
    gps = next(ln for ln in lines if "GPS_RAW_INT" in ln and "kept" in ln)
    assert not gps.lstrip().startswith("*") and "NOT usable: its altitude is exactly 0" in gps
    truth = next(ln for ln in lines if "SIM_STATE" in ln and "kept" in ln)
    assert truth.lstrip().startswith("* truth")
    res = CliRunner().invoke(cli, ["inspect", str(zero_gps), "--json"])
    d = json.loads(res.output)
    assert d["references"]["kind"] == "truth" and d["references"]["verdict"] is None
    bad = [c for c in d["references"]["candidates"] if c["kind"] in ("gps", "rtk")]
    assert len(bad) == 1 and bad[0]["verdict"].startswith("its altitude is exactly 0")
    assert bad[0]["used"] is False and bad[0]["kept"] == 0
    assert "baro_temperature" in d["physics_inputs"]
