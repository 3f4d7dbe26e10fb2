"""fuse's read in a forked child (pipeline/readahead.py): same outputs, same errors."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from baroins_cli.pipeline import readahead

REPO = Path(__file__).resolve().parents[1]
linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork: Linux only")


def _fuse(log, out, ahead, *extra):
    env = {**os.environ, readahead.ENV: ahead}
    return subprocess.run([sys.executable, "-m", "baroins_cli", "fuse", str(log), "-o", str(out),
                           "--no-plots", *extra], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=600)


@linux
def test_in_child_value_and_failure():
    assert readahead.InChild(lambda a, b: {"sum": a + b}, 2, 3).result() == {"sum": 5}

    def boom():
        raise ValueError("no")
    assert readahead.InChild(boom).result() is None          # the caller redoes the work


@linux
def test_usable_only_for_a_fresh_process(tmp_path, monkeypatch):
    p = tmp_path / "x.bin"
    p.write_bytes(b"\0" * 10)
    monkeypatch.setenv(readahead.ENV, "0")
    assert not readahead.usable(p)
    monkeypatch.setenv(readahead.ENV, "1")
    monkeypatch.setitem(sys.modules, "numba", sys.modules.get("numba", object()))
    assert not readahead.usable(p)                           # numba loaded: nothing to overlap


@linux
def test_outputs_and_errors_identical_with_and_without(tmp_path):
    log = REPO / "sample_logs" / "copter_short.bin"
    on, off = _fuse(log, tmp_path / "on", "1"), _fuse(log, tmp_path / "off", "0")
    assert on.returncode == off.returncode == 0, on.stderr + off.stderr
    for name in ("fused.csv", "covariance.csv", "gains.csv", "calibrated.toml"):
        assert (tmp_path / "on" / name).read_bytes() == (tmp_path / "off" / name).read_bytes()
    junk = tmp_path / "junk.bin"
    junk.write_bytes(os.urandom(50_000))
    on, off = _fuse(junk, tmp_path / "j1", "1"), _fuse(junk, tmp_path / "j0", "0")
    assert on.returncode == off.returncode == 3
    assert on.stderr == off.stderr
    on = _fuse(log, tmp_path / "w1", "1", "--start", "5000")
    off = _fuse(log, tmp_path / "w0", "0", "--start", "5000")
    assert on.returncode == off.returncode != 0 and on.stderr == off.stderr


@linux
def test_usable_beside_the_progress_thread_only(tmp_path):
    """A fresh process: usable alone and beside the command's progress thread (fork_safe),
    not beside another thread."""
    code = f"""
import threading, time
from baroins_cli.pipeline import readahead
from baroins_cli.commands._common import Progress
p = {str(tmp_path / "x.bin")!r}
open(p, "wb").write(b"0" * 10)
out = [readahead.usable(p)]
with Progress("fuse", p, tty=True, compile_note=False):
    out.append(readahead.usable(p))
ev = threading.Event()
t = threading.Thread(target=ev.wait, daemon=True)
t.start()
out.append(readahead.usable(p))
ev.set()
print(out)
"""
    env = {**os.environ, readahead.ENV: "1"}
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[True, True, False]"


@linux
def test_no_fork_here_reads_in_process(monkeypatch):
    """A machine where fork (or the memory file) fails: fuse reads in-process."""
    from baroins_cli.pipeline import fuse as pf

    def no_fork():
        raise OSError(11, "Resource temporarily unavailable")
    monkeypatch.setattr(readahead.os, "fork", no_fork)
    monkeypatch.setattr(readahead, "usable", lambda log: True)
    run = pf.fuse(REPO / "sample_logs" / "copter_short.bin", read_ahead=True)
    assert run.summary["counts"]["updates"] > 0


@linux
def test_the_fuse_command_reads_ahead_before_numba_loads(tmp_path):
    """`baroins fuse` in a fresh process reaches the read with numba not loaded yet, so the
    read runs in the child while this process loads numba (nothing the command imports at
    module level may bring the engine in).  It did not: pipeline/settings and
    report/fuse_summary imported estimate/ (and numba) for a type and a record, the read-ahead
    never ran, and the hour log's fuse took 15 % longer in wall-clock time."""
    code = f"""
import sys
from baroins_cli.pipeline import readahead
seen = []
real = readahead.usable
def usable(log):
    seen.append((real(log), "numba" in sys.modules))
    return seen[-1][0]
readahead.usable = usable
from baroins_cli.cli import cli
try:
    cli(["fuse", {str(REPO / "sample_logs" / "copter_short.bin")!r}, "-o",
         {str(tmp_path / "out")!r}, "--no-plots", "-q"])
except SystemExit as e:
    assert e.code == 0, e.code
print(seen)
"""
    env = {**os.environ, readahead.ENV: "1"}
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[(True, False)]"
