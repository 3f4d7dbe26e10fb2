"""Files and processes, and "config show" (docs/robustness.md): output paths that are not regular
files, one run per output folder, file names as bytes (non-UTF-8, a CR), the --scheduler
handshake, bounded reads of configs and standard input, Ctrl-C, a full disk, the compile
message, a truncated log.  Every reproducer is built from a seeded simulation."""
from __future__ import annotations

import io
import json
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

import hostile_logs as H
from child_signals import sigint_default
from baroins_cli.cli import cli
from baroins_cli.config import IDENTIFIED_KEYS, load_config
from baroins_cli.errors import ConfigError, InputError, UsageError

REPO = Path(__file__).resolve().parents[1]
BAROINS = [sys.executable, "-m", "baroins_cli"]


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("files")
    sim = H.short_sim(seed=12)
    (d / "f.csv").write_bytes(H.log_bytes(sim, "csv"))
    (d / "f.bin").write_bytes(H.log_bytes(sim, "bin"))
    return d


_one_error = H.one_error


# ------------------------------------------------------------------ config show, nothing identified
def test_identified_keys_are_the_calibrations():
    from baroins_cli.estimate.params import CONFIG_KEY

    assert set(IDENTIFIED_KEYS) == set(CONFIG_KEY.values())


def test_saved_config_show_identifies_what_the_defaults_do(tmp_path):
    """Before: `config show > c.toml; fuse LOG -c c.toml` set every noise key, so the
    self-calibration identified nothing (RMS 0.558 -> 0.637 m)."""
    from baroins_cli.estimate.layout import layout_for_bias
    from baroins_cli.estimate.params import PARAM, in_model
    from baroins_cli.pipeline.settings import free_parameters as _free

    def free_parameters(cfg, bias):       # the rows a model with(out) the bias state takes
        return [k for k in _free(cfg) if in_model(PARAM[k], layout_for_bias(bias))]

    base = load_config()
    for args in ([], ["-c", str(REPO / "configs" / "paper.toml")]):
        r = CliRunner().invoke(cli, ["config", "show", *args])
        assert r.exit_code == 0, r.output
        p = tmp_path / "saved.toml"
        p.write_text(r.stdout)
        saved = load_config(p)
        src = load_config(args[1]) if args else base
        assert saved == src                                      # the same values
        assert saved.user_set & set(IDENTIFIED_KEYS) == src.user_set & set(IDENTIFIED_KEYS)
        for bias in (False, True):
            assert free_parameters(saved, bias) == free_parameters(src, bias)
    from baroins_cli.estimate.physics import tested_rows

    PHYSICS = tested_rows()

    # paper.toml sets every noise key: the scale and the baro physics coefficients are left
    assert sorted(free_parameters(load_config(p), True)) == sorted(["scale", *PHYSICS])


def test_fuse_says_when_the_config_sets_every_noise_key(logs, tmp_path):
    cfg = tmp_path / "all.toml"
    cfg.write_text("[baro_error]\nsigma2_m2 = 4.0\nbeta_per_s = 0.04\nomega_rad_per_s = 0.17\n"
                   "white_noise_std_m = 0.5\nscale = 1.0\n[accelerometer]\npsd_m2_per_s3 = 0.01\n"
                   "bias_psd_m2_per_s5 = 1e-8\n")
    r = CliRunner().invoke(cli, ["fuse", str(logs / "f.csv"), "-c", str(cfg), "-o",
                                 str(tmp_path / "o"), "--no-plots"])
    assert r.exit_code == 0, r.output
    assert f"nothing identified: {cfg} sets every noise key" in r.stderr
    part = tmp_path / "part.toml"
    part.write_text("[baro_error]\nsigma2_m2 = 4.0\n")
    r = CliRunner().invoke(cli, ["fuse", str(logs / "f.csv"), "-c", str(part), "-o",
                                 str(tmp_path / "o2"), "--no-plots"])
    assert r.exit_code == 0 and "nothing identified" not in r.stderr


