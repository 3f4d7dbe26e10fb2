"""MAVLink telemetry ``.tlog`` writer for simulated flights (MAVLink 2, pymavlink's packer).

A tlog is a sequence of records: 8-byte big-endian receive time (unix epoch, us) then one
MAVLink packet.  The vehicle (system 1, component 1, autopilot ArduPilotMega) sends:
HEARTBEAT 1 Hz; STATUSTEXT with the firmware string; HIGHRES_IMU at the IMU rate (m/s^2,
rad/s, abs_pressure hPa and pressure_alt on the samples that coincide with a baro sample,
flagged in fields_updated); ATTITUDE (rad) at the attitude rate; SCALED_PRESSURE (hPa,
cdegC) at the baro rate; GPS_RAW_INT (alt mm AMSL) and GLOBAL_POSITION_INT (the GPS fix
again: the simulator has no onboard EKF) at the GPS rate; SIM_STATE (truth, float alt AMSL,
vd down) at the truth rate.  Vehicle clocks are time_usec / time_boot_ms since boot; the
receive time is boot + vehicle time + 2 ms.

With the baro's physics (``SimParams.logs_physics``) also: VFR_HUD (airspeed the pitot's
equivalent airspeed along body x, throttle in percent, alt the baro's AMSL, climb) and WIND
(direction the wind comes from, deg; speed) at the control-log rate; HEARTBEAT's base_mode
with MAV_MODE_FLAG_SAFETY_ARMED while armed (and one more HEARTBEAT at each arming or
disarming); EXTENDED_SYS_STATE (landed_state ON_GROUND / IN_AIR) at 1 Hz and at each change.

Packing is per message in Python (about 20 us a message), so keep tlog durations modest.
"""
from __future__ import annotations

import struct
from types import SimpleNamespace

import numpy as np

MAV_TYPE = {"copter": 2, "paper": 1, "plane": 1, "quadplane": 1}   # QUADROTOR, FIXED_WING
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
LINK_DELAY_US = 2000
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR = 1, 2


