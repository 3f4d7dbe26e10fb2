"""MAVLink telemetry log (``.tlog``) reader.

A tlog is a sequence of records: an 8-byte big-endian receive timestamp (microseconds, UNIX
time, the ground station's clock) followed by one MAVLink v1 or v2 packet.  This reader

1. frames the records in one pass (a tight loop that only reads the marker and length bytes,
   resynchronising byte by byte over junk, like pymavlink's ``mavmmaplog`` indexer);
2. checks every packet's CRC (X.25 with the message's CRC_EXTRA, vectorised with numpy over
   all packets of the same length) -- failures are pymavlink's ``BAD_DATA`` and are counted
   in ``Damage.records_bad``;
3. decodes only the message ids it needs, all packets of one id at once, as a numpy
   structured array built from pymavlink's wire format (zero-padding MAVLink 2's truncated
   payloads as pymavlink does);
4. selects one vehicle (the system/component whose HEARTBEAT is an autopilot, or
   ``options.sysid``/``compid``) and puts everything on the vehicle's clock
   (``time_boot_ms / 1e3``, ``time_usec / 1e6``), not the receive time.

Messages -> streams (SI units, up-positive altitudes and vertical speeds):

=========================== ======= ======== ===============================================
message                     kind    instance conversion
=========================== ======= ======== ===============================================
SCALED_PRESSURE / 2 / 3     baro    0 / 1 / 2 press_abs hPa -> Pa, temperature cdegC -> degC,
                                             alt_m by ISA above the first samples' pressure
HIGHRES_IMU.abs_pressure    baro    3        hPa -> Pa, ISA altitude
SCALED_IMU / 2 / 3          imu     0 / 1 / 2 mg -> m/s^2, mrad/s -> rad/s
RAW_IMU                     imu     3        as SCALED_IMU when its magnitude at rest is about
                                             1000 (ArduPilot sends mg); dropped otherwise
HIGHRES_IMU                 imu     4        m/s^2, rad/s
ATTITUDE                    attitude 0       rad
ATTITUDE_QUATERNION         attitude 1       q (w, x, y, z) -> ZYX Euler + q columns
GPS_RAW_INT                 ref     0        alt mm AMSL -> m; fix_type >= 3 only
GLOBAL_POSITION_INT         onboard 0        alt mm AMSL -> m, vz cm/s down -> m/s up,
                                             relative_alt -> rel_alt_m
LOCAL_POSITION_NED          onboard 1        -z, -vz
VFR_HUD.alt                 onboard 2        only when neither of the two above is present
SIM_STATE (id 108)          truth   0        alt m, -vd (ArduPilot's SIMSTATE 164 has no
                                             altitude and is not used)
=========================== ======= ======== ===============================================

Motion capture and vision, rangefinders, thrust, airspeed, velocities, wind, the armed/landed
state and the parameters (PARAM_VALUE): :mod:`.mavlink_extra`.

Clock handling: ``time_usec`` above 1e15 us (after 2001 as UNIX time) is treated as UNIX
time and moved to the boot clock with SYSTEM_TIME (or, failing that, the receive time).
Messages without a vehicle time (VFR_HUD, SIM_STATE) get the receive time mapped onto the
boot clock through the latest preceding message that has both.  Samples that go back in time
within a stream are dropped and counted in ``Damage.records_rejected``.  A reboot (the boot
clock restarting for good more than 10 s below its maximum) splits the log into sessions; the
longest one is kept and the others are noted.
"""
from __future__ import annotations

import re
from collections import Counter

import numpy as np

from ..core.gravity import G0_MPS2
from ..errors import InputError
from ..series import Damage, FlightSeries
from .clock import time_ok, time_spikes
from .common import ReadOptions, emit_stream, pressure_to_alt_m, read_all_bytes, source_name
from .common import quat_to_euler as _quat_to_euler

MG_TO_MPS2 = G0_MPS2 * 1e-3
MAV_AUTOPILOT_INVALID = 8
MAV_TYPE_GCS = 6
UNIX_USEC_MIN = 1e15          # a time_usec above this is UNIX time (after Sept 2001)
REBOOT_DROP_S = 10.0          # a boot-clock drop larger than this that lasts is a reboot
SIGNATURE_LEN = 13

# message ids
HEARTBEAT, SYSTEM_TIME, GPS_RAW_INT = 0, 2, 24
SCALED_IMU, RAW_IMU, SCALED_PRESSURE, ATTITUDE, ATTITUDE_QUATERNION = 26, 27, 29, 30, 31
LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD, HIGHRES_IMU, SIM_STATE = 32, 33, 74, 105, 108
SCALED_IMU2, SCALED_IMU3, SCALED_PRESSURE2, SCALED_PRESSURE3 = 116, 129, 137, 143
AUTOPILOT_VERSION, STATUSTEXT = 148, 253
CAMERA_TRIGGER, CAMERA_FEEDBACK = 112, 180

