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

Time: ``t_s = TimeUS / 1e6`` or ``TimeMS / 1e3`` (seconds since boot).

Damage handling: the byte scan resynchronises on junk (dfscan); decoded records with
impossible values (non-finite, |acc| > 1000 m/s^2, |alt| > 50 km, ...), time spikes,
backward times and jumps > 1 h, and phantom instances (instance >= 8 or a tiny share of the
records) are dropped and counted in ``Damage.records_rejected``.
"""
from __future__ import annotations

import os
import re

import numpy as np
import pandas as pd

from ..errors import InputError
from ..series import Damage, FlightSeries, Stream, choose_primary
from .common import ReadOptions, pressure_to_alt_m, source_name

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
             ("ArduHeli", "heli"))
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
            return np.fromfile(source, dtype=np.uint8)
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
    """Mask of plausible times: no isolated spikes, non-decreasing, no jump > 1 h.

    A sample is a spike when it is far (more than max(2 s, 20 median intervals)) from both
    neighbours *and* from the median of the 11 samples around it: a logging pause (a step)
    passes, one garbage time value does not.  Then samples earlier than a previous kept one
    are dropped, and at a forward jump > 1 h only the longest side is kept.
    """
    t = np.asarray(t_s, dtype=float)
    n = len(t)
    ok = np.isfinite(t)
    if n == 0 or not ok.any():
        return ok
    idx = np.flatnonzero(ok)
    tt = t[idx]
    if len(tt) >= 3:
        d = np.diff(tt)
        pos = d[d > 0]
        thr = max(2.0, 20.0 * float(np.median(pos))) if len(pos) else 2.0
        far_prev = np.r_[True, np.abs(d) > thr]
        far_next = np.r_[np.abs(d) > thr, True]
        sus = np.flatnonzero(far_prev & far_next)
        if len(sus) < len(tt):
            bad = []
            for i in sus.tolist():
                lo, hi = max(0, i - 5), min(len(tt), i + 6)
                if abs(tt[i] - np.median(tt[lo:hi])) > thr:
                    bad.append(i)
            if bad:
                keep = np.ones(len(tt), bool)
                keep[bad] = False
                idx, tt = idx[keep], tt[keep]
    # non-decreasing
    mono = tt >= np.maximum.accumulate(tt)
    idx, tt = idx[mono], tt[mono]
    # forward jumps > 1 h: keep the longest piece
    if len(tt) > 1:
        cut = np.flatnonzero(np.diff(tt) > TIME_JUMP_S) + 1
        if len(cut):
            bounds = np.r_[0, cut, len(tt)]
            k = int(np.argmax(np.diff(bounds)))
            idx = idx[bounds[k]:bounds[k + 1]]
    out = np.zeros(n, bool)
    out[idx] = True
    return out


def _finite_within(mask: np.ndarray, arr, limit: float | None = None) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    m = np.isfinite(a)
    if limit is not None:
        with np.errstate(invalid="ignore"):
            m &= np.abs(a) <= limit
    return mask & m


# ----------------------------------------------------------------------------------------
# the builder
# ----------------------------------------------------------------------------------------

class _Builder:
    def __init__(self, log, options: ReadOptions, name: str):
        self.log = log
        self.opt = options
        self.name = name
        self.fs = FlightSeries(format="dataflash")
        self.damage = Damage(bytes_skipped=log.bytes_skipped, tail_bytes=log.tail_bytes)
        self.damaged = log.bytes_skipped > 0
        self.phantoms: list[str] = []
        self.params: dict[str, float] = {}

    # -- helpers -------------------------------------------------------------------------
    def _decode(self, msg: str, cols: list[str]) -> dict:
        fmt = self.log.format(msg)
        if fmt is None:
            for d in self.log.definitions(msg):
                if d.problem and self.log.count(msg):
                    note = f"{msg} not decoded: {d.problem}"
                    if note not in self.damage.notes:
                        self.damage.notes.append(note)
            return {}
        return self.log.decode(msg, cols)

    @staticmethod
    def _time(tab: dict, msg: str) -> tuple[np.ndarray | None, str]:
        if msg.startswith("GPS") and "T" in tab:
            return tab["T"].astype(float) / 1e3, "T"
        if "TimeUS" in tab:
            return tab["TimeUS"].astype(float) / 1e6, "TimeUS"
        if "TimeMS" in tab:
            return tab["TimeMS"].astype(float) / 1e3, "TimeMS"
        return None, ""

    def _instances(self, msg: str, tab: dict, base: int, inst_cols=("I",)) -> list:
        """[(instance, row mask, origin)] splitting by the instance field if there is one."""
        n = len(tab["_offset"])
        fmt = self.log.format(msg)
        icol = fmt.instance_field if fmt is not None else None
        if icol is None:
            icol = next((c for c in inst_cols if c in tab), None)
        if icol is None or icol not in tab or isinstance(tab[icol], list):
            return [(base, np.ones(n, bool), msg)]
        iv = np.asarray(tab[icol]).astype(np.int64)
        vals, counts = np.unique(iv, return_counts=True)
        top = counts.max() if len(counts) else 0
        out = []
        for v, c in zip(vals.tolist(), counts.tolist()):
            if v < 0 or v >= MAX_INSTANCE or c < max(2, 0.01 * top):
                self.phantoms.append(f"{msg}[{v}]")
                self.damage.records_rejected += c
                continue
            out.append((base + v, iv == v, f"{msg}[{v}]"))
        return out

    def _add(self, kind: str, instance: int, origin: str, t: np.ndarray, cols: dict,
             ok: np.ndarray, notes: list[str] | None = None, count_reject: bool = True) -> None:
        """Reject bad rows (counted), check the clock, and add the stream."""
        bad_values = int((~ok).sum())
        tm = np.zeros(len(t), bool)
        tm[ok] = time_ok(t[ok])
        bad_time = int(ok.sum() - tm.sum())
        if count_reject:
            self.damage.records_rejected += bad_values + bad_time
        notes = list(notes or [])
        if bad_values and count_reject:
            notes.append(f"{bad_values} records with impossible values dropped")
        if bad_time:
            notes.append(f"{bad_time} records with implausible times dropped")
        data = {"t_s": t[tm]}
        for k, v in cols.items():
            data[k] = np.asarray(v, dtype=float)[tm] if k not in ("fix", "n_sats") \
                else np.asarray(v)[tm].astype(np.int64)
        df = pd.DataFrame(data)
        if len(df) and not np.all(np.diff(df["t_s"].to_numpy()) >= 0):  # pragma: no cover
            df = df.sort_values("t_s", kind="stable").reset_index(drop=True)
        if len(df) == 0:
            return
        self.fs.add(Stream(kind=kind, instance=int(instance), origin=origin, data=df,
                           notes=notes))

    # -- kinds ---------------------------------------------------------------------------
    def imu(self) -> None:
        cols = ["TimeUS", "TimeMS", "I", "AccX", "AccY", "AccZ", "GyrX", "GyrY", "GyrZ"]
        found = False
        for msg, base in _IMU:
            tab = self._decode(msg, cols)
            if not tab or not all(c in tab for c in ("AccX", "AccY", "AccZ")):
                continue
            found = True
            self._imu_streams(msg, tab, base)
        if not found:
            tab = self._decode("ACC", cols)
            if tab and all(c in tab for c in ("AccX", "AccY", "AccZ")):
                self._imu_streams("ACC", tab, 0)

    def _imu_streams(self, msg: str, tab: dict, base: int) -> None:
        t, _ = self._time(tab, msg)
        if t is None:
            return
        for inst, m, origin in self._instances(msg, tab, base):
            ok = m.copy()
            out = {}
            for ax in "xyz":
                a = tab["Acc" + ax.upper()]
                ok = _finite_within(ok, a, MAX_ACC_MPS2)
                out[f"acc_{ax}_mps2"] = a
            if all("Gyr" + ax.upper() in tab for ax in "xyz"):
                for ax in "xyz":
                    g = tab["Gyr" + ax.upper()]
                    ok = _finite_within(ok, g, MAX_GYR_RADPS)
                    out[f"gyr_{ax}_radps"] = g
            self._add_split("imu", inst, origin, t, out, ok, m)

    def _add_split(self, kind, inst, origin, t, cols, ok, member, notes=None):
        """_add on the rows of one instance (``member``); ok already includes member."""
        sel = np.flatnonzero(member)
        self._add(kind, inst, origin, t[sel], {k: np.asarray(v)[sel] for k, v in cols.items()},
                  ok[sel], notes)

    def attitude(self) -> None:
        cols = ["TimeUS", "TimeMS", "Roll", "Pitch", "Yaw"]
        for msg in ("ATT", "AHR2"):
            tab = self._decode(msg, cols)
            if not tab or not all(c in tab for c in ("Roll", "Pitch", "Yaw")):
                continue
            t, _ = self._time(tab, msg)
            if t is None:
                continue
            ok = np.ones(len(t), bool)
            out = {}
            for c, lim in (("Roll", 360.0), ("Pitch", 360.0), ("Yaw", 720.0)):
                ok = _finite_within(ok, tab[c], lim)
                out[f"{c.lower()}_rad"] = tab[c] * DEG
            self._add("attitude", 0, msg, t, out, ok, ["degrees converted to radians"])
            return

    def baro(self) -> None:
        cols = ["TimeUS", "TimeMS", "I", "Alt", "Press", "Temp"]
        for msg, base in _BARO:
            tab = self._decode(msg, cols)
            if not tab or ("Alt" not in tab and "Press" not in tab):
                continue
            t, _ = self._time(tab, msg)
            if t is None:
                continue
            for inst, m, origin in self._instances(msg, tab, base):
                ok = m.copy()
                out = {}
                notes = []
                if "Press" in tab:
                    p = tab["Press"]
                    ok = _finite_within(ok, p)
                    with np.errstate(invalid="ignore"):
                        ok &= (p > 0) & (p < 2.0e5)
                    out["pressure_pa"] = p
                if "Temp" in tab:
                    ok = _finite_within(ok, tab["Temp"], 200.0)
                    out["temperature_c"] = tab["Temp"]
                if "Alt" in tab:
                    ok = _finite_within(ok, tab["Alt"], MAX_ALT_M)
                    out = {"alt_m": tab["Alt"], **out}
                else:
                    sel = ok & m
                    alt = np.full(len(t), np.nan)
                    alt[sel] = pressure_to_alt_m(tab["Press"][sel])
                    out = {"alt_m": alt, **out}
                    notes.append("alt_m from pressure (ISA, relative to the first samples)")
                self._add_split("baro", inst, origin, t, out, ok, m, notes)

    def ref(self) -> None:
        cols = ["TimeUS", "TimeMS", "T", "I", "Status", "NSats", "Alt", "VZ", "Lat", "Lng"]
        for msg, base in _GPS:
            tab = self._decode(msg, cols)
            if not tab or "Alt" not in tab or "Status" not in tab:
                continue
            t, clock = self._time(tab, msg)
            if t is None:
                continue
            notes = ["alt_m is GPS altitude AMSL"]
            if clock == "T":
                notes.append(f"clock is {msg}.T (boot ms); {msg}.TimeMS is GPS time of week")
            for inst, m, origin in self._instances(msg, tab, base):
                ok = m.copy()
                ok = _finite_within(ok, tab["Alt"], MAX_ALT_M)
                out = {"alt_m": tab["Alt"]}
                if "VZ" in tab:
                    ok = _finite_within(ok, tab["VZ"], MAX_VZ_MPS)
                    out["vz_mps"] = -tab["VZ"]       # logged NED down-positive
                status = np.asarray(tab["Status"]).astype(np.int64)
                ok &= (status >= 0) & (status <= 10)
                out["fix"] = status
                if "NSats" in tab:
                    ok &= np.asarray(tab["NSats"]) <= 100
                    out["n_sats"] = tab["NSats"]
                if "Lat" in tab and "Lng" in tab:
                    ok = _finite_within(ok, tab["Lat"], 90.0)
                    ok = _finite_within(ok, tab["Lng"], 180.0)
                    self._gps_latlon(tab, ok & (status >= 3))
                nofix = m & ok & (status < 3)
                n_nofix = int(nofix.sum())
                sel = np.flatnonzero(m & ~nofix)
                ok_sel = ok[sel]
                nts = list(notes)
                if n_nofix:
                    nts.append(f"{n_nofix} samples without a 3D fix (Status < 3) dropped")
                self._add("ref", inst, origin, t[sel],
                          {k: np.asarray(v)[sel] for k, v in out.items()}, ok_sel, nts)

    def _gps_latlon(self, tab, good) -> None:
        if "lat_deg" in self.fs.meta:
            return
        i = np.flatnonzero(good)
        for j in i[:50].tolist():
            lat, lon = float(tab["Lat"][j]), float(tab["Lng"][j])
            if lat != 0.0 or lon != 0.0:
                self.fs.meta["lat_deg"], self.fs.meta["lon_deg"] = lat, lon
                self.fs.meta["latlon_source"] = "GPS"
                return

    def truth(self) -> None:
        tab = self._decode("SIM", ["TimeUS", "TimeMS", "Alt", "Roll", "Pitch", "Yaw",
                                   "Lat", "Lng"])
        if tab and "Alt" in tab:
            t, _ = self._time(tab, "SIM")
            if t is not None:
                ok = _finite_within(np.ones(len(t), bool), tab["Alt"], MAX_ALT_M)
                out = {"alt_m": tab["Alt"]}
                for c in ("Roll", "Pitch", "Yaw"):
                    if c in tab:
                        ok = _finite_within(ok, tab[c], 720.0)
                        out[f"{c.lower()}_rad"] = tab[c] * DEG
                self._add("truth", 0, "SIM", t, out, ok,
                          ["alt_m is true altitude AMSL (SIM.Alt)"])
                if "Lat" in tab and "lat_deg" not in self.fs.meta and len(t):
                    good = np.flatnonzero(ok & ((tab["Lat"] != 0) | (tab["Lng"] != 0)))
                    if len(good):
                        self.fs.meta["lat_deg"] = float(tab["Lat"][good[0]])
                        self.fs.meta["lon_deg"] = float(tab["Lng"][good[0]])
                        self.fs.meta["latlon_source"] = "SIM"
        tab = self._decode("SIM2", ["TimeUS", "TimeMS", "PD", "VD"])
        if tab and "PD" in tab:
            t, _ = self._time(tab, "SIM2")
            if t is not None:
                ok = _finite_within(np.ones(len(t), bool), tab["PD"], MAX_ALT_M)
                out = {"alt_m": -tab["PD"]}
                if "VD" in tab:
                    ok = _finite_within(ok, tab["VD"], MAX_VZ_MPS)
                    out["vz_mps"] = -tab["VD"]
                self._add("truth", 1, "SIM2", t, out, ok,
                          ["alt_m = -SIM2.PD: true height above the simulation origin "
                           "(home), not AMSL; vz_mps = -VD"])

    def onboard(self) -> None:
        cols = ["TimeUS", "TimeMS", "C", "PD", "VD"]
        active = self._active_ekf()
        found = []
        for msg, gen, core in _EKF:
            tab = self._decode(msg, cols)
            if tab and "PD" in tab and len(tab["PD"]):
                found.append((msg, gen, core, tab))
        if not found:
            self._ctun()
            return
        gens = sorted({g for _, g, _, _ in found}, key=lambda g: (g != active, -g))
        active = gens[0]
        rank = {g: k for k, g in enumerate(gens)}
        for msg, gen, core, tab in found:
            t, _ = self._time(tab, msg)
            if t is None:
                continue
            base = 10 * rank[gen]
            label = {3: "EKF3", 2: "EKF2", 1: "EKF1"}[gen]
            if "C" in tab:
                parts = self._instances(msg, tab, base, inst_cols=("C",))
            else:
                parts = [(base + core, np.ones(len(t), bool), msg)]
            for inst, m, origin in parts:
                ok = _finite_within(m.copy(), tab["PD"], MAX_ALT_M)
                out = {"alt_m": -tab["PD"]}
                if "VD" in tab:
                    ok = _finite_within(ok, tab["VD"], MAX_VZ_MPS)
                    out["vz_mps"] = -tab["VD"]
                notes = [f"{label} estimate: alt_m = -PD, height above the EKF origin"]
                if gen == active:
                    notes.append("active EKF")
                self._add_split("onboard", inst, origin, t, out, ok, m, notes)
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
        if msg is None:
            return None
        tab = self._decode(msg, ["PI"])
        if not tab or "PI" not in tab or len(tab["PI"]) == 0:
            return None
        pi = np.asarray(tab["PI"]).astype(np.int64)
        pi = pi[(pi >= 0) & (pi < MAX_INSTANCE)]
        if len(pi) == 0:
            return None
        vals, counts = np.unique(pi, return_counts=True)
        return int(vals[np.argmax(counts)])

    def _ctun(self) -> None:
        tab = self._decode("CTUN", ["TimeUS", "TimeMS", "Alt"])
        if not tab or "Alt" not in tab:
            return
        t, _ = self._time(tab, "CTUN")
        if t is None:
            return
        ok = _finite_within(np.ones(len(t), bool), tab["Alt"], MAX_ALT_M)
        self._add("onboard", 0, "CTUN.Alt", t, {"alt_m": tab["Alt"]}, ok,
                  ["CTUN.Alt: the controller's altitude above home (no EKF in this log)"])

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
        # GPS also gives lat/lon for the gravity model: always read (5 Hz, cheap)
        n_before = len(self.fs.streams)
        self.ref()
        if not opt.wants("ref"):
            self.fs.streams = self.fs.streams[:n_before]
        if opt.wants("truth") or "lat_deg" not in self.fs.meta:
            n_before = len(self.fs.streams)
            self.truth()
            if not opt.wants("truth"):
                self.fs.streams = self.fs.streams[:n_before]
        if opt.wants("onboard"):
            self.onboard()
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
