"""The readers of the physics terms' inputs (thrust, airspeed, velocities, wind,
baro temperature and pressure, armed/landed state) and of motion capture and rangefinders, in
every format, and physics_inputs.py's conversions.

Known answers: values written into the logs here (pymavlink's packer for the tlog, struct for
the DataFlash records), rotations with closed forms (a vehicle facing east flying north has
the air on its left), ArduPilot's LogEvent ids (AP_Logger.h: ARMED 10, DISARMED 11,
AUTO_ARMED 15, LAND_COMPLETE 18, NOT_LANDED 28).
"""
from __future__ import annotations

import io
import math
import struct

import numpy as np
import pytest

from baroins_cli.align import align
from baroins_cli.io import read_log
from baroins_cli.physics_inputs import air_velocity, height_above_ground, state
from baroins_cli.series import FlightSeries, Stream

from test_dataflash import _fmt, _rec, small_log      # noqa: E402  (tests' own helpers)


# --------------------------------------------------------------------------- conversions
def _fs(*streams):
    fs = FlightSeries(format="csv")
    for s in streams:
        fs.add(s)
    return fs


def _att(t, roll=0.0, pitch=0.0, yaw=0.0, quat=False):
    n = len(t)
    r, p, y = (np.full(n, float(a)) for a in (roll, pitch, yaw))
    d = {"t_s": t, "roll_rad": r, "pitch_rad": p, "yaw_rad": y}
    if quat:
        cr, sr, cp, sp, cy, sy = (np.cos(r / 2), np.sin(r / 2), np.cos(p / 2), np.sin(p / 2),
                                  np.cos(y / 2), np.sin(y / 2))
        d = {"t_s": t, "q_w": cr * cp * cy + sr * sp * sy, "q_x": sr * cp * cy - cr * sp * sy,
             "q_y": cr * sp * cy + sr * cp * sy, "q_z": cr * cp * sy - sr * sp * cy}
    return Stream("attitude", 0, "ATT", d)


@pytest.mark.parametrize("quat", [False, True])
def test_air_velocity_rotated_into_the_body(quat):
    t = np.arange(0, 10, 0.1)
    vel = Stream("velocity", 0, "V", {"t_s": t, "vn_mps": np.full(len(t), 10.0),
                                      "ve_mps": np.zeros(len(t)), "vd_mps": np.full(len(t), 1.0)})
    # facing east, level: flying north, the air comes from the left (body y = -10)
    fs = _fs(vel, _att(t, yaw=math.pi / 2, quat=quat))
    notes, src = [], {}
    ta, v = air_velocity(fs, notes, src)
    np.testing.assert_allclose(v, np.tile([0.0, -10.0, 1.0], (len(t), 1)), atol=1e-12)
    assert any("no wind" in n for n in notes)
    # a 3 m/s wind blowing north: the air-relative velocity is 7 m/s; pitched up 30 deg
    wind = Stream("wind", 0, "W", {"t_s": t, "wn_mps": np.full(len(t), 3.0),
                                   "we_mps": np.zeros(len(t))})
    th = math.radians(30)
    fs = _fs(vel, wind, _att(t, pitch=th, quat=quat))
    _, v = air_velocity(fs, [], {})
    # body x = cos th * 7 - sin th * 1 (down is -z of a nose-up body: x has -sin th down)
    np.testing.assert_allclose(v[0], [7 * math.cos(th) - math.sin(th), 0.0,
                                      7 * math.sin(th) + math.cos(th)], atol=1e-12)
    # an airspeed sensor replaces x where it has samples
    asp = Stream("airspeed", 0, "ARSP", {"t_s": t, "airspeed_mps": np.full(len(t), 8.5)})
    _, v2 = air_velocity(_fs(vel, wind, _att(t, pitch=th, quat=quat), asp), [], src)
    np.testing.assert_allclose(v2[:, 0], 8.5)
    np.testing.assert_allclose(v2[:, 1:], v[:, 1:])
    assert "x from the airspeed sensor" in src["air"]


