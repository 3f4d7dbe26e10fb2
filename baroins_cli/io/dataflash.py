"""ArduPilot DataFlash ``.bin`` reader: every firmware era, damaged files, fast.

Messages -> streams (see series.py for the kinds and columns):

========== ===========================================================================
imu        IMU / IMU2 / IMU3 (old eras: one message per sensor) or IMU with an ``I``
           instance field; ACC only when there is no IMU.  AccX..Z, GyrX..Z (SI already).
attitude   ATT Roll/Pitch/Yaw (degrees -> rad); AHR2 only when there is no ATT.
baro       BARO (with or without ``I``), BAR2 -> instance 1, BAR3 -> 2.  Alt, Press, Temp;
           pressure only -> ISA altitude (io.common.pressure_to_alt_m).
ref        GPS (+ GPS2 / ``I``): Alt (AMSL), VZ (down-positive in every era, checked
           against the altitude change -> negated), Status, NSats.  Samples without a 3D
           fix (Status < 3) are dropped.  2014 logs: GPS.TimeMS is GPS time of week, the
           boot clock is GPS.T (ms) -- used when present.
truth      SIM (instance 0: Alt AMSL, plus roll/pitch/yaw) and SIM2 (instance 1: -PD, -VD,
           relative to the simulation origin, not AMSL).
onboard    XKF1 (EKF3) / NKF1 (EKF2) / EKF1: -PD, -VD, cores from the ``C`` field (or
           XKF6/NKF6 as core 1 in older logs).  The active EKF (AHRS_EKF_TYPE) keeps its
           core numbers as instances, the other EKF gets 10+core; the primary is the core
           XKF4/NKF4.PI names.  CTUN.Alt only when there is no EKF at all.
========== ===========================================================================

References (VISP/VISO), the rangefinder, thrust, airspeed, velocities, wind and the
armed/landed state: :mod:`.dataflash_extra`.

Time: ``t_s = TimeUS / 1e6`` or ``TimeMS / 1e3`` (seconds since boot).

Damage handling: the byte scan resynchronises on junk (dfscan: junk bytes in
``Damage.bytes_skipped``, records cut by junk in ``records_bad``, a partial record or padding
at the end in ``tail_bytes``); decoded records with impossible values (non-finite,
|acc| > 1000 m/s^2, |alt| > 50 km, ...), time spikes, backward times and jumps > 1 h,
and phantom instances (instance >= 8 or a tiny share of the records) are dropped and
counted in ``Damage.records_rejected``.
"""
from __future__ import annotations

import os
import re

import numpy as np

from ..errors import InputError
from ..series import Damage, FlightSeries, Stream, choose_primary
from .common import ReadOptions, pressure_to_alt_m, source_name
from .clock import _median  # noqa: F401  (the exact median the readers share)
from .clock import time_ok as _clock_time_ok

DEG = np.pi / 180.0
MAX_INSTANCE = 8
MAX_ALT_M = 50_000.0
MAX_ACC_MPS2 = 1000.0
MAX_GYR_RADPS = 100.0
MAX_VZ_MPS = 1000.0
TIME_JUMP_S = 3600.0

_IMU = (("IMU", 0), ("IMU2", 1), ("IMU3", 2))
_BARO = (("BARO", 0), ("BAR2", 1), ("BAR3", 2))
_GPS = (("GPS", 0), ("GPS2", 1))
# (message, EKF generation, core when the message has no C field)
_EKF = (("XKF1", 3, 0), ("XKF6", 3, 1), ("NKF1", 2, 0), ("NKF6", 2, 1), ("EKF1", 1, 0))
_EKF_STATUS = {3: "XKF4", 2: "NKF4"}

_VEHICLES = (("ArduCopter", "copter"), ("APM:Copter", "copter"), ("ArduPlane", "plane"),
             ("APM:Plane", "plane"), ("ArduRover", "rover"), ("APMrover2", "rover"),
             ("ArduSub", "sub"), ("AntennaTracker", "tracker"), ("Blimp", "blimp"),
             ("ArduHeli", "heli"), ("baroins-sim", None))
_BUILD_TYPES = {1: "rover", 2: "copter", 3: "plane", 4: "tracker", 7: "sub", 12: "blimp",
                13: "heli"}
