"""Low-level ArduPilot DataFlash (``.bin``) decoding: record scan, FMT table, bulk decode.

A DataFlash log is a sequence of records ``0xA3 0x95 <type> <body>``; the body layout and
length of each type come from FMT records (type 0x80, 89 bytes) in the log itself, optional
FMTU records give per-field units and the instance field (``#`` unit).

This module knows the byte format and nothing about sensors:

* :func:`scan_records` -- one compiled (numba) pass over the bytes following the length table
  that the FMT records build as they go; it also resynchronises on damaged data;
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
"""
from __future__ import annotations

from dataclasses import dataclass, field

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


# ----------------------------------------------------------------------------------------
# compiled kernels
# ----------------------------------------------------------------------------------------

def _kernels():
    """Compile (or load from numba's cache) the scan and gather kernels, once."""
    global _SCAN, _GATHER
    if _SCAN is not None:
        return _SCAN, _GATHER
    from numba import njit

    @njit(cache=True, nogil=True)
    def scan(data, store, out_off, out_type):
        n = data.shape[0]
        lengths = np.zeros(256, np.int64)
        lengths[0x80] = 89
        counts = np.zeros(256, np.int64)
        pos = 0
        nrec = 0
        skipped = 0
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
                        if store:
                            out_off[nrec] = pos
                            out_type[nrec] = t
                        nrec += 1
                        counts[t] += 1
                        if nt >= 0:
                            lengths[nt] = nl
                        pos = end
                        last_end = end
                        continue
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
                if store:
                    out_off[nrec] = run_cand
                    out_type[nrec] = t
                nrec += 1
                counts[t] += 1
                tail = n - (run_cand + lengths[t])
            else:
                skipped += tail_pos - run_start
        return nrec, skipped, tail, counts

    @njit(cache=True, nogil=True)
    def gather(data, offs, skip, width):
        out = np.empty((offs.shape[0], width), np.uint8)
        for i in range(offs.shape[0]):
            o = offs[i] + skip
            for j in range(width):
                out[i, j] = data[o + j]
        return out

    _SCAN, _GATHER = scan, gather
    return scan, gather


_SCAN = None
_GATHER = None


@dataclass
class ScanResult:
    """Where the records are.  ``offsets[i]`` is the file offset of record i (its header),
    ``types[i]`` its message type id; in file order."""

    offsets: np.ndarray
    types: np.ndarray
    bytes_skipped: int
    tail_bytes: int
    counts: np.ndarray


def scan_records(data: np.ndarray) -> ScanResult:
    """Find every record of a DataFlash byte array (uint8), see the module docstring."""
    scan, _ = _kernels()
    dummy_o = np.empty(0, np.int64)
    dummy_t = np.empty(0, np.uint8)
    nrec, _, _, _ = scan(data, False, dummy_o, dummy_t)
    offs = np.empty(nrec, np.int64)
    types = np.empty(nrec, np.uint8)
    nrec2, skipped, tail, counts = scan(data, True, offs, types)
    assert nrec2 == nrec
    return ScanResult(offs, types, int(skipped), int(tail), counts)


def gather_bodies(data: np.ndarray, offsets: np.ndarray, width: int) -> np.ndarray:
    """(n, width) uint8 copy of the record bodies (header skipped) at ``offsets``."""
    _, gather = _kernels()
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
    """

    def __init__(self, data: np.ndarray):
        self.data = data
        sr = scan_records(data)
        self.offsets = sr.offsets
        self.types = sr.types
        self.bytes_skipped = sr.bytes_skipped
        self.tail_bytes = sr.tail_bytes
        self.type_counts = sr.counts
        self.problems: list[str] = []
        self._defs: dict[int, list[MsgFormat]] = {}     # type id -> definitions in file order
        self._by_type: dict[int, np.ndarray] = {}
        self._read_formats()

    # -- formats -------------------------------------------------------------------------
    def _read_formats(self) -> None:
        fmt_offs = self.offsets[self.types == FMT_TYPE]
        if len(fmt_offs) == 0:
            return
        b = gather_bodies(self.data, fmt_offs, FMT_LEN - 3)
        for off, row in zip(fmt_offs.tolist(), b):
            tid, ln = int(row[0]), int(row[1])
            # the same rule the scanner applied to its length table
            if ln < 3 or (tid == FMT_TYPE and ln != FMT_LEN):
                continue
            mf = parse_format(tid, ln, row[2:6].tobytes(), row[6:22].tobytes(),
                              row[22:86].tobytes(), off)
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
        o = self._by_type.get(tid)
        if o is None:
            o = self.offsets[self.types == tid] if self.type_counts[tid] else \
                np.empty(0, np.int64)
            self._by_type[tid] = o
        return o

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
                lo = 0 if k == 0 else np.searchsorted(offs, d.start)
                hi = len(offs) if k + 1 == len(defs) else np.searchsorted(offs, defs[k + 1].start)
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
        return int(sum(len(o) for _, o in self.record_offsets(name)))

    # -- decoding ------------------------------------------------------------------------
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
            tables = [_decode_part(self.data, d, offs, common) for d, offs in parts]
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


def _decode_part(data: np.ndarray, d: MsgFormat, offs: np.ndarray, columns: list[str]) -> dict:
    width = d.length - 3
    raw = gather_bodies(data, offs, width)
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
