"""The simulator's baro physics: propwash, static-port error, ground effect,
temperature drift, wind and drag, the armed/landed state, and their fields in every format.

Each term is checked against its closed form (a hover at constant thrust reads
-thrust_pa T / (rho g0) high; a constant-speed leg -wcf V^2 / (2 g0), rho cancelling; the ground
effect and the warming from their formulas), against a second path (the same seed without the
term gives the same baro once the term is taken off), and read back from each log with
pymavlink / pyulog / pandas to the format's precision.
"""
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from conftest import assert_simulate_refuses
from baroins_cli.sim import presets, simulate, write_sim
from baroins_cli.sim.physics import G0_MPS2, R_AIR, WCF_DIRECTIONS
from baroins_cli.sim.trajectory import wrap_pi
from test_sim_formats import _by_type

F32 = np.float32
FAST = dict(imu_rate_hz=50.0, att_rate_hz=25.0, truth_rate_hz=10.0)
#: fewer records, for the logs read back by pymavlink (pure Python)
SLOW = dict(imu_rate_hz=20.0, att_rate_hz=10.0, truth_rate_hz=5.0)
#: a copter with every term, flown on the legs in a steady wind (shared by the format tests)
FULL = dict(pattern="legs", thrust_pa=-120.0, wcf_fwd=-0.12, wcf_bck=-0.05, wcf_rgt=-0.03,
            wcf_lft=-0.04, wcf_up=0.02, wcf_dn=-0.02, ground_offset_m=-0.6,
            ground_height_m=0.8, temp_coef_m_per_c=0.06, temp_rise_c=12.0, temp_tau_s=100.0,
            wind_mps=3.0, wind_from_deg=240.0, drag_per_m=0.015)


def _f32(x):
    return np.asarray(x, dtype=float).astype(F32).astype(float)


@pytest.fixture(scope="module")
def full():
    return simulate("copter", duration_s=240.0, seed=5, **SLOW, **FULL)


def _rho(h_rel_m, p_ground_pa):
    """ISA density, a second implementation (ISA temperature, the ISA pressure law)."""
    t_g = 288.15 * (p_ground_pa / 101325.0) ** 0.190263
    T = t_g - 0.0065 * h_rel_m
    return p_ground_pa * (T / t_g) ** (1 / 0.190263) / (R_AIR * T)


# ------------------------------------------------------------------------------------------
# each term against its closed form
# ------------------------------------------------------------------------------------------
def test_propwash_in_a_hover_is_the_closed_form():
    """-120 Pa at full thrust, hovering at thrust 0.4 (thrust_hover; no wind, no drag): the baro
    reads 120 * 0.4 / (rho g0) = 4.2 m high; at every sample the term is -thrust_pa T / (rho g0)
    to 1e-3 (the ISA formula converts at the indicated altitude, a few metres of baro error
    from the true one, and has curvature dp / p ~ 5e-4)."""
    r = simulate("copter", duration_s=120.0, seed=1, thrust_pa=-120.0, **FAST)
    bp = r.truth.baro_physics
    ev = r.trajectory.evaluate(r.truth.t_baro_s)
    hover = (np.abs(ev["acc_ned_mps2"]).max(axis=1) < 1e-9) & (bp.hag_m > 5.0)
    assert hover.sum() > 100
    np.testing.assert_allclose(bp.thrust_norm[hover], 0.4, atol=1e-3)   # |f| / g = 1
    rho = _rho(bp.hag_m, r.ground_pressure_pa)
    np.testing.assert_allclose(bp.rho_kgpm3, rho, rtol=1e-12)
    closed = 120.0 * bp.thrust_norm / (rho * G0_MPS2)
    np.testing.assert_allclose(bp.thrust_m, closed, rtol=1e-3, atol=1e-9)
    assert bp.thrust_m[hover].mean() == pytest.approx(4.2, abs=0.05)
    # on the ground with the motors off: no thrust, no error
    off = r.truth.t_baro_s < r.params.t0_s + 20.0
    assert np.all(bp.thrust_norm[off] == 0) and np.all(bp.thrust_m[off] == 0)
    np.testing.assert_array_equal(bp.wcf_m, 0.0)


