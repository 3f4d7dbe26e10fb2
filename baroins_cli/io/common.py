"""Helpers shared by the readers: read options, the ISA pressure altitude, file opening."""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

# ISA troposphere constants
ISA_T0_K = 288.15
ISA_LAPSE_K_PER_M = 0.0065
ISA_EXP = 0.190263  # R*L/(g*M)
ISA_P0_PA = 101325.0


@dataclass
class ReadOptions:
    """What the caller wants from a reader.

    ``kinds``: the stream kinds needed (None: all).  Readers may skip decoding messages that
    feed no wanted kind (the fast path).  ``sysid``/``compid`` select one MAVLink vehicle.
    ``csv_columns`` maps canonical CSV names to the file's names; ``csv_time_scale`` converts
    the time column to seconds.
    """

    kinds: tuple[str, ...] | None = None
    sysid: int | None = None
    compid: int | None = None
    csv_columns: dict = field(default_factory=dict)
    csv_time_scale: float = 1.0

    def wants(self, kind: str) -> bool:
        return self.kinds is None or kind in self.kinds

    @classmethod
    def from_config(cls, cfg: dict, **kw) -> "ReadOptions":
        """The reader options a full config asks for ([input] sysid/compid, [csv])."""
        inp, csvc = cfg.get("input", {}), cfg.get("csv", {})
        return cls(sysid=inp.get("sysid"), compid=inp.get("compid"),
                   csv_columns=dict(csvc.get("columns") or {}),
                   csv_time_scale=float(csvc.get("time_scale", 1.0)), **kw)


def pressure_to_alt_m(pressure_pa, ground_pressure_pa: float | None = None,
                      ground_temp_k: float | None = None) -> np.ndarray:
    """Height above the ground-pressure level in the ISA troposphere, metres up.

    h = T_g/L * (1 - (p/p_g)^(R L / g M)), with p_g the ground pressure and T_g the ISA
    temperature at that level, T_g = T0 (p_g/p0)^(R L / g M).  This is exactly the ISA
    height difference h_ISA(p) - h_ISA(p_g) = T0/L ((p_g/p0)^e - (p/p0)^e); taking T0 at the
    ground instead would make every height change (T0/T_g) too large (~1 % at 420 m AMSL).
    ``ground_pressure_pa`` None: the median of the first 10 plausible samples (finite,
    100 Pa .. 200 kPa; a log starts on the ground).  ``ground_temp_k`` overrides T_g (e.g. a measured ground temperature).
    """
    p = np.asarray(pressure_pa, dtype=float)
    if ground_pressure_pa is None:
        with np.errstate(invalid="ignore"):
            fin = p[np.isfinite(p) & (p > 100.0) & (p < 2.0e5)]
        if len(fin) == 0:
            return np.full_like(p, np.nan)
        ground_pressure_pa = float(np.median(fin[:10]))
    if ground_temp_k is None:
        ground_temp_k = ISA_T0_K * (ground_pressure_pa / ISA_P0_PA) ** ISA_EXP
    with np.errstate(invalid="ignore", divide="ignore"):
        return ground_temp_k / ISA_LAPSE_K_PER_M * (1.0 - (p / ground_pressure_pa) ** ISA_EXP)


def quat_to_euler(qw, qx, qy, qz):
    """ZYX Euler angles (roll, pitch, yaw) of body->NED quaternions (w, x, y, z), rad."""
    qw, qx, qy, qz = (np.asarray(q, dtype=np.float64) for q in (qw, qx, qy, qz))
    roll = np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    pitch = np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1.0, 1.0))
    yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return roll, pitch, yaw


def down_vector_body(att) -> np.ndarray:
    """(n, 3) unit vectors: NED down expressed in the body frame, from an attitude table
    (a DataFrame or a mapping of column name -> array).

    This is the third row of the body-to-NED rotation matrix, so that
    f_down = d . f_body.  With ZYX Euler angles: d = [-sin(pitch), sin(roll) cos(pitch),
    cos(roll) cos(pitch)]; yaw does not enter.  From a quaternion (q_w, q_x, q_y, q_z, body
    to NED): d = [2(xz - wy), 2(yz + wx), w^2 - x^2 - y^2 + z^2].
    """
    if all(c in att for c in ("q_w", "q_x", "q_y", "q_z")):
        w, x, y, z = (np.asarray(att[c], dtype=float) for c in ("q_w", "q_x", "q_y", "q_z"))
        n = np.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / n, x / n, y / n, z / n
        d = np.column_stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z])
        if np.isfinite(d).all() or "roll_rad" not in att:
            return d
    r = np.asarray(att["roll_rad"], dtype=float)
    p = np.asarray(att["pitch_rad"], dtype=float)
    return np.column_stack([-np.sin(p), np.sin(r) * np.cos(p), np.cos(r) * np.cos(p)])


def emit_stream(fs, kind: str, instance: int, origin: str, t_s, cols: dict, keep, notes: list,
                note_text: str, damage_text: str):
    """Add the kept samples of one source to fs as a Stream; count the dropped ones.

    ``keep`` marks the samples to keep; the others are counted in fs.damage.records_rejected
    and described by ``"{n} " + note_text`` in the stream's notes and ``"{origin}: {n} " +
    damage_text`` in the damage notes.  Returns the Stream, or None when nothing is kept.
    """
    from ..series import Stream

    nb = int((~keep).sum())
    if nb:
        fs.damage.records_rejected += nb
        notes.append(f"{nb} {note_text}")
        fs.damage.notes.append(f"{origin}: {nb} {damage_text}")
    if not keep.any():
        return None
    data = {"t_s": t_s[keep]}
    data.update({k: v[keep] for k, v in cols.items()})
    s = Stream(kind=kind, instance=instance, origin=origin, data=data, notes=notes)
    fs.add(s)
    return s


