"""tlog reader: against a second implementation (pymavlink's sequential parser) on the dev
logs, synthetic logs with known answers (reboot, UNIX-time GPS, vehicle selection), and a
seeded fuzz test."""
import io
import struct
from collections import defaultdict

import numpy as np
import pytest

from baroins_cli.errors import InputError
from baroins_cli.io import detect_format, read_log
from baroins_cli.io.common import ReadOptions
from baroins_cli.io.mavlink import read_tlog
from fuzzing import mutated_reads

VTOL = "tlog/sitl_quadplane310dev_vtol.tlog"
CRCBUG = "tlog/damaged_ardusub410_crcbug_2023-04-18.tlog"


def _monotone_keep(t):
    t = np.asarray(t, float)
    keep = np.ones(len(t), bool)
    keep[1:] = t[1:] >= np.maximum.accumulate(t)[:-1]
    return keep


def _sequential(path, sysid=1, compid=1):
    """pymavlink's plain recv_msg loop: messages of one vehicle by type, and BAD_DATA count."""
    from pymavlink import mavutil
    m = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    by_type = defaultdict(list)
    bad = 0
    while True:
        msg = m.recv_msg()
        if msg is None:
            break
        if msg.get_type() == "BAD_DATA":
            bad += 1
            continue
        if (msg.get_srcSystem(), msg.get_srcComponent()) == (sysid, compid):
            by_type[msg.get_type()].append(msg)
    return by_type, bad


@pytest.fixture(scope="module")
def vtol(real_logs):
    path = real_logs / VTOL
    return path, read_log(path), _sequential(path)


@pytest.fixture(scope="module")
def crcbug(real_logs):
    path = real_logs / CRCBUG
    return path, read_log(path), _sequential(path)


# (stream kind, instance, message, time getter, value column, value getter)
CHECKS = [
    ("baro", 0, "SCALED_PRESSURE", lambda m: m.time_boot_ms / 1e3, "pressure_pa",
     lambda m: m.press_abs * 100.0),
    ("baro", 0, "SCALED_PRESSURE", lambda m: m.time_boot_ms / 1e3, "temperature_c",
     lambda m: m.temperature / 100.0),
    ("imu", 3, "RAW_IMU", lambda m: m.time_usec / 1e6, "acc_z_mps2",
     lambda m: m.zacc * 9.80665e-3),
    ("imu", 1, "SCALED_IMU2", lambda m: m.time_boot_ms / 1e3, "acc_x_mps2",
     lambda m: m.xacc * 9.80665e-3),
    ("attitude", 0, "ATTITUDE", lambda m: m.time_boot_ms / 1e3, "roll_rad", lambda m: m.roll),
    ("onboard", 0, "GLOBAL_POSITION_INT", lambda m: m.time_boot_ms / 1e3, "vz_mps",
     lambda m: -m.vz / 100.0),
    ("onboard", 1, "LOCAL_POSITION_NED", lambda m: m.time_boot_ms / 1e3, "alt_m", lambda m: -m.z),
]


@pytest.mark.parametrize("log", ["vtol", "crcbug"])
@pytest.mark.parametrize("kind, inst, mtype, tget, col, vget", CHECKS)
def test_streams_equal_sequential_pymavlink(log, kind, inst, mtype, tget, col, vget, request):
    _, fs, (seq, _) = request.getfixturevalue(log)
    msgs = seq.get(mtype, [])
    s = fs.get(kind, inst)
    if not msgs:
        assert s is None
        return
    t = np.array([tget(m) for m in msgs])
    v = np.array([vget(m) for m in msgs], float)
    keep = _monotone_keep(t)            # the documented rejection: out-of-order samples
    assert s is not None and s.origin == mtype
    assert len(s) == keep.sum()
    np.testing.assert_allclose(s.t_s, t[keep], rtol=0, atol=1e-9)
    np.testing.assert_allclose(s.data[col].to_numpy(), v[keep], rtol=1e-6, atol=1e-9)