def test_static_port_error_on_a_constant_speed_leg():
    """-0.12 x the forward dynamic pressure on the legs (no wind, no drag: level flight at V,
    nose first): the baro reads 0.12 V^2 / (2 g0) high (rho cancels): 0.88 m at 12 m/s."""
    r = simulate("copter", duration_s=300.0, seed=2, pattern="legs", wcf_fwd=-0.12, **FAST)
    bp = r.truth.baro_physics
    ev = r.trajectory.evaluate(r.truth.t_baro_s)
    v = np.linalg.norm(ev["vel_ned_mps"], axis=1)
    level = np.abs(ev["acc_ned_mps2"][:, :2]).max(axis=1) < 1e-9      # no tilt: body x level
    np.testing.assert_allclose(bp.air_body_mps[level, 0], np.abs(ev["vel_ned_mps"][level, 0]),
                               atol=1e-9)
    np.testing.assert_allclose(bp.wcf_m, 0.12 * np.maximum(bp.air_body_mps[:, 0], 0) ** 2
                               / (2 * G0_MPS2), rtol=1.5e-3, atol=1e-9)
    fast = np.abs(np.abs(ev["vel_ned_mps"][:, 0]) - 12.0) < 1e-6
    assert fast.sum() > 50 and np.all(v[fast] < 12.1)
    assert bp.wcf_m[fast].max() == pytest.approx(0.12 * 144 / (2 * G0_MPS2), rel=2e-3)
    # the legs cover several speeds, both ways, nose first
    speeds = np.unique(np.round(np.abs(ev["vel_ned_mps"][:, 0])[np.abs(ev["acc_ned_mps2"][:, 0])
                                                                    < 1e-9], 6))
    assert {4.0, 8.0, 12.0} <= set(speeds)


@pytest.mark.parametrize("name,axis,sign", WCF_DIRECTIONS)
def test_static_port_error_per_direction(name, axis, sign):
    """Each wcf_<dir> acts only on the positive part of its body component: -wcf q_dir / (rho g0)
    with q_dir = 0.5 rho max(sign V_axis, 0)^2 (the default box flight moves every way)."""
    r = simulate("copter", duration_s=200.0, seed=3, **{f"wcf_{name}": -0.1}, **FAST)
    bp = r.truth.baro_physics
    v = np.maximum(sign * bp.air_body_mps[:, axis], 0.0)
    assert v.max() > 1.0
    np.testing.assert_allclose(bp.wcf_m, 0.1 * v * v / (2 * G0_MPS2), rtol=1.5e-3, atol=1e-9)
    assert np.all(bp.wcf_m[v == 0] == 0)


def test_ground_effect_and_temperature_closed_forms():
    """Ground effect: ground_offset_m exp(-hag / ground_height_m) (at rest the full offset, in
    the 0.5 m hover exp(-0.5 / 0.8) of it); the baro's temperature: ISA plus
    temp_rise (1 - exp(-(t - t0) / tau)), and the offset temp_coef (T - T(t0))."""
    r = simulate("copter", duration_s=200.0, seed=4, pattern="legs", ground_offset_m=-0.6,
                 ground_height_m=0.8, temp_coef_m_per_c=0.06, temp_rise_c=12.0,
                 temp_tau_s=100.0, **FAST)
    bp, tr, p = r.truth.baro_physics, r.truth, r.params
    np.testing.assert_allclose(bp.ground_m, -0.6 * np.exp(-bp.hag_m / 0.8), rtol=1e-12)
    low = np.abs(bp.hag_m - 0.5) < 1e-9
    assert low.sum() > 50 and bp.ground_m[low] == pytest.approx(-0.6 * np.exp(-0.625))
    assert bp.ground_m[0] == -0.6
    isa = 288.15 * (r.ground_pressure_pa / 101325.0) ** 0.190263 - 0.0065 * bp.hag_m - 273.15
    warm = 12.0 * (1 - np.exp(-(tr.t_baro_s - p.t0_s) / 100.0))
    np.testing.assert_allclose(bp.temperature_c, isa + warm, atol=1e-9)
    k = np.searchsorted(tr.t_baro_s, p.t0_s + 100.0)
    assert warm[k] == pytest.approx(12.0 * (1 - np.exp(-1)), abs=1e-9)
    np.testing.assert_allclose(bp.temp_m, 0.06 * (bp.temperature_c - bp.temperature_c[0]),
                               atol=1e-12)
    np.testing.assert_array_equal(r.series.get("baro").data["temperature_c"], bp.temperature_c)
    np.testing.assert_array_equal(bp.thrust_m, 0.0)


