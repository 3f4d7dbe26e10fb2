"""DataFlash reader: pymavlink-identical decoding, streams per firmware era, damage, fuzz.

The second implementation every number is checked against is pymavlink's
``DFReader_binary`` read sequentially with ``recv_msg`` (what MANIFEST.md measured).
"""
from __future__ import annotations

import io
import math
import os
import struct
from contextlib import contextmanager

import numpy as np
import pytest

from baroins_cli.errors import InputError
from baroins_cli.io import read_log
from baroins_cli.io.common import ReadOptions, pressure_to_alt_m
from baroins_cli.io.dataflash import read_dataflash, time_ok
from baroins_cli.io.dfscan import DataFlashLog
from fuzzing import mutated_reads

CLEAN = {
    "ap_copter33dev_2014_pxf_gpsflight_218.BIN",
    "ap_copter344rc1_pixhawk_nkf1_log0036.bin",
    "ap_copter367_chibios_dualbaro_log0041.bin",
    "ap_plane312beta_2014_pxf_nobaro_329.BIN",
    "sitl_plane47dev_simtruth_climb70m_00000012.BIN",
    "sitl_copter47dev_simtruth_climb9m_00000009.BIN",
}
DAMAGED = "damaged_sitl_copter463_junkblocks_00000001.BIN"
ALL_BIN = sorted(CLEAN) + [DAMAGED]

# message types the reader decodes (compared field by field with pymavlink)
USED = ["IMU", "IMU2", "IMU3", "ACC", "ATT", "BARO", "BAR2", "BAR3", "GPS", "GPS2", "SIM",
        "SIM2", "EKF1", "XKF1", "XKF6", "NKF1", "NKF6", "XKF4", "NKF4", "CTUN", "MSG", "VER",
        "PARM", "FMTU", "MOTB", "ARSP", "XKF2", "NKF2", "EKF2", "EV", "ARM", "RFND"]

# kind -> instances expected, per log (MANIFEST.md; log0041 also logs a third baro BAR3)
#: the physics terms' inputs and the state each log gives (io/dataflash_extra.py), checked by
#: hand against the messages (CTUN/MOTB thrust, ARSP, XKF1/NKF1/EKF1 velocities, XKF2/NKF2/EKF2
#: wind, EV/ARM state, RFND)
_MC = {"velocity": [0], "wind": [0], "state": [0]}
PHYSICS_KINDS = ("mocap", "range", "thrust", "airspeed", "velocity", "wind", "state")
EXPECTED_SOURCES = {
    "ap_copter33dev_2014_pxf_gpsflight_218.BIN":
        {"imu": [0], "attitude": [0], "baro": [0], "ref": [0], "onboard": [0], "thrust": [1],
         **_MC},
    "ap_copter344rc1_pixhawk_nkf1_log0036.bin":
        {"imu": [0, 1], "attitude": [0], "baro": [0], "ref": [0], "onboard": [0, 1],
         "thrust": [1], **_MC},
    "ap_copter367_chibios_dualbaro_log0041.bin":
        {"imu": [0, 1, 2], "attitude": [0], "baro": [0, 1, 2], "ref": [0], "onboard": [0, 1],
         "thrust": [1], **_MC},
    "ap_plane312beta_2014_pxf_nobaro_329.BIN":
        {"imu": [0], "attitude": [0], "ref": [0], "onboard": [0], "velocity": [0], "wind": [0]},
    "sitl_plane47dev_simtruth_climb70m_00000012.BIN":
        {"imu": [0, 1], "attitude": [0], "baro": [0, 1], "ref": [0], "truth": [0, 1],
         "onboard": [0, 1, 10, 11], "thrust": [1], "airspeed": [0], "velocity": [0],
         "wind": [0]},
    "sitl_copter47dev_simtruth_climb9m_00000009.BIN":
        {"imu": [0, 1], "attitude": [0], "baro": [0, 1], "ref": [0], "truth": [0, 1],
         "onboard": [0, 1], "range": [0], "thrust": [0, 1], **_MC},
    DAMAGED:
        {"imu": [0, 1], "attitude": [0], "baro": [0, 1], "ref": [0], "truth": [0, 1],
         "onboard": [0, 1], "thrust": [0, 1], **_MC},
}
# (IMU rate Hz, BARO rate Hz or None, baro alt range from MANIFEST)
RATES = {
    "ap_copter33dev_2014_pxf_gpsflight_218.BIN": (50, 10, (-0.4, 14.6)),
    "ap_copter344rc1_pixhawk_nkf1_log0036.bin": (25, 10, (0.9, 14.6)),
    "ap_copter367_chibios_dualbaro_log0041.bin": (25, 10, (0.0, 30.0)),
    "ap_plane312beta_2014_pxf_nobaro_329.BIN": (10, None, None),
    "sitl_plane47dev_simtruth_climb70m_00000012.BIN": (50, 10, (0.0, 70.0)),
    "sitl_copter47dev_simtruth_climb9m_00000009.BIN": (25, 10, (0.0, 8.7)),
}


@contextmanager
def quiet_fd2():
    """pymavlink's Cython indexer writes to the C-level stderr: silence fd 2 itself."""
    saved = os.dup(2)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


_PYM_CACHE: dict = {}


def pymavlink_read(path):
    """Sequential pymavlink read: (count per type, {type: list of element dicts})."""
    key = str(path)
    if key in _PYM_CACHE:
        return _PYM_CACHE[key]
    from pymavlink import DFReader
    import contextlib
    counts: dict = {}
    rows: dict = {}
    with quiet_fd2(), contextlib.redirect_stdout(io.StringIO()):
        r = DFReader.DFReader_binary(str(path))
        while True:
            m = r.recv_msg()
            if m is None:
                break
            t = m.get_type()
            counts[t] = counts.get(t, 0) + 1
            if t in USED:
                row = {c: getattr(m, c) for c in m.fmt.columns if c}
                row["_offset"] = r.offset - m.fmt.len        # where the record started
                rows.setdefault(t, []).append(row)
        r.close()
    _PYM_CACHE[key] = (counts, rows)
    return counts, rows


