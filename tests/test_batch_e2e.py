"""End to end: ``baroins batch`` with the real ``run_fuse`` over 50+ logs -- simulated flights
in every format, our own canonical CSV flights, damaged-but-usable and unusable files, and the
real dev set when present: every usable log processed, every unusable one reported with its
reason, the right exit code, JUnit XML accepted by junitparser.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

pytest.importorskip("baroins_cli.pipeline.fuse", reason="run_fuse not on this branch yet")

from click.testing import CliRunner  # noqa: E402

from baroins_cli.cli import cli  # noqa: E402

from test_batch_helpers import make_csv_log  # noqa: E402

def _have(mod: str) -> bool:
    import importlib.util
    return importlib.util.find_spec(mod) is not None


# ULog joins once its reader is on main (baroins_cli.io.ulog); until then .ulg files are
# expected to be reported as errors, not processed.
SIM_FORMATS = ("bin", "tlog", "csv") + (("ulg",) if _have("baroins_cli.io.ulog") else ())
SIM_SEEDS = range(1, 7)                       # 6 flights x 3-4 formats = 18-24 logs
N_OWN_CSV = 24 - 6 * (len(SIM_FORMATS) - 3)   # 50 logs without the real dev set


def _sim_tree(root: Path) -> dict[str, str]:
    """Write the logs; return {file name: expected status ('ok' | 'error')}."""
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    expect = {}
    sim = root / "sim"
    for seed in SIM_SEEDS:
        r = simulate("copter", duration_s=80, seed=seed, imu_rate_hz=50, att_rate_hz=25,
                     baro_rate_hz=10, truth_rate_hz=10, gps_rate_hz=5)
        for fmt in SIM_FORMATS:
            write_sim(r, sim / f"copter_s{seed}.{fmt}")        # + copter_sN.truth.csv
            expect[f"copter_s{seed}.{fmt}"] = "ok"
    for i in range(N_OWN_CSV):
        make_csv_log(root / "csv" / f"own{i:02d}.csv", seed=500 + i, duration_s=30, climb_m=5)
        expect[f"own{i:02d}.csv"] = "ok"
    dmg = root / "damaged"
    dmg.mkdir()
    b = (sim / "copter_s1.bin").read_bytes()
    (dmg / "cut_tail.bin").write_bytes(b[: int(len(b) * 0.7) + 3])   # cut mid-record
    (dmg / "junk_inside.bin").write_bytes(b[:len(b) // 2] + os.urandom(300) + b[len(b) // 2:])
    c = (root / "csv" / "own00.csv").read_bytes()
    cut = c.index(b"\n", len(c) * 3 // 4) + 1
    cut = c.index(b",", cut) + 4                 # cut mid-row, after its time and 3 more bytes
    (dmg / "cut_line.csv").write_bytes(c[:cut])
    expect.update({"cut_tail.bin": "ok", "junk_inside.bin": "ok", "cut_line.csv": "ok"})
    bad = root / "unusable"
    bad.mkdir()
    (bad / "empty.bin").write_bytes(b"")
    (bad / "random.tlog").write_bytes(bytes(range(256)) * 64)
    (bad / "text.ulg").write_text("this is not a log\n")
    (bad / "header_only.bin").write_bytes(b[:120])
    (bad / "no_baro.csv").write_text("time_s,acc_down_mps2,ref_alt_m\n" +
                                     "".join(f"{i * 0.02:.2f},-9.8,{i * 0.001:.3f}\n" for i in range(500)))
    (bad / "header_only.csv").write_text("time_s,acc_down_mps2,baro_alt_m,ref_alt_m\n")
    for n in ("empty.bin", "random.tlog", "text.ulg", "header_only.bin", "no_baro.csv",
              "header_only.csv"):
        expect[n] = "error"
    return expect


@pytest.fixture(scope="module")
def e2e(tmp_path_factory, request):
    root = tmp_path_factory.mktemp("e2e")
    logs = root / "logs"
    expect = _sim_tree(logs)
    paths = [str(logs)]
    from conftest import real_logs_dir
    real = real_logs_dir()
    if real is not None:
        paths.append(str(real))
    out = root / "out"
    junit = root / "junit.xml"
    res = CliRunner().invoke(cli, ["batch", *paths, "-o", str(out), "--junit", str(junit),
                                   "--jobs", "2"])
    doc = json.loads((out / "summary.json").read_text())
    return {"root": root, "out": out, "junit": junit, "res": res, "doc": doc, "expect": expect,
            "real": real, "paths": paths}


def _rows(e2e):
    return {Path(r["path"]).name: r for r in e2e["doc"]["logs"]}


def test_every_usable_log_processed_every_unusable_reported(e2e):
    rows = _rows(e2e)
    assert len(rows) >= (50 if e2e["real"] is None else 62)
    for name, want in e2e["expect"].items():
        r = rows[name]
        assert r["status"] == want, (name, r["error"])
        if want == "ok":
            assert r["rms_fused_m"] is not None and r["mean_nis"] is not None, name
            assert (e2e["out"] / r["output"] / "fused.csv").stat().st_size > 0
        else:
            assert r["exit_code"] == 3 and r["error"] and "\n" not in r["error"], name
            assert "internal error" not in r["error"], (name, r["error"])
    # simulated flights are scored against their truth, our CSVs against their reference
    assert rows["copter_s1.bin"]["scored_against"] == "truth"
    assert rows["own00.csv"]["scored_against"] == "reference"
    assert "empty" in rows["empty.bin"]["error"]
    assert "baro" in rows["no_baro.csv"]["error"].lower()


def test_real_dev_set(e2e):
    if e2e["real"] is None:
        pytest.skip("real dev-set logs not present")
    rows = _rows(e2e)
    real_names = [p.name for p in Path(e2e["real"]).rglob("*")
                  if p.is_file() and p.suffix.lower() in (".bin", ".tlog", ".ulg", ".csv")]
    # 12 logs, the six SITL logs with simulator truth in truth/, and realtruth/: four real PX4
    # flights under motion capture and a real board at rest
    assert len(real_names) == 23
    assert sum(1 for p in Path(e2e["real"]).rglob("*") if p.parent.name == "truth"
               and p.suffix.lower() == ".bin") == 6
    realtruth = [p.name for p in Path(e2e["real"]).rglob("*") if p.parent.name == "realtruth"
                 and p.suffix.lower() in (".bin", ".ulg")]
    assert len(realtruth) == 5
    for n in realtruth:        # real hardware: every one fused
        assert rows[n]["status"] == "ok", rows[n]
    for n in real_names:
        r = rows[n]
        if n.endswith(".ulg") and not _have("baroins_cli.io.ulog"):
            assert r["status"] == "error" and "baroins_cli.io.ulog" in r["error"]   # reader not landed
            continue
        assert r["status"] in ("ok", "error"), r
        if r["status"] == "error":        # a reason a user can act on, not a crash
            assert r["error"] and "\n" not in r["error"] and "internal error" not in r["error"], r
    nobaro = rows["ap_plane312beta_2014_pxf_nobaro_329.BIN"]
    assert nobaro["status"] == "error" and "baro" in nobaro["error"].lower()
    for n in ("sitl_copter47dev_simtruth_climb9m_00000009.BIN",
              "sitl_plane47dev_simtruth_climb70m_00000012.BIN"):
        assert rows[n]["status"] == "ok" and rows[n]["scored_against"] == "truth", rows[n]


def test_exit_code_summary_and_junit(e2e):
    from junitparser import Error, Failure, JUnitXml

    res, doc = e2e["res"], e2e["doc"]
    assert res.exit_code == 3, res.output            # unusable logs present
    assert doc["exit_code"] == 3 and doc["interrupted"] is None
    n = doc["counts"]["logs"]
    assert doc["counts"]["ok"] + doc["counts"]["error"] == n
    xml = JUnitXml.fromfile(str(e2e["junit"]))
    cases = [c for s in xml for c in s]
    assert len(cases) == n == sum(s.tests for s in xml)
    assert sum(s.errors for s in xml) == doc["counts"]["error"]
    assert sum(s.failures for s in xml) == 0
    errs = {c.name for c in cases if c.result and isinstance(c.result[0], Error)}
    assert errs == {Path(r["path"]).name for r in doc["logs"] if r["status"] == "error"}
    assert not any(c.result and isinstance(c.result[0], Failure) for c in cases)
    byname = {c.name: c for c in cases}
    assert byname["copter_s2.tlog"].classname == "logs.sim"
    assert "rms_fused_m = " in byname["copter_s2.tlog"].system_out
    assert "summary in" in res.output                 # the closing line on stderr


def test_rerun_with_threshold_reevaluates_without_redoing(e2e):
    """--max-rms on a re-run: nothing redone, failed-check exactly where fused RMS > M."""
    rows = [r for r in e2e["doc"]["logs"] if r["status"] == "ok"]
    rms = sorted(r["rms_fused_m"] for r in rows if r["rms_fused_m"] is not None)
    m = rms[len(rms) // 2]                           # the median: about half fail
    res = CliRunner().invoke(cli, ["batch", *e2e["paths"], "-o", str(e2e["out"]),
                                   "--max-rms", repr(m), "-q"])
    doc = json.loads((e2e["out"] / "summary.json").read_text())
    assert res.exit_code == 3                         # errors still take precedence over 1
    for r in doc["logs"]:
        if r["status"] in ("ok", "failed-check"):
            assert r["cached"] is True, r["path"]
            assert (r["status"] == "failed-check") == (r["rms_fused_m"] is not None
                                                       and r["rms_fused_m"] > m), r
    assert doc["counts"]["failed-check"] >= 1


def test_fit_option_with_real_fit(tmp_path):
    """--fit runs the real run_fit next to run_fuse: fit.toml that load_config accepts, the
    fitted numbers in the summary, and a log fit cannot use reported as the failed check
    'fit: ...' with fuse's results kept."""
    pytest.importorskip("baroins_cli.pipeline.fit", reason="run_fit not on this branch yet")
    from baroins_cli.config import load_config
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    logs = tmp_path / "logs"
    # 300 s: twelve correlation times of the baro error (beta 0.04), so that fit's default
    # state-space method determines sigma2, beta and omega (a 120-s log leaves them out)
    write_sim(simulate("copter", duration_s=300, seed=11, baro_sigma_m=2.0, baro_white_m=0.5),
              logs / "fit_me.bin")
    make_csv_log(logs / "noref.csv", seed=12, duration_s=30, with_ref=False)
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["batch", str(logs), "-o", str(out), "--fit", "--jobs", "2"])
    doc = json.loads((out / "summary.json").read_text())
    rows = {Path(r["path"]).name: r for r in doc["logs"]}
    ok = rows["fit_me.bin"]
    assert ok["status"] == "ok", ok["error"]
    assert ok["fit_sigma2_m2"] > 0 and ok["fit_beta_per_s"] > 0 and ok["fit_white_noise_std_m"] > 0
    cfg = load_config(out / ok["output"] / "fit.toml")          # the written config is valid
    assert cfg["baro_error"]["sigma2_m2"] == pytest.approx(ok["fit_sigma2_m2"])
    # a failed fit never discards fuse's results: its own failed check, fuse's numbers kept
    bad = rows["noref.csv"]
    assert bad["status"] == "failed-check", bad
    assert bad["failed_checks"].startswith("fit: ") and "no reference altitude" in bad["failed_checks"]
    assert bad["updates"] > 0 and bad["mean_nis"] is not None
    assert (out / bad["output"] / "fused.csv").is_file()
    assert (out / bad["output"] / "summary.json").is_file()
    assert json.loads((out / bad["output"] / "fit.json").read_text())["error"]["exit_code"] == 3
    assert res.exit_code == 1
