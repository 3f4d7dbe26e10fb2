"""Benchmark: baroins' DataFlash reader against pymavlink on a long, fast log.

``python benchmarks/read_dataflash.py [--minutes 60] [--out /tmp/bench_1h.bin]`` writes a
synthetic ArduPilot-style log (FMT/FMTU + IMU x1 at 400 Hz, ATT 50 Hz, BARO 50 Hz, GPS 5 Hz,
4.x message layouts with instance fields; about 93 MB for one hour), then times

* ``read_dataflash(path, ReadOptions(kinds=("imu", "attitude", "baro", "ref")))`` and
* pymavlink ``DFReader_binary(path)`` + ``recv_match(type=[IMU, ATT, BARO, GPS])`` until None
  (what one would write to get the same messages with pymavlink),

and checks both read the same number of records of each type.  The file is not committed.

``--log FILE --processes N`` instead times N whole processes of each (imports included, as
a user runs them), interleaved ours / pymavlink so that the load of a shared machine hits
both alike, and prints the medians of wall time and of CPU time (user + sys of the child).
It byte-compiles baroins_cli first, as pip does when installing: with
PYTHONDONTWRITEBYTECODE=1 (set on our shared machine) every process would otherwise compile
the reader's modules again (~0.05-0.1 s here).
"""
from __future__ import annotations

import argparse
import os
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

