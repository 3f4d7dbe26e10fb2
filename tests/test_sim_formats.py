"""Simulator writers: every format read back by pymavlink / pyulog and by our readers, to the
format's precision; the truth CSV; the CLI; the shipped sample logs.

Precision per field is the format's: float32 fields compare to the float32 of the simulated
value; centidegrees (DataFlash 'c'/'C') to 0.005 deg; centimetres ('e') to 0.005 m; 1e-7
degrees ('L') to 0.5e-7 deg; MAVLink mm to 0.5 mm, cm/s to 0.5 cm/s.
"""
import importlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.sim import simulate, write_sim
from baroins_cli.sim.trajectory import euler_to_quat
from baroins_cli.sim.writers import truth_path

REPO = Path(__file__).resolve().parents[1]
F32 = np.float32


@pytest.fixture(scope="module")
def sim():
    return simulate("copter", duration_s=100.0, seed=21, imu_rate_hz=100.0, att_rate_hz=25.0,
                    baro_rate_hz=20.0, truth_rate_hz=25.0)


def _col(fs, kind, col):
    return fs.get(kind).data[col].to_numpy()


def _f32(x):
    return np.asarray(x, dtype=float).astype(F32).astype(float)


def _by_type(reader) -> dict:
    """Every message a pymavlink reader (DFReader, mavlink_connection) gives: type -> list."""
    out = {}
    for m in iter(reader.recv_msg, None):
        out.setdefault(m.get_type(), []).append(m)
    return out


def _read_df(path):
    from pymavlink import DFReader
    msgs = _by_type(DFReader.DFReader_binary(str(path)))
    return {k: pd.DataFrame([m.to_dict() for m in v]) for k, v in msgs.items()}


def test_dataflash_read_by_pymavlink(sim, tmp_path):
    path = tmp_path / "s.bin"
    write_sim(sim, path)
    m = _read_df(path)
    fs, p = sim.series, sim.params
    assert m["MSG"]["Message"].iloc[0] == "baroins-sim V0.1 copter"
    assert set(m["FMT"]["Name"]) >= {"FMT", "FMTU", "UNIT", "MULT", "IMU", "ATT", "BARO", "GPS",
                                     "SIM", "SIM2", "MSG", "PARM"}
    imu = m["IMU"]
    np.testing.assert_array_equal(imu["TimeUS"] / 1e6, _col(fs, "imu", "t_s"))
    for a, c in zip("XYZ", "xyz"):
        np.testing.assert_array_equal(imu[f"Acc{a}"], _f32(_col(fs, "imu", f"acc_{c}_mps2")))
        np.testing.assert_array_equal(imu[f"Gyr{a}"], _f32(_col(fs, "imu", f"gyr_{c}_radps")))
    att = m["ATT"]
    np.testing.assert_array_equal(att["TimeUS"] / 1e6, _col(fs, "attitude", "t_s"))
    np.testing.assert_allclose(att["Roll"], np.degrees(_col(fs, "attitude", "roll_rad")), atol=0.00501)
    np.testing.assert_allclose(att["Pitch"], np.degrees(_col(fs, "attitude", "pitch_rad")), atol=0.00501)
    dyaw = (att["Yaw"] - np.degrees(_col(fs, "attitude", "yaw_rad")) + 180) % 360 - 180
    assert np.abs(dyaw).max() <= 0.00501
    baro = m["BARO"]
    np.testing.assert_array_equal(baro["TimeUS"] / 1e6, _col(fs, "baro", "t_s"))
    np.testing.assert_array_equal(baro["Alt"], _f32(_col(fs, "baro", "alt_m") - p.home_alt_m))
    np.testing.assert_array_equal(baro["AltAMSL"], _f32(_col(fs, "baro", "alt_m")))
    np.testing.assert_array_equal(baro["Press"], _f32(_col(fs, "baro", "pressure_pa")))
    np.testing.assert_allclose(baro["Temp"], _col(fs, "baro", "temperature_c"), atol=0.00501)
    gps = m["GPS"]
    np.testing.assert_allclose(gps["Alt"], _col(fs, "ref", "alt_m"), atol=0.00501)
    np.testing.assert_allclose(gps["Lat"], _col(fs, "ref", "lat_deg"), atol=0.51e-7)
    np.testing.assert_allclose(gps["VZ"], _f32(-_col(fs, "ref", "vz_mps")), atol=1e-6)
    assert (gps["Status"] == 3).all()
    sim_ = m["SIM"]
    np.testing.assert_array_equal(sim_["Alt"], _f32(_col(fs, "truth", "alt_m")))
    np.testing.assert_array_equal(m["SIM2"]["PD"], _f32(_col(fs, "truth", "pd_m")))
    np.testing.assert_array_equal(m["SIM2"]["VD"], _f32(_col(fs, "truth", "vd_mps")))
    # FMTU units made it: pymavlink knows IMU's instance field from the '#' unit
    from pymavlink import DFReader
    d = DFReader.DFReader_binary(str(path))
    fmt = d.formats[d.name_to_id["IMU"]]
    assert fmt.instance_field == "I"