def test_the_terms_add_up_and_come_off_exactly(full):
    """baro_error_m = Gauss-Markov + white + each physics term; the logged pressure is the
    clean pressure plus thrust_pa T + the static-port term (before the altitude offsets); and
    the same seed without the terms has the same baro once they are taken off (a second path:
    the physics adds nothing else)."""
    tr, bp = full.truth, full.truth.baro_physics
    np.testing.assert_allclose(tr.baro_error_m, tr.baro_gm_m + tr.baro_white_m + bp.thrust_m
                               + bp.wcf_m + bp.ground_m + bp.temp_m, atol=1e-9)
    np.testing.assert_allclose(bp.total_m, bp.thrust_m + bp.wcf_m + bp.ground_m + bp.temp_m,
                               atol=1e-12)
    bare = dict(FULL, thrust_pa=0.0, wcf_fwd=0.0, wcf_bck=0.0, wcf_rgt=0.0, wcf_lft=0.0,
                wcf_up=0.0, wcf_dn=0.0, ground_offset_m=0.0, temp_coef_m_per_c=0.0)
    r0 = simulate("copter", duration_s=240.0, seed=5, **SLOW, **bare)
    a = full.series.get("baro").data["alt_m"].to_numpy()
    a0 = r0.series.get("baro").data["alt_m"].to_numpy()
    np.testing.assert_allclose(a - bp.total_m, a0, atol=1e-8)
    from baroins_cli.sim.sensors import isa_pressure_pa
    home, pg = full.params.home_alt_m, full.ground_pressure_pa
    p_clean = isa_pressure_pa(a0 - home, pg)
    # the pressure the two pressure terms give (the offsets converted at the ISA gradient)
    p_terms = isa_pressure_pa(a - bp.ground_m - bp.temp_m - home, pg)
    np.testing.assert_allclose(p_terms - p_clean, bp.dp_thrust_pa + bp.dp_wcf_pa, atol=1e-6)
    assert np.abs(bp.dp_thrust_pa).max() > 40 and np.abs(bp.dp_wcf_pa).max() > 5
    # presets.compensated: the series a filter knowing every coefficient sees = the bare flight's
    comp = presets.compensated(full).get("baro").data
    bare_baro = r0.series.get("baro").data
    np.testing.assert_allclose(comp["alt_m"], bare_baro["alt_m"], atol=1e-8)
    np.testing.assert_allclose(comp["pressure_pa"], bare_baro["pressure_pa"], rtol=1e-12)
    np.testing.assert_allclose(comp["temperature_c"], bare_baro["temperature_c"], atol=1e-9)
    assert full.series.get("baro").data["alt_m"].to_numpy() is not comp["alt_m"].to_numpy()
    np.testing.assert_array_equal(full.series.get("baro").data["alt_m"], a)      # untouched


def test_wind_and_drag():
    """The air-relative velocity is C^T (v - wind); the copter's rotors carry the specific force
    less the drag, so its body z is -(f + k |v_a| v_a) normalised; a plane crabs into the wind
    (little sideslip in straight flight) and its pitot reads the air, not the ground."""
    r = simulate("copter", duration_s=240.0, seed=6, pattern="legs", wind_mps=4.0,
                 wind_from_deg=90.0, drag_per_m=0.02, **FAST)
    a = r.truth.air
    np.testing.assert_allclose(a.wind_ned_mps[0], [0.0, -4.0, 0.0], atol=1e-12)   # from east
    ev = r.trajectory.evaluate(a.t_s)
    C = ev["C_nb"]
    np.testing.assert_allclose(np.einsum("nij,nj->ni", C, a.air_body_mps),
                               ev["vel_ned_mps"] - a.wind_ned_mps, atol=1e-9)
    va = ev["vel_ned_mps"] - a.wind_ned_mps
    thrust = ev["f_ned_mps2"] + 0.02 * np.linalg.norm(va, axis=1)[:, None] * va
    np.testing.assert_allclose(C[:, :, 2], -thrust / np.linalg.norm(thrust, axis=1)[:, None],
                               atol=1e-9)
    # hovering in 4 m/s from the east, the copter leans east: roll atan(k 16 / g) to the right
    hover = (np.linalg.norm(ev["vel_ned_mps"], axis=1) < 1e-9) & (ev["alt_m"] - 488 > 5)
    hover &= np.abs(wrap_pi(ev["yaw_rad"])) < 1e-9
    assert hover.sum() > 20
    np.testing.assert_allclose(ev["roll_rad"][hover], np.arctan(0.02 * 16 / ev["g_mps2"][hover]),
                               atol=1e-3)
    p = presets.physics_flight("plane", "typical", seed=1, duration_s=600.0, **FAST)
    a = p.truth.air
    ev = p.trajectory.evaluate(a.t_s)
    straight = (np.hypot(a.vel_ned_mps[:, 0], a.vel_ned_mps[:, 1]) > 16) & (np.abs(ev["roll_rad"])
                                                                           < np.radians(1))
    assert straight.sum() > 500
    assert np.percentile(np.abs(a.air_body_mps[straight, 1]), 95) < 0.3
    gs = np.hypot(a.vel_ned_mps[:, 0], a.vel_ned_mps[:, 1])
    assert np.abs(a.air_body_mps[straight, 0] - gs[straight]).max() > 3.0    # 4 m/s wind


