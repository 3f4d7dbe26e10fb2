"""Readers: the only code that knows log formats.  ``read_log`` detects the format from the
content (magic bytes, header), not only from the extension, and returns a FlightSeries."""
from __future__ import annotations

from pathlib import Path

from typing import TYPE_CHECKING

from ..errors import InputError
from .common import ReadOptions, read_head, source_name

if TYPE_CHECKING:  # pandas is imported only when a log is read
    from ..series import FlightSeries

FORMATS = ("dataflash", "tlog", "ulog", "csv")

ULOG_MAGIC = b"ULog\x01\x12\x35"
DF_HEAD = b"\xa3\x95\x80"      # DataFlash record header + FMT message id


#: records chained from one start that make a tlog (fewer when the file ends first)
TLOG_RUN = 4
#: consecutive tlog timestamps (big-endian microseconds) further apart than this break a run
TLOG_MAX_STEP_US = 3_600_000_000


def _tlog_run(head: bytes, i: int, want: int = TLOG_RUN, short_ok: bool = False) -> bool:
    """True when ``want`` tlog records (8-byte timestamp + MAVLink 1/2 packet) chain from i,
    or (``short_ok``) the records chained from i reach the end of ``head`` (a short file)."""
    n = 0
    last_ts = None
    while n < want:
        if i + 10 > len(head):
            return short_ok and n >= 1 and i >= len(head) - 9
        stx = head[i + 8]
        ln = head[i + 9]
        if stx == 0xFE:
            size = 8 + ln
        elif stx == 0xFD:
            size = 12 + ln + (13 if head[i + 10] & 1 else 0)
        else:
            return False
        ts = int.from_bytes(head[i:i + 8], "big")
        if last_ts is not None and abs(ts - last_ts) > TLOG_MAX_STEP_US:
            return False
        last_ts = ts
        i += 8 + size
        n += 1
    return True


def _looks_tlog(head: bytes) -> bool:
    """A tlog is records of an 8-byte big-endian microsecond timestamp then a MAVLink packet.

    Found like the reader resynchronises: a run of TLOG_RUN chained records (with timestamps
    less than an hour apart) starting anywhere in ``head`` (a damaged first record, or junk
    before the first, is skipped).
    """
    if _tlog_run(head, 0, 3, short_ok=True):
        return True
    for stx in (b"\xfe", b"\xfd"):
        j = head.find(stx, 8)
        while j >= 0:
            if _tlog_run(head, j - 8):
                return True
            j = head.find(stx, j + 1)
    return False


def _text_kind(head: bytes) -> str | None:
    """What a file that is not a log looks like ("HTML", "a Makefile", ...), or None when
    it could be a CSV log."""
    magic = {b"%PDF": "a PDF document", b"PK\x03\x04": "a ZIP archive", b"\x89PNG": "a PNG image",
             b"\xff\xd8\xff": "a JPEG image", b"\x7fELF": "a program (ELF)",
             b"SQLite format": "an SQLite database", b"7z\xbc\xaf": "a 7-Zip archive",
             b"Rar!": "a RAR archive", b"\x93NUMPY": "a NumPy array file",
             b"PAR1": "a Parquet table"}
    for m, what in magic.items():
        if head.startswith(m):
            return what
    try:
        text = head[:4096].decode("utf-8")
    except UnicodeDecodeError as e:
        if e.start < 3000:       # not a cut multi-byte character at the end of the window
            return "binary data"
        text = head[:e.start].decode("utf-8")
    if "\x00" in text:
        return "binary data"
    t = text.lstrip("\ufeff").lstrip()
    low = t[:200].lower()
    if low.startswith(("<!doctype html", "<html")) or "<html" in low:
        return "HTML"
    if low.startswith("<?xml") or low.startswith("<"):
        return "XML"
    import re

    if t.startswith("{") or re.match(r'^\[\s*[\[{"0-9-]', t):
        return "JSON"
    if t.startswith("#!"):
        return "a script"
    lines = [ln for ln in t.splitlines() if ln.strip()][:20]
    if not lines:
        return "an empty text file"

    if any(re.match(r"^[A-Za-z0-9_.%$()/ -]+:([^=]|$)", ln) for ln in lines) and \
            any(ln.startswith("\t") for ln in lines):
        return "a Makefile"
    if re.match(r"^\[[A-Za-z0-9_.\- ]+\]\s*$", lines[0]):
        return "a TOML/INI config file"
    if lines[0].startswith(("# ", "## ")) or lines[0].startswith("=="):
        return "a Markdown/text document"
    if re.match(r"^\s*[0-9]+(\.[0-9]*)?\s*,\s*[a-z]+\s*,", lines[0]):
        return None                    # PX4-ECL replay rows (timestamp_us,type,values...)
    for d in (",", ";", "\t"):
        n0 = lines[0].count(d)
        if not n0:
            continue
        # a CSV's rows have the header's number of fields; a header alone must name a time
        if len(lines) == 1 and "time" in lines[0].lower() or \
                len(lines) > 1 and lines[1].count(d) == n0:
            return None
    return "text"


NOT_A_LOG = "baroins reads ArduPilot .bin, MAVLink .tlog, PX4 .ulg and CSV logs"


