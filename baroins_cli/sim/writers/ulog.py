"""PX4 ULog ``.ulg`` writer for simulated flights (pyulog has no writer).

Format (PX4 docs, "ULog File Format"): a 16-byte header ('ULog' 0x01 0x12 0x35, version 1,
uint64 start timestamp in us), then messages of a 3-byte header (uint16 payload size, uint8
type): 'B' flag bits (first), 'F' format definitions, 'I' info (sys_name, ver_sw, ...),
'A' add_logged_msg (topic subscription: multi_id, msg_id, name), 'L' logged strings and 'D'
data (uint16 msg_id + packed fields, timestamp first).  All little-endian, packed.

Topics and conventions (PX4's): sensor_combined (accelerometer_m_s2[3] body FRD, gyro_rad[3]);
vehicle_attitude (q[4] body->NED, [w, x, y, z]); vehicle_air_data (baro_alt_meter = indicated
AMSL altitude, baro_pressure_pa, baro_temp_celcius); vehicle_gps_position (lat/lon 1e-7 deg,
alt int32 mm AMSL as in older PX4, vel_d_m_s down, fix_type 3); vehicle_local_position_groundtruth
(x, y, z NED from home, vx, vy, vz down; ref_alt = home AMSL, so true altitude = ref_alt - z).
"""
from __future__ import annotations

import struct

import numpy as np

from ._pack import as_rows, interleave
from ._tables import read_sections

MAGIC = b"ULog\x01\x12\x35"

_NP = {"int8_t": "i1", "uint8_t": "u1", "int16_t": "<i2", "uint16_t": "<u2",
       "int32_t": "<i4", "uint32_t": "<u4", "int64_t": "<i8", "uint64_t": "<u8",
       "float": "<f4", "double": "<f8", "bool": "u1", "char": "S1"}


def _definition(spec: str) -> tuple[str, list[tuple[str, str]]]:
    """``topic, [(type, field), ...]`` of a ULog format definition ``topic:type field;...``."""
    topic, fields = spec.split(":", 1)
    return topic.strip(), [tuple(f.split()) for f in fields.split(";") if f.strip()]


def _topics(filename: str = "ulog_topics.txt") -> dict:
    """The sections of the topic table: ``{topic: [(type, field), ...]}`` each."""
    return {section: dict(_definition(spec) for spec in specs)
            for section, specs in read_sections(filename).items()}


#: the topics of ulog_topics.txt (its comments tell their conventions): TOPICS every log's,
#: PHYSICS_TOPICS what a flight with the baro's physics also logs, CAMERA_TOPICS declared only
#: when the flight has camera triggers
_SECTIONS = _topics()
TOPICS, PHYSICS_TOPICS = _SECTIONS["flight"], _SECTIONS["physics"]
CAMERA_TOPICS = _SECTIONS["camera"]
#: the state topics' periodic rate (vehicle_land_detected, actuator_armed), Hz
STATE_PUBLISH_HZ = 1.0


def _field_dtype(typ: str, name: str):
    if "[" in typ:
        base, k = typ[:-1].split("[")
        return (name, _NP[base], (int(k),))
    return (name, _NP[typ])


def _data_dtype(topic: str) -> np.dtype:
    fields = TOPICS.get(topic) or PHYSICS_TOPICS.get(topic) or CAMERA_TOPICS[topic]
    return np.dtype([("size", "<u2"), ("type", "u1"), ("msg_id", "<u2")]
                    + [_field_dtype(t, n) for t, n in fields])


def _msg(mtype: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), mtype[0]) + payload


def _info(key_type: str, key: str, value) -> bytes:
    if isinstance(value, str):
        v = value.encode()
        k = f"char[{len(v)}] {key}".encode()
    elif key_type == "int32_t":
        v = struct.pack("<i", int(value))
        k = f"int32_t {key}".encode()
    else:
        v = struct.pack("<f", float(value))
        k = f"float {key}".encode()
    return struct.pack("<B", len(k)) + k + v


