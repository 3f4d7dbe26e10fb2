"""batch runner, discovery, cache, summary and JUnit, driven by the small real CSV pipeline of
test_batch_helpers (independent of run_fuse; the end-to-end tests are in test_batch_e2e.py)."""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from baroins_cli.batch.cache import read_manifest
from baroins_cli.batch.discovery import discover_logs, output_name
from baroins_cli.batch.runner import run_batch
from baroins_cli.batch.summary import Checks
from baroins_cli.config import load_config
from baroins_cli.errors import UsageError

from test_batch_helpers import csv_pipeline, make_csv_log


def _tree(root: Path) -> Path:
    """Small mixed tree: 4 good logs, a noisy one, damaged/unusable ones, side files."""
    for i in range(4):
        make_csv_log(root / "fleet" / f"f{i}.csv", seed=i, duration_s=20)
    make_csv_log(root / "noisy" / "n0.csv", seed=50, duration_s=20, baro_noise_m=3.0)
    # damaged but usable: cut mid-line
    good = make_csv_log(root / "noisy" / "cut.csv", seed=7, duration_s=20).read_bytes()
    (root / "noisy" / "cut.csv").write_bytes(good[: len(good) * 2 // 3 + 5])
    (root / "bad").mkdir()
    (root / "bad" / "empty.BIN").write_bytes(b"")
    (root / "bad" / "junk.ulg").write_bytes(bytes(range(256)) * 8)
    (root / "bad" / "nobaro.csv").write_text("time_s,ref_alt_m\n0,1\n1,2\n")
    (root / "bad" / "flight.truth.csv").write_text("time_s,alt_m\n0,1\n")   # side file: skipped
    (root / "bad" / "notes.txt").write_text("not a log")                    # skipped
    (root / "old_result").mkdir()
    (root / "old_result" / "fused.csv").write_text("time_s\n")               # our output: skipped
    (root / "old_result" / "x.csv").write_text("time_s\n")
    return root


def test_discovery_files_folders_globs_and_names(tmp_path):
    root = _tree(tmp_path / "logs")
    out = root / "results"
    out.mkdir()
    (out / "inside.csv").write_text("time_s\n")                             # inside OUTDIR
    e = discover_logs([root], outdir=out)
    rels = [x.rel for x in e]
    assert rels == sorted(rels)
    assert {Path(r).name for r in rels} == {"f0.csv", "f1.csv", "f2.csv", "f3.csv", "n0.csv",
                                            "cut.csv", "empty.BIN", "junk.ulg", "nobaro.csv"}
    # same file through a folder, a glob and directly: one entry
    e2 = discover_logs([root / "fleet", str(root / "fleet" / "*.csv"), root / "fleet" / "f0.csv"])
    assert len(e2) == 4
    # same base name in two folders: distinct, stable names
    make_csv_log(tmp_path / "x" / "f0.csv", seed=1, duration_s=5)
    names = {x.name for x in discover_logs([root / "fleet" / "f0.csv", tmp_path / "x" / "f0.csv"])}
    assert len(names) == 2
    assert output_name("/a/fleet/f0.csv") == output_name("/a/fleet/f0.csv")
    assert output_name("/a/fleet/f0.csv").startswith("fleet__f0.csv-")
    assert output_name("/a/fleet/f0.csv") != output_name("/b/fleet/f0.csv")
    assert {x.name for x in e2} == {x.name for x in e if "fleet" in x.rel}
    with pytest.raises(UsageError, match="does not exist"):
        discover_logs([tmp_path / "nope"])
    with pytest.raises(UsageError, match="matches no file"):
        discover_logs([str(tmp_path / "*.tlog")])


def test_mixed_batch_statuses_exit_code_junit(tmp_path):
    from junitparser import JUnitXml
    from junitparser import Error as JError, Failure as JFailure

    root = _tree(tmp_path / "logs")
    (root / "bad" / "killme.csv").write_text("time_s,baro_alt_m\n0,1\n")     # kills its worker
    out = tmp_path / "out"
    checks = Checks(max_rms_m=0.6)
    res = run_batch([root], out, jobs=2, pipeline=csv_pipeline, checks=checks,
                    junit=tmp_path / "j.xml", progress=False)
    by = {Path(r["path"]).name: r for r in res.rows}
    assert len(by) == 10
    for n in ("f0.csv", "f1.csv", "f2.csv", "f3.csv", "cut.csv"):
        assert by[n]["status"] == "ok", by[n]
        assert by[n]["rms_fused_m"] < 0.6
        assert (out / by[n]["output"] / "fused.csv").exists()
        assert read_manifest(out / by[n]["output"])["input_sha256"] == by[n]["input_sha256"]
    assert by["n0.csv"]["status"] == "failed-check" and "max_rms_m" in by["n0.csv"]["failed_checks"]
    assert "is empty" in by["empty.BIN"]["error"]
    assert "not a recognised log format" in by["junk.ulg"]["error"] or "ULog" in by["junk.ulg"]["error"]
    assert "no barometer" in by["nobaro.csv"]["error"]
    assert "killed by SIGKILL" in by["killme.csv"]["error"]
    for n in ("empty.BIN", "junk.ulg", "nobaro.csv", "killme.csv"):
        assert by[n]["status"] == "error" and by[n]["exit_code"] == 3
    for n in ("empty.BIN", "junk.ulg", "nobaro.csv"):   # input errors: recorded, no outputs
        assert [p.name for p in (out / by[n]["output"]).iterdir()] == ["manifest.json"]
        assert read_manifest(out / by[n]["output"])["error"]["message"] == by[n]["error"]
    assert not (out / by["killme.csv"]["output"]).exists()   # a crash: nothing recorded
    assert res.exit_code == 3
    assert not [p for p in out.iterdir() if p.is_dir() and p.name.startswith(".")]          # no temp folders
    # summary files agree with the returned rows
    doc = json.loads((out / "summary.json").read_text())
    assert doc["counts"] == {"logs": 10, "ok": 5, "failed-check": 1, "error": 4, "not-run": 0,
                             "skipped": 0, "cached": 0}
    assert doc["exit_code"] == 3
    # a re-run retries only the crashed log; the input errors are remembered
    again = run_batch([root], out, jobs=2, pipeline=csv_pipeline, checks=checks, progress=False)
    assert [r["status"] for r in again.rows] == [r["status"] for r in res.rows]
    assert {Path(r["path"]).name for r in again.rows if not r["cached"]} == {"killme.csv"}
    import csv
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["status"] for r in rows] == [r["status"] for r in res.rows]
    f0 = next(r for r in rows if r["path"].endswith("f0.csv"))
    assert float(f0["rms_fused_m"]) == by["f0.csv"]["rms_fused_m"]        # repr round-trip
    # JUnit: parsed by junitparser, counts and per-case results
    xml = JUnitXml.fromfile(str(tmp_path / "j.xml"))
    suites = list(xml)
    assert sum(s.tests for s in suites) == 10
    assert sum(s.failures for s in suites) == 1 and sum(s.errors for s in suites) == 4
    cases = {(c.classname, c.name): c for s in suites for c in s}
    assert ("logs.fleet", "f0.csv") in cases and ("logs.bad", "killme.csv") in cases
    assert isinstance(cases[("logs.noisy", "n0.csv")].result[0], JFailure)
    assert isinstance(cases[("logs.bad", "nobaro.csv")].result[0], JError)
    assert "rms_fused_m" in cases[("logs.fleet", "f0.csv")].system_out


def test_exit_codes_0_and_1(tmp_path):
    make_csv_log(tmp_path / "l" / "a.csv", seed=1, duration_s=20)
    make_csv_log(tmp_path / "l" / "b.csv", seed=2, duration_s=20, baro_noise_m=3.0)
    ok = run_batch([tmp_path / "l" / "a.csv"], tmp_path / "o", jobs=1, pipeline=csv_pipeline,
                   progress=False)
    assert ok.exit_code == 0 and ok.rows[0]["status"] == "ok"
    cfg = load_config(overrides={"check": {"max_rms_m": 1.0}})
    res = run_batch([tmp_path / "l"], tmp_path / "o", cfg, jobs=1, pipeline=csv_pipeline,
                    progress=False)
    assert res.exit_code == 1
    assert [r["status"] for r in res.rows] == ["ok", "failed-check"]
    assert res.rows[0]["cached"] is True          # a.csv done by the first run, not redone


def test_rerun_skips_current_redoes_changed(tmp_path):
    logs = tmp_path / "l"
    for i in range(3):
        make_csv_log(logs / f"f{i}.csv", seed=i, duration_s=10)
    out = tmp_path / "o"
    r1 = run_batch([logs], out, jobs=2, pipeline=csv_pipeline, progress=False)
    mt = {r["output"]: (out / r["output"] / "manifest.json").stat().st_mtime_ns for r in r1.rows}
    # re-run: nothing redone; the numbers come back from the manifests unchanged
    r2 = run_batch([logs], out, jobs=2, pipeline=csv_pipeline, progress=False)
    assert all(r["cached"] for r in r2.rows)
    assert [r["rms_fused_m"] for r in r2.rows] == [r["rms_fused_m"] for r in r1.rows]
    assert mt == {r["output"]: (out / r["output"] / "manifest.json").stat().st_mtime_ns
                  for r in r2.rows}
    # a new threshold is re-evaluated without redoing anything
    r3 = run_batch([logs], out, jobs=2, pipeline=csv_pipeline, progress=False,
                   checks=Checks(max_rms_m=1e-3))
    assert all(r["cached"] and r["status"] == "failed-check" for r in r3.rows)
    # changed input content: only that log redone
    make_csv_log(logs / "f1.csv", seed=11, duration_s=10)
    r4 = run_batch([logs], out, jobs=2, pipeline=csv_pipeline, progress=False)
    assert [r["cached"] for r in r4.rows] == [True, False, True]
    # changed effective config: all redone; --force: all redone
    cfg = load_config(overrides={"baro_error": {"white_noise_std_m": 0.8}})
    r5 = run_batch([logs], out, cfg, jobs=2, pipeline=csv_pipeline, progress=False)
    assert not any(r["cached"] for r in r5.rows)
    assert r5.rows[0]["rms_fused_m"] != r1.rows[0]["rms_fused_m"]
    r6 = run_batch([logs], out, cfg, jobs=2, pipeline=csv_pipeline, progress=False, force=True)
    assert not any(r["cached"] for r in r6.rows)
    # a damaged output folder (a listed file truncated) is not current
    f = out / r6.rows[2]["output"] / "fused.csv"
    f.write_text(f.read_text()[:100])
    r7 = run_batch([logs], out, cfg, jobs=2, pipeline=csv_pipeline, progress=False)
    assert [r["cached"] for r in r7.rows] == [True, True, False]


def test_stale_temp_folder_and_missing_manifest_are_redone(tmp_path):
    logs = tmp_path / "l"
    make_csv_log(logs / "a.csv", seed=1, duration_s=10)
    out = tmp_path / "o"
    r1 = run_batch([logs], out, jobs=1, pipeline=csv_pipeline, progress=False)
    name = r1.rows[0]["output"]
    (out / name / "manifest.json").unlink()                # as if killed before the manifest
    (out / f".{name}.tmp-12345").mkdir()                  # as if killed mid-log
    (out / f".{name}.tmp-12345" / "fused.csv").write_text("half")
    r2 = run_batch([logs], out, jobs=1, pipeline=csv_pipeline, progress=False)
    assert r2.rows[0]["cached"] is False and r2.rows[0]["status"] == "ok"
    assert not [p for p in out.iterdir() if p.is_dir() and p.name.startswith(".")]
    assert (out / name / "fused.csv").read_bytes() == \
        (out / name / "fused.csv").read_bytes() and read_manifest(out / name) is not None


def test_fit_option_fills_fit_columns(tmp_path):
    make_csv_log(tmp_path / "l" / "a.csv", seed=3, duration_s=10, baro_noise_m=0.5)
    res = run_batch([tmp_path / "l"], tmp_path / "o", jobs=1, pipeline=csv_pipeline,
                    progress=False, fit=True)
    r = res.rows[0]
    assert r["status"] == "ok"
    # the test pipeline fits the white baro noise: about the simulated 0.5 m
    assert 0.4 < r["fit_white_noise_std_m"] < 0.6
    assert r["fit_sigma2_m2"] == pytest.approx(r["fit_white_noise_std_m"] ** 2)


def test_progress_plain_lines_when_not_a_terminal(tmp_path):
    import io
    make_csv_log(tmp_path / "l" / "a.csv", seed=1, duration_s=5)
    (tmp_path / "l" / "b.csv").write_text("time_s,ref_alt_m\n0,1\n")
    buf = io.StringIO()
    run_batch([tmp_path / "l"], tmp_path / "o", jobs=1, pipeline=csv_pipeline, stream=buf)
    lines = buf.getvalue().splitlines()
    assert lines[0] == "batch: 2 logs (0 current, skipped)"
    assert lines[1].startswith("[1/2] ok") and "a.csv" in lines[1]
    assert lines[2].startswith("[2/2] error") and "no barometer" in lines[2]
    assert "\r" not in buf.getvalue()
    tty = io.StringIO()
    run_batch([tmp_path / "l"], tmp_path / "o", jobs=1, pipeline=csv_pipeline, stream=tty, tty=True)
    assert "\r[" in tty.getvalue() and "2/2" in tty.getvalue()


def test_cli_usage_errors(tmp_path):
    from click.testing import CliRunner
    from baroins_cli.cli import cli

    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "missing"), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "does not exist" in r.output and "Traceback" not in r.output
    (tmp_path / "empty").mkdir()
    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "empty"), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "no logs found" in r.output
    make_csv_log(tmp_path / "l" / "a.csv", seed=1, duration_s=5)
    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "l"), "-o", str(tmp_path / "o"),
                                 "--max-rejected-share", "1.5"])
    assert r.exit_code == 2 and "between 0 and 1" in r.output



