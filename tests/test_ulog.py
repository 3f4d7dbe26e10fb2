"""ULog reader: against a second read (pyulog without a topic filter) on the dev logs, unit
conversions with known answers, data span vs header span, and a seeded fuzz test."""
import io

import numpy as np
import pytest

from baroins_cli.errors import InputError
from baroins_cli.io import detect_format, read_log
from baroins_cli.io.ulog import read_ulog
from fuzzing import mutated_reads

SMALL = "ulg/px4_cubeorange_vtol_sample_log_small.ulg"
TAGGED = "ulg/px4_sitl_groundtruth_sample_logging_tagged.ulg"


def _full(path):
    """pyulog's complete parse (no filter): {(topic, multi_id): data dict}."""
    import pyulog
    u = pyulog.ULog(str(path))
    return u, {(d.name, d.multi_id): d.data for d in u.data_list}


@pytest.fixture(scope="module", params=[SMALL, TAGGED])
def log(request, real_logs):
    path = real_logs / request.param
    return request.param, read_log(path), _full(path)


def test_counts_and_values_equal_full_pyulog(log):
    name, fs, (u, full) = log
    sc = full[("sensor_combined", 0)]
    imu = fs.get("imu")
    assert len(imu) == len(sc["timestamp"])
    np.testing.assert_allclose(imu.t_s, (sc["timestamp"] + sc["accelerometer_timestamp_relative"])
                               * 1e-6, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(imu.data["acc_z_mps2"], sc["accelerometer_m_s2[2]"])
    vad = full[("vehicle_air_data", 0)]
    baro = fs.get("baro")
    assert baro.origin == "vehicle_air_data[0]" and len(baro) == len(vad["timestamp"])
    np.testing.assert_array_equal(baro.data["alt_m"], vad["baro_alt_meter"])
    att = fs.get("attitude")
    va = full[("vehicle_attitude", 0)]
    assert len(att) == len(va["timestamp"])
    # quaternion -> Euler against scipy's independent implementation
    from scipy.spatial.transform import Rotation
    q = np.stack([va["q[1]"], va["q[2]"], va["q[3]"], va["q[0]"]], axis=1)   # x, y, z, w
    eul = Rotation.from_quat(q).as_euler("ZYX")
    np.testing.assert_allclose(att.data["yaw_rad"], eul[:, 0], atol=1e-5)
    np.testing.assert_allclose(att.data["pitch_rad"], eul[:, 1], atol=1e-5)
    np.testing.assert_allclose(att.data["roll_rad"], eul[:, 2], atol=1e-5)
    gps = full[("vehicle_gps_position", 0)]
    ref = fs.get("ref")
    assert len(ref) == int((gps["fix_type"] >= 3).sum())
    for j in (0, 1):
        sb = full[("sensor_baro", j)]
        s = [x for x in fs.all("baro") if x.origin == f"sensor_baro[{j}]"][0]
        assert len(s) == len(sb["timestamp"])
        # Pa inside: ~1003 mbar (old PX4) and ~95600 Pa (SITL) both come out in Pa
        assert 9.0e4 < s.data["pressure_pa"].median() < 1.05e5
    lp = full[("vehicle_local_position", 0)]
    on = fs.get("onboard")
    assert len(on) == len(lp["timestamp"])
    np.testing.assert_allclose(on.data["vz_mps"], -lp["vz"].astype(float))
    # the header span is the same as pyulog's full parse
    assert fs.meta["header_duration_s"] == pytest.approx((u.last_timestamp - u.start_timestamp)
                                                         * 1e-6, abs=1e-6)
    # specific force at rest (both logs sit on the ground): |f| ~ 9.8, z ~ -9.8 (FRD)
    acc = imu.data[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()
    assert np.median(np.linalg.norm(acc, axis=1)) == pytest.approx(9.75, abs=0.15)
    assert np.median(acc[:, 2]) < -9.4
    assert imu.rate_hz > 180


def test_small_log_gps_mm_and_spans(real_logs):
    path = real_logs / SMALL
    assert detect_format(path) == "ulog"
    fs = read_ulog(path)
    ref = fs.get("ref")
    # int32 mm 62 938 .. 66 814 -> metres
    assert ref.data["alt_m"].min() == pytest.approx(62.938)
    assert ref.data["alt_m"].max() == pytest.approx(66.814)
    assert ref.rate_hz == pytest.approx(5, abs=0.3)
    baro = fs.get("baro")
    assert 85.7 < baro.data["alt_m"].min() and baro.data["alt_m"].max() < 86.5
    m = fs.meta
    assert m["header_duration_s"] == pytest.approx(1174.06, abs=0.01)
    assert 20.3 <= m["data_start_s"] < 20.4 and 26.8 < m["data_end_s"] < 26.9
    assert m["data_span_s"] == pytest.approx(6.5, abs=0.05)
    assert any("header span" in n for n in m["notes"])
    assert "1 logging dropout" in fs.damage.summary()
    assert m["lat_deg"] == pytest.approx(63.417, abs=1e-3)
    assert m["firmware"].startswith("PX4 v1.11")
    notes = [n for s in fs.all("baro") for n in s.notes]
    assert any("mbar" in n for n in notes)


def test_groundtruth_topics(real_logs):
    fs = read_ulog(real_logs / TAGGED)
    truth = fs.all("truth")
    assert [s.origin for s in truth] == ["vehicle_local_position_groundtruth",
                                        "vehicle_global_position_groundtruth"]
    assert len(truth[0]) == 540 and len(truth[1]) == 109
    assert np.all(np.abs(truth[0].data["alt_m"]) < 0.01)      # sits on the ground
    assert fs.meta["vehicle"] == "quadrotor"
    assert fs.meta["lat_deg"] == pytest.approx(47.3977, abs=1e-4)
    # GPS fix goes 0 -> 2 -> 3: only the 3D-fix samples are a reference
    assert fs.get("ref").data["fix"].min() >= 3


def test_bytesio_same_as_path(real_logs):
    path = real_logs / TAGGED
    a = read_ulog(path)
    b = read_log(io.BytesIO(path.read_bytes()))
    assert [len(s) for s in a.streams] == [len(s) for s in b.streams]
    assert a.meta["header_duration_s"] == b.meta["header_duration_s"]


def test_not_a_ulog_is_input_error():
    with pytest.raises(InputError, match="not a readable ULog"):
        read_ulog(io.BytesIO(b"ULog\x01\x12\x35\x01" + b"\x00" * 3))




def test_fuzz_mutated_ulog_reads_or_input_error(real_logs):
    data = (real_logs / SMALL).read_bytes()[:250_000]     # definitions + the start of the data
    got = [r for _, r in mutated_reads(read_ulog, data, np.random.default_rng(11), 200)]
    assert sum(not isinstance(r, InputError) for r in got) > 100


def test_truncated_ulog_reads_the_part_before_the_cut(real_logs):
    data = (real_logs / TAGGED).read_bytes()
    full = read_ulog(io.BytesIO(data))
    from baroins_cli.io import read_log

    cut = read_log(io.BytesIO(data[: len(data) * 6 // 10 + 20]), fmt="ulog")
    end = max(s.t_s[-1] for s in cut.streams)
    assert cut.damage.tail_bytes > 0
    assert f"the file is cut short, its data stop at {end:.1f} s" in cut.damage.summary()
    assert full.damage.tail_bytes == 0
    a, b = full.get("imu"), cut.get("imu")
    assert 0 < len(b) < len(a)
    np.testing.assert_array_equal(b.t_s, a.t_s[: len(b)])     # the same samples, up to the cut
