"""Readers: the only code that knows log formats.  ``read_log`` detects the format from the
content (magic bytes, header), not only from the extension, and returns a FlightSeries."""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError
from ..series import FlightSeries
from .common import ReadOptions, read_head, source_name

FORMATS = ("dataflash", "tlog", "ulog", "csv")

ULOG_MAGIC = b"ULog\x01\x12\x35"
DF_HEAD = b"\xa3\x95\x80"      # DataFlash record header + FMT message id


def _looks_tlog(head: bytes) -> bool:
    """A tlog is records of an 8-byte big-endian microsecond timestamp then a MAVLink packet."""
    n = 0
    i = 0
    while i + 9 < len(head) and n < 3:
        stx = head[i + 8]
        if stx == 0xFE:
            ln = head[i + 9]
            i += 8 + ln + 8
        elif stx == 0xFD:
            ln = head[i + 9]
            inc = head[i + 10] if i + 10 < len(head) else 0
            i += 8 + ln + 12 + (13 if inc & 1 else 0)
        else:
            return False
        n += 1
    return n >= 1 and (n >= 3 or i >= len(head) - 9)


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
    # text?
    try:
        text = head[:4096].decode("utf-8")
    except UnicodeDecodeError:
        text = None
    if text is not None and ("," in text or ";" in text or "\t" in text):
        return "csv"
    ext = Path(name).suffix.lower()
    hint = {".bin": "DataFlash", ".tlog": "MAVLink tlog", ".ulg": "ULog", ".csv": "CSV"}.get(ext)
    if hint:
        raise InputError(f"{name} has a {ext} name but its content is not {hint} "
                         f"(no valid header found); check the file is a complete log")
    raise InputError(f"{name} is not a recognised log format; baroins reads DataFlash .bin, "
                     f"MAVLink .tlog, PX4 .ulg and CSV")


def read_log(source, options: ReadOptions | None = None, fmt: str | None = None) -> FlightSeries:
    """Read any supported log into a FlightSeries (see series.py for the schema)."""
    options = options or ReadOptions()
    fmt = fmt or detect_format(source)
    if fmt == "dataflash":
        from .dataflash import read_dataflash as reader
    elif fmt == "tlog":
        from .mavlink import read_tlog as reader
    elif fmt == "ulog":
        from .ulog import read_ulog as reader
    elif fmt == "csv":
        from .csv import read_csv as reader
    else:  # pragma: no cover
        raise InputError(f"unknown format {fmt!r}")
    fs = reader(source, options)
    if isinstance(source, (str, os.PathLike)):
        fs.path = str(source)
    return fs
