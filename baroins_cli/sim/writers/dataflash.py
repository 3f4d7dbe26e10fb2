"""ArduPilot DataFlash ``.bin`` writer for simulated flights (vectorised).

Layout like a modern ArduPilot log: FMT (first the FMT of FMT itself), UNIT and MULT tables,
FMTU per message, PARM, MSG with the firmware string, then IMU, ATT, BARO, GPS, SIM, SIM2
interleaved by TimeUS.  Records are ``0xA3 0x95 <id>`` + packed little-endian payload.

Field conventions (ArduPilot's): IMU Acc* m/s^2 body FRD (about -9.8 on AccZ at rest),
Gyr* rad/s; ATT angles in centidegrees ('c'/'C' types, yaw 0..360); BARO.Alt metres above the
ground (home) level, BARO.AltAMSL the indicated AMSL altitude, Press Pa, Temp centidegrees C;
GPS.Alt centimetres AMSL ('e'), VZ m/s *down*; SIM.Alt true AMSL metres, SIM2.PD true NED down
(m, relative to home).
"""
from __future__ import annotations

import shlex

import numpy as np

from ._pack import as_rows, interleave
from ._tables import read_sections

HEAD = (0xA3, 0x95)

_NP = {"b": "i1", "B": "u1", "h": "<i2", "H": "<u2", "i": "<i4", "I": "<u4", "f": "<f4",
       "d": "<f8", "n": "S4", "N": "S16", "Z": "S64", "c": "<i2", "C": "<u2", "e": "<i4",
       "E": "<u4", "L": "<i4", "M": "u1", "q": "<i8", "Q": "<u8"}
_SCALE = {"c": 100.0, "C": 100.0, "e": 100.0, "E": 100.0, "L": 1e7}


def _message(row: list[str]) -> tuple:
    """``(id, format, columns, units, mults)`` of a row ``name id format columns [units mults]``
    (units and mults None where the row has none)."""
    name, mid, fmt, cols, *units_mults = row
    units, mults = units_mults or (None, None)
    if len(cols.split(",")) != len(fmt) or (
            units is not None and not len(units) == len(mults) == len(fmt)):
        raise ValueError(f"{name}: its format, columns, units and mults are of different lengths")
    return int(mid), fmt, cols, units, mults


def _tables(filename: str = "dataflash_messages.txt") -> dict:
    """The sections of the message table: ``{name: (id, format, columns, units, mults)}`` each,
    but [units] ``{id: label}`` and [mults] ``{id: multiplier}``."""
    tables = {}
    for section, lines in read_sections(filename).items():
        rows = [shlex.split(line) for line in lines]
        if section == "units":
            tables[section] = {uid: label for uid, label in rows}
        elif section == "mults":
            tables[section] = {mid: float(mult) for mid, mult in rows}
        else:
            tables[section] = {row[0]: _message(row) for row in rows}
    return tables


#: the message tables of dataflash_messages.txt (its comments tell their conventions):
#: MESSAGES every log's, name: (id, format, columns, units, mults); PHYSICS_MESSAGES what a
#: flight with the baro's physics also logs, with PLANE_CTUN for the plane and the QuadPlane;
#: CAMERA_MESSAGES written only when the flight has camera triggers; the UNIT and MULT tables
_TABLES = _tables()
MESSAGES, PHYSICS_MESSAGES = _TABLES["core"], _TABLES["physics"]
PLANE_CTUN, CAMERA_MESSAGES = _TABLES["plane"]["CTUN"], _TABLES["camera"]
UNITS, MULTS = _TABLES["units"], _TABLES["mults"]
#: ArduPilot's LogEvent ids (AP_Logger.h)
EV_ARMED, EV_DISARMED, EV_LAND_COMPLETE, EV_NOT_LANDED = 10, 11, 18, 28

# GPS time of the simulated boot: 2026-01-01T00:00:00Z (GPS = UTC + 18 s)
BOOT_UNIX_S = 1767225600.0
GPS_EPOCH_UNIX_S = 315964800.0
GPS_LEAP_S = 18.0


def _dtype(fmt: str, cols: str) -> np.dtype:
    names = cols.split(",")
    return np.dtype([("h1", "u1"), ("h2", "u1"), ("id", "u1")]
                    + [(n, _NP[c]) for n, c in zip(names, fmt)])


def record_length(name: str, messages: dict = MESSAGES) -> int:
    mid, fmt, cols, _, _ = messages[name]
    return _dtype(fmt, cols).itemsize


