"""What a file's first bytes say it is: the content tests behind format detection.

Each log format's test is a function of the file's head (its first 64 KiB) named in the
format table (:mod:`.formats`); :func:`text_kind` names what a file that is no log looks
like, for the error message.  Plain bytes in, no I/O, nothing heavy imported.
"""
from __future__ import annotations

import re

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


def looks_tlog(head: bytes) -> bool:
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


def text_kind(head: bytes) -> str | None:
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


def looks_ulog(head: bytes) -> bool:
    """ULog: the magic bytes (``ULOG_MAGIC``; a damaged version byte still counts)."""
    return head.startswith(ULOG_MAGIC) or head.startswith(b"ULog")


def looks_dataflash(head: bytes) -> bool:
    """DataFlash: two FMT records early on (damaged logs may start with junk bytes)."""
    idx = head.find(DF_HEAD)
    return idx >= 0 and head.find(DF_HEAD, idx + 1) >= 0


def looks_dataflash_damaged(head: bytes) -> bool:
    """Binary data with a DataFlash record header somewhere, as its reader resynchronises."""
    return head.find(DF_HEAD) >= 0


def looks_csv(head: bytes) -> bool:
    """Text with a table's shape (see :func:`text_kind`)."""
    return text_kind(head) is None