META_IDS = (HEARTBEAT, SYSTEM_TIME, AUTOPILOT_VERSION, STATUSTEXT)
KIND_IDS = {
    "baro": (SCALED_PRESSURE, SCALED_PRESSURE2, SCALED_PRESSURE3, HIGHRES_IMU),
    "imu": (SCALED_IMU, SCALED_IMU2, SCALED_IMU3, RAW_IMU, HIGHRES_IMU),
    "attitude": (ATTITUDE, ATTITUDE_QUATERNION),
    "ref": (GPS_RAW_INT,),
    "onboard": (GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD),
    "truth": (SIM_STATE,),
    "event": (CAMERA_FEEDBACK, CAMERA_TRIGGER),
}
# ids whose time field is the boot clock in ms / in us
BOOT_MS_IDS = (SCALED_PRESSURE, SCALED_PRESSURE2, SCALED_PRESSURE3, SCALED_IMU, SCALED_IMU2,
               SCALED_IMU3, ATTITUDE, ATTITUDE_QUATERNION, GLOBAL_POSITION_INT,
               LOCAL_POSITION_NED, SYSTEM_TIME)
USEC_IDS = (RAW_IMU, HIGHRES_IMU, GPS_RAW_INT)

_STRUCT_TO_NP = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4",
                 "Q": "<u8", "q": "<i8", "f": "<f4", "d": "<f8", "c": "S1", "?": "u1"}


def _mavlink():
    from pymavlink.dialects.v20 import ardupilotmega as mav
    return mav


_DTYPES: dict[int, np.dtype] = {}


def _dtype(msgid: int) -> np.dtype:
    """numpy dtype of a message's wire payload, from pymavlink's struct format."""
    dt = _DTYPES.get(msgid)
    if dt is None:
        cls = _mavlink().mavlink_map[msgid]
        tokens = re.findall(r"(\d*)([a-zA-Z?])", cls.unpacker.format.lstrip("<>=!@"))
        names = cls.ordered_fieldnames
        if len(tokens) != len(names):  # pragma: no cover - pymavlink layout changed
            raise RuntimeError(f"cannot map {cls.msgname} format {cls.unpacker.format}")
        fields = []
        for (cnt, ch), nm in zip(tokens, names):
            n = int(cnt) if cnt else 1
            if ch == "s":
                fields.append((nm, f"S{n}"))
            elif n > 1:
                fields.append((nm, _STRUCT_TO_NP[ch], (n,)))
            else:
                fields.append((nm, _STRUCT_TO_NP[ch]))
        dt = np.dtype(fields)
        if dt.itemsize != cls.unpacker.size:  # pragma: no cover
            raise RuntimeError(f"dtype size mismatch for {cls.msgname}")
        _DTYPES[msgid] = dt
    return dt


_CRC_TABLE: np.ndarray | None = None


def _crc_extra_table() -> np.ndarray:
    """CRC_EXTRA by message id (-1: unknown id)."""
    global _CRC_TABLE
    if _CRC_TABLE is None:
        mm = _mavlink().mavlink_map
        tab = np.full(max(mm) + 1, -1, dtype=np.int32)
        for k, cls in mm.items():
            tab[k] = cls.crc_extra
        _CRC_TABLE = tab
    return _CRC_TABLE


# --------------------------------------------------------------------------------------------
# framing and CRC
# --------------------------------------------------------------------------------------------

def _frame(buf: bytes) -> tuple[np.ndarray, int, int]:
    """Offsets of the records (timestamp start), bytes skipped resynchronising, tail bytes."""
    n = len(buf)
    offs = []
    append = offs.append
    i = 0
    skipped = 0
    while i + 16 <= n:                       # 8 timestamp + shortest packet (v1, empty payload)
        m = buf[i + 8]
        if m == 0xFE:
            ln = 16 + buf[i + 9]
        elif m == 0xFD:
            ln = 20 + buf[i + 9]
            if buf[i + 10] & 1:
                ln += SIGNATURE_LEN
        else:
            i += 1
            skipped += 1
            continue
        if i + ln > n:
            break
        append(i)
        i += ln
    return np.asarray(offs, dtype=np.int64), skipped, n - i


def _x25_rows(rows: np.ndarray, crc: np.ndarray) -> np.ndarray:
    """Run the X.25 CRC over the columns of ``rows`` (k, L) uint8, vectorised over k."""
    for j in range(rows.shape[1]):
        tmp = rows[:, j].astype(np.uint32) ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _gather(a: np.ndarray, start: np.ndarray, width: int) -> np.ndarray:
    return a[start[:, None] + np.arange(width)[None, :]]