_OURS: dict = {}


def ours(path):
    key = str(path)
    if key not in _OURS:
        _OURS[key] = read_dataflash(path)
    return _OURS[key]


def _bin(real_logs, name):
    p = real_logs / "bin" / name
    if not p.exists():
        pytest.skip(f"{name} not in the dev set")
    return p


# ----------------------------------------------------------------------------------------
# decoding identical to pymavlink
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(CLEAN))
def test_record_counts_equal_pymavlink(real_logs, name):
    path = _bin(real_logs, name)
    counts, _ = pymavlink_read(path)
    log = DataFlashLog(np.fromfile(path, np.uint8))
    mine = {n: log.count(n) for n in log.names() if log.count(n)}
    assert mine == counts
    assert log.bytes_skipped == 0


@pytest.mark.parametrize("name", sorted(CLEAN))
def test_fields_identical_to_pymavlink(real_logs, name):
    path = _bin(real_logs, name)
    _, rows = pymavlink_read(path)
    log = DataFlashLog(np.fromfile(path, np.uint8))
    checked = 0
    for t, recs in rows.items():
        tab = log.decode(t)
        assert len(tab["_offset"]) == len(recs), t
        assert np.array_equal(tab["_offset"], [r["_offset"] for r in recs]), t
        for col in recs[0]:
            if col == "_offset":
                continue
            theirs = [r[col] for r in recs]
            mine = tab[col]
            if isinstance(theirs[0], str):
                assert list(mine) == theirs, (t, col)
            elif hasattr(theirs[0], "tolist"):          # 'a' arrays
                assert np.array_equal(np.asarray(mine), np.array([list(x) for x in theirs]))
            else:
                a = np.asarray(theirs, dtype=np.float64 if isinstance(theirs[0], float)
                               else np.int64)
                b = np.asarray(mine).astype(a.dtype)
                # bit-equal floats (NaN == NaN), exact ints
                assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (t, col)
            checked += 1
    assert checked > 30


@pytest.mark.parametrize("name", ALL_BIN)
def test_fast_blocks_equal_exact_decode(real_logs, name):
    """The compiled float path the streams use gives the exact decoder's values."""
    log = DataFlashLog(np.fromfile(_bin(real_logs, name), np.uint8))
    n = 0
    for t in USED:
        cols = log.numeric_columns(t)
        if not cols:
            continue
        exact = log.decode(t, cols)
        (key, blk, offs), = log.blocks(t, cols)
        assert key is None and np.array_equal(offs, exact["_offset"])
        for j, c in enumerate(cols):
            assert np.array_equal(blk[j], np.asarray(exact[c], dtype=np.float64),
                                  equal_nan=True), (t, c)
            n += 1
        inst = log.format(t).instance_field
        if inst:
            parts = log.blocks(t, cols, split=inst)
            iv = np.asarray(exact[inst])
            assert sorted(k for k, _, _ in parts) == sorted(set(iv.tolist()))
            for k, b, o in parts:
                assert np.array_equal(o, exact["_offset"][iv == k])
    assert n > 20


@pytest.mark.parametrize("name", ALL_BIN)
def test_compiled_and_numpy_paths_agree(real_logs, name):
    """numba kernels (big logs) and the numpy/pure-Python path (small logs) are identical."""
    data = np.fromfile(_bin(real_logs, name), np.uint8)
    a, b = DataFlashLog(data, fast=False), DataFlashLog(data, fast=True)
    assert not a.fast and b.fast
    assert np.array_equal(a.offsets, b.offsets) and np.array_equal(a.types, b.types)
    assert (a.bytes_skipped, a.tail_bytes) == (b.bytes_skipped, b.tail_bytes)
    for t in ("IMU", "IMU2", "BARO", "GPS", "ATT", "XKF1", "NKF1", "SIM2"):
        cols = a.numeric_columns(t)
        if not cols:
            continue
        split = a.format(t).instance_field
        pa, pb = a.blocks(t, cols, split=split), b.blocks(t, cols, split=split)
        assert [k for k, _, _ in pa] == [k for k, _, _ in pb]
        for (_, x, ox), (_, y, oy) in zip(pa, pb):
            assert np.array_equal(x, y, equal_nan=True) and np.array_equal(ox, oy)
    t = np.sort(np.random.default_rng(0).uniform(0, 100, 500))
    t[[10, 200]] = [1e7, -5.0]
    from baroins_cli.io.dfscan import _time_ok_np, numba_kernels
    assert np.array_equal(_time_ok_np(t, 2.0, 3600.0), numba_kernels()["time_ok"](t, 2.0, 3600.0))


def test_scaling_chars_like_pymavlink():
    """c/C/e/E/L are divided by 1/mult like pymavlink (L: by 9999999.999999998)."""
    fmts = "QcCeELMh"
    body = struct.pack("<QhHiIibh", 5, -12345, 54321, -7654321, 4000000000, -353632621, -3, 7)
    data = (_fmt(0x81, "TST", fmts, "TimeUS,A,B,C,D,E,F,G") + _rec(0x81, fmts, body=body))
    log = DataFlashLog(np.frombuffer(data, np.uint8))
    tab = log.decode("TST")
    assert tab["A"][0] == -12345 / 100.0 and tab["B"][0] == 54321 / 100.0
    assert tab["C"][0] == -7654321 / 100.0 and tab["D"][0] == 4000000000 / 100.0
    assert tab["E"][0] == -353632621 / (1 / 1e-7)
    assert tab["F"][0] == -3 and tab["G"][0] == 7


# ----------------------------------------------------------------------------------------
# streams
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ALL_BIN)
def test_sources_found(real_logs, name):
    fs = ours(_bin(real_logs, name))
    found = {k: sorted(s.instance for s in fs.all(k)) for k in fs.kinds()}
    assert found == EXPECTED_SOURCES[name]
    for s in fs.streams:
        t = s.t_s
        assert np.all(np.diff(t) >= 0), s.origin
        assert list(s.data.columns)[0] == "t_s"
    assert set(fs.primary) == set(found)


