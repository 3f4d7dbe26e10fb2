"""Readers: the only code that knows log formats.  ``read_log`` detects the format from the
content (magic bytes, header), not only from the extension, and returns a FlightSeries."""
from __future__ import annotations

import os
from pathlib import Path

from typing import TYPE_CHECKING

from ..errors import InputError
from .common import ReadOptions, read_head, source_name

if TYPE_CHECKING:  # pandas is imported only when a log is read
    from ..series import FlightSeries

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
    from .screen import screen_series

    screen_series(fs)
    if isinstance(source, (str, os.PathLike)):
        fs.path = str(source)
        if not fs.all("truth") and options.wants("truth"):
            _add_sidecar_truth(fs, Path(source))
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