def _data(topic: str, msg_id: int, n: int, **values) -> np.ndarray:
    dt = _data_dtype(topic)
    arr = np.zeros(n, dtype=dt)
    arr["size"] = dt.itemsize - 3
    arr["type"] = ord("D")
    arr["msg_id"] = msg_id
    for k, v in values.items():
        arr[k] = v
    return arr


def _us(t_s) -> np.ndarray:
    return np.round(np.asarray(t_s, dtype=float) * 1e6).astype(np.int64)


def ulog_bytes(result) -> bytes:
    """The ULog file of a :class:`~baroins_cli.sim.simulator.SimResult` as bytes."""
    fs = result.series
    t_start = int(min(_us(s.data["t_s"].iloc[:1])[0] for s in fs.streams))
    topics = dict(TOPICS)
    if result.truth.air is not None:
        topics.update(PHYSICS_TOPICS)
    ev = [s for s in fs.all("event") if len(s)]          # camera triggers (sim/camera.py)
    if ev:
        topics.update(CAMERA_TOPICS)
    out, ids = _definitions(result, topics, t_start)
    blocks = _sensor_blocks(result, ids)
    blocks.append(_gps_block(result, ids))
    blocks.append(_truth_block(result, ids, t_start))
    if result.truth.air is not None:
        blocks += _physics_blocks(result, ids)
    if ev:
        blocks.append(_camera_block(result, ids, ev[0].data))
    return b"".join(out) + interleave(blocks)


def _definitions(result, topics: dict, t_start: int) -> tuple[list, dict]:
    """The header, the formats, the info and parameter messages, the subscriptions and the
    firmware's log line; and each topic's msg_id."""
    p = result.params
    out = [MAGIC, b"\x01", struct.pack("<Q", t_start)]
    out.append(_msg(b"B", bytes(8) + bytes(8) + bytes(24)))
    for topic, fields in topics.items():
        spec = topic + ":" + "".join(f"{t} {n};" for t, n in fields)
        out.append(_msg(b"F", spec.encode()))
    out.append(_msg(b"I", _info("", "sys_name", "baroins-sim")))
    out.append(_msg(b"I", _info("", "ver_sw", "V0.1")))
    out.append(_msg(b"I", _info("", "ver_hw", "SITL")))
    out.append(_msg(b"I", _info("", "sim_profile", p.profile)))
    out.append(_msg(b"I", _info("", "sys_uuid", f"baroins-sim-{p.profile}-{p.seed}")))
    out.append(_msg(b"P", _info("int32_t", "SYS_AUTOSTART", {"copter": 4001, "quadplane": 13000}.get(p.profile, 2100))))
    out.append(_msg(b"P", _info("float", "SIM_BARO_NOISE", p.baro.white_m)))
    ids = {}
    for i, topic in enumerate(topics):
        ids[topic] = i
        out.append(_msg(b"A", struct.pack("<BH", 0, i) + topic.encode()))
    fw = result.firmware
    out.append(_msg(b"L", struct.pack("<BQ", ord("6"), t_start) + fw.encode()))
    return out, ids


