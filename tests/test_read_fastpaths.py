"""The read path's shortcuts give the same answers as the plain code: dfscan's two-thread,
block-wise field extraction, chunked header search and numpy scan of clean logs (against the
sequential scanner), and Stream's lazily built DataFrame."""
from __future__ import annotations

import struct

import numpy as np
import pandas as pd
import pytest

from baroins_cli.io import dfscan
from baroins_cli.io.dfscan import DataFlashLog
from baroins_cli.series import Stream, choose_primary


# random bytes hold signalling NaNs, which numpy notes when widening them to float64
@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
def test_threaded_extract_bit_identical(monkeypatch):
    rng = np.random.default_rng(3)
    data = rng.integers(0, 256, 200_000, dtype=np.uint8)
    offs = np.sort(rng.integers(0, len(data) - 64, 5001)).astype(np.int64)
    fo = np.array([0, 8, 9, 13, 17, 21, 25], np.int64)          # Q B f f i h d
    kd = np.array([9, 2, 0, 0, 6, 4, 1], np.int64)
    ref = np.empty((len(fo), len(offs)))
    dfscan._np_extract1(data, offs, fo, kd, ref)
    monkeypatch.setattr(dfscan, "_SPLIT_RECORDS", 2)
    got = np.full((len(fo), len(offs)), -1.0)
    dfscan._np_extract(data, offs, fo, kd, got)
    assert np.array_equal(got.view(np.int64), ref.view(np.int64))   # bits, NaNs included
    # the first record by hand (u64 time, then an f4)
    assert got[0, 0] == float(int.from_bytes(data[offs[0] + 3:offs[0] + 11].tobytes(), "little"))
    assert got[2, 0] == float(np.frombuffer(data[offs[0] + 12:offs[0] + 16].tobytes(), "<f4")[0])


def test_chunked_header_search_equals_plain():
    rng = np.random.default_rng(4)
    data = rng.integers(0, 256, 100_003, dtype=np.uint8)
    pos = rng.choice(len(data) - 2, 3000, replace=False)
    data[pos], data[pos + 1] = 0xA3, 0x95
    want = np.flatnonzero((data[:-2] == 0xA3) & (data[1:-1] == 0x95))
    for chunk in (1 << 22, 4096, 777, 2):     # one chunk, many, odd sizes
        offs, types, counts = dfscan._candidates(data, chunk=chunk)
        assert np.array_equal(offs, want) and np.array_equal(types, data[want + 2])
        assert np.array_equal(counts, np.bincount(data[want + 2], minlength=256))


def test_stream_from_columns_acts_like_dataframe():
    t = np.arange(50) / 10.0
    alt = np.sin(t)
    fix = np.full(50, 3, np.int64)
    lazy = Stream("ref", 1, "GPS[1]", {"t_s": t, "alt_m": alt, "fix": fix})
    eager = Stream("ref", 1, "GPS[1]", pd.DataFrame({"t_s": t, "alt_m": alt, "fix": fix}))
    stuck = Stream("ref", 0, "GPS[0]", {"t_s": t, "alt_m": np.ones(50)})
    assert len(lazy) == 50 and lazy.rate_hz == eager.rate_hz
    assert lazy.has("fix") and not lazy.has("vz_mps")
    assert np.array_equal(lazy.t_s, t)
    assert choose_primary([stuck, lazy]) is lazy          # stuck instance 0 not usable
    assert lazy._frame is None                            # all of that without pandas
    pd.testing.assert_frame_equal(lazy.data, eager.data)
    assert list(lazy.data.columns) == ["t_s", "alt_m", "fix"] and lazy.data["fix"].dtype == np.int64
    lazy.data = lazy.data.iloc[:10]                       # replacing the frame still works
    assert len(lazy) == 10 and lazy.t_s[-1] == t[9]


# ------------------------------------------------------------ the numpy scan of clean logs
# Random logs: bodies of random bytes, some holding false headers A3 95 <type>; the
# sequential scanner (its Python source) is the reference for every variant.
_TYPES = {0x81: "QBffffff", 0x82: "Qf", 0x83: "B", 0x84: "QBffffffIIfBBHH"}


def _fmt_record(tid: int, fmt: str, length: int | None = None) -> bytes:
    size = 3 + sum(dfscan._FORMATS[ch][1] for ch in fmt)
    body = bytes([tid, size if length is None else length]) + b"T%03d" % (tid % 1000)
    return b"\xa3\x95\x80" + body[:6] + fmt.encode().ljust(16, b"\0") + b"\0" * 64


def _length(tid: int) -> int:
    return 3 + sum(dfscan._FORMATS[ch][1] for ch in _TYPES[tid])


