"""Fast CSV writing of float tables (fuse's outputs: hundreds of thousands of rows).

A compiled formatter (numba, ``nogil`` so several tables are written in parallel threads)
prints every value like Python's ``'%.12g' % x`` (12 significant digits: relative rounding
below 5e-12, i.e. 5e-9 m at 1000 m) and time columns like ``'%.9f' % x`` with trailing zeros
removed (nanoseconds: the log's own clock, TimeUS / time_boot_ms / timestamp, survives
exactly).  NaN is an empty cell, as docs/design.md's CSV has it; infinities are ``inf``/``-inf``.

The value is scaled by a power of ten and rounded to an integer mantissa, so the digits
equal the correctly rounded ones except when the scaled value lands within an ulp of a
rounding tie (about 3 in 100 000 random values): the last digit is then one off (relative
error still below 1e-11).  The tests check this against Python's formatting
(:func:`format_value`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: significant digits of value columns, decimals of time columns
SIG_DIGITS = 12
TIME_DECIMALS = 9
#: columns printed with fixed decimals (times on the log's clock)
TIME_COLUMNS = ("time_s", "t_s")

from ..core._jit import njit

_P10 = np.array([10.0 ** k for k in range(23)])    # exact in binary64 up to 1e22


_P10U = np.array([10 ** k for k in range(20)], dtype=np.uint64)
_LUT = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), np.uint8).copy()


@njit(cache=True, nogil=True)
def _digits(dig, m, nd, lut):
    """The nd decimal digits of the uint64 m (leading zeros kept) into dig[0:nd], as ASCII;
    two digits per division by the constant 100."""
    hundred = np.uint64(100)
    i = nd
    while i >= 2:
        q = m // hundred
        r = np.intp(m - q * hundred)
        dig[i - 2] = lut[2 * r]
        dig[i - 1] = lut[2 * r + 1]
        m = q
        i -= 2
    if i == 1:
        dig[0] = 48 + np.intp(m % np.uint64(10))


@njit(cache=True, nogil=True)
def _format_table(cols, is_time, sig, dec, text, buf, ends):
    """Rows of the (k, n) float array ``cols`` as CSV lines into buf; returns the length;
    ends[r] gets the position of row r's newline.  Values have ``sig`` significant digits,
    times ``dec`` decimals.  ``text`` is (bidx, bdata, bstart, blen): column j with
    ``bidx[j] = b >= 0`` is text already written: row r's cell is
    bdata[bstart[b, r]:bstart[b, r] + blen[b, r]] (cols[j] is not read).

    The cell writers are inlined (``inline="always"``) and read the tables of powers of ten
    and digit pairs as globals (compile-time constants): calls between compiled functions
    pass every array argument as a struct, which here cost more than the formatting."""
    bidx, bdata, bstart, blen = text
    k, n = cols.shape
    dig = np.empty(24, np.uint8)
    pos = 0
    for r in range(n):
        for j in range(k):
            if j:
                buf[pos] = 44                   # ,
                pos += 1
            b = bidx[j]
            if b >= 0:
                a = bstart[b, r]
                ln = blen[b, r]
                for i in range(ln):
                    buf[pos + i] = bdata[a + i]
                pos += ln
                continue
            x = cols[j, r]
            if x != x:                          # NaN: an empty cell
                continue
            if x < 0 or (x == 0.0 and math.copysign(1.0, x) < 0):
                buf[pos] = 45                   # -
                pos += 1
                x = -x
            if x == math.inf:
                buf[pos] = 105
                buf[pos + 1] = 110
                buf[pos + 2] = 102
                pos += 3
            elif is_time[j] and x < 9.0e15:
                pos = _put_fixed(buf, pos, x, dec, dig)
            elif x == 0.0:
                buf[pos] = 48
                pos += 1
            else:                               # %.17g: a time beyond 9e15
                pos = _put_general(buf, pos, x, sig if not is_time[j] else 17, dig)
        ends[r] = pos
        buf[pos] = 10
        pos += 1
    return pos


@njit(cache=True, nogil=True, inline="always")
def _put_fixed(buf, pos, x, dec, dig):
    """x >= 0 as '%.{dec}f' without trailing zeros at buf[pos]; returns the new position."""
    p10, p10u, lut = _P10, _P10U, _LUT
    ip = math.floor(x)                          # x - floor(x) is exact
    fr = np.uint64(np.rint((x - ip) * p10[dec]))
    ipi = np.uint64(ip)
    if fr >= p10u[dec]:
        fr = fr - p10u[dec]
        ipi = ipi + np.uint64(1)
    nd = 1
    while nd < 19 and ipi >= p10u[nd]:
        nd += 1
    _digits(dig, ipi, nd, lut)
    for i in range(nd):
        buf[pos + i] = dig[i]
    pos += nd
    if fr > np.uint64(0):
        _digits(dig, fr, dec, lut)
        nf = dec
        while dig[nf - 1] == 48:
            nf -= 1
        buf[pos] = 46
        for i in range(nf):
            buf[pos + 1 + i] = dig[i]
        pos += 1 + nf
    return pos


@njit(cache=True, nogil=True, inline="always")
def _mantissa(x, s):
    """(m, e): x > 0 is m * 10^(e - s + 1) rounded to the s-digit integer m; log10 may be
    off by one: corrected."""
    p10, p10u = _P10, _P10U
    e = int(math.floor(math.log10(x)))
    m = np.uint64(0)
    for _ in range(3):
        kk = s - 1 - e
        if 0 <= kk <= 22:
            y = x * p10[kk]
        elif -22 <= kk < 0:
            y = x / p10[-kk]
        elif kk > 300:                  # subnormal x: 10^kk alone would overflow
            y = (x * 1e300) * 10.0 ** (kk - 300)
        else:
            y = x * 10.0 ** kk
        m = np.uint64(np.rint(y))
        if m >= p10u[s]:
            e += 1
        elif m < p10u[s - 1]:
            e -= 1
        else:
            break
    if m >= p10u[s]:                    # rounding carried into a new digit
        m = m // np.uint64(10)
        e += 1
    return m, e


@njit(cache=True, nogil=True, inline="always")
def _put_general(buf, pos, x, s, dig):
    """x > 0 as '%.{s}g' at buf[pos]; returns the new position."""
    lut = _LUT
    m, e = _mantissa(x, s)
    _digits(dig, m, s, lut)
    nd = s
    while nd > 1 and dig[nd - 1] == 48:  # %g strips trailing zeros
        nd -= 1
    if 0 <= e < s:                      # fixed, point after e + 1 digits
        ni = e + 1
        for i in range(ni):
            buf[pos + i] = dig[i] if i < nd else 48
        pos += ni
        if nd > ni:
            buf[pos] = 46
            for i in range(ni, nd):
                buf[pos + 1 + i - ni] = dig[i]
            pos += 1 + nd - ni
    elif -4 <= e < 0:                   # fixed, 0.000ddd
        buf[pos] = 48
        buf[pos + 1] = 46
        pos += 2
        for i in range(-e - 1):
            buf[pos + i] = 48
        pos += -e - 1
        for i in range(nd):
            buf[pos + i] = dig[i]
        pos += nd
    else:                               # d.ddde+XX
        pos = _put_exponent_form(buf, pos, dig, nd, e)
    return pos


@njit(cache=True, nogil=True, inline="always")
def _put_exponent_form(buf, pos, dig, nd, e):
    """The nd digits in dig as d.ddde+XX (at least two exponent digits) at buf[pos]."""
    lut = _LUT
    buf[pos] = dig[0]
    pos += 1
    if nd > 1:
        buf[pos] = 46
        for i in range(1, nd):
            buf[pos + i] = dig[i]
        pos += nd
    buf[pos] = 101
    buf[pos + 1] = 45 if e < 0 else 43
    pos += 2
    ae = -e if e < 0 else e
    ne = 3 if ae >= 100 else 2
    _digits(dig, np.uint64(ae), ne, lut)
    for i in range(ne):
        buf[pos + i] = dig[i]
    pos += ne
    return pos


#: bytes per value that always suffice: sign, 17 digits, point, exponent e-308, comma
_MAX_CELL = 28


#: width of a UTC time cell, 2026-01-01T00:00:05.250Z
ISO_WIDTH = 24


@njit(cache=True, inline="always")
def _two_digits(out, o, v):
    """v (0-99) as two ASCII digits at out[o], out[o + 1]."""
    out[o] = 48 + v // 10
    out[o + 1] = 48 + v % 10


@njit(cache=True, nogil=True)
def _iso_lines(ms, out):
    """Newline-terminated ISO 8601 UTC times (ISO_WIDTH + 1 bytes each) of milliseconds since
    1970-01-01T00:00:00Z (proleptic Gregorian, years 0-9999), civil-from-days after
    H. Hinnant."""
    w = 25
    for r in range(len(ms)):
        v = ms[r]
        days = v // 86400000
        rem = v - days * 86400000
        z = days + 719468
        era = (z if z >= 0 else z - 146096) // 146097
        doe = z - era * 146097
        yoe = (doe - doe // 1460 + doe // 36524 - doe // 146096) // 365
        y = yoe + era * 400
        doy = doe - (365 * yoe + yoe // 4 - yoe // 100)
        mp = (5 * doy + 2) // 153
        d = doy - (153 * mp + 2) // 5 + 1
        m = mp + 3 if mp < 10 else mp - 9
        if m <= 2:
            y += 1
        hh = rem // 3600000
        mi = (rem // 60000) % 60
        ss = (rem // 1000) % 60
        mss = rem % 1000
        o = r * w
        out[o] = 48 + (y // 1000) % 10
        out[o + 1] = 48 + (y // 100) % 10
        out[o + 2] = 48 + (y // 10) % 10
        out[o + 3] = 48 + y % 10
        out[o + 4] = 45
        _two_digits(out, o + 5, m)
        out[o + 7] = 45
        _two_digits(out, o + 8, d)
        out[o + 10] = 84                          # T
        _two_digits(out, o + 11, hh)
        out[o + 13] = 58
        _two_digits(out, o + 14, mi)
        out[o + 16] = 58
        _two_digits(out, o + 17, ss)
        out[o + 19] = 46
        out[o + 20] = 48 + mss // 100
        out[o + 21] = 48 + (mss // 10) % 10
        out[o + 22] = 48 + mss % 10
        out[o + 23] = 90                          # Z
        out[o + 24] = 10


def _datetime_block(values) -> tuple[np.ndarray, np.ndarray]:
    """A datetime64 column (UTC) as newline-terminated ISO 8601 lines, milliseconds, Z; and
    the positions of the newlines."""
    ms = np.asarray(values).astype("datetime64[ms]").astype(np.int64)
    out = np.empty(len(ms) * (ISO_WIDTH + 1), np.uint8)
    _iso_lines(ms, out)
    return out, np.arange(1, len(ms) + 1, dtype=np.int64) * (ISO_WIDTH + 1) - 1


def _text_block(values) -> tuple[np.ndarray, np.ndarray]:
    """A text column (strings without commas, quotes or newlines: ISO times, status words)
    as newline-terminated lines; and the positions of the newlines."""
    tb = np.asarray(values).astype("S")
    n = len(tb)
    if n == 0:
        return np.zeros(0, np.uint8), np.zeros(0, np.int64)
    w = tb.dtype.itemsize
    lens = np.char.str_len(tb)
    if w and lens.min() == w:                     # one width (ISO times): vectorised
        out = np.empty((n, w + 1), np.uint8)
        out[:, :w] = np.frombuffer(tb.tobytes(), np.uint8).reshape(n, w)
        out[:, w] = 10
        return out.reshape(-1), np.arange(1, n + 1, dtype=np.int64) * (w + 1) - 1
    ends = np.cumsum(lens.astype(np.int64) + 1) - 1
    return np.frombuffer((b"\n".join(tb.tolist()) + b"\n"), np.uint8), ends


class Coded:
    """A text column given as integer codes into a few labels (fused.csv's status: the names
    of the filter's codes), written without making a string per row."""

    def __init__(self, codes, labels):
        self.codes = np.asarray(codes)
        self.labels = tuple(labels)

    def __len__(self):
        return len(self.codes)

    def __getitem__(self, sl):
        return Coded(self.codes[sl], self.labels)

    def __array__(self, dtype=None, copy=None):
        out = np.asarray(self.labels, dtype=object)[np.asarray(self.codes, np.int64)]
        return out if dtype is None else out.astype(dtype)

    @property
    def ndim(self):
        return 1


def _coded_block(v: Coded) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bytes, per-row start, per-row length) of a Coded column's cells."""
    enc = [str(x).encode() for x in v.labels]
    lens = np.array([len(e) for e in enc], np.int64)
    first = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
    codes = np.asarray(v.codes, np.int64)
    if len(codes) and (codes.min() < 0 or codes.max() >= len(enc)):
        raise ValueError("a code of a Coded column has no label")
    return np.frombuffer(b"".join(enc) or b"\0", np.uint8), first[codes], lens[codes]


