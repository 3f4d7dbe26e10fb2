"""PX4 ULog (``.ulg``) reader, on pyulog with a topic filter (only the topics below are parsed).

Topics -> streams (``timestamp`` us since boot -> ``t_s``; multi-instance topics give one
stream per ``multi_id``):

==================================== ======== ===============================================
topic                                kind     conversion
==================================== ======== ===============================================
sensor_combined                      imu      accelerometer_m_s2[0..2] (FRD specific force),
                                              gyro_rad[0..2]; time = timestamp +
                                              accelerometer_timestamp_relative
vehicle_attitude                     attitude q[0..3] (body->NED w,x,y,z) -> ZYX Euler + q
vehicle_air_data[i]                  baro i   baro_alt_meter (AMSL, PX4's own conversion),
                                              baro_pressure_pa, baro_temp_celcius
sensor_baro[j]                       baro n+j pressure: Pa in current PX4, mbar in older logs
                                              (median below 2000 -> x100); ISA altitude
vehicle_gps_position[i] / sensor_gps ref      alt int32 mm (older) or altitude_msl_m;
                                              fix_type >= 3 only; vz = -vel_d_m_s
vehicle_local_position               onboard  alt = ref_alt - z when the reference altitude
                                              is valid for the whole log, else -z; vz = -vz
vehicle_local_position_groundtruth   truth 0  as vehicle_local_position
vehicle_global_position_groundtruth  truth 1  alt (AMSL)
==================================== ======== ===============================================

The references, the inputs of the baro's physics terms and the vehicle's state (motion
capture, rangefinder, thrust, airspeed, velocities, wind, armed/landed) are read by
:mod:`.ulog_extra`; ``meta["params"]`` holds the log's initial parameters.

``meta`` carries ``header_duration_s`` (the ULog header's span: first to last timestamp of the
file) beside ``data_start_s``/``data_end_s``/``data_span_s`` (the span of the streams read),
which can be far shorter (logging profiles that record only a short window).
pyulog's dropouts and file-corruption flag become ``Damage`` notes; a file pyulog cannot parse
at all is an ``InputError``.
"""
from __future__ import annotations

import contextlib
import io

import numpy as np

from ..errors import InputError
from ..series import Damage, FlightSeries
from .clock import time_ok
from .common import ReadOptions, emit_stream, pressure_to_alt_m, source_name
from .common import quat_to_euler as _quat_to_euler
from .ulog_extra import EXTRA_TOPICS, read_extra

TOPICS = ("sensor_combined", "vehicle_attitude", "vehicle_air_data", "sensor_baro",
          "vehicle_gps_position", "sensor_gps", "vehicle_local_position",
          "vehicle_local_position_groundtruth", "vehicle_global_position_groundtruth",
          "vehicle_global_position", "camera_capture", "camera_trigger") + EXTRA_TOPICS
RELATIVE_TIMESTAMP_INVALID = 0x7FFFFFFF
_RELEASE_TYPE = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: ""}


_MSG_TYPES = frozenset(b"BFIMPQARDLCSO")
_SYNC_MAGIC = b"\x2F\x73\x13\x20\x25\x0C\xBB\x12"
#: a resynchronisation point is a message followed by this many more that look right
_RESYNC_CHAIN = 3


