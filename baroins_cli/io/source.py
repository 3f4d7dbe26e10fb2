"""Opening a log for the readers: regular files only, ``-`` for standard input, gzip / xz /
bzip2 decompressed transparently (the format is then detected from the content)."""
from __future__ import annotations

import errno
import io
import os
import stat
import sys

from ..errors import InputError

#: a decompressed log larger than this is refused (a decompression bomb must not fill memory)
MAX_DECOMPRESSED_BYTES = 1 << 30

COMPRESSION = ((b"\x1f\x8b", "gzip"), (b"\xfd7zXZ\x00", "xz"), (b"BZh", "bzip2"))

_KIND = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
         (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def special_file_kind(path) -> str | None:
    """None for a regular file (after links); else what it is, for messages ("a named pipe
    (FIFO)", "a folder", "a symbolic link loop", ...).  FileNotFoundError for a missing file."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if os.path.lexists(path):
            return "a symbolic link to a missing file"
        raise
    except OSError as e:
        if e.errno == errno.ELOOP:
            return "a symbolic link loop"
        raise
    if stat.S_ISREG(st.st_mode):
        return None
    if stat.S_ISDIR(st.st_mode):
        return "a folder"
    for test, what in _KIND:
        if test(st.st_mode):
            return what
    return "not a regular file"


def check_regular_file(path) -> None:
    """InputError (exit 3, one line) unless path is a readable regular file (links followed)."""
    try:
        kind = special_file_kind(path)
    except FileNotFoundError:
        raise InputError(f"log file {path} does not exist; give the path of a flight log") from None
    except OSError as e:
        raise InputError(f"cannot read log file {path}: {e.strerror or e}") from None
    if kind is None:
        return
    if kind == "a folder":
        raise InputError(f"{path} is a folder, not a log file; give a file (batch takes folders)")
    if "link" in kind:
        raise InputError(f"{path} is {kind}; fix or remove the link, or give the log file "
                         f"itself")
    raise InputError(f"{path} is {kind}, not a regular file; baroins reads log files only "
                     f"(copy the data to a file, or pipe it to '-')")


class RegularFile(str):
    """A log path :func:`regular_file` has checked: :func:`open_source` does not check it
    again (the check is made once on a call path: fuse makes it before its hash thread opens
    the file, where a FIFO would hang)."""


def regular_file(path) -> RegularFile:
    """``path`` checked by :func:`check_regular_file` (InputError, exit 3, otherwise)."""
    if isinstance(path, RegularFile):
        return path
    check_regular_file(path)
    return RegularFile(os.fspath(path))


def compression_of(head: bytes) -> str | None:
    for magic, name in COMPRESSION:
        if head.startswith(magic):
            return name
    return None


def _decompressor(kind: str):
    import bz2
    import lzma
    import zlib

    if kind == "gzip":
        return zlib.decompressobj(31)
    return lzma.LZMADecompressor() if kind == "xz" else bz2.BZ2Decompressor()


def _decompress(raw, kind: str, name: str) -> tuple[io.BytesIO, list[str]]:
    """Decompress a binary file object, streamed and capped at MAX_DECOMPRESSED_BYTES; a
    stream cut short or damaged keeps what decompressed before (with a note)."""
    import lzma
    import zlib

    out = bytearray()
    notes = []
    step = 1 << 20
    d = _decompressor(kind)
    ended = False

    def feed(data: bytes) -> bytes:
        """Decompress data into out (bounded steps); the bytes after the end of a stream."""
        nonlocal ended
        while True:
            if kind == "gzip":
                out.extend(d.decompress(data, step))
                data = d.unconsumed_tail
                more = bool(data)
            else:
                out.extend(d.decompress(data, step))
                data = b""
                more = not d.eof and not d.needs_input
            if len(out) > MAX_DECOMPRESSED_BYTES:
                raise InputError(f"{name} decompresses to more than "
                                 f"{MAX_DECOMPRESSED_BYTES >> 20} MiB; decompress it yourself "
                                 f"and give the log file")
            if d.eof:
                ended = True
                return d.unused_data
            if not more:
                return b""

    try:
        while True:
            chunk = raw.read(step)
            if not chunk:
                break
            rest = feed(chunk)
            while rest:                        # concatenated streams (gzip members...)
                if rest.strip(b"\0") == b"":
                    rest = b""
                    break
                d = _decompressor(kind)
                ended = False
                rest = feed(rest)
    except InputError:
        raise
    except (EOFError, OSError, lzma.LZMAError, zlib.error, ValueError, MemoryError) as e:
        if not out:
            raise InputError(f"{name} is not a readable {kind} file ({type(e).__name__}: "
                             f"{str(e)[:80]}); give the log, or a complete compressed "
                             f"log") from None
        notes.append(f"{kind} data damaged after {len(out)} decompressed bytes: read what "
                     f"came before")
    else:
        if not ended:
            if not out:
                raise InputError(f"{name} is not a readable {kind} file (no data); give the "
                                 f"log, or a complete compressed log")
            notes.append(f"{kind} data cut short after {len(out)} decompressed bytes: read "
                         f"what came before")
    b = io.BytesIO(bytes(out))
    b.name = name
    return b, notes


def open_source(source, sniff: bool = True):
    """(what the readers read, the path to show or None, damage notes).

    A path: checked to be a regular file (unless :func:`regular_file` checked it); returned
    as is unless compressed.  ``"-"``:
    standard input, read whole.  A compressed file (gzip, xz, bzip2): a BytesIO of its
    content named like the file.
    """
    if isinstance(source, (str, os.PathLike)):
        if os.fspath(source) == "-":
            b = _read_stdin(sniff)
            return b, "<stdin>", getattr(b, "notes", [])
        if not isinstance(source, RegularFile):
            check_regular_file(source)
        path = str(source)
        with open(source, "rb") as f:
            head = f.read(8)
        kind = compression_of(head)
        if kind is None:
            return source, path, []
        with open(source, "rb") as f:
            b, notes = _decompress(f, kind, path)
        return b, path, notes
    name = getattr(source, "name", None)
    return _maybe_decompress(source, str(name) if name else "<stream>", None)


#: standard input is read whole, up to this (a decompressed stream has the same cap)
MAX_STDIN_BYTES = MAX_DECOMPRESSED_BYTES
#: the first bytes of standard input, enough to tell a log from anything else
HEAD_BYTES = 65536


class _Prefixed(io.RawIOBase):
    """A stream that gives ``head`` first, then the rest of ``raw`` (read only)."""

    def __init__(self, head: bytes, raw):
        self.head, self.raw = head, raw

    def readable(self):
        return True

    def read(self, n=-1):
        if self.head:
            out, self.head = (self.head, b"") if n is None or n < 0 or n >= len(self.head) \
                else (self.head[:n], self.head[n:])
            return out
        data = self.raw.read(n)
        if isinstance(data, str):
            data = data.encode("utf-8", "surrogateescape")
        return data


def _read_upto(f, n: int) -> bytes:
    out = bytearray()
    while len(out) < n:
        b = f.read(n - len(out))
        if not b:
            break
        out.extend(b if isinstance(b, bytes) else b.encode("utf-8", "surrogateescape"))
    return bytes(out)


def _read_stdin(sniff: bool = True):
    """Standard input as a BytesIO named ``<stdin>``, bounded before it is parsed: its first
    64 kB must be a log (or compressed), else it is refused at once (junk piped in was read
    whole first: 3.2 GB of memory before "not a flight log"); a log is read up to
    MAX_STDIN_BYTES, a compressed one decompressed up to the same cap.  ``sniff`` False (a
    format forced with --input-format): no test of the first bytes."""
    from . import detect_format

    stdin = getattr(sys.stdin, "buffer", sys.stdin)
    head = _read_upto(stdin, HEAD_BYTES)
    kind = compression_of(head)
    if kind is not None:
        b, notes = _decompress(_Prefixed(head, stdin), kind, "<stdin>")
        b.notes = notes
        return b
    if sniff:
        probe = io.BytesIO(head)
        probe.name = "<stdin>"
        detect_format(probe)              # InputError for what is no log, before the rest
    out = bytearray(head)
    step = 1 << 20
    while True:
        chunk = _read_upto(stdin, step)
        if not chunk:
            break
        out.extend(chunk)
        if len(out) > MAX_STDIN_BYTES:
            raise InputError(f"standard input holds more than {MAX_STDIN_BYTES >> 20} MiB; "
                             f"give the log as a file (baroins reads such a file from disk, "
                             f"not into memory)")
    b = io.BytesIO(bytes(out))
    b.name = "<stdin>"
    return b


def _maybe_decompress(f, name: str, path):
    try:
        pos = f.tell()
        head = f.read(8)
        f.seek(pos)
    except (OSError, AttributeError, ValueError):
        return f, path, []
    kind = compression_of(head if isinstance(head, bytes) else b"")
    if kind is None:
        return f, path, []
    b, notes = _decompress(f, kind, name)
    return b, path, notes