def _lines_cells(block: tuple[np.ndarray, np.ndarray]):
    """(bytes, per-row start, per-row length) of a newline-terminated block's lines."""
    data, ends = block
    starts = np.empty(len(ends), np.int64)
    if len(ends):
        starts[0] = 0
        starts[1:] = ends[:-1] + 1
    return data, starts, ends - starts


def _format(cols: dict) -> tuple[bytes, np.ndarray]:
    """(header line, uint8 array of the rows) of a dict of equal-length 1-D columns: float
    columns, text columns (numpy strings, e.g. a status word, or :class:`Coded`) and
    datetime64 columns (UTC, written as ISO 8601 with milliseconds and Z, e.g. time_utc)
    anywhere: the text cells made first, then every row in one pass."""
    names = list(cols)
    head = (",".join(names) + "\n").encode()
    text = [c for c, v in cols.items()
            if isinstance(v, Coded) or np.asarray(v).dtype.kind in "USOM"]
    if not text:
        return head, _float_lines(cols)[0]
    n = len(cols[names[0]])
    if any(len(cols[c]) != n for c in names):
        raise ValueError("every column must have one value per row")
    cells = []
    for c in text:
        v = cols[c]
        if isinstance(v, Coded):
            cells.append(_coded_block(v))
        else:
            v = np.asarray(v)
            cells.append(_lines_cells(_datetime_block(v) if v.dtype.kind == "M" else _text_block(v)))
    off = np.cumsum([0] + [len(d) for d, _, _ in cells[:-1]]).astype(np.int64)
    bdata = np.concatenate([d for d, _, _ in cells])
    bstart = np.empty((len(cells), n), np.int64)
    blen = np.empty((len(cells), n), np.int64)
    for b, (_, st, ln) in enumerate(cells):
        bstart[b] = st + off[b]
        blen[b] = ln
    bidx = np.full(len(names), -1, np.int64)
    for b, c in enumerate(text):
        bidx[names.index(c)] = b
    floats = {c: (cols[c] if c not in text else None) for c in names}
    width = int(sum(int(blen[b].max()) + 1 for b in range(len(cells)))) if n else 0
    return head, _float_lines(floats, (bidx, bdata, bstart, blen, width))[0]


