"""Outputs an analyst can use as they are -- one datum (alt_*_amsl_m), a UTC
column, the CLI conventions (-o/--output, --input-format, --json, -q, -v, config show,
progress), the Python API (fuse/fit/read_log, to_dataframe/write/plot).

Known answers: the simulator's boot time (2026-01-01T00:00:00Z, its writers' constant) and
home altitude (488 m AMSL), GPS time by its definition (epoch 1980-01-06, 18 leap seconds
since 2017), the canonical CSV formatter (Python's own formatting) for the text column.
"""
from __future__ import annotations

import inspect
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli

REPO = Path(__file__).resolve().parents[1]
DESIGN_COLUMNS = ["time_s", "alt_fused_m", "alt_fused_std_m", "alt_filtered_m",
                  "alt_filtered_std_m", "vz_fused_mps", "alt_baro_m", "alt_ins_free_m",
                  "innovation_m", "nis", "alt_ref_m", "alt_truth_m"]
BOOT_UNIX_S = 1767225600.0      # 2026-01-01T00:00:00Z, the simulated boot
HOME_AMSL_M = 488.0


def iso(unix_s) -> list[str]:
    """A second implementation of the UTC strings (datetime, not numpy)."""
    from datetime import datetime, timezone

    out = []
    for u in np.atleast_1d(unix_s):
        ms = int(round(float(u) * 1000))
        d = datetime.fromtimestamp(ms // 1000, tz=timezone.utc)
        out.append(d.strftime("%Y-%m-%dT%H:%M:%S") + f".{ms % 1000:03d}Z")
    return out


@pytest.fixture(scope="module")
def sim_logs(tmp_path_factory):
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    d = tmp_path_factory.mktemp("sim15")
    r = simulate("copter", duration_s=90, seed=15)
    write_sim(r, d / "f.bin")
    write_sim(r, d / "f.ulg")
    write_sim(r, d / "f.csv")
    return d


@pytest.fixture(scope="module")
def fused_bin(sim_logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("out15")
    res = CliRunner().invoke(cli, ["fuse", str(sim_logs / "f.bin"), "-o", str(out / "o"),
                                   "--report", "--json"])
    assert res.exit_code == 0, res.output
    return out / "o", res


# --------------------------------------------------------------------------- GPS time
def test_gps_time_to_utc_known_answers():
    from baroins_cli.io.gpstime import gps_leap_s, gps_to_unix_s

    # 2026-01-01T00:00:00Z: GPS seconds 1767225600 - 315964800 + 18 = week 2399, tow 345618 s
    assert float(gps_to_unix_s(2399, 345618000.0)) == BOOT_UNIX_S
    assert gps_leap_s(BOOT_UNIX_S) == 18
    assert gps_leap_s(1451606400.0) == 17          # 2016-01-01
    assert gps_leap_s(1356998400.0) == 16          # 2013-01-01


def test_text_column_csv_matches_python_formatting():
    from baroins_cli.report.csvfast import format_csv, format_value

    rng = np.random.default_rng(15)
    t = np.cumsum(rng.uniform(0.01, 0.1, 50))
    y = rng.normal(0, 100, 50)
    y[[3, 7]] = np.nan
    txt = np.array(iso(BOOT_UNIX_S + t))
    got = format_csv({"time_s": t, "y_m": y, "time_utc": txt}).decode()
    want = "time_s,y_m,time_utc\n" + "".join(
        f"{format_value(a, True)},{format_value(b)},{c}\n" for a, b, c in zip(t, y, txt))
    assert got == want
    # text columns anywhere, of any width (a status word between float columns)
    st = np.array(["ok", "rejected", "gap", "reanchored", "ok"] * 10)
    got = format_csv({"time_s": t, "status": st, "y_m": y, "time_utc": txt}).decode()
    want = "time_s,status,y_m,time_utc\n" + "".join(
        f"{format_value(a, True)},{w},{format_value(b)},{c}\n" for a, w, b, c in zip(t, st, y, txt))
    assert got == want
    assert format_csv({"status": st[:3]}).decode() == "status\nok\nrejected\ngap\n"
    # datetime64 columns are printed as ISO 8601 UTC by the compiled formatter: against
    # Python's datetime over 1970-2199, leap days and century years included
    ms = np.r_[rng.integers(0, 7258118400000, 2000), 951782400000, 951868799999, 4107542400000,
               0, 68169599999]
    dt = ms.astype("datetime64[ms]")
    got = format_csv({"time_utc": dt}).decode().splitlines()[1:]
    assert got == iso(ms / 1e3)


# --------------------------------------------------------------------------- one datum
def test_fused_csv_has_amsl_and_utc_columns(fused_bin):
    out, _ = fused_bin
    df = pd.read_csv(out / "fused.csv")
    cols = list(df.columns)
    assert [c for c in cols if c in DESIGN_COLUMNS] == DESIGN_COLUMNS       # kept, in order
    assert cols[-3:] == ["alt_fused_amsl_m", "alt_filtered_amsl_m", "time_utc"]
    s = json.loads((out / "summary.json").read_text())
    off = s["datum"]["baro_to_amsl_m"]
    # one datum (docs/references.md): against the best AMSL target, the simulator's truth, the same
    # offset and sign as the scores', and no mean error of the AMSL column against it
    assert s["datum"]["source"] == "SIM" and s["datum"]["against"] == "truth"
    assert s["scores"]["datum_offset_m"] == off
    assert s["datum"]["std_m"] > 0
    np.testing.assert_allclose(df.alt_fused_m + off, df.alt_fused_amsl_m, atol=1e-6)
    m = df.alt_truth_m.notna()
    assert abs(np.mean(df.alt_fused_amsl_m[m] - df.alt_truth_m[m])) < 1e-6
    np.testing.assert_allclose(df.alt_fused_amsl_m - df.alt_fused_m, off, atol=1e-6)
    np.testing.assert_allclose(df.alt_filtered_amsl_m - df.alt_filtered_m, off, atol=1e-6)
    # on the truth's datum: the baro datum sits ~488 m away, the AMSL columns within metres
    assert abs(np.median(df.alt_fused_m - df.alt_truth_m) + HOME_AMSL_M) < 5
    assert abs(np.median(df.alt_fused_amsl_m - df.alt_truth_m)) < 2.0
    assert abs(np.nanmedian(df.alt_fused_amsl_m - df.alt_ref_m)) < 2.0
    # UTC: the simulated boot + the log clock, to the millisecond
    assert list(df.time_utc) == iso(BOOT_UNIX_S + df.time_s.to_numpy())
    assert s["clock"]["utc_offset_s"] == pytest.approx(BOOT_UNIX_S, abs=1e-3)
    assert s["clock"]["start_utc"] == iso(BOOT_UNIX_S + df.time_s.iloc[0])[0]


def test_json_is_summary_json_and_report_written(fused_bin):
    out, res = fused_bin
    assert json.loads(res.stdout) == json.loads((out / "summary.json").read_text())
    html = (out / "report.html").read_text()
    # the interactive figures (Bokeh, inlined), not the PNGs beside it; nothing loaded from
    # a network (bokeh.min.js holds URLs in its code, none is a src or href of the page)
    assert html.count('id="bk-seg-1"') == 1 and "<img class=\"fig\"" not in html
    import re
    page = re.sub(r"<script>.*?</script>", "", html, flags=re.S)     # the page, not the code
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)


def test_ulog_utc_and_csv_without_gps_time(sim_logs, tmp_path):
    from baroins_cli.pipeline.fuse import fuse

    run = fuse(sim_logs / "f.ulg")
    assert run.summary["clock"]["utc_offset_s"] == pytest.approx(BOOT_UNIX_S, abs=1e-3)
    df = run.to_dataframe()
    assert str(df.time_utc.dt.tz) == "UTC"
    unix = (df.time_utc - pd.Timestamp("1970-01-01", tz="UTC")).dt.total_seconds()
    np.testing.assert_allclose(unix.to_numpy() - df.time_s,
                               BOOT_UNIX_S, atol=1e-3)
    run = fuse(sim_logs / "f.csv")
    assert "clock" not in run.summary                    # a CSV has no GPS time
    assert "time_utc" not in run.to_dataframe()
    assert run.summary["datum"]["baro_to_amsl_m"] is not None   # it has a reference


def test_no_absolute_altitude_no_amsl_columns(tmp_path):
    from baroins_cli.pipeline.fuse import fuse

    src = pd.read_csv(REPO / "sample_logs" / "copter_canonical.csv")
    src = src.drop(columns=[c for c in ("ref_alt_m", "pressure_pa", "truth_alt_m", "truth_vz_mps") if c in src])
    src.to_csv(tmp_path / "noref.csv", index=False)
    run = fuse(tmp_path / "noref.csv")
    assert run.summary["datum"] == {**run.summary["datum"], "baro_to_amsl_m": None,
                                    "source": "none", "columns": []}
    assert not any(c.endswith("_amsl_m") for c in run.to_dataframe())


# --------------------------------------------------------------------------- CLI conventions
def test_output_spellings_quiet_and_input_format(sim_logs, tmp_path):
    r = CliRunner()
    log = str(sim_logs / "f.bin")
    a = r.invoke(cli, ["fuse", log, "--out", str(tmp_path / "a"), "--no-plots", "-q"])
    assert a.exit_code == 0 and a.stdout == "" and a.stderr == ""
    b = r.invoke(cli, ["fuse", log, "--output", str(tmp_path / "b"), "--no-plots",
                       "--input-format", "dataflash"])
    assert b.exit_code == 0, b.output
    assert b.stdout.splitlines()[-1] == f"wrote {tmp_path / 'b'}"
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["input"]["format"] == "dataflash"
    for cmd in (["fuse", log, "-o", str(tmp_path / "c")], ["inspect", log], ["fit", log]):
        c = r.invoke(cli, cmd + ["--input-format", "ulog"])
        assert c.exit_code == 3, (cmd, c.output)
        assert c.stderr.startswith("Error: ") and "Traceback" not in c.output
        assert len(c.stderr.strip().splitlines()) == 1
    c = r.invoke(cli, ["inspect", log, "--input-format", "pdf"])
    assert c.exit_code == 2 and "'pdf' is not one of" in c.stderr


def test_inspect_input_format_forces_the_reader(sim_logs, tmp_path):
    # a DataFlash log under a misleading name: detection goes by the content; forcing works too
    p = tmp_path / "flight.csv"
    shutil.copy(sim_logs / "f.bin", p)
    res = CliRunner().invoke(cli, ["inspect", str(p), "--input-format", "dataflash", "--json", "-q"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["format"] == "dataflash"
    o = CliRunner().invoke(cli, ["inspect", str(p), "--json", "-o", str(tmp_path / "i.json")])
    assert o.exit_code == 0 and o.stdout == "" and o.stderr == f"wrote {tmp_path / 'i.json'}\n"
    assert json.loads((tmp_path / "i.json").read_text()) == json.loads(res.stdout)


def test_notes_behind_verbose_and_compare_prints_every_model(tmp_path):
    r = CliRunner()
    log = str(REPO / "sample_logs" / "copter_short.bin")
    a = r.invoke(cli, ["fuse", log, "-o", str(tmp_path / "a"), "--no-plots", "--compare"])
    assert a.exit_code == 0, a.output
    assert "note:" not in a.stderr
    lines = a.stdout.splitlines()
    assert lines[0].startswith("paper+bias (smoothed): ")
    assert lines[1].startswith("  compare paper (smoothed): ") and "RMS vs truth" in lines[1]
    assert lines[2].startswith("  compare loop3: ")
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    for ln, m in ((lines[1], "paper"), (lines[2], "loop3")):
        assert f"fused {s['compare'][m]['rms_m']['fused']:.3f} m" in ln
    v = r.invoke(cli, ["fuse", log, "-o", str(tmp_path / "b"), "--no-plots", "-v"])
    assert "note: 3 IMU samples outside the attitude coverage" in v.stderr


def test_fit_without_output_says_so(sim_logs):
    res = CliRunner().invoke(cli, ["fit", str(sim_logs / "f.bin")])
    assert res.exit_code == 0, res.output
    assert ("fit: no config written (give -o FILE.toml to write one for `baroins fuse -c`)"
            in res.stderr)
    notes = [w for w in json.loads(CliRunner().invoke(cli, ["fit", str(sim_logs / "f.bin"),
                                                            "--json"]).stdout)["notes"]]
    assert notes and all(f"warning: {n}" not in res.stdout for n in notes)     # behind -v
    v = CliRunner().invoke(cli, ["fit", str(sim_logs / "f.bin"), "-v"])
    assert all(f"warning: {n}" in v.stdout for n in notes)
    q = CliRunner().invoke(cli, ["fit", str(sim_logs / "f.bin"), "-q"])
    assert q.stdout == "" and q.stderr == ""


def test_config_show_every_default_and_file(tmp_path):
    import tomllib

    from baroins_cli.config import IDENTIFIED_KEYS, SCHEMA, load_config

    r = CliRunner()
    res = r.invoke(cli, ["config", "show"])
    assert res.exit_code == 0, res.output
    shown = tomllib.loads(res.stdout)
    base = load_config()
    for sec, keys in SCHEMA.items():
        for k in keys:
            if base[sec][k] is None:
                assert f"# {k} =   # unset:" in res.stdout
            elif (sec, k) in IDENTIFIED_KEYS:    # fuse identifies it: shown commented out
                assert k not in shown[sec]
                assert f"# {k} = " in res.stdout and "identified from the log" in res.stdout
            else:
                assert shown[sec][k] == base[sec][k], (sec, k)
    # written back and read with -c: the same config, and nothing held that fuse identifies
    (tmp_path / "all.toml").write_text(res.stdout)
    assert load_config(tmp_path / "all.toml") == base
    assert not set(IDENTIFIED_KEYS) & load_config(tmp_path / "all.toml").user_set
    p = r.invoke(cli, ["config", "show", "-c", str(REPO / "configs" / "paper.toml")])
    assert f"sigma2_m2 = 100.0  # variance of the correlated baro error, m^2 (from " in p.stdout
    j = r.invoke(cli, ["config", "show", "-c", str(REPO / "configs" / "paper.toml"), "--json"])
    assert json.loads(j.stdout) == json.loads(json.dumps(load_config(REPO / "configs" / "paper.toml").to_dict()))
    bad = r.invoke(cli, ["config", "show", "-c", str(tmp_path / "missing.toml")])
    assert bad.exit_code == 2 and bad.stderr.startswith("Error: ")


def test_simulate_json_and_quiet(tmp_path):
    r = CliRunner()
    res = r.invoke(cli, ["simulate", "-o", str(tmp_path / "s.csv"), "--duration", "80", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["duration_s"] == 80 and d["wrote"][0] == str(tmp_path / "s.csv")
    q = r.invoke(cli, ["simulate", "-o", str(tmp_path / "t.csv"), "--duration", "80", "-q"])
    assert q.exit_code == 0 and q.stdout == "" and (tmp_path / "t.csv").is_file()


def test_progress_after_two_seconds_and_compile_note(monkeypatch, capsys):
    import time

    from baroins_cli.commands import _common

    with _common.Progress("fuse", "x.bin", after_s=0.05, every_s=0.05, compile_note=False,
                          tty=True):
        time.sleep(0.2)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "fuse: working on x.bin ..."
    assert err[1].startswith("fuse: still working on x.bin (")
    assert err[-1].startswith("fuse: done in ")
    with _common.Progress("fuse", "x.bin", after_s=5, compile_note=False, tty=True):
        pass                                   # a quick run says nothing
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(_common, "kernels_compiled", lambda: False)
    with _common.Progress("fuse", "x.bin", after_s=5, tty=True):
        pass
    assert capsys.readouterr().err.startswith("fuse: compiling filter kernels, once")
    with _common.Progress("fuse", "x.bin", after_s=0.01, tty=False):     # a script's stderr
        time.sleep(0.05)
    assert capsys.readouterr().err == ""
    monkeypatch.setenv("BAROINS_PROGRESS", "1")                          # asked for (CI logs)
    assert _common.stderr_is_terminal()
    monkeypatch.setenv("BAROINS_PROGRESS", "0")
    assert not _common.stderr_is_terminal()
    with _common.Progress("fuse", "x.bin", after_s=0.01, quiet=True, tty=True):
        time.sleep(0.05)
    assert capsys.readouterr().err == ""


def test_shell_completion_script():
    res = CliRunner().invoke(cli, [], env={"_BAROINS_COMPLETE": "bash_source"}, prog_name="baroins")
    assert "_baroins_completion()" in res.stdout


# --------------------------------------------------------------------------- Python API
def test_api_signatures_docstrings_and_run_methods(sim_logs, tmp_path):
    import baroins_cli as bi

    for name in ("fuse", "fit", "read_log"):
        assert name in bi.__all__
        f = getattr(bi, name)
        sig = inspect.signature(f)
        assert "args" not in sig.parameters and "kwargs" not in sig.parameters
        doc = inspect.getdoc(f)
        for part in ("Parameters\n----------", "Returns\n-------", "Examples\n--------"):
            assert part in doc, (name, part)
    assert list(inspect.signature(bi.fuse).parameters)[:2] == ["log", "config"]
    assert "input_format" in inspect.signature(bi.fit).parameters
    run = bi.fuse(sim_logs / "f.bin", model="paper")
    df = run.to_dataframe()
    names = run.write(tmp_path / "w", plots=False)
    assert "fused.csv" in names and (tmp_path / "w" / "summary.json").is_file()
    csv = pd.read_csv(tmp_path / "w" / "fused.csv")
    assert list(csv.columns) == list(df.columns)
    for c in csv.columns:
        if c == "status":
            assert (csv[c] == df[c]).all()
        elif c != "time_utc":
            np.testing.assert_allclose(csv[c], df[c], rtol=1e-11, atol=1e-9)
    fig = run.plot(tmp_path / "a.png")
    assert len(fig.axes) == 4 and (tmp_path / "a.png").stat().st_size > 10000
    fs = bi.read_log(sim_logs / "f.bin")
    assert fs.format == "dataflash" and fs.meta["utc_offset_s"] == pytest.approx(BOOT_UNIX_S, abs=1e-3)


def test_readme_notebook_example_runs(tmp_path, monkeypatch):
    """The README's Python example, run as it is (from the repository root)."""
    text = (REPO / "README.md").read_text()
    start = text.index("<!-- api-example -->")
    block = text[start:].split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sample_logs").symlink_to(REPO / "sample_logs")
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    assert (tmp_path / "out" / "notebook" / "fused.csv").is_file()
    assert "alt_fused_amsl_m" in ns["df"]


def test_batch_json_and_input_format(sim_logs, tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(sim_logs / "f.csv", logs / "f.csv")
    r = CliRunner()
    ok = r.invoke(cli, ["batch", str(logs), "-o", str(tmp_path / "a"), "--json", "-q", "--jobs", "1",
                        "--input-format", "csv"])
    assert ok.exit_code == 0, ok.output
    doc = json.loads(ok.stdout)
    assert doc == json.loads((tmp_path / "a" / "summary.json").read_text())
    assert doc["counts"]["ok"] == 1 and doc["logs"][0]["format"] == "csv"
    assert (tmp_path / "a" / "index.html").is_file()
    assert (tmp_path / "a" / doc["logs"][0]["output"] / "report.html").is_file()
    bad = r.invoke(cli, ["batch", str(logs), "-o", str(tmp_path / "b"), "--json", "-q",
                         "--jobs", "1", "--input-format", "ulog"])
    assert bad.exit_code == 3
    assert json.loads(bad.stdout)["counts"]["error"] == 1


def test_report_shows_calibration_and_warnings_when_summary_has_them(fused_bin, tmp_path):
    """The lead's self-calibrating fuse adds summary["calibration"] and ["warnings"]: the
    report shows them when present (optional keys) and says so when absent."""
    from baroins_cli.report.html import report_html

    out, _ = fused_bin
    s = json.loads((out / "summary.json").read_text())
    ident = s["calibration"]["identified"]
    html0 = report_html(s, tmp_path)
    assert ident and f"{len(ident)} parameter(s) identified from the log itself" in html0
    for k in ident:
        assert f"<tr><th>{k}</th>" in html0 and "identified" in html0
    plain = report_html({**s, "calibration": {"mode": "off", "identified": [], "parameters": {}},
                         "warnings": []}, tmp_path)
    assert "No parameters were identified from this log" in plain and "<h2>Warnings</h2>\n<p class=\"muted\">None.</p>" in plain
    s["calibration"] = {"accelerometer.psd_m2_per_s3": {"value": 0.0123, "ci95": [0.01, 0.015],
                                                        "determined": True}}
    s["warnings"] = ["baro updates rejected for 12.0 s after 301 s: accelerometer fault?",
                     {"message": "the INS was re-anchored to the baro 2 times"}]
    html = report_html(s, tmp_path)
    assert "<th>accelerometer.psd_m2_per_s3.value</th><td class=\"num\">0.012</td>" in html
    assert "<th>accelerometer.psd_m2_per_s3.ci95</th><td class=\"\">[0.0100, 0.0150]</td>" in html
    assert "<li>baro updates rejected for 12.0 s after 301 s: accelerometer fault?</li>" in html
    assert "<li>the INS was re-anchored to the baro 2 times</li>" in html


@pytest.mark.parametrize("name, year", [
    ("bin/ap_copter33dev_2014_pxf_gpsflight_218.BIN", 2014),      # GPS.Week/TimeMS era
    ("bin/ap_copter344rc1_pixhawk_nkf1_log0036.bin", 2016),       # Copter 3.4.4-rc1: 2016-17
    ("bin/ap_copter367_chibios_dualbaro_log0041.bin", 2019),      # Copter 3.6.7: 2019
])
def test_real_logs_utc_from_gps_time(real_logs, name, year):
    from baroins_cli.io import read_log
    from baroins_cli.report.datum import iso_utc

    fs = read_log(real_logs / name)
    off = fs.meta["utc_offset_s"]
    assert iso_utc([off])[0].startswith(str(year))


def test_parquet_keeps_utc_as_a_timestamp(sim_logs, tmp_path):
    pytest.importorskip("pyarrow")
    from baroins_cli.pipeline.fuse import fuse

    run = fuse(sim_logs / "f.bin")
    run.write(tmp_path / "p", fmt="parquet", plots=False)
    df = pd.read_parquet(tmp_path / "p" / "fused.parquet")
    assert str(df.time_utc.dtype).startswith("datetime64") and str(df.time_utc.dt.tz) == "UTC"
    unix = (df.time_utc - pd.Timestamp("1970-01-01", tz="UTC")).dt.total_seconds()
    np.testing.assert_allclose(unix - df.time_s, BOOT_UNIX_S, atol=1e-3)
    assert list(df.columns) == list(run.to_dataframe().columns)