# message layouts as ArduPilot 4.x writes them
_MSGS = {
    # name: (type id, format, columns, unit ids)
    "IMU": (163, "QBffffffIIfBBHH", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
            "s#EEEooo--O--zz"),
    "ATT": (72, "QffffffB", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF", "sddddhh-"),
    "BARO": (64, "QBfffcfIffB", "TimeUS,I,Alt,AltAMSL,Press,Temp,CRt,SMS,Offset,GndTemp,Health",
             "s#mmPOnsmO-"),
    "GPS": (94, "QBBIHBcLLeffffB",
            "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U",
            "s#-s-S-DUmnhnh-"),
}
_NP = {"Q": "<u8", "B": "u1", "f": "<f4", "I": "<u4", "H": "<u2", "c": "<i2", "L": "<i4",
       "e": "<i4", "b": "i1", "N": "S16", "Z": "S64", "n": "S4"}


def _dtype(fmt: str) -> np.dtype:
    return np.dtype([("h1", "u1"), ("h2", "u1"), ("t", "u1")] +
                    [(f"f{i}", _NP[c]) for i, c in enumerate(fmt)])


def _fmt_record(tid: int, name: str, fmt: str, cols: str) -> bytes:
    length = _dtype(fmt).itemsize
    return struct.pack("<BBBBB4s16s64s", 0xA3, 0x95, 0x80, tid, length, name.encode(),
                       fmt.encode(), cols.encode())


def write_benchmark_log(path, minutes: float = 60.0, imu_hz: int = 400, att_hz: int = 50,
                        baro_hz: int = 50, gps_hz: int = 5, seed: int = 0) -> dict:
    """Write the synthetic log; returns {message: record count}."""
    rng = np.random.default_rng(seed)
    dur_s = minutes * 60.0
    t0_us = 30_000_000
    head = [_fmt_record(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"),
            _fmt_record(118, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds")]
    for name, (tid, fmt, cols, units) in _MSGS.items():
        head.append(_fmt_record(tid, name, fmt, cols))
        head.append(struct.pack("<BBBQB16s16s", 0xA3, 0x95, 118, t0_us, tid, units.encode(),
                                b"F" + b"-" * (len(fmt) - 1)))
    tables, times = [], []
    counts = {}
    for name, hz in (("IMU", imu_hz), ("ATT", att_hz), ("BARO", baro_hz), ("GPS", gps_hz)):
        tid, fmt, cols, _ = _MSGS[name]
        n = int(dur_s * hz)
        counts[name] = n
        a = np.zeros(n, _dtype(fmt))
        a["h1"], a["h2"], a["t"] = 0xA3, 0x95, tid
        t = t0_us + (np.arange(n) * (1e6 / hz)).astype(np.uint64) + \
            rng.integers(0, 200, n).astype(np.uint64)
        a["f0"] = t
        tt = (t - t0_us) / 1e6
        alt = 50.0 * (1 - np.cos(2 * np.pi * tt / 600.0))
        if name == "IMU":
            for k in (2, 3, 4):
                a[f"f{k}"] = rng.normal(0, 0.01, n)
            a["f5"] = rng.normal(0, 0.05, n)
            a["f6"] = rng.normal(0, 0.05, n)
            a["f7"] = -9.80665 + rng.normal(0, 0.05, n)
            a["f10"] = 45.0
        elif name == "ATT":
            a["f2"] = rng.normal(0, 1, n)
            a["f4"] = rng.normal(0, 1, n)
            a["f6"] = 90.0
        elif name == "BARO":
            a["f2"] = alt + rng.normal(0, 0.2, n)
            a["f3"] = 584.0 + a["f2"]
            a["f4"] = 101325.0 * (1 - 2.25577e-5 * a["f2"]) ** 5.25588
            a["f5"] = 2500
            a["f10"] = 1
        else:
            a["f2"] = 3
            a["f5"] = 12
            a["f7"] = -353632621
            a["f8"] = 1491652374
            a["f9"] = ((584.0 + alt) * 100).astype(np.int32)
            a["f12"] = -np.gradient(alt, tt)
        tables.append(a)
        times.append(t)
    # interleave all records in time order
    order_t = np.concatenate(times)
    which = np.concatenate([np.full(len(t), k, np.int8) for k, t in enumerate(times)])
    index = np.concatenate([np.arange(len(t)) for t in times])
    order = np.argsort(order_t, kind="stable")
    lens = np.array([tab.dtype.itemsize for tab in tables])
    rec_len = lens[which[order]]
    body = sum(len(h) for h in head)
    offs = np.empty(len(order), np.int64)
    offs[0] = body
    np.cumsum(rec_len[:-1], out=offs[1:])
    offs[1:] += body
    total = int(offs[-1] + rec_len[-1])
    out = np.empty(total, np.uint8)
    out[:body] = np.frombuffer(b"".join(head), np.uint8)
    pos_of = np.empty(len(order), np.int64)
    pos_of[order] = offs                         # file offset of each (type, index) record
    start = 0
    for k, tab in enumerate(tables):
        o = pos_of[start:start + len(tab)]
        start += len(tab)
        raw = tab.view(np.uint8).reshape(len(tab), -1)
        step = 100_000
        for i in range(0, len(tab), step):
            idx = o[i:i + step, None] + np.arange(raw.shape[1])
            out[idx] = raw[i:i + step]
    out.tofile(path)
    return counts


def time_ours(path, repeat: int = 5) -> tuple[float, float, dict]:
    """Best of ``repeat`` (wall, CPU) times of read_dataflash for the fusion kinds, in this
    process after a first read (no imports, warm memory: see ``--processes`` for users')."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from baroins_cli.io.common import ReadOptions
    from baroins_cli.io.dataflash import read_dataflash
    opt = ReadOptions(kinds=("imu", "attitude", "baro", "ref"))
    read_dataflash(path, opt)                     # imports; numba too on a damaged log
    best = cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fs = read_dataflash(path, opt)
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    n = {"IMU": len(fs.get("imu")), "ATT": len(fs.get("attitude")),
         "BARO": len(fs.get("baro")), "GPS": len(fs.get("ref"))}
    return best, cpu, n


def time_pymavlink(path, types=("IMU", "ATT", "BARO", "GPS")) -> tuple[float, float, dict]:
    """(wall, CPU) time of pymavlink DFReader_binary + recv_match(type=types) until None."""
    from pymavlink import DFReader
    t0, c0 = time.perf_counter(), time.process_time()
    r = DFReader.DFReader_binary(str(path))
    n: dict = {}
    while True:
        m = r.recv_match(type=list(types))
        if m is None:
            break
        k = m.get_type()
        n[k] = n.get(k, 0) + 1
    return time.perf_counter() - t0, time.process_time() - c0, n


OURS_PROCESS = """
import sys
sys.path.insert(0, {repo!r})
from baroins_cli.io import read_log
from baroins_cli.io.common import ReadOptions
read_log({p!r}, ReadOptions(kinds=("imu", "attitude", "baro", "ref")))
"""

PYMAVLINK_PROCESS = """
from pymavlink import DFReader
r = DFReader.DFReader_binary({p!r}, zero_time_base=False)
while r.recv_match(type=["IMU", "ATT", "BARO", "GPS"]) is not None:
    pass
"""


def time_process(code: str) -> tuple[float, float]:
    """(wall, CPU = user + sys) seconds of ``python -c code`` in a fresh process."""
    t0 = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - t0
    if status != 0:
        raise RuntimeError(f"benchmark process failed ({status}): {code}")
    return wall, usage.ru_utime + usage.ru_stime


def compare_processes(path, n: int, pymavlink: bool = True) -> dict:
    """Medians over ``n`` interleaved whole-process runs: {name: (wall_s, cpu_s)}."""
    import compileall

    repo = str(Path(__file__).resolve().parents[1])
    compileall.compile_dir(str(Path(repo) / "baroins_cli"), quiet=1)
    codes = {"ours": OURS_PROCESS.format(repo=repo, p=str(path))}
    if pymavlink:
        codes["pymavlink"] = PYMAVLINK_PROCESS.format(p=str(path))
    runs: dict = {k: [] for k in codes}
    for _ in range(n):
        for k, code in codes.items():
            runs[k].append(time_process(code))
    return {k: (statistics.median(w for w, _ in r), statistics.median(c for _, c in r))
            for k, r in runs.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--out", default="/tmp/baroins_bench_dataflash.bin")
    ap.add_argument("--no-pymavlink", action="store_true")
    ap.add_argument("--log", help="time this log instead of writing one")
    ap.add_argument("--processes", type=int, default=0,
                    help="time N whole processes of each, interleaved (medians)")
    a = ap.parse_args(argv)
    if a.processes:
        path = a.log or a.out
        if not a.log:
            write_benchmark_log(path, a.minutes)
        res = compare_processes(path, a.processes, not a.no_pymavlink)
        for k, (w, c) in res.items():
            print(f"{k:10s} whole process, median of {a.processes}: wall {w:.3f} s, CPU {c:.3f} s")
        if "pymavlink" in res:
            (wo, co), (wp, cp) = res["ours"], res["pymavlink"]
            print(f"speed-up: wall {wp / wo:.1f}x, CPU {cp / co:.1f}x")
        return 0
    t0 = time.perf_counter()
    counts = write_benchmark_log(a.out, a.minutes)
    print(f"wrote {a.out}: {os.path.getsize(a.out) / 1e6:.1f} MB, {counts} "
          f"in {time.perf_counter() - t0:.1f} s")
    t_ours, c_ours, n_ours = time_ours(a.out)
    print(f"baroins read_dataflash (imu, attitude, baro, ref): wall {t_ours:.3f} s, "
          f"CPU {c_ours:.3f} s  {n_ours}")
    assert n_ours == counts, (n_ours, counts)
    if not a.no_pymavlink:
        t_pym, c_pym, n_pym = time_pymavlink(a.out)
        print(f"pymavlink DFReader_binary + recv_match: wall {t_pym:.2f} s, CPU {c_pym:.2f} s"
              f"  {n_pym}")
        assert n_pym == counts, (n_pym, counts)
        print(f"speed-up: wall {t_pym / t_ours:.0f}x, CPU {c_pym / c_ours:.0f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