# ------------------------------------------------------------------ output paths
def test_output_to_a_device_is_written_through_never_replaced(logs, tmp_path):
    st0 = os.stat("/dev/null")
    r = CliRunner().invoke(cli, ["inspect", str(logs / "f.csv"), "-o", "/dev/null"])
    assert r.exit_code == 0, r.output
    st = os.stat("/dev/null")
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == st0.st_rdev


def test_output_to_a_fifo_written_through_when_read_refused_when_not(logs, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    r = CliRunner().invoke(cli, ["inspect", str(logs / "f.csv"), "-o", str(fifo)])
    _one_error(r, 2, "named pipe (FIFO) that nothing reads")
    fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)      # a reader, before the writer
    try:
        r = CliRunner().invoke(cli, ["inspect", str(logs / "f.csv"), "-o", str(fifo)])
        assert r.exit_code == 0, r.output
        os.set_blocking(fd, True)
        got = b""
        while chunk := os.read(fd, 65536):
            got += chunk
    finally:
        os.close(fd)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)          # still a FIFO
    assert b"duration" in got


def test_output_symlink_kept_its_target_written(logs, tmp_path):
    target = tmp_path / "real.toml"
    link = tmp_path / "link.toml"
    link.symlink_to(target)
    from baroins_cli.io.atomic import write_text

    write_text(link, "a = 1\n")
    assert link.is_symlink() and target.read_text() == "a = 1\n"


def test_socket_and_folder_refused(tmp_path):
    from baroins_cli.io.atomic import write_text

    s = socket.socket(socket.AF_UNIX)
    sp = tmp_path / "sock"
    s.bind(str(sp))
    try:
        with pytest.raises(UsageError, match="it is a socket"):
            write_text(sp, "x")
    finally:
        s.close()
    with pytest.raises(UsageError, match="it is a folder"):
        write_text(tmp_path, "x")


def test_full_disk_names_the_path(logs):
    r = CliRunner().invoke(cli, ["inspect", str(logs / "f.csv"), "-o", "/dev/full"])
    _one_error(r, 2, "cannot write /dev/full: No space left on device")


# ------------------------------------------------------------------ one run per output folder
def test_second_run_into_a_locked_folder_refused_in_one_line(logs, tmp_path):
    from baroins_cli.io.lock import LOCK_NAME, OutputLock

    out = tmp_path / "o"
    with OutputLock(out, "fuse"):
        assert (out / LOCK_NAME).read_text().split() == [str(os.getpid()), "fuse"]
        r = CliRunner().invoke(cli, ["fuse", str(logs / "f.csv"), "-o", str(out), "--no-plots"])
        _one_error(r, 2, f"another baroins fuse (pid {os.getpid()}) is writing to {out}")
        r = CliRunner().invoke(cli, ["batch", str(logs / "f.csv"), "-o", str(out)])
        _one_error(r, 2, "another baroins fuse")
    assert not (out / LOCK_NAME).exists() and not out.exists()   # created empty: removed
    r = CliRunner().invoke(cli, ["fuse", str(logs / "f.csv"), "-o", str(out), "--no-plots"])
    assert r.exit_code == 0 and (out / "summary.json").is_file()
    assert not (out / LOCK_NAME).exists()


# ------------------------------------------------------------------ names as bytes
def test_non_utf8_and_cr_names_escaped_everywhere(logs, tmp_path):
    """Before: a non-UTF-8 name crashed fuse --report and fit -o (UnicodeEncodeError), batch
    said "internal error"; a CR in a name broke batch's summary.csv."""
    import csv
    import xml.etree.ElementTree as ET

    d = tmp_path / "names"
    d.mkdir()
    raw = os.fsencode(str(d)) + b"/odd\xff\xfe.csv"
    with open(raw, "wb") as f:
        f.write((logs / "f.csv").read_bytes())
    (d / "cr\rname.csv").write_bytes((logs / "f.csv").read_bytes())
    odd = os.fsdecode(raw)
    r = CliRunner().invoke(cli, ["fuse", odd, "-o", str(tmp_path / "o\udcff"), "--no-plots",
                                 "--report"])
    assert r.exit_code == 0, r.output
    out = Path(os.fsdecode(os.fsencode(str(tmp_path)) + b"/o\xff"))
    summ = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summ["input"]["path"].endswith("odd\\xff\\xfe.csv")
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "odd\\xff\\xfe.csv" in html
    assert "o\\xff" in r.stdout and "\udcff" not in r.stdout
    r = CliRunner().invoke(cli, ["fit", odd, "-o", str(tmp_path / "fit\udcff.toml")])
    assert r.exit_code == 0, r.output
    toml = Path(os.fsdecode(os.fsencode(str(tmp_path)) + b"/fit\xff.toml")).read_text()
    assert "odd\\xff\\xfe.csv" in toml
    r = CliRunner().invoke(cli, ["batch", str(d), "-o", str(tmp_path / "b"), "--junit",
                                 str(tmp_path / "j.xml")])
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(io.StringIO((tmp_path / "b" / "summary.csv").read_text())))
    assert sorted(Path(x["path"]).name for x in rows) == ["cr\\rname.csv", "odd\\xff\\xfe.csv"]
    assert all(x["status"] == "ok" for x in rows)
    names = {c.get("name") for c in ET.parse(tmp_path / "j.xml").getroot().iter("testcase")}
    assert names == {"cr\\rname.csv", "odd\\xff\\xfe.csv"}
    assert "\r" not in r.stderr


