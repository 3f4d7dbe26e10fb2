"""Readers: the only code that knows log formats.  ``read_log`` detects the format from the
content (magic bytes, header), not only from the extension, and returns a FlightSeries.

The formats, their tests on the content and their readers are one table, :mod:`.formats`.
Importing this package is cheap (numpy and pandas come with the first read), so the
command line can build its choices and help texts from that table.
"""
from __future__ import annotations

from pathlib import Path

from typing import TYPE_CHECKING

from ..errors import InputError
from . import formats as _formats
from .sniff import text_kind

if TYPE_CHECKING:  # numpy and pandas are imported only when a log is read
    from ..series import FlightSeries
    from .common import ReadOptions

FORMATS = _formats.NAMES

NOT_A_LOG = _formats.reads_sentence()


def detect_format(source) -> str:
    """One of FORMATS, from the content.  Raises InputError when nothing fits."""
    from .common import read_head, source_name

    head = read_head(source, 65536)
    name = source_name(source)
    if len(head) == 0:
        raise InputError(f"{name} is empty (0 bytes); give a flight log "
                         f"({_formats.extension_choice()})")
    for f in _formats.FORMATS:          # in detection order; the first that fits wins
        if f.sniff(head):
            return f.name
    kind = text_kind(head)
    if kind == "binary data":
        # each binary reader's own signature, as its reader resynchronises
        for f in _formats.FORMATS:
            if f.damaged_sniff is not None and f.damaged_sniff(head):
                return f.name
        ext = Path(name).suffix.lower()
        hint = _formats.by_extension(ext) if ext else None
        if hint is not None and hint.binary:
            raise InputError(f"{name} has a {ext} name but its content is not {hint.title} "
                             f"(no valid header found); check the file is a complete log")
    raise InputError(f"{name} is not a flight log (looks like {kind}); {NOT_A_LOG}")


#: exceptions a reader may raise on a damaged file it did not foresee (turned into InputError)
READER_BUGS = (KeyError, IndexError, ValueError, TypeError, AttributeError, OverflowError,
               ZeroDivisionError, UnicodeDecodeError, AssertionError, EOFError)

#: read_log's ``fmt`` names (the format, its usual extension, a common name)
FORMAT_ALIASES = _formats.aliases()


def normalize_format(fmt: str) -> str:
    """A FORMATS name for ``fmt`` (``bin``, ``ulg``, ``mavlink``... accepted); UsageError when
    it names no format."""
    key = str(fmt).strip().lower().lstrip(".")
    aliases = _formats.aliases()           # the table, read now
    if key in aliases:
        return aliases[key]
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
    import numpy as np

    from .common import ReadOptions, source_name
    from .source import open_source

    options = options or ReadOptions()
    src, path, notes = open_source(source, sniff=not fmt)
    fmt = normalize_format(fmt) if fmt else detect_format(src)
    reader = _formats.by_name(fmt).load_reader()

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
    if fs.damage.tail_bytes and fs.streams:
        # a file cut short: say where its data stop (the last sample of any stream)
        ends = [float(np.nanmax(s.t_s)) for s in fs.streams if len(s)]
        if ends:
            fs.damage.data_end_s = max(ends)
    if path is not None:
        fs.path = path
        if not fs.all("truth") and options.wants("truth") and src is source:
            _add_sidecar_truth(fs, Path(path))
    return fs


#: a truth file beside a log is read only up to this size (an hour at 50 Hz is ~10 MB)
MAX_SIDECAR_BYTES = 512 << 20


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
        if side.stat().st_size > MAX_SIDECAR_BYTES:      # bounded before it is parsed
            fs.damage.notes.append(f"truth file {side.name} is larger than "
                                   f"{MAX_SIDECAR_BYTES >> 20} MiB; ignored")
            return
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
