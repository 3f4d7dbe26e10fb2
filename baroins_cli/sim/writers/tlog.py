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

    fs = result.series
    p = result.params
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    imu = fs.get("imu").data
    att = fs.get("attitude").data
    baro = fs.get("baro").data
    ref = fs.get("ref").data
    tr = fs.get("truth").data

    def us(col):
        return np.round(col.to_numpy(dtype=float) * 1e6).astype(np.int64)

    t_imu, t_att, t_baro, t_ref, t_tr = (us(d["t_s"]) for d in (imu, att, baro, ref, tr))
    t_end = max(t_imu[-1], t_baro[-1])
    t_hb = np.arange(0, t_end + 1, 1_000_000, dtype=np.int64) + t_imu[0]
    air, st = result.truth.air, result.truth.state
    if air is not None:
        # the state messages: heartbeats also at each arming / disarming, EXTENDED_SYS_STATE
        # with the heartbeats and at each change of the landed state
        t_st = np.round(st.t_s * 1e6).astype(np.int64)
        arm_change = np.concatenate([[False], st.armed[1:] != st.armed[:-1]])
        t_hb = np.union1d(t_hb, t_st[arm_change])
        t_ext = np.union1d(np.arange(0, t_end + 1, 1_000_000, dtype=np.int64) + t_imu[0], t_st)
        hb_armed = st.at(t_hb / 1e6)[0]
        ext_landed = st.at(t_ext / 1e6)[1]
        t_air = np.round(air.t_s * 1e6).astype(np.int64)
        eas = air.pitot_tas_mps * air.eas_factor
        hud_alt = np.interp(air.t_s, baro["t_s"].to_numpy(), baro["alt_m"].to_numpy())
        hud_climb = -np.interp(air.t_s, tr["t_s"].to_numpy(), tr["vd_mps"].to_numpy())
        hud_gs = np.hypot(air.vel_ned_mps[:, 0], air.vel_ned_mps[:, 1])
        hud_hdg = np.round(np.degrees(air.yaw_rad)).astype(np.int64) % 360
        hud_thr = np.round(100.0 * air.thrust_norm).astype(np.int64)
        wind = air.wind_ned_mps
        wind_dir = np.degrees(np.arctan2(-wind[:, 1], -wind[:, 0])) % 360.0
        wind_spd = np.linalg.norm(wind, axis=1)
    # events: (time, priority, kind, index); one stable sort gives the send order
    kinds = [(t_hb, 0), (t_tr, 1), (t_ref, 2), (t_ref, 3), (t_baro, 4), (t_att, 5), (t_imu, 6)]
    if air is not None:
        kinds += [(t_ext, 7), (t_air, 8), (t_air, 9)]
    ev = [s for s in fs.all("event") if len(s)]          # camera triggers (sim/camera.py)
    if ev:
        kinds.append((us(ev[0].data["t_s"]), 10))
        cam_img = ev[0].data["image"].to_numpy()
    t_all = np.concatenate([k[0] for k in kinds])
    kind_all = np.concatenate([np.full(len(k[0]), k[1]) for k in kinds])
    idx_all = np.concatenate([np.arange(len(k[0])) for k in kinds])
    order = np.lexsort((kind_all, t_all))

    press_hpa = baro["pressure_pa"].to_numpy() / 100.0
    baro_alt = baro["alt_m"].to_numpy()
    temp_c = baro["temperature_c"].to_numpy()
    baro_pos = np.searchsorted(t_baro, t_imu, side="right") - 1
    baro_same = (baro_pos >= 0) & (t_baro[np.clip(baro_pos, 0, None)] == t_imu)
    acc = imu[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()
    gyr = imu[["gyr_x_radps", "gyr_y_radps", "gyr_z_radps"]].to_numpy()
    roll, pitch, yaw = (att[c].to_numpy() for c in ("roll_rad", "pitch_rad", "yaw_rad"))
    rates = np.column_stack([np.interp(t_att, t_imu, gyr[:, i]) for i in range(3)])
    lat7 = np.round(ref["lat_deg"].to_numpy() * 1e7).astype(np.int64)
    lon7 = np.round(ref["lon_deg"].to_numpy() * 1e7).astype(np.int64)
    ref_alt = ref["alt_m"].to_numpy()
    vn, ve, vz = ref["vn_mps"].to_numpy(), ref["ve_mps"].to_numpy(), ref["vz_mps"].to_numpy()
    spd = np.hypot(vn, ve)
    cog = np.degrees(np.arctan2(ve, vn)) % 360.0
    from ..trajectory import euler_to_quat
    tq = euler_to_quat(tr["roll_rad"].to_numpy(), tr["pitch_rad"].to_numpy(),
                       tr["yaw_rad"].to_numpy())
    trc = {c: tr[c].to_numpy() for c in tr.columns}
    fix = ref["fix"].to_numpy()
    nsat = ref["n_sats"].to_numpy()
    mav_type = MAV_TYPE.get(p.profile, 2)
    home = p.site.home_alt_m
    boot_us = int(BOOT_UNIX_S * 1e6)

    out = []
    hdr = struct.Struct(">Q")

    def emit(t_us, msg):
        out.append(hdr.pack(boot_us + int(t_us) + LINK_DELAY_US))
        out.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256

    last_press = (float(press_hpa[0]), float(baro_alt[0]), float(temp_c[0]))
    emit(t_imu[0], mavlink.MAVLink_statustext_message(6, result.firmware.encode()))
    for j in order:
        k = kind_all[j]
        i = idx_all[j]
        t = t_all[j]
        if k == 6:
            fields = 0b111111                      # acc + gyro
            if baro_same[i]:
                b = baro_pos[i]
                last_press = (float(press_hpa[b]), float(baro_alt[b]), float(temp_c[b]))
                fields |= (1 << 9) | (1 << 11) | (1 << 12)
            a, g = acc[i], gyr[i]
            emit(t, mavlink.MAVLink_highres_imu_message(
                int(t), a[0], a[1], a[2], g[0], g[1], g[2], 0.0, 0.0, 0.0,
                last_press[0], 0.0, last_press[1], last_press[2], fields, 0))
        elif k == 5:
            emit(t, mavlink.MAVLink_attitude_message(
                int(t // 1000), roll[i], pitch[i], yaw[i], rates[i, 0], rates[i, 1], rates[i, 2]))
        elif k == 4:
            emit(t, mavlink.MAVLink_scaled_pressure_message(
                int(t // 1000), press_hpa[i], 0.0, int(round(temp_c[i] * 100)), 0))
        elif k == 3:
            emit(t, mavlink.MAVLink_gps_raw_int_message(
                int(t), int(fix[i]), int(lat7[i]), int(lon7[i]), int(round(ref_alt[i] * 1e3)),
                80, 120, int(round(spd[i] * 100)), int(round(cog[i] * 100)) % 36000, int(nsat[i]),
                int(round(ref_alt[i] * 1e3)), int(p.gps.noise_m * 700), int(p.gps.noise_m * 1000),
                300, 0, 0))
        elif k == 2:
            emit(t, mavlink.MAVLink_global_position_int_message(
                int(t // 1000), int(lat7[i]), int(lon7[i]), int(round(ref_alt[i] * 1e3)),
                int(round((ref_alt[i] - home) * 1e3)), int(round(vn[i] * 100)),
                int(round(ve[i] * 100)), int(round(-vz[i] * 100)), int(round(cog[i] * 100)) % 36000))
        elif k == 1:
            emit(t, mavlink.MAVLink_sim_state_message(
                tq[i, 0], tq[i, 1], tq[i, 2], tq[i, 3], trc["roll_rad"][i], trc["pitch_rad"][i],
                trc["yaw_rad"][i], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                trc["lat_deg"][i], trc["lon_deg"][i], trc["alt_m"][i], 0.0, 0.0,
                trc["vn_mps"][i], trc["ve_mps"][i], trc["vd_mps"][i],
                int(round(trc["lat_deg"][i] * 1e7)), int(round(trc["lon_deg"][i] * 1e7))))
        elif k == 10:
            j = min(int(np.searchsorted(t_ref, t)), len(t_ref) - 1)
            emit(t, mavlink.MAVLink_camera_feedback_message(
                int(t), 1, 0, int(cam_img[i]), int(lat7[j]), int(lon7[j]), float(ref_alt[j]),
                float(ref_alt[j] - home), 0.0, 0.0, 0.0, 0.0, 0, int(cam_img[i])))
        elif k == 0:
            base = 0x59 if t > t_imu[0] + 30e6 else 0x51
            if air is not None and hb_armed[i]:
                base |= MAV_MODE_FLAG_SAFETY_ARMED
            emit(t, mavlink.MAVLink_heartbeat_message(
                mav_type, MAV_AUTOPILOT_ARDUPILOTMEGA, base, 0, 4, 3))
        elif k == 7:
            emit(t, mavlink.MAVLink_extended_sys_state_message(
                0, MAV_LANDED_STATE_ON_GROUND if ext_landed[i] else MAV_LANDED_STATE_IN_AIR))
        elif k == 8:
            emit(t, mavlink.MAVLink_vfr_hud_message(
                float(eas[i]), float(hud_gs[i]), int(hud_hdg[i]), int(hud_thr[i]),
                float(hud_alt[i]), float(hud_climb[i])))
        else:
            emit(t, mavlink.MAVLink_wind_message(float(wind_dir[i]), float(wind_spd[i]),
                                                 float(wind[i, 2])))
    return b"".join(out)