def _sensor_blocks(result, ids: dict) -> list:
    """sensor_combined (with PX4's clipping bitfield when the IMU clipped), vehicle_attitude,
    vehicle_air_data."""
    from ..trajectory import euler_to_quat

    fs = result.series
    p = result.params
    imu = fs.get("imu").data
    att = fs.get("attitude").data
    baro = fs.get("baro").data
    blocks = []
    t = _us(imu["t_s"])
    clip = {}
    effects = result.truth.imu_effects
    if effects is not None and effects.clipped is not None:
        # PX4's bitfield: bit 0 x, 1 y, 2 z saturated in this sample's integration window
        clip["accelerometer_clipping"] = effects.clipped.astype(np.uint8) @ [1, 2, 4]
    blocks.append((t, as_rows(_data(
        "sensor_combined", ids["sensor_combined"], len(t), timestamp=t,
        gyro_rad=imu[["gyr_x_radps", "gyr_y_radps", "gyr_z_radps"]].to_numpy(),
        gyro_integral_dt=round(1e6 / p.log.imu_rate_hz),
        accelerometer_m_s2=imu[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy(),
        accelerometer_integral_dt=round(1e6 / p.log.imu_rate_hz), **clip))))
    t = _us(att["t_s"])
    q = euler_to_quat(att["roll_rad"].to_numpy(), att["pitch_rad"].to_numpy(),
                      att["yaw_rad"].to_numpy())
    blocks.append((t, as_rows(_data("vehicle_attitude", ids["vehicle_attitude"], len(t),
                                    timestamp=t, timestamp_sample=t, q=q))))
    t = _us(baro["t_s"])
    rho = baro["pressure_pa"].to_numpy() / (287.05 * (baro["temperature_c"].to_numpy() + 273.15))
    blocks.append((t, as_rows(_data(
        "vehicle_air_data", ids["vehicle_air_data"], len(t), timestamp=t, timestamp_sample=t,
        baro_device_id=6620172, baro_alt_meter=baro["alt_m"].to_numpy(),
        baro_temp_celcius=baro["temperature_c"].to_numpy(),
        baro_pressure_pa=baro["pressure_pa"].to_numpy(), rho=rho))))
    return blocks


def _gps_block(result, ids: dict):
    """vehicle_gps_position."""
    from .dataflash import BOOT_UNIX_S

    p = result.params
    ref = result.series.get("ref").data
    t = _us(ref["t_s"])
    vn, ve = ref["vn_mps"].to_numpy(), ref["ve_mps"].to_numpy()
    alt_mm = np.round(ref["alt_m"].to_numpy() * 1e3).astype(np.int64)
    return (t, as_rows(_data(
        "vehicle_gps_position", ids["vehicle_gps_position"], len(t), timestamp=t,
        time_utc_usec=np.round((BOOT_UNIX_S + ref["t_s"].to_numpy()) * 1e6).astype(np.uint64),
        lat=np.round(ref["lat_deg"].to_numpy() * 1e7), lon=np.round(ref["lon_deg"].to_numpy() * 1e7),
        alt=alt_mm, alt_ellipsoid=alt_mm, s_variance_m_s=0.3, c_variance_rad=0.1,
        eph=max(p.gps.noise_m * 0.7, 0.3), epv=max(p.gps.noise_m, 0.3), hdop=0.8, vdop=1.2,
        vel_m_s=np.hypot(vn, ve), vel_n_m_s=vn, vel_e_m_s=ve, vel_d_m_s=-ref["vz_mps"].to_numpy(),
        cog_rad=np.arctan2(ve, vn), heading=np.nan, fix_type=ref["fix"].to_numpy(),
        vel_ned_valid=1, satellites_used=ref["n_sats"].to_numpy())))


def _truth_block(result, ids: dict, t_start: int):
    """vehicle_local_position_groundtruth."""
    p = result.params
    tr = result.series.get("truth").data
    t = _us(tr["t_s"])
    return (t, as_rows(_data(
        "vehicle_local_position_groundtruth", ids["vehicle_local_position_groundtruth"], len(t),
        timestamp=t, timestamp_sample=t, xy_valid=1, z_valid=1, v_xy_valid=1, v_z_valid=1,
        x=tr["pn_m"].to_numpy(), y=tr["pe_m"].to_numpy(), z=tr["pd_m"].to_numpy(),
        vx=tr["vn_mps"].to_numpy(), vy=tr["ve_mps"].to_numpy(), vz=tr["vd_mps"].to_numpy(),
        ax=tr["an_mps2"].to_numpy(), ay=tr["ae_mps2"].to_numpy(), az=tr["ad_mps2"].to_numpy(),
        heading=tr["yaw_rad"].to_numpy(), xy_global=1, z_global=1, ref_timestamp=t_start,
        ref_lat=p.site.lat_deg, ref_lon=p.site.lon_deg, ref_alt=p.site.home_alt_m)))


def _camera_block(result, ids: dict, ev):
    """The camera triggers: PX4's camera_capture (result 1: captured)."""
    from .dataflash import BOOT_UNIX_S

    ref = result.series.get("ref").data
    te = ev["t_s"].to_numpy(dtype=float)
    tref = ref["t_s"].to_numpy(dtype=float)
    t = _us(te)
    return (t, as_rows(_data(
        "camera_capture", ids["camera_capture"], len(t), timestamp=t,
        timestamp_utc=np.round((BOOT_UNIX_S + te) * 1e6).astype(np.uint64),
        lat=np.interp(te, tref, ref["lat_deg"].to_numpy(dtype=float)),
        lon=np.interp(te, tref, ref["lon_deg"].to_numpy(dtype=float)),
        alt=np.interp(te, tref, ref["alt_m"].to_numpy(dtype=float)),
        q=np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1)),
        seq=ev["image"].to_numpy().astype(np.uint32), result=1)))


