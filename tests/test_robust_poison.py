"""One poisoned sample moves nothing, below 100 Hz too, and the baro's outlier rules are
counted (docs/robustness.md: the poisoned-sample must-shows).  The reproducers are built from
``baroins simulate`` output (the poison fuzz's own cases: tests/fuzzing.py).

- A slow IMU (below 100 Hz): a sample that stands alone in a quiet stretch (the 0.5 g rule of
  io/screen.py) is repaired unless another IMU channel shows the event too or the baro's
  vertical speed changes across it as its velocity increment says.  Before, below 100 Hz the
  floor was 3 m/s over one interval (150 m/s^2 at 50 Hz), and one acc_z sample of 0 or
  -112 m/s^2 in the CSV sample's 50 Hz hover moved the fused RMS by +6.1 % and -11.5 %.
- A lone baro sample 55 m off (+3 IQR; the 300 m/s spike rule's threshold is 175 m at 20 Hz)
  is dropped: it moved the identification and the RMS by +7.1 %.
- The filter's innovation gate (the baro's innovation-based outlier rule): the samples it
  rejects are counted in summary.json ``input.baro_outliers_rejected`` and in the damage
  line (``input.damage``, the terminal's ``warning: log damage:``).
"""
from __future__ import annotations

import numpy as np
import pytest

import hostile_logs as H
from baroins_cli.io.screen import _baro_confirms, lone_glitches

G = 9.80665


def _slow_sim(rate_hz=50.0, seed=4, **kw):
    from baroins_cli.sim.simulator import simulate

    return simulate("copter", duration_s=80, seed=seed, imu_rate_hz=rate_hz, att_rate_hz=25,
                    truth_rate_hz=10, **kw)


@pytest.fixture(scope="module")
def slow():
    return _slow_sim()