def pack(name: str, n: int, messages: dict = MESSAGES, **values) -> np.ndarray:
    """A structured array of n ``name`` records (of the table ``messages``); values are
    physical (scaled types are converted: centidegrees, centimetres, 1e-7 degrees); missing
    fields are zero."""
    mid, fmt, cols, _, _ = messages[name]
    dt = _dtype(fmt, cols)
    arr = np.zeros(n, dtype=dt)
    arr["h1"], arr["h2"], arr["id"] = HEAD[0], HEAD[1], mid
    for col, c in zip(cols.split(","), fmt):
        if col not in values:
            continue
        v = values[col]
        if c in _SCALE:
            v = np.round(np.asarray(v, dtype=float) * _SCALE[c])
        elif c in "bBhHiIqQM" and not isinstance(v, (bytes, str)):
            v = np.round(np.asarray(v, dtype=float)) if np.asarray(v).dtype.kind == "f" else v
        if isinstance(v, str):
            v = v.encode("ascii")
        arr[col] = v
    return arr


def _header_bytes(firmware: str, params: dict, messages: dict = MESSAGES) -> bytes:
    parts = []
    names = list(messages)
    # FMT of FMT first, then the others
    for name in names:
        mid, fmt, cols, _, _ = messages[name]
        parts.append(pack("FMT", 1, Type=mid, Length=record_length(name, messages), Name=name,
                          Format=fmt, Columns=cols).tobytes())
    for uid, label in UNITS.items():
        parts.append(pack("UNIT", 1, TimeUS=0, Id=ord(uid), Label=label).tobytes())
    for mid_, mult in MULTS.items():
        parts.append(pack("MULT", 1, TimeUS=0, Id=ord(mid_), Mult=mult).tobytes())
    for name in names:
        mid, fmt, cols, units, mults = messages[name]
        if units is None:
            continue
        parts.append(pack("FMTU", 1, TimeUS=0, FmtType=mid, UnitIds=units,
                          MultIds=mults).tobytes())
    parts.append(pack("MSG", 1, TimeUS=0, Message=firmware).tobytes())
    for k, v in params.items():
        parts.append(pack("PARM", 1, TimeUS=0, Name=k, Value=v, Default=v).tobytes())
    return b"".join(parts)


def _us(t_s) -> np.ndarray:
    return np.round(np.asarray(t_s, dtype=float) * 1e6).astype(np.int64)


def _climb_rate(t_s, alt_m, half: int = 3) -> np.ndarray:
    """Least-squares slope over 2*half+1 samples (like ArduPilot's DerivativeFilter)."""
    n = len(alt_m)
    if n < 2 * half + 1:
        return np.gradient(alt_m, t_s) if n > 1 else np.zeros(n)
    k = np.arange(-half, half + 1, dtype=float)
    dt = float(np.median(np.diff(t_s)))
    w = k / (np.sum(k * k) * dt)
    slope = np.convolve(alt_m, w[::-1], mode="same")
    slope[:half] = slope[half]
    slope[-half:] = slope[-half - 1]
    return slope