class _Walk:
    """One pass over the message headers of a ULog, resynchronising after junk as the
    DataFlash reader does (io/dfscan.py): a message is accepted when its header is
    plausible and the next header is too (or the file ends).  Anything else is junk,
    skipped up to the next point where ``_RESYNC_CHAIN`` plausible messages follow each
    other.  pyulog then parses the bytes with the junk cut out (pyulog itself can only
    resynchronise on the sync messages that few logs carry, and otherwise walks junk as
    messages of random sizes: 100 junk bytes cost the rest of the log).

    Plausible: a known message type and a size that fits; a data message ('D') of a
    subscribed id, as long as the first of that id ('A' messages subscribe, the first data
    message of an id fixes its size); sizes and contents checked for the fixed-size types.
    """

    def __init__(self, buf: bytes):
        self.buf = buf
        self.n = len(buf)
        self.subscribed: set[int] = set()
        self.size_of: dict[int, int] = {}
        self.last_ts: int | None = None
        self.junk: list[tuple[int, int]] = []      # [start, end) byte ranges cut
        self.tail = 0
        self.flag_bits_at: int | None = None
        self.walk()

    def _ok(self, i: int) -> int:
        """Size of the plausible message at i (its header included), 0 if not plausible,
        -1 for a message cut by the end of the file."""
        buf, n = self.buf, self.n
        if i + 3 > n:
            return -1 if i < n else 0
        size = buf[i] | (buf[i + 1] << 8)
        typ = buf[i + 2]
        if typ not in _MSG_TYPES or size == 0:
            return 0
        if i + 3 + size > n:
            return -1
        p = i + 3
        if typ == 68:                                        # 'D'
            if size < 10:
                return 0
            mid = buf[p] | (buf[p + 1] << 8)
            if mid not in self.subscribed:
                return 0
            known = self.size_of.get(mid)
            if known is not None and known != size:
                return 0
        elif typ == 65:                                      # 'A'
            name = buf[p + 3:p + size]
            if size < 4 or not name or not all(32 < c < 127 for c in name):
                return 0
        elif typ in (82, 79):                                # 'R', 'O'
            if size != (3 if typ == 82 else 2):
                return 0
        elif typ == 83:                                      # 'S'
            if buf[p:p + size] != _SYNC_MAGIC:
                return 0
        elif typ == 76:                                      # 'L': level '0'..'7', ts
            if size < 9 or not 48 <= buf[p] <= 55:
                return 0
        elif typ == 66:                                      # 'B': the first message only
            if i != 16 or size < 40:
                return 0
        elif typ in (73, 77, 80, 81):                        # 'I', 'M', 'P', 'Q': key length
            klen = buf[p + (1 if typ in (77, 81) else 0)]
            if klen == 0 or klen > size:
                return 0
        elif typ == 70:                                      # 'F': "name:type field;..."
            if b":" not in buf[p:p + min(size, 200)]:
                return 0
        return 3 + size

    def _accept(self, i: int) -> None:
        buf = self.buf
        typ = buf[i + 2]
        p = i + 3
        if typ == 68:
            mid = buf[p] | (buf[p + 1] << 8)
            size = buf[i] | (buf[i + 1] << 8)
            self.size_of.setdefault(mid, size)
            ts = int.from_bytes(buf[p + 2:p + 10], "little")
            if self.last_ts is None or ts > self.last_ts:
                self.last_ts = ts
        elif typ == 65:
            self.subscribed.add(buf[p + 1] | (buf[p + 2] << 8))
        elif typ == 66:
            self.flag_bits_at = i

    def _chain(self, i: int) -> bool:
        """A message at i followed by _RESYNC_CHAIN - 1 more plausible ones (or the end)."""
        for _ in range(_RESYNC_CHAIN):
            if i == self.n:
                return True
            k = self._ok(i)
            if k == 0:
                return False
            if k < 0:
                return True
            i += k
        return True

    def _resync(self, i: int) -> int:
        """The first offset after i where a chain of plausible messages starts (n: none)."""
        a = np.frombuffer(self.buf, dtype=np.uint8)
        types = np.frombuffer(bytes(sorted(_MSG_TYPES)), dtype=np.uint8)
        lo = i + 1
        while lo < self.n:
            hi = min(self.n, lo + (1 << 16))
            cand = lo + np.flatnonzero(np.isin(a[lo + 2:hi + 2], types))
            for k in cand.tolist():
                if self._chain(k):
                    return k
            lo = hi
        return self.n

    def walk(self) -> None:
        i, n = 16, self.n
        if n < 16:
            return
        buf, subscribed, size_of = self.buf, self.subscribed, self.size_of
        last = -1 if self.last_ts is None else self.last_ts
        frm = int.from_bytes
        while i < n:
            # the fast path: a data message of a known size followed by a whole header
            if i + 13 <= n and buf[i + 2] == 68:
                size = buf[i] | (buf[i + 1] << 8)
                j = i + 3 + size
                if size_of.get(buf[i + 3] | (buf[i + 4] << 8)) == size and j + 3 <= n \
                        and buf[j + 2] in _MSG_TYPES:
                    ts = frm(buf[i + 5:i + 13], "little")
                    if ts > last:
                        last = ts
                    nxt = buf[j + 2]
                    if nxt != 68 or size_of.get(buf[j + 3] | (buf[j + 4] << 8)) == \
                            (buf[j] | (buf[j + 1] << 8)):
                        i = j
                        continue
            if last >= 0:
                self.last_ts = last
            k = self._ok(i)
            if k < 0:
                self.tail = n - i
                return
            if k > 0:
                j = i + k
                added = None
                if buf[i + 2] == 65:               # 'A': its id may be the next message's
                    added = buf[i + 4] | (buf[i + 5] << 8)
                    if added in subscribed:
                        added = None
                    else:
                        subscribed.add(added)
                nk = self._ok(j) if j < n else 1
                if added is not None:
                    subscribed.discard(added)
                if nk != 0:
                    self._accept(i)
                    last = -1 if self.last_ts is None else self.last_ts
                    i = j
                    continue
                # the next header is junk: this message may be cut by it too
            j = self._resync(i)
            self.junk.append((i, j))
            i = j
        if last >= 0:
            self.last_ts = last

    @property
    def bytes_skipped(self) -> int:
        return sum(b - a for a, b in self.junk)

    def repaired(self) -> bytes:
        """The bytes with the junk cut out (the flag bits' appended-data offsets moved)."""
        if not self.junk:
            return self.buf
        parts, pos = [], 0
        for a, b in self.junk:
            parts.append(self.buf[pos:a])
            pos = b
        parts.append(self.buf[pos:])
        out = bytearray(b"".join(parts))
        fb = self.flag_bits_at
        if fb is not None:
            for k in range(3):
                o = fb + 3 + 16 + 8 * k
                off = int.from_bytes(out[o:o + 8], "little")
                if off:
                    cut = sum(b - a for a, b in self.junk if b <= off)
                    out[o:o + 8] = (off - cut).to_bytes(8, "little")
        return bytes(out)


