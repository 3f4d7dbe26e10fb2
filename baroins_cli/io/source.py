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


def open_source(source):
    """(what the readers read, the path to show or None, damage notes).

    A path: checked to be a regular file (unless :func:`regular_file` checked it); returned
    as is unless compressed.  ``"-"``:
    standard input, read whole.  A compressed file (gzip, xz, bzip2): a BytesIO of its
    content named like the file.
    """
    if isinstance(source, (str, os.PathLike)):
        if os.fspath(source) == "-":
            stdin = getattr(sys.stdin, "buffer", sys.stdin)
            data = stdin.read()
            if isinstance(data, str):
                data = data.encode("utf-8", "surrogateescape")
            b = io.BytesIO(data)
            b.name = "<stdin>"
            return _maybe_decompress(b, "<stdin>", "<stdin>")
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
