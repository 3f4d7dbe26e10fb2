"""Identical batch results with --jobs 1, --jobs 2 and a real Dask LocalCluster (no mocks).

Runs the real ``run_fuse`` once it is importable (baroins_cli.pipeline.fuse on main), else the
small real CSV pipeline of test_batch_helpers.  Compared: every output file of every log
byte for byte (except manifest.json and summary.json, which hold timings), summary.json
numerically except ``timing_s``, and the batch summary rows except the timing fields.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from baroins_cli.batch.runner import run_batch
from baroins_cli.batch.summary import TIMING_FIELDS

from test_batch_helpers import csv_pipeline, make_csv_log


def pipeline_under_test():
    try:
        import baroins_cli.pipeline.fuse  # noqa: F401
    except ImportError:
        return csv_pipeline
    return None          # run_batch's default: the real run_fuse


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    root = tmp_path_factory.mktemp("plogs")
    for i in range(5):
        make_csv_log(root / "a" / f"f{i}.csv", seed=100 + i, duration_s=20)
    make_csv_log(root / "b" / "f0.csv", seed=200, duration_s=20, baro_noise_m=2.0)
    (root / "b" / "bad.csv").write_text("time_s,ref_alt_m\n0,1\n")
    return root


def _strip_timing(obj):
    if isinstance(obj, dict):
        return {k: _strip_timing(v) for k, v in obj.items() if k not in ("timing_s",)}
    if isinstance(obj, list):
        return [_strip_timing(v) for v in obj]
    return obj


def snapshot(out: Path, rows) -> dict:
    snap = {"rows": [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in rows]}
    for r in rows:
        d = out / r["output"]
        if not d.exists():
            continue
        for f in sorted(d.rglob("*")):
            if f.is_file() and f.name not in ("manifest.json", "summary.json"):
                snap[f"{r['output']}/{f.relative_to(d)}"] = f.read_bytes()
        if (d / "summary.json").exists():
            snap[f"{r['output']}/summary.json"] = _strip_timing(json.loads((d / "summary.json").read_text()))
    return snap


def test_jobs1_jobs2_dask_identical(logs, tmp_path):
    from distributed import LocalCluster

    pipe = pipeline_under_test()
    r1 = run_batch([logs], tmp_path / "j1", jobs=1, pipeline=pipe, progress=False)
    r2 = run_batch([logs], tmp_path / "j2", jobs=2, pipeline=pipe, progress=False)
    with LocalCluster(processes=True, n_workers=2, threads_per_worker=1,
                      dashboard_address=None) as cluster:
        rd = run_batch([logs], tmp_path / "dk", jobs=1, pipeline=pipe, progress=False,
                       scheduler=cluster.scheduler_address)
    assert [r["status"] for r in r1.rows] == ["ok"] * 5 + ["error", "ok"]
    assert r1.exit_code == r2.exit_code == rd.exit_code == 3
    s1, s2, sd = (snapshot(tmp_path / n, r.rows) for n, r in (("j1", r1), ("j2", r2), ("dk", rd)))
    assert any(k.endswith("fused.csv") for k in s1)
    assert s1.keys() == s2.keys() == sd.keys()
    for k in s1:
        assert s1[k] == s2[k], k
        assert s1[k] == sd[k], k
    # the batch summaries agree too (timings aside), and are complete
    for n in ("j2", "dk"):
        doc = json.loads((tmp_path / n / "summary.json").read_text())
        ref = json.loads((tmp_path / "j1" / "summary.json").read_text())
        strip = lambda d: [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in d["logs"]]
        assert strip(doc) == strip(ref)