def test_tlog_read_by_pymavlink(sim, tmp_path):
    from pymavlink import mavutil
    path = tmp_path / "s.tlog"
    write_sim(sim, path)
    msgs = _by_type(mavutil.mavlink_connection(str(path)))
    assert "BAD_DATA" not in msgs
    fs = sim.series
    hb = msgs["HEARTBEAT"][0]
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == 2
    assert msgs["STATUSTEXT"][0].text == "baroins-sim V0.1 copter"
    hi = msgs["HIGHRES_IMU"]
    np.testing.assert_array_equal([x.time_usec / 1e6 for x in hi], _col(fs, "imu", "t_s"))
    np.testing.assert_array_equal([x.zacc for x in hi], _f32(_col(fs, "imu", "acc_z_mps2")))
    at = msgs["ATTITUDE"]
    np.testing.assert_array_equal([x.time_boot_ms / 1e3 for x in at], _col(fs, "attitude", "t_s"))
    np.testing.assert_array_equal([x.roll for x in at], _f32(_col(fs, "attitude", "roll_rad")))
    sp = msgs["SCALED_PRESSURE"]
    np.testing.assert_array_equal([x.press_abs for x in sp], _f32(_col(fs, "baro", "pressure_pa") / 100))
    np.testing.assert_allclose([x.temperature / 100 for x in sp], _col(fs, "baro", "temperature_c"),
                               atol=0.00501)
    gp = msgs["GPS_RAW_INT"]
    np.testing.assert_allclose([x.alt / 1e3 for x in gp], _col(fs, "ref", "alt_m"), atol=0.00051)
    ss = msgs["SIM_STATE"]
    np.testing.assert_array_equal([x.alt for x in ss], _f32(_col(fs, "truth", "alt_m")))
    # baro samples coincide with every 5th IMU sample; those carry abs_pressure, flagged
    flagged = [x for x in hi if x.fields_updated & (1 << 9)]
    assert len(flagged) == len(sp)
    np.testing.assert_array_equal([x.abs_pressure for x in flagged], [x.press_abs for x in sp])


def test_ulog_read_by_pyulog(sim, tmp_path):
    from pyulog import ULog
    path = tmp_path / "s.ulg"
    write_sim(sim, path)
    u = ULog(str(path))
    assert not u.file_corruption
    assert u.msg_info_dict["sys_name"] == "baroins-sim"
    assert u.logged_messages[0].message == "baroins-sim V0.1 copter"
    fs, p = sim.series, sim.params
    sc = u.get_dataset("sensor_combined").data
    np.testing.assert_array_equal(sc["timestamp"] / 1e6, _col(fs, "imu", "t_s"))
    for i, c in enumerate("xyz"):
        np.testing.assert_array_equal(sc[f"accelerometer_m_s2[{i}]"], _f32(_col(fs, "imu", f"acc_{c}_mps2")))
        np.testing.assert_array_equal(sc[f"gyro_rad[{i}]"], _f32(_col(fs, "imu", f"gyr_{c}_radps")))
    va = u.get_dataset("vehicle_attitude").data
    q = euler_to_quat(*(_col(fs, "attitude", c) for c in ("roll_rad", "pitch_rad", "yaw_rad")))
    for i in range(4):
        np.testing.assert_array_equal(va[f"q[{i}]"], _f32(q[:, i]))
    ad = u.get_dataset("vehicle_air_data").data
    np.testing.assert_array_equal(ad["baro_alt_meter"], _f32(_col(fs, "baro", "alt_m")))
    np.testing.assert_array_equal(ad["baro_pressure_pa"], _f32(_col(fs, "baro", "pressure_pa")))
    gp = u.get_dataset("vehicle_gps_position").data
    assert gp["alt"].dtype == np.int32
    np.testing.assert_allclose(gp["alt"] / 1e3, _col(fs, "ref", "alt_m"), atol=0.00051)
    assert (gp["fix_type"] == 3).all()
    gt = u.get_dataset("vehicle_local_position_groundtruth").data
    np.testing.assert_array_equal(gt["z"], _f32(_col(fs, "truth", "pd_m")))
    np.testing.assert_allclose(gt["ref_alt"] - gt["z"], _col(fs, "truth", "alt_m"), atol=1e-3)


READER_MODULE = {"bin": "baroins_cli.io.dataflash", "tlog": "baroins_cli.io.mavlink",
                 "ulg": "baroins_cli.io.ulog", "csv": "baroins_cli.io.csv"}
