"""Seeded mutants of every format through inspect and fuse (the short form of
``make fuzz``): no traceback, exit 0 or 3 with one ``Error:`` line, and an exit-0 fuse gives a
finite, possible altitude near the baro.  ULog also gets structural mutations (renamed
fields, changed types, dropped topics, cut definitions...)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fuzzing import ULOG_STRUCT_OPS, fuzz_one, judge_fused, mutate_ulog_structure, ulog_messages

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
LOGS = {"dataflash": "copter_short.bin", "tlog": "copter_mavlink.tlog", "ulog": "copter_px4.ulg",
        "csv": "copter_canonical.csv"}
N_PER_FORMAT = 4


@pytest.mark.parametrize("fmt", list(LOGS))
def test_seeded_mutants(fmt, tmp_path):
    data = (SAMPLES / LOGS[fmt]).read_bytes()
    for i in range(N_PER_FORMAT):
        r = fuzz_one(data, fmt, 2014, i, tmp_path)
        assert not r["problems"], (fmt, i, r["problems"])


@pytest.mark.parametrize("op", ULOG_STRUCT_OPS)
def test_ulog_structural_mutations(op, tmp_path):
    data = (SAMPLES / LOGS["ulog"]).read_bytes()
    rng = np.random.default_rng(7)
    for k in range(2):
        m = mutate_ulog_structure(data, rng, op)
        assert m != data
        (tmp_path / "s.ulg").write_bytes(m)
        from fuzzing import run_cli

        for args in (["inspect", tmp_path / "s.ulg"],
                     ["fuse", tmp_path / "s.ulg", "-o", tmp_path / f"o{k}", "--no-plots"]):
            r = run_cli(args)
            assert not r["traceback"], (op, k, r["exception"])
            assert r["exit"] in (0, 3) and (r["exit"] == 0 or len(r["errors"]) == 1), (op, r)
            if args[0] == "fuse" and r["exit"] == 0:
                assert judge_fused(tmp_path / f"o{k}") == []


@pytest.mark.parametrize("field", ["timestamp", "accelerometer_m_s2[0]"])
def test_ulog_renamed_field_is_a_clear_error_or_a_read(field, tmp_path):
    """The issue's reproducers: renaming 'timestamp' (KeyError at ulog.py:263 before) or a
    sensor field of sensor_combined."""
    data = (SAMPLES / LOGS["ulog"]).read_bytes()
    header, msgs = ulog_messages(data)
    from fuzzing import ulog_join, run_cli

    out = []
    for t, p in msgs:
        if t == ord("F") and p.startswith(b"sensor_combined:"):
            p = p.replace(b" " + field.encode() + b";", b" " + field.encode()[:-1] + b"X;", 1)
        out.append((t, p))
    (tmp_path / "r.ulg").write_bytes(ulog_join(header, out))
    r = run_cli(["fuse", tmp_path / "r.ulg", "-o", tmp_path / "o", "--no-plots"])
    assert not r["traceback"] and r["exit"] in (0, 3), r