def test_error_line_escapes_the_name():
    r = CliRunner().invoke(cli, ["fuse", "gone\r\x1b[2J.bin", "-o", "x"])
    line = _one_error(r, 3, "gone\\r\\x1b[2J.bin")
    assert "\x1b" not in line


# ------------------------------------------------------------------ the scheduler handshake
def _server(kind):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(5)

    def run():
        while True:
            try:
                c, _ = s.accept()
            except OSError:
                return
            if kind == "ssh":
                c.sendall(b"SSH-2.0-OpenSSH_9.2p1 Debian-2\r\n")
            elif kind == "http":
                try:
                    c.recv(100)
                    c.sendall(b"HTTP/1.0 400 Bad request\r\n\r\n")
                except OSError:
                    pass
            time.sleep(30)

    threading.Thread(target=run, daemon=True).start()
    return s


@pytest.mark.parametrize("kind, words, most_s", [
    ("silent", "no Dask handshake within 1 s", 2.5),
    ("http", "no Dask handshake within 1 s", 2.5),
    ("ssh", "it answered 'SSH-2.0-OpenSSH_9.2p1", 1.0),
])
def test_scheduler_that_is_no_dask_refused_in_bounded_time(kind, words, most_s):
    pytest.importorskip("distributed")
    from baroins_cli.batch.dask_backend import connect

    s = _server(kind)
    try:
        t0 = time.monotonic()
        with pytest.raises(UsageError) as e:
            connect(f"tcp://127.0.0.1:{s.getsockname()[1]}", timeout_s=1.0)
        assert time.monotonic() - t0 < most_s
        assert words in e.value.message and "\n" not in e.value.message
        assert "is not a Dask scheduler" in e.value.message
    finally:
        s.close()


@pytest.mark.parametrize("address, words", [
    ("garbage", "is not a scheduler address; give it as tcp://HOST:PORT"),
    ("inproc://10.0.0.1/123/1", "an inproc:// address names a scheduler inside one Python"),
    ("tls://127.0.0.1:8786", "tls:// needs the cluster's certificates"),
    ("ucx://127.0.0.1:8786", "unknown address scheme ucx://"),
    ("tcp://127.0.0.1:99999", "is not a scheduler address"),
])
def test_scheduler_address_refused_in_one_line(logs, tmp_path, address, words):
    pytest.importorskip("distributed")
    r = CliRunner().invoke(cli, ["batch", str(logs / "f.csv"), "-o", str(tmp_path / "o"),
                                 "--scheduler", address])
    _one_error(r, 2, words)


# ------------------------------------------------------------------ bounded reads
def test_config_from_a_device_refused_at_once():
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="/dev/zero is a character device"):
        load_config("/dev/zero")
    assert time.monotonic() - t0 < 1.0


