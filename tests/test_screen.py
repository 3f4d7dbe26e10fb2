"""Plausibility screening (io/screen.py): one rule set for every reader; one impossible sample
never moves the fused altitude (hostile-log reproducers, rebuilt from a seeded simulation)."""
from __future__ import annotations

import numpy as np
import pytest

import hostile_logs as H
from baroins_cli.io import read_log
from baroins_cli.io.screen import screen_series
from baroins_cli.series import FlightSeries, Stream


# ------------------------------------------------------------------ rules, on hand-made streams
def _fs(*streams):
    fs = FlightSeries(format="csv")
    for s in streams:
        fs.add(s)
    return fs


def test_limits_inside_kept_outside_dropped():
    t = np.arange(6) * 0.01
    acc = np.array([-9.8, 1000.0, -1000.0, 1000.0001, np.inf, -9.8])
    imu = Stream("imu", 0, "X", {"t_s": t, "acc_x_mps2": np.zeros(6), "acc_y_mps2": np.zeros(6),
                                 "acc_z_mps2": acc})
    fs = _fs(imu)
    screen_series(fs)
    np.testing.assert_array_equal(fs.get("imu").column("acc_z_mps2"), [-9.8, 1000, -1000, -9.8])
    assert fs.damage.records_rejected == 2
    assert "acc_z_mps2 beyond +-1000" in fs.damage.summary()
    screen_series(fs)                      # once only: counts not doubled
    assert fs.damage.records_rejected == 2


def test_pressure_range_and_optional_columns_nan():
    n = 30
    t = np.arange(n) * 0.05
    p = np.full(n, 101325.0)
    p[[3, 7]] = [3e40, 50.0]                # beyond 200 kPa, below 100 Pa
    temp = np.full(n, 20.0)
    temp[5] = 1e9                           # only the temperature is wrong: the sample stays
    b = Stream("baro", 0, "B", {"t_s": t, "alt_m": np.zeros(n), "pressure_pa": p,
                                "temperature_c": temp})
    fs = _fs(b)
    screen_series(fs)
    s = fs.get("baro")
    assert len(s) == n - 2
    assert np.isnan(s.column("temperature_c")).sum() == 1
    assert fs.damage.records_rejected == 2
    assert "pressure_pa outside 100..200000 Pa (2)" in fs.damage.summary()


def test_baro_spike_dropped_step_kept():
    n = 200
    t = np.arange(n) * 0.1                  # 10 Hz: threshold 100 + 300 * 5 * 0.1 = 250 m
    alt = np.where(t < 10, 0.0, 30.0)       # a 30 m step (a climb held): kept
    alt[50] = 400.0                          # one sample 400 m off: a spike
    alt[150] = 240.0                         # 210 m off: below the threshold, kept
    fs = _fs(Stream("baro", 0, "B", {"t_s": t, "alt_m": alt}))
    screen_series(fs)
    a = fs.get("baro").column("alt_m")
    assert len(a) == n - 1 and 400.0 not in a and 240.0 in a
    assert "baro spike" in fs.damage.summary()


def test_quaternion_norm():
    t = np.arange(4) * 0.1
    q = np.array([[1, 0, 0, 0], [0.7071, 0.7071, 0, 0], [3.0, 0, 0, 0], [0.3, 0, 0, 0]], float)
    att = Stream("attitude", 0, "A", {"t_s": t, "roll_rad": np.zeros(4), "pitch_rad": np.zeros(4),
                                      "yaw_rad": np.zeros(4), "q_w": q[:, 0], "q_x": q[:, 1],
                                      "q_y": q[:, 2], "q_z": q[:, 3]})
    fs = _fs(att)
    screen_series(fs)
    assert len(fs.get("attitude")) == 2


def test_saturation_flag_needs_repeated_extreme_beyond_2g():
    rng = np.random.default_rng(3)
    n = 400
    z = -9.8 + rng.normal(0, 0.5, n)
    z[[10, 50, 90]] = 321.3                 # held at full scale three times: saturated
    x = rng.normal(0, 0.5, n)
    x[[5, 6]] = 40.0                        # twice only: not flagged
    imu = Stream("imu", 0, "I", {"t_s": np.arange(n) * 0.01, "acc_x_mps2": x,
                                 "acc_y_mps2": np.zeros(n), "acc_z_mps2": z})
    fs = _fs(imu)
    screen_series(fs)
    sat = fs.get("imu").column("acc_saturated") > 0.5
    np.testing.assert_array_equal(np.flatnonzero(sat), [10, 50, 90])
    assert "3 sample(s) at the accelerometer's range limit" in fs.damage.summary()


# ------------------------------------------------------------------ the reproducers, end to end
@pytest.fixture(scope="module")
def sim():
    return H.short_sim()