def _walk_messages(buf: bytes) -> tuple[int | None, int]:
    """(largest timestamp of any data message 'D', all topics; bytes of a message cut short
    at the end of the file) by walking the message headers (:class:`_Walk`).  pyulog skips
    filtered topics without looking at their timestamps and stops silently at a cut
    message."""
    w = _Walk(buf)
    return w.last_ts, w.tail


class _NoProgress(RuntimeError):
    """pyulog kept re-reading the same bytes (it can loop forever on some corrupt files)."""


class _BudgetFile(io.BytesIO):
    """In-memory file that stops a parser which reads far more than the file holds.

    pyulog's definitions parser seeks back after a corrupt header and, on some damaged files,
    never reaches the end.  A complete parse reads each byte about once (sync searches a bit
    more), so more than 10x the file size or 4 read calls per byte means it is not progressing.
    """

    def __init__(self, data: bytes):
        super().__init__(data)
        self._bytes_left = 10 * len(data) + (1 << 20)
        self._calls_left = 4 * len(data) + 10000

    def read(self, n=-1):
        out = super().read(n)
        self._bytes_left -= len(out)
        self._calls_left -= 1
        if self._bytes_left < 0 or self._calls_left < 0:
            raise _NoProgress("the parser made no progress through the file")
        return out


def _open(buf: bytes, name):
    """pyulog.ULog of the needed topics; InputError when pyulog cannot parse the file."""
    import pyulog
    handle = _BudgetFile(buf)
    sink = io.StringIO()
    try:
        with contextlib.redirect_stdout(sink):
            return pyulog.ULog(handle, message_name_filter_list=list(TOPICS)), sink.getvalue()
    except Exception as e:   # pyulog raises ULogException, TypeError, struct.error, ValueError...
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"{name} is not a readable ULog ({msg}); the file is damaged or not a "
                         f"PX4 log") from None