def test_config_from_a_pipe(tmp_path, monkeypatch):
    import baroins_cli.config as C

    fifo = tmp_path / "c.fifo"
    os.mkfifo(fifo)
    monkeypatch.setattr(C, "CONFIG_PIPE_TIMEOUT_S", 0.5)
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="gave no complete config within 0.5 s"):
        load_config(fifo)                            # nobody writes it: it used to hang
    assert time.monotonic() - t0 < 2.0

    def writer():
        time.sleep(0.1)
        with open(fifo, "w") as f:
            f.write("[filter]\nmodel = \"loop3\"\n")

    threading.Thread(target=writer).start()
    monkeypatch.setattr(C, "CONFIG_PIPE_TIMEOUT_S", 10.0)
    assert load_config(fifo).filter.model == "loop3"


@pytest.mark.parametrize("text", [
    "[" + ".".join(["a"] * 100_000) + "]\n",                       # a deep dotted header
    "a = " + "{b = " * 50_000 + "1" + "}" * 50_000 + "\n",         # nested inline tables
    "a = " + "[" * 100_000 + "]" * 100_000 + "\n",                 # nested arrays
])
def test_deeply_nested_toml_refused_in_one_pass(tmp_path, text):
    """Before: a 400 kB nested-table TOML took 130 s of CPU before its refusal."""
    p = tmp_path / "n.toml"
    p.write_text(text)
    t0 = time.process_time()
    with pytest.raises(ConfigError, match=r"too deeply \(more than 16 levels\)"):
        load_config(p)
    assert time.process_time() - t0 < 2.0


def test_nesting_check_passes_real_configs_and_strings(tmp_path):
    for p in (REPO / "configs").glob("*.toml"):
        load_config(p)
    q = tmp_path / "s.toml"
    q.write_text('[csv]\ncolumns = { time_s = "a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r [[{{", '
                 'baro_alt_m = "x\\"]]]" }\ntime_scale = 1.5\n# [[[[[[[[[[[[[[[[[[[[\n')
    assert load_config(q).csv.columns["time_s"].startswith("a.b.c")


def test_config_too_big_refused_unread(tmp_path):
    p = tmp_path / "big.toml"
    with open(p, "wb") as f:
        f.truncate(3 << 30)                        # a sparse 3 GiB file: not read
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="more than 1 MiB"):
        load_config(p)
    assert time.monotonic() - t0 < 1.0


def test_stdin_that_is_no_log_refused_after_its_first_bytes(logs):
    """Before: uncompressed stdin had no cap (3.2 GB RSS before "not a flight log")."""
    if not Path("/proc/self/status").exists():
        pytest.skip("needs /proc (the peak memory of this process, VmHWM)")
    # VmHWM, not ru_maxrss: the latter keeps the forking test process's peak across exec
    code = ("import sys; sys.argv = ['baroins', 'inspect', '-'];"
            "from baroins_cli.cli import main\n"
            "try:\n main()\nfinally:\n"
            " hwm = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM')][0]\n"
            " print('RSS', hwm.split()[1], file=sys.stderr)")
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                         stderr=subprocess.PIPE, stdout=subprocess.PIPE, cwd=REPO)
    chunk = b"not a log just text\n" * 50_000           # 1 MB, sent up to 500 times

    def feed():
        try:
            for _ in range(500):
                p.stdin.write(chunk)
            p.stdin.close()
        except (BrokenPipeError, OSError, ValueError):    # it stopped reading: the point
            pass

    th = threading.Thread(target=feed)
    th.start()
    err = p.communicate(timeout=60)[1].decode()
    th.join(10)
    assert p.returncode == 3 and "is not a flight log (looks like text)" in err
    rss_mb = int(err.split("RSS")[1].split()[0]) / 1024
    assert rss_mb < 400, err                      # not the 500 MB piped in


def test_stdin_capped(monkeypatch):
    import baroins_cli.io.source as S

    monkeypatch.setattr(S, "MAX_STDIN_BYTES", 100_000)
    data = (H.log_bytes(H.short_sim(seed=12), "csv"))
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    with pytest.raises(InputError, match="standard input holds more than 0 MiB"):
        S.open_source("-")


# ------------------------------------------------------------------ Ctrl-C
def _interrupt(cmd, delay_s, cwd):
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd,
                         start_new_session=True, preexec_fn=sigint_default)
    time.sleep(delay_s)
    os.killpg(p.pid, signal.SIGINT)              # as a terminal does: the whole group
    out, err = p.communicate(timeout=120)
    return p.returncode, err.decode(errors="replace")


