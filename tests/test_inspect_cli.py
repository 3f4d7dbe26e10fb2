"""inspect on synthetic series (readers' own tests cover the real logs); format detection errors."""

import numpy as np
import pandas as pd
from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.inspect import describe, render_text
from baroins_cli.series import FlightSeries, Stream


def _fs(with_baro=True):
    t = np.arange(0, 30, 0.01)
    imu = pd.DataFrame({"t_s": t, "acc_x_mps2": 0 * t, "acc_y_mps2": 0 * t, "acc_z_mps2": -9.8 + 0 * t})
    att = pd.DataFrame({"t_s": t, "roll_rad": 0 * t, "pitch_rad": 0 * t, "yaw_rad": 0 * t})
    tb = np.concatenate([np.arange(0, 10, 0.1), np.arange(20, 30, 0.1)])
    st = [Stream("imu", 0, "IMU", imu), Stream("attitude", 0, "ATT", att)]
    if with_baro:
        st.append(Stream("baro", 0, "BARO", pd.DataFrame({"t_s": tb, "alt_m": np.linspace(0, 5, len(tb))})))
    return FlightSeries("dataflash", st, meta={"vehicle": "copter", "firmware": "X 1.0"}, path="x.bin")


def test_describe_counts_rates_gaps_and_uses():
    d = describe(_fs())
    src = {(s["kind"], s["instance"]): s for s in d["sources"]}
    assert src[("imu", 0)]["samples"] == 3000 and abs(src[("imu", 0)]["rate_hz"] - 100) < 1e-6
    b = src[("baro", 0)]
    assert b["samples"] == 200 and len(b["gaps"]) == 1 and abs(b["gaps"][0]["length_s"] - 10.1) < 1e-6
    assert b["ranges"]["alt_m"] == [0.0, 5.0]
    assert d["uses"]["fuse"]["usable"] and not d["uses"]["fit"]["usable"]
    assert "reference altitude" in d["uses"]["fit"]["missing"][0]
    txt = render_text(d)
    assert "fit: NOT usable, missing a reference altitude" in txt
    assert abs(d["duration_s"] - 29.99) < 1e-9


def test_describe_no_baro():
    d = describe(_fs(with_baro=False))
    assert not d["uses"]["fuse"]["usable"] and "barometer" in d["uses"]["fuse"]["missing"][0]


def test_inspect_cli_errors(tmp_path):
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    r = CliRunner().invoke(cli, ["inspect", str(empty)])
    assert r.exit_code == 3
    assert r.output.strip().splitlines() == [f"Error: {empty} is empty (0 bytes); give a flight log "
                                             f"(.bin, .tlog, .ulg or .csv)"]
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(range(256)) * 10)
    r = CliRunner().invoke(cli, ["inspect", str(junk)])
    assert r.exit_code == 3 and "not DataFlash" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(cli, ["inspect", str(tmp_path / "nope.bin")])
    assert r.exit_code == 3 and "does not exist" in r.output