def _hover_index(sim, rate_hz=50.0):
    """An IMU sample in the hover (quiet neighbours), away from take-off and landing."""
    imu = sim.series.get("imu")
    z = imu.data["acc_z_mps2"].to_numpy()
    mid = np.arange(len(z) // 3, 2 * len(z) // 3)
    spread = np.array([np.ptp(z[i - 5:i + 6]) for i in mid])
    i = int(mid[np.argmin(spread)])
    assert np.ptp(z[i - 5:i + 6]) < 0.25 * G          # a quiet stretch
    assert 1.0 / np.median(np.diff(imu.t_s)) == pytest.approx(rate_hz, rel=1e-3)
    return i


@pytest.mark.parametrize("value", [0.0, 9.8, -112.0])
@pytest.mark.parametrize("ext", ["csv", "bin"])
def test_slow_imu_lone_sample_repaired(slow, ext, value):
    """50 Hz: acc_z 0 (1 g off, the fuzz's +6.1 %), +9.8 (2 g) and -112 m/s^2 (the -100 IQR
    case, -11.5 %) in a hover are repaired from the neighbours; nothing else changes."""
    i = _hover_index(slow)
    fs0 = H.read_bytes(H.log_bytes(slow, ext), ext)
    assert fs0.damage.samples_repaired == 0 and fs0.damage.records_rejected == 0
    fs = H.read_bytes(H.log_bytes(H.with_value(slow, "imu", "acc_z_mps2", i, value), ext), ext)
    assert fs.damage.samples_repaired == 1 and "Hampel" in fs.damage.summary()
    z, z0 = fs.get("imu").column("acc_z_mps2"), fs0.get("imu").column("acc_z_mps2")
    assert len(z) == len(z0)
    k = int(np.argmax(np.abs(z - z0)))
    assert abs(z[k] - 0.5 * (z[k - 1] + z[k + 1])) < 1e-4            # its neighbours' mean
    assert abs(z[k] - z0[k]) < 0.5                                   # (was 10-100 m/s^2 off)
    mask = np.ones(len(z), bool)
    mask[k] = False
    np.testing.assert_array_equal(z[mask], z0[mask])


def test_slow_imu_touchdown_kept():
    """A real 8 g touchdown logged as instantaneous 25 Hz samples is one sample of about -60
    m/s^2 among quiet neighbours, as a glitch is; the baro shows the descent ending (its
    speed changes by about the sample's 2 m/s increment), so it is kept.  The same sample
    in the hover of the same flight is repaired."""
    r = _slow_sim(25.0, seed=0, imu_mode="instant", touchdown_g=8.0)
    fs = H.read_bytes(H.log_bytes(r, "bin"), "bin")
    assert fs.damage.samples_repaired == 0
    z = fs.get("imu").column("acc_z_mps2")
    k = int(np.argmin(z))
    assert z[k] < -5 * G and np.ptp(np.delete(z[k - 5:k + 6], 5)) < 1.5 * G     # lone
    i = _hover_index(r, 25.0)
    fs = H.read_bytes(H.log_bytes(H.with_value(r, "imu", "acc_z_mps2", i, float(z[k])), "bin"),
                      "bin")
    assert fs.damage.samples_repaired == 1


def test_baro_confirms_by_the_speed_change():
    """_baro_confirms on arrays: a 25 Hz acc_z sample 50 m/s^2 up (a 2 m/s increment) with a
    baro whose descent at 2 m/s stops there is confirmed; with a baro that keeps descending it
    is not; a sample the baro cannot resolve (0.2 m/s against 0.5 m of white noise) is not;
    without a baro, or on a horizontal axis, as the docstring says."""
    rng = np.random.default_rng(3)
    dt = 0.04
    t = np.arange(0.0, 20.0, dt)
    v = -G + rng.normal(0, 0.1, len(t))
    i = len(t) // 2
    tb = np.arange(0.0, 20.0, 0.05)
    noise = rng.normal(0, 0.3, len(tb))
    ends = np.where(tb < t[i], 2.0 * (t[i] - tb), 0.0) + noise       # descends, then rests
    keeps = 2.0 * (t[i] - tb) + noise                                # descends throughout
    big, small = v.copy(), v.copy()
    big[i] = -G - 50.0
    small[i] = -G - 5.0
    idx = np.array([i])
    assert _baro_confirms(t, big, idx, dt, (tb, ends))[i]
    assert not _baro_confirms(t, big, idx, dt, (tb, keeps))[i]
    noisy = np.where(tb < t[i], 0.2 * (t[i] - tb), 0.0) + rng.normal(0, 0.5, len(tb))
    assert not _baro_confirms(t, small, idx, dt, (tb, noisy))[i]
    assert _baro_confirms(t, big, idx, dt, None)[i]
    assert not _baro_confirms(t, big - v + rng.normal(0, 0.1, len(t)), idx, dt, (tb, ends))[i]


def test_slow_imu_event_on_two_channels_kept():
    """A 25 Hz sample that another accelerometer axis shows at the same instant (log0041's
    tumble: acc_y -7.4 with acc_x +4.1 m/s^2 among quiet neighbours) is an event, kept; the
    same acc_y sample alone is repaired.  No baro: the baro cannot speak for a horizontal
    axis, so the other channels decide."""
    from baroins_cli.io.screen import screen_stream
    from baroins_cli.series import Stream

    rng = np.random.default_rng(8)
    n = 200
    t = np.arange(n) * 0.04
    cols = {"t_s": t, "acc_x_mps2": rng.normal(0, 0.4, n), "acc_y_mps2": rng.normal(0, 0.4, n),
            "acc_z_mps2": -G + rng.normal(0, 0.2, n)}
    cols["acc_y_mps2"][100] = -7.4
    alone = Stream("imu", 0, "IMU", {k: v.copy() for k, v in cols.items()})
    assert screen_stream(alone)[3] == 1
    cols["acc_x_mps2"][100] = 4.1
    both = Stream("imu", 0, "IMU", {k: v.copy() for k, v in cols.items()})
    assert screen_stream(both)[3] == 0


@pytest.mark.parametrize("case, other", [
    (494, "gyr_z_radps"),    # acc_z 1 g off; gyr_z vibrates
    (969, "acc_x_mps2"),     # acc_z's sign flipped (2 g off); acc_x 1 m/s^2 off
])
def test_slow_imu_vibration_on_another_channel_is_no_event(case, other):
    """The full poison fuzz's two failures (seed 14, CSV runs 494 and 969): one acc_z sample of
    the CSV sample's 50 Hz IMU, 1 g (494) or 2 g (969) off, was kept as an event because
    another channel stood beyond its 4 sigma: gyr_z 0.123 rad/s (vibration), or acc_x 1.03
    m/s^2, 1/19 of the sample's own deviation.  The fused RMS moved by -8.7 % and +13.4 %.
    The other channel must now show a real knock (a gyro 0.2 rad/s, an accelerometer axis
    1/4 of the deviation): the sample is repaired; the two-channel event above is kept."""
    from fuzzing import poison_plan, poison_sim, poisoned
    from baroins_cli.io.screen import _seen_elsewhere, screen_stream
    from baroins_cli.series import Stream

    sim = poison_sim("csv")
    plan = poison_plan(sim, "csv", 14, case)
    assert (plan["kind"], plan["col"]) == ("imu", "acc_z_mps2")
    i = plan["i"]
    fs = poisoned(sim, plan).series
    imu, baro = fs.get("imu"), fs.get("baro")
    cols = {c: np.asarray(imu.column(c), float) for c in imu.data.columns if c != "t_s"}
    x = cols[other]
    others = np.delete(x[i - 5:i + 6], 5)
    med = np.median(others)
    assert abs(x[i] - med) > 4 * 1.4826 * np.median(np.abs(others - med))
    assert not _seen_elsewhere(cols, {}, "acc_z_mps2", np.array([i]))[i]
    st = Stream("imu", 0, "IMU", {"t_s": np.asarray(imu.t_s), **cols})
    assert screen_stream(st, (np.asarray(baro.t_s), np.asarray(baro.column("alt_m"))))[3] == 1


def test_baro_lone_sample_dropped_noise_kept():
    """A lone baro sample 55 m (+3 IQR) or 8 m off among quiet neighbours is dropped (one
    row); a baro with 10 m of white noise (the paper's aircraft) keeps a sample 17 m off, its
    floor being 8x its own noise; a step that holds, and the log's first and last samples,
    are kept."""
    from baroins_cli.io.screen import _baro_lone

    rng = np.random.default_rng(11)
    n = 2000
    quiet = 500.0 + rng.normal(0, 0.5, n)
    for off in (55.0, 8.0, -8.0):
        a = quiet.copy()
        a[700] += off
        np.testing.assert_array_equal(np.flatnonzero(_baro_lone(a, np.zeros(n, bool))), [700])
    step = quiet + np.where(np.arange(n) < 1000, 0.0, 30.0)
    assert not _baro_lone(step, np.zeros(n, bool)).any()
    noisy = 500.0 + rng.normal(0, 10.0, n)
    noisy[900] = np.median(noisy[895:906]) + 17.0
    assert not _baro_lone(noisy, np.zeros(n, bool)).any()
    ends = quiet.copy()
    ends[[0, n - 1]] += 50.0
    assert not _baro_lone(ends, np.zeros(n, bool)).any()


def test_fast_rule_unchanged_at_100_hz():
    """At 100 Hz and above the rule is as before (a sample 1 g off in a quiet hover)."""
    from baroins_cli.io.screen import HAMPEL_ACC_FAST_MPS2, HAMPEL_FAST_STANDOUT

    x = -G + np.random.default_rng(2).normal(0, 0.05, 40)
    x[20] = 0.0
    np.testing.assert_array_equal(np.flatnonzero(lone_glitches(
        x, HAMPEL_ACC_FAST_MPS2, quiet_floor=HAMPEL_ACC_FAST_MPS2,
        standout=HAMPEL_FAST_STANDOUT)), [20])


# ------------------------------------------------------------------ the gate, counted
def _spiked(sim, at_s, off_m=20.0):
    """sim with pairs of baro samples off_m up at the times at_s: two samples each, so the
    lone-sample rule passes them, and 20 m is far below the 300 m/s spike rule's 175 m."""
    b = sim.series.get("baro")
    r = sim
    t = b.t_s
    for ts in at_s:
        i = int(np.searchsorted(t, t[0] + ts))
        a = r.series.get("baro").data["alt_m"].to_numpy()
        r = H.with_value(r, "baro", "alt_m", [i, i + 1], a[[i, i + 1]] + off_m)
    return r


@pytest.fixture(scope="module")
def spiked_runs(tmp_path_factory):
    """fuse (CLI) of the short simulated flight, clean and with 3 pairs of +20 m baro spikes."""
    from click.testing import CliRunner

    from baroins_cli.cli import cli

    sim = H.short_sim()
    out = {}
    d = tmp_path_factory.mktemp("gate")
    for name, r in (("clean", sim), ("spiked", _spiked(sim, (20.0, 40.0, 60.0)))):
        log = d / f"{name}.csv"
        log.write_bytes(H.log_bytes(r, "csv"))
        res = CliRunner().invoke(cli, ["fuse", str(log), "-o", str(d / name), "--no-plots"])
        assert res.exit_code == 0, res.output
        import json

        out[name] = (json.loads((d / name / "summary.json").read_text()), res.output,
                     H.read_bytes(log.read_bytes(), "csv"))
    return out


def test_gate_outliers_counted_in_the_damage_report(spiked_runs):
    """The screen passes the 6 spiked samples (no row dropped: they are pairs, 20 m off); the
    gate rejects each of them, and only them: input.baro_outliers_rejected 6 (0 on the
    clean log), the same as counts.rejected_outliers, in input.damage and on the terminal."""
    s0, out0, fs0 = spiked_runs["clean"]
    s, out, fs = spiked_runs["spiked"]
    assert fs.damage.records_rejected == 0 and fs.damage.samples_repaired == 0
    assert len(fs.get("baro")) == len(fs0.get("baro"))
    assert s0["input"]["baro_outliers_rejected"] == 0 and s0["input"]["damage"] == "no damage"
    assert "log damage" not in out0
    assert s["input"]["baro_outliers_rejected"] == 6 == s["counts"]["rejected_outliers"]
    msg = "6 baro samples rejected by the filter's innovation gate (outliers)"
    assert s["input"]["damage"] == msg
    assert f"warning: log damage: {msg}" in out


def test_gate_damage_line_joins_the_readers():
    from baroins_cli.report.fuse_summary import gate_damage

    assert gate_damage("no damage", 0) == "no damage"
    assert gate_damage("", 1) == "1 baro sample rejected by the filter's innovation gate (outliers)"
    assert gate_damage("2 records rejected", 3) == (
        "2 records rejected; 3 baro samples rejected by the filter's innovation gate (outliers)")


# ------------------------------------------------------------------ the fuzz's own cases
@pytest.mark.slow
@pytest.mark.parametrize("index", [5, 39, 99])
def test_poison_fuzz_csv_cases_move_the_rms_less_than_5_percent(tmp_path, index):
    """The three CSV cases of the 100-per-format poison fuzz (seed 14) that moved the fused RMS
    against truth by -11.5 % (index 5: acc_z -112 m/s^2), +6.1 % (index 39: acc_z 0) and +7.1 %
    (index 99: a baro sample +55 m), through the fuzz's own path: now within 1 %."""
    import fuzzing as F

    sim = F.poison_sim("csv")
    clean = F.clean_poison_rms(sim, "csv", tmp_path)
    r = F.poison_one(sim, "csv", 14, index, tmp_path, clean)
    assert r["fuse_exit"] == 0 and not r["problems"], r
    assert abs(r["rms_ratio"] - 1.0) < 0.01
