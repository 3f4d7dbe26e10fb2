"""The read path's shortcuts give the same answers as the plain code: the two-thread field
extraction and header search of dfscan, and Stream's lazily built DataFrame."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from baroins_cli.io import dfscan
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


def test_threaded_header_search_equals_plain():
    rng = np.random.default_rng(4)
    data = rng.integers(0, 256, 100_003, dtype=np.uint8)
    pos = rng.choice(len(data) - 2, 3000, replace=False)
    data[pos], data[pos + 1] = 0xA3, 0x95
    want = np.flatnonzero((data[:-2] == 0xA3) & (data[1:-1] == 0x95))
    for chunk in (1 << 22, 4096, 777):       # one thread, and two threads over many chunks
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
