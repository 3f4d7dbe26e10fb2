"""Alignment: specific force along down from body force and attitude; gaps; missing sensors."""
import numpy as np
import pandas as pd
import pytest

from baroins_cli.align import align, down_vector_body, interp_no_bridge
from baroins_cli.errors import InputError
from baroins_cli.series import FlightSeries, Stream


def _rot_body_to_ned(roll, pitch, yaw):
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll])).as_matrix()


def _series(t_imu, roll, pitch, yaw, f_ned, t_baro, alt_baro, t_att=None):
    """Body specific force from a known NED specific force and attitude (second implementation)."""
    R = _rot_body_to_ned(roll, pitch, yaw)
    f_body = np.einsum("nji,nj->ni", R, f_ned)  # R^T f_ned
    imu = pd.DataFrame({"t_s": t_imu, "acc_x_mps2": f_body[:, 0], "acc_y_mps2": f_body[:, 1],
                        "acc_z_mps2": f_body[:, 2]})
    # attitude logged at a subset of the IMU times (every k-th sample)
    k = 1 if t_att is None else int(round((t_att[1] - t_att[0]) / (t_imu[1] - t_imu[0])))
    att = pd.DataFrame({"t_s": t_imu[::k], "roll_rad": roll[::k], "pitch_rad": pitch[::k],
                        "yaw_rad": yaw[::k]})
    baro = pd.DataFrame({"t_s": t_baro, "alt_m": alt_baro})
    fs = FlightSeries("csv", [Stream("imu", 0, "IMU", imu), Stream("attitude", 0, "ATT", att),
                              Stream("baro", 0, "BARO", baro)], meta={"lat_deg": 47.0})
    return fs


def test_f_down_recovered_through_attitude_and_wraps():
    t = np.arange(0, 60, 0.01)
    roll = 0.3 * np.sin(0.5 * t)
    pitch = 0.2 * np.cos(0.3 * t)
    yaw = np.angle(np.exp(1j * (0.8 * t)))  # wraps at +-pi many times
    f_ned = np.column_stack([0.5 * np.sin(t), 0.2 * np.cos(t), -9.8 + 0.3 * np.sin(0.7 * t)])
    fs = _series(t, roll, pitch, yaw, f_ned, np.arange(0, 60, 0.1), np.zeros(600))
    a = align(fs)
    np.testing.assert_allclose(a.f_down_mps2, f_ned[:, 2], atol=1e-9)
    assert a.lat_deg == 47.0
    assert a.sources == {"imu": "IMU", "attitude": "ATT", "baro": "BARO"}


def test_attitude_at_lower_rate_interpolated_on_sphere():
    # inverted flight: roll passing through +-pi between attitude samples
    t = np.arange(0, 10, 0.0025)
    roll = np.angle(np.exp(1j * (np.pi - 0.2 + 0.04 * t)))
    pitch = 0.1 * np.ones_like(t)
    yaw = np.zeros_like(t)
    f_ned = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, -9.8)])
    t_att = np.arange(0, 10, 0.1)
    fs = _series(t, roll, pitch, yaw, f_ned, np.arange(0, 10, 0.1), np.zeros(100), t_att=t_att)
    a = align(fs)
    # between 10 Hz samples the linear-then-normalise interpolation errs by O(dtheta^2)
    np.testing.assert_allclose(a.f_down_mps2, -9.8, atol=1e-4)


def test_gaps_detected_not_bridged():
    t = np.concatenate([np.arange(0, 10, 0.01), np.arange(30, 40, 0.01)])
    z = np.zeros_like(t)
    f_ned = np.column_stack([z, z, z - 9.8])
    tb = np.concatenate([np.arange(0, 10, 0.1), np.arange(30, 40, 0.1)])
    fs = _series(t, z, z, z, f_ned, tb, np.zeros(len(tb)))
    a = align(fs)
    kinds = {(g.sensor, round(g.start_s, 2), round(g.end_s, 2)) for g in a.gaps}
    assert ("imu", 9.99, 30.0) in kinds and ("baro", 9.9, 30.0) in kinds
    # an attitude gap removes the IMU samples inside it rather than interpolating across it
    att = fs.get("attitude").data
    fs.get("attitude").data = att[(att.t_s < 3) | (att.t_s > 6)].reset_index(drop=True)
    a = align(fs)
    assert not ((a.t_s > 3.01) & (a.t_s < 5.99)).any()
    assert ((a.t_s > 6) & (a.t_s < 9)).sum() > 250


def test_interp_no_bridge():
    t = np.array([0.0, 1.0, 2.0, 10.0, 11.0])
    v = np.array([0.0, 1.0, 2.0, 10.0, 11.0])
    out = interp_no_bridge(np.array([-1, 0.5, 1.5, 5.0, 10.5, 12]), t, v, 2.0)
    assert np.isnan(out[0]) and np.isnan(out[3]) and np.isnan(out[5])
    np.testing.assert_allclose(out[[1, 2, 4]], [0.5, 1.5, 10.5])