def _pym_stream_count(rows, counts, msg, inst_col=None, inst=None, gps=False):
    recs = rows.get(msg, [])
    if inst_col is not None:
        recs = [r for r in recs if r[inst_col] == inst]
    if gps:
        recs = [r for r in recs if r["Status"] >= 3]
    return len(recs)


@pytest.mark.parametrize("name", sorted(CLEAN))
def test_sample_counts_equal_pymavlink(real_logs, name):
    path = _bin(real_logs, name)
    counts, rows = pymavlink_read(path)
    fs = ours(path)
    assert fs.damage.bytes_skipped == 0 and fs.damage.records_rejected == 0
    for s in fs.streams:
        if s.kind in PHYSICS_KINDS:      # test_physics_streams_equal_pymavlink (their own names)
            continue
        msg, _, rest = s.origin.partition("[")
        inst = int(rest[:-1]) if rest else None
        col = None
        if inst is not None:
            col = "C" if msg.endswith("KF1") else "I"
        want = _pym_stream_count(rows, counts, msg, col, inst, gps=(s.kind == "ref"))
        assert len(s) == want, s.origin


def _pym_time(row):
    return row["TimeUS"] * 1e-6 if "TimeUS" in row else row["TimeMS"] * 1e-3


@pytest.mark.parametrize("name", sorted(CLEAN))
def test_physics_streams_equal_pymavlink(real_logs, name):
    """thrust, airspeed, velocity, wind, rangefinder and state against pymavlink's records
    (a second reader), with the conversions of io/dataflash_extra.py done here by hand."""
    path = _bin(real_logs, name)
    _, rows = pymavlink_read(path)
    fs = ours(path)
    checked = 0
    for s in fs.streams:
        if s.kind not in PHYSICS_KINDS:
            continue
        msg = s.origin.split(".")[0].split("[")[0].split(" ")[0]
        recs = rows.get(msg, [])
        if s.kind in ("velocity", "wind"):
            recs = [r for r in recs if r.get("C", 0) == 0]
            cols = (("vn_mps", "VN"), ("ve_mps", "VE"), ("vd_mps", "VD")) if s.kind == "velocity" \
                else (("wn_mps", "VWN"), ("we_mps", "VWE"))
        elif s.kind == "thrust" and msg in ("MOTB", "CTUN"):
            col = s.origin.split(".")[1]
            top = max(abs(r[col]) for r in recs)
            scale = 1.0 if top <= 1.5 else (0.01 if top <= 110 else 0.001)
            for r in recs:
                r["_thr"] = r[col] * scale
            cols = (("thrust_norm", "_thr"),)
        elif s.kind == "airspeed":
            recs = [r for r in recs if r.get("U", 1) > 0 and r.get("I", 0) == s.instance]
            cols = (("airspeed_mps", "Airspeed"),)
        elif s.kind == "range":
            recs = [r for r in recs if r.get("Instance", 0) == s.instance]
            cols = (("dist_m", "Dist"),)
        elif s.kind == "state":
            # a second implementation of the event rules: ARMED/AUTO_ARMED 10/15, DISARMED 11,
            # ARM.ArmState (100 + state); each holds until the next
            timed = "TimeUS" in (rows.get("EV") or [{}])[0]
            ev = [(r.get("TimeUS", 0) * 1e-6, r["Id"]) for r in rows.get("EV", [])]
            ev += [(r["TimeUS"] * 1e-6, 100 + int(r["ArmState"] > 0)) for r in rows.get("ARM", [])]
            ev = [(t, 1.0 if i in (10, 15, 101) else 0.0) for t, i in
                  sorted(ev, key=lambda x: x[0]) if i in (10, 11, 15, 100, 101)]
            got = s.column("armed")
            if timed:
                for t, a in ev:
                    k = np.searchsorted(s.t_s, t, side="right") - 1
                    if k + 1 < len(s.t_s) and s.t_s[k + 1] == t:
                        continue
                    assert got[k] == a, (s.origin, t)
                lead = s.t_s[0] < ev[0][0] - 1e-9
                assert not lead or got[0] == 1.0 - ev[0][1]    # before: its opposite
            else:
                seq = [a for _, a in ev]
                seq = [a for j, a in enumerate(seq) if j == 0 or a != seq[j - 1]]
                mine = [a for j, a in enumerate(got) if j == 0 or a != got[j - 1]]
                assert mine[-len(seq):] == seq
            checked += 1
            continue
        else:
            continue
        assert len(s) == len(recs), s.origin
        t = np.array([_pym_time(r) for r in recs])
        np.testing.assert_allclose(s.t_s, t, rtol=0, atol=1e-9)
        for ours_col, col in cols:
            np.testing.assert_allclose(s.column(ours_col), [r[col] for r in recs], rtol=1e-12,
                                       atol=1e-9, err_msg=s.origin)
        checked += 1
    assert checked >= (1 if "329" in name else 3)


