"""What read_log accepts: regular files only, '-' for standard input, gzip/xz/bzip2 logs,
a forced format for every reader; files that are not logs get one line saying so; a tlog
whose first record is damaged is still found."""
from __future__ import annotations

import bz2
import gzip
import lzma
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.errors import InputError, UsageError
from baroins_cli.io import detect_format, read_log

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
LOGS = {"dataflash": "copter_short.bin", "tlog": "copter_mavlink.tlog", "ulog": "copter_px4.ulg",
        "csv": "copter_canonical.csv"}


def one_error(r, code, *words):
    assert r.exit_code == code, r.output
    assert "Traceback" not in r.output
    errs = [ln for ln in r.output.splitlines() if ln.startswith("Error:")]
    assert len(errs) == 1, r.output
    for w in words:
        assert w in errs[0], errs[0]
    return errs[0]


def same_baro(a, b):
    np.testing.assert_array_equal(a.get("baro").t_s, b.get("baro").t_s)
    np.testing.assert_array_equal(a.get("baro").column("alt_m"), b.get("baro").column("alt_m"))


# ------------------------------------------------------------------ not a flight log
NOT_LOGS = {
    "Makefile": ("all: test\n\ntest:\n\t$(PY) -m pytest -q\n", "a Makefile"),
    "page.bin": ("<!DOCTYPE html>\n<html><body>a, b, c</body></html>\n", "HTML"),
    "notes.csv": ("# Notes\n\nSome prose, with a comma.\nAnd more.\n", "a Markdown/text document"),
    "prose.txt": ("hello, world\nthis is text\n", "text"),
    "data.json": ('{"time_s": [1, 2], "alt": [3, 4]}\n', "JSON"),
}


@pytest.mark.parametrize("name", list(NOT_LOGS))
@pytest.mark.parametrize("cmd", ["inspect", "fuse"])
def test_not_a_flight_log(tmp_path, name, cmd):
    text, kind = NOT_LOGS[name]
    p = tmp_path / name
    p.write_text(text)
    args = [cmd, str(p)] + (["-o", str(tmp_path / "o"), "--no-plots"] if cmd == "fuse" else [])
    e = one_error(CliRunner().invoke(cli, args), 3, f"is not a flight log (looks like {kind});",
                  "baroins reads ArduPilot .bin, MAVLink .tlog, PX4 .ulg and CSV logs")
    assert "DESIGN" not in e