def test_vtol_backward_jump_and_ranges(vtol):
    path, fs, (seq, bad) = vtol
    assert detect_format(path) == "tlog"
    assert bad == 0 and fs.damage.records_bad == 0
    # the 1-s backward jump: the 8th SCALED_PRESSURE goes back, it is rejected, times increase
    t_seq = np.array([m.time_boot_ms for m in seq["SCALED_PRESSURE"]]) / 1e3
    assert t_seq[7] < t_seq[6] - 0.9
    baro = fs.get("baro")
    assert len(baro) == len(t_seq) - 1 == 793
    assert np.all(np.diff(baro.t_s) > 0)
    assert fs.damage.records_rejected == 12
    assert baro.rate_hz == pytest.approx(4.17, abs=0.1)
    # vehicle clock, not receive time: seconds since boot (the SITL ran 608 s before)
    assert 600 < baro.t_s[0] < 620 and baro.t_s[-1] - baro.t_s[0] == pytest.approx(208.4, abs=1)
    # press_abs 938.2-944.8 hPa (MANIFEST); climb to 63 m above home
    p = baro.data["pressure_pa"]
    assert 93800 < p.min() < 93900 and 94400 < p.max() < 94500
    alt = baro.data["alt_m"]
    assert -5 < alt.min() < 1 and 50 < alt.max() < 70
    ref = fs.get("ref")
    assert 586 < ref.data["alt_m"].min() < 588 and 643 < ref.data["alt_m"].max() < 646
    assert len(ref) == sum(m.fix_type >= 3 for m in seq["GPS_RAW_INT"]) - 1
    # specific force at rest (first samples, on the ground): ~9.8, z about -9.8 (FRD)
    imu = fs.get("imu")
    acc = imu.data[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()[:20]
    assert np.median(np.linalg.norm(acc, axis=1)) == pytest.approx(9.8, abs=0.3)
    assert np.median(acc[:, 2]) < -9.0
    assert fs.meta["firmware"] == "ArduPlane V3.10.0-dev"
    assert fs.meta["lat_deg"] == pytest.approx(-35.36, abs=0.01)
    assert fs.get("truth") is None          # SIMSTATE (164) has no altitude


def test_crcbug_bad_data_and_sources(crcbug):
    path, fs, (seq, bad) = crcbug
    assert bad == 1967 and fs.damage.records_bad == 1967
    assert (fs.meta["sysid"], fs.meta["compid"]) == (1, 1)
    assert len(fs.meta["ignored_sources"]) == 4                # 5 sources -> one vehicle
    assert fs.meta["vehicle"] == "submarine"
    # SCALED_PRESSURE2 is the water-depth sensor: flagged and never primary
    b1 = fs.get("baro", 1)
    assert b1.data["pressure_pa"].median() > 102500
    assert any("not an air baro" in n for n in b1.notes)
    assert fs.primary["baro"] == 0 and fs.get("baro").instance == 0
    assert fs.get("baro").data["pressure_pa"].median() == pytest.approx(99600, abs=300)
    assert fs.get("ref") is None           # GPS fix 0 throughout
    assert len(fs.get("attitude")) == len(seq["ATTITUDE"]) == 6210


def test_ignores_gcs_and_honours_sysid(real_logs):
    path = real_logs / CRCBUG
    fs = read_tlog(path, ReadOptions(sysid=255, compid=190))
    assert (fs.meta["sysid"], fs.meta["compid"]) == (255, 190)
    assert fs.get("baro") is None
    with pytest.raises(InputError, match="sysid/compid 7/None"):
        read_tlog(path, ReadOptions(sysid=7))


# ------------------------------------------------------------------ synthetic logs ----------

def _writer():
    from pymavlink.dialects.v20 import ardupilotmega as mav
    return mav


def _tlog(msgs):
    """Build a tlog from (recv_s, sysid, compid, message) tuples with pymavlink's packer."""
    mav = _writer()
    out = io.BytesIO()
    links = {}
    for recv_s, sysid, compid, msg in msgs:
        link = links.setdefault((sysid, compid), mav.MAVLink(None, srcSystem=sysid,
                                                             srcComponent=compid))
        out.write(struct.pack(">Q", int(recv_s * 1e6)))
        out.write(msg.pack(link))
        link.seq = (link.seq + 1) % 256
    return out.getvalue()


def _hb(mav, typ=2, ap=3):
    return mav.MAVLink_heartbeat_message(typ, ap, 0, 0, 4, 3)


def test_reboot_keeps_longest_session():
    mav = _writer()
    msgs = [(1e9, 255, 190, _hb(mav, mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID))]
    t0 = 1e9
    for k in range(400):                   # session 1: 40 s at 10 Hz, boot clock 5..45 s
        tb = 5.0 + 0.1 * k
        if k % 10 == 0:
            msgs.append((t0 + tb, 1, 1, _hb(mav)))
        msgs.append((t0 + tb, 1, 1, mav.MAVLink_scaled_pressure_message(
            round(tb * 1000), 1000.0 - 0.01 * k, 0.0, 2000)))
    t1 = t0 + 100
    for k in range(150):                   # reboot: session 2, 15 s, boot clock 1..16 s
        tb = 1.0 + 0.1 * k
        msgs.append((t1 + tb, 1, 1, mav.MAVLink_scaled_pressure_message(
            round(tb * 1000), 990.0, 0.0, 2100)))
    fs = read_tlog(io.BytesIO(_tlog(msgs)))
    b = fs.get("baro")
    assert len(b) == 400
    np.testing.assert_allclose(b.t_s, 5.0 + 0.1 * np.arange(400), atol=1e-9)
    np.testing.assert_allclose(b.data["temperature_c"], 20.0)
    assert fs.meta["boot_sessions"] == 2
    assert any("reboot" in n for n in fs.damage.notes)
    assert fs.meta["ignored_sources"][0].startswith("255/190 (gcs")


def test_unix_time_gps_moved_to_boot_clock_and_vfr_hud_time():
    mav = _writer()
    unix0 = 1.7e9                           # UNIX seconds at boot
    msgs = []
    for k in range(50):
        tb = 10.0 + 0.2 * k
        recv = 5e8 + tb + 0.05              # receive clock, 50 ms latency
        msgs.append((recv, 1, 1, _hb(mav)))
        msgs.append((recv, 1, 1, mav.MAVLink_system_time_message(round((unix0 + tb) * 1e6),
                                                                 round(tb * 1000))))
        msgs.append((recv, 1, 1, mav.MAVLink_gps_raw_int_message(
            round((unix0 + tb) * 1e6), 3 if k >= 5 else 1, int(45.5e7), int(7.1e7),
            int((100.0 + k) * 1000), 100, 100, 0, 0, 12)))
        msgs.append((recv, 1, 1, mav.MAVLink_vfr_hud_message(0, 0, 0, 0, 50.0 + k, 0.5)))
    fs = read_tlog(io.BytesIO(_tlog(msgs)))
    ref = fs.get("ref")
    assert len(ref) == 45                  # fix_type < 3 dropped
    np.testing.assert_allclose(ref.t_s, 10.0 + 0.2 * np.arange(5, 50), atol=1e-5)
    np.testing.assert_allclose(ref.data["alt_m"], 100.0 + np.arange(5, 50), atol=1e-9)
    assert any("UNIX time" in n for n in ref.notes)
    assert fs.meta["lat_deg"] == pytest.approx(45.5)
    hud = fs.get("onboard")
    assert hud.origin == "VFR_HUD.alt"
    np.testing.assert_allclose(hud.t_s, 10.0 + 0.2 * np.arange(50), atol=1e-5)


def test_no_packets_is_input_error():
    with pytest.raises(InputError, match="no valid MAVLink packets"):
        read_tlog(io.BytesIO(b"\x00" * 100))


# ------------------------------------------------------------------------- fuzz -------------



def test_fuzz_mutated_tlog_reads_or_input_error(real_logs):
    data = (real_logs / VTOL).read_bytes()[:30000]        # ~750 records
    clean = read_tlog(io.BytesIO(data))
    got = [r for _, r in mutated_reads(read_tlog, data, np.random.default_rng(7), 300)]
    read = [fs.damage for fs in got if not isinstance(fs, InputError)]
    n_damaged = sum(1 for d in read
                    if d.records_bad or d.bytes_skipped or d.tail_bytes or d.records_rejected)
    assert len(read) > 250 and n_damaged > 200
    assert clean.damage.records_bad == 0


def test_synthetic_px4_style_messages_in_si():
    """HIGHRES_IMU, ATTITUDE_QUATERNION, SCALED_PRESSURE3, SIM_STATE written with pymavlink's
    packer (MAVLink 2, truncated payloads) come back in SI with known values."""
    from scipy.spatial.transform import Rotation
    mav = _writer()
    rng = np.random.default_rng(1)
    eul = rng.uniform([-0.5, -0.5, -3.0], [0.5, 0.5, 3.0], (30, 3))     # roll, pitch, yaw
    q_xyzw = Rotation.from_euler("ZYX", eul[:, ::-1]).as_quat()
    msgs = []
    for k in range(30):
        tb = 2.0 + 0.1 * k
        recv = 1e9 + tb
        msgs.append((recv, 1, 1, _hb(mav, mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)))
        msgs.append((recv, 1, 1, mav.MAVLink_highres_imu_message(
            round(tb * 1e6), 0.1, -0.2, -9.81, 0.01, 0.02, 0.03, 0, 0, 0, 1001.5, 0, 100.0,
            25.0, 0xFFFF, 0)))
        x, y, z, w = q_xyzw[k]
        msgs.append((recv, 1, 1, mav.MAVLink_attitude_quaternion_message(
            round(tb * 1000), w, x, y, z, 0, 0, 0, [0, 0, 0, 0])))
        msgs.append((recv, 1, 1, mav.MAVLink_scaled_pressure3_message(
            round(tb * 1000), 1000.0 - k, 0.0, 1234, 0)))
        msgs.append((recv + 0.01, 1, 1, mav.MAVLink_sim_state_message(
            w, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0, 0, 47.5, 8.5, 500.0 + k, 0, 0, 0, 0, -1.0,
            int(47.5e7), int(8.5e7))))
    fs = read_tlog(io.BytesIO(_tlog(msgs)))
    assert fs.meta["vehicle"] == "quadrotor" and fs.meta["autopilot"] == "px4"
    imu = fs.get("imu")
    assert imu.origin == "HIGHRES_IMU" and len(imu) == 30
    np.testing.assert_allclose(imu.t_s, 2.0 + 0.1 * np.arange(30), atol=1e-9)
    np.testing.assert_allclose(imu.data[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].iloc[0],
                               [0.1, -0.2, -9.81], rtol=1e-6)
    att = fs.get("attitude")
    assert att.origin == "ATTITUDE_QUATERNION"
    np.testing.assert_allclose(att.data[["roll_rad", "pitch_rad", "yaw_rad"]], eul, atol=1e-5)
    b3 = fs.get("baro", 2)
    assert b3.origin == "SCALED_PRESSURE3"
    np.testing.assert_allclose(b3.data["pressure_pa"], (1000.0 - np.arange(30)) * 100, rtol=1e-7)
    np.testing.assert_allclose(b3.data["temperature_c"], 12.34)
    hb = fs.get("baro", 3)
    assert hb.origin == "HIGHRES_IMU.abs_pressure"
    np.testing.assert_allclose(hb.data["pressure_pa"], 100150.0, rtol=1e-7)
    truth = fs.get("truth")
    np.testing.assert_allclose(truth.data["alt_m"], 500.0 + np.arange(30))
    np.testing.assert_allclose(truth.data["vz_mps"], 1.0)
    np.testing.assert_allclose(truth.t_s, 2.01 + 0.1 * np.arange(30), atol=1e-6)   # recv -> boot
    assert fs.damage.clean and fs.damage.tail_bytes == 0


def test_kinds_option_decodes_only_what_is_asked(real_logs):
    fs = read_tlog(real_logs / VTOL, ReadOptions(kinds=("baro",)))
    assert fs.kinds() == ["baro"] and len(fs.get("baro")) == 793