def tlog_bytes(result) -> bytes:
    """The tlog of a :class:`~baroins_cli.sim.simulator.SimResult` as bytes."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from .dataflash import BOOT_UNIX_S

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    c = _columns(result)
    t_all, kind_all, idx_all, order = _send_order(c)
    boot_us = int(BOOT_UNIX_S * 1e6)
    out = []
    hdr = struct.Struct(">Q")

    def emit(t_us, msg):
        out.append(hdr.pack(boot_us + int(t_us) + LINK_DELAY_US))
        out.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256

    emit(c.t_imu[0], mavlink.MAVLink_statustext_message(6, result.firmware.encode()))
    for j in order:
        k = kind_all[j]
        emit(t_all[j], _MESSAGES[k](mavlink, c, idx_all[j], t_all[j]))
    return b"".join(out)


def _columns(result) -> SimpleNamespace:
    """The columns every message takes its fields from, in the messages' units (times in us
    since boot)."""
    fs = result.series
    p = result.params
    imu = fs.get("imu").data
    att = fs.get("attitude").data
    baro = fs.get("baro").data
    ref = fs.get("ref").data
    tr = fs.get("truth").data
    c = SimpleNamespace()
    c.t_imu, c.t_att, c.t_baro, c.t_ref, c.t_tr = (_us(d["t_s"]) for d in (imu, att, baro, ref, tr))
    c.t_end = max(c.t_imu[-1], c.t_baro[-1])
    c.t_hb = np.arange(0, c.t_end + 1, 1_000_000, dtype=np.int64) + c.t_imu[0]
    c.air = result.truth.air
    if c.air is not None:
        _air_columns(c, result, baro, tr)
    c.ev = [s for s in fs.all("event") if len(s)]          # camera triggers (sim/camera.py)
    if c.ev:
        c.cam_img = c.ev[0].data["image"].to_numpy()
    c.press_hpa = baro["pressure_pa"].to_numpy() / 100.0
    c.baro_alt = baro["alt_m"].to_numpy()
    c.temp_c = baro["temperature_c"].to_numpy()
    c.baro_pos = np.searchsorted(c.t_baro, c.t_imu, side="right") - 1
    c.baro_same = (c.baro_pos >= 0) & (c.t_baro[np.clip(c.baro_pos, 0, None)] == c.t_imu)
    c.acc = imu[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()
    c.gyr = imu[["gyr_x_radps", "gyr_y_radps", "gyr_z_radps"]].to_numpy()
    c.roll, c.pitch, c.yaw = (att[k].to_numpy() for k in ("roll_rad", "pitch_rad", "yaw_rad"))
    c.rates = np.column_stack([np.interp(c.t_att, c.t_imu, c.gyr[:, i]) for i in range(3)])
    c.lat7 = np.round(ref["lat_deg"].to_numpy() * 1e7).astype(np.int64)
    c.lon7 = np.round(ref["lon_deg"].to_numpy() * 1e7).astype(np.int64)
    c.ref_alt = ref["alt_m"].to_numpy()
    c.vn, c.ve, c.vz = ref["vn_mps"].to_numpy(), ref["ve_mps"].to_numpy(), ref["vz_mps"].to_numpy()
    c.spd = np.hypot(c.vn, c.ve)
    c.cog = np.degrees(np.arctan2(c.ve, c.vn)) % 360.0
    from ..trajectory import euler_to_quat
    c.tq = euler_to_quat(tr["roll_rad"].to_numpy(), tr["pitch_rad"].to_numpy(),
                         tr["yaw_rad"].to_numpy())
    c.trc = {k: tr[k].to_numpy() for k in tr.columns}
    c.fix = ref["fix"].to_numpy()
    c.nsat = ref["n_sats"].to_numpy()
    c.mav_type = MAV_TYPE.get(p.profile, 2)
    c.home = p.site.home_alt_m
    c.gps_noise_m = p.gps.noise_m
    c.last_press = (float(c.press_hpa[0]), float(c.baro_alt[0]), float(c.temp_c[0]))
    return c


def _us(col) -> np.ndarray:
    return np.round(col.to_numpy(dtype=float) * 1e6).astype(np.int64)


def _air_columns(c: SimpleNamespace, result, baro, tr) -> None:
    """The state messages (heartbeats also at each arming / disarming, EXTENDED_SYS_STATE with
    the heartbeats and at each change of the landed state), VFR_HUD and WIND, into ``c``."""
    air, st = c.air, result.truth.state
    t_st = np.round(st.t_s * 1e6).astype(np.int64)
    arm_change = np.concatenate([[False], st.armed[1:] != st.armed[:-1]])
    c.t_hb = np.union1d(c.t_hb, t_st[arm_change])
    c.t_ext = np.union1d(np.arange(0, c.t_end + 1, 1_000_000, dtype=np.int64) + c.t_imu[0], t_st)
    c.hb_armed = st.at(c.t_hb / 1e6)[0]
    c.ext_landed = st.at(c.t_ext / 1e6)[1]
    c.t_air = np.round(air.t_s * 1e6).astype(np.int64)
    c.eas = air.pitot_tas_mps * air.eas_factor
    c.hud_alt = np.interp(air.t_s, baro["t_s"].to_numpy(), baro["alt_m"].to_numpy())
    c.hud_climb = -np.interp(air.t_s, tr["t_s"].to_numpy(), tr["vd_mps"].to_numpy())
    c.hud_gs = np.hypot(air.vel_ned_mps[:, 0], air.vel_ned_mps[:, 1])
    c.hud_hdg = np.round(np.degrees(air.yaw_rad)).astype(np.int64) % 360
    c.hud_thr = np.round(100.0 * air.thrust_norm).astype(np.int64)
    c.wind = air.wind_ned_mps
    c.wind_dir = np.degrees(np.arctan2(-c.wind[:, 1], -c.wind[:, 0])) % 360.0
    c.wind_spd = np.linalg.norm(c.wind, axis=1)


def _send_order(c: SimpleNamespace):
    """Every message as (time, kind, index); one stable sort by time, then kind (its
    priority), gives the send order."""
    kinds = [(c.t_hb, 0), (c.t_tr, 1), (c.t_ref, 2), (c.t_ref, 3), (c.t_baro, 4), (c.t_att, 5),
             (c.t_imu, 6)]
    if c.air is not None:
        kinds += [(c.t_ext, 7), (c.t_air, 8), (c.t_air, 9)]
    if c.ev:
        kinds.append((_us(c.ev[0].data["t_s"]), 10))
    t_all = np.concatenate([k[0] for k in kinds])
    kind_all = np.concatenate([np.full(len(k[0]), k[1]) for k in kinds])
    idx_all = np.concatenate([np.arange(len(k[0])) for k in kinds])
    return t_all, kind_all, idx_all, np.lexsort((kind_all, t_all))


def _heartbeat(mavlink, c, i, t):
    base = 0x59 if t > c.t_imu[0] + 30e6 else 0x51
    if c.air is not None and c.hb_armed[i]:
        base |= MAV_MODE_FLAG_SAFETY_ARMED
    return mavlink.MAVLink_heartbeat_message(c.mav_type, MAV_AUTOPILOT_ARDUPILOTMEGA, base, 0, 4, 3)


def _sim_state(mavlink, c, i, t):
    tq, trc = c.tq, c.trc
    return mavlink.MAVLink_sim_state_message(
        tq[i, 0], tq[i, 1], tq[i, 2], tq[i, 3], trc["roll_rad"][i], trc["pitch_rad"][i],
        trc["yaw_rad"][i], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        trc["lat_deg"][i], trc["lon_deg"][i], trc["alt_m"][i], 0.0, 0.0,
        trc["vn_mps"][i], trc["ve_mps"][i], trc["vd_mps"][i],
        int(round(trc["lat_deg"][i] * 1e7)), int(round(trc["lon_deg"][i] * 1e7)))


def _global_position(mavlink, c, i, t):
    return mavlink.MAVLink_global_position_int_message(
        int(t // 1000), int(c.lat7[i]), int(c.lon7[i]), int(round(c.ref_alt[i] * 1e3)),
        int(round((c.ref_alt[i] - c.home) * 1e3)), int(round(c.vn[i] * 100)),
        int(round(c.ve[i] * 100)), int(round(-c.vz[i] * 100)), int(round(c.cog[i] * 100)) % 36000)


def _gps_raw(mavlink, c, i, t):
    return mavlink.MAVLink_gps_raw_int_message(
        int(t), int(c.fix[i]), int(c.lat7[i]), int(c.lon7[i]), int(round(c.ref_alt[i] * 1e3)),
        80, 120, int(round(c.spd[i] * 100)), int(round(c.cog[i] * 100)) % 36000, int(c.nsat[i]),
        int(round(c.ref_alt[i] * 1e3)), int(c.gps_noise_m * 700), int(c.gps_noise_m * 1000),
        300, 0, 0)


def _scaled_pressure(mavlink, c, i, t):
    return mavlink.MAVLink_scaled_pressure_message(
        int(t // 1000), c.press_hpa[i], 0.0, int(round(c.temp_c[i] * 100)), 0)


def _attitude(mavlink, c, i, t):
    return mavlink.MAVLink_attitude_message(
        int(t // 1000), c.roll[i], c.pitch[i], c.yaw[i], c.rates[i, 0], c.rates[i, 1],
        c.rates[i, 2])


def _highres_imu(mavlink, c, i, t):
    """HIGHRES_IMU; the pressure fields (the last baro sample) flagged updated on the samples
    that coincide with a baro sample."""
    fields = 0b111111                      # acc + gyro
    if c.baro_same[i]:
        b = c.baro_pos[i]
        c.last_press = (float(c.press_hpa[b]), float(c.baro_alt[b]), float(c.temp_c[b]))
        fields |= (1 << 9) | (1 << 11) | (1 << 12)
    a, g, last_press = c.acc[i], c.gyr[i], c.last_press
    return mavlink.MAVLink_highres_imu_message(
        int(t), a[0], a[1], a[2], g[0], g[1], g[2], 0.0, 0.0, 0.0,
        last_press[0], 0.0, last_press[1], last_press[2], fields, 0)


def _extended_sys_state(mavlink, c, i, t):
    return mavlink.MAVLink_extended_sys_state_message(
        0, MAV_LANDED_STATE_ON_GROUND if c.ext_landed[i] else MAV_LANDED_STATE_IN_AIR)


def _vfr_hud(mavlink, c, i, t):
    return mavlink.MAVLink_vfr_hud_message(
        float(c.eas[i]), float(c.hud_gs[i]), int(c.hud_hdg[i]), int(c.hud_thr[i]),
        float(c.hud_alt[i]), float(c.hud_climb[i]))


def _wind(mavlink, c, i, t):
    return mavlink.MAVLink_wind_message(float(c.wind_dir[i]), float(c.wind_spd[i]),
                                        float(c.wind[i, 2]))


def _camera_feedback(mavlink, c, i, t):
    j = min(int(np.searchsorted(c.t_ref, t)), len(c.t_ref) - 1)
    return mavlink.MAVLink_camera_feedback_message(
        int(t), 1, 0, int(c.cam_img[i]), int(c.lat7[j]), int(c.lon7[j]), float(c.ref_alt[j]),
        float(c.ref_alt[j] - c.home), 0.0, 0.0, 0.0, 0.0, 0, int(c.cam_img[i]))


#: kind (the send priority at equal times) -> its message's builder
_MESSAGES = {0: _heartbeat, 1: _sim_state, 2: _global_position, 3: _gps_raw,
             4: _scaled_pressure, 5: _attitude, 6: _highres_imu, 7: _extended_sys_state,
             8: _vfr_hud, 9: _wind, 10: _camera_feedback}