def test_csv_without_sensor_columns_names_them_not_a_missing_file(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("time_s,foo\n0,1\n1,2\n")
    with pytest.raises(InputError) as e:
        read_log(p)
    assert "baro_alt_m" in e.value.message and "DESIGN" not in e.value.message


# ------------------------------------------------------------------ compressed, stdin
@pytest.mark.parametrize("comp, ext", [(gzip.compress, ".gz"), (lzma.compress, ".xz"),
                                       (bz2.compress, ".bz2")])
@pytest.mark.parametrize("fmt", list(LOGS))
def test_compressed_logs_read_transparently(tmp_path, fmt, comp, ext):
    src = SAMPLES / LOGS[fmt]
    p = tmp_path / (src.name + ext)
    p.write_bytes(comp(src.read_bytes()))
    fs = read_log(p)
    assert fs.format == fmt and fs.path == str(p)
    same_baro(fs, read_log(src))


def test_compressed_cut_short_reads_the_start_with_a_note(tmp_path):
    data = gzip.compress((SAMPLES / LOGS["csv"]).read_bytes())
    p = tmp_path / "cut.csv.gz"
    p.write_bytes(data[: len(data) // 2])
    fs = read_log(p)
    assert "gzip data cut short" in fs.damage.summary()
    assert 0 < len(fs.get("baro")) < len(read_log(SAMPLES / LOGS["csv"]).get("baro"))


def test_decompression_bomb_refused(tmp_path, monkeypatch):
    from baroins_cli.io import source

    monkeypatch.setattr(source, "MAX_DECOMPRESSED_BYTES", 1 << 20)
    p = tmp_path / "bomb.bin.gz"
    p.write_bytes(gzip.compress(b"\0" * (3 << 20)))
    with pytest.raises(InputError, match="decompresses to more than 1 MiB"):
        read_log(p)


def test_broken_compressed_file_one_line(tmp_path):
    p = tmp_path / "x.tlog.gz"
    p.write_bytes(b"\x1f\x8b\x08\x00garbage" * 10)
    one_error(CliRunner().invoke(cli, ["inspect", str(p)]), 3, "not a readable gzip file")


@pytest.mark.parametrize("fmt", ["ulog", "csv"])
def test_stdin_inspect_and_fuse(tmp_path, fmt):
    data = (SAMPLES / LOGS[fmt]).read_bytes()
    r = CliRunner().invoke(cli, ["inspect", "-"], input=gzip.compress(data) if fmt == "csv" else data)
    assert r.exit_code == 0, r.output
    assert r.output.startswith("<stdin>: " + fmt)
    r = CliRunner().invoke(cli, ["fuse", "-", "-o", str(tmp_path / "o"), "--no-plots"], input=data)
    assert r.exit_code == 0, r.output
    assert (tmp_path / "o" / "fused.csv").is_file()


# ------------------------------------------------------------------ only regular files
@pytest.mark.parametrize("cmd", ["inspect", "fuse", "fit"])
def test_fifo_refused_at_once(tmp_path, cmd):
    p = tmp_path / "p.bin"
    os.mkfifo(p)
    args = [cmd, str(p)] + (["-o", str(tmp_path / "o"), "--no-plots"] if cmd == "fuse" else [])
    # (a read would block for ever: reaching the assertion is the test)
    one_error(CliRunner().invoke(cli, args), 3, "is a named pipe (FIFO), not a regular file")


def test_device_and_links(tmp_path):
    with pytest.raises(InputError, match="is a character device"):
        read_log("/dev/null")
    (tmp_path / "dangling.bin").symlink_to(tmp_path / "nowhere.bin")
    with pytest.raises(InputError, match="symbolic link to a missing file"):
        read_log(tmp_path / "dangling.bin")
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(InputError, match="symbolic link loop"):
        read_log(tmp_path / "a")
    (tmp_path / "good.ulg").symlink_to(SAMPLES / LOGS["ulog"])      # a link to a log is fine
    same_baro(read_log(tmp_path / "good.ulg"), read_log(SAMPLES / LOGS["ulog"]))


# ------------------------------------------------------------------ forced format, detection
@pytest.mark.parametrize("fmt", list(LOGS))
def test_forced_format_every_reader(fmt):
    p = SAMPLES / LOGS[fmt]
    alias = {"dataflash": "bin", "tlog": "mavlink", "ulog": "ulg", "csv": "CSV"}[fmt]
    for f in (fmt, alias):
        fs = read_log(p, fmt=f)
        assert fs.format == fmt
        same_baro(fs, read_log(p))


def test_forced_format_wrong_or_unknown():
    with pytest.raises(UsageError, match="unknown log format 'parquet'"):
        read_log(SAMPLES / LOGS["csv"], fmt="parquet")
    for fmt in ("dataflash", "tlog", "ulog"):
        with pytest.raises(InputError):          # a CSV read as a binary log: one clear error
            read_log(SAMPLES / LOGS["csv"], fmt=fmt)


def test_tlog_with_a_damaged_first_record_is_detected(tmp_path):
    data = (SAMPLES / LOGS["tlog"]).read_bytes()
    rng = np.random.default_rng(14)
    junk = bytes(rng.integers(0, 256, 727, dtype=np.uint8)).replace(b"\xfe", b"\x00").replace(
        b"\xfd", b"\x00")
    p = tmp_path / "damaged.tlog"
    p.write_bytes(junk + data[5:])               # junk, then a record cut at its start
    assert detect_format(p) == "tlog"
    fs = read_log(p)
    assert fs.damage.bytes_skipped > 0
    b0 = read_log(SAMPLES / LOGS["tlog"]).get("baro")
    assert len(fs.get("baro")) >= len(b0) - 1


def test_random_bytes_not_taken_for_a_tlog():
    rng = np.random.default_rng(5)
    hits = sum(detect_format_safe(bytes(rng.integers(0, 256, 65536, dtype=np.uint8))) == "tlog"
               for _ in range(20))
    assert hits == 0


def detect_format_safe(b: bytes):
    import io

    f = io.BytesIO(b)
    f.name = "x.dat"
    try:
        return detect_format(f)
    except InputError:
        return None


# ------------------------------------------------------------------ leftovers of killed runs
def test_stale_fuse_stages_removed_running_ones_kept(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "o"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / f".fuse-tmp-{dead.pid}-abc").mkdir()                 # its process is gone
    (out / f".fuse-tmp-{dead.pid}-abc" / "fused.csv").write_text("half")
    (out / ".fuse-tmp-oldform").mkdir()                          # older name form, old
    os.utime(out / ".fuse-tmp-oldform", (1e9, 1e9))
    (out / f".fuse-tmp-{os.getppid()}-run").mkdir()              # a live process: kept
    r = CliRunner().invoke(cli, ["fuse", str(SAMPLES / LOGS["csv"]), "-o", str(out), "--no-plots"])
    assert r.exit_code == 0, r.output
    left = sorted(p.name for p in out.iterdir() if p.name.startswith(".fuse-tmp-"))
    assert left == [f".fuse-tmp-{os.getppid()}-run"]
    assert (out / "fused.csv").is_file()