def read_ulog(source, options: ReadOptions | None = None) -> FlightSeries:
    """Read a PX4 ULog into a FlightSeries (see the module docstring).

    Parameters
    ----------
    source : str, os.PathLike or binary file object
    options : ReadOptions, optional
        ``kinds`` limits the streams built.

    Raises
    ------
    InputError
        pyulog cannot parse the file at all.
    """
    options = options or ReadOptions()
    name = source_name(source)
    from .common import read_all_bytes
    buf = read_all_bytes(source)           # raises InputError for a missing file
    if not buf:
        raise InputError(f"{name} is empty (0 bytes); give a PX4 .ulg log")
    walk = _Walk(buf)
    damage = Damage()
    if walk.junk:
        # pyulog parses the bytes with the junk cut out (see _Walk)
        damage.bytes_skipped += walk.bytes_skipped
        damage.notes.append(f"resynchronised after junk in {len(walk.junk)} place(s), the "
                            f"first at byte {walk.junk[0][0]}")
        buf = walk.repaired()
    # pyulog closes the handle it is given: it gets an in-memory copy, never the caller's
    ulog, printed = _open(buf, name)
    meta: dict = {}
    fs = FlightSeries(format="ulog", meta=meta, damage=damage)
    _header(ulog, walk, meta, damage)
    topics = _topics(ulog, damage)
    # each kind's reader, in this order; the GPS's always runs (it asks options itself)
    for kind, read in (("imu", _imu), ("attitude", _attitude), ("baro", _baro),
                       (None, lambda fs_, t: _gps(fs_, t, options)), ("onboard", _onboard),
                       ("truth", _truth), ("event", _events)):
        if kind is None or options.wants(kind):
            read(fs, topics)
    read_extra(fs, topics, ulog, options, _add, _field)
    if "lat_deg" not in meta:
        for d in topics.get("vehicle_local_position", []):
            lat = _field(d, "ref_lat")
            if lat is not None:
                lv = lat[np.isfinite(lat) & (lat != 0) & (np.abs(lat) <= 90)]
                if len(lv):
                    meta["lat_deg"] = float(np.median(lv))
                    break
    _data_span(fs)
    if printed.strip() and not ulog.file_corruption:
        lines = [ln for ln in printed.splitlines() if ln.strip()]
        meta.setdefault("notes", []).append(f"pyulog: {lines[0][:200]}")
    return fs


def _header(ulog, walk: _Walk, meta: dict, damage: Damage) -> None:
    """The header's span (extended to the last message when the file is cut short),
    firmware, hardware and vehicle, and what pyulog found damaged (dropouts, corruption)."""
    t0, t1 = ulog.start_timestamp, ulog.last_timestamp
    t_last, tail = walk.last_ts, walk.tail
    if tail and not ulog.file_corruption:
        damage.tail_bytes = tail          # (Damage.summary says where the data stop)
    if t_last is not None and t_last > t1 and not ulog.file_corruption:
        t1 = t_last
    meta["header_start_s"] = float(t0) * 1e-6
    meta["header_end_s"] = float(t1) * 1e-6
    meta["header_duration_s"] = float(t1 - t0) * 1e-6
    info = ulog.msg_info_dict
    rel = info.get("ver_sw_release")
    fw = info.get("sys_name", "PX4")
    fw = fw if isinstance(fw, str) else "PX4"         # a damaged info message: another type
    if isinstance(rel, (int, np.integer)) and rel:
        rel = int(rel)
        fw += (f" v{(rel >> 24) & 0xFF}.{(rel >> 16) & 0xFF}.{(rel >> 8) & 0xFF}"
               + (f"-{_RELEASE_TYPE.get(rel & 0xFF, '')}" if _RELEASE_TYPE.get(rel & 0xFF) else ""))
    if info.get("ver_sw"):
        fw += f" ({str(info['ver_sw'])[:8]})"
    meta["firmware"] = fw
    if info.get("ver_hw"):
        meta["hardware"] = str(info["ver_hw"])
    meta["params"] = dict(ulog.initial_parameters)
    mav_type = ulog.initial_parameters.get("MAV_TYPE")
    if mav_type is not None:
        try:
            from pymavlink.dialects.v20 import ardupilotmega as mav
            nm = mav.enums["MAV_TYPE"][int(mav_type)].name
            meta["vehicle"] = nm[len("MAV_TYPE_"):].lower()
        except (KeyError, ImportError, ValueError):
            meta["vehicle"] = f"MAV_TYPE {mav_type}"
    if ulog.dropouts:
        total_ms = sum(int(d.duration) for d in ulog.dropouts)
        damage.notes.append(f"{len(ulog.dropouts)} logging dropout(s), {total_ms} ms in total")
        # (pyulog stamps a dropout with the last timestamp of the topics it parsed, which
        # with a topic filter is not the true time: only the durations are kept)
        meta["dropout_durations_s"] = [int(d.duration) * 1e-3 for d in ulog.dropouts]
    if ulog.file_corruption:
        damage.notes.append("file corruption detected by pyulog: read up to the damage / "
                            "resynchronised after it")
        damage.records_bad += 1