def test_quaternion_and_euler_agree():
    rng = np.random.default_rng(0)
    roll, pitch, yaw = rng.uniform(-3, 3, 50), rng.uniform(-1.5, 1.5, 50), rng.uniform(-3, 3, 50)
    from scipy.spatial.transform import Rotation

    q = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll])).as_quat()  # x, y, z, w
    df_e = pd.DataFrame({"roll_rad": roll, "pitch_rad": pitch, "yaw_rad": yaw})
    df_q = pd.DataFrame({"q_w": q[:, 3], "q_x": q[:, 0], "q_y": q[:, 1], "q_z": q[:, 2]})
    np.testing.assert_allclose(down_vector_body(df_e), down_vector_body(df_q), atol=1e-12)
    R = _rot_body_to_ned(roll, pitch, yaw)
    np.testing.assert_allclose(down_vector_body(df_e), R[:, 2, :], atol=1e-12)


def test_missing_baro_is_input_error():
    t = np.arange(0, 10, 0.01)
    z = np.zeros_like(t)
    fs = _series(t, z, z, z, np.column_stack([z, z, z - 9.8]), np.arange(0, 10, 0.1), np.zeros(100))
    fs.streams = [s for s in fs.streams if s.kind != "baro"]
    fs.path = "plane.bin"
    with pytest.raises(InputError, match=r"no barometer found in plane.bin \(found: imu, attitude\); this needs a baro"):
        align(fs)
    with pytest.raises(InputError, match="reference altitude"):
        align(_series(t, z, z, z, np.column_stack([z, z, z - 9.8]), t[::10], z[::10]), need=("baro", "ref"))


def test_window_and_instance_selection():
    t = np.arange(0, 20, 0.01)
    z = np.zeros_like(t)
    fs = _series(t, z, z, z, np.column_stack([z, z, z - 9.8]), np.arange(0, 20, 0.1), np.zeros(200))
    fs.add(Stream("baro", 1, "BAR2", pd.DataFrame({"t_s": np.arange(0, 20, 0.1), "alt_m": np.ones(200)})))
    from baroins_cli.config import defaults

    cfg = defaults()
    cfg["input"]["baro_instance"] = 1
    a = align(fs, cfg, start_s=5, end_s=15)
    assert a.sources["baro"] == "BAR2" and a.alt_baro_m[0] == 1.0
    assert a.t_s[0] >= 5 and a.t_s[-1] <= 15 and a.t_baro_s[0] >= 5
    cfg["input"]["baro_instance"] = 4
    with pytest.raises(InputError, match="baro instance 4 is not in the log"):
        align(fs, cfg)


def test_tilt_from_gyro_when_no_attitude():
    """Without attitude, tilt from gyro + accelerometer recovers f_down far better than 'level'."""
    dt = 0.004
    t = np.arange(0, 60, dt)
    roll = 0.35 * np.sin(0.4 * t)
    pitch = 0.25 * np.sin(0.23 * t + 1.0)
    yaw = 0.5 * t
    rd, pd_, yd = np.gradient(roll, dt), np.gradient(pitch, dt), np.full_like(t, 0.5)
    # ZYX Euler rates to body rates (second implementation, textbook)
    p = rd - yd * np.sin(pitch)
    q = pd_ * np.cos(roll) + yd * np.sin(roll) * np.cos(pitch)
    r = -pd_ * np.sin(roll) + yd * np.cos(roll) * np.cos(pitch)
    a_ned = np.column_stack([0.3 * np.sin(0.5 * t), 0.2 * np.cos(0.3 * t), 0.4 * np.sin(0.9 * t)])
    f_ned = a_ned - np.array([0, 0, 9.80665])
    fs = _series(t, roll, pitch, yaw, f_ned, np.arange(0, 60, 0.1), np.zeros(600))
    imu = fs.get("imu").data
    imu["gyr_x_radps"], imu["gyr_y_radps"], imu["gyr_z_radps"] = p, q, r
    fs.streams = [s for s in fs.streams if s.kind != "attitude"]
    a = align(fs)
    err = a.f_down_mps2 - f_ned[:, 2]
    level_err = imu["acc_z_mps2"].to_numpy() - f_ned[:, 2]
    rms, rms_level = np.sqrt(np.mean(err[t > 5] ** 2)), np.sqrt(np.mean(level_err[t > 5] ** 2))
    assert rms < 0.02 and rms < rms_level / 20, (rms, rms_level)
    assert "tilt estimated" in a.sources["attitude"]


