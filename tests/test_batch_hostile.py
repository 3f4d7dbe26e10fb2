"""batch against hostile folders: special files and broken links skipped with a reason, file
names of any bytes written safely, environment failures in one line, workers that die with
the batch (kill -9 leaves no process behind)."""
from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from baroins_cli.batch.progress import terminal_text
from baroins_cli.batch.runner import LogTask, execute_task, run_batch

from test_batch_helpers import csv_pipeline, make_csv_log

REPO = Path(__file__).resolve().parents[1]


def test_special_files_and_odd_names(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    make_csv_log(logs / "a.csv", seed=1)
    raw = os.fsencode(str(logs)) + b"/\xffname.csv"          # not UTF-8
    shutil.copy(logs / "a.csv", raw)
    shutil.copy(logs / "a.csv", logs / "esc\x1b[31m\nx.csv")   # ESC and a newline
    os.mkfifo(logs / "pipe.bin")
    (logs / "zero.bin").symlink_to("/dev/zero")
    (logs / "loop1.tlog").symlink_to(logs / "loop2.tlog")
    (logs / "loop2.tlog").symlink_to(logs / "loop1.tlog")
    (logs / "dangling.ulg").symlink_to(logs / "nowhere.ulg")
    out = tmp_path / "out"

    class Stream:
        text = []

        def write(self, s):
            s.encode("utf-8")                                  # what a strict terminal takes
            self.text.append(s)

        def flush(self):
            pass

    st = Stream()
    res = run_batch([logs], out, jobs=1, pipeline=csv_pipeline, junit=out / "j.xml",
                    stream=st, tty=False)
    by = {Path(r["path"]).name: r for r in res.rows}
    skipped = {n: r["error"] for n, r in by.items() if r["status"] == "skipped"}
    assert set(skipped) == {"pipe.bin", "zero.bin", "loop1.tlog", "loop2.tlog", "dangling.ulg"}
    assert "named pipe (FIFO)" in skipped["pipe.bin"]
    assert "character device" in skipped["zero.bin"]
    assert "symbolic link loop" in skipped["loop1.tlog"]
    assert "symbolic link to a missing file" in skipped["dangling.ulg"]
    assert sum(r["status"] == "ok" for r in res.rows) == 3 and res.exit_code == 0
    doc = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert doc["counts"]["skipped"] == 5 and doc["counts"]["ok"] == 3
    csv_text = (out / "summary.csv").read_text(encoding="utf-8")
    assert "\\xffname.csv" in csv_text
    tree = ET.parse(out / "j.xml").getroot()
    assert tree.get("skipped") == "5" and tree.get("errors") == "0"
    printed = "".join(st.text)
    assert "\x1b" not in printed and "esc\\x1b[31m\\nx.csv" in printed
    assert "\\xffname.csv" in printed
    assert printed.count("\n") == len(res.rows) + 1             # one line per log, no breaks


def test_terminal_text_escapes():
    assert terminal_text("a\x1b[2Jb\n\x9b\udcff\u00e9") == "a\\x1b[2Jb\\n\\x9b\\xff\u00e9"


def _oserror_pipeline(log_path, cfg, outdir, *, fit=False, plots=False):
    raise OSError(errno.ENOSPC, "No space left on device", str(Path(outdir) / "fused.csv"))


def test_full_disk_is_one_line_naming_the_path_not_a_bug(tmp_path):
    make_csv_log(tmp_path / "a.csv", seed=2)
    final = tmp_path / "out" / "a"
    task = LogTask(path="a.csv", abs_path=str(tmp_path / "a.csv"), final_dir=str(final),
                   cfg={}, config_sha256="x", input_sha256="y", version="0")
    o = execute_task(task, _oserror_pipeline)
    assert o["status"] == "error" and o["exit_code"] == 2
    assert "No space left on device" in o["error"] and "fused.csv" in o["error"]
    assert "free some disk space" in o["error"] and "please report" not in o["error"]
    assert "\n" not in o["error"]
    assert not final.exists()                      # not recorded: a re-run retries it
    assert not list((tmp_path / "out").glob(".a.tmp-*"))


def _descendants(pid: int) -> set[int]:
    """Every live process below pid (from /proc)."""
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                st = f.read()
        except OSError:
            continue
        ppid = int(st.rsplit(")", 1)[1].split()[1])
        kids.setdefault(ppid, []).append(int(d))
    out, todo = set(), [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc and prctl")
def test_kill_9_of_the_batch_leaves_no_process(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    src = REPO / "sample_logs" / "copter_short.bin"
    for i in range(8):
        shutil.copy(src, logs / f"f{i}.bin")
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "baroins_cli", "batch", str(logs), "-o", str(out),
                          "-j", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         start_new_session=True)
    procs: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:        # until the workers are at work
            procs |= _descendants(p.pid)
            if out.is_dir() and any(".tmp-" in x.name for x in out.iterdir()) and len(procs) >= 3:
                break
            assert p.poll() is None, p.stderr.read().decode()[-2000:]
            time.sleep(0.05)
        else:
            pytest.fail("the batch did not start its workers in 120 s")
        procs |= _descendants(p.pid)
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5 and any(_alive(q) for q in procs):
            time.sleep(0.1)
        left = [q for q in procs if _alive(q)]
        assert not left, f"{len(left)} of {len(procs)} processes of the batch still alive after 5 s"
    finally:
        for q in procs | _descendants(p.pid) | {p.pid}:      # (only what this test started)
            try:
                os.kill(q, signal.SIGKILL)
            except OSError:
                pass
        p.stderr.close()