def test_gusts_are_seeded_smooth_and_of_the_asked_size():
    r = simulate("copter", duration_s=2000.0, seed=7, wind_mps=2.0, wind_gust_mps=1.5,
                 imu_rate_hz=10.0, att_rate_hz=5.0, baro_rate_hz=5.0, truth_rate_hz=1.0)
    w = r.truth.air.wind_ned_mps
    assert np.std(w[:, 0]) == pytest.approx(1.5, rel=0.35) and np.all(w[:, 2] == 0)
    assert np.abs(np.diff(w[:, 0])).max() < 0.2                              # 10 Hz: smooth
    again = simulate("copter", duration_s=2000.0, seed=7, wind_mps=2.0, wind_gust_mps=1.5,
                     imu_rate_hz=10.0, att_rate_hz=5.0, baro_rate_hz=5.0, truth_rate_hz=1.0)
    np.testing.assert_array_equal(again.truth.air.wind_ned_mps, w)


def test_armed_and_landed_state():
    """Armed with the motors (3 s before the take-off until 1 s after touchdown), not landed
    from the first centimetre up, landed 1 s after touchdown; the rest segments at both ends
    are disarmed, landed and still (no vibration, the true specific force -g)."""
    r = simulate("copter", duration_s=220.0, seed=8, pattern="legs", rest_before_s=40.0,
                 rest_after_s=30.0, vib_rms_mps2=2.0, **FAST)
    st, p = r.truth.state, r.params
    t0 = p.t0_s
    tf = t0 + 40.0 + np.arange(0, 1.0, 1e-4)                 # the lift-off, finely
    lift = tf[np.argmax(r.trajectory.evaluate(tf)["alt_m"] - 488.0 >= 0.01)]
    np.testing.assert_allclose(st.t_s[:3], [t0, t0 + 37.0, lift], atol=0.021)
    assert list(st.armed) == [False, True, True, True, False]
    assert list(st.landed) == [True, True, False, True, True]
    t_td = r.trajectory.motors_off_s - 1.0 + t0
    tf = t_td - np.arange(0, 1.0, 1e-4)                      # the last centimetre, finely
    down = tf[np.argmax(r.trajectory.evaluate(tf)["alt_m"] - 488.0 >= 0.01)]
    assert st.t_s[3] == pytest.approx(down + 1.0, abs=0.021)                 # land detected
    assert st.t_s[4] == pytest.approx(t_td + 1.0, abs=0.021)                  # motors stop
    assert p.duration_s + t0 - t_td == pytest.approx(30.0, abs=1e-6)
    # still while disarmed: no vibration at all
    armed, _ = st.at(r.truth.t_imu_s)
    vib = r.truth.imu_effects.vib_body_mps2
    assert np.all(vib[~armed] == 0) and np.abs(vib[armed]).max() > 1.0
    stream = r.series.get("state").data
    np.testing.assert_array_equal(stream["t_s"], st.t_s)
    assert stream["landed"].dtype == bool
    with pytest.raises(Exception, match="too short"):
        simulate("copter", duration_s=200.0, rest_before_s=100.0, pattern="legs")