def _float_lines(cols: dict, cells=None) -> tuple[np.ndarray, np.ndarray]:
    """The rows of float columns as newline-terminated CSV lines, and the newlines' places.
    ``cells``: (bidx, bdata, bstart, blen, width) of text cells already made, their columns
    None in ``cols`` (see :func:`_format_table`); width: a row's widest text and its commas."""
    names = list(cols)
    if cells is None:
        n = len(next(iter(cols.values()))) if names else 0
        bidx = np.full(len(names), -1, np.int64)
        bdata, bstart, blen, width = np.zeros(1, np.uint8), np.zeros((0, n), np.int64), \
            np.zeros((0, n), np.int64), 0
    else:
        bidx, bdata, bstart, blen, width = cells
        n = bstart.shape[1]
    arr = np.empty((len(names), n), np.float64)
    for j, c in enumerate(names):
        if bidx[j] < 0:
            arr[j] = np.asarray(cols[c], dtype=np.float64)
    is_time = np.array([c in TIME_COLUMNS for c in names], np.bool_)
    nf = int(np.count_nonzero(bidx < 0))
    buf = np.empty(max(n * (nf * _MAX_CELL + 1 + width), 1), np.uint8)
    ends = np.empty(n, np.int64)
    used = _format_table(arr, is_time, SIG_DIGITS, TIME_DECIMALS, (bidx, bdata, bstart, blen),
                         buf, ends)
    return buf[:used], ends