# atol per format: float32 fields ~1e-6 relative, ATT centidegrees, GPS cm (bin) or mm
TOL = {
    "bin": dict(acc=1e-5, att=np.radians(0.00501), baro=1e-4, ref=0.00501, truth=1e-4),
    "tlog": dict(acc=1e-5, att=1e-6, baro=2e-3, ref=0.00051, truth=1e-4),   # hPa float32
    "ulg": dict(acc=1e-5, att=1e-5, baro=1e-4, ref=0.00051, truth=1e-4),
    "csv": dict(acc=0.0, att=0.0, baro=0.0, ref=0.0, truth=0.0),
}


@pytest.mark.parametrize("ext", ["bin", "tlog", "ulg", "csv"])
def test_our_readers_read_the_simulator(sim, tmp_path, ext):
    """simulate -> file -> baroins_cli.io.read_log -> the simulator's values.

    Baro altitude is compared up to a constant: each format has its own datum (DataFlash
    BARO.Alt is above home, tlog pressure is converted above the first samples, ULog and CSV
    carry the indicated AMSL altitude)."""
    try:
        importlib.import_module(READER_MODULE[ext])
    except ImportError:
        pytest.skip(f"reader {READER_MODULE[ext]} not on this branch yet")
    from baroins_cli.io import read_log
    path = tmp_path / f"s.{ext}"
    write_sim(sim, path)
    got = read_log(path)
    tol = TOL[ext]
    fs = sim.series

    def same_clock(kind):
        a, b = got.get(kind), fs.get(kind)
        assert a is not None, f"{ext}: no {kind} stream"
        np.testing.assert_allclose(a.t_s, b.t_s, atol=1e-6, rtol=0)   # 1 us
        return a.data, b.data

    a, b = same_clock("imu")
    for c in ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2"):
        np.testing.assert_allclose(a[c], b[c], atol=tol["acc"], rtol=0)
    a, b = same_clock("attitude")
    for c in ("roll_rad", "pitch_rad"):
        np.testing.assert_allclose(a[c], b[c], atol=tol["att"], rtol=0)
    dyaw = (a["yaw_rad"] - b["yaw_rad"] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(dyaw).max() <= tol["att"] + 1e-12
    a, b = same_clock("baro")
    d = a["alt_m"].to_numpy() - b["alt_m"].to_numpy()
    np.testing.assert_allclose(d - np.median(d), 0.0, atol=tol["baro"])
    a, b = same_clock("ref")
    np.testing.assert_allclose(a["alt_m"], b["alt_m"], atol=tol["ref"], rtol=0)
    a, b = same_clock("truth")
    np.testing.assert_allclose(a["alt_m"], b["alt_m"], atol=tol["truth"], rtol=0)
    if "vz_mps" in a:
        np.testing.assert_allclose(a["vz_mps"], b["vz_mps"], atol=1e-5 if ext != "csv" else 0)
    lat = got.meta.get("lat_deg")
    if lat is not None:
        assert lat == pytest.approx(sim.params.lat_deg, abs=1e-6)


def test_truth_csv(sim, tmp_path):
    path = tmp_path / "flight.ulg"
    paths = write_sim(sim, path)
    assert paths == [path, tmp_path / "flight.truth.csv"] and truth_path(path) == paths[1]
    t = pd.read_csv(paths[1])
    assert list(t.columns[:4]) == ["time_s", "alt_m", "vz_mps", "baro_error_m"]
    assert "acc_bias_down_mps2" in t and "acc_bias_x_mps2" in t
    baro = sim.series.get("baro").data
    np.testing.assert_allclose(t["time_s"], baro["t_s"], atol=1e-9)
    # the truth CSV keeps 7 decimals (rounding <= 5e-8 per value)
    np.testing.assert_allclose(baro["alt_m"] - t["alt_m"], t["baro_error_m"], atol=2e-7)
    np.testing.assert_allclose(t["baro_gm_error_m"] + t["baro_white_error_m"], t["baro_error_m"], atol=2e-7)
    # on the ground (level), the down bias is the body z bias
    assert t["acc_bias_down_mps2"].iloc[0] == pytest.approx(sim.params.acc_bias_mps2[2], abs=1e-12)


def test_cli_simulate_writes_log_and_truth(tmp_path):
    out = tmp_path / "a.bin"
    r = CliRunner().invoke(cli, ["simulate", "-o", str(out), "--duration", "100", "--seed", "3",
                                 "--imu-rate", "100", "--acc-bias", "0.1,0,0.2", "--baro-sigma", "1.5"])
    assert r.exit_code == 0, r.output
    assert out.exists() and (tmp_path / "a.truth.csv").exists()
    t = pd.read_csv(tmp_path / "a.truth.csv")
    assert t["acc_bias_z_mps2"].iloc[0] == 0.2
    m = _read_df(out)
    assert len(m["IMU"]) == 10000
    # same seed through the API gives the same numbers
    api = simulate("copter", duration_s=100, seed=3, imu_rate_hz=100, acc_bias_mps2=(0.1, 0, 0.2),
                   baro_sigma_m=1.5)
    np.testing.assert_array_equal(m["IMU"]["AccZ"], _f32(_col(api.series, "imu", "acc_z_mps2")))


def test_cli_simulate_errors(tmp_path):
    r = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "a.txt")])
    assert r.exit_code == 2
    assert "Error: cannot tell the format from 'a.txt'" in r.output
    r = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "a.bin"), "--duration", "10"])
    assert r.exit_code == 2 and "give at least 80 s" in r.output
    r = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "a.bin"), "--acc-bias", "1,2"])
    assert r.exit_code == 2 and "three numbers X,Y,Z" in r.output
    assert not list(tmp_path.iterdir())                       # nothing half-written
    r = CliRunner().invoke(cli, ["simulate", "--help"])
    assert r.exit_code == 0 and "baroins simulate -o" in r.output