def _topics(ulog, damage: Damage) -> dict[str, list]:
    """topic name -> its instances (by multi_id) that have a numeric timestamp."""
    topics: dict[str, list] = {}
    for d in ulog.data_list:
        ts = d.data.get("timestamp") if isinstance(d.data, dict) else None
        if ts is None or np.asarray(ts).dtype.kind not in "iuf":
            # a damaged definition (the field renamed or retyped): the topic has no clock
            damage.notes.append(f"{d.name}[{d.multi_id}] has no numeric timestamp field "
                                f"(damaged definition): ignored")
            continue
        topics.setdefault(d.name, []).append(d)
    for v in topics.values():
        v.sort(key=lambda d: d.multi_id)
    return topics


def _add(fs: FlightSeries, kind, instance, origin, t_us, cols: dict, notes=None):
    """One stream from a topic's columns (times in us); zero or backward times dropped."""
    notes = list(notes or [])
    t = np.asarray(t_us, dtype=np.float64) * 1e-6
    cols = {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}
    keep = np.isfinite(t) & (t > 0)
    if keep.any():
        keep[keep] = time_ok(t[keep])      # one bad stamp costs one sample (io/clock.py)
    return emit_stream(fs, kind, instance, origin, t, cols, keep, notes,
                       "sample(s) with a zero, bad or backward timestamp dropped",
                       "sample(s) with a zero, bad or backward timestamp dropped")


def _events(fs: FlightSeries, topics: dict) -> None:
    """Camera triggers -> kind ``event``: camera_capture (instance 0: the captures the camera
    confirmed, ``seq``; label "CAM N") and camera_trigger (instance 1: the trigger commands;
    "TRIG N")."""
    from .common import event_stream

    for inst, topic in enumerate(("camera_capture", "camera_trigger")):
        for d in topics.get(topic, []):
            t = np.asarray(d.data["timestamp"], np.float64) * 1e-6
            seq = _field(d, "seq")
            ok = np.isfinite(t) & (t > 0)
            if topic == "camera_capture" and _field(d, "result") is not None:
                ok &= d.data["result"] != 0        # result 0: the capture failed
            event_stream(fs, inst, f"{topic}[{d.multi_id}]", t, ("CAM", "TRIG")[inst], seq, ok)
            break


def _field(d, nm):
    """A topic's numeric field, or None (absent, or a damaged definition gave it another type)."""
    v = d.data.get(nm)
    if v is None or np.asarray(v).dtype.kind not in "iufb":
        return None
    return v


def _imu(fs: FlightSeries, topics: dict) -> None:
    for d in topics.get("sensor_combined", []):
        acc = [_field(d, f"accelerometer_m_s2[{i}]") for i in range(3)]
        if any(a is None for a in acc):
            continue
        t = d.data["timestamp"].astype(np.float64)
        rel_t = _field(d, "accelerometer_timestamp_relative")
        notes = []
        if rel_t is not None:
            rel_t = rel_t.astype(np.int64)
            bad = rel_t == RELATIVE_TIMESTAMP_INVALID
            t = np.where(bad, np.nan, t + rel_t)
            if bad.any():
                notes.append(f"{int(bad.sum())} sample(s) without an accelerometer time")
        cols = {"acc_x_mps2": acc[0], "acc_y_mps2": acc[1], "acc_z_mps2": acc[2]}
        for i, ax in enumerate("xyz"):
            g = _field(d, f"gyro_rad[{i}]")
            if g is not None:
                cols[f"gyr_{ax}_radps"] = g
        _add(fs, "imu", d.multi_id, f"sensor_combined[{d.multi_id}]", t, cols, notes)


def _attitude(fs: FlightSeries, topics: dict) -> None:
    for d in topics.get("vehicle_attitude", []):
        q = [_field(d, f"q[{i}]") for i in range(4)]
        if any(x is None for x in q):
            continue
        qw, qx, qy, qz = (x.astype(np.float64) for x in q)
        r, p, y = _quat_to_euler(qw, qx, qy, qz)
        _add(fs, "attitude", d.multi_id, f"vehicle_attitude[{d.multi_id}]", d.data["timestamp"],
             {"roll_rad": r, "pitch_rad": p, "yaw_rad": y, "q_w": qw, "q_x": qx,
              "q_y": qy, "q_z": qz})