_BOARD_RE = re.compile(r"^(\S+) [0-9A-F]{8} [0-9A-F]{8} [0-9A-F]{8}$")


# ----------------------------------------------------------------------------------------
# entry point
# ----------------------------------------------------------------------------------------

def read_dataflash(source, options: ReadOptions | None = None) -> FlightSeries:
    """Read an ArduPilot DataFlash log into a FlightSeries.

    Parameters
    ----------
    source : str, os.PathLike or binary file object
        The ``.bin`` file (e.g. ``io.BytesIO``; read from its current position).
    options : ReadOptions, optional
        ``options.kinds`` limits which message types are decoded (the fast path).

    Returns
    -------
    FlightSeries
        ``format="dataflash"``; every instance of every kind found; ``damage`` says what
        was skipped or rejected.  A log with valid records but no sensor messages gives an
        empty stream list.

    Raises
    ------
    InputError
        The file cannot be opened, or holds no DataFlash record at all.
    """
    from .dfscan import DataFlashLog

    options = options or ReadOptions()
    name = source_name(source)
    data = _load(source)
    if len(data) == 0:
        raise InputError(f"{name} is empty (0 bytes); give a complete DataFlash .bin log")
    log = DataFlashLog(data)
    if len(log.offsets) == 0 or not log.names():
        raise InputError(f"{name} holds no DataFlash records (no valid FMT header found in "
                         f"{len(data)} bytes); check it is an ArduPilot .bin log and not "
                         f"truncated or another format")
    with np.errstate(all="ignore"):       # damaged values must not print warnings
        return _Builder(log, options, name).build()


def _load(source) -> np.ndarray:
    if isinstance(source, (str, os.PathLike)):
        try:
            if os.path.getsize(source) == 0:
                return np.empty(0, np.uint8)
            # memory-mapped: no copy of the file, pages come from the OS cache as scanned
            return np.asarray(np.memmap(source, dtype=np.uint8, mode="r"))
        except FileNotFoundError:
            raise InputError(f"log file {source} does not exist; check the path") from None
        except IsADirectoryError:
            raise InputError(f"{source} is a folder, not a log file; give a .bin file") from None
        except OSError as e:
            raise InputError(f"cannot read log file {source}: {e.strerror or e}") from None
    try:
        raw = source.read()
    except Exception as e:  # noqa: BLE001 - any file-like failure is an input problem
        raise InputError(f"cannot read {source_name(source)}: {e}") from None
    if isinstance(raw, str):
        raise InputError(f"{source_name(source)} was opened in text mode; open it with 'rb'")
    return np.frombuffer(raw, dtype=np.uint8)


# ----------------------------------------------------------------------------------------
# record checks
# ----------------------------------------------------------------------------------------

def time_ok(t_s: np.ndarray) -> np.ndarray:
    """Mask of plausible times: one bad stamp costs one sample, then non-decreasing, no jump
    > 1 h (io/clock.py, the rule every reader shares)."""
    return _clock_time_ok(t_s, TIME_JUMP_S)


# ----------------------------------------------------------------------------------------
# the builder
# ----------------------------------------------------------------------------------------