class _Records:
    """Vectorised view of every framed record of the file."""

    def __init__(self, buf: bytes):
        self.a = np.frombuffer(buf, dtype=np.uint8)
        a = self.a
        self.offs, self.skipped, self.tail = _frame(buf)
        o = self.offs
        n = len(o)
        self.n = n
        if n == 0:
            return
        self.recv_s = _gather(a, o, 8).copy().view(">u8").reshape(n).astype(np.float64) * 1e-6
        marker = a[o + 8]
        v2 = marker == 0xFD
        self.plen = a[o + 9].astype(np.int64)
        hdr = np.where(v2, 10, 6)
        self.incompat = np.where(v2, a[o + 10], 0)
        self.sysid = np.where(v2, a[np.minimum(o + 13, len(a) - 1)], a[o + 11]).astype(np.int64)
        self.compid = np.where(v2, a[np.minimum(o + 14, len(a) - 1)], a[o + 12]).astype(np.int64)
        mid_v2 = (a[np.minimum(o + 15, len(a) - 1)].astype(np.int64)
                  | (a[np.minimum(o + 16, len(a) - 1)].astype(np.int64) << 8)
                  | (a[np.minimum(o + 17, len(a) - 1)].astype(np.int64) << 16))
        self.msgid = np.where(v2, mid_v2, a[o + 13].astype(np.int64))
        self.payload_off = o + 8 + hdr
        pe = self.payload_off + self.plen
        self.crc_stored = a[pe].astype(np.uint32) | (a[pe + 1].astype(np.uint32) << 8)
        tab = _crc_extra_table()
        known = self.msgid < len(tab)
        extra = np.full(n, -1, dtype=np.int64)
        extra[known] = tab[self.msgid[known]]
        self.known = extra >= 0
        ok = np.zeros(n, dtype=bool)
        span = hdr - 1 + self.plen            # bytes from after the marker to the payload end
        idx_known = np.flatnonzero(self.known)
        for L in np.unique(span[idx_known]):
            rows_i = idx_known[span[idx_known] == L]
            crc = np.full(len(rows_i), 0xFFFF, dtype=np.uint32)
            crc = _x25_rows(_gather(a, o[rows_i] + 9, int(L)), crc)
            crc = _x25_rows(extra[rows_i].astype(np.uint8)[:, None], crc)
            ok[rows_i] = crc == self.crc_stored[rows_i]
        flags_ok = (self.incompat & ~np.uint8(1)) == 0
        self.good = ok & flags_ok & self.known
        self.bad = self.known & ~(ok & flags_ok)
        self.unknown = ~self.known
        self.duplicates = self._drop_repeats(v2)

    def _drop_repeats(self, v2: np.ndarray) -> int:
        """Good records that repeat an earlier one byte for byte in their receive time,
        source, sequence number, id and CRC (a block of the file written twice) are no
        longer good; returns how many.  Two packets never share all of these: the receive
        time alone is a microsecond clock."""
        a, o = self.a, self.offs
        idx = np.flatnonzero(self.good)
        if len(idx) < 2:
            return 0
        recv = _gather(a, o[idx], 8).copy().view(">u8").reshape(len(idx))
        seq = np.where(v2[idx], a[np.minimum(o[idx] + 12, len(a) - 1)], a[o[idx] + 10])
        keys = (self.crc_stored[idx], seq, self.msgid[idx], self.sysid[idx] * 256
                + self.compid[idx], recv)
        order = np.lexsort(keys)
        same = np.ones(len(idx) - 1, bool)
        for k in keys:
            ks = k[order]
            same &= ks[1:] == ks[:-1]
        if not same.any():
            return 0
        # lexsort is stable: in each run of equal records the first in the file comes first
        rep = np.zeros(len(idx), bool)
        rep[order[1:][same]] = True
        self.good[idx[rep]] = False
        return int(rep.sum())

    def decode(self, msgid: int, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(structured array of the payloads, record indices) of good ``msgid`` records."""
        idx = np.flatnonzero(mask & self.good & (self.msgid == msgid))
        dt = _dtype(msgid)
        size = dt.itemsize
        if len(idx) == 0:
            return np.zeros(0, dtype=dt), idx
        start = self.payload_off[idx]
        cols = np.arange(size)[None, :]
        pos = start[:, None] + cols
        valid = cols < self.plen[idx][:, None]     # MAVLink 2 truncates trailing zero bytes
        raw = np.where(valid, self.a[np.minimum(pos, len(self.a) - 1)], 0).astype(np.uint8)
        return np.ascontiguousarray(raw).view(dt).reshape(len(idx)), idx


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def _enum_name(enum: str, value: int, prefix: str) -> str:
    try:
        nm = _mavlink().enums[enum][int(value)].name
    except (KeyError, IndexError):
        return str(int(value))
    return nm[len(prefix):].lower() if nm.startswith(prefix) else nm.lower()


_FW_RE = re.compile(r"((?:Ardu\w+|APM:\w+|PX4\w*|ArduPilot)\s+V?\d+\.\d+[\w.\-]*)")


# --------------------------------------------------------------------------------------------
# reader
# --------------------------------------------------------------------------------------------

def read_tlog(source, options: ReadOptions | None = None) -> FlightSeries:
    """Read a MAVLink telemetry log into a FlightSeries (see the module docstring).

    Parameters
    ----------
    source : str, os.PathLike or binary file object
    options : ReadOptions, optional
        ``sysid``/``compid`` select the vehicle; ``kinds`` limits what is decoded.

    Raises
    ------
    InputError
        No MAVLink packet in the file, or the requested sysid/compid is not in it.
    """
    options = options or ReadOptions()
    name = source_name(source)
    buf = read_all_bytes(source)
    rec = _Records(buf)
    if rec.n == 0 or not rec.good.any():
        raise InputError(f"{name} has no valid MAVLink packets ({len(buf)} bytes, "
                         f"{rec.n} framed records); check it is a telemetry log (.tlog)")
    damage = _damage(rec)
    meta: dict = {"n_records": int(rec.n), "unknown_records": int(rec.unknown.sum())}
    vmask = _select_vehicle(rec, options, name, damage, meta)
    _firmware(rec, vmask, meta)
    want_ids = {SYSTEM_TIME}
    for kind, ids in KIND_IDS.items():
        if options.wants(kind) or kind == "ref":       # ref also gives the latitude
            want_ids.update(ids)
    dec = {mid: rec.decode(mid, vmask) for mid in sorted(want_ids)}
    clock = _Clock(rec, dec, damage, meta)
    fs = FlightSeries(format="tlog", meta=meta, damage=damage)
    out = _Streams(fs, dec, clock)
    if options.wants("baro"):
        _baro(out)
    if options.wants("imu"):
        _imu(out)
    if options.wants("attitude"):
        _attitude(out)
    _gps(out, options)
    _onboard(out, options)
    if options.wants("truth"):
        _truth(out)
    if options.wants("event"):
        _events(out)
    from .mavlink_extra import read_extra

    read_extra(rec, vmask, out, options)
    if len(clock.pb):
        meta["boot_start_s"] = float(clock.pb.min())
        meta["boot_end_s"] = float(clock.pb.max())
    meta["receive_start_s"] = float(rec.recv_s[0])
    return fs


def _damage(rec: "_Records") -> Damage:
    """What framing and the CRCs found: skipped bytes, bad packets (by message), the tail."""
    damage = Damage(bytes_skipped=int(rec.skipped),
                    records_bad=int(rec.bad.sum()) + rec.duplicates, tail_bytes=int(rec.tail))
    if rec.duplicates:
        damage.notes.append(f"{rec.duplicates} packets repeat earlier ones byte for byte (a "
                            f"block of the file written twice): dropped")
    n_crc = int(rec.bad.sum())
    if n_crc:
        by_id = Counter(rec.msgid[rec.bad].tolist())
        mm = _mavlink().mavlink_map
        parts = [f"{mm[k].msgname if k in mm else k} x{v}" for k, v in by_id.most_common(5)]
        damage.notes.append(f"{n_crc} packets failed the CRC (BAD_DATA): "
                            + ", ".join(parts))
    return damage


def _select_vehicle(rec: "_Records", options: ReadOptions, name: str, damage: Damage,
                    meta: dict) -> np.ndarray:
    """The records of the one vehicle read (options' sysid/compid, else the autopilot with
    the most packets); notes the others in ``meta``.  Returns the record mask."""
    allmask = np.ones(rec.n, dtype=bool)
    hb, hb_idx = rec.decode(HEARTBEAT, allmask)
    src = rec.sysid * 256 + rec.compid
    good_src_counts = Counter(src[rec.good].tolist())
    hb_info = {}
    for k, i in enumerate(hb_idx):
        hb_info[int(src[i])] = (int(hb["type"][k]), int(hb["autopilot"][k]))
    cands = [s for s, (typ, ap) in hb_info.items() if ap != MAV_AUTOPILOT_INVALID and typ != MAV_TYPE_GCS]
    if options.sysid is not None or options.compid is not None:
        pool = [s for s in good_src_counts
                if (options.sysid is None or s // 256 == options.sysid)
                and (options.compid is None or s % 256 == options.compid)]
        if not pool:
            have = ", ".join(f"{s // 256}/{s % 256}" for s in sorted(good_src_counts))
            raise InputError(f"{name} has no packets from sysid/compid "
                             f"{options.sysid}/{options.compid}; sources in the log: {have}")
        pref = [s for s in pool if s in cands]
        chosen = max(pref or pool, key=lambda s: good_src_counts[s])
    elif cands:
        chosen = max(cands, key=lambda s: good_src_counts[s])
    else:
        sensor_ids = np.array(sorted({i for ids in KIND_IDS.values() for i in ids}))
        sm = rec.good & np.isin(rec.msgid, sensor_ids)
        c = Counter(src[sm].tolist()) or good_src_counts
        chosen = max(c, key=lambda s: c[s])
        damage.notes.append("no autopilot HEARTBEAT: took the source with the most sensor "
                            f"messages ({chosen // 256}/{chosen % 256})")
    sysid, compid = chosen // 256, chosen % 256
    meta["sysid"], meta["compid"] = sysid, compid
    others = {s: n for s, n in good_src_counts.items() if s != chosen}
    if others:
        desc = []
        for s, n in sorted(others.items(), key=lambda kv: -kv[1]):
            typ = hb_info.get(s, (None, None))[0]
            what = _enum_name("MAV_TYPE", typ, "MAV_TYPE_") if typ is not None else "no heartbeat"
            desc.append(f"{s // 256}/{s % 256} ({what}, {n})")
        meta["ignored_sources"] = desc
        meta.setdefault("notes", []).append(
            f"ignored {sum(others.values())} packets from {len(others)} other source(s): "
            + ", ".join(desc))
    if chosen in hb_info:
        typ, ap = hb_info[chosen]
        meta["vehicle"] = _enum_name("MAV_TYPE", typ, "MAV_TYPE_")
        meta["autopilot"] = _enum_name("MAV_AUTOPILOT", ap, "MAV_AUTOPILOT_")
    return src == chosen


def _firmware(rec: "_Records", vmask: np.ndarray, meta: dict) -> None:
    """meta["firmware"] from a STATUSTEXT, else from AUTOPILOT_VERSION."""
    st, _ = rec.decode(STATUSTEXT, vmask)
    for txt in st["text"][:200] if len(st) else []:
        mt = _FW_RE.search(txt.split(b"\x00")[0].decode("ascii", errors="replace"))
        if mt:
            meta["firmware"] = mt.group(1)
            break
    if "firmware" not in meta:
        av, _ = rec.decode(AUTOPILOT_VERSION, vmask)
        if len(av):
            v = int(av["flight_sw_version"][0])
            if v:
                kind = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: ""}.get(v & 0xFF, "")
                meta["firmware"] = (f"{v >> 24}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}"
                                    + (f"-{kind}" if kind else ""))


class _Clock:
    """The vehicle's boot clock: (record, boot time) pairs from the messages that carry it,
    the boot session kept after a reboot, and the mappings of other times onto it."""

    def __init__(self, rec: "_Records", dec: dict, damage: Damage, meta: dict):
        self.rec = rec
        # boot clock <-> receive time pairs, in file order
        pair_idx, pair_boot = [], []
        for mid in BOOT_MS_IDS:
            arr, idx = dec.get(mid, (None, np.zeros(0, int)))
            if arr is not None and len(arr):
                pair_idx.append(idx)
                pair_boot.append(arr["time_boot_ms"].astype(np.float64) * 1e-3)
        for mid in (RAW_IMU, HIGHRES_IMU):
            arr, idx = dec.get(mid, (None, np.zeros(0, int)))
            if arr is not None and len(arr):
                tu = arr["time_usec"].astype(np.float64)
                m = tu < UNIX_USEC_MIN
                pair_idx.append(idx[m])
                pair_boot.append(tu[m] * 1e-6)
        if pair_idx:
            pi = np.concatenate(pair_idx)
            pb = np.concatenate(pair_boot)
            order = np.argsort(pi, kind="stable")
            pi, pb = pi[order], pb[order]
        else:
            pi, pb = np.zeros(0, dtype=np.int64), np.zeros(0)

        # a bad stamp (one 2^32 - 1 ms) is no reboot and no running maximum: out first
        if len(pb) > 2:
            spk = time_spikes(pb)
            if spk.any():
                pi, pb = pi[~spk], pb[~spk]
        # reboot sessions on the boot clock
        self.session_of = None
        if len(pb) > 1:
            starts = _reboot_starts(pb)
            if starts:
                bounds = [0] + starts + [len(pb)]
                spans = [(float(np.ptp(pb[b0:b1])) if b1 > b0 else 0.0, k)
                         for k, (b0, b1) in enumerate(zip(bounds[:-1], bounds[1:]))]
                best = max(spans)[1]
                lo_rec = pi[bounds[best]]
                hi_rec = pi[bounds[best + 1]] if best + 1 < len(bounds) - 1 else rec.n
                self.session_of = (lo_rec, hi_rec)
                keep_pairs = (pi >= lo_rec) & (pi < hi_rec)
                pi, pb = pi[keep_pairs], pb[keep_pairs]
                damage.notes.append(f"{len(starts)} reboot(s) (boot clock restarted): kept boot "
                                    f"session {best + 1} of {len(bounds) - 1} "
                                    f"({spans[best][0]:.1f} s), dropped the others")
                meta["boot_sessions"] = len(bounds) - 1
        self.pi, self.pb = pi, pb

        self.unix_offset_s = None
        sy, sy_idx = dec.get(SYSTEM_TIME, (np.zeros(0), np.zeros(0, int)))
        if len(sy):
            m = (sy["time_unix_usec"] > UNIX_USEC_MIN) & self.in_session(sy_idx)
            if m.any():
                self.unix_offset_s = float(np.median(sy["time_unix_usec"][m] * 1e-6
                                                     - sy["time_boot_ms"][m] * 1e-3))
                meta["utc_offset_s"] = self.unix_offset_s   # log clock -> UTC (io/gpstime.py)

    def in_session(self, idx: np.ndarray) -> np.ndarray:
        if self.session_of is None:
            return np.ones(len(idx), dtype=bool)
        return (idx >= self.session_of[0]) & (idx < self.session_of[1])

    def recv_to_boot(self, idx: np.ndarray) -> np.ndarray:
        """Receive time of records ``idx`` mapped to the boot clock (latest preceding pair)."""
        rec, pi, pb = self.rec, self.pi, self.pb
        if len(pi) == 0:
            return rec.recv_s[idx] - rec.recv_s[0]
        off = rec.recv_s[pi] - pb
        k = np.clip(np.searchsorted(pi, idx, side="right") - 1, 0, len(pi) - 1)
        return rec.recv_s[idx] - off[k]

    def usec_time(self, arr, idx, label, notes):
        """A message's time_usec on the boot clock (UNIX time moved onto it); notes how."""
        tu = arr["time_usec"].astype(np.float64)
        if np.median(tu) >= UNIX_USEC_MIN:
            if self.unix_offset_s is not None:
                notes.append(f"{label}.time_usec is UNIX time: moved to the boot clock with "
                             f"SYSTEM_TIME")
                return tu * 1e-6 - self.unix_offset_s
            notes.append(f"{label}.time_usec is UNIX time and there is no SYSTEM_TIME: "
                         f"used the receive time mapped to the boot clock")
            return self.recv_to_boot(idx)
        return tu * 1e-6


class _Streams:
    """The FlightSeries being filled, the decoded messages and the clock: what the per-kind
    readers below share."""

    def __init__(self, fs: FlightSeries, dec: dict, clock: _Clock):
        self.fs, self.dec, self.clock, self.meta = fs, dec, clock, fs.meta

    def add(self, kind, instance, origin, idx, t, cols: dict, notes=None):
        notes = list(notes or [])
        sel = self.clock.in_session(idx)
        t = t[sel]
        cols = {k: np.asarray(v, dtype=np.float64)[sel] for k, v in cols.items()}
        return emit_stream(self.fs, kind, instance, origin, t, cols, time_ok(t), notes,
                           "sample(s) with a bad or out-of-order vehicle time dropped (a "
                           "stamp far from its neighbours, or the clock going back)",
                           "sample(s) with a bad or out-of-order time dropped")

    def get(self, mid):
        return self.dec.get(mid, (np.zeros(0), np.zeros(0, dtype=np.int64)))


def _baro(out: _Streams) -> None:
    """SCALED_PRESSURE1-3 and HIGHRES_IMU's pressure: baro 0-3."""
    for inst, (mid, label) in enumerate(((SCALED_PRESSURE, "SCALED_PRESSURE"),
                                         (SCALED_PRESSURE2, "SCALED_PRESSURE2"),
                                         (SCALED_PRESSURE3, "SCALED_PRESSURE3"))):
        arr, idx = out.get(mid)
        if len(arr) == 0:
            continue
        p_pa = arr["press_abs"].astype(np.float64) * 100.0
        out.add("baro", inst, label, idx, arr["time_boot_ms"] * 1e-3,
                {"alt_m": pressure_to_alt_m(p_pa), "pressure_pa": p_pa,
                 "temperature_c": arr["temperature"] * 0.01},
                ["alt_m: ISA altitude above the first samples' pressure"])
    arr, idx = out.get(HIGHRES_IMU)
    if len(arr):
        p_pa = arr["abs_pressure"].astype(np.float64) * 100.0
        if np.isfinite(p_pa).any() and np.nanmax(p_pa) > 0:
            notes = ["alt_m: ISA altitude above the first samples' pressure"]
            t = out.clock.usec_time(arr, idx, "HIGHRES_IMU", notes)
            out.add("baro", 3, "HIGHRES_IMU.abs_pressure", idx, t,
                    {"alt_m": pressure_to_alt_m(p_pa), "pressure_pa": p_pa,
                     "temperature_c": arr["temperature"]}, notes)
    _flag_water_baro(out.fs)


def _imu(out: _Streams) -> None:
    """SCALED_IMU1-3, RAW_IMU (when in mg), HIGHRES_IMU; the primary by preference."""
    meta = out.meta
    for inst, (mid, label) in enumerate(((SCALED_IMU, "SCALED_IMU"),
                                         (SCALED_IMU2, "SCALED_IMU2"),
                                         (SCALED_IMU3, "SCALED_IMU3"))):
        arr, idx = out.get(mid)
        if len(arr):
            out.add("imu", inst, label, idx, arr["time_boot_ms"] * 1e-3, _imu_cols(arr, MG_TO_MPS2, 1e-3))
    arr, idx = out.get(RAW_IMU)
    if len(arr):
        a = np.stack([arr["xacc"], arr["yacc"], arr["zacc"]], axis=1).astype(np.float64)
        mag = float(np.median(np.linalg.norm(a, axis=1)))
        notes = []
        t = out.clock.usec_time(arr, idx, "RAW_IMU", notes)
        if 500.0 <= mag <= 2000.0:
            notes.append(f"RAW_IMU taken as mg (median magnitude {mag:.0f})")
            out.add("imu", 3, "RAW_IMU", idx, t, _imu_cols(arr, MG_TO_MPS2, 1e-3), notes)
        else:
            meta.setdefault("notes", []).append(
                f"RAW_IMU ignored: raw sensor units (median magnitude {mag:.0f}, not ~1000 mg)")
    arr, idx = out.get(HIGHRES_IMU)
    if len(arr):
        notes = []
        t = out.clock.usec_time(arr, idx, "HIGHRES_IMU", notes)
        out.add("imu", 4, "HIGHRES_IMU", idx, t, _imu_cols(arr, 1.0, 1.0), notes)
    order = {4: 0, 0: 1, 3: 2, 1: 3, 2: 4}
    imus = sorted(out.fs.all("imu"), key=lambda s: order[s.instance])
    if imus:
        out.fs.primary["imu"] = imus[0].instance


def _attitude(out: _Streams) -> None:
    """ATTITUDE and ATTITUDE_QUATERNION."""
    arr, idx = out.get(ATTITUDE)
    if len(arr):
        out.add("attitude", 0, "ATTITUDE", idx, arr["time_boot_ms"] * 1e-3,
                {"roll_rad": arr["roll"], "pitch_rad": arr["pitch"], "yaw_rad": arr["yaw"]})
    arr, idx = out.get(ATTITUDE_QUATERNION)
    if len(arr):
        qw, qx, qy, qz = (arr[k].astype(np.float64) for k in ("q1", "q2", "q3", "q4"))
        r, p, y = _quat_to_euler(qw, qx, qy, qz)
        out.add("attitude", 1, "ATTITUDE_QUATERNION", idx, arr["time_boot_ms"] * 1e-3,
                {"roll_rad": r, "pitch_rad": p, "yaw_rad": y, "q_w": qw, "q_x": qx,
                 "q_y": qy, "q_z": qz})


def _gps(out: _Streams, options: ReadOptions) -> None:
    """GPS_RAW_INT: the reference altitude (3D fixes) and the latitude."""
    meta = out.meta
    arr, idx = out.get(GPS_RAW_INT)
    if len(arr):
        fix = arr["fix_type"].astype(np.int64)
        m = fix >= 3
        notes = []
        if (~m).any():
            notes.append(f"{int((~m).sum())} sample(s) without a 3D fix (fix_type < 3) dropped")
        if m.any():
            t = out.clock.usec_time(arr[m], idx[m], "GPS_RAW_INT", notes)
            if options.wants("ref"):
                cols = {"alt_m": arr["alt"][m] * 1e-3, "fix": fix[m],
                        "n_sats": arr["satellites_visible"][m],
                        "lat_deg": arr["lat"][m] * 1e-7, "lon_deg": arr["lon"][m] * 1e-7}
                if "v_acc" in arr.dtype.names:      # MAVLink 2 extension, mm; 0: not reported
                    va = arr["v_acc"][m].astype(np.float64) * 1e-3
                    va[~(va > 0)] = np.nan
                    if np.isfinite(va).any():
                        cols["alt_std_m"] = va
                        notes.append("alt_std_m from v_acc (reported vertical accuracy, mm)")
                out.add("ref", 0, "GPS_RAW_INT", idx[m], t, cols, notes)
            lat = arr["lat"][m] * 1e-7
            lat = lat[(lat != 0) & (np.abs(lat) <= 90)]
            if len(lat):
                meta["lat_deg"] = float(np.median(lat))
                meta["lon_deg"] = float(np.median(arr["lon"][m] * 1e-7))
        elif options.wants("ref"):
            meta.setdefault("notes", []).append("GPS_RAW_INT never has a 3D fix: no GPS reference")


def _events(out: _Streams) -> None:
    """Camera triggers -> kind ``event``: CAMERA_FEEDBACK (instance 0: the camera's
    feedback, img_idx; label "CAM N") and CAMERA_TRIGGER (instance 1: the trigger, seq;
    "TRIG N"); time_usec is the
    boot clock or UNIX time (moved onto the boot clock as GPS_RAW_INT's)."""
    from .common import event_stream

    for inst, (mid, label, num) in enumerate(((CAMERA_FEEDBACK, "CAMERA_FEEDBACK", "img_idx"),
                                              (CAMERA_TRIGGER, "CAMERA_TRIGGER", "seq"))):
        arr, idx = out.get(mid)
        if not len(arr):
            continue
        notes: list = []
        t = out.clock.usec_time(arr, idx, label, notes)
        sel = out.clock.in_session(idx)
        t, n = np.asarray(t, float)[sel], arr[num][sel].astype(np.float64)
        s = event_stream(out.fs, inst, label, t, ("CAM", "TRIG")[inst], n, np.isfinite(t) & (t > 0))
        if s is not None:
            s.notes.extend(notes)


def _onboard(out: _Streams, options: ReadOptions) -> None:
    """GLOBAL_POSITION_INT (and the latitude), LOCAL_POSITION_NED, else VFR_HUD."""
    meta = out.meta
    arr, idx = out.get(GLOBAL_POSITION_INT)
    if len(arr) and "lat_deg" not in meta:
        lat = arr["lat"] * 1e-7
        lat = lat[(lat != 0) & (np.abs(lat) <= 90)]
        if len(lat):
            meta["lat_deg"] = float(np.median(lat))
    if options.wants("onboard"):
        if len(arr):
            out.add("onboard", 0, "GLOBAL_POSITION_INT", idx, arr["time_boot_ms"] * 1e-3,
                    {"alt_m": arr["alt"] * 1e-3, "vz_mps": -arr["vz"] * 0.01,
                     "rel_alt_m": arr["relative_alt"] * 1e-3})
        arr2, idx2 = out.get(LOCAL_POSITION_NED)
        if len(arr2):
            out.add("onboard", 1, "LOCAL_POSITION_NED", idx2, arr2["time_boot_ms"] * 1e-3,
                    {"alt_m": -arr2["z"].astype(np.float64), "vz_mps": -arr2["vz"].astype(np.float64)})
        if not out.fs.all("onboard"):
            arr3, idx3 = out.get(VFR_HUD)
            if len(arr3):
                out.add("onboard", 2, "VFR_HUD.alt", idx3, out.clock.recv_to_boot(idx3),
                        {"alt_m": arr3["alt"], "vz_mps": arr3["climb"]},
                        ["no vehicle time in VFR_HUD: receive time mapped to the boot clock"])


def _truth(out: _Streams) -> None:
    """SIM_STATE (SITL truth) and, when still missing, the latitude."""
    meta = out.meta
    arr, idx = out.get(SIM_STATE)
    if len(arr):
        out.add("truth", 0, "SIM_STATE", idx, out.clock.recv_to_boot(idx),
                {"alt_m": arr["alt"], "vz_mps": -arr["vd"].astype(np.float64)},
                ["no vehicle time in SIM_STATE: receive time mapped to the boot clock"])
        if "lat_deg" not in meta:
            lat = arr["lat"].astype(np.float64)
            lat = lat[(lat != 0) & (np.abs(lat) <= 90)]
            if len(lat):
                meta["lat_deg"] = float(np.median(lat))


def _reboot_starts(pb: np.ndarray, window: int = 20) -> list[int]:
    """Indices where the boot clock restarts for good: it drops more than REBOOT_DROP_S below
    its running maximum (within the current session) and the median of the next ``window``
    samples stays that low (a single stale sample is not a reboot)."""
    starts = []
    s0 = 0
    while s0 < len(pb) - 1 and len(starts) < 100:
        seg = pb[s0:]
        rm = np.maximum.accumulate(seg)
        cand = np.flatnonzero(seg[1:] < rm[:-1] - REBOOT_DROP_S) + 1
        if len(cand) == 0:
            break
        pad = np.concatenate([seg, np.full(window - 1, np.nan)])
        win = np.lib.stride_tricks.sliding_window_view(pad, window)[cand]
        with np.errstate(all="ignore"):
            med = np.nanmedian(win, axis=1)
        ok = np.flatnonzero(med < rm[cand - 1] - REBOOT_DROP_S)
        if len(ok) == 0:
            break
        s0 = s0 + int(cand[ok[0]])
        starts.append(s0)
    return starts


def _imu_cols(arr, acc_scale: float, gyr_scale: float) -> dict:
    return {"acc_x_mps2": arr["xacc"] * acc_scale, "acc_y_mps2": arr["yacc"] * acc_scale,
            "acc_z_mps2": arr["zacc"] * acc_scale, "gyr_x_radps": arr["xgyro"] * gyr_scale,
            "gyr_y_radps": arr["ygyro"] * gyr_scale, "gyr_z_radps": arr["zgyro"] * gyr_scale}


def _flag_water_baro(fs: FlightSeries) -> None:
    """Flag a "baro" above ~1025 hPa while another reads below ~1010 hPa (ArduSub depth sensor)
    and make the lowest-instance air baro primary."""
    baros = fs.all("baro")
    if not baros:
        return
    med = {}
    for s in baros:
        p = s.data["pressure_pa"].to_numpy()
        p = p[np.isfinite(p) & (p > 0)]
        med[s.instance] = float(np.median(p)) if len(p) else float("nan")
    air = [s for s in baros if not med[s.instance] > 102500.0]
    low = [i for i, p in med.items() if p < 101000.0]
    water = []
    if low:
        for s in baros:
            if med[s.instance] > 102500.0:
                s.notes.append(f"not an air baro: median {med[s.instance] / 100:.0f} hPa while "
                               f"another baro reads {med[low[0]] / 100:.0f} hPa (a water-depth "
                               f"sensor, e.g. ArduSub's SCALED_PRESSURE2); never primary")
                water.append(s.instance)
    if water:
        fs.meta.setdefault("notes", []).append(
            "baro instance(s) " + ", ".join(map(str, water)) + " look like water-depth sensors")
        fs.meta["non_air_baro_instances"] = water
    pool = [s for s in air if s.instance not in water] or []
    if pool:
        fs.primary["baro"] = min(pool, key=lambda s: s.instance).instance