@pytest.mark.slow
def test_ctrl_c_exits_130_with_one_line(logs, tmp_path):
    """Before: Ctrl-C of fuse exited 1 (a failed check's code); SIGINT of batch during
    worker start-up printed a forkserver traceback in 3 of 16 runs."""
    for i, d in enumerate((1.5, 3.0)):
        code, err = _interrupt(BAROINS + ["fuse", str(logs / "f.bin"), "-o",
                                          str(tmp_path / f"f{i}"), "--no-plots"], d, REPO)
        if code == 0:
            continue                      # it finished first on a quick machine
        assert code == 130 and "Traceback" not in err, (code, err)
        assert [ln for ln in err.splitlines() if ln.startswith("Error:")] == \
            ["Error: interrupted (Ctrl-C); no output is half written: run the command again"]
    for i in range(2):
        (tmp_path / "b" / f"l{i}.csv").parent.mkdir(exist_ok=True)
        (tmp_path / "b" / f"l{i}.csv").write_bytes((logs / "f.csv").read_bytes())
    for i, d in enumerate((1.0, 2.0, 3.0)):
        code, err = _interrupt(BAROINS + ["batch", str(tmp_path / "b"), "-o",
                                          str(tmp_path / f"o{i}"), "--jobs", "2"], d, REPO)
        assert code == 130, (code, err)
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


# ------------------------------------------------------------------ compile message
def test_compile_check_reads_numba_index_files(tmp_path):
    import hashlib
    import pickle

    from baroins_cli.commands._common import kernels_compiled

    src = tmp_path / "kern.py"
    src.write_text("def f():\n    return 1\n")
    from importlib.metadata import version

    assert kernels_compiled([str(src)]) is False          # no cache yet: it will compile
    (tmp_path / "__pycache__").mkdir()
    idx = tmp_path / "__pycache__" / "kern.f-1.py311.nbi"

    def write(ver, stamp):
        with open(idx, "wb") as f:
            pickle.dump(ver, f)
            f.write(pickle.dumps((stamp, {})))

    write(version("numba"), hashlib.sha256(src.read_bytes()).digest())
    assert kernels_compiled([str(src)]) is True
    write("0.0.1", hashlib.sha256(src.read_bytes()).digest())       # another numba
    assert kernels_compiled([str(src)]) is False
    write(version("numba"), hashlib.sha256(b"old text").digest())   # the source changed
    assert kernels_compiled([str(src)]) is False
    # a function an older version defined: its index (stale for ever) is not a compile to come
    write(version("numba"), hashlib.sha256(src.read_bytes()).digest())
    gone = tmp_path / "__pycache__" / "kern.g_removed-7.py311.nbi"
    with open(gone, "wb") as f:
        pickle.dump(version("numba"), f)
        f.write(pickle.dumps((hashlib.sha256(b"old text").digest(), {})))
    assert kernels_compiled([str(src)]) is True
    src.write_text("def f():\n    return 1\n\n\ndef g_removed():\n    return 2\n")
    write(version("numba"), hashlib.sha256(src.read_bytes()).digest())      # f current
    assert kernels_compiled([str(src)]) is False          # g defined again: it will compile


def test_compile_check_true_once_fuse_ran(logs):
    from baroins_cli.commands._common import kernels_compiled
    from baroins_cli.pipeline.fuse import fuse

    fuse(logs / "f.csv")              # compiles (and caches) the kernels if not yet
    assert kernels_compiled()


# ------------------------------------------------------------------ a truncated log
@pytest.mark.parametrize("ext", ["bin", "ulg", "csv"])
def test_truncated_log_says_where_its_data_stop(ext):
    data = H.log_bytes(H.short_sim(seed=12), ext)
    b = io.BytesIO(data[: int(len(data) * 0.6) + 7])
    b.name = f"x.{ext}"
    from baroins_cli.io import read_log

    fs = read_log(b)
    end = max(s.t_s[-1] for s in fs.streams)
    assert 40 < end < 60
    assert f"the file is cut short, its data stop at {end:.1f} s" in fs.damage.summary()
