"""Contract tests: bad input through every command (docs/design.md exit codes, one ``Error:`` line,
no traceback, nothing the user already had lost or half-overwritten).

In-process through click's CliRunner (fast); the cases that need a successful fuse first share
one fused output made once per module.  Failures in files QA may not edit are marked
``xfail(strict=True)`` with the reason (reported to the lead).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_logs"
SHORT_BIN = SAMPLES / "copter_short.bin"


def invoke(*args):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    return r


def assert_one_error(r, code, *words):
    """Exit code, exactly one line starting 'Error:', no traceback, the words in it."""
    text = r.output
    assert r.exit_code == code, f"exit {r.exit_code} (want {code}): {text[-800:]!r} {r.exception!r}"
    assert "Traceback" not in text
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise AssertionError(f"exception escaped: {r.exception!r}")
    errs = [ln for ln in text.splitlines() if ln.startswith("Error:")]
    assert len(errs) == 1, text
    for w in words:
        assert w.lower() in errs[0].lower(), (w, errs[0])
    return errs[0]


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "empty.bin").write_bytes(b"")
    (d / "unknown.txt").write_text("hello world\n")
    (d / "random.bin").write_bytes(bytes(range(256)) * 8)
    for name in ("copter_short.bin", "copter_mavlink.tlog", "copter_px4.ulg", "copter_canonical.csv"):
        data = (SAMPLES / name).read_bytes()
        (d / f"trunc_{name}").write_bytes(data[:3000])
    (d / "folder").mkdir()
    return d


BAD = ["empty.bin", "unknown.txt", "random.bin", "trunc_copter_short.bin", "trunc_copter_mavlink.tlog",
       "trunc_copter_px4.ulg", "trunc_copter_canonical.csv", "missing.bin"]


@pytest.mark.parametrize("cmd", ["inspect", "fuse", "fit"])
@pytest.mark.parametrize("name", BAD)
def test_bad_log_exit3(cmd, name, bad_files, tmp_path):
    args = [cmd, bad_files / name]
    if cmd == "fuse":
        args += ["-o", tmp_path / "out", "--no-plots"]
    assert_one_error(invoke(*args), 3)
    if cmd == "fuse":
        assert not (tmp_path / "out" / "fused.csv").exists()


@pytest.mark.parametrize("cmd", ["inspect", "fuse", "fit"])
def test_folder_instead_of_file(cmd, bad_files, tmp_path):
    args = [cmd, bad_files / "folder"] + (["-o", tmp_path / "o"] if cmd == "fuse" else [])
    assert_one_error(invoke(*args), 3, "folder")


def test_batch_missing_and_empty_folder(bad_files, tmp_path):
    assert_one_error(invoke("batch", bad_files / "missing.bin", "-o", tmp_path / "b"), 2, "does not exist")
    assert_one_error(invoke("batch", bad_files / "folder", "-o", tmp_path / "b"), 2, "no logs found")


def test_no_baro_log(real_logs, tmp_path):
    nobaro = real_logs / "bin" / "ap_plane312beta_2014_pxf_nobaro_329.BIN"
    assert_one_error(invoke("inspect", nobaro), 3, "barometer")
    assert_one_error(invoke("fuse", nobaro, "-o", tmp_path / "o", "--no-plots"), 3, "barometer")
    assert_one_error(invoke("fit", nobaro), 3, "barometer")


def test_fit_without_reference(tmp_path):
    """A canonical CSV with IMU, attitude and baro but no reference/truth: fit exits 3."""
    import numpy as np
    import pandas as pd

    t = np.arange(0, 200, 0.05)
    df = pd.DataFrame({"time_s": t, "acc_x_mps2": 0.0, "acc_y_mps2": 0.0, "acc_z_mps2": -9.8,
                       "roll_rad": 0.0, "pitch_rad": 0.0, "yaw_rad": 0.0,
                       "baro_alt_m": 100 + np.random.default_rng(0).normal(0, 0.5, len(t))})
    p = tmp_path / "noref.csv"
    df.to_csv(p, index=False)
    assert_one_error(invoke("fit", p), 3, "reference")


# ---- config -------------------------------------------------------------------------------
CONFIGS = {
    "unknown_key": ('[filter]\nmodle = "paper"\n', ["filter.modle", "filter.model"]),
    "unknown_section": ('[filtr]\nmodel = "paper"\n', ["[filtr]", "[filter]"]),
    "wrong_type": ('[baro_error]\nsigma2_m2 = "big"\n', ["baro_error.sigma2_m2", "number"]),
    "bad_toml": ("[baro_error\nsigma2_m2 = 1\n", ["not valid TOML", "line 1"]),
    "bad_model": ('[filter]\nmodel = "kalman"\n', ["filter.model", "paper+bias"]),
    "negative": ("[baro_error]\nbeta_per_s = -1.0\n", ["beta_per_s", "> 0"]),
}


@pytest.mark.parametrize("cmd", ["fuse", "fit", "batch"])
@pytest.mark.parametrize("case", list(CONFIGS))
def test_bad_config_exit2(cmd, case, tmp_path):
    text, words = CONFIGS[case]
    c = tmp_path / "c.toml"
    c.write_text(text)
    out = tmp_path / "o"
    args = [cmd, SHORT_BIN, "-c", c] + (["-o", out] if cmd in ("fuse", "batch") else [])
    assert_one_error(invoke(*args), 2, *words)
    assert not out.exists()


def test_missing_config_exit2(tmp_path):
    assert_one_error(invoke("fuse", SHORT_BIN, "-c", tmp_path / "nope.toml", "-o", tmp_path / "o"),
                     2, "does not exist")


# ---- outputs ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fused_once(tmp_path_factory):
    """A good fuse output folder (copied by the tests that must not lose it)."""
    out = tmp_path_factory.mktemp("fused") / "out"
    r = invoke("fuse", SHORT_BIN, "-o", out, "--no-plots")
    assert r.exit_code == 0, r.output
    return out


def _snapshot(d: Path):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


@pytest.mark.parametrize("args", [
    ["--start", "50", "--end", "10"],
    ["--start", "5000", "--end", "6000"],
    ["-c", "{bad}"],
    ["--log", "{trunc}"],
])
def test_failed_fuse_keeps_previous_outputs(args, fused_once, bad_files, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(fused_once, out)
    before = _snapshot(out)
    bad = tmp_path / "bad.toml"
    bad.write_text("[filter]\nmodel = 3\n")
    log = SHORT_BIN
    rest = []
    for a in args:
        if a == "{bad}":
            rest.append(bad)
        elif a == "{trunc}":
            log = bad_files / "trunc_copter_short.bin"
        elif a != "--log":
            rest.append(a)
    r = invoke("fuse", log, "-o", out, "--no-plots", *rest)
    assert r.exit_code in (2, 3), r.output
    assert_one_error(r, r.exit_code)
    assert _snapshot(out) == before


def test_window_errors_exit_codes(tmp_path):
    assert_one_error(invoke("fuse", SHORT_BIN, "-o", tmp_path / "o", "--start", "50", "--end", "10"),
                     2, "--end", "--start")
    e = assert_one_error(invoke("fuse", SHORT_BIN, "-o", tmp_path / "o", "--start", "5000",
                                "--end", "6000"), 3, "holds no data")
    assert "1.0 to 101.0 s" in e        # says where the log's clock is
    assert_one_error(invoke("fit", SHORT_BIN, "--start", "50", "--end", "10"), 2, "--end")


def test_fuse_output_is_a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("precious")
    r = invoke("fuse", SHORT_BIN, "-o", f, "--no-plots")
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert f.read_text() == "precious"
    r = invoke("fuse", SHORT_BIN, "-o", f / "sub", "--no-plots")
    assert_one_error(r, r.exit_code)
    assert r.exit_code in (2, 3)
    assert f.read_text() == "precious"


def test_fit_output_under_a_file_and_onto_a_folder(tmp_path):
    f = tmp_path / "afile"
    f.write_text("precious")
    assert_one_error(invoke("fit", SHORT_BIN, "-o", f / "x.toml"), 2, "afile")
    assert f.read_text() == "precious"
    r = invoke("fit", SHORT_BIN, "-o", tmp_path)
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_batch_output_under_a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("precious")
    assert_one_error(invoke("batch", SHORT_BIN, "-o", f / "x", "-q", "-j", "1"), 2, "afile")
    assert f.read_text() == "precious"


def test_failed_fit_keeps_existing_toml(bad_files, tmp_path):
    toml = tmp_path / "mine.toml"
    toml.write_text("[filter]\nmodel = \"paper\"\n")
    before = toml.read_bytes()
    for log in (bad_files / "trunc_copter_short.bin", bad_files / "empty.bin"):
        r = invoke("fit", log, "-o", toml)
        assert_one_error(r, 3)
        assert toml.read_bytes() == before
    r = invoke("fit", SHORT_BIN, "-o", toml, "--start", "5000", "--end", "6000")
    assert_one_error(r, 3)
    assert toml.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["mine.toml"]     # no temp file left


def test_simulate_bad_options(tmp_path):
    assert_one_error(invoke("simulate", "-o", tmp_path / "s.bin", "--duration", "-5"), 2, "--duration")
    r = invoke("simulate", "-o", tmp_path / "s.xyz", "--duration", "100")
    assert_one_error(r, 2, ".xyz")
    f = tmp_path / "afile"
    f.write_text("precious")
    r = invoke("simulate", "-o", f / "s.bin", "--duration", "100")
    assert_one_error(r, 2)
    assert f.read_text() == "precious"


def test_parquet_without_pyarrow_message(monkeypatch, tmp_path):
    import builtins

    real = builtins.__import__

    def fake(name, *a, **k):
        if name == "pyarrow" or name.startswith("pyarrow."):
            raise ImportError("No module named 'pyarrow'")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    r = invoke("fuse", SHORT_BIN, "-o", tmp_path / "o", "--no-plots", "--format", "parquet")
    assert_one_error(r, 2, "pyarrow")


# ---- docs/design.md details---------------------------------------------------------------
def test_cli_overrides_config_and_c_optional(tmp_path):
    """-c may be omitted; --model / --no-smooth override filter.model / filter.smooth."""
    import json

    c = tmp_path / "c.toml"
    c.write_text('[filter]\nmodel = "paper"\nsmooth = true\n')
    out = tmp_path / "o"
    r = invoke("fuse", SHORT_BIN, "-c", c, "-o", out, "--no-plots", "--model", "paper+bias",
               "--no-smooth", "--format", "parquet")
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    assert s["model"] == "paper+bias" and s["smooth"] is False
    assert s["parameters"]["filter"]["model"] == "paper+bias"
    import pandas as pd

    fused = pd.read_parquet(out / "fused.parquet")
    for col in ("time_s", "alt_fused_m", "alt_fused_std_m", "alt_filtered_m", "vz_fused_mps",
                "alt_baro_m", "alt_ins_free_m", "innovation_m", "nis"):
        assert col in fused.columns
    # without smoothing the best estimate is the filtered one
    assert (fused["alt_fused_m"] == fused["alt_filtered_m"]).all()
    r = invoke("fuse", SHORT_BIN, "-o", tmp_path / "d", "--no-plots")
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    from baroins_cli.config import defaults

    d = defaults()["filter"]
    assert s["model"] == d["model"] and s["smooth"] is d["smooth"]   # -c omitted: the defaults


def _baro_clock_dataflash(path):
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path))
    ts = []
    while (x := m.recv_match(type="BARO")) is not None:
        if getattr(x, "I", 0) == 0:
            ts.append(x.TimeUS / 1e6 if hasattr(x, "TimeUS") else x.TimeMS / 1e3)
    return ts


def _baro_clock_tlog(path):
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path))
    ts = []
    while (x := m.recv_match(type="SCALED_PRESSURE")) is not None:
        ts.append(x.time_boot_ms / 1e3)
    return ts


def _baro_clock_ulog(path):
    import pyulog

    u = pyulog.ULog(str(path), ["vehicle_air_data"])
    return list(u.data_list[0].data["timestamp"] / 1e6)


@pytest.mark.parametrize("rel, clock", [
    ("bin/sitl_plane47dev_simtruth_climb70m_00000012.BIN", _baro_clock_dataflash),
    ("bin/ap_copter33dev_2014_pxf_gpsflight_218.BIN", _baro_clock_dataflash),     # TimeMS era
    ("tlog/sitl_quadplane310dev_vtol.tlog", _baro_clock_tlog),
    ("ulg/px4_sitl_groundtruth_sample_logging_tagged.ulg", _baro_clock_ulog),
])
def test_fused_time_is_the_logs_own_clock(rel, clock, real_logs, tmp_path):
    """fused.csv time_s = TimeUS/1e6 (DataFlash), time_boot_ms/1e3 (tlog), timestamp/1e6 (ULog):
    every output row sits on a baro sample of the log's own clock (read here with pymavlink /
    pyulog directly, a second reader)."""
    import numpy as np
    import pandas as pd

    path = real_logs / rel
    out = tmp_path / "o"
    r = invoke("fuse", path, "-o", out, "--no-plots")
    assert r.exit_code == 0, r.output
    t = pd.read_csv(out / "fused.csv")["time_s"].to_numpy()
    tb = np.sort(np.asarray(clock(path), dtype=float))
    assert len(t) >= 0.8 * len(tb)
    idx = np.searchsorted(tb, t).clip(1, len(tb) - 1)
    d = np.minimum(np.abs(tb[idx] - t), np.abs(tb[idx - 1] - t))
    assert d.max() < 1e-6


def test_fuse_replaces_an_earlier_runs_outputs_without_leaving_stale_files(tmp_path):
    """A second fuse into the same folder with other options leaves only its own outputs."""
    out = tmp_path / "o"
    r = invoke("fuse", "sample_logs/copter_short.bin", "-o", out, "--compare")
    assert r.exit_code == 0, r.output
    assert {"fused.csv", "altitude.png", "compare.png"} <= {p.name for p in out.iterdir()}
    r = invoke("fuse", "sample_logs/copter_short.bin", "-o", out, "--no-plots", "--format", "parquet",
               "--model", "loop3")
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["calibrated.toml", "covariance.parquet",
                                                     "fused.parquet", "gains.parquet",
                                                     "summary.json"]


def test_fuse_output_path_blocked_by_a_file_is_usage_error(tmp_path):
    f = tmp_path / "afile"
    f.write_text("keep me")
    assert_one_error(invoke("fuse", "sample_logs/copter_short.bin", "-o", f / "sub"), 2)
    assert f.read_text() == "keep me"


def test_batch_checks_the_junit_path_before_running(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    r = invoke("batch", "sample_logs/copter_short.bin", "-o", tmp_path / "res", "--junit", f / "j.xml")
    assert_one_error(r, 2, "is a file")
    assert not (tmp_path / "res").exists()      # nothing was run


def test_atomic_writes_have_ordinary_permissions(tmp_path):
    import os
    import stat

    from baroins_cli.io.atomic import write_text

    p = tmp_path / "x.txt"
    write_text(p, "hello")
    old = os.umask(0o022)
    os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~old