# ------------------------------------------------------------------------------------------
# the defaults are untouched
# ------------------------------------------------------------------------------------------
def test_defaults_log_nothing_new_and_zeros_change_nothing(tmp_path):
    """Without a physics option a flight logs nothing new (no stream, no truth column, the same
    bytes with every new option given at its default); with ``log_physics`` and no term, the
    baro is bit for bit the default flight's."""
    kw = dict(duration_s=100.0, seed=9, **FAST)
    r = simulate("copter", **kw)
    assert not r.params.logs_physics and r.truth.air is None and r.truth.baro_physics is None
    assert {s.kind for s in r.series.streams} == {"imu", "attitude", "baro", "ref", "truth"}
    assert "baro_thrust_err_m" not in r.truth_frame()
    zeros = dict(thrust_pa=0.0, wcf_fwd=0.0, ground_offset_m=0.0, temp_coef_m_per_c=0.0,
                 temp_rise_c=0.0, wind_mps=0.0, wind_gust_mps=0.0, drag_per_m=0.0,
                 pattern="default", ctrl_rate_hz=10.0, thrust_hover=0.4)
    z = simulate("copter", **kw, **zeros)
    for ext in ("bin", "ulg", "csv"):
        a = write_sim(r, tmp_path / f"a.{ext}")
        b = write_sim(z, tmp_path / f"b.{ext}")
        assert a[0].read_bytes() == b[0].read_bytes() and a[1].read_bytes() == b[1].read_bytes()
    lp = simulate("copter", **kw, log_physics=True)
    assert lp.params.logs_physics and lp.truth.air is not None
    for c in ("alt_m", "pressure_pa", "temperature_c"):
        np.testing.assert_array_equal(lp.series.get("baro").data[c], r.series.get("baro").data[c])
    np.testing.assert_array_equal(lp.series.get("imu").data["acc_z_mps2"],
                                  r.series.get("imu").data["acc_z_mps2"])


# ------------------------------------------------------------------------------------------
# every format, read back by pymavlink / pyulog / pandas
# ------------------------------------------------------------------------------------------
def _state_events(st):
    """The EV ids the DataFlash log must carry for a VehicleState."""
    ids = ([10] if st.armed[0] else []) + [18 if st.landed[0] else 28]
    for i in range(1, len(st.t_s)):
        if st.armed[i] != st.armed[i - 1]:
            ids.append(10 if st.armed[i] else 11)
        if st.landed[i] != st.landed[i - 1]:
            ids.append(18 if st.landed[i] else 28)
    return ids