def dataflash_bytes(result) -> bytes:
    """The DataFlash log of a :class:`~baroins_cli.sim.simulator.SimResult` as bytes."""
    fs = result.series
    p = result.params
    home = p.site.home_alt_m
    blocks = []

    imu = fs.get("imu").data
    t = _us(imu["t_s"])
    blocks.append((t, as_rows(pack(
        "IMU", len(t), TimeUS=t, I=0,
        GyrX=imu["gyr_x_radps"].to_numpy(), GyrY=imu["gyr_y_radps"].to_numpy(),
        GyrZ=imu["gyr_z_radps"].to_numpy(), AccX=imu["acc_x_mps2"].to_numpy(),
        AccY=imu["acc_y_mps2"].to_numpy(), AccZ=imu["acc_z_mps2"].to_numpy(),
        EG=0, EA=0, T=35.0, GH=1, AH=1, GHz=round(p.log.imu_rate_hz),
        AHz=round(p.log.imu_rate_hz)))))

    att = fs.get("attitude").data
    t = _us(att["t_s"])
    r = np.degrees(att["roll_rad"].to_numpy())
    pt = np.degrees(att["pitch_rad"].to_numpy())
    y = np.degrees(att["yaw_rad"].to_numpy()) % 360.0
    y = np.where(np.round(y * 100) >= 36000, 0.0, y)
    blocks.append((t, as_rows(pack("ATT", len(t), TimeUS=t, DesRoll=r, Roll=r, DesPitch=pt,
                                   Pitch=pt, DesYaw=y, Yaw=y, ErrRP=0, ErrYaw=0, AEKF=3))))

    baro = fs.get("baro").data
    t = _us(baro["t_s"])
    ts = baro["t_s"].to_numpy()
    alt_rel = baro["alt_m"].to_numpy() - home
    blocks.append((t, as_rows(pack(
        "BARO", len(t), TimeUS=t, I=0, Alt=alt_rel, AltAMSL=baro["alt_m"].to_numpy(),
        Press=baro["pressure_pa"].to_numpy(), Temp=baro["temperature_c"].to_numpy(),
        CRt=_climb_rate(ts, alt_rel), SMS=np.round(ts * 1e3), Offset=0.0, GndTemp=15.0,
        Health=1))))

    ref = fs.get("ref").data
    t = _us(ref["t_s"])
    gps_s = BOOT_UNIX_S - GPS_EPOCH_UNIX_S + GPS_LEAP_S + ref["t_s"].to_numpy()
    week = np.floor(gps_s / 604800.0)
    gms = np.round((gps_s - week * 604800.0) * 1e3)
    vn, ve = ref["vn_mps"].to_numpy(), ref["ve_mps"].to_numpy()
    blocks.append((t, as_rows(pack(
        "GPS", len(t), TimeUS=t, I=0, Status=ref["fix"].to_numpy(), GMS=gms, GWk=week,
        NSats=ref["n_sats"].to_numpy(), HDop=0.8, Lat=ref["lat_deg"].to_numpy(),
        Lng=ref["lon_deg"].to_numpy(), Alt=ref["alt_m"].to_numpy(), Spd=np.hypot(vn, ve),
        GCrs=np.degrees(np.arctan2(ve, vn)) % 360.0, VZ=-ref["vz_mps"].to_numpy(), Yaw=0.0,
        U=1))))

    blocks += _truth_blocks(fs.get("truth").data)
    params = _sim_params(p)
    messages = MESSAGES
    if result.truth.air is not None:
        messages = _physics_messages(p)
        blocks += _physics_blocks(result, messages, baro, home)
    if [s for s in fs.all("event") if len(s)]:          # camera triggers (sim/camera.py)
        messages = {**messages, **CAMERA_MESSAGES}
        _camera_blocks(fs, blocks, messages)
    return _header_bytes(result.firmware, params, messages) + interleave(blocks)


def _truth_blocks(tr) -> list:
    """SIM (attitude, AMSL altitude, position) and SIM2 (NED position, velocity,
    acceleration): the truth."""
    from ..trajectory import euler_to_quat

    t = _us(tr["t_s"])
    q = euler_to_quat(tr["roll_rad"].to_numpy(), tr["pitch_rad"].to_numpy(),
                      tr["yaw_rad"].to_numpy())
    ty = np.degrees(tr["yaw_rad"].to_numpy()) % 360.0
    ty = np.where(np.round(ty * 100) >= 36000, 0.0, ty)
    return [(t, as_rows(pack(
        "SIM", len(t), TimeUS=t, Roll=np.degrees(tr["roll_rad"].to_numpy()),
        Pitch=np.degrees(tr["pitch_rad"].to_numpy()), Yaw=ty, Alt=tr["alt_m"].to_numpy(),
        Lat=tr["lat_deg"].to_numpy(), Lng=tr["lon_deg"].to_numpy(),
        Q1=q[:, 0], Q2=q[:, 1], Q3=q[:, 2], Q4=q[:, 3]))),
        (t, as_rows(pack(
            "SIM2", len(t), TimeUS=t, PN=tr["pn_m"].to_numpy(), PE=tr["pe_m"].to_numpy(),
            PD=tr["pd_m"].to_numpy(), VN=tr["vn_mps"].to_numpy(), VE=tr["ve_mps"].to_numpy(),
            VD=tr["vd_mps"].to_numpy(), AN=tr["an_mps2"].to_numpy(), AE=tr["ae_mps2"].to_numpy(),
            AD=tr["ad_mps2"].to_numpy())))]


def _sim_params(p) -> dict:
    """The SITL parameters of the simulated baro's white noise and accelerometer errors."""
    from ..imu import logged_white_std_mps2

    bias = p.imu.acc_bias_mps2
    return {"SIM_BARO_RND": p.baro.white_m, "SIM_ACC1_BIAS_X": bias[0],
            "SIM_ACC1_BIAS_Y": bias[1], "SIM_ACC1_BIAS_Z": bias[2],
            "SIM_ACC1_RND": logged_white_std_mps2(p)}


def _winged(p) -> bool:
    """The plane and the QuadPlane log ArduPlane's CTUN."""
    return p.profile in ("plane", "quadplane")


def _physics_messages(p) -> dict:
    """The message table of a flight with the baro's physics."""
    extra = dict(PHYSICS_MESSAGES)
    if _winged(p):
        extra["CTUN"] = PLANE_CTUN
    return {**MESSAGES, **extra}