def test_an_hour_at_400_hz_writes(tmp_path):
    """Scale smoke test (no timing assertion; speed is measured in benchmarks/): a long,
    fast-rate DataFlash log is complete and ordered."""
    r = simulate("paper", duration_s=900.0, seed=1, imu_rate_hz=400.0)
    path = tmp_path / "long.bin"
    write_sim(r, path, truth=False)
    from baroins_cli.sim.writers.dataflash import record_length
    n = {k: len(r.series.get(kind)) for k, kind in
         (("IMU", "imu"), ("ATT", "attitude"), ("BARO", "baro"), ("GPS", "ref"), ("SIM", "truth"))}
    n["SIM2"] = n["SIM"]
    body = sum(n[k] * record_length(k) for k in n)
    assert path.stat().st_size > body and path.stat().st_size < body + 20_000
    raw = np.frombuffer(path.read_bytes(), dtype=np.uint8)
    # every IMU record header is in place: count A3 95 <IMU id> triples
    from baroins_cli.sim.writers.dataflash import MESSAGES
    hits = np.flatnonzero((raw[:-2] == 0xA3) & (raw[1:-1] == 0x95) & (raw[2:] == MESSAGES["IMU"][0]))
    assert len(hits) >= n["IMU"]


SAMPLE_DIR = REPO / "sample_logs"


def test_sample_logs_are_shipped_small_and_documented():
    from baroins_cli.sim.samples import SAMPLES, command_line
    readme = (SAMPLE_DIR / "README.md").read_text()
    total = 0
    for name in SAMPLES:
        log = SAMPLE_DIR / name
        assert log.exists(), f"{name} missing: run python -m baroins_cli.sim.samples"
        assert truth_path(log).exists()
        assert log.stat().st_size <= 2_000_000
        total += log.stat().st_size + truth_path(log).stat().st_size
        assert f"`{command_line(name)}`" in readme
    assert total <= 8_500_000
    assert "copter_short.bin" in SAMPLES


def test_sample_log_matches_a_fresh_simulation():
    """sample_logs/copter_short.bin is what its seeded command produces today (decoded values,
    so the check does not depend on byte-identical floating point across machines)."""
    from baroins_cli.sim.samples import SAMPLES
    kw = dict(SAMPLES["copter_short.bin"])
    r = simulate(kw.pop("profile"), **kw)
    m = _read_df(SAMPLE_DIR / "copter_short.bin")
    np.testing.assert_allclose(m["IMU"]["AccZ"], _f32(_col(r.series, "imu", "acc_z_mps2")), rtol=1e-6)
    np.testing.assert_allclose(m["BARO"]["AltAMSL"], _f32(_col(r.series, "baro", "alt_m")), rtol=1e-7)
    np.testing.assert_allclose(m["SIM"]["Alt"], _f32(_col(r.series, "truth", "alt_m")), rtol=1e-7)
    t = pd.read_csv(SAMPLE_DIR / "copter_short.truth.csv")
    np.testing.assert_allclose(t["baro_error_m"], r.truth.baro_error_m, atol=1e-6)


def test_cli_and_samples_module_give_the_same_bytes(tmp_path):
    from baroins_cli.sim.samples import command_line, generate
    name = "copter_mavlink.tlog"
    generate(tmp_path / "a", names=[name])
    args = command_line(name, str(tmp_path / "b")).split()[1:]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert (truth_path(tmp_path / "a" / name).read_bytes()
            == truth_path(tmp_path / "b" / name).read_bytes())