def event_stream(fs, instance: int, origin: str, t_s, prefix: str, numbers=None, keep=None):
    """A stream of kind ``event`` (camera triggers): ``label`` "PREFIX N" with the image or
    sequence number N of each trigger (its rank from 1 where the log has none), sorted by
    time; samples outside ``keep`` (implausible times) dropped and counted."""
    t = np.asarray(t_s, float)
    if len(t) == 0:
        return None
    num = np.arange(1, len(t) + 1) if numbers is None else np.asarray(numbers, float)
    label = np.array([f"{prefix} {int(v)}" if np.isfinite(v) else prefix for v in num], dtype=str)
    keep = np.isfinite(t) if keep is None else np.asarray(keep, bool) & np.isfinite(t)
    o = np.argsort(t, kind="stable")
    return emit_stream(fs, "event", instance, origin, t[o], {"label": label[o]}, keep[o], [],
                       "trigger(s) with an implausible time dropped",
                       "trigger(s) with an implausible time dropped")


def read_head(source, n: int = 65536) -> bytes:
    """First n bytes of a path or binary file object (the file position is restored)."""
    if isinstance(source, (str, os.PathLike)):
        try:
            with open(source, "rb") as f:
                return f.read(n)
        except FileNotFoundError:
            raise InputError(f"log file {source} does not exist; check the path") from None
        except IsADirectoryError:
            raise InputError(f"{source} is a folder, not a log file; give a file "
                             f"(batch takes folders)") from None
        except OSError as e:
            raise InputError(f"cannot read log file {source}: {e.strerror}") from None
    pos = source.tell()
    data = source.read(n)
    source.seek(pos)
    return data


#: a log that a reader holds whole in memory (tlog, ULog, CSV) is refused beyond this size,
#: before it is read (DataFlash is memory-mapped: no limit)
MAX_WHOLE_READ_BYTES = 2 << 30


def read_all_bytes(source) -> bytes:
    """Whole content of a path or binary file object (a path: at most MAX_WHOLE_READ_BYTES,
    InputError beyond)."""
    if isinstance(source, (str, os.PathLike)):
        read_head(source, 0)  # raises the InputError messages
        size = os.path.getsize(source)
        if size > MAX_WHOLE_READ_BYTES:
            from .names import display_path

            raise InputError(f"{display_path(source)} is {size / 2**30:.1f} GiB; this reader "
                             f"holds a log in memory and takes at most "
                             f"{MAX_WHOLE_READ_BYTES >> 30} GiB: cut the log into pieces "
                             f"(or convert it to a DataFlash .bin)")
        with open(source, "rb") as f:
            return f.read(MAX_WHOLE_READ_BYTES + 1)
    pos = source.tell()
    data = source.read()
    source.seek(pos)
    return data


def source_name(source) -> str:
    if isinstance(source, (str, os.PathLike)):
        return str(source)
    return getattr(source, "name", "<stream>")


#: stream origins (log message names) whose altitude is relative to home, the simulation
#: origin, not above sea level: they cannot place the baro above sea level.  Raw message
#: names stay in io/; align asks :func:`home_relative`.
HOME_RELATIVE_ORIGINS = ("SIM2",)


def home_relative(origin: str) -> bool:
    """True when a stream of this origin has altitudes relative to home (not AMSL)."""
    return any(o in origin for o in HOME_RELATIVE_ORIGINS)


#: mocap-kind stream origins that are motion capture (the others are external vision, which
#: may be motion capture sent as vision or a visual-inertial odometry): align asks
#: :func:`mocap_kind`
MOCAP_ORIGINS = ("vehicle_mocap_odometry", "ATT_POS_MOCAP", "ODOMETRY (mocap)", "CSV mocap")


def mocap_kind(origin: str) -> str:
    """``"mocap"`` for a motion-capture stream, ``"vision"`` for other external vision."""
    return "mocap" if any(o in origin for o in MOCAP_ORIGINS) else "vision"


#: the firmware parameters that declare a reference's latency: (parameter, to seconds, the
#: stream origins it applies to).  PX4's EKF2 takes a sample stamped t as measured at
#: t - EKF2_EV_DELAY (EKF2_GPS_DELAY); ArduPilot's VISO_DELAY_MS, GPS_DELAY_MS likewise
#: (GPS_DELAY_MS = 0: the driver's own default).
LATENCY_PARAMS = (
    ("EKF2_EV_DELAY", 1e-3, ("vehicle_visual_odometry", "vehicle_mocap_odometry",
                              "estimator_visual_odometry_aligned")),
    ("VISO_DELAY_MS", 1e-3, ("VISP", "VISO")),
    ("EKF2_GPS_DELAY", 1e-3, ("vehicle_gps_position", "sensor_gps")),
    ("GPS_DELAY_MS", 1e-3, ("GPS",)),
)


def declared_latency(origin: str, params: dict | None) -> tuple[float | None, str]:
    """(seconds, parameter name) the log's parameters declare as the latency of the stream
    named ``origin``, or (None, "") when they declare none."""
    for key, scale, origins in LATENCY_PARAMS:
        if any(origin.startswith(o) for o in origins):
            v = (params or {}).get(key)
            try:
                v = float(v)
            except (TypeError, ValueError):
                return None, ""
            if np.isfinite(v) and v > 0:
                return round(v * scale, 6), key
            return None, ""
    return None, ""
