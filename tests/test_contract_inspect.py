"""Contract test: ``baroins inspect`` on every real dev-set log (exit 0 when fuse or fit can use
it, 3 with the reason otherwise) and on the shipped sample logs; facts a flight-test engineer
reads off the table (MANIFEST.md gives them for each log)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli

REPO = Path(__file__).resolve().parents[1]
UNUSABLE = {"ap_plane312beta_2014_pxf_nobaro_329.BIN": "barometer"}


def _no_nan(x):
    raise ValueError(f"--json output holds {x}: not strict JSON")


def _inspect(path, *extra):
    return CliRunner().invoke(cli, ["inspect", str(path), *extra])


def test_inspect_every_real_log(real_logs):
    logs = sorted(p for p in real_logs.glob("*/*") if p.suffix.lower() in (".bin", ".tlog", ".ulg", ".csv"))
    assert len(logs) >= 12
    seen = {}
    for p in logs:
        r = _inspect(p, "--json")
        assert "Traceback" not in r.output, p
        if p.name in UNUSABLE:
            assert r.exit_code == 3, (p, r.output[-500:])
            err = [ln for ln in r.output.splitlines() if ln.startswith("Error:")]
            assert len(err) == 1 and UNUSABLE[p.name] in err[0]
            continue
        assert r.exit_code == 0, (p, r.output[-500:])
        seen[p.name] = json.loads(r.output, parse_constant=_no_nan)      # strict JSON
    d = seen["ap_copter367_chibios_dualbaro_log0041.bin"]
    baro = [s for s in d["sources"] if s["kind"] == "baro"]
    assert len(baro) >= 2 and all(abs(s["rate_hz"] - 10) < 0.5 for s in baro)
    assert any(abs(g["length_s"] - 21.3) < 0.5 for g in baro[0]["gaps"])     # logging paused
    d = seen["px4_cubeorange_vtol_sample_log_small.ulg"]
    assert 6.0 < d["duration_s"] < 7.0                                       # data topics only
    d = seen["damaged_ardusub410_crcbug_2023-04-18.tlog"]
    assert d["damage"]["records_bad"] == 1967
    assert not d["uses"]["fit"]["usable"]                                   # no GPS fix
    assert any("2.0 Hz" in w for w in d["warnings"])                        # IMU too slow
    assert d["uses"]["fuse"]["scored_against"] is None
    d = seen["ap_copter33dev_2014_pxf_gpsflight_218.BIN"]
    ref = next(s for s in d["sources"] if s["kind"] == "ref")
    assert ref["t_start_s"] < 1000                                           # GPS.T, not time of week
    for name in ("sitl_plane47dev_simtruth_climb70m_00000012.BIN", "sitl_copter47dev_simtruth_climb9m_00000009.BIN"):
        assert seen[name]["uses"]["fuse"]["scored_against"] == "truth"


def test_inspect_text_table_is_aligned():
    r = _inspect(REPO / "sample_logs" / "copter_short.bin")
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("source"))
    col = lines[head].index("main range")
    rows = [ln for ln in lines[head + 1:] if ln and not ln.startswith(" ") and "[" in ln.split()[0]]
    assert rows and all(ln[col - 2:col] == "  " for ln in rows), rows      # no column runs into the next
    imu = next(ln for ln in rows if ln.startswith("imu[0]"))
    assert "acc_z_mps2" in imu                                               # the vertical axis, ~ -9.8


def test_inspect_cut_log_is_not_called_usable(tmp_path):
    p = tmp_path / "cut.ulg"
    p.write_bytes((REPO / "sample_logs" / "copter_px4.ulg").read_bytes()[:3000])
    r = _inspect(p)
    assert r.exit_code == 3
    assert "fuse: NOT usable, too short" in r.output
    err = [ln for ln in r.output.splitlines() if ln.startswith("Error:")]
    assert len(err) == 1 and "too short" in err[0]


def test_json_has_no_nan():
    import numpy as np

    from baroins_cli.commands.inspect import _finite

    d = _finite({"a": float("nan"), "b": [1.0, np.float64("inf"), np.int64(3)], "c": "x"})
    assert d == {"a": None, "b": [1.0, None, 3], "c": "x"}
    json.dumps(d, allow_nan=False)