def _records(rng, n: int, false_types=(0x81, 0x83), false_rate=0.05) -> list[bytes]:
    out = []
    tids = list(_TYPES)
    for _ in range(n):
        tid = tids[int(rng.integers(len(tids)))]
        body = bytearray(rng.integers(0, 256, _length(tid) - 3, dtype=np.uint8).tobytes())
        if len(body) >= 3 and rng.random() < false_rate:
            k = int(rng.integers(0, len(body) - 2))
            body[k:k + 3] = bytes([0xA3, 0x95, false_types[int(rng.integers(len(false_types)))]])
        out.append(bytes([0xA3, 0x95, tid]) + bytes(body))
    return out


def _head() -> bytes:
    return _fmt_record(0x80, "BBnNZ", 89) + b"".join(_fmt_record(t, f) for t, f in _TYPES.items())


def _scan_both(monkeypatch, data: bytes):
    """vector_scan by the chain walk and by the vectorised reachability (they agree), and
    equal to the sequential scanner whenever it answers; its answer."""
    arr = np.frombuffer(data, np.uint8)
    walk = dfscan.vector_scan(arr)
    with monkeypatch.context() as m:
        m.setattr(dfscan, "_MAX_WALK", -1)          # every chain to the vectorised path
        reach = dfscan.vector_scan(arr)
    assert (walk is None) == (reach is None)
    sr = dfscan.scan_records(arr, dfscan._NP_K)
    for vs in (walk, reach):
        if vs is not None:
            assert np.array_equal(vs[0], sr.offsets) and np.array_equal(vs[1], sr.types)
            assert vs[0].dtype == np.int32 and vs[1].dtype == np.uint8     # a small file
            assert np.array_equal(vs[2], sr.counts) and vs[3] == sr.tail_bytes
            assert sr.bytes_skipped == 0 and sr.records_bad == 0
    return walk


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vector_scan_false_headers_and_truncation(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    recs = _records(rng, 1500)
    clean = _head() + b"".join(recs)
    n_false = sum(r[3:].count(b"\xa3\x95") for r in recs)
    assert n_false > 50                                  # the walk has breaks to follow
    vs = _scan_both(monkeypatch, clean)
    assert vs is not None and len(vs[0]) == 1 + len(_TYPES) + len(recs) and vs[3] == 0
    last = len(recs[-1])
    for cut in (1, 2, last - 3, last - 2, last - 1):     # the last record cut short: tail
        vs = _scan_both(monkeypatch, clean[:-cut])
        assert vs is not None and vs[3] == last - cut and len(vs[0]) == len(recs) + len(_TYPES)
    # the last record cut right after a false header in its body
    big = bytearray(b"\xa3\x95\x84" + bytes(_length(0x84) - 3))
    big[30:33] = b"\xa3\x95\x81"
    vs = _scan_both(monkeypatch, clean + bytes(big[:33]))
    assert vs is not None and vs[3] == 33 and len(vs[0]) == 1 + len(_TYPES) + len(recs)


@pytest.mark.parametrize("seed", [3, 4])
def test_vector_scan_leaves_damage_to_the_scanner(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    recs = _records(rng, 400)
    head = _head()
    mid = len(recs) // 2
    junk = b"\x01\x02\x03\xa3\x95"
    assert _scan_both(monkeypatch, head + b"".join(recs[:mid]) + junk
                      + b"".join(recs[mid:])) is None
    # padding at the end: 1 byte (or 2 bytes A3 95) are a tail, more is the scanner's
    assert _scan_both(monkeypatch, head + b"".join(recs) + b"\x00")[3] == 1
    assert _scan_both(monkeypatch, head + b"".join(recs) + b"\xa3\x95")[3] == 2
    assert _scan_both(monkeypatch, head + b"".join(recs) + b"\x00\x00") is None
    assert _scan_both(monkeypatch, head + b"".join(recs) + b"\x00" * 3) is None
    # a type whose records precede its FMT
    late = head.replace(_fmt_record(0x82, _TYPES[0x82]), b"")
    first82 = next(i for i, r in enumerate(recs) if r[2] == 0x82)
    log = late + b"".join(recs[:first82 + 1]) + _fmt_record(0x82, _TYPES[0x82]) \
        + b"".join(recs[first82 + 1:])
    assert _scan_both(monkeypatch, log) is None
    # FMT redefinitions: the same length again is fine, another length is not
    again = head + b"".join(recs[:mid]) + _fmt_record(0x83, "B") + b"".join(recs[mid:])
    vs = _scan_both(monkeypatch, again)
    assert vs is not None and vs[2][0x80] == 2 + len(_TYPES)
    other = head + b"".join(recs[:mid]) + _fmt_record(0x83, "BB") + b"".join(recs[mid:])
    assert _scan_both(monkeypatch, other) is None
    # no FMT at all for a type that has records
    assert _scan_both(monkeypatch, head + b"".join(recs) + bytes([0xA3, 0x95, 0x85, 1])) is None


def test_vector_scan_false_fmt_headers(monkeypatch):
    # false FMT candidates inside bodies: the answer is the scanner's, or None
    answered = 0
    for seed in range(5, 11):
        rng = np.random.default_rng(seed)
        recs = _records(rng, 600, false_types=(0x80, 0x81), false_rate=0.02)
        answered += _scan_both(monkeypatch, _head() + b"".join(recs)) is not None
    assert answered >= 1


# random bytes hold signalling NaNs, which numpy notes when widening them to float64
@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
def test_blockwise_extract_equals_the_kernel_source(monkeypatch):
    rng = np.random.default_rng(5)
    data = rng.integers(0, 256, 30_000, dtype=np.uint8)
    offs = np.sort(rng.integers(0, len(data) - 64, 701)).astype(np.int64)
    fo = np.array([0, 8, 9, 13, 17, 21, 25, 33, 34, 36], np.int64)   # Q B f f i h d b H I
    kd = np.array([9, 2, 0, 0, 6, 4, 1, 3, 5, 7], np.int64)
    ref = np.empty((len(fo), len(offs)))
    with np.errstate(all="ignore"):
        dfscan._extract(data, offs, fo, kd, ref)          # the compiled kernel's Python source
    monkeypatch.setattr(dfscan, "_GATHER_RECORDS", 64)    # 11 blocks, the last one short
    got = np.full((len(fo), len(offs)), -1.0)
    dfscan._np_extract1(data, offs, fo, kd, got)
    assert np.array_equal(got.view(np.int64), ref.view(np.int64))


def _instance_log(instances: list[int], fmt: str = "QBff") -> bytes:
    head = _fmt_record(0x80, "BBnNZ", 89)
    cols = b"TimeUS,I,AccX,AccY"
    size = 3 + sum(dfscan._FORMATS[ch][1] for ch in fmt)
    head += b"\xa3\x95\x80" + bytes([0x90, size]) + b"IMU\0" + fmt.encode().ljust(16, b"\0") \
        + cols.ljust(64, b"\0")
    recs = b"".join(b"\xa3\x95\x90" + struct.pack("<Q" + fmt[1] + "ff", 1000 * k, i, k, -k)
                    for k, i in enumerate(instances))
    return head + recs


@pytest.mark.parametrize("fmt", ["QBff", "Qbff"])
def test_blocks_split_by_instance(fmt):
    rng = np.random.default_rng(6)
    inst = rng.choice([0, 1, 2] if fmt == "QBff" else [-1, 0, 2], 500).tolist()
    for instances in (inst, [1] * 300):
        log = DataFlashLog(np.frombuffer(_instance_log(instances, fmt), np.uint8))
        assert not log.fast
        parts = log.blocks("IMU", ["TimeUS", "AccX", "AccY"], split="I", extra_rows=1)
        assert [k for k, _, _ in parts] == sorted(set(instances))
        tab = log.decode("IMU")
        for key, blk, offs in parts:
            sel = np.asarray(tab["I"]) == key
            assert blk.shape == (4, sel.sum())
            assert np.array_equal(offs, tab["_offset"][sel])
            for j, c in enumerate(["TimeUS", "AccX", "AccY"]):
                assert np.array_equal(blk[j], np.asarray(tab[c], float)[sel])


def test_sparse_flatnonzero():
    rng = np.random.default_rng(8)
    for n in (0, 5, 8, 1001, 40_000):
        for p in (0.0, 0.001, 0.05, 1.0):
            mask = rng.random(n) < p
            assert np.array_equal(dfscan._sparse_flatnonzero(mask), np.flatnonzero(mask))


def test_count_and_offsets_by_type_with_a_renamed_type():
    # type 0x90 is "IMU" for 3 records, then redefined as "IMX" (same length) for 2
    log = _instance_log([0, 0, 0])
    fmt2 = bytearray(log[89:178])
    fmt2[5:9] = b"IMX\0"
    recs = _instance_log([1, 1])[178:]
    data = np.frombuffer(log + bytes(fmt2) + recs + _fmt_record(0x91, "B")
                         + b"\xa3\x95\x91\x07" * 200, np.uint8)
    log = DataFlashLog(data)
    assert log.count("IMU") == 3 and log.count("IMX") == 2 and log.count("T145") == 200
    assert log.count("T128") == 4 and log.count("NONE") == 0      # T128: our FMT of FMT
    for name, n in (("IMU", 3), ("IMX", 2)):
        (d, offs), = log.record_offsets(name)
        assert len(offs) == n and np.all(data[offs + 2] == 0x90)
    (d, offs), = log.record_offsets("T145")       # a frequent type: the plain search
    assert np.array_equal(offs, np.flatnonzero(data == 0x91)[1:] - 2)


def test_median_equals_numpy():
    from baroins_cli.io.dataflash import _median

    rng = np.random.default_rng(9)
    for n in (1, 2, 3, 10, 11, 1000, 1001):
        x = rng.exponential(0.0025, n) * rng.choice([1.0, 1e-9, 1e9], n)
        assert _median(x) == float(np.median(x))
    assert _median(np.array([0.1, 0.2])) == float(np.median([0.1, 0.2]))