def test_dataflash_fields(full, tmp_path):
    from pymavlink import DFReader
    path = tmp_path / "p.bin"
    write_sim(full, path)
    m = {k: pd.DataFrame([x.to_dict() for x in v])
         for k, v in _by_type(DFReader.DFReader_binary(str(path))).items()}
    a = full.truth.air
    ct = m["CTUN"]
    np.testing.assert_array_equal(ct["TimeUS"] / 1e6, a.t_s)
    np.testing.assert_array_equal(ct["ThO"], _f32(a.thrust_norm))
    assert ct["ThO"].between(0, 1).all() and ct["ThO"].max() > 0.4
    eas = np.maximum(a.air_body_mps[:, 0], 0) * np.sqrt(a.rho_kgpm3 / 1.225)
    np.testing.assert_allclose(m["ARSP"]["Airspeed"], eas, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(m["ARSP"]["DiffPress"], 0.5 * a.rho_kgpm3
                               * np.maximum(a.air_body_mps[:, 0], 0) ** 2, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(m["XKF2"]["VWN"], a.wind_ned_mps[:, 0], atol=0.00501)
    np.testing.assert_allclose(m["XKF2"]["VWE"], a.wind_ned_mps[:, 1], atol=0.00501)
    np.testing.assert_allclose(m["BARO"]["Temp"], full.truth.baro_physics.temperature_c,
                               atol=0.00501)
    st = full.truth.state
    assert list(m["EV"]["Id"]) == _state_events(st)
    assert set(m["EV"]["TimeUS"] / 1e6) == set(st.t_s)
    # the plane logs ArduPlane's CTUN: ThO in percent, As the equivalent airspeed
    r = presets.physics_flight("plane", "typical", seed=2, duration_s=300.0, **SLOW)
    write_sim(r, tmp_path / "plane.bin")
    pm = _by_type(DFReader.DFReader_binary(str(tmp_path / "plane.bin")))
    tho = np.array([x.ThO for x in pm["CTUN"]])
    np.testing.assert_allclose(tho, 100 * r.truth.air.thrust_norm, rtol=1e-6, atol=1e-5)
    assert "NavRoll" in pm["CTUN"][0].get_fieldnames()
    np.testing.assert_allclose([x.As for x in pm["CTUN"]], [x.Airspeed for x in pm["ARSP"]])


def test_ulog_fields(full, tmp_path):
    from pyulog import ULog
    path = tmp_path / "p.ulg"
    write_sim(full, path)
    u = ULog(str(path))
    assert not u.file_corruption
    a, st = full.truth.air, full.truth.state
    ts = u.get_dataset("vehicle_thrust_setpoint").data
    np.testing.assert_array_equal(ts["timestamp"] / 1e6, a.t_s)
    np.testing.assert_array_equal(ts["xyz[2]"], _f32(-a.thrust_norm))
    np.testing.assert_array_equal(ts["xyz[0]"], 0.0)
    av = u.get_dataset("airspeed_validated").data
    np.testing.assert_array_equal(av["true_airspeed_m_s"], _f32(np.maximum(a.air_body_mps[:, 0], 0)))
    w = u.get_dataset("wind").data
    np.testing.assert_array_equal(w["windspeed_east"], _f32(a.wind_ned_mps[:, 1]))
    ad = u.get_dataset("vehicle_air_data").data
    np.testing.assert_array_equal(ad["baro_temp_celcius"], _f32(full.truth.baro_physics.temperature_c))
    ld = u.get_dataset("vehicle_land_detected").data
    arm = u.get_dataset("actuator_armed").data
    armed, landed = st.at(ld["timestamp"] / 1e6)
    np.testing.assert_array_equal(ld["landed"].astype(bool), landed)
    np.testing.assert_array_equal(arm["armed"].astype(bool), armed)
    assert set(st.t_s) <= set(ld["timestamp"] / 1e6)            # every change is published
    assert np.diff(ld["timestamp"]).max() <= 1_000_000


def test_tlog_fields(tmp_path):
    from pymavlink import mavutil
    r = simulate("copter", duration_s=170.0, seed=10, **SLOW, **FULL)
    path = tmp_path / "p.tlog"
    write_sim(r, path)
    msgs = _by_type(mavutil.mavlink_connection(str(path)))
    assert "BAD_DATA" not in msgs
    a, st = r.truth.air, r.truth.state
    hud = msgs["VFR_HUD"]
    assert len(hud) == len(a.t_s)
    np.testing.assert_array_equal([x.throttle for x in hud], np.round(100 * a.thrust_norm))
    eas = np.maximum(a.air_body_mps[:, 0], 0) * np.sqrt(a.rho_kgpm3 / 1.225)
    np.testing.assert_allclose([x.airspeed for x in hud], eas, rtol=1e-6, atol=1e-6)
    wind = msgs["WIND"]
    assert wind[0].direction == pytest.approx(240.0, abs=1e-4)
    assert wind[0].speed == pytest.approx(3.0, rel=1e-6)
    sp = msgs["SCALED_PRESSURE"]
    np.testing.assert_allclose([x.temperature / 100 for x in sp],
                               r.truth.baro_physics.temperature_c, atol=0.00501)
    boot = 1767225600.0 + 0.002          # the writer's boot epoch and link delay

    def state_at(msg_list, field):
        # the receive time, a float of unix seconds (0.2 us steps): to 0.1 ms
        t = np.round(np.array([x._timestamp - boot for x in msg_list]), 4)
        return t, np.array([field(x) for x in msg_list])

    t, armed = state_at(msgs["HEARTBEAT"], lambda x: bool(x.base_mode & 128))
    np.testing.assert_array_equal(armed, st.at(t + 1e-6)[0])
    assert set(np.round(st.t_s[1:][st.armed[1:] != st.armed[:-1]], 3)) <= set(np.round(t, 3))
    t, ls = state_at(msgs["EXTENDED_SYS_STATE"], lambda x: x.landed_state)
    np.testing.assert_array_equal(ls, np.where(st.at(t + 1e-6)[1], 1, 2))
    assert set(np.round(st.t_s, 3)) <= set(np.round(t, 3))


def test_csv_fields(full, tmp_path):
    path = tmp_path / "p.csv"
    write_sim(full, path)
    df = pd.read_csv(path)
    a = full.truth.air
    rows = df.dropna(subset=["thrust_norm"])
    np.testing.assert_array_equal(rows["time_s"], a.t_s)
    np.testing.assert_array_equal(rows["thrust_norm"], a.thrust_norm)
    for c, j in (("airspeed_mps", 0), ("air_vy_mps", 1), ("air_vz_mps", 2)):
        np.testing.assert_array_equal(rows[c], a.air_body_mps[:, j])
    b = df.dropna(subset=["baro_alt_m"])
    np.testing.assert_array_equal(b["temperature_c"], full.truth.baro_physics.temperature_c)
    np.testing.assert_array_equal(b["baro_alt_m"], full.series.get("baro").data["alt_m"])


@pytest.mark.parametrize("ext", ["bin", "tlog", "ulg", "csv"])
def test_our_readers_read_the_physics_logs_clean(ext, tmp_path):
    """The new records leave our readers' streams as they were: no damage, the same baro and
    IMU (what the readers for thrust, airspeed and state will add is checked above by
    pymavlink / pyulog / pandas)."""
    from baroins_cli.io import read_log
    r = simulate("copter", duration_s=170.0, seed=11, **SLOW, **FULL)
    path = tmp_path / f"p.{ext}"
    write_sim(r, path)
    got = read_log(path)
    assert got.damage.clean, got.damage.summary()
    b = got.get("baro").data["alt_m"].to_numpy()
    b0 = r.series.get("baro").data["alt_m"].to_numpy()
    d = b - b0
    assert np.abs(d - np.median(d)).max() < 2e-3
    np.testing.assert_allclose(got.get("imu").t_s, r.series.get("imu").t_s, atol=1e-6)


def test_truth_csv_has_the_terms(full, tmp_path):
    paths = write_sim(full, tmp_path / "p.ulg")
    t = pd.read_csv(paths[1])
    bp = full.truth.baro_physics
    for c, v in (("baro_thrust_err_m", bp.thrust_m), ("baro_wcf_err_m", bp.wcf_m),
                 ("baro_ground_err_m", bp.ground_m), ("baro_temp_err_m", bp.temp_m),
                 ("thrust_norm", bp.thrust_norm), ("hag_m", bp.hag_m),
                 ("baro_temp_c", bp.temperature_c), ("air_x_mps", bp.air_body_mps[:, 0])):
        np.testing.assert_allclose(t[c], v, atol=6e-8)
    np.testing.assert_allclose(t["baro_gm_error_m"] + t["baro_white_error_m"] + t["baro_thrust_err_m"]
                               + t["baro_wcf_err_m"] + t["baro_ground_err_m"] + t["baro_temp_err_m"],
                               t["baro_error_m"], atol=5e-7)
    assert set(t["armed"]) == {0, 1} and set(t["landed"]) == {0, 1}


# ------------------------------------------------------------------------------------------
# presets, the true coefficients, the command line
# ------------------------------------------------------------------------------------------
def test_physics_presets_and_their_truth():
    p = presets.physics_params("copter", "typical", seed=3)
    assert (p.physics.thrust_pa, p.physics.wcf_fwd, p.pattern) == (-120.0, -0.12, "legs")
    tn = presets.true_noise(p)
    assert tn["baro_thrust_pa"] == -120.0 and tn["baro_wcf_fwd"] == -0.12 and tn["baro_physics"]
    assert tn["baro_wcf_bck"] == 0.0
    cfg = presets.true_config(p)["baro_error"]
    assert cfg["thrust_pa"] == -120.0 and cfg["wcf_dn"] == 0.0 and cfg["ground_offset_m"] == 0.0
    full = presets.physics_params("plane", "full", duration_s=900.0)
    assert full.physics.ground_offset_m < 0 and full.physics.temp_coef_m_per_c > 0
    assert full.events.rest_before_s == 60.0 and full.air.wind_gust_mps > 0
    # a flight without physics: the config keeps to the noise keys (as before)
    assert "thrust_pa" not in presets.true_config(presets.params("quadplane"))["baro_error"]
    assert not presets.true_noise(presets.params("quadplane"))["baro_physics"]
    # physics on an unkind preset, overrides on top
    q = presets.params("copter_vibe25", physics="typical", wcf_fwd=-0.2)
    assert q.physics.thrust_pa == -120.0 and q.physics.wcf_fwd == -0.2 and q.vib.rms_mps2 == 3.0
    from baroins_cli.errors import UsageError
    with pytest.raises(UsageError, match="not 'quadplane'"):
        presets.physics_params("quadplane", "typical")
    with pytest.raises(UsageError, match="unknown physics level"):
        presets.physics_params("copter", "wild")


def test_cli_physics_options(tmp_path):
    out = tmp_path / "a.bin"
    res = CliRunner().invoke(cli, ["simulate", "-o", str(out), "--physics", "typical",
                                   "--wcf-fwd", "-0.2", "--ground-offset-m", "-0.5",
                                   "--imu-rate", "50", "--seed", "4"])
    assert res.exit_code == 0, res.output
    assert "baro physics: thrust_pa -120, wcf_fwd -0.2, ground_offset_m -0.5" in res.output
    t = pd.read_csv(tmp_path / "a.truth.csv")
    api = presets.physics_flight("copter", "typical", seed=4, wcf_fwd=-0.2, ground_offset_m=-0.5,
                                 imu_rate_hz=50.0)
    np.testing.assert_allclose(t["baro_wcf_err_m"], api.truth.baro_physics.wcf_m, atol=6e-8)
    res = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "b.ulg"), "--log-physics",
                                   "--duration", "90", "--json"])
    assert res.exit_code == 0 and '"thrust_pa": 0.0' in res.output