@pytest.fixture(scope="module")
def logs(sim, tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    n_imu = len(sim.series.get("imu"))
    cases = {
        "clean.tlog": H.log_bytes(sim, "tlog"),
        "p3e38.tlog": H.log_bytes(H.with_value(sim, "baro", "pressure_pa", 300, 3e40), "tlog"),
        "p3e38_first.tlog": H.log_bytes(H.with_value(sim, "baro", "pressure_pa", 0, 3e40), "tlog"),
        "clean.csv": H.log_bytes(sim, "csv"),
        "alt1e6_first.csv": H.log_bytes(H.with_value(sim, "baro", "alt_m", 0, 1e6), "csv"),
        "accz1e30.csv": H.log_bytes(H.with_value(sim, "imu", "acc_z_mps2", n_imu // 3, 1e30), "csv"),
        "clean.ulg": H.log_bytes(sim, "ulg"),
        "acc8e8.ulg": H.log_bytes(H.with_value(sim, "imu", "acc_z_mps2",
                                               [1000, 3000, 5000], 8e8), "ulg"),
        "raw.tlog": H.tlog_raw_imu(sim),
        "raw_stuck.tlog": H.tlog_raw_imu(sim, stuck_every=40),
    }
    for name, b in cases.items():
        (d / name).write_bytes(b)
    return d


def _fuse(path):
    from baroins_cli.pipeline.fuse import fuse

    return fuse(path)


@pytest.fixture(scope="module")
def clean_runs(logs):
    return {ext: _fuse(logs / f"clean.{ext}") for ext in ("tlog", "csv", "ulg")} | \
        {"raw": _fuse(logs / "raw.tlog")}


@pytest.mark.parametrize("name, clean, words", [
    ("p3e38.tlog", "tlog", "pressure_pa outside"),
    ("p3e38_first.tlog", "tlog", "pressure_pa outside"),
    ("alt1e6_first.csv", "csv", "alt_m beyond"),
    ("accz1e30.csv", "csv", "acc_z_mps2 beyond"),
    ("acc8e8.ulg", "ulg", "acc_z_mps2 beyond"),
    ("raw_stuck.tlog", "raw", "saturated"),
])
def test_one_bad_sample_does_not_move_the_fused_altitude(logs, clean_runs, name, clean, words):
    run = _fuse(logs / name)
    ref = clean_runs[clean]
    a = run.result.alt_fused_m
    assert np.isfinite(a).all()
    b = np.interp(run.result.t_s, ref.result.t_s, ref.result.alt_fused_m)
    # without screening these moved it by 1e4 .. 1e10 m (or NaN); the baro noise is ~0.5 m
    assert np.max(np.abs(a - b)) < 0.3
    assert words in run.summary["input"]["damage"]


def test_saturated_mask_on_aligned_inputs(logs, clean_runs):
    run = _fuse(logs / "raw_stuck.tlog")
    inp = run.inputs
    assert inp.acc_saturated is not None and inp.acc_saturated.dtype == bool
    assert len(inp.acc_saturated) == len(inp.t_s)
    imu = read_log(logs / "raw_stuck.tlog").get("imu")
    t_stuck = imu.t_s[39::40]                          # every 40th RAW_IMU had zacc = 32767
    np.testing.assert_array_equal(np.flatnonzero(imu.column("acc_saturated")), np.arange(39, len(imu), 40))
    k = np.flatnonzero(inp.acc_saturated)
    np.testing.assert_array_equal(inp.t_s[k], t_stuck[np.isin(t_stuck, inp.t_s)])
    assert len(k) >= len(t_stuck) - 2
    # the stuck samples were interpolated: f_down there is near its neighbours', not +321
    assert np.max(np.abs(inp.f_down_mps2[k] - inp.f_down_mps2[k - 1])) < 3.0
    assert clean_runs["raw"].inputs.acc_saturated is None


def test_cli_reports_the_screened_sample(logs, tmp_path):
    from click.testing import CliRunner

    from baroins_cli.cli import cli

    r = CliRunner().invoke(cli, ["fuse", str(logs / "p3e38.tlog"), "-o", str(tmp_path / "o"),
                                 "--no-plots"])
    assert r.exit_code == 0, r.output
    assert "pressure_pa outside 100..200000 Pa (1)" in r.output
    r = CliRunner().invoke(cli, ["inspect", str(logs / "p3e38.tlog")])
    assert r.exit_code == 0 and "pressure_pa outside" in r.output


def test_inspect_verdict_is_the_fuse_check():
    """IMU and attitude both present but never at the same time: inspect used to say
    "fuse: usable" and fuse then refused; now both give fuse's reason."""
    from baroins_cli.errors import InputError
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.inspect import describe

    n = 2000
    t = np.arange(n) * 0.01
    fs = FlightSeries(format="csv")
    fs.add(Stream("imu", 0, "I", {"t_s": t + 100.0, "acc_x_mps2": np.zeros(n),
                                  "acc_y_mps2": np.zeros(n), "acc_z_mps2": np.full(n, -9.8)}))
    fs.add(Stream("attitude", 0, "A", {"t_s": t, "roll_rad": np.zeros(n), "pitch_rad": np.zeros(n),
                                       "yaw_rad": np.zeros(n)}))
    fs.add(Stream("baro", 0, "B", {"t_s": np.arange(0, 120, 0.1), "alt_m": np.zeros(1200)}))
    d = describe(fs)
    assert d["uses"]["fuse"]["usable"] is False
    with pytest.raises(InputError) as e:
        fuse(fs)
    assert e.value.message in d["uses"]["fuse"]["problems"]
