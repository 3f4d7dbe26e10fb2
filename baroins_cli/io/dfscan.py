"""Low-level ArduPilot DataFlash (``.bin``) decoding: record scan, FMT table, bulk decode.

A DataFlash log is a sequence of records ``0xA3 0x95 <type> <body>``; the body layout and
length of each type come from FMT records (type 0x80, 89 bytes) in the log itself, optional
FMTU records give per-field units and the instance field (``#`` unit).

This module knows the byte format and nothing about sensors:

* :func:`scan_records` -- one compiled (numba) pass over the bytes following the length table
  that the FMT records build as they go; it also resynchronises on damaged data;
* :func:`vector_scan` -- the same answer for an intact log in numpy (header candidates, then
  the chain of records from byte 0), or None to leave a damaged log to the scanner;
* :class:`DataFlashLog` -- the FMT/FMTU tables and :meth:`DataFlashLog.decode`, which decodes
  every record of one message type at once through a numpy structured dtype.

Decoded values are identical to pymavlink's ``DFReader_binary`` + ``recv_msg`` (its
``FORMAT_TO_STRUCT`` table): ``c C e E`` are ints divided by 100, ``L`` is an int divided by
1e7 (pymavlink divides by ``1/mult``, so do we, to be bit-identical), ``M`` is a *signed*
byte, ``a`` is 32 int16, ``n N Z`` are strings (utf-8, else latin-1, cut at the first NUL).
Like pymavlink, FMTU multipliers are *not* applied to values (they only name units).

Framing rule (stricter than pymavlink, identical on clean logs): a record is accepted when
its header is valid (``A3 95`` and a type defined by an FMT seen so far), it fits in the file,
and the next record's sync bytes ``A3 95`` follow it (or the file ends).  Anything else is
skipped byte by byte until the next accepted record and counted as junk.  The last complete
record before junk-only bytes at the end of the file is accepted (logs often end in padding).
An FMT record cut by junk still defines its type's length when its name and format are
intact and agree with the length (the type is decoded too when its column names are intact):
one junk block in the IMU's FMT must not cost every IMU record.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HEAD1 = 0xA3
HEAD2 = 0x95
FMT_TYPE = 0x80
FMT_LEN = 89

# format char -> (numpy dtype, struct size, pymavlink multiplier); pymavlink FORMAT_TO_STRUCT
_FORMATS: dict[str, tuple[object, int, float | None]] = {
    "a": (("<i2", (32,)), 64, None),
    "b": ("i1", 1, None),
    "B": ("u1", 1, None),
    "g": ("<f2", 2, None),
    "h": ("<i2", 2, None),
    "H": ("<u2", 2, None),
    "i": ("<i4", 4, None),
    "I": ("<u4", 4, None),
    "f": ("<f4", 4, None),
    "n": ("S4", 4, None),
    "N": ("S16", 16, None),
    "Z": ("S64", 64, None),
    "c": ("<i2", 2, 0.01),
    "C": ("<u2", 2, 0.01),
    "e": ("<i4", 4, 0.01),
    "E": ("<u4", 4, 0.01),
    "L": ("<i4", 4, 1.0e-7),
    "d": ("<f8", 8, None),
    "M": ("i1", 1, None),     # pymavlink unpacks 'M' with struct 'b' (signed)
    "q": ("<i8", 8, None),
    "Q": ("<u8", 8, None),
}
STRING_CHARS = "nNZ"
_SIZES = np.zeros(256, np.int64)          # struct size by format char code, 0: unknown
for _c, (_dt, _size, _m) in _FORMATS.items():
    _SIZES[ord(_c)] = _size


# ----------------------------------------------------------------------------------------
# compiled kernels
# ----------------------------------------------------------------------------------------

# Kernels are plain functions written in the numba subset.  Big logs use them compiled
# (numba, cached on disk); small logs use numpy versions and the pure-Python scan, which
# is faster than importing numba and loading its cache (~1-2 s per process).
NUMBA_MIN_BYTES = 8 * 2**20     # measured crossover: numba start-up vs the Python scan

def _scan(data, store, out_off, out_type, out_salv):
    n = len(data)
    cap = len(out_off)
    lengths = np.zeros(256, np.int64)
    lengths[0x80] = 89
    counts = np.zeros(256, np.int64)
    pos = 0
    nrec = 0
    skipped = 0
    bad = 0
    nsalv = 0
    run_start = -1      # first byte of the current junk run, -1: in sync
    run_cand = -1       # complete record right after the last accepted one, unconfirmed
    last_end = 0
    tail_pos = -1
    while pos + 3 <= n:
        if data[pos] == 0xA3 and data[pos + 1] == 0x95:
            t = data[pos + 2]
            ln = lengths[t]
            if ln >= 3:
                end = pos + ln
                if end > n:
                    tail_pos = pos
                    break
                nt = -1
                nl = 0
                if t == 0x80:
                    nt = data[pos + 3]
                    nl = data[pos + 4]
                    if nl < 3 or (nt == 0x80 and nl != 89):
                        nt = -1
                ok = end >= n - 1
                if not ok:
                    ok = data[end] == 0xA3 and data[end + 1] == 0x95
                if ok:
                    if run_start >= 0:
                        skipped += pos - run_start
                        run_start = -1
                        run_cand = -1
                    if store and nrec < cap:
                        out_off[nrec] = pos
                        out_type[nrec] = t
                    nrec += 1
                    counts[t] += 1
                    if nt >= 0:
                        lengths[nt] = nl
                    pos = end
                    last_end = end
                    continue
                bad += 1                # a header not followed by the next record's sync
                if nt >= 0 and lengths[nt] == 0 and nsalv < len(out_salv) \
                        and _fmt_intact(data, pos, nl):
                    # an FMT cut by junk: keep the length it defines
                    lengths[nt] = nl
                    out_salv[nsalv] = pos
                    nsalv += 1
                if run_start < 0:
                    run_start = pos
                    if pos == last_end:
                        run_cand = pos
        if run_start < 0:
            run_start = pos
        pos += 1
    if tail_pos < 0:
        tail_pos = pos
    tail = n - tail_pos
    if run_start >= 0:
        if run_cand >= 0 and run_cand == run_start:
            # a complete record, then nothing but junk/padding to the end of the file
            t = data[run_cand + 2]
            if store and nrec < cap:
                out_off[nrec] = run_cand
                out_type[nrec] = t
            nrec += 1
            counts[t] += 1
            bad -= 1
            tail = n - (run_cand + lengths[t])
        else:
            skipped += tail_pos - run_start
    return nrec, skipped, tail, counts, bad, nsalv


def _fmt_intact(data, pos, nl):
    """Whether the FMT record at pos has an intact name (an upper-case letter or digit, then
    up to 3 letters, digits or _, NUL-padded) and format (known characters whose sizes, with
    the header, add up to its length nl)."""
    good = True
    c = data[pos + 5]
    if not ((65 <= c <= 90) or (48 <= c <= 57)):
        good = False
    ended = False
    for q in range(1, 4):
        c = data[pos + 5 + q]
        if c == 0:
            ended = True
        elif ended or not ((65 <= c <= 90) or (48 <= c <= 57)
                           or (97 <= c <= 122) or c == 95):
            good = False
    size = 3
    nchar = 0
    for q in range(16):
        c = data[pos + 9 + q]
        if c == 0:
            break
        if _SIZES[c] == 0:
            good = False
            break
        size += _SIZES[c]
        nchar += 1
    return good and nchar > 0 and size == nl


def _compiled_with(f, njit, **helpers):
    """``f`` compiled by ``njit``, its calls to the kernels ``helpers`` (name -> the Python
    function) going to their compiled versions: the Python ``f`` keeps calling the Python
    ones."""
    import types

    g = dict(f.__globals__, **{name: njit(h) for name, h in helpers.items()})
    c = types.FunctionType(f.__code__, g, f.__name__, f.__defaults__, f.__closure__)
    c.__qualname__, c.__module__, c.__doc__ = f.__qualname__, f.__module__, f.__doc__
    return njit(c)


def _gather(data, offs, skip, width):
    out = np.empty((offs.shape[0], width), np.uint8)
    for i in range(offs.shape[0]):
        o = offs[i] + skip
        for j in range(width):
            out[i, j] = data[o + j]
    return out


def _extract(data, offs, field_offs, kinds, out):
    """out[j, i] = field j of record i (as float64), read at offs[i] + 3 + field_offs[j]."""
    n = offs.shape[0]
    k = field_offs.shape[0]
    b4 = np.zeros(1, np.uint32)
    f4 = b4.view(np.float32)
    b8 = np.zeros(1, np.uint64)
    f8 = b8.view(np.float64)
    i8 = b8.view(np.int64)
    for i in range(n):
        base = offs[i] + 3
        for j in range(k):
            o = base + field_offs[j]
            kd = kinds[j]
            if kd == 0 or kd == 6 or kd == 7:          # f4, i4, u4
                b4[0] = (np.uint32(data[o]) | (np.uint32(data[o + 1]) << 8)
                         | (np.uint32(data[o + 2]) << 16) | (np.uint32(data[o + 3]) << 24))
                if kd == 0:
                    out[j, i] = f4[0]
                elif kd == 7:
                    out[j, i] = b4[0]
                else:
                    out[j, i] = np.int32(b4[0])
            elif kd == 1 or kd == 8 or kd == 9:        # f8, i8, u8
                x = np.uint64(0)
                for q in range(8):
                    x |= np.uint64(data[o + q]) << np.uint64(8 * q)
                b8[0] = x
                if kd == 1:
                    out[j, i] = f8[0]
                elif kd == 8:
                    out[j, i] = i8[0]
                else:
                    out[j, i] = b8[0]
            elif kd == 2:                              # u1
                out[j, i] = data[o]
            elif kd == 3:                              # i1
                out[j, i] = np.int8(data[o])
            else:                                      # 4: i2, 5: u2
                u = np.uint16(data[o]) | (np.uint16(data[o + 1]) << 8)
                out[j, i] = np.int16(u) if kd == 4 else u


def _time_ok(t, thr, jump):
    n = t.shape[0]
    keep = np.ones(n, np.bool_)
    win = np.empty(11, np.float64)
    for i in range(n):
        far_prev = i == 0 or abs(t[i] - t[i - 1]) > thr
        far_next = i == n - 1 or abs(t[i + 1] - t[i]) > thr
        if far_prev and far_next and n >= 3:
            lo = max(0, i - 5)
            hi = min(n, i + 6)
            m = hi - lo
            for q in range(m):
                win[q] = t[lo + q]
            w = np.sort(win[:m])
            med = w[m // 2] if m % 2 == 1 else 0.5 * (w[m // 2 - 1] + w[m // 2])
            if abs(t[i] - med) > thr:
                keep[i] = False
    # non-decreasing
    have = False
    last = 0.0
    for i in range(n):
        if not keep[i]:
            continue
        if have and t[i] < last:
            keep[i] = False
        else:
            last = t[i]
            have = True
    # forward jumps > jump: keep the longest piece
    best_lo = 0
    best_n = -1
    lo = 0
    cnt = 0
    prev = 0.0
    have = False
    for i in range(n):
        if not keep[i]:
            continue
        if have and t[i] - prev > jump:
            if cnt > best_n:
                best_lo, best_n = lo, cnt
            lo = i
            cnt = 0
        cnt += 1
        prev = t[i]
        have = True
    if cnt > best_n:
        best_lo, best_n = lo, cnt
    if best_n > 0:
        c = 0
        for i in range(best_lo, n):
            if keep[i]:
                if c >= best_n:
                    keep[i] = False
                c += 1
        for i in range(best_lo):
            keep[i] = False
    return keep


def _group(types, offs, counts):
    """Offsets grouped by type (counting sort, file order kept within a type)."""
    start = np.zeros(257, np.int64)
    for t in range(256):
        start[t + 1] = start[t] + counts[t]
    fill = start[:256].copy()
    out = np.empty(offs.shape[0], np.int64)
    for i in range(offs.shape[0]):
        t = types[i]
        out[fill[t]] = offs[i]
        fill[t] += 1
    return out, start


_K: dict = {}
_NUMBA_BROKEN = False
_KIND_CODE = {"f": 0, "d": 1, "B": 2, "b": 3, "M": 3, "h": 4, "c": 4, "H": 5, "C": 5,
              "i": 6, "e": 6, "L": 6, "I": 7, "E": 7, "q": 8, "Q": 9}
_KIND_NP = {0: "<f4", 1: "<f8", 2: "u1", 3: "i1", 4: "<i2", 5: "<u2", 6: "<i4", 7: "<u4",
            8: "<i8", 9: "<u8"}


def numba_kernels() -> dict | None:
    """The compiled kernels (compiled or loaded from numba's cache once); None without numba."""
    global _NUMBA_BROKEN
    if not _K and not _NUMBA_BROKEN:
        try:
            from numba import njit
            jit = njit(cache=True, nogil=True)
            k = {name: jit(f) for name, f in (
                ("gather", _gather), ("extract", _extract), ("time_ok", _time_ok),
                ("group", _group))}
            k["scan"] = _compiled_with(_scan, jit, _fmt_intact=_fmt_intact)
            # compile (or load from the cache) now, on a tiny log: FMT + one record
            tiny = np.frombuffer(bytes([0xA3, 0x95, 0x80, 0x81, 4]) + b"\0" * 84
                                 + bytes([0xA3, 0x95, 0x81, 7]), np.uint8)
            o, ty = np.empty(4, np.int64), np.empty(4, np.uint8)
            nrec = k["scan"](tiny, True, o, ty, np.empty(4, np.int64))[0]
            k["gather"](tiny, o[:nrec], 3, 1)
            k["extract"](tiny, o[1:2], np.zeros(1, np.int64), np.full(1, 2, np.int64),
                         np.empty((1, 1)))
            k["group"](ty[:nrec], o[:nrec], np.bincount(ty[:nrec], minlength=256))
            k["time_ok"](np.arange(5.0), 2.0, 3600.0)
        except Exception:          # noqa: BLE001 - no numba, or it cannot compile here
            _NUMBA_BROKEN = True
            return None
        _K.update(k)
    return _K or None


def _np_scan(data, store, out_off, out_type, out_salv):
    # the kernel's own Python source, on bytes (fast indexing) with list outputs
    lo, lt, ls = [0] * len(out_off), [0] * len(out_type), [0] * len(out_salv)
    r = _scan(bytes(data), store, lo, lt, ls)
    n = min(r[0], len(out_off))
    out_off[:n] = lo[:n]
    out_type[:n] = lt[:n]
    out_salv[:r[5]] = ls[:r[5]]
    return r


def _np_gather(data, offs, skip, width):
    return np.asarray(data)[offs[:, None] + (skip + np.arange(width))]


_SPLIT_RECORDS = 200_000     # _np_extract: from this many records, two threads


def _np_extract(data, offs, field_offs, kinds, out):
    # ``out``: a 2-D array, or a list of rows of any numeric dtypes (a byte column as bytes)
    # many records: two halves in two threads (the gathers release the GIL); the same values
    n = len(offs)
    if n >= _SPLIT_RECORDS and len(field_offs):
        from ..background import InBackground

        h = n // 2
        second = InBackground(_np_extract1, data, offs[h:], field_offs, kinds,
                              [r[h:] for r in out])
        try:
            _np_extract1(data, offs[:h], field_offs, kinds, [r[:h] for r in out])
        finally:
            second.join()           # it writes into out: never leave it running
        second.result()             # its error, if any, in this thread
        return
    _np_extract1(data, offs, field_offs, kinds, out)


_GATHER_RECORDS = 16384     # _np_extract1: records copied at a time (the copy stays in cache)


def _np_extract1(data, offs, field_offs, kinds, out):
    # the bytes seen as fixed-width items *starting at every byte* (stride 1): one 1-D
    # gather copies the span of every record that holds the fields, then a strided view
    # of the copy reads each field (unaligned) -- no byte assembly, no (n, width) indexing;
    # a block of records at a time, so the fields are read from a copy still in the cache
    k = len(field_offs)
    if k == 0 or len(offs) == 0:
        return
    d = np.ascontiguousarray(data, dtype=np.uint8)
    dts = [np.dtype(_KIND_NP[int(kd)]) for kd in kinds]
    lo = int(min(field_offs))
    hi = int(max(int(fo) + dt.itemsize for fo, dt in zip(field_offs, dts)))
    width = hi - lo
    span = np.ndarray((len(d) - width + 1,), dtype=np.dtype((np.void, width)), buffer=d,
                      strides=(1,))
    for i in range(0, len(offs), _GATHER_RECORDS):
        rec = span[offs[i:i + _GATHER_RECORDS] + (3 + lo)]
        m = len(rec)
        for j in range(k):
            out[j][i:i + m] = np.ndarray((m,), dtype=dts[j], buffer=rec,
                                         offset=int(field_offs[j]) - lo, strides=(width,))


_MAX_WALK = 20_000      # vector_scan: at most this many chain breaks are walked one by one


def vector_scan(data: np.ndarray):
    """The record scan of a *clean* log in numpy, or None when the log is not that clean.

    Clean: the first record at byte 0, every record followed by the next one's header up to
    the end of the file (no junk), every message type defined by one FMT
    length before its first record.  Then the sequential scan (:func:`_scan`) accepts exactly
    these records, so the results are identical (the tests check it on the real logs); on
    anything else None is returned and the sequential scan decides.  This avoids loading
    numba (about 1 s per process) for the common case of an intact log.

    A last record cut short by the end of the file is the tail, as for the scanner.
    Returns ``(offsets, types, counts, tail_bytes)`` like :func:`scan_records` (nothing
    skipped), but the offsets are int32 in a file under 2 GiB.
    """
    data = np.asarray(data)
    n = len(data)
    if n < 3 or data[0] != HEAD1 or data[1] != HEAD2:
        return None
    c, ty, cand_counts = _candidates(data)          # candidate headers (some inside bodies)
    fm = c[_sparse_flatnonzero(ty == FMT_TYPE)]
    fm, nt, nl = _fmt_defs(data, fm[fm + FMT_LEN <= n])
    lengths = np.zeros(256, np.int64)
    lengths[nt] = nl
    # a type given two lengths (possibly by a false candidate inside a body): let the
    # sequential scan decide
    if np.any(lengths[nt] != nl):
        return None
    lengths[FMT_TYPE] = FMT_LEN
    # the records from byte 0 on: candidate i+1 follows candidate i nearly always; the
    # breaks are false candidates inside bodies, junk and the end of the file
    breaks = _breaks(c, ty, lengths)
    if len(breaks) <= _MAX_WALK:
        chain = _walk_chain(data, c, ty, lengths, breaks)
    else:
        chain = _reach_chain(data, c, lengths[ty])
    if chain is None:
        return None
    runs, cut, tail = chain
    if not runs:
        return None
    tail_t, tail_off = (int(ty[cut]), int(c[cut])) if cut >= 0 else (-1, n)
    if runs == [(0, len(c))]:
        offs, types, counts = c, ty, cand_counts
    else:
        gaps = [(b, a2) for (_, b), (a2, _) in zip(runs, runs[1:] + [(len(c), 0)])]
        left_out = np.concatenate([np.arange(a, b) for a, b in gaps])
        counts = cand_counts - np.bincount(ty[left_out], minlength=256)
        offs, types = _compact(c, runs), _compact(ty, runs)     # c and ty are ours
    # every type defined before its first record, by an FMT of the chain, with that length
    fm_ok, ntc, nlc = _fmt_defs(data, offs[_sparse_flatnonzero(types == FMT_TYPE)])
    if len(fm_ok) != len(fm) or not np.array_equal(fm_ok, fm):
        # a false FMT candidate set a length: only fine if it agrees with the chain's FMTs
        lc = np.zeros(256, np.int64)
        lc[ntc] = nlc
        lc[FMT_TYPE] = FMT_LEN
        used = np.r_[np.flatnonzero(counts), max(tail_t, 0)]
        if np.any(lc[used] != lengths[used]):
            return None
        nt = ntc
        fm = fm_ok
    first_fmt = np.full(256, n, np.int64)
    uf, fi = np.unique(nt, return_index=True)
    first_fmt[uf] = fm[fi]
    first_fmt[FMT_TYPE] = -1
    # a record before its FMT (the scanner skips it); only records up to the last first
    # definition of a present type can be that early
    last_def = int(first_fmt[np.flatnonzero(counts)].max())
    k = int(np.searchsorted(offs, offs.dtype.type(last_def), side="right"))
    if np.any(first_fmt[types[:k]] >= offs[:k]):
        return None
    if tail_t >= 0 and first_fmt[tail_t] >= tail_off:
        return None
    return offs, types, counts, tail


def _clean_end(data, end: int) -> int | None:
    """The tail after a last record ending at ``end`` when the scanner accepts that record
    and stops there: 0 at the end of the file, 1 or 2 bytes of the next header (a log cut
    short); None otherwise (junk)."""
    n = len(data)
    if end == n or end == n - 1:
        return n - end
    if end == n - 2 and data[end] == HEAD1 and data[end + 1] == HEAD2:
        return 2
    return None


def _breaks(c, ty, lengths, block: int = 1 << 16) -> np.ndarray:
    """The i where candidate i+1 does not follow candidate i: c[i+1] != c[i] + the length
    of type ty[i] (a block at a time: no temporaries the size of the log)."""
    out = [np.zeros(0, np.int64)]
    for a in range(0, len(c) - 1, block):
        b = min(len(c) - 1, a + block)
        follows = np.diff(c[a:b + 1]) == lengths[ty[a:b]]
        out.append(np.flatnonzero(~follows) + a)
    return np.concatenate(out)


def _compact(a: np.ndarray, runs) -> np.ndarray:
    """``np.concatenate([a[i:j] for i, j in runs])`` moved to the front of ``a`` itself, in
    blocks (no copy the size of the log); ``runs`` ascending."""
    w = 0
    for i, j in runs:
        if i != w:
            for k in range(i, j, 1 << 16):
                kk = min(j, k + (1 << 16))
                a[w + k - i:w + kk - i] = a[k:kk]
        w += j - i
    return a[:w]


def _walk_chain(data, c, ty, lengths, breaks):
    """The records among the candidates ``c`` (types ``ty``), for a chain with few breaks.

    Between two breaks the candidates follow each other (``c[i + 1]`` is ``c[i]`` plus the
    length of type ``ty[i]``); at a break the next record is looked up.  Returns
    ``(runs, cut, tail)``: the records are the candidates of the index ranges ``runs``
    [(start, stop)]; ``cut`` is the index of a last record cut short by the end of the file
    (-1: none), ``tail`` the bytes the scanner leaves at the end.  None when the records do
    not reach the end of the file (junk, or a type without a length).
    """
    n = len(data)
    runs = []
    stops = breaks.tolist() + [len(c) - 1]
    i = b = 0
    while True:
        while stops[b] < i:
            b += 1
        p = stops[b]                 # records i..p follow each other; what comes after p?
        lp = int(lengths[ty[p]])
        if lp < 3:
            return None              # a type no FMT has defined (yet)
        end = int(c[p]) + lp
        if end > n:                  # record p is cut short
            return runs + ([(i, p)] if p > i else []), p, n - int(c[p])
        if end >= n - 2:             # no header can start there
            tail = _clean_end(data, end)
            return None if tail is None else (runs + [(i, p + 1)], -1, tail)
        j = int(np.searchsorted(c, c.dtype.type(end)))    # typed: else c is converted
        if j == len(c) or c[j] != end:
            return None              # junk after record p
        runs.append((i, p + 1))
        i = j


def _reach_chain(data, c, ln):
    """:func:`_walk_chain` for a chain with many breaks, vectorised.

    Keeps the candidates reached from candidate 0: drops, until none is left, those that
    no kept candidate points to (false headers point on but are not pointed to)."""
    n = len(data)
    nxt = c + ln
    # index of the candidate at nxt: mostly the next one; a search only for the others
    j = np.arange(1, len(c) + 1)
    j[-1] = len(c) - 1
    miss = np.flatnonzero(c[j] != nxt)
    j[miss] = np.minimum(np.searchsorted(c, nxt[miss]), len(c) - 1)
    hit = (c[j] == nxt) & (ln >= 3)
    valid = np.ones(len(c), bool)
    for _ in range(64):
        inb = np.zeros(len(c), bool)
        inb[0] = True
        inb[j[valid & hit]] = True
        nv = valid & inb
        if np.array_equal(nv, valid):
            break
        valid = nv
    else:
        return None
    v = np.flatnonzero(valid)
    if not (np.all(hit[v[:-1]]) and np.array_equal(j[v[:-1]], v[1:]) and ln[v[-1]] >= 3):
        return None
    cut = -1
    if nxt[v[-1]] > n:
        cut = int(v[-1])
        tail = n - int(c[cut])
        v = v[:-1]
    else:
        tail = _clean_end(data, int(nxt[v[-1]]))
        if tail is None:
            return None
    # v as runs of consecutive indices
    if len(v) == 0:
        return [], cut, tail
    cuts = np.flatnonzero(np.diff(v) != 1) + 1
    starts = v[np.r_[0, cuts]].tolist()
    stops = (v[np.r_[cuts - 1, len(v) - 1]] + 1).tolist()
    return list(zip(starts, stops)), cut, tail


def _sparse_flatnonzero(mask: np.ndarray) -> np.ndarray:
    """np.flatnonzero(mask) for a mask with few True: the mask read 8 bytes at a time
    first, then only the words with a True are looked at."""
    m8 = len(mask) // 8 * 8
    words = np.flatnonzero(mask[:m8].view(np.uint64))
    idx = (words[:, None] * 8 + np.arange(8)).ravel()
    return np.r_[idx[mask[idx]], m8 + np.flatnonzero(mask[m8:])]


def _fmt_defs(data, fm):
    """(offsets, type, length) of the FMT records at fm that define a length (the rule of
    the scanner's length table: length >= 3, and FMT itself only as 89)."""
    nt = data[fm + 3].astype(np.int64)
    nl = data[fm + 4].astype(np.int64)
    ok = (nl >= 3) & ((nt != FMT_TYPE) | (nl == FMT_LEN))
    return fm[ok], nt[ok], nl[ok]


_SYNC = HEAD1 | (HEAD2 << 8)          # the two sync bytes read as one little-endian uint16


def _candidates(data: np.ndarray, chunk: int = 1 << 18):
    """Candidate record headers: ``(offsets, types, counts)`` of the p <= len - 3 with
    data[p:p+2] == A3 95, their type byte data[p+2], and how many of each type.

    The bytes are read as uint16 at even and at odd offsets (each pair compared at once)
    in cache-sized chunks, and the candidates written straight into their final arrays.
    Those are allocated for the worst case (a header every 2 bytes) but only the pages
    written are ever touched: fresh memory, not arithmetic, is what costs most here (so
    the offsets are int32 in a file under 2 GiB)."""
    data = np.ascontiguousarray(data)
    chunk += chunk & 1                         # chunks start at even offsets
    stop = len(data) - 2                       # candidates p < stop
    cap = max(stop, 0) // 2 + 1
    offs = np.empty(cap, np.int32 if len(data) < 2**31 - 2**16 else np.int64)
    types = np.empty(cap, np.uint8)
    counts = np.zeros(256, np.int64)
    even = np.empty(chunk // 2, bool)
    odd = np.empty(chunk // 2, bool)
    k = 0
    for lo in range(0, stop, chunk):
        hi = min(stop, lo + chunk)
        m = (hi - lo + 1) // 2                 # pairs q: p = lo + 2q and p = lo + 2q + 1
        e, o = even[:m], odd[:m]
        np.equal(np.ndarray((m,), "<u2", data, lo), _SYNC, out=e)
        np.equal(np.ndarray((m,), "<u2", data, lo + 1), _SYNC, out=o)
        if lo + 2 * m > hi:
            o[m - 1] = False                   # p = hi is the next chunk's
        np.logical_or(e, o, out=o)             # never both: A3 95 cannot start at p and p+1
        q = np.flatnonzero(o)
        p = offs[k:k + len(q)]
        np.multiply(q, 2, out=p)
        p += lo + 1
        p -= e[q]
        t = types[k:k + len(q)]
        t[:] = data[p + 2]
        counts += np.bincount(t, minlength=256)
        k += len(q)
    return offs[:k], types[:k], counts


_NP_K = {"scan": _np_scan, "gather": _np_gather, "extract": _np_extract}


def kernels(fast: bool) -> dict:
    """Compiled kernels when ``fast`` (and numba is there), else the numpy versions."""
    k = numba_kernels() if fast else None
    return k if k is not None else _NP_K


def time_ok_kernel(t: np.ndarray, thr: float, jump: float) -> np.ndarray:
    """Compiled when the kernels are loaded already (the numpy version is vectorised and
    not slower than loading numba for it)."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    k = _K if _K else None
    f = k["time_ok"] if k else _time_ok_np
    return f(t, float(thr), float(jump))


def _steps_within(t, lo: float, hi: float, block: int = 1 << 16) -> bool:
    """lo <= t[i+1] - t[i] <= hi for every i (False with a NaN), a block at a time."""
    for a in range(0, len(t) - 1, block):
        d = np.diff(t[a:a + block + 1])
        if not (d.min() >= lo and d.max() <= hi):
            return False
    return True


def _time_ok_np(t, thr, jump):
    n = len(t)
    keep = np.ones(n, bool)
    if n >= 3:
        if _steps_within(t, 0.0, min(thr, jump)):
            return keep     # non-decreasing, no step far enough for a spike, no jump
        d = np.diff(t)
        far = np.abs(d) > thr
        far_prev = np.r_[True, far]
        far_next = np.r_[far, True]
        spikes = np.flatnonzero(far_prev & far_next).tolist()
        for i in spikes:
            lo, hi = max(0, i - 5), min(n, i + 6)
            if abs(t[i] - np.median(t[lo:hi])) > thr:
                keep[i] = False
        if not spikes and not (d < 0).any() and not (d > jump).any() and not np.isnan(d).any():
            return keep     # no spike, non-decreasing, no jump: what the steps below give
    idx = np.flatnonzero(keep)
    tt = t[idx]
    mono = tt >= np.maximum.accumulate(tt) if len(tt) else np.zeros(0, bool)
    idx, tt = idx[mono], tt[mono]
    if len(tt) > 1:
        cut = np.flatnonzero(np.diff(tt) > jump) + 1
        if len(cut):
            bounds = np.r_[0, cut, len(tt)]
            k = int(np.argmax(np.diff(bounds)))
            idx = idx[bounds[k]:bounds[k + 1]]
    out = np.zeros(n, bool)
    out[idx] = True
    return out


@dataclass
class ScanResult:
    """Where the records are.  ``offsets[i]`` is the file offset of record i (its header),
    ``types[i]`` its message type id; in file order."""

    offsets: np.ndarray
    types: np.ndarray
    bytes_skipped: int
    tail_bytes: int
    counts: np.ndarray
    records_bad: int = 0       # record headers whose record did not end at a next header
    salvaged_fmt: np.ndarray | None = None   # offsets of FMT records cut by junk, length kept


def scan_records(data: np.ndarray, k: dict | None = None) -> ScanResult:
    """Find every record of a DataFlash byte array (uint8), see the module docstring.

    ``k``: the kernels to use (:func:`kernels`); default by the size of ``data``."""
    k = k or kernels(len(data) >= NUMBA_MIN_BYTES)
    scan = k["scan"]
    # one pass into buffers sized for records of >= 12 bytes on average (only the pages
    # written are ever touched); a second pass only if the log has more records than that
    cap = len(data) // 12 + 1024
    offs = np.empty(cap, np.int64)
    types = np.empty(cap, np.uint8)
    salv = np.empty(256, np.int64)
    nrec, skipped, tail, counts, bad, nsalv = scan(data, True, offs, types, salv)
    if nrec > cap:
        offs = np.empty(nrec, np.int64)
        types = np.empty(nrec, np.uint8)
        nrec, skipped, tail, counts, bad, nsalv = scan(data, True, offs, types, salv)
    return ScanResult(offs[:nrec], types[:nrec], int(skipped), int(tail), counts, int(bad),
                      salv[:nsalv].copy())


def gather_bodies(data: np.ndarray, offsets: np.ndarray, width: int,
                  k: dict | None = None) -> np.ndarray:
    """(n, width) uint8 copy of the record bodies (header skipped) at ``offsets``."""
    gather = (k or kernels(False))["gather"]
    return gather(data, np.ascontiguousarray(offsets, dtype=np.int64), 3, int(width))


# ----------------------------------------------------------------------------------------
# FMT table
# ----------------------------------------------------------------------------------------

def _to_str(b: bytes) -> str:
    """pymavlink's string rule: decode utf-8 (else latin-1), then cut at the first NUL."""
    try:
        s = b.decode("utf-8")
    except UnicodeDecodeError:
        s = b.decode("ISO-8859-1")
    i = s.find("\0")
    return s if i < 0 else s[:i]


@dataclass
class MsgFormat:
    """One FMT definition of a message type.

    ``problem`` is None when the records can be decoded, else why not (unsupported format
    char, length disagreeing with the format).  ``start``: file offset of the FMT record;
    the definition holds for records of ``type_id`` from there to the next redefinition.
    """

    type_id: int
    name: str
    length: int
    format: str
    columns: tuple[str, ...]
    start: int
    problem: str | None = None
    instance_field: str | None = None
    units: str | None = None

    @property
    def decodable(self) -> bool:
        return self.problem is None

    def dtype(self) -> np.dtype:
        names, formats = [], []
        for i, ch in enumerate(self.format):
            names.append(f"f{i}")
            formats.append(_FORMATS[ch][0])
        return np.dtype({"names": names, "formats": formats})


def parse_format(type_id: int, length: int, name: bytes, fmt: bytes, cols: bytes,
                 start: int) -> MsgFormat:
    """A :class:`MsgFormat` from the raw FMT fields, checking it can be decoded."""
    sname = _to_str(name)
    sfmt = _to_str(fmt)
    scols = _to_str(cols)
    columns = tuple(scols.split(",")) if scols else ()
    mf = MsgFormat(type_id, sname, int(length), sfmt, columns, int(start))
    bad = [c for c in sfmt if c not in _FORMATS]
    if bad:
        mf.problem = f"unsupported format char {bad[0]!r} in {sname or type_id}"
    else:
        size = sum(_FORMATS[c][1] for c in sfmt) + 3
        if size != length:
            mf.problem = (f"{sname} format {sfmt!r} is {size} bytes but FMT says {length}")
        elif len(columns) > len(sfmt):
            mf.problem = f"{sname} has more columns than format chars"
    return mf


class DataFlashLog:
    """A scanned DataFlash log: its records, formats and a bulk decoder.

    Parameters
    ----------
    data : numpy.ndarray
        The whole file as uint8.
    fast : bool, optional
        Use the compiled (numba) kernels; default: for files of NUMBA_MIN_BYTES or more.
        Both paths give identical results.

    Attributes
    ----------
    offsets, types : numpy.ndarray
        File offset and type id of every record, in file order (the offsets are int32 when
        an intact file under 2 GiB was scanned in numpy, else int64).
    """

    def __init__(self, data: np.ndarray, fast: bool | None = None):
        self.data = data
        sr = None
        if fast is None:
            # an intact log is scanned and decoded in numpy, without loading numba at all
            vs = vector_scan(data)
            if vs is not None:
                sr = ScanResult(vs[0], vs[1], 0, vs[3], vs[2], 0)
                fast = False
            else:
                fast = len(data) >= NUMBA_MIN_BYTES
        self._k = kernels(fast)
        self.fast = self._k is _K
        if sr is None:
            sr = scan_records(data, self._k)
        self.offsets = sr.offsets
        self.types = sr.types
        self.bytes_skipped = sr.bytes_skipped
        self.tail_bytes = sr.tail_bytes
        self.records_bad = sr.records_bad
        self.salvaged_fmt = sr.salvaged_fmt if sr.salvaged_fmt is not None else \
            np.empty(0, np.int64)
        self.type_counts = sr.counts
        self.problems: list[str] = []
        self._defs: dict[int, list[MsgFormat]] = {}     # type id -> definitions in file order
        self._grouped = None        # compiled: every type's offsets by one counting sort
        self._by_type: dict[int, np.ndarray] = {}     # numpy: the types asked for so far
        self._read_formats()

    # -- formats -------------------------------------------------------------------------
    def _read_formats(self) -> None:
        fmt_offs = self._type_offsets(FMT_TYPE)
        salv = self.salvaged_fmt
        if len(fmt_offs) == 0 and len(salv) == 0:
            return
        offs = np.concatenate([fmt_offs, salv])
        is_salv = np.r_[np.zeros(len(fmt_offs), bool), np.ones(len(salv), bool)]
        order = np.argsort(offs, kind="stable")
        offs, is_salv = offs[order], is_salv[order]
        b = gather_bodies(self.data, offs, FMT_LEN - 3, self._k)
        for off, row, sv in zip(offs.tolist(), b, is_salv.tolist()):
            tid, ln = int(row[0]), int(row[1])
            # the same rule the scanner applied to its length table
            if ln < 3 or (tid == FMT_TYPE and ln != FMT_LEN):
                continue
            mf = parse_format(tid, ln, row[2:6].tobytes(), row[6:22].tobytes(),
                              row[22:86].tobytes(), off)
            if sv:
                cols = row[22:86].tobytes().split(b"\0", 1)[0]
                if not cols or any(c < 32 or c > 126 for c in cols) or \
                        len(cols.split(b",")) != len(mf.format):
                    mf.problem = f"FMT of {mf.name} damaged (columns unreadable)"
                    mf.columns = ()
            defs = self._defs.setdefault(tid, [])
            if defs:
                prev = defs[-1]
                if (prev.name, prev.length, prev.format, prev.columns) == \
                        (mf.name, mf.length, mf.format, mf.columns):
                    continue        # the same definition repeated
                mf.instance_field, mf.units = prev.instance_field, prev.units
            defs.append(mf)
        for defs in self._defs.values():
            for d in defs:
                if d.problem and d.problem not in self.problems:
                    self.problems.append(d.problem)
        self._read_fmtu()

    def _read_fmtu(self) -> None:
        tab = self.decode("FMTU", ["FmtType", "UnitIds"])
        if not tab or "FmtType" not in tab or "UnitIds" not in tab:
            return
        for tid, units in zip(tab["FmtType"].tolist(), tab["UnitIds"]):
            for d in self._defs.get(int(tid), []):
                d.units = units
                i = units.find("#")
                if 0 <= i < len(d.columns):
                    d.instance_field = d.columns[i]

    def definitions(self, name: str) -> list[MsgFormat]:
        """Every FMT definition named ``name`` (usually one)."""
        return [d for defs in self._defs.values() for d in defs if d.name == name]

    def format(self, name: str) -> MsgFormat | None:
        """The (last) decodable definition of ``name``, or None."""
        ds = [d for d in self.definitions(name) if d.decodable]
        return ds[-1] if ds else None

    def names(self) -> list[str]:
        return sorted({d.name for defs in self._defs.values() for d in defs})

    def _type_offsets(self, tid: int) -> np.ndarray:
        """Offsets of the records of type ``tid``, in file order."""
        if self.fast:
            if self._grouped is None:
                self._grouped = self._k["group"](self.types, self.offsets,
                                                 self.type_counts.astype(np.int64))
            g, start = self._grouped
            return g[start[tid]:start[tid + 1]]
        # numpy: only the few types a reader asks for, not a sort of all the records
        if tid not in self._by_type:
            count = int(self.type_counts[tid])
            if count == 0:
                offs = np.empty(0, self.offsets.dtype)
            elif 16 * count < len(self.types):      # a rare type: a sparse search
                offs = self.offsets[_sparse_flatnonzero(self.types == tid)]
            else:
                offs = self.offsets[self.types == tid]
            self._by_type[tid] = offs
        return self._by_type[tid]

    def record_offsets(self, name: str) -> list[tuple[MsgFormat, np.ndarray]]:
        """(definition, record offsets) for each definition of ``name``."""
        out = []
        for tid, defs in self._defs.items():
            offs = None
            for k, d in enumerate(defs):
                if d.name != name:
                    continue
                if offs is None:
                    offs = self._type_offsets(tid)
                # the keys in the offsets' type (an int key would convert int32 offsets)
                lo = 0 if k == 0 else np.searchsorted(offs, offs.dtype.type(d.start))
                hi = len(offs) if k + 1 == len(defs) else \
                    np.searchsorted(offs, offs.dtype.type(defs[k + 1].start))
                out.append((d, offs[lo:hi]))
        return out

    def record_lengths(self) -> np.ndarray:
        """Length in bytes of every accepted record (header included), as the scan framed it.

        ``record_lengths().sum() + bytes_skipped + tail_bytes == len(data)`` always.
        """
        out = np.zeros(len(self.offsets), np.int64)
        out[self.types == FMT_TYPE] = FMT_LEN
        for tid, defs in self._defs.items():
            if tid == FMT_TYPE:
                continue
            idx = np.flatnonzero(self.types == tid)
            starts = np.array([d.start for d in defs])
            k = np.searchsorted(starts, self.offsets[idx], side="right") - 1
            lens = np.array([d.length for d in defs])
            out[idx] = lens[np.clip(k, 0, None)]
        return out

    def count(self, name: str) -> int:
        """How many records of message ``name``."""
        n = 0
        for tid, defs in self._defs.items():
            if all(d.name == name for d in defs):
                n += int(self.type_counts[tid])      # no need to find the records
            elif any(d.name == name for d in defs):
                n += sum(len(o) for d, o in self.record_offsets(name) if d.type_id == tid)
        return n

    # -- decoding ------------------------------------------------------------------------
    def numeric_columns(self, name: str) -> list[str]:
        """Columns of ``name`` that :meth:`blocks` can read (numeric, in every definition)."""
        common = None
        for d, o in self.record_offsets(name):
            if not d.decodable or len(o) == 0:
                continue
            cs = [c for c in d.columns if c and d.format[d.columns.index(c)] in _KIND_CODE]
            common = cs if common is None else [c for c in common if c in cs]
        return common or []

    def blocks(self, name: str, columns: list[str], split: str | None = None,
               extra_rows: int = 0) -> list[tuple[int | None, np.ndarray, np.ndarray]]:
        """The fast path: numeric columns as one float64 block per instance.

        Returns ``[(instance, block, offsets)]``: ``block[j]`` is ``columns[j]`` for the
        records at ``offsets`` (file order), values identical to :meth:`decode` as float64
        (pymavlink scaling applied), read straight from the bytes by one compiled pass; then
        ``extra_rows`` uninitialised rows for the caller.  ``split``: an integer column to
        group the records by (instance None when absent).  All ``columns`` must be in
        :meth:`numeric_columns`.
        """
        parts = [(d, o) for d, o in self.record_offsets(name) if d.decodable and len(o)]
        if not parts:
            return []
        groups: dict = {}
        for d, offs in parts:
            if split is None or split not in d.columns:
                groups.setdefault(None, []).append((d, offs, None))
                continue
            blk, v = self._extract(d, offs, columns, extra_rows, split=split)   # one gather
            lo, hi = v.min(), v.max()
            if lo == hi:                      # one instance (the usual case): no copies
                groups.setdefault(int(lo), []).append((d, offs, blk))
                continue
            iv = v.astype(np.int64)
            for key in np.unique(iv).tolist():
                sel = iv == key
                groups.setdefault(int(key), []).append((d, offs[sel], blk[:, sel]))
        out = []
        for key, items in groups.items():
            blks = [self._extract(d, o, columns, extra_rows) if b is None else b
                    for d, o, b in items]
            if len(items) == 1:
                blk, offs = blks[0], items[0][1]
            else:
                offs = np.concatenate([o for _, o, _ in items])
                order = np.argsort(offs, kind="stable")
                blk = np.concatenate(blks, axis=1)[:, order]
                offs = offs[order]
            out.append((key, blk, offs))
        out.sort(key=lambda x: (x[0] is not None, x[0] if x[0] is not None else 0))
        return out

    def _extract(self, d: MsgFormat, offs: np.ndarray, columns: list[str], extra_rows: int,
                 split: str | None = None):
        """The float64 block of ``columns`` (then ``extra_rows`` rows) at ``offs``; with
        ``split``, ``(block, values of split)`` read in the same pass (as bytes for a byte
        column on the numpy path: a float64 row of 1.4 M IMU records is 11 MB of fresh
        memory, which costs more than reading it)."""
        sizes = np.cumsum([0] + [_FORMATS[ch][1] for ch in d.format])
        names = columns if split is None else [split] + columns
        idx = [d.columns.index(c) for c in names]
        fo = np.array([sizes[i] for i in idx], np.int64)
        kd = np.array([_KIND_CODE[d.format[i]] for i in idx], np.int64)
        n = len(offs)
        if split is not None and not self.fast and d.format[idx[0]] in "BbM":
            blk = np.empty((len(columns) + extra_rows, n), np.float64)
            rows = [np.empty(n, _KIND_NP[int(kd[0])])] + list(blk)
        else:
            rows = np.empty((len(names) + extra_rows, n), np.float64)
            blk = rows if split is None else rows[1:]
        if self.fast:
            offs = np.ascontiguousarray(offs, np.int64)     # the compiled kernel's type
        self._k["extract"](self.data, offs, fo, kd, rows)
        for j, i in enumerate(idx):
            mult = _FORMATS[d.format[i]][2]
            if mult is not None:
                rows[j] /= (1.0 / mult)       # as pymavlink: v /= 1/mult
        return blk if split is None else (blk, rows[0])

    def decode(self, name: str, columns: list[str] | None = None) -> dict:
        """Decode every record of message ``name``, pymavlink-identical values.

        Returns a dict column -> array (numeric columns: numpy arrays, float64 for floats and
        scaled chars, integer dtypes otherwise; strings: lists of str; ``a``: (n, 32) int16)
        plus ``"_offset"`` (file offsets of the records), in file order.  Only the columns
        present in every decodable definition are returned.  Empty dict when there is no
        decodable record.  ``columns``: only these (those absent are left out).
        """
        parts = []
        for d, offs in self.record_offsets(name):
            if not d.decodable or len(offs) == 0:
                continue
            parts.append((d, offs))
        if not parts:
            return {}
        common = None
        for d, _ in parts:
            cs = [c for c in d.columns if c]
            common = cs if common is None else [c for c in common if c in cs]
        if columns is not None:
            common = [c for c in common if c in columns]
        with np.errstate(all="ignore"):        # signalling NaNs in damaged floats
            tables = [_decode_part(self.data, d, offs, common, self._k) for d, offs in parts]
        if len(tables) == 1:
            return tables[0]
        out = {}
        order = np.argsort(np.concatenate([t["_offset"] for t in tables]), kind="stable")
        for k in tables[0]:
            vals = [t[k] for t in tables]
            if isinstance(vals[0], list):
                flat = [x for v in vals for x in v]
                out[k] = [flat[i] for i in order]
            else:
                out[k] = np.concatenate(vals)[order]
        return out


def _decode_part(data: np.ndarray, d: MsgFormat, offs: np.ndarray, columns: list[str],
                 k: dict) -> dict:
    width = d.length - 3
    raw = gather_bodies(data, offs, width, k)
    rec = raw.view(d.dtype()).reshape(-1)
    out: dict = {"_offset": offs}
    for c in columns:
        i = d.columns.index(c)
        ch = d.format[i]
        v = rec[f"f{i}"]
        mult = _FORMATS[ch][2]
        if ch in STRING_CHARS:
            out[c] = [_to_str(x) for x in v.tolist()] if v.dtype.itemsize else []
            # numpy 'S' drops trailing NULs only; _to_str cuts at the first NUL like pymavlink
        elif ch == "a":
            out[c] = np.array(v, dtype=np.int16)
        elif mult is not None:
            # pymavlink: v /= (1/mult) for 0 < mult < 1 (more accurate than v*mult)
            out[c] = v.astype(np.float64) / (1.0 / mult)
        elif ch in "fdg":
            out[c] = v.astype(np.float64)
        else:
            out[c] = v.astype(v.dtype.newbyteorder("="))
    return out