def format_csv(cols: dict) -> bytes:
    """The CSV text (header and rows) of a dict of equal-length 1-D columns (see _format)."""
    head, rows = _format(cols)
    return head + rows.tobytes()


def format_value(x: float, time: bool = False) -> str:
    """One value as :func:`format_csv` prints it, by Python's formatting (the reference)."""
    if x != x:
        return ""
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if time and abs(x) < 9.0e15:
        s = f"{x:.{TIME_DECIMALS}f}"
        s = s.rstrip("0").rstrip(".") if "." in s else s
        return "-0" if s == "-0" else s
    return f"{x:.{17 if time else SIG_DIGITS}g}"


#: rows below which a table is formatted in one piece
SPLIT_ROWS = 50_000


def write_csv_tables(tables: list, workers: int = 3) -> None:
    """Write several (cols, path) tables as CSV, formatted in parallel threads (the formatter
    releases the GIL): a long table in blocks of rows, so that the pieces are about equal
    (fuse's fused.csv has three times the columns of the others); each file's blocks are
    written in order, so the bytes are those of :func:`write_csv_table`."""
    from concurrent.futures import ThreadPoolExecutor

    sizes = [len(next(iter(c.values()))) if c else 0 for c, _ in tables]
    work = [n * max(len(c), 1) for (c, _), n in zip(tables, sizes)]
    piece = max(sum(work) / max(2 * workers, 1), 1.0)

    def rows(cols, lo=None, hi=None):
        if lo is not None:
            cols = {k: v[lo:hi] for k, v in cols.items()}
        return _format(cols)[1]

    with ThreadPoolExecutor(max_workers=workers) as ex:
        futs = []
        for (cols, path), n, w in zip(tables, sizes, work):
            even = all(np.ndim(v) == 1 and len(v) == n for v in cols.values())
            k = 1 if n < SPLIT_ROWS or not even else max(1, min(int(round(w / piece)), 8))
            cuts = [n * i // k for i in range(k + 1)]
            head = (",".join(cols) + "\n").encode()
            if k == 1:
                futs.append((path, head, [ex.submit(rows, cols)]))
            else:
                futs.append((path, head, [ex.submit(rows, cols, a, b)
                                          for a, b in zip(cuts[:-1], cuts[1:])]))
        for path, head, parts in futs:
            with open(path, "wb") as f:
                f.write(head)
                for fu in parts:
                    f.write(memoryview(fu.result()))


def write_csv_table(cols: dict, path: Path) -> None:
    """Write a dict of columns as CSV to ``path`` (the caller makes it atomic)."""
    head, rows = _format(cols)
    with open(path, "wb") as f:
        f.write(head)
        f.write(memoryview(rows))