def _physics_blocks(result, messages: dict, baro, home: float) -> list:
    """CTUN, ARSP, XKF2 at the control-log rate and EV at each change of the armed/landed
    state (the first one at the first sample: LAND_COMPLETE when on the ground, ARMED and
    NOT_LANDED for a flight that starts in the air)."""
    from ..physics import RHO0_KGPM3 as RHO0

    p, air, st = result.params, result.truth.air, result.truth.state
    t = _us(air.t_s)
    n = len(t)
    thr = air.thrust_norm
    eas = air.pitot_tas_mps * air.eas_factor
    blocks = []
    if _winged(p):
        att = result.series.get("attitude").data
        ta = att["t_s"].to_numpy()
        roll = np.degrees(np.interp(air.t_s, ta, att["roll_rad"].to_numpy()))
        pitch = np.degrees(np.interp(air.t_s, ta, att["pitch_rad"].to_numpy()))
        ctun = pack("CTUN", n, messages, TimeUS=t, NavRoll=roll, Roll=roll, NavPitch=pitch,
                    Pitch=pitch, ThO=100.0 * thr, RdO=0.0, ThD=100.0 * thr, As=eas, AsT=1,
                    SAs=eas, E2T=1.0 / air.eas_factor, GU=0)
    else:
        tb = baro["t_s"].to_numpy()
        balt = np.interp(air.t_s, tb, baro["alt_m"].to_numpy() - home)
        crt = np.interp(air.t_s, tb, _climb_rate(tb, baro["alt_m"].to_numpy() - home))
        ctun = pack("CTUN", n, messages, TimeUS=t, ThI=thr, ABst=0.0, ThO=thr,
                    ThH=p.air.thrust_hover, DAlt=balt, Alt=balt, BAlt=balt, DSAlt=0.0,
                    SAlt=0.0, TAlt=0.0, DCRt=np.round(crt * 100), CRt=np.round(crt * 100))
    blocks.append((t, as_rows(ctun)))
    blocks.append((t, as_rows(pack(
        "ARSP", n, messages, TimeUS=t, I=0, Airspeed=eas,
        DiffPress=0.5 * RHO0 * eas * eas, Temp=air.air_temp_c, RawPress=0.5 * RHO0 * eas * eas,
        Offset=0.0, U=1, H=1, Hp=1.0, TR=0.0, Pri=0))))
    w = air.wind_ned_mps
    blocks.append((t, as_rows(pack("XKF2", n, messages, TimeUS=t, C=0, VWN=w[:, 0],
                                   VWE=w[:, 1]))))
    te, ids = [], []
    for i, (ts, armed, landed) in enumerate(zip(st.t_s, st.armed, st.landed)):
        if i == 0:
            if armed:
                te.append(ts); ids.append(EV_ARMED)
            te.append(ts); ids.append(EV_LAND_COMPLETE if landed else EV_NOT_LANDED)
            continue
        if armed != st.armed[i - 1]:
            te.append(ts); ids.append(EV_ARMED if armed else EV_DISARMED)
        if landed != st.landed[i - 1]:
            te.append(ts); ids.append(EV_LAND_COMPLETE if landed else EV_NOT_LANDED)
    te = _us(te)
    blocks.append((te, as_rows(pack("EV", len(te), messages, TimeUS=te, Id=np.array(ids)))))
    return blocks


def _camera_blocks(fs, blocks, messages) -> None:
    """CAM records of the flight's camera triggers (sim/camera.py), at the GPS position and
    the truth altitude of each (``messages`` holds CAMERA_MESSAGES)."""
    e = [s for s in fs.all("event") if len(s)][0].data
    te = e["t_s"].to_numpy(dtype=float)
    ref, tr = fs.get("ref").data, fs.get("truth").data
    tref, ttr = ref["t_s"].to_numpy(dtype=float), tr["t_s"].to_numpy(dtype=float)
    gps_s = BOOT_UNIX_S - GPS_EPOCH_UNIX_S + GPS_LEAP_S + te
    week = np.floor(gps_s / 604800.0)
    alt = np.interp(te, ttr, tr["alt_m"].to_numpy(dtype=float))
    t = _us(te)
    blocks.append((t, as_rows(pack(
        "CAM", len(t), messages, TimeUS=t, I=0, Img=e["image"].to_numpy(),
        GPSTime=np.round((gps_s - week * 604800.0) * 1e3), GPSWeek=week,
        Lat=np.interp(te, tref, ref["lat_deg"].to_numpy(dtype=float)),
        Lng=np.interp(te, tref, ref["lon_deg"].to_numpy(dtype=float)),
        Alt=alt, RelAlt=alt - float(alt.min(initial=0.0)), GPSAlt=np.interp(te, tref, ref["alt_m"].to_numpy(dtype=float)),
        Roll=0.0, Pitch=0.0, Yaw=0.0))))