def _baro(fs: FlightSeries, topics: dict) -> None:
    """vehicle_air_data (PX4's altitude) first, then sensor_baro (ISA altitude of the
    pressure); the primary is the first air-data instance."""
    vad = topics.get("vehicle_air_data", [])
    for d in vad:
        alt = _field(d, "baro_alt_meter")
        if alt is None:
            continue
        cols = {"alt_m": alt}
        if _field(d, "baro_pressure_pa") is not None:
            cols["pressure_pa"] = d.data["baro_pressure_pa"]
        if _field(d, "baro_temp_celcius") is not None:
            cols["temperature_c"] = d.data["baro_temp_celcius"]
        _add(fs, "baro", d.multi_id, f"vehicle_air_data[{d.multi_id}]", d.data["timestamp"], cols,
             ["alt_m: PX4's baro_alt_meter (AMSL with its QNH)"])
    base = 1 + max([d.multi_id for d in vad], default=-1)
    for d in topics.get("sensor_baro", []):
        p = _field(d, "pressure")
        if p is None:
            continue
        p = p.astype(np.float64)
        notes = []
        fin = p[np.isfinite(p) & (p > 0)]
        if len(fin) and np.median(fin) < 2000.0:
            p = p * 100.0
            notes.append("pressure in mbar (older PX4) converted to Pa")
        notes.append("alt_m: ISA altitude above the first samples' pressure")
        cols = {"alt_m": pressure_to_alt_m(p), "pressure_pa": p}
        if _field(d, "temperature") is not None:
            cols["temperature_c"] = d.data["temperature"]
        _add(fs, "baro", base + d.multi_id, f"sensor_baro[{d.multi_id}]", d.data["timestamp"],
             cols, notes)
    if vad and fs.all("baro"):
        air = [s.instance for s in fs.all("baro") if s.origin.startswith("vehicle_air_data")]
        if air:
            fs.primary["baro"] = min(air)


def _gps(fs: FlightSeries, topics: dict, options: ReadOptions) -> None:
    """The reference (GPS, 3D fixes) when asked, and always the latitude and the log
    clock's UTC offset."""
    meta = fs.meta
    gps_inst = 0
    lat_vals = []
    for topic in ("vehicle_gps_position", "sensor_gps"):
        for d in topics.get(topic, []):
            if _field(d, "altitude_msl_m") is not None:
                alt_m = d.data["altitude_msl_m"].astype(np.float64)
                unit = "altitude_msl_m"
            elif _field(d, "alt") is not None:
                alt_m = d.data["alt"].astype(np.float64) * 1e-3
                unit = "alt (int32 mm)"
            else:
                continue
            fix = _field(d, "fix_type")
            m = (fix >= 3) if fix is not None else np.ones(len(alt_m), dtype=bool)
            notes = [f"alt_m from {unit}"]
            if (~m).any():
                notes.append(f"{int((~m).sum())} sample(s) without a 3D fix dropped")
            if _field(d, "latitude_deg") is not None:
                lat = d.data["latitude_deg"].astype(np.float64)
            elif _field(d, "lat") is not None:
                lat = d.data["lat"].astype(np.float64) * 1e-7
            else:
                lat = None
            if lat is not None and m.any():
                lv = lat[m]
                lat_vals.extend(lv[(lv != 0) & (np.abs(lv) <= 90)].tolist()[:1000])
            if not m.any() or not options.wants("ref"):
                gps_inst += 1
                continue
            cols = {"alt_m": alt_m[m], "fix": fix[m] if fix is not None else np.full(m.sum(), 3)}
            vd = _field(d, "vel_d_m_s")
            if vd is not None:
                cols["vz_mps"] = -vd[m].astype(np.float64)
            ns = _field(d, "satellites_used")
            if ns is not None:
                cols["n_sats"] = ns[m]
            epv = _field(d, "epv")          # vertical position accuracy, m (0: not reported)
            if epv is not None:
                ev = epv[m].astype(np.float64)
                ev[~(ev > 0)] = np.nan
                if np.isfinite(ev).any():
                    cols["alt_std_m"] = ev
                    notes.append("alt_std_m from epv (reported vertical accuracy, m)")
            if lat is not None:                 # the horizontal track (fuse --track)
                lon = (d.data["longitude_deg"].astype(np.float64) if _field(d, "longitude_deg")
                       is not None else d.data["lon"].astype(np.float64) * 1e-7
                       if _field(d, "lon") is not None else None)
                if lon is not None:
                    cols["lat_deg"], cols["lon_deg"] = lat[m], lon[m]
                    if "lon_deg" not in meta and len(lat[m]):
                        meta["lon_deg"] = float(lon[m][0])
                        meta.setdefault("latlon_source", "GPS")
            _add(fs, "ref", gps_inst, f"{topic}[{d.multi_id}]", d.data["timestamp"][m], cols, notes)
            if _field(d, "time_utc_usec") is not None and "utc_offset_s" not in meta:
                from .gpstime import clock_offset_s    # log clock -> UTC (io/gpstime.py)
                off = clock_offset_s(d.data["timestamp"][m] * 1e-6,
                                     d.data["time_utc_usec"][m].astype(np.float64) * 1e-6)
                if off is not None:
                    meta["utc_offset_s"] = off
            gps_inst += 1
    if lat_vals:
        meta["lat_deg"] = float(np.median(lat_vals))