def detect_format(source) -> str:
    """One of FORMATS, from the content.  Raises InputError when nothing fits."""
    head = read_head(source, 65536)
    name = source_name(source)
    if len(head) == 0:
        raise InputError(f"{name} is empty (0 bytes); give a flight log (.bin, .tlog, .ulg or .csv)")
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(b"ULog"):
        return "ulog"
    # DataFlash: FMT records early on (damaged logs may start with junk bytes)
    idx = head.find(DF_HEAD)
    if idx >= 0 and head.find(DF_HEAD, idx + 1) >= 0:
        return "dataflash"
    if _looks_tlog(head):
        return "tlog"
    kind = _text_kind(head)
    if kind is None:
        return "csv"
    if kind == "binary data":
        # each binary reader's own signature, as its reader resynchronises
        if idx >= 0 or head.find(b"\xa3\x95") >= 0 and head.find(b"\xa3\x95\x80") >= 0:
            return "dataflash"
        ext = Path(name).suffix.lower()
        hint = {".bin": "DataFlash", ".tlog": "MAVLink tlog", ".ulg": "ULog"}.get(ext)
        if hint:
            raise InputError(f"{name} has a {ext} name but its content is not {hint} "
                             f"(no valid header found); check the file is a complete log")
    raise InputError(f"{name} is not a flight log (looks like {kind}); {NOT_A_LOG}")


#: exceptions a reader may raise on a damaged file it did not foresee (turned into InputError)
READER_BUGS = (KeyError, IndexError, ValueError, TypeError, AttributeError, OverflowError,
               ZeroDivisionError, UnicodeDecodeError, AssertionError, EOFError)

#: read_log's ``fmt`` names (the format, its usual extension, a common name)
FORMAT_ALIASES = {"dataflash": "dataflash", "bin": "dataflash", "df": "dataflash",
                  "tlog": "tlog", "mavlink": "tlog", "ulog": "ulog", "ulg": "ulog", "px4": "ulog",
                  "csv": "csv"}


def normalize_format(fmt: str) -> str:
    """A FORMATS name for ``fmt`` (``bin``, ``ulg``, ``mavlink``... accepted); UsageError when
    it names no format."""
    key = str(fmt).strip().lower().lstrip(".")
    if key in FORMAT_ALIASES:
        return FORMAT_ALIASES[key]
    from ..errors import UsageError

    raise UsageError(f"unknown log format {str(fmt)[:40]!r}; use one of {', '.join(FORMATS)} "
                     f"(or bin, ulg, mavlink)")


def read_log(source, options: ReadOptions | None = None, fmt: str | None = None) -> FlightSeries:
    """Read any supported log into a FlightSeries (see series.py for the schema).

    ``source``: a path, ``"-"`` (standard input), or a binary file object.  Gzip, xz and
    bzip2 files are decompressed first (the format is then detected from the content).
    ``fmt`` forces the format (one of FORMATS, or ``bin``/``ulg``/``mavlink``) instead of
    detecting it.  Only regular files are read: a FIFO, device or socket is an InputError.
    Every reader's output is screened for impossible values (io/screen.py).
    """
    from .source import open_source

    options = options or ReadOptions()
    src, path, notes = open_source(source)
    fmt = normalize_format(fmt) if fmt else detect_format(src)
    if fmt == "dataflash":
        from .dataflash import read_dataflash as reader
    elif fmt == "tlog":
        from .mavlink import read_tlog as reader
    elif fmt == "ulog":
        from .ulog import read_ulog as reader
    else:
        from .csv import read_csv as reader
    import numpy as np

    try:
        with np.errstate(all="ignore"):       # damaged values must not print warnings
            fs = reader(src, options)
    except READER_BUGS as e:
        # a damaged file the reader did not foresee: one line, not a traceback (the fuzz
        # tests count these messages: each one is a reader case to handle properly)
        where = ""
        tb = e.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        if tb is not None:
            where = f" at {Path(tb.tb_frame.f_code.co_filename).name}:{tb.tb_lineno}"
        raise InputError(f"{source_name(src)}: the {fmt} reader could not use this damaged "
                         f"file ({type(e).__name__}{where}: {str(e)[:80]}); if other tools "
                         f"read it, please report it with this log") from None
    fs.damage.notes.extend(notes)
    from .screen import screen_series

    screen_series(fs)
    if path is not None:
        fs.path = path
        if not fs.all("truth") and options.wants("truth") and src is source:
            _add_sidecar_truth(fs, Path(path))
    return fs


def sidecar_truth_path(path: Path) -> Path | None:
    """``flight.truth.csv`` beside ``flight.bin`` (or ``flight.bin.truth.csv``), if present."""
    for cand in (path.with_name(path.stem + ".truth.csv"), path.with_name(path.name + ".truth.csv")):
        if cand != path and cand.is_file():
            return cand
    return None


def _add_sidecar_truth(fs: FlightSeries, path: Path) -> None:
    """Load a simulator's truth CSV (time_s, alt_m[, vz_mps]) as the truth stream."""
    import numpy as np
    import pandas as pd

    from ..series import Stream

    side = sidecar_truth_path(path)
    if side is None or path.name.endswith(".truth.csv"):
        return
    try:
        df = pd.read_csv(side)
    except Exception as e:  # a broken sidecar must not stop the main read
        fs.damage.notes.append(f"truth file {side.name} unreadable ({type(e).__name__}); ignored")
        return
    if "time_s" not in df or "alt_m" not in df:
        fs.damage.notes.append(f"truth file {side.name} lacks time_s/alt_m columns; ignored")
        return
    out = pd.DataFrame({"t_s": pd.to_numeric(df["time_s"], errors="coerce").to_numpy(float),
                        "alt_m": pd.to_numeric(df["alt_m"], errors="coerce").to_numpy(float)})
    if "vz_mps" in df:
        out["vz_mps"] = pd.to_numeric(df["vz_mps"], errors="coerce").to_numpy(float)
    out = out[np.isfinite(out["t_s"]) & np.isfinite(out["alt_m"])].reset_index(drop=True)
    if len(out):
        fs.add(Stream("truth", 0, f"{side.name}", out, notes=["truth from the simulator's sidecar file"]))