@pytest.mark.parametrize("name", sorted(CLEAN))
def test_rates_and_ranges(real_logs, name):
    fs = ours(_bin(real_logs, name))
    imu_hz, baro_hz, baro_range = RATES[name]
    for s in fs.all("imu"):
        assert s.rate_hz == pytest.approx(imu_hz, rel=0.03), s.origin
        d = s.data
        n0 = max(5, min(50, len(d) // 50))
        f = np.sqrt(d.acc_x_mps2[:n0] ** 2 + d.acc_y_mps2[:n0] ** 2 + d.acc_z_mps2[:n0] ** 2)
        # 329.BIN: the PXF's accelerometer reads 10.37 m/s^2 at rest (uncalibrated scale)
        tol = 0.65 if "329" in name else 0.3
        assert float(np.median(f)) == pytest.approx(9.8, abs=tol), s.origin
        assert float(np.median(d.acc_z_mps2[:n0])) < -9.0      # FRD: -g on z at rest
    if baro_hz is None:
        assert fs.all("baro") == []
    for s in fs.all("baro"):
        assert s.rate_hz == pytest.approx(baro_hz, rel=0.03)
        lo, hi = baro_range
        a = s.data.alt_m
        assert lo - 1.5 < a.min() < lo + 1.5 and hi - 1.5 < a.max() < hi + 1.5, s.origin
        p = s.data.pressure_pa
        assert 85_000 < p.median() < 102_000
        # the logged altitude and the ISA altitude from the logged pressure agree (< 1.5 m)
        isa = pressure_to_alt_m(p.to_numpy(), float(p.iloc[:10].median()))
        drift = (a.to_numpy() - a.iloc[:10].median()) - isa
        # (ArduPilot's altitude is temperature-corrected: allow 8 % of the climb)
        assert np.nanmax(np.abs(drift)) < 0.5 + 0.08 * (hi - lo)
    att = fs.get("attitude")
    assert np.abs(att.data[["roll_rad", "pitch_rad"]].to_numpy()).max() < np.pi
    for s in fs.all("ref"):
        assert s.rate_hz == pytest.approx(5, rel=0.15)
        assert (s.data.fix >= 3).all()
        # vz_mps is up-positive: it follows the GPS altitude change
        t, a, v = s.t_s, s.data.alt_m.to_numpy(), s.data.vz_mps.to_numpy()
        assert np.corrcoef(np.gradient(a, t), v)[0, 1] > 0.7


def test_gps_clock_2014(real_logs):
    """2014 logs: GPS.TimeMS is GPS time of week (~4.7e8 ms); the reader uses GPS.T."""
    for name in ("ap_copter33dev_2014_pxf_gpsflight_218.BIN",
                 "ap_plane312beta_2014_pxf_nobaro_329.BIN"):
        fs = ours(_bin(real_logs, name))
        g, imu = fs.get("ref").t_s, fs.get("imu").t_s
        assert g[0] < 1000 and g[-1] < 1000
        overlap = min(g[-1], imu[-1]) - max(g[0], imu[0])
        assert overlap > 0.95 * (g[-1] - g[0])
        assert any("GPS.T" in n for n in fs.get("ref").notes)
    _, rows = pymavlink_read(_bin(real_logs, "ap_copter33dev_2014_pxf_gpsflight_218.BIN"))
    assert rows["GPS"][0]["TimeMS"] > 1e8          # the pitfall is real


def test_truth_streams_sitl(real_logs):
    fs = ours(_bin(real_logs, "sitl_plane47dev_simtruth_climb70m_00000012.BIN"))
    sim, sim2 = fs.get("truth", 0), fs.get("truth", 1)
    assert sim.origin == "SIM" and sim2.origin == "SIM2"
    assert sim.data.alt_m.iloc[0] == pytest.approx(584.1, abs=0.05)
    assert sim.data.alt_m.max() == pytest.approx(654.0, abs=0.05)
    assert sim.rate_hz == pytest.approx(25, rel=0.03)
    assert sim2.rate_hz == pytest.approx(50, rel=0.03)
    assert -sim2.data.alt_m.min() == pytest.approx(-0.1, abs=0.05)
    assert sim2.data.alt_m.max() == pytest.approx(70.0, abs=0.1)
    # SIM (AMSL) and SIM2 (relative) differ by a constant datum
    d = np.interp(sim2.t_s, sim.t_s, sim.data.alt_m) - sim2.data.alt_m
    assert np.ptp(d[10:-10]) < 0.5
    assert np.abs(sim.data.roll_rad).max() < np.pi
    # vz from SIM2.VD is up-positive (climb)
    assert np.corrcoef(np.gradient(sim2.data.alt_m, sim2.t_s), sim2.data.vz_mps)[0, 1] > 0.9
    assert fs.meta["sitl"] and fs.meta["vehicle"] == "plane"
    assert fs.meta["firmware"] == "ArduPlane V4.7.0-dev (1a102416)"
    assert fs.meta["ekf"] == "EKF3"
    fs2 = ours(_bin(real_logs, "sitl_copter47dev_simtruth_climb9m_00000009.BIN"))
    sim = fs2.get("truth", 0)
    assert sim.data.alt_m.iloc[0] == pytest.approx(584.2, abs=0.05)
    assert sim.data.alt_m.max() == pytest.approx(592.7, abs=0.05)
    assert fs2.get("truth", 1).rate_hz == pytest.approx(333, rel=0.03)


def test_gap_log0041(real_logs):
    fs = ours(_bin(real_logs, "ap_copter367_chibios_dualbaro_log0041.bin"))
    for kind in ("imu", "baro"):
        for s in fs.all(kind):
            dt = np.diff(s.t_s)
            assert dt.max() == pytest.approx(21.3, abs=0.2), s.origin
            assert (dt > 1.0).sum() == 1
    assert fs.damage.tail_bytes == 23 and fs.damage.bytes_skipped == 0
    assert fs.meta["board"] == "fmuv3"


def test_no_baro_plane(real_logs):
    fs = ours(_bin(real_logs, "ap_plane312beta_2014_pxf_nobaro_329.BIN"))
    assert fs.get("baro") is None
    assert fs.meta["vehicle"] == "plane" and fs.damage.tail_bytes == 7
    ref = fs.get("ref")
    assert 505 < ref.data.alt_m.min() and ref.data.alt_m.max() < 545    # no-fix zeros gone
    assert fs.get("onboard").data.alt_m.max() == pytest.approx(34, abs=1.0)


def test_meta_and_latlon(real_logs):
    fs = ours(_bin(real_logs, "ap_copter33dev_2014_pxf_gpsflight_218.BIN"))
    assert fs.meta["firmware"] == "ArduCopter V3.3-dev (834f90e8)"
    assert fs.meta["vehicle"] == "copter"
    assert 42 < fs.meta["lat_deg"] < 43.5
    fs = ours(_bin(real_logs, "ap_copter344rc1_pixhawk_nkf1_log0036.bin"))
    assert fs.meta["board"] == "PX4v2" and fs.meta["params"]["AHRS_EKF_TYPE"] == 2


def test_kinds_option_and_read_log(real_logs):
    path = _bin(real_logs, "sitl_copter47dev_simtruth_climb9m_00000009.BIN")
    fs = read_log(path, ReadOptions(kinds=("imu", "baro")))
    assert fs.kinds() == ["imu", "baro"] and fs.path == str(path)
    assert "lat_deg" in fs.meta
    full = ours(path)
    assert fs.get("baro", 1).data.equals(full.get("baro", 1).data)
    with open(path, "rb") as f:                       # binary file object
        fs3 = read_dataflash(io.BytesIO(f.read()))
    assert fs3.get("imu", 1).data.equals(full.get("imu", 1).data)


# ----------------------------------------------------------------------------------------
# the damaged log
# ----------------------------------------------------------------------------------------

def test_damaged_log_read_in_part(real_logs, capfd):
    path = _bin(real_logs, DAMAGED)
    fs = read_dataflash(path)
    out, err = capfd.readouterr()
    assert out == "" and err == ""                 # the reader never prints
    d = fs.damage
    # 64 leading junk bytes + 30 116 inserted (MANIFEST); split records are skipped too
    assert 30_180 <= d.bytes_skipped < 3 * 30_180
    # at most about one split record per junk insertion (739); 467 in this file (a split
    # record is only counted when its header is one of a type with a known length)
    assert 300 <= d.records_bad <= 800
    assert not d.clean
    counts, rows = pymavlink_read(path)
    # pymavlink reads 497 BARO, 1250 IMU, 125 GPS (garbage included); we keep most of them
    for kind, msg, lo in (("baro", "BARO", 0.95), ("imu", "IMU", 0.95), ("ref", "GPS", 0.95)):
        n = sum(len(s) for s in fs.all(kind))
        assert lo * counts[msg] <= n <= counts[msg], kind
    # pymavlink passes garbage (IMU AccZ 5e14, phantom instances); we do not
    assert max(abs(r["AccZ"]) for r in rows["IMU"]) > 1e6
    assert {r["I"] for r in rows["BARO"]} - {0, 1}
    for s in fs.all("imu"):
        a = s.data[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()
        assert np.abs(a).max() < 20 and np.median(a[:, 2]) == pytest.approx(-9.8, abs=0.2)
    for s in fs.all("baro"):
        assert np.abs(s.data.alt_m).max() < 5
    assert np.ptp(fs.get("ref").data.alt_m) < 5
    assert np.abs(fs.get("truth", 1).data.alt_m).max() < 5
    for s in fs.streams:
        assert 35 < s.t_s[0] and s.t_s[-1] < 70, s.origin          # no 5e12 s jumps
    assert fs.meta["firmware"].startswith("ArduCopter V4.6.3")


def test_damaged_log_records_identical_to_pymavlink_where_both_read(real_logs):
    """Every record we kept is one pymavlink also read at that offset, with equal values."""
    path = _bin(real_logs, DAMAGED)
    _, rows = pymavlink_read(path)
    log = DataFlashLog(np.fromfile(path, np.uint8))
    for t in ("IMU", "BARO", "GPS", "ATT", "SIM", "SIM2", "XKF1"):
        cols = log.numeric_columns(t)
        mine = log.decode(t, cols)
        theirs = {r["_offset"]: r for r in rows[t]}
        common = [i for i, o in enumerate(mine["_offset"].tolist()) if o in theirs]
        assert len(common) == len(mine["_offset"]), t          # a subset of pymavlink's
        for c in cols:
            a = np.asarray(mine[c], dtype=float)[common]
            b = np.array([theirs[o][c] for o in mine["_offset"][common].tolist()], dtype=float)
            assert np.array_equal(a, b, equal_nan=True), (t, c)


def test_detect_and_read_log_damaged(real_logs):
    fs = read_log(_bin(real_logs, DAMAGED))
    assert fs.format == "dataflash" and fs.get("baro") is not None


# ----------------------------------------------------------------------------------------
# a tiny writer for synthetic logs
# ----------------------------------------------------------------------------------------

def _struct(fmt: str) -> str:
    from pymavlink.DFReader import FORMAT_TO_STRUCT
    return "<" + "".join(FORMAT_TO_STRUCT[c][0] for c in fmt)


def _fmt(tid: int, name: str, fmt: str, cols: str, length: int | None = None) -> bytes:
    if length is None:
        length = 3 + struct.calcsize(_struct(fmt))
    return struct.pack("<BBBBB4s16s64s", 0xA3, 0x95, 0x80, tid, length, name.encode(),
                       fmt.encode(), cols.encode())


def _rec(tid: int, fmt: str, *values, body: bytes | None = None) -> bytes:
    if body is None:
        body = struct.pack(_struct(fmt), *values)
    return bytes([0xA3, 0x95, tid]) + body


IMU_F = "QBffffff"
BARO_F = "QBffc"
GPS_F = "QBBBLLff"
ATT_F = "Qccc"


def small_log(seconds: float = 4.0, seed: int = 0, *, imu=True, baro=True,
              baro_fields="Alt,Press") -> bytes:
    """FMT + FMTU + IMU (I, 50 Hz x2) + BARO (I, 10 Hz) + ATT 10 Hz + GPS 5 Hz + MSG."""
    rng = np.random.default_rng(seed)
    out = [_fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"),
           _fmt(0x81, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds"),
           _fmt(0x82, "MSG", "QZ", "TimeUS,Message")]
    if imu:
        out.append(_fmt(0x83, "IMU", IMU_F, "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"))
        out.append(_rec(0x81, "QBNN", 0, 0x83, b"s#EEEooo", b"F-------"))
    if baro:
        cols = "TimeUS,I," + baro_fields + ",Temp"
        out.append(_fmt(0x84, "BARO", BARO_F, cols))
        out.append(_rec(0x81, "QBNN", 0, 0x84, b"s#mPO", b"F----"))
    out.append(_fmt(0x85, "ATT", ATT_F, "TimeUS,Roll,Pitch,Yaw"))
    out.append(_fmt(0x86, "GPS", GPS_F, "TimeUS,I,Status,NSats,Lat,Lng,Alt,VZ"))
    out.append(_rec(0x81, "QBNN", 0, 0x86, b"s#---DUmn", b"F---GG--"))
    out.append(_rec(0x82, "QZ", 1000, b"ArduCopter V4.5.0 (deadbeef)"))
    t0 = 1_000_000
    for k in range(int(seconds * 50)):
        t = t0 + k * 20_000
        if imu:
            for i in (0, 1):
                out.append(_rec(0x83, IMU_F, t + i, i, *rng.normal(0, 0.01, 3),
                                *(np.array([0, 0, -9.80665]) + rng.normal(0, 0.05, 3))))
        if k % 5 == 0:
            alt = 0.01 * k + rng.normal(0, 0.1)
            if baro:
                out.append(_rec(0x84, BARO_F, t + 5, 0, alt, 101325.0 - 12.0 * alt, 2500))
            out.append(_rec(0x85, ATT_F, t + 7, 100, -50, 9000))
        if k % 10 == 0:
            out.append(_rec(0x86, GPS_F, t + 9, 0, 3 if k else 1, 12, -353632621, 1491652374,
                            584.0 + 0.01 * k, -0.5))
    return b"".join(out)


def test_small_log_roundtrip():
    data = small_log()
    fs = read_dataflash(io.BytesIO(data))
    assert fs.damage.clean and fs.damage.tail_bytes == 0
    assert [(s.kind, s.instance) for s in fs.streams] == [
        ("imu", 0), ("imu", 1), ("attitude", 0), ("baro", 0), ("ref", 0)]
    imu = fs.get("imu", 1)
    assert len(imu) == 200 and imu.t_s[0] == pytest.approx(1.000001)
    assert imu.rate_hz == pytest.approx(50)
    assert fs.get("attitude").data.yaw_rad.iloc[0] == pytest.approx(math.radians(90))
    assert fs.get("attitude").data.roll_rad.iloc[0] == pytest.approx(math.radians(1))
    ref = fs.get("ref")
    assert len(ref) == 19 and (ref.data.fix == 3).all()          # the no-fix sample dropped
    assert ref.data.vz_mps.iloc[0] == pytest.approx(0.5)        # down-positive VZ negated
    assert fs.meta["lat_deg"] == pytest.approx(-35.3632621)
    assert fs.meta["firmware"] == "ArduCopter V4.5.0 (deadbeef)"
    assert fs.get("baro").data.temperature_c.iloc[0] == pytest.approx(25.0)
    fs2 = read_log(io.BytesIO(data))                   # format detection on a file object
    assert fs2.format == "dataflash" and fs2.get("imu", 1).data.equals(imu.data)


def test_acc_only_and_old_era_names():
    """ACC feeds the imu kind when there is no IMU; IMU2/BAR2/GPS2 are instance 1."""
    out = [_fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"),
           _fmt(0x90, "ACC", "QBQfff", "TimeUS,I,SampleUS,AccX,AccY,AccZ"),
           _fmt(0x91, "BAR2", "Iffcf", "TimeMS,Alt,Press,Temp,CRt"),
           _fmt(0x92, "GPS2", "BIHBcLLeEefI", "Status,TimeMS,Week,NSats,HDop,Lat,Lng,Alt,"
                                              "Spd,GCrs,VZ,T")]
    for k in range(50):
        out.append(_rec(0x90, "QBQfff", 2_000_000 + 10_000 * k, 0, 0, 0.1, 0.0, -9.8))
        if k % 5 == 0:
            out.append(_rec(0x91, "Iffcf", 2000 + 10 * k, 1.5, 95000.0, 2000, 0.0))
            out.append(_rec(0x92, "BIHBcLLeEefI", 3, 470_000_000 + k, 1800, 9, 150,
                            428537722, -26449970, 52000 + k, 0, 0, 0.25, 2000 + 10 * k))
    fs = read_dataflash(io.BytesIO(b"".join(out)))
    assert [(s.kind, s.instance, s.origin) for s in fs.streams] == [
        ("imu", 0, "ACC[0]"), ("baro", 1, "BAR2"), ("ref", 1, "GPS2")]
    assert fs.get("imu").rate_hz == pytest.approx(100)
    g = fs.get("ref")
    assert g.t_s[0] == pytest.approx(2.0) and g.data.alt_m.iloc[0] == pytest.approx(520.0)
    assert g.data.vz_mps.iloc[0] == pytest.approx(-0.25)
    assert fs.get("baro").data.temperature_c.iloc[0] == pytest.approx(20.0)
    assert fs.meta["lat_deg"] == pytest.approx(42.8537722)


def test_pressure_only_baro_uses_isa():
    fs = read_dataflash(io.BytesIO(small_log(baro_fields="Foo,Press")))
    b = fs.get("baro")
    p = b.data.pressure_pa.to_numpy()
    assert np.allclose(b.data.alt_m, pressure_to_alt_m(p), equal_nan=False)
    assert any("ISA" in n for n in b.notes)


def test_no_imu_no_baro():
    fs = read_dataflash(io.BytesIO(small_log(imu=False, baro=False)))
    assert fs.kinds() == ["attitude", "ref"]


def test_fmt_only_and_empty_inputs():
    fmt_only = _fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns") + \
        _fmt(0x83, "IMU", IMU_F, "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    fs = read_dataflash(io.BytesIO(fmt_only))
    assert fs.streams == [] and fs.damage.clean
    for bad in (b"", b"\xa3\x95", b"\xa3\x95\x80\x80", b"hello world" * 100,
                bytes(range(256)) * 40):
        with pytest.raises(InputError) as e:
            read_dataflash(io.BytesIO(bad))
        assert "\n" not in e.value.message
    with pytest.raises(InputError, match="does not exist"):
        read_dataflash("/nonexistent/file.bin")


def test_unsupported_format_char_is_skipped_and_noted():
    data = small_log(seconds=1)
    bad = _fmt(0x90, "RRNH", "h1B", "A,B,C", length=3 + 2 + 1 + 1) + \
        _rec(0x90, "", body=b"\x01\x02\x03\x04") * 3
    i = data.find(bytes([0xA3, 0x95, 0x83]), 2000)        # a record boundary
    fs = read_dataflash(io.BytesIO(data[:i] + bad + data[i:]))
    assert fs.get("imu") is not None
    assert any("RRNH" in p for p in fs.meta["undecodable"])
    # the unknown type was framed by its FMT length: nothing skipped
    assert fs.damage.bytes_skipped == 0


def test_phantom_instances_rejected():
    data = small_log(seconds=2)
    phantom = _rec(0x84, BARO_F, 1_500_000, 212, 1.0, 101000.0, 2500)
    i = data.find(bytes([0xA3, 0x95, 0x84]), 3000)
    fs = read_dataflash(io.BytesIO(data[:i] + phantom + data[i:]))
    assert [s.instance for s in fs.all("baro")] == [0]
    assert fs.damage.records_rejected == 1
    assert any("BARO[212]" in n for n in fs.damage.notes)


def test_framed_garbage_values_rejected_and_counted():
    """Records framed correctly but holding impossible values are dropped and counted."""
    data = small_log(seconds=2)
    clean = read_dataflash(io.BytesIO(data))
    i = data.find(bytes([0xA3, 0x95, 0x83]), 3000)
    bad = (_rec(0x83, IMU_F, 1_500_000, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 5e14) +      # |acc|
           _rec(0x83, IMU_F, 1_500_000, 1, 0.0, 0.0, 0.0, 0.0, float("nan"), -9.8) +
           _rec(0x83, IMU_F, 9_000_000_000_000, 0, 0.0, 0.0, 0.0, 0.0, 0.0, -9.8))  # time
    fs = read_dataflash(io.BytesIO(data[:i] + bad + data[i:]))
    assert fs.damage.records_rejected == 3 and fs.damage.bytes_skipped == 0
    for k in (0, 1):
        assert fs.get("imu", k).data.equals(clean.get("imu", k).data)
    assert any("impossible" in n for n in fs.get("imu", 0).notes)
    assert any("times" in n for n in fs.get("imu", 0).notes)


def test_redefined_format_mid_log():
    """A type id redefined by a later FMT is decoded with each definition in its range."""
    a = _fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns") + \
        _fmt(0x84, "BARO", "Qf", "TimeUS,Alt")
    a += b"".join(_rec(0x84, "Qf", 1_000_000 + k * 100_000, float(k)) for k in range(5))
    a += _fmt(0x84, "BARO", "Qff", "TimeUS,Alt,Press")
    a += b"".join(_rec(0x84, "Qff", 2_000_000 + k * 100_000, 10.0 + k, 9e4) for k in range(5))
    fs = read_dataflash(io.BytesIO(a))
    b = fs.get("baro")
    assert list(b.data.alt_m) == [0, 1, 2, 3, 4, 10, 11, 12, 13, 14]
    assert "pressure_pa" not in b.data


def test_junk_resync_synthetic():
    data = small_log(seconds=3)
    rng = np.random.default_rng(1)
    out, pos, junk = [], 0, 0
    for cut in range(700, len(data), 4096):
        out.append(data[pos:cut])
        j = rng.integers(0, 256, rng.integers(44, 134), dtype=np.uint8).tobytes()
        out.append(j)
        junk += len(j)
        pos = cut
    out.append(data[pos:])
    damaged = bytes(rng.integers(0, 256, 64, dtype=np.uint8)) + b"".join(out)
    fs = read_dataflash(io.BytesIO(damaged))
    clean = read_dataflash(io.BytesIO(data))
    assert fs.damage.bytes_skipped >= junk + 64
    n, n0 = len(fs.get("imu", 0)), len(clean.get("imu", 0))
    assert 0.95 * n0 <= n < n0
    # every record kept is one of the clean log's records, unchanged
    m = fs.get("imu", 0).data.merge(clean.get("imu", 0).data, on="t_s", suffixes=("", "_c"))
    assert len(m) == n and np.array_equal(m.acc_z_mps2, m.acc_z_mps2_c)


def test_fmt_cut_by_junk_is_salvaged():
    """Junk inside the IMU's FMT record: its length (and columns, when intact) still count."""
    data = small_log(seconds=2)
    clean = read_dataflash(io.BytesIO(data))
    i = data.find(_fmt(0x83, "IMU", IMU_F, "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"))
    junk = np.random.default_rng(5).integers(0, 256, 60, dtype=np.uint8).tobytes()
    # in the zero padding after the column names: fully recovered
    j = i + 3 + 2 + 4 + 16 + len("TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ") + 5
    fs = read_dataflash(io.BytesIO(data[:j] + junk + data[j:]))
    assert fs.damage.bytes_skipped == 89 + 60 and fs.damage.records_bad == 1
    for k in (0, 1):
        assert fs.get("imu", k).data.equals(clean.get("imu", k).data)
    # inside the column names: framed (nothing else skipped) but not decodable
    j = i + 3 + 2 + 4 + 16 + 10
    fs = read_dataflash(io.BytesIO(data[:j] + junk + data[j:]))
    assert fs.damage.bytes_skipped == 89 + 60
    assert fs.get("imu") is None and fs.get("baro") is not None
    assert any("IMU" in n and "damaged" in n for n in fs.damage.notes)


def test_time_ok():
    t = np.r_[np.arange(0, 10, 0.1), 5e6, np.arange(10, 20, 0.1), 3.0, np.arange(20, 30, 0.1)]
    ok = time_ok(t)
    assert not ok[100] and not ok[201] and ok.sum() == len(t) - 2
    gap = np.r_[np.arange(0, 1, 0.1), np.arange(100, 101, 0.1)]
    assert time_ok(gap).all()                               # a logging pause is kept
    jump = np.r_[np.arange(0, 100.0), np.arange(1e5, 1e5 + 10)]
    assert time_ok(jump).sum() == 100                       # > 1 h forward: longest kept


# ----------------------------------------------------------------------------------------
# fuzz
# ----------------------------------------------------------------------------------------

def _mutate(data: bytes, rng) -> bytes:
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 6))):
        op = int(rng.integers(0, 4))
        i = int(rng.integers(0, max(1, len(b))))
        if op == 0:                                  # truncate
            b = b[:i]
        elif op == 1 and len(b):                     # flip bytes
            for j in rng.integers(0, len(b), int(rng.integers(1, 20))):
                b[int(j)] ^= int(rng.integers(1, 256))
        elif op == 2:                                # insert junk
            b[i:i] = rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8).tobytes()
        else:                                        # delete a run
            del b[i:i + int(rng.integers(1, 200))]
    return bytes(b)


