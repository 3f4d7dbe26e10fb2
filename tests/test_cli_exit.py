"""The console entry point's fast exit keeps exit codes, output and files intact."""
import json
import subprocess
import sys
from pathlib import Path

from baroins_cli.background import THREAD_ENV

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


_PROBE = """
import sys
from baroins_cli import cli
real = cli._fast_exit
def probe(code):
    from baroins_cli.estimate import derivatives as calibrate
    import os
    print("fast exit, pool", calibrate._POOL, file=sys.stderr, flush=True)
    import numpy
    print("blas threads", os.environ.get("OPENBLAS_NUM_THREADS"), file=sys.stderr, flush=True)
    print("huge pages", numpy._core.multiarray._get_madvise_hugepage(), file=sys.stderr, flush=True)
    real(code)
cli._fast_exit = probe
cli.main(sys.argv[1:])
"""


def _probe(args, **env):
    import os

    e = {k: v for k, v in os.environ.items()
         if k not in THREAD_ENV and k != "NUMPY_MADVISE_HUGEPAGE"}
    return subprocess.run([sys.executable, "-c", _PROBE, *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=600, env={**e, **env})


def test_fast_exit_taken_after_a_calibrating_fuse(tmp_path):
    # derivatives.pmap's worker threads are not daemons; main releases them first, else the
    # run would take the slow interpreter shutdown (0.5 s on the hour log)
    out = tmp_path / "o"
    r = _probe(["fuse", "sample_logs/copter_short.bin", "-o", out, "--no-plots"])
    assert r.returncode == 0, r.stderr
    assert "fast exit, pool None" in r.stderr
    assert "blas threads 1" in r.stderr       # fuse set it before numpy loaded OpenBLAS
    assert "huge pages False" in r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["calibration"]["identified"]                       # pmap was used
    assert r.stdout.strip().endswith(f"wrote {out}")


def test_no_fast_exit_under_clirunner(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from baroins_cli import cli as cli_mod

    called = []
    monkeypatch.setattr(cli_mod, "_fast_exit", lambda code: called.append(code))
    r = CliRunner().invoke(cli_mod.cli, ["fuse", str(REPO / "sample_logs/copter_short.bin"),
                                         "-o", str(tmp_path / "o"), "--no-plots"])
    assert r.exit_code == 0, r.output
    assert not called and (tmp_path / "o" / "summary.json").exists()


def test_fuse_keeps_the_users_blas_threads_and_huge_pages(tmp_path):
    r = _probe(["fuse", "sample_logs/copter_short.bin", "-o", tmp_path / "o", "--no-plots"],
               OPENBLAS_NUM_THREADS="2", NUMPY_MADVISE_HUGEPAGE="1")
    assert r.returncode == 0, r.stderr
    assert "blas threads 2" in r.stderr and "huge pages True" in r.stderr


def test_process_env_leaves_a_loaded_numpy_alone(monkeypatch):
    import os

    import numpy  # noqa: F401  (loaded, as under CliRunner and the API)

    from baroins_cli.commands.fuse import process_env

    for k in THREAD_ENV + ("NUMPY_MADVISE_HUGEPAGE",):
        monkeypatch.delenv(k, raising=False)
    process_env()
    assert not any(k in os.environ for k in THREAD_ENV + ("NUMPY_MADVISE_HUGEPAGE",))
