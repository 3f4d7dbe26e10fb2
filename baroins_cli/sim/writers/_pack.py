"""Vectorised record packing shared by the binary writers (DataFlash, ULog).

Each message type is one numpy structured array (packed, little-endian, one row per record,
header bytes included); :func:`interleave` merges them by time into one byte string with a
single scatter per type, so an hour of 400 Hz IMU is written in seconds.
"""
from __future__ import annotations

import numpy as np


def interleave(blocks, chunk_rows: int = 200_000) -> bytes:
    """Merge record blocks by time.

    Parameters
    ----------
    blocks : list of (t_us, rows)
        ``t_us`` (n,) integer times; ``rows`` (n, L) uint8, one packed record per row.  Ties in
        time keep the order of ``blocks`` (then the order within a block).

    Returns
    -------
    bytes
    """
    blocks = [(np.asarray(t, dtype=np.int64), np.ascontiguousarray(r, dtype=np.uint8))
              for t, r in blocks if len(t)]
    if not blocks:
        return b""
    t_all = np.concatenate([t for t, _ in blocks])
    size_all = np.concatenate([np.full(len(t), r.shape[1], dtype=np.int64) for t, r in blocks])
    order = np.argsort(t_all, kind="stable")
    start_sorted = np.concatenate([[0], np.cumsum(size_all[order])[:-1]])
    start = np.empty_like(start_sorted)
    start[order] = start_sorted
    total = int(size_all.sum())
    out = np.empty(total, dtype=np.uint8)
    k = 0
    for t, rows in blocks:
        n, L = rows.shape
        st = start[k:k + n]
        ar = np.arange(L, dtype=np.int64)
        for i in range(0, n, chunk_rows):
            idx = st[i:i + chunk_rows, None] + ar
            out[idx] = rows[i:i + chunk_rows]
        k += n
    return out.tobytes()


def as_rows(arr: np.ndarray) -> np.ndarray:
    """A packed structured array viewed as (n, itemsize) uint8."""
    return np.frombuffer(arr.tobytes(), dtype=np.uint8).reshape(len(arr), arr.dtype.itemsize)
