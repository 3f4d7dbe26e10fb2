"""The console entry point's fast exit keeps exit codes, output and files intact."""
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(*args):
    return subprocess.run([sys.executable, "-m", "baroins_cli", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=600)


def test_fuse_process_exit_code_stdout_and_files(tmp_path):
    out = tmp_path / "o"
    r = _run("fuse", "sample_logs/copter_short.bin", "-o", out, "--no-plots")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith(f"wrote {out}")            # flushed before os._exit
    s = json.loads((out / "summary.json").read_text())
    assert s["counts"]["updates"] > 0
    n = len((out / "fused.csv").read_text().splitlines())
    assert n == s["counts"]["epochs"] + 1                       # header + one row per epoch


def test_error_exit_codes_survive(tmp_path):
    r = _run("fuse", tmp_path / "missing.bin", "-o", tmp_path / "o")
    assert r.returncode == 3 and r.stderr.startswith("Error: ") and "Traceback" not in r.stderr
    r = _run("fuse", "sample_logs/copter_short.bin", "-o", tmp_path / "o", "--model", "nope")
    assert r.returncode == 2
