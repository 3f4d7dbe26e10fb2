"""An interrupted batch (SIGINT / SIGTERM sent by the test to a running batch subprocess),
then a re-run: complete, no corrupt or missing files, finished logs not redone.

With the real ``run_fuse`` importable the subprocess is ``python -m baroins_cli batch``;
before it lands, the same runner is driven through ``run_batch`` with the small CSV
pipeline of test_batch_helpers (each log held for 0.25 s so the signal lands mid-run).
The re-run is in-process (run_batch), which also shows the CLI and the API share the
output layout and manifests.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from baroins_cli.batch.cache import file_sha256, read_manifest

from baroins_cli.batch.runner import run_batch

from child_signals import sigint_default
from test_batch_helpers import csv_pipeline, make_csv_log

REPO = Path(__file__).resolve().parents[1]
N_LOGS = 10


def _have_fuse() -> bool:
    try:
        import baroins_cli.pipeline.fuse  # noqa: F401
    except ImportError:
        return False
    return True


def _cmd(logs: Path, out: Path) -> list[str]:
    if _have_fuse():
        return [sys.executable, "-m", "baroins_cli", "batch", str(logs), "-o", str(out),
                "--jobs", "2"]
    script = (
        "import sys\n"
        f"sys.path[:0] = [{str(REPO)!r}, {str(REPO / 'tests')!r}]\n"
        "from test_batch_helpers import csv_pipeline\n"
        "from baroins_cli.batch.runner import run_batch\n"
        "if __name__ == '__main__':\n"
        f"    r = run_batch([{str(logs)!r}], {str(out)!r}, jobs=2, pipeline=csv_pipeline)\n"
        "    sys.exit(r.exit_code)\n")
    return [sys.executable, "-c", script]


def _check_complete_folders(out: Path) -> dict[str, int]:
    """Every log folder has a manifest whose files all exist with the recorded sha256."""
    assert not [p.name for p in out.iterdir()
                if p.name.startswith(".") and p.name != ".baroins.lock"], "temporary files left"
    mtimes = {}
    for d in sorted(p for p in out.iterdir() if p.is_dir()):
        m = read_manifest(d)
        assert m is not None, f"{d.name} has no valid manifest"
        assert m["files"], d
        for name, info in m["files"].items():
            assert file_sha256(d / name) == info["sha256"], f"{d.name}/{name} corrupt"
        on_disk = {p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file()}
        assert on_disk == set(m["files"]) | {"manifest.json"}
        mtimes[d.name] = (d / "manifest.json").stat().st_mtime_ns
    return mtimes


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_interrupt_then_resume(tmp_path, sig):
    logs = tmp_path / "logs"
    for i in range(N_LOGS):
        make_csv_log(logs / f"f{i:02d}.csv", seed=300 + i, duration_s=60)
    out = tmp_path / "out"
    env = dict(os.environ, BAROINS_TEST_SLEEP_S="0.25", PYTHONPATH=str(REPO))
    proc = subprocess.Popen(_cmd(logs, out), cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    seen = []
    t_end = time.monotonic() + 120
    for line in proc.stderr:                 # not a terminal: one plain line per finished log
        seen.append(line)
        if line.startswith("[2/"):
            proc.send_signal(sig)
            break
        assert time.monotonic() < t_end, "".join(seen)
    rest = proc.stderr.read()
    rc = proc.wait(timeout=60)
    assert rc == 128 + sig, "".join(seen) + rest
    assert "Traceback" not in rest, rest
    doc = json.loads((out / "summary.json").read_text())
    assert doc["interrupted"] == signal.Signals(sig).name
    assert doc["counts"]["logs"] == N_LOGS
    assert doc["counts"]["ok"] >= 2 and doc["counts"]["not-run"] >= 1, doc["counts"]
    done_before = {r["output"] for r in doc["logs"] if r["status"] == "ok"}
    mtimes = _check_complete_folders(out)
    assert done_before <= set(mtimes)        # every finished log is complete on disk
    time.sleep(0.05)

    # the re-run, in this process (same runner, the default pipeline or the test one)
    res = run_batch([logs], out, jobs=2, pipeline=None if _have_fuse() else csv_pipeline,
                    progress=False)
    assert res.exit_code == 0, [r["error"] for r in res.rows if r["error"]]
    doc2 = json.loads((out / "summary.json").read_text())
    assert doc2["interrupted"] is None and doc2["counts"]["ok"] == N_LOGS
    mtimes2 = _check_complete_folders(out)
    assert len(mtimes2) == N_LOGS
    for r in doc2["logs"]:
        if r["output"] in mtimes:            # complete before: not redone
            assert r["cached"] is True, r
            assert mtimes2[r["output"]] == mtimes[r["output"]]
        else:
            assert r["cached"] is False