@pytest.mark.parametrize("args,msg", [
    (["--thrust-pa", "-9000"], "--thrust-pa -9000 is out of range"),
    (["--wcf-up", "2"], "--wcf-up 2 is out of range"),
    (["--ground-height-m", "0"], "--ground-height-m 0 is out of range"),
    (["--wind", "-1"], "must be a finite number >= 0"),
    (["--pattern", "legs", "--profile", "quadplane"], "for the copter and plane profiles"),
    (["--physics", "typical", "--profile", "paper"], "not 'paper'"),
    (["--rest-before", "1"], "--rest-before 1 s must be between 5 and 3600 s"),
    (["--rest-after", "30", "--profile", "paper"], "for the copter, plane and quadplane"),
    (["--ctrl-rate", "0"], "ctrl_rate_hz = 0 is out of range"),
])
def test_cli_bad_physics_options(tmp_path, args, msg):
    assert_simulate_refuses(tmp_path, args, msg)


@pytest.mark.parametrize("profile,kw", [
    ("quadplane", dict(duration_s=300.0)),
    ("paper", dict(duration_s=500.0)),
    ("plane", dict(duration_s=300.0, air_start=True)),
])
def test_every_profile_logs_the_physics(profile, kw, tmp_path):
    """Wind and the physics records on the other profiles: state events (armed from the start
    where the motors never stop: ARMED first), thrust 0..1, air velocity = C^T (v - wind); the
    logs read clean."""
    from pymavlink import DFReader
    from baroins_cli.io import read_log
    r = simulate(profile, seed=12, wind_mps=5.0, wind_from_deg=30.0, thrust_pa=-50.0,
                 imu_rate_hz=10.0, att_rate_hz=5.0, baro_rate_hz=5.0, truth_rate_hz=2.0,
                 ctrl_rate_hz=2.0, **kw)
    a, st = r.truth.air, r.truth.state
    assert 0 <= a.thrust_norm.min() and a.thrust_norm.max() <= 1 and a.thrust_norm.max() > 0.2
    ev = r.trajectory.evaluate(a.t_s)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", ev["C_nb"], a.air_body_mps),
                               ev["vel_ned_mps"] - a.wind_ned_mps, atol=1e-9)
    write_sim(r, tmp_path / "p.bin")
    evs = [m.Id for m in _by_type(DFReader.DFReader_binary(str(tmp_path / "p.bin")))["EV"]]
    assert evs == _state_events(st)
    if profile != "quadplane":
        assert evs[0] == 10 and st.armed[0]                   # the motors run from the start
    for ext in ("bin", "ulg"):
        write_sim(r, tmp_path / f"q.{ext}")
        assert read_log(tmp_path / f"q.{ext}").damage.clean