def test_airspeed_sensor_alone_gives_x_and_its_optional_axes():
    t = np.arange(0, 5, 0.1)
    asp = Stream("airspeed", 0, "CSV", {"t_s": t, "airspeed_mps": np.full(len(t), 20.0),
                                        "air_vz_mps": np.full(len(t), -1.5)})
    _, v = air_velocity(_fs(asp), [], {})
    np.testing.assert_allclose(v, np.tile([20.0, 0.0, -1.5], (len(t), 1)))


def test_rangefinder_tilt_corrected_and_in_range_only():
    t = np.arange(0, 10, 0.1)
    d = np.full(len(t), 4.0)
    d[5] = 50.0          # its maximum: "nothing seen"
    d[6] = 0.2           # its minimum: too close
    q = np.full(len(t), 100.0)
    q[7] = 0.0           # invalid
    rng = Stream("range", 0, "RFND[0]", {"t_s": t, "dist_m": d, "min_m": np.full(len(t), 0.2),
                                         "max_m": np.full(len(t), 50.0), "quality": q,
                                         "orient": np.full(len(t), 25.0)})
    roll, pitch = math.radians(20), math.radians(10)
    att = _att(t, roll=roll, pitch=pitch)
    att.data.loc[att.data.t_s > 8.95, "roll_rad"] = math.radians(60)     # beyond 45 deg
    out = height_above_ground(_fs(rng, att), None, [], {})
    bad = np.zeros(len(t), bool)
    bad[[5, 6, 7]] = True
    bad[t > 8.95] = True
    np.testing.assert_array_equal(~out.in_range, bad)
    np.testing.assert_allclose(out.hag_m, 4.0 * math.cos(roll) * math.cos(pitch), rtol=1e-12)
    # a sideways-looking sensor is no height above ground
    side = Stream("range", 0, "R", {"t_s": t, "dist_m": d, "orient": np.zeros(len(t))})
    notes = []
    assert height_above_ground(_fs(side, att), None, notes, {}).t_hag_s is None
    assert "do not point down" in notes[0]