def test_baro_to_amsl_offset_from_reference_or_pressure():
    t = np.arange(0, 20, 0.01)
    z = np.zeros_like(t)
    tb = np.arange(0, 20, 0.1)
    fs = _series(t, z, z, z, np.column_stack([z, z, z - 9.8]), tb, 0.5 * tb)
    fs.add(Stream("ref", 0, "GPS", pd.DataFrame({"t_s": tb[::2], "alt_m": 512.0 + 0.5 * tb[::2]})))
    a = align(fs)
    assert a.baro_to_amsl_m == pytest.approx(512.0, abs=1e-9) and a.baro_to_amsl_source == "GPS"
    # without a reference: from the absolute pressure (ISA with 101325 Pa at sea level)
    fs.streams = [s for s in fs.streams if s.kind != "ref"]
    from baroins_cli.io.common import pressure_to_alt_m

    p = 101325.0 * (1 - 0.0065 * (300.0 + 0.5 * tb) / 288.15) ** (1 / 0.190263)
    fs.get("baro").data["pressure_pa"] = p
    a = align(fs)
    assert a.baro_to_amsl_m == pytest.approx(300.0, abs=1e-6)
    np.testing.assert_allclose(pressure_to_alt_m(p, 101325.0), 300.0 + 0.5 * tb, atol=1e-6)
    fs.get("baro").data = fs.get("baro").data.drop(columns="pressure_pa")
    a = align(fs)
    assert a.baro_to_amsl_m == 0.0 and a.baro_to_amsl_source == "none"


def test_interp_no_bridge_columns_equal_one_by_one():
    rng = np.random.default_rng(3)
    t = np.r_[np.sort(rng.uniform(0, 10, 200)), np.sort(rng.uniform(14, 20, 100))]
    v = rng.normal(size=(len(t), 3))
    tn = np.linspace(-1, 21, 1001)
    out = interp_no_bridge(tn, t, v, 2.0)
    assert out.shape == (len(tn), 3)
    for i in range(3):
        np.testing.assert_allclose(out[:, i], interp_no_bridge(tn, t, v[:, i], 2.0),
                                   rtol=0, atol=1e-12)
    gap = (tn > t[199]) & (tn < t[200]) | (tn < t[0]) | (tn > t[-1])
    assert np.isnan(out[gap]).all() and np.isfinite(out[~gap]).all()


def test_low_rate_imu_is_noted():
    t = np.arange(0, 60, 0.25)          # 4 Hz, like a telemetry-rate tlog
    z = np.zeros_like(t)
    fs = _series(t, z, z, z, np.column_stack([z, z, z - 9.8]), t, z)
    assert any("IMU at 4.0 Hz: too slow" in n for n in align(fs).notes)
    t = np.arange(0, 60, 0.02)
    z = np.zeros_like(t)
    fs = _series(t, z, z, z, np.column_stack([z, z, z - 9.8]), t[::5], z[::5])
    assert not any("too slow" in n for n in align(fs).notes)


def _interp_no_bridge_loop(tn, t, v, max_gap_s):
    """Plain per-point reference of interp_no_bridge's contract."""
    out = np.full(len(tn), np.nan)
    for k, x in enumerate(tn):
        if not (t[0] <= x <= t[-1]):
            continue
        i = min(max(np.searchsorted(t, x, side="right"), 1), len(t) - 1)
        t0, t1 = t[i - 1], t[i]
        if t1 - t0 > max_gap_s and x > t0:
            continue                     # strictly inside a long interval (or its last end)
        out[k] = v[i - 1] + (x - t0) / (t1 - t0) * (v[i] - v[i - 1])
    return out


@pytest.mark.parametrize("sort", [True, False])
def test_interp_no_bridge_equals_loop_reference(sort):
    rng = np.random.default_rng(11)
    t = np.r_[np.sort(rng.uniform(0, 10, 80)), 13.0, np.sort(rng.uniform(13.5, 20, 60)), 25.0]
    v = rng.normal(size=len(t))
    tn = np.r_[np.linspace(-1, 26, 700), t, t[[0, 80, 81, -2, -1]]]   # exact samples, gap ends
    if sort:
        tn = np.sort(tn)
    else:
        rng.shuffle(tn)
    got = interp_no_bridge(tn, t, v, 2.0)
    ref = _interp_no_bridge_loop(tn, t, v, 2.0)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
    ok = np.isfinite(ref)
    np.testing.assert_allclose(got[ok], ref[ok], rtol=0, atol=1e-12)
    assert np.isnan(got[tn == 25.0]).all()         # the last sample ends a gap: NaN
    assert np.isfinite(got[tn == 13.0]).all()      # an exact sample at a gap's end: kept


@pytest.mark.parametrize("seed", range(6))
def test_interp_no_bridge_random_gaps_equal_loop_reference(seed):
    """Several long intervals, some first and last, a repeated time; three gap limits."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.01, 0.05, 400))
    for k in rng.choice(np.arange(1, 399), 4, replace=False):
        t[k:] += rng.uniform(1.5, 4.0)
    if seed % 2:
        t[1:] += 2.0
        t[-1] += 3.0
    if seed == 4:
        t[200] = t[199]                      # a repeated time
    v = rng.standard_normal(len(t))
    t_new = np.sort(np.r_[rng.uniform(t[0] - 1, t[-1] + 1, 3000), t[::7], t[0], t[-1]])
    for gap in (1.0, 0.04, 100.0):
        got = interp_no_bridge(t_new, t, v, gap)
        ref = _interp_no_bridge_loop(t_new, t, v, gap)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
        ok = np.isfinite(ref)
        np.testing.assert_allclose(got[ok], ref[ok], rtol=0, atol=1e-12)