def _state_times(st, t_end_s: float):
    """The publication times of the state topics: every 1/STATE_PUBLISH_HZ from the first
    state sample and at every change, with the state in force then."""
    t_per = st.t_s[0] + np.arange(int((t_end_s - st.t_s[0]) * STATE_PUBLISH_HZ) + 1) \
        / STATE_PUBLISH_HZ
    t = np.union1d(np.round(t_per * 1e6) / 1e6, st.t_s)
    armed, landed = st.at(t)
    return t, armed, landed


def _physics_blocks(result, ids: dict) -> list:
    """vehicle_thrust_setpoint, airspeed_validated and wind at the control-log rate;
    vehicle_land_detected and actuator_armed at 1 Hz and at every change."""
    p, air, st = result.params, result.truth.air, result.truth.state
    t = _us(air.t_s)
    n = len(t)
    xyz = np.zeros((n, 3))
    if p.profile == "plane":
        xyz[:, 0] = air.thrust_norm                     # fixed-wing: throttle forward
    else:
        xyz[:, 2] = -air.thrust_norm                    # multirotor: collective, up
    tas = air.pitot_tas_mps
    eas = tas * air.eas_factor
    vg = air.vel_ned_mps - air.wind_ned_mps
    tgw = np.hypot(vg[:, 0], vg[:, 1])
    w = air.wind_ned_mps
    blocks = [
        (t, as_rows(_data("vehicle_thrust_setpoint", ids["vehicle_thrust_setpoint"], n,
                          timestamp=t, timestamp_sample=t, xyz=xyz))),
        (t, as_rows(_data("airspeed_validated", ids["airspeed_validated"], n, timestamp=t,
                          indicated_airspeed_m_s=eas, calibrated_airspeed_m_s=eas,
                          true_airspeed_m_s=tas,
                          calibrated_ground_minus_wind_m_s=tgw * air.eas_factor,
                          true_ground_minus_wind_m_s=tgw, airspeed_sensor_measurement_valid=1,
                          selected_airspeed_index=1, airspeed_derivative_filtered=0.0,
                          throttle_filtered=air.thrust_norm, pitch_filtered=0.0))),
        (t, as_rows(_data("wind", ids["wind"], n, timestamp=t, timestamp_sample=t,
                          windspeed_north=w[:, 0], windspeed_east=w[:, 1], variance_north=0.01,
                          variance_east=0.01))),
    ]
    ts, armed, landed = _state_times(st, float(air.t_s[-1]))
    tu = _us(ts)
    blocks.append((tu, as_rows(_data(
        "vehicle_land_detected", ids["vehicle_land_detected"], len(tu), timestamp=tu,
        alt_max=1e4, ground_contact=landed, maybe_landed=landed, landed=landed,
        has_low_throttle=landed, close_to_ground_or_skipped_check=landed, at_rest=landed))))
    blocks.append((tu, as_rows(_data("actuator_armed", ids["actuator_armed"], len(tu),
                                     timestamp=tu, armed=armed, prearmed=armed,
                                     ready_to_arm=1))))
    return blocks
