"""The format table (io/formats.py) is what detection, reading, --input-format, batch
discovery, the simulator's writers and the help texts use (docs/EXTENDING.md)."""
from __future__ import annotations

import io
from pathlib import Path

import pytest
from click.testing import CliRunner

from baroins_cli.batch import discovery
from baroins_cli.cli import cli
from baroins_cli.commands._common import INPUT_FORMATS
from baroins_cli.io import FORMAT_ALIASES, FORMATS, NOT_A_LOG, detect_format, formats
from baroins_cli.io.digest import file_sha256, remember, sha256_or_none
from baroins_cli.sim import writers

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
SAMPLE_OF = {"dataflash": "copter_short.bin", "tlog": "copter_mavlink.tlog",
             "ulog": "copter_px4.ulg", "csv": "copter_canonical.csv"}


def test_every_entry_resolves():
    for f in formats.FORMATS:
        assert callable(f.load_reader())
        assert f.sim_bytes or f.sim_write, f.name
        if f.sim_bytes:
            assert callable(formats.load(f.sim_bytes))
        if f.sim_write:
            assert callable(formats.load(f.sim_write))
        assert formats.by_extension(f.extension) is f
        assert FORMAT_ALIASES[f.name] == f.name
        assert all(FORMAT_ALIASES[a] == f.name for a in f.aliases)


@pytest.mark.parametrize("name", formats.NAMES)
def test_detection_names_the_sample_of_each_format(name):
    data = (SAMPLES / SAMPLE_OF[name]).read_bytes()
    assert detect_format(io.BytesIO(data)) == name


def test_the_table_feeds_every_list():
    assert tuple(FORMATS) == formats.NAMES
    assert INPUT_FORMATS == ("auto",) + formats.NAMES
    assert discovery.LOG_EXTENSIONS == formats.extensions() == (".bin", ".tlog", ".ulg", ".csv")
    assert writers.EXTENSIONS == formats.extensions()
    assert NOT_A_LOG == "baroins reads ArduPilot .bin, MAVLink .tlog, PX4 .ulg and CSV logs"
    r = CliRunner().invoke(cli, ["batch", "--help"])
    assert ".bin .tlog .ulg .csv" in " ".join(r.output.split())
    r = CliRunner().invoke(cli, ["simulate", "--help"])
    assert ".ulg (ULog)" in " ".join(r.output.split())


def test_digest_is_remembered_only_while_the_file_is_unchanged(tmp_path):
    p = tmp_path / "a.bin"
    p.write_bytes(b"abc")
    real = file_sha256(p)
    remember(p, "parent-digest")
    assert sha256_or_none(p) == "parent-digest"
    p.write_bytes(b"abcd")                       # changed size: hashed afresh
    assert sha256_or_none(p) != "parent-digest" and sha256_or_none(p) != real
    assert sha256_or_none(tmp_path / "missing") is None and sha256_or_none(None) is None