def test_fuzz_mutated_logs(capfd):
    rng = np.random.default_rng(20261213)
    base = small_log(seconds=4, seed=3)
    n_read = n_err = 0
    for data, fs in mutated_reads(read_dataflash, base, rng, 300, mutate=_mutate):
        if isinstance(fs, InputError):
            assert "\n" not in fs.message
            n_err += 1
            continue
        n_read += 1
        # the compiled scan frames the bytes exactly as the pure-Python one read_dataflash
        # used for this small file
        log = DataFlashLog(np.frombuffer(data, np.uint8), fast=True)
        assert fs.meta["records"] == len(log.offsets)
        # every byte is accounted for: records + junk + tail
        assert log.record_lengths().sum() + log.bytes_skipped + log.tail_bytes == len(data)
        assert fs.damage.bytes_skipped == log.bytes_skipped
        if log.bytes_skipped:
            assert not fs.damage.clean
        for s in fs.streams:
            vals = s.data.drop(columns="t_s").to_numpy(dtype=float)
            if s.kind == "imu":
                assert np.all(np.abs(vals) <= 1000)
            if "alt_m" in s.data:
                assert np.all(np.abs(s.data.alt_m.dropna()) <= 50_000)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert n_read > 150 and n_err > 0


def test_fuzz_real_log_head(real_logs):
    head = _bin(real_logs, "sitl_copter47dev_simtruth_climb9m_00000009.BIN").read_bytes()
    rng = np.random.default_rng(7)
    for k in range(60):
        data = _mutate(head[:200_000], rng)
        try:
            read_dataflash(io.BytesIO(data))
        except InputError:
            pass