def test_state_sources_merged_and_held():
    hb = Stream("state", 0, "HEARTBEAT", {"t_s": np.array([0.0, 1, 2, 3, 4]),
                                          "armed": np.array([0.0, 0, 1, 1, 0]),
                                          "landed": np.full(5, np.nan)})
    ex = Stream("state", 1, "EXTENDED_SYS_STATE", {"t_s": np.array([0.5, 2.5, 3.5]),
                                                   "armed": np.full(3, np.nan),
                                                   "landed": np.array([1.0, 0, 1])})
    src = {}
    t, armed, landed = state(_fs(hb, ex), src)
    np.testing.assert_array_equal(t, [0, 0.5, 1, 2, 2.5, 3, 3.5, 4])
    np.testing.assert_array_equal(armed, [0, 0, 0, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(landed, [1, 1, 1, 1, 0, 0, 1, 1])    # back-filled at 0
    assert src == {"state_armed": "HEARTBEAT", "state_landed": "EXTENDED_SYS_STATE"}
    assert state(_fs(), {}) == (None, None, None)


# --------------------------------------------------------------------------- DataFlash
VISP_F, RFND_F, EV_F, ARM_F = "QQIffffffffBB", "QBfBBb", "QB", "QBIBB"
VISO_F = "Qffffffff"
MOTB_F, ARSP_F, CTUN_F = "QfffffB", "QBffcffBBffB", "Qfff"


def _dataflash_extra() -> bytes:
    """small_log (IMU, BARO, ATT 10 Hz, GPS) + VISP, RFND, EV, ARM, MOTB, CTUN, ARSP."""
    out = [small_log(seconds=4.0),
           _fmt(0x90, "VISP", VISP_F, "TimeUS,RTimeUS,CTimeMS,PX,PY,PZ,Roll,Pitch,Yaw,PErr,"
                                       "AErr,Rst,Ign"),
           _fmt(0x91, "RFND", RFND_F, "TimeUS,Instance,Dist,Stat,Orient,Quality"),
           _fmt(0x92, "EV", EV_F, "TimeUS,Id"),
           _fmt(0x93, "ARM", ARM_F, "TimeUS,ArmState,ArmChecks,Forced,Method"),
           _fmt(0x94, "MOTB", MOTB_F, "TimeUS,LiftMax,BatVolt,ThLimit,ThrAvMx,ThrOut,FailFlags"),
           _fmt(0x95, "CTUN", CTUN_F, "TimeUS,ThI,ABst,ThO"),
           _fmt(0x96, "ARSP", ARSP_F, "TimeUS,I,Airspeed,DiffPress,Temp,RawPress,Offset,U,H,"
                                       "Hp,TR,Pri"),
           _fmt(0x97, "VISO", VISO_F, "TimeUS,dt,AngDX,AngDY,AngDZ,PosDX,PosDY,PosDZ,conf")]
    for k in range(40):
        t = 1_000_000 + k * 100_000
        # the vision sample was taken 30 ms before it was logged (CTimeMS)
        out.append(_rec(0x90, VISP_F, t, 0, (t - 30_000) // 1000, 1.0, 2.0, -(0.5 + 0.01 * k),
                        0, 0, 0, 0.05, 0.01, 0, 0))
        out.append(_rec(0x91, RFND_F, t + 1, 0, 0.5 + 0.01 * k, 4 if k != 7 else 2, 25,
                        90 if k != 8 else -1))
        out.append(_rec(0x94, MOTB_F, t + 2, 1, 12, 1, 1, 0.3 + 0.001 * k, 0))
        out.append(_rec(0x95, CTUN_F, t + 3, 0.4, 0, 0.31))
        out.append(_rec(0x96, ARSP_F, t + 4, 0, 12.5, 90.0, 2500, 101000, 0, 1 if k < 30 else 0,
                        1, 1.0, 0.1, 0))
        # visual odometry: 2 cm up each 0.1 s along body z (-z: up), nothing along x, y
        out.append(_rec(0x97, VISO_F, t + 5, 0.1, 0, 0, 0, 0.0, 0.0, -0.02, 80.0))
    for t, i in ((1_200_000, 10), (1_250_000, 28), (3_000_000, 18), (3_500_000, 11)):
        out.append(_rec(0x92, EV_F, t, i))
    out.append(_rec(0x93, ARM_F, 1_190_000, 1, 0, 0, 0))
    return b"".join(out)


def test_dataflash_vision_range_thrust_airspeed_state():
    fs = read_log(io.BytesIO(_dataflash_extra()))
    v = fs.get("mocap")
    assert v.origin == "VISP" and len(v) == 40
    t_log = 1.0 + 0.1 * np.arange(40)
    np.testing.assert_allclose(v.t_s, t_log - 0.03, atol=1e-9)     # CTimeMS: its own time
    np.testing.assert_allclose(v.column("alt_m"), 0.5 + 0.01 * np.arange(40), rtol=1e-6)
    np.testing.assert_allclose(v.column("alt_std_m"), 0.05, rtol=1e-6)
    # VISO deltas rotated to down with ATT (roll 1 deg, pitch -0.5 deg, small_log's) and summed
    vo = next(s for s in fs.all("mocap") if s.origin == "VISO")
    tilt = math.cos(math.radians(1.0)) * math.cos(math.radians(-0.5))
    np.testing.assert_allclose(vo.column("alt_m"), 0.02 * tilt * np.arange(1, 41), rtol=1e-6)
    r = fs.get("range")
    q = r.column("quality")
    assert q[7] == 0.0 and np.isnan(q[8]) and q[0] == 90.0        # Stat 2: invalid, -1: unknown
    th = fs.get("thrust")
    assert th.origin == "MOTB.ThrOut"
    np.testing.assert_allclose(th.column("thrust_norm"), 0.3 + 0.001 * np.arange(40), rtol=1e-6)
    assert {s.origin for s in fs.all("thrust")} == {"MOTB.ThrOut", "CTUN.ThO"}
    a = fs.get("airspeed")
    assert len(a) == 30 and np.allclose(a.column("airspeed_mps"), 12.5)    # U = 0: not in use
    st = fs.get("state")
    # before the first change (ARM at 1.19 s, armed) disarmed; landed until NOT_LANDED
    np.testing.assert_allclose(st.t_s, [1.0, 1.19, 1.2, 1.25, 3.0, 3.5])
    np.testing.assert_array_equal(st.column("armed"), [0, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(st.column("landed"), [1, 1, 1, 0, 1, 1])
    ai = align(fs)
    assert ai.ref_kind == "vision" and ai.sources["ref"] == "VISP"
    assert ai.sources["truth"] == "VISP" and not ai.truth.amsl
    # the rangefinder: sample 7 invalid (Stat 2), sample 0 before the attitude's first (no
    # tilt to correct with): 38 of 40
    assert len(ai.t_hag_s) == 38 and 1.000001 not in ai.t_hag_s and 1.700001 not in ai.t_hag_s
    np.testing.assert_array_equal(ai.state.t_s, st.t_s)


# --------------------------------------------------------------------------- tlog
def _tlog_extra(tmp_path):
    """A simulated tlog with records appended: ATT_POS_MOCAP from a companion (1/197),
    DISTANCE_SENSOR, EXTENDED_SYS_STATE, VFR_HUD, WIND, PARAM_VALUE from the vehicle."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim
    from baroins_cli.sim.writers.dataflash import BOOT_UNIX_S

    r = simulate("copter", duration_s=80, seed=3)
    path = tmp_path / "x.tlog"
    write_sim(r, path, truth=False)
    veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    comp = mavlink.MAVLink(None, srcSystem=1, srcComponent=197)
    out = []

    def rec(t_boot_s, m, link):
        recv = int(round((BOOT_UNIX_S + t_boot_s) * 1e6)) + 2000
        out.append(struct.pack(">Q", recv) + m.pack(link))

    for k in range(100):
        tb = 30.0 + 0.1 * k
        rec(tb, mavlink.MAVLink_att_pos_mocap_message(
            int(555e6), [1, 0, 0, 0], 1.0, 2.0, -(1.5 + 0.01 * k),
            [0.0004] + [0.0] * 10 + [0.0009] + [0.0] * 9), comp)
        rec(tb, mavlink.MAVLink_distance_sensor_message(
            int(tb * 1e3), 10, 4000, 150 + k, 0, 0, 25, 0, signal_quality=0 if k else 1), comp)
        if k % 10 == 0:
            rec(tb, mavlink.MAVLink_extended_sys_state_message(0, 1 if k < 50 else 2), veh)
            rec(tb, mavlink.MAVLink_wind_message(90.0, 4.0, 0.5), veh)
        rec(tb, mavlink.MAVLink_vfr_hud_message(0.0, 0.0, 0, 40 + k // 10, 0.0, 0.0), veh)
    rec(31.0, mavlink.MAVLink_param_value_message(b"EK3_SRC1_POSZ", 6.0, 9, 1000, 1), veh)
    rec(31.0, mavlink.MAVLink_param_value_message(b"AHRS_EKF_TYPE", 3.0, 9, 1000, 2), veh)
    with open(path, "ab") as f:
        f.write(b"".join(out))
    return path


def test_tlog_mocap_range_thrust_wind_state_and_params(tmp_path):
    fs = read_log(_tlog_extra(tmp_path))
    m = fs.get("mocap")
    assert m.origin == "ATT_POS_MOCAP" and len(m) == 100
    tb = 30.0 + 0.1 * np.arange(100)
    np.testing.assert_allclose(m.t_s, tb, atol=2e-6)            # the receive time, mapped
    np.testing.assert_allclose(m.column("alt_m"), 1.5 + 0.01 * np.arange(100), rtol=1e-6)
    np.testing.assert_allclose(m.column("alt_std_m"), 0.03, rtol=1e-6)   # covariance[11]: z-z
    rg = fs.get("range")
    np.testing.assert_allclose(rg.column("dist_m"), (150 + np.arange(100)) * 0.01)
    assert rg.column("quality")[0] == 0.0 and np.isnan(rg.column("quality")[1])
    th = fs.get("thrust")
    np.testing.assert_allclose(th.column("thrust_norm")[-100:], (40 + np.arange(100) // 10) / 100)
    w = fs.get("wind")                                       # from the east at 4 m/s
    np.testing.assert_allclose(w.column("we_mps"), -4.0, atol=1e-9)
    np.testing.assert_allclose(w.column("wn_mps"), 0.0, atol=1e-6)
    np.testing.assert_allclose(w.column("wd_mps"), -0.5)
    landed = [s for s in fs.all("state") if s.origin == "EXTENDED_SYS_STATE"][0]
    np.testing.assert_array_equal(landed.column("landed"), [1] * 5 + [0] * 5)
    armed = [s for s in fs.all("state") if s.origin == "HEARTBEAT"][0]
    assert len(armed) >= 30 and np.isfinite(armed.column("armed")).all()
    assert fs.meta["params"]["EK3_SRC1_POSZ"] == 6.0
    ai = align(fs)
    assert ai.ref_kind == "mocap"
    assert ai.onboard_independent is False and "EK3_SRC1_POSZ = 6" in ai.onboard_note
    assert ai.state.landed is not None and ai.state.armed is not None and ai.t_hag_s is not None


# --------------------------------------------------------------------------- CSV
def test_csv_physics_columns_round_trip(tmp_path):
    t = np.arange(0, 20, 0.1)
    n = len(t)
    rows = ["time_s,acc_x_mps2,acc_y_mps2,acc_z_mps2,roll_rad,pitch_rad,yaw_rad,baro_alt_m,"
            "temperature_c,thrust_norm,airspeed_mps,air_vy_mps,air_vz_mps,armed,landed"]
    for k in range(n):
        rows.append(f"{t[k]:.1f},0,0,-9.80665,0,0,0,{0.01 * k:.2f},{20 + 0.01 * k:.2f},"
                    f"{0.5 + 0.001 * k:.3f},{10 + 0.01 * k:.2f},0.5,-0.2,"
                    f"{int(k >= 50)},{int(k < 60)}")
    p = tmp_path / "x.csv"
    p.write_text("\n".join(rows) + "\n")
    ai = align(read_log(p))
    np.testing.assert_allclose(ai.thrust_norm, 0.5 + 0.001 * np.arange(n))
    np.testing.assert_allclose(ai.air_body_mps[:, 0], 10 + 0.01 * np.arange(n))
    np.testing.assert_allclose(ai.air_body_mps[:, 1:], np.tile([0.5, -0.2], (n, 1)))
    np.testing.assert_allclose(ai.baro_temp_c, 20 + 0.01 * np.arange(n))
    np.testing.assert_array_equal(ai.state.armed, np.arange(n) >= 50)
    np.testing.assert_array_equal(ai.state.landed, np.arange(n) < 60)
    from baroins_cli.io.csv import write_csv

    buf = io.BytesIO()
    write_csv(read_log(p), buf)
    back = align(read_log(io.BytesIO(buf.getvalue()), fmt="csv"))
    np.testing.assert_array_equal(back.thrust_norm, ai.thrust_norm)
    np.testing.assert_array_equal(back.air_body_mps, ai.air_body_mps)
    np.testing.assert_array_equal(back.state.landed, ai.state.landed)


def test_equivalent_airspeed_to_true_and_the_pitot_sees_air_from_ahead_only():
    t = np.arange(0, 10, 0.1)
    n = len(t)
    p = 89874.6                     # the ISA at 1000 m: 281.65 K, rho 1.1117 kg/m^3
    baro = Stream("baro", 0, "BARO", {"t_s": t, "alt_m": np.zeros(n), "pressure_pa": np.full(n, p)})
    eas = Stream("airspeed", 0, "ARSP[0]", {"t_s": t, "airspeed_mps": np.full(n, 20.0)},
                 ["airspeed_mps = ARSP.Airspeed where in use (U): the equivalent airspeed"])
    notes = []
    _, v = air_velocity(_fs(baro, eas), notes, {})
    rho = p / (287.053 * 281.65)
    np.testing.assert_allclose(v[:, 0], 20.0 * np.sqrt(1.225 / rho), rtol=1e-6)   # ISA exponent
    assert v[0, 0] == pytest.approx(20.0 * 1.04973, rel=1e-4)
    assert "equivalent airspeed -> true airspeed" in notes[0]
    # flying backwards (south, facing north): the pitot reads 0, the estimate's -5 m/s stays
    vn = np.where(t < 5, 8.0, -5.0)
    vel = Stream("velocity", 0, "V", {"t_s": t, "vn_mps": vn, "ve_mps": np.zeros(n),
                                      "vd_mps": np.zeros(n)})
    pitot = Stream("airspeed", 0, "ARSP[0]", {"t_s": t, "airspeed_mps": np.where(t < 5, 7.5, 0.0)})
    _, v = air_velocity(_fs(vel, _att(t), pitot), [], {})
    np.testing.assert_allclose(v[:, 0], np.where(t < 5, 7.5, -5.0))


# --------------------------------------------------------------------------- the simulator
@pytest.fixture(scope="module")
def physics_logs(tmp_path_factory):
    """A simulated copter with the baro's physics (propwash, static port, wind), in every
    format, and its truth: the inputs the simulator used (sim/physics.py)."""
    import pandas as pd

    from baroins_cli.sim import presets
    from baroins_cli.sim.writers import write_sim

    d = tmp_path_factory.mktemp("phys")
    r = presets.physics_flight("copter", "typical", seed=3, duration_s=170)
    for ext in ("bin", "ulg", "tlog", "csv"):
        write_sim(r, d / f"p.{ext}")
    return d, pd.read_csv(d / "p.truth.csv")


@pytest.mark.parametrize("ext", ["bin", "ulg", "tlog", "csv"])
def test_the_simulators_physics_inputs_read_back_in_every_format(physics_logs, ext):
    """thrust, the air-relative velocity, the baro temperature and the state read from each
    format against the simulator's own inputs.  Tolerances: the tlog's throttle is an integer
    per cent; the air velocity comes from the GPS velocity (0.1 m/s noise) minus the wind,
    rotated by the logged attitude (the CSV carries the true one); the binary logs' pitot
    is an equivalent airspeed made true with the ISA temperature."""
    d, tr = physics_logs
    tt = tr.time_s.to_numpy()
    ai = align(read_log(d / f"p.{ext}"))
    thr = np.interp(ai.t_thrust_s, tt, tr.thrust_norm)
    assert np.max(np.abs(ai.thrust_norm - thr)) <= (0.0051 if ext == "tlog" else 1e-6)
    air = np.column_stack([np.interp(ai.t_air_s, tt, tr[c])
                           for c in ("air_x_mps", "air_y_mps", "air_z_mps")])
    p95 = np.percentile(np.abs(ai.air_body_mps - air), 95, axis=0)
    assert (p95 <= (1e-6 if ext == "csv" else 0.4)).all(), p95
    temp = np.interp(ai.t_baro_s, tt, tr.baro_temp_c)
    assert np.nanmax(np.abs(ai.baro_temp_c - temp)) <= 0.0051
    for col in ("armed", "landed"):
        v = getattr(ai.state, col)
        k = np.clip(np.searchsorted(ai.state.t_s, tt, side="right") - 1, 0, None)
        ok = tt >= ai.state.t_s[0]
        assert np.mean(v[k][ok] == (tr[col].to_numpy()[ok] > 0.5)) > 0.995, col
