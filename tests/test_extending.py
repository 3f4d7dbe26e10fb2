"""docs/EXTENDING.md's claims, executed: a new log format and a new filter model are one
table entry each; everything else (detection, read_log, --input-format's aliases, batch
discovery, simulate's writer, fuse's model dispatch) follows the table.

The new format here is a toy, "tagged CSV" (``.tcsv``): a first line ``#BAROINS-TCSV`` then
the canonical CSV; its module is this file.  The new model is ``paper+bias-causal``: the
5-state model, never smoothed (a fixed-gain flag would be the other use of the table).
"""
from __future__ import annotations

import io
import numpy as np
import pytest

from baroins_cli.core import models
from baroins_cli.io import formats

MAGIC = b"#BAROINS-TCSV\n"


# --- the new format's module (what io/tcsv.py and sim/writers/tcsv.py would hold) ---------
def looks_tcsv(head: bytes) -> bool:
    return head.startswith(MAGIC)


def read_tcsv(source, options=None):
    from baroins_cli.io.common import read_head
    from baroins_cli.io.csv import read_csv

    data = source.read() if hasattr(source, "read") else open(source, "rb").read()
    assert read_head(io.BytesIO(data), len(MAGIC)) == MAGIC
    fs = read_csv(io.BytesIO(data[len(MAGIC):]), options)
    fs.format = "tcsv"
    return fs


def tcsv_bytes(result) -> bytes:
    from baroins_cli.io.csv import write_csv

    buf = io.BytesIO()
    write_csv(result.series, buf)
    return MAGIC + buf.getvalue()


@pytest.fixture
def with_tcsv(monkeypatch):
    """The one entry in io/formats.py's table (before CSV: CSV is what is left)."""
    entry = formats.LogFormat("tcsv", "tagged CSV", "tagged .tcsv", (".tcsv",), ("tagged",),
                              looks_tcsv, f"{__name__}:read_tcsv",
                              sim_bytes=f"{__name__}:tcsv_bytes")
    monkeypatch.setattr(formats, "FORMATS", formats.FORMATS[:-1] + (entry,) + formats.FORMATS[-1:])
    monkeypatch.setattr(formats, "NAMES", formats.NAMES + ("tcsv",))
    return entry


def test_a_new_format_is_one_table_entry(with_tcsv, tmp_path):
    from baroins_cli.batch.discovery import discover_logs
    from baroins_cli.io import detect_format, normalize_format, read_log
    from baroins_cli.sim import simulate, write_sim

    r = simulate("copter", duration_s=80.0, seed=1)
    log = tmp_path / "flight.tcsv"
    written = write_sim(r, log)                               # simulate's writer
    assert written[0] == log and log.read_bytes().startswith(MAGIC)
    assert detect_format(str(log)) == "tcsv"                  # detection
    assert normalize_format("tagged") == "tcsv"               # read_log(fmt=...) aliases
    fs = read_log(str(log))                                   # the reader
    assert fs.format == "tcsv" and len(fs.get("baro").t_s) > 100
    (tmp_path / "other.txt").write_text("not a log")
    names = [e.name for e in discover_logs([tmp_path])]       # batch discovery
    assert any("flight.tcsv" in n for n in names) and not any("other" in n for n in names)
    assert ".tcsv" in formats.extension_list()                # messages and help texts


@pytest.fixture
def with_causal_model(monkeypatch):
    """The one entry in core/models.py's table."""
    spec = models.ModelSpec("paper+bias-causal", "paper+bias, never smoothed", with_bias=True,
                            smoothable=False)
    monkeypatch.setattr(models, "MODELS", models.MODELS + (spec,))
    monkeypatch.setattr(models, "NAMES", models.NAMES + (spec.name,))
    monkeypatch.setitem(models._BY_NAME, spec.name, spec)
    # config.py and --model's click.Choice take the names when they are imported; an entry
    # written into core/models.py is there by then -- here it comes later, so tell them
    from baroins_cli import config
    monkeypatch.setitem(config.RANGES, "filter.model", models.NAMES)
    return spec


def test_a_new_model_is_one_table_entry(with_causal_model):
    from baroins_cli.config import load_config
    from baroins_cli.pipeline.fuse import fuse

    cfg = load_config()
    run = fuse("sample_logs/copter_short.bin", cfg, model="paper+bias-causal")
    assert run.result.model == "paper+bias-causal"
    assert not run.result.smoothed                     # the table's smoothable, not a name test
    assert run.result.state_names == models.BIAS_STATES
    assert np.isfinite(run.result.alt_fused_m).mean() > 0.9