# ---------------------------------------------------------------- numpy scan of intact logs
def _same_as_scanner(data: bytes | np.ndarray):
    """vector_scan equals the sequential scanner whenever it answers; returns its answer."""
    from baroins_cli.io.dfscan import _NP_K, scan_records, vector_scan

    arr = np.frombuffer(bytes(data), np.uint8) if not isinstance(data, np.ndarray) else data
    vs = vector_scan(arr)
    sr = scan_records(arr, _NP_K if len(arr) < 4_000_000 else None)
    if vs is not None:
        assert np.array_equal(vs[0], sr.offsets) and np.array_equal(vs[1], sr.types)
        assert np.array_equal(vs[2], sr.counts) and vs[3] == sr.tail_bytes
        assert sr.bytes_skipped == 0 and sr.records_bad == 0
    return vs


@pytest.mark.parametrize("name", ALL_BIN)
def test_vector_scan_equals_the_scanner_on_real_logs(real_logs, name):
    vs = _same_as_scanner(np.fromfile(_bin(real_logs, name), np.uint8))
    if name == DAMAGED:
        assert vs is None          # junk blocks: the sequential scan decides
    if name == "ap_copter367_chibios_dualbaro_log0041.bin":
        assert vs is not None and vs[3] > 0      # intact, with a partial last record