class _Builder:
    def __init__(self, log, options: ReadOptions, name: str):
        self.log = log
        self.opt = options
        self.name = name
        self.fs = FlightSeries(format="dataflash")
        self.damage = Damage(bytes_skipped=log.bytes_skipped, tail_bytes=log.tail_bytes,
                             records_bad=log.records_bad)
        self.phantoms: list[str] = []
        self.params: dict[str, float] = {}

    # -- helpers -------------------------------------------------------------------------
    def _decode(self, msg: str, cols: list[str]) -> dict:
        """Exact decode (strings too) of a small message type; {} when absent."""
        if self.log.format(msg) is None:
            self._note_undecodable(msg)
            return {}
        return self.log.decode(msg, cols)

    def _note_undecodable(self, msg: str) -> None:
        for d in self.log.definitions(msg):
            if d.problem and self.log.count(msg):
                note = f"{msg} not decoded: {d.problem}"
                if note not in self.damage.notes:
                    self.damage.notes.append(note)

    def _blocks(self, msg: str, want: list[str], need: list[str], inst_cols=("I",),
                extra_rows: int = 0):
        """Fast numeric read of ``msg``: ``(parts, names, clock)``.

        ``parts``: [(instance value or None, block, n_records)] with ``block`` rows =
        ``names`` = [time column] + the columns of ``want`` present, the time row already
        in seconds.  Empty when the message is absent or lacks a ``need`` column.
        """
        cols = self.log.numeric_columns(msg)
        if not cols:
            self._note_undecodable(msg)
            return [], [], ""
        if any(c not in cols for c in need):
            return [], [], ""
        if msg.startswith("GPS") and "T" in cols:
            tcol, scale = "T", 1e3           # 2014: GPS.TimeMS is GPS time of week
        elif "TimeUS" in cols:
            tcol, scale = "TimeUS", 1e6
        elif "TimeMS" in cols:
            tcol, scale = "TimeMS", 1e3
        else:
            return [], [], ""
        names = [tcol] + [c for c in want if c in cols and c != tcol]
        fmt = self.log.format(msg)
        split = fmt.instance_field if fmt is not None else None
        if split is None:
            split = next((c for c in inst_cols if c in cols), None)
        if split is not None and split not in cols:
            split = None
        parts = self.log.blocks(msg, names, split=split, extra_rows=extra_rows)
        for _, blk, _ in parts:
            blk[0] /= scale
        if split is not None:
            parts = self._real_instances(msg, parts)
        return [(k, b, b.shape[1]) for k, b, _ in parts], names, tcol

    def _real_instances(self, msg: str, parts: list) -> list:
        """Drop phantom instances: >= MAX_INSTANCE, or a tiny share of the records."""
        top = max((b.shape[1] for _, b, _ in parts), default=0)
        out = []
        for k, b, o in parts:
            n = b.shape[1]
            if k is None or k < 0 or k >= MAX_INSTANCE or n < max(2, 0.01 * top):
                self.phantoms.append(f"{msg}[{k}]")
                self.damage.records_rejected += n
                continue
            out.append((k, b, o))
        return out

    @staticmethod
    def _origin(msg: str, key) -> str:
        return msg if key is None else f"{msg}[{key}]"

    def _emit(self, kind: str, instance: int, origin: str, blk: np.ndarray, out: list[str],
              ok: np.ndarray, *, member: np.ndarray | None = None,
              notes: list[str] | None = None, ints: dict | None = None,
              floats: dict | None = None) -> None:
        """Add ``blk[:len(out)]`` (row 0 the time, s) as a stream named ``out``.

        Rows not ``ok`` and rows with implausible times are dropped and counted as rejected;
        rows outside ``member`` (None: all) are dropped without counting.
        """
        n = blk.shape[1]
        t = blk[0]
        keep = ok if member is None else ok & member
        n_member = n if member is None else int(member.sum())
        n_keep = int(keep.sum())
        bad_values = n_member - n_keep
        if n_keep == n:
            tm = time_ok(t)
        else:
            tm = keep.copy()
            tm[keep] = time_ok(t[keep])
        m = int(tm.sum())
        bad_time = n_keep - m
        self.damage.records_rejected += bad_values + bad_time
        notes = list(notes or [])
        if bad_values:
            notes.append(f"{bad_values} records with impossible values dropped")
        if bad_time:
            notes.append(f"{bad_time} records with implausible times dropped")
        if m == 0:
            return
        sel = None if m == n else np.flatnonzero(tm)
        rows = blk[:len(out)]
        data = rows.T if sel is None else rows[:, sel].T
        cols = {name: data[:, j] for j, name in enumerate(["t_s"] + out[1:])}
        for k, v in (ints or {}).items():
            cols[k] = (v if sel is None else v[sel]).astype(np.int64)
        for k, v in (floats or {}).items():
            cols[k] = np.asarray(v if sel is None else v[sel], dtype=np.float64)
        self.fs.add(Stream(kind=kind, instance=int(instance), origin=origin, data=cols,
                           notes=notes))

    @staticmethod
    def _check(ok: np.ndarray, row: np.ndarray, limit: float | None = None) -> None:
        """ok &= finite(row) [& |row| <= limit], in place."""
        if len(row):
            lo, hi = row.min(), row.max()        # NaN when any value is: no shortcut then
            if np.isfinite(lo) and np.isfinite(hi) and \
                    (limit is None or (-limit <= lo and hi <= limit)):
                return                           # every value passes
        if limit is None:
            ok &= np.isfinite(row)
        else:
            ok &= np.abs(row) <= limit           # False for NaN; inf > limit

    # -- kinds ---------------------------------------------------------------------------
    def imu(self) -> None:
        found = False
        for msg, base in _IMU:
            found |= self._imu(msg, base)
        if not found:
            self._imu("ACC", 0)

    def _imu(self, msg: str, base: int) -> bool:
        acc = ["AccX", "AccY", "AccZ"]
        gyr = ["GyrX", "GyrY", "GyrZ"]
        parts, names, _ = self._blocks(msg, acc + gyr, acc)
        if not parts:
            return False
        has_gyr = all(g in names for g in gyr)
        out = ["t", "acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]
        if has_gyr:
            out += ["gyr_x_radps", "gyr_y_radps", "gyr_z_radps"]
        for key, blk, n in parts:
            ok = np.ones(n, bool)
            for j in range(1, 4):
                self._check(ok, blk[j], MAX_ACC_MPS2)
            if has_gyr:
                for j in range(4, 7):
                    self._check(ok, blk[j], MAX_GYR_RADPS)
            self._emit("imu", base + (key or 0), self._origin(msg, key), blk, out, ok)
        return True

    def attitude(self) -> None:
        for msg in ("ATT", "AHR2"):
            parts, names, _ = self._blocks(msg, ["Roll", "Pitch", "Yaw"],
                                           ["Roll", "Pitch", "Yaw"], inst_cols=())
            if not parts:
                continue
            for key, blk, n in parts:
                ok = np.ones(n, bool)
                for j in (1, 2):         # roll and pitch needed, of any size (io/screen.py
                    self._check(ok, blk[j])    # wraps them); yaw optional
                blk[1:4] *= DEG
                self._emit("attitude", key or 0, self._origin(msg, key), blk,
                           ["t", "roll_rad", "pitch_rad", "yaw_rad"], ok,
                           notes=["degrees converted to radians"])
            return

    def baro(self) -> None:
        for msg, base in _BARO:
            cols = self.log.numeric_columns(msg)
            if "Alt" in cols:
                parts, names, _ = self._blocks(msg, ["Alt", "Press", "Temp"], ["Alt"])
                extra = False
            else:
                parts, names, _ = self._blocks(msg, ["Press", "Temp"], ["Press"], extra_rows=1)
                extra = True
            if not parts:
                continue
            label = {"Alt": "alt_m", "Press": "pressure_pa", "Temp": "temperature_c"}
            out = ["t"] + [label[c] for c in names[1:]]
            for key, blk, n in parts:
                ok = np.ones(n, bool)
                notes = []
                for j, c in enumerate(names[1:], start=1):
                    if c == "Alt":
                        self._check(ok, blk[j], MAX_ALT_M)
                    elif c == "Temp":
                        self._check(ok, blk[j], 200.0)
                    else:
                        p = blk[j]
                        ok &= (p > 0) & (p < 2.0e5)
                if not extra:
                    notes.append(f"alt_m = {msg}.Alt: height above the baro's ground "
                                 f"calibration")
                if extra:
                    alt = blk[len(names)]
                    alt[:] = np.nan
                    alt[ok] = pressure_to_alt_m(blk[1][ok])
                    notes.append("alt_m from pressure (ISA, relative to the first samples)")
                self._emit("baro", base + (key or 0), self._origin(msg, key), blk,
                           out + (["alt_m"] if extra else []), ok, notes=notes)

    def ref(self) -> None:
        for msg, base in _GPS:
            parts, names, clock = self._blocks(
                msg, ["Alt", "VZ", "Status", "NSats", "Lat", "Lng", "GWk", "GMS", "Week", "TimeMS"],
                ["Alt", "Status"])
            if not parts:
                continue
            r = {c: j for j, c in enumerate(names)}
            has_vz = "VZ" in r and r["VZ"] == 2
            out = ["t", "alt_m"] + (["vz_mps"] if has_vz else [])
            notes = ["alt_m is GPS altitude AMSL"]
            if clock == "T":
                notes.append(f"clock is {msg}.T (boot ms); {msg}.TimeMS is GPS time of week")
            for key, blk, n in parts:
                ok = np.ones(n, bool)
                self._check(ok, blk[r["Alt"]], MAX_ALT_M)
                if has_vz:
                    self._check(ok, blk[2], MAX_VZ_MPS)
                    np.negative(blk[2], out=blk[2])       # logged NED down-positive
                status = blk[r["Status"]]
                ok &= (status >= 0) & (status <= 10)
                ints = {"fix": status}
                if "NSats" in r:
                    ok &= blk[r["NSats"]] <= 100
                    ints["n_sats"] = blk[r["NSats"]]
                if "Lat" in r and "Lng" in r:
                    self._check(ok, blk[r["Lat"]], 90.0)
                    self._check(ok, blk[r["Lng"]], 180.0)
                    self._latlon(blk[r["Lat"]], blk[r["Lng"]], ok & (status >= 3), "GPS")
                wk, ms = ("GWk", "GMS") if "GWk" in r else ("Week", "TimeMS")   # 2014: Week
                if wk in r and ms in r and "utc_offset_s" not in self.fs.meta:
                    self._utc(blk[0], blk[r[wk]], blk[r[ms]], ok & (status >= 3))
                nofix = ok & (status < 3)
                n_nofix = int(nofix.sum())
                nts = list(notes)
                if n_nofix:
                    nts.append(f"{n_nofix} samples without a 3D fix (Status < 3) dropped")
                vacc = self._gps_vacc(msg, key, blk[0])
                if vacc is not None:
                    nts.append(f"alt_std_m from {'GPA' if msg == 'GPS' else 'GPA2'}.VAcc "
                               f"(reported vertical accuracy, m)")
                floats = {} if vacc is None else {"alt_std_m": vacc}
                if "Lat" in r and "Lng" in r:      # the horizontal track (fuse --track)
                    floats.update(lat_deg=blk[r["Lat"]], lon_deg=blk[r["Lng"]])
                self._emit("ref", base + (key or 0), self._origin(msg, key), blk, out, ok,
                           member=~nofix, notes=nts, ints=ints, floats=floats or None)

    def _gps_vacc(self, msg: str, key, t: np.ndarray) -> np.ndarray | None:
        """The receiver's vertical accuracy (GPA.VAcc, m; GPA2 for GPS2, or GPA's instance)
        at the GPS records' times ``t`` (the same TimeUS; NaN where none or <= 0), or None."""
        parts, _, _ = self._blocks("GPA" if msg == "GPS" else "GPA2", ["VAcc"], ["VAcc"])
        for k, b, _ in parts:
            if k != key and not (k is None and not key):
                continue
            tg, va = b[0], b[1]
            o = np.argsort(tg, kind="stable")
            tg, va = tg[o], va[o]
            if len(tg) == 0:
                return None
            i = np.clip(np.searchsorted(tg, t), 0, len(tg) - 1)
            j = np.clip(i - 1, 0, len(tg) - 1)
            i = np.where(np.abs(tg[j] - t) < np.abs(tg[i] - t), j, i)
            out = np.where(np.abs(tg[i] - t) <= 1e-3, va[i], np.nan)
            out[~(out > 0)] = np.nan
            return out if np.isfinite(out).any() else None
        return None

    def _utc(self, t, week, gms, good) -> None:
        """meta["utc_offset_s"] from GPS week and ms of week (see io/gpstime.py)."""
        from .gpstime import clock_offset_s, gps_to_unix_s

        good = good & (week > 0)
        if good.any():
            off = clock_offset_s(t[good], gps_to_unix_s(week[good], gms[good]))
            if off is not None:
                self.fs.meta["utc_offset_s"] = off

    def _latlon(self, lat, lon, good, source: str) -> None:
        if "lat_deg" in self.fs.meta:
            return
        i = np.flatnonzero(good & ((lat != 0) | (lon != 0)))
        if len(i):
            self.fs.meta["lat_deg"] = float(lat[i[0]])
            self.fs.meta["lon_deg"] = float(lon[i[0]])
            self.fs.meta["latlon_source"] = source

    def truth(self) -> None:
        parts, names, _ = self._blocks("SIM", ["Alt", "Roll", "Pitch", "Yaw", "Lat", "Lng"],
                                       ["Alt"], inst_cols=())
        for key, blk, n in parts[:1]:
            r = {c: j for j, c in enumerate(names)}
            ok = np.ones(n, bool)
            self._check(ok, blk[1], MAX_ALT_M)
            out = ["t", "alt_m"]
            for c in ("Roll", "Pitch", "Yaw"):
                if r.get(c) == len(out):
                    self._check(ok, blk[len(out)], 720.0)
                    blk[len(out)] *= DEG
                    out.append(f"{c.lower()}_rad")
            if "Lat" in r and "Lng" in r:
                self._latlon(blk[r["Lat"]], blk[r["Lng"]], ok, "SIM")
            self._emit("truth", 0, "SIM", blk, out, ok,
                       notes=["alt_m is true altitude AMSL (SIM.Alt)"])
        parts, names, _ = self._blocks("SIM2", ["PD", "VD"], ["PD"], inst_cols=())
        for key, blk, n in parts[:1]:
            ok, out = self._down_to_up(blk, names, n)
            self._emit("truth", 1, "SIM2", blk, out, ok,
                       notes=["alt_m = -SIM2.PD: true height above the simulation origin "
                              "(home), not AMSL; vz_mps = -VD"])

    def _down_to_up(self, blk, names, n):
        """PD (and VD) columns 1 (and 2) of a block, NED down, checked and negated in place to
        alt_m (and vz_mps) up.  Returns (rows ok, output column names)."""
        ok = np.ones(n, bool)
        out = ["t", "alt_m"]
        self._check(ok, blk[1], MAX_ALT_M)
        np.negative(blk[1], out=blk[1])
        if "VD" in names:
            self._check(ok, blk[2], MAX_VZ_MPS)
            np.negative(blk[2], out=blk[2])
            out.append("vz_mps")
        return ok, out

    def onboard(self) -> None:
        active = self._active_ekf()
        found = []
        for msg, gen, core in _EKF:
            parts, names, _ = self._blocks(msg, ["PD", "VD"], ["PD"], inst_cols=("C",))
            if parts:
                found.append((msg, gen, core, parts, names))
        if not found:
            self._ctun()
            return
        gens = sorted({g for _, g, _, _, _ in found}, key=lambda g: (g != active, -g))
        active = gens[0]
        rank = {g: k for k, g in enumerate(gens)}
        for msg, gen, core, parts, names in found:
            label = {3: "EKF3", 2: "EKF2", 1: "EKF1"}[gen]
            for key, blk, n in parts:
                inst = 10 * rank[gen] + (core if key is None else key)
                ok, out = self._down_to_up(blk, names, n)
                notes = [f"{label} estimate: alt_m = -PD, height above the EKF origin"]
                if gen == active:
                    notes.append("active EKF")
                self._emit("onboard", inst, self._origin(msg, key), blk, out, ok, notes=notes)
        self.fs.meta["ekf"] = {3: "EKF3", 2: "EKF2", 1: "EKF1"}[active]
        pi = self._primary_core(active)
        onb = {s.instance for s in self.fs.all("onboard")}
        if pi is not None and pi in onb:
            self.fs.primary["onboard"] = pi

    def _active_ekf(self) -> int | None:
        v = self.params.get("AHRS_EKF_TYPE")
        if v is None:
            return None
        return {3: 3, 2: 2, 1: 1}.get(int(round(v)))

    def _primary_core(self, gen: int) -> int | None:
        msg = _EKF_STATUS.get(gen)
        if msg is None or "PI" not in self.log.numeric_columns(msg):
            return None
        pi = np.concatenate([b[0] for _, b, _ in self.log.blocks(msg, ["PI"])])
        pi = pi[(pi >= 0) & (pi < MAX_INSTANCE)].astype(np.int64)
        if len(pi) == 0:
            return None
        return int(np.argmax(np.bincount(pi)))

    def _ctun(self) -> None:
        parts, names, _ = self._blocks("CTUN", ["Alt"], ["Alt"], inst_cols=())
        for key, blk, n in parts[:1]:
            ok = np.ones(n, bool)
            self._check(ok, blk[1], MAX_ALT_M)
            self._emit("onboard", 0, "CTUN.Alt", blk, ["t", "alt_m"], ok,
                       notes=["CTUN.Alt: the controller's altitude above home "
                              "(no EKF in this log)"])

    # -- metadata ------------------------------------------------------------------------
    def meta(self) -> None:
        meta = self.fs.meta
        tab = self._decode("PARM", ["Name", "Value"])
        if tab and "Name" in tab and "Value" in tab:
            for k, v in zip(tab["Name"], tab["Value"].tolist()):
                if k and np.isfinite(v):
                    self.params[k] = float(v)
        tab = self._decode("MSG", ["Message"])
        msgs = tab.get("Message", []) if tab else []
        for s in msgs:
            if "firmware" not in meta:
                for key, veh in _VEHICLES:
                    if s.startswith(key):
                        meta["firmware"] = s.strip()
                        if veh is None:          # our simulator: "baroins-sim 1 copter"
                            veh = s.split()[-1] if len(s.split()) >= 3 else None
                        if veh:
                            meta["vehicle"] = veh
                        break
            mb = _BOARD_RE.match(s.strip())
            if mb and "board" not in meta:
                meta["board"] = mb.group(1)
            if s.startswith("Frame: ") and "frame" not in meta:
                meta["frame"] = s[7:].strip()
        tab = self._decode("VER", ["FWS", "BU"])
        if tab:
            if "FWS" in tab and tab["FWS"] and tab["FWS"][0] and "firmware" not in meta:
                meta["firmware"] = tab["FWS"][0].strip()
            if "BU" in tab and len(tab["BU"]):
                veh = _BUILD_TYPES.get(int(tab["BU"][0]))
                if veh:
                    meta["vehicle"] = veh
        if self.log.count("SIM") or self.log.count("SIM2"):
            meta["sitl"] = True
            meta.setdefault("board", "SITL")
        if self.params:
            meta["params"] = dict(self.params)

    def events(self) -> None:
        """Camera triggers -> kind ``event``: CAM (instance 0: the camera's feedback, or the
        trigger where no feedback pin is set) and TRIG (instance 1: the trigger command),
        labelled "CAM 12" with the image number (Img) where the message has one."""
        from .common import event_stream

        for inst, msg in enumerate(("CAM", "TRIG")):
            parts, names, _ = self._blocks(msg, ["Img"], [], inst_cols=())
            for key, blk, n in parts:
                img = blk[names.index("Img")] if "Img" in names else None
                event_stream(self.fs, inst, msg, blk[0], msg, img, time_ok(blk[0]))

    # -- all -----------------------------------------------------------------------------
    def build(self) -> FlightSeries:
        self.meta()
        opt = self.opt
        if opt.wants("imu"):
            self.imu()
        if opt.wants("attitude"):
            self.attitude()
        if opt.wants("baro"):
            self.baro()
        # GPS (else SIM) also gives lat/lon for the gravity model: read it even when the
        # stream itself is not wanted (5-25 Hz, cheap); then drop it and its counts
        for kind, read in (("ref", self.ref), ("truth", self.truth)):
            if opt.wants(kind):
                read()
            elif "lat_deg" not in self.fs.meta:
                n_before, rej = len(self.fs.streams), self.damage.records_rejected
                notes, phantoms = list(self.damage.notes), list(self.phantoms)
                read()
                self.fs.streams = self.fs.streams[:n_before]
                self.damage.records_rejected, self.damage.notes = rej, notes
                self.phantoms = phantoms
        if opt.wants("onboard"):
            self.onboard()
        if opt.wants("event"):
            self.events()
        from .dataflash_extra import read_extra

        read_extra(self)
        if self.phantoms:
            self.damage.notes.append("phantom instances rejected: " + ", ".join(self.phantoms))
        undecodable = sorted({d.problem for nm in self.log.names()
                              for d in self.log.definitions(nm)
                              if d.problem and self.log.count(nm)})
        if undecodable:
            self.fs.meta["undecodable"] = undecodable
        self.meta_records()
        for kind in {s.kind for s in self.fs.streams}:
            if kind in self.fs.primary:
                continue
            best = choose_primary(self.fs.all(kind))
            if best is not None:
                self.fs.primary[kind] = best.instance
        self.fs.damage = self.damage
        return self.fs

    def meta_records(self) -> None:
        self.fs.meta["records"] = int(len(self.log.offsets))
        if not self.fs.streams:
            self.fs.meta["note"] = ("no sensor messages (IMU, BARO, GPS, ATT, SIM, EKF) "
                                    "in this log")