def _local_alt(d, label):
    z = d.data["z"].astype(np.float64)
    ref_alt = _field(d, "ref_alt")
    zg = _field(d, "z_global")
    if ref_alt is not None:
        ra = ref_alt.astype(np.float64)
        valid = np.isfinite(ra) & ((zg.astype(bool)) if zg is not None else (ra != 0))
        if len(valid) and valid.all():
            return ra - z, f"alt_m = ref_alt - z ({label})"
    return -z, f"alt_m = -z ({label}: no valid reference altitude for the whole log)"


def _local_cols(d, label):
    """(alt_m[, vz_mps] up, note) of a local-position topic; None without z."""
    if _field(d, "z") is None:
        return None
    alt, note = _local_alt(d, label)
    cols = {"alt_m": alt}
    if _field(d, "vz") is not None:
        cols["vz_mps"] = -d.data["vz"].astype(np.float64)
    return cols, note


def _onboard(fs: FlightSeries, topics: dict) -> None:
    """The vehicle's own estimate (vehicle_local_position), and the latitude from its global
    position when the GPS gave none."""
    for d in topics.get("vehicle_local_position", []):
        got = _local_cols(d, "vehicle_local_position")
        if got is None:
            continue
        _add(fs, "onboard", d.multi_id, f"vehicle_local_position[{d.multi_id}]",
             d.data["timestamp"], got[0], [got[1]])
    if "lat_deg" not in fs.meta:
        for d in topics.get("vehicle_global_position", []):
            lat = _field(d, "lat")
            if lat is not None:
                lv = lat[(lat != 0) & (np.abs(lat) <= 90)]
                if len(lv):
                    fs.meta["lat_deg"] = float(np.median(lv))
                    break


def _truth(fs: FlightSeries, topics: dict) -> None:
    """The simulator's ground truth (local, then global position)."""
    for d in topics.get("vehicle_local_position_groundtruth", []):
        got = _local_cols(d, "vehicle_local_position_groundtruth")
        if got is None:
            continue
        _add(fs, "truth", 0, "vehicle_local_position_groundtruth", d.data["timestamp"], got[0],
             [got[1]])
    for d in topics.get("vehicle_global_position_groundtruth", []):
        if _field(d, "alt") is None:
            continue
        _add(fs, "truth", 1, "vehicle_global_position_groundtruth", d.data["timestamp"],
             {"alt_m": d.data["alt"]})
    if fs.all("truth"):
        fs.primary["truth"] = min(s.instance for s in fs.all("truth"))


def _data_span(fs: FlightSeries) -> None:
    """The span the streams cover, noted when it is much shorter than the header's."""
    meta = fs.meta
    if not fs.streams:
        return
    data = [s for s in fs.streams if s.kind != "state"] or fs.streams   # (a state: no data)
    starts = [s.t_s[0] for s in data]
    ends = [s.t_s[-1] for s in data]
    meta["data_start_s"] = float(min(starts))
    meta["data_end_s"] = float(max(ends))
    meta["data_span_s"] = meta["data_end_s"] - meta["data_start_s"]
    if meta["header_duration_s"] > 2 * meta["data_span_s"] + 10:
        meta.setdefault("notes", []).append(
            f"the data covers {meta['data_span_s']:.1f} s "
            f"({meta['data_start_s']:.1f}-{meta['data_end_s']:.1f} s) of a header span of "
            f"{meta['header_duration_s']:.1f} s")