def test_vector_scan_cases():
    f = IMU_F
    head = _fmt(0x81, "IMU", f, "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    # a false header A3 95 81 inside a float body, and one A3 95 80 (a false FMT)
    fake = struct.unpack("<f", bytes([0xA3, 0x95, 0x81, 0x00]))[0]
    fake_fmt = struct.unpack("<f", bytes([0x00, 0xA3, 0x95, 0x80]))[0]
    recs = b"".join(_rec(0x81, f, k, 0, fake if k % 3 else 0.0, fake_fmt, 0, 0, 0, -9.8)
                    for k in range(50))
    clean = head + recs
    vs = _same_as_scanner(clean)
    assert vs is not None and vs[2][0x81] == 50
    assert vs[3] == 0
    cut = clean[:-7]                       # the last record cut short: tail
    vs = _same_as_scanner(cut)
    assert vs is not None and vs[3] == len(cut) - (len(clean) - len(_rec(0x81, f, 0, 0, 0, 0, 0, 0, 0, 0)))
    junk = clean[:len(head) + 100] + b"\x01\x02\x03" + clean[len(head) + 100:]
    assert _same_as_scanner(junk) is None
    early = _rec(0x81, f, 1, 0, 0, 0, 0, 0, 0, 0) + clean   # a record before any FMT
    assert _same_as_scanner(early) is None
    redef = clean + _fmt(0x81, "IMU", "QB", "TimeUS,I") + _rec(0x81, "QB", 5, 0)
    assert _same_as_scanner(redef) is None                   # a type given two lengths


def test_auto_numpy_path_equals_compiled(real_logs):
    data = np.fromfile(_bin(real_logs, "ap_copter344rc1_pixhawk_nkf1_log0036.bin"), np.uint8)
    a, b = DataFlashLog(data), DataFlashLog(data, fast=True)
    assert not a.fast and b.fast
    for t in ("IMU", "BARO", "GPS", "ATT", "NKF1"):
        cols = a.numeric_columns(t)
        split = a.format(t).instance_field
        pa, pb = a.blocks(t, cols, split=split), b.blocks(t, cols, split=split)
        assert [k for k, _, _ in pa] == [k for k, _, _ in pb]
        for (_, x, ox), (_, y, oy) in zip(pa, pb):
            assert np.array_equal(x, y, equal_nan=True) and np.array_equal(ox, oy)