def test_unreachable_scheduler_is_one_line_usage_error():
    from baroins_cli.batch.dask_backend import connect

    with pytest.raises(UsageError) as ei:
        connect("tcp://127.0.0.1:9", timeout_s=0.5)      # nothing listens on the discard port
    msg = ei.value.message
    assert msg.startswith("cannot reach the Dask scheduler at tcp://127.0.0.1:9 (")
    assert "dask scheduler" in msg and "\n" not in msg


def test_second_batch_on_same_outdir_refused(tmp_path):
    from baroins_cli.batch.cache import OutdirLock

    make_csv_log(tmp_path / "l" / "a.csv", seed=1, duration_s=5)
    out = tmp_path / "o"
    out.mkdir()
    with OutdirLock(out):                       # as if another batch were running there
        with pytest.raises(UsageError, match="another baroins batch .* is writing to"):
            run_batch([tmp_path / "l"], out, jobs=1, pipeline=csv_pipeline, progress=False)
    assert run_batch([tmp_path / "l"], out, jobs=1, pipeline=csv_pipeline,
                     progress=False).exit_code == 0


def test_changed_truth_side_file_redoes_the_log(tmp_path):
    logs = tmp_path / "l"
    make_csv_log(logs / "a.csv", seed=1, duration_s=5)
    make_csv_log(logs / "b.csv", seed=2, duration_s=5)
    (logs / "a.truth.csv").write_text("time_s,alt_m\n0,1\n")
    out = tmp_path / "o"
    run_batch([logs], out, jobs=1, pipeline=csv_pipeline, progress=False)
    (logs / "a.truth.csv").write_text("time_s,alt_m\n0,2\n")
    r = run_batch([logs], out, jobs=1, pipeline=csv_pipeline, progress=False)
    assert [x["cached"] for x in r.rows] == [False, True]


def test_missing_dask_is_one_line_usage_error(tmp_path, monkeypatch):
    import sys
    from click.testing import CliRunner
    from baroins_cli.cli import cli

    monkeypatch.setitem(sys.modules, "distributed", None)      # as if not installed
    make_csv_log(tmp_path / "l" / "a.csv", seed=1, duration_s=5)
    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "l"), "-o", str(tmp_path / "o"),
                                 "--scheduler", "tcp://127.0.0.1:8786"])
    assert r.exit_code == 2
    assert r.output.strip().splitlines() == [(
        "Error: --scheduler needs Dask distributed, which is not installed; install it with: "
        "pip install 'baroins_cli[dask]'")]
    assert "Traceback" not in r.output
