"""fit on the dev-set real logs (read_log + align): finite, plausible values or a clear exit 3."""
import json
import math

import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.config import load_config

GPS_LOGS = [
    "bin/ap_copter33dev_2014_pxf_gpsflight_218.BIN",
    "bin/ap_copter344rc1_pixhawk_nkf1_log0036.bin",
    "bin/ap_copter367_chibios_dualbaro_log0041.bin",
]


@pytest.mark.parametrize("name", GPS_LOGS)
def test_real_gps_logs_give_plausible_values_or_say_why_not(real_logs, tmp_path, name):
    log = real_logs / name
    out = tmp_path / "fit.toml"
    res = CliRunner().invoke(cli, ["fit", str(log), "--json", "-o", str(out), "--method", "acf"])
    if res.exit_code == 3:
        assert res.output.startswith("Error: ")
        assert "too short" in res.output or "no reference altitude" in res.output
        return
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    for f in (d["baro_error"],):
        assert 1e-4 < f["sigma2_m2"] < 1e4            # a copter's baro error: cm^2 .. 100 m std
        assert 1e-4 < f["beta_per_s"] < 10.0
        assert 0.0 <= f["omega_rad_per_s"] < math.pi / f["dt_s"]
        assert 0.0 < f["white_noise_std_m"] < 50.0
        lo, hi = f["ci95"]["sigma2_m2"]
        assert lo <= f["sigma2_m2"] <= hi
    # these logs are minutes long against correlation times of tens of seconds: it must say so
    assert any("too short for the correlation time" in w for w in d["warnings"])
    cfg = load_config(out)
    assert cfg["baro_error"]["sigma2_m2"] == d["config"]["baro_error"]["sigma2_m2"]
    assert cfg["baro_error"]["white_noise_std_m"] == d["config"]["baro_error"]["white_noise_std_m"]
    assert cfg["accelerometer"]["psd_m2_per_s3"] > 0
    if d["accelerometer"]["estimated"]:
        # a MEMS accelerometer: 20 ug/rtHz .. 5 mg/rtHz
        assert (2e-4) ** 2 < d["accelerometer"]["psd_m2_per_s3"] < (5e-2) ** 2
    assert d["input"]["sources"]["ref"]


def test_real_log_without_baro_exits_3(real_logs):
    res = CliRunner().invoke(cli, ["fit", str(real_logs / "bin/ap_plane312beta_2014_pxf_nobaro_329.BIN")])
    assert res.exit_code == 3
    assert res.output.startswith("Error: no barometer")


@pytest.mark.parametrize("name", GPS_LOGS)
def test_real_gps_logs_with_mle_write_what_they_determine(real_logs, tmp_path, name):
    """The default method on the same logs: exit 0; every determined parameter inside its own
    interval and plausible for a copter; the written config holds exactly the determined ones."""
    out = tmp_path / "fit.toml"
    res = CliRunner().invoke(cli, ["fit", str(real_logs / name), "--json", "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    p = d["parameters"]
    assert p["white_noise_std_m"]["determined"] and p["accel_psd_m2_per_s3"]["determined"]
    cfg = load_config(out)
    for k, e in p.items():
        if e["determined"]:
            assert e["ci95"][0] <= e["value"] <= e["ci95"][1], (k, e)
        key = e["config_key"]
        if key is not None:
            sec, kk = key.split(".")
            written = f"{kk} =" in out.read_text()
            assert written == e["determined"], (k, e)
            if written:
                assert cfg[sec][kk] == e["value"]
    assert 1e-4 < p["accel_psd_m2_per_s3"]["value"] < 10.0
    assert 0.0 < p["white_noise_std_m"]["value"] < 50.0
