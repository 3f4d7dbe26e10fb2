"""Atomic file writes: a temporary name in the same folder, then ``os.replace``.

A crash or Ctrl-C never leaves a half file under the final name, and an existing file is
replaced only once the new one is complete.

An output path that exists and is not a regular file is never replaced by one (as root,
``-o /dev/null`` used to turn /dev/null into a regular file): a character device (/dev/null,
a terminal) is written through; a named pipe is written through when something reads it
and refused when nothing does (opening it would hang); a block device, a socket or a folder
is refused.  A symbolic link is followed: its target is written (atomically), the link stays.
"""
from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from pathlib import Path

from ..errors import UsageError


def _umask() -> int:
    old = os.umask(0o022)
    os.umask(old)
    return old


#: mkstemp creates 0600 files; outputs get the permissions a plain open() would give
_FILE_MODE = 0o666 & ~_umask()


def _special(path: Path) -> str | None:
    """None for a missing path or a regular file (links followed); else its kind."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    m = st.st_mode
    for test, kind in ((stat.S_ISREG, None), (stat.S_ISDIR, "a folder"),
                       (stat.S_ISCHR, "char"), (stat.S_ISFIFO, "fifo"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(m):
            return kind
    return "not a regular file"


@contextlib.contextmanager
def _write_through(path: Path, kind: str):
    """Yield ``path`` itself (a character device, or a named pipe with a reader)."""
    from .names import display_path

    fd = None
    if kind == "fifo":
        try:        # non-blocking: fails at once (ENXIO) when no process reads the pipe
            fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:
            raise UsageError(f"cannot write {display_path(path)}: it is a named pipe (FIFO) "
                             f"that nothing reads; start its reader first, or give a file "
                             f"name") from None
    try:
        yield path
    except OSError as e:
        raise _write_error(e, path) from None
    finally:
        if fd is not None:
            os.close(fd)


#: errors of a write that are the device's, not the program's: said in one line with the path
_DEVICE_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EIO, errno.EPIPE}


def _write_error(e: OSError, path: Path) -> BaseException:
    """The UsageError (one line, the path named) for a write that failed on its device (a
    full disk, a quota, a read-only file system); any other OSError as it is."""
    from .names import display_path

    if e.errno not in _DEVICE_ERRORS:
        return e
    return UsageError(f"cannot write {display_path(path)}: {e.strerror or e}; free some space "
                      f"or choose another output path" if e.errno in (errno.ENOSPC, errno.EDQUOT)
                      else f"cannot write {display_path(path)}: {e.strerror or e}; choose "
                           f"another output path")


@contextlib.contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside ``path``; on success rename it onto ``path`` (an
    existing path that is not a regular file: see the module docstring)."""
    from .names import display_path

    path = Path(path)
    kind = _special(path)
    if kind in ("char", "fifo"):
        with _write_through(path, kind) as p:
            yield p
        return
    if kind is not None:
        raise UsageError(f"cannot write {display_path(path)}: it is {kind}; give a file name")
    if path.is_symlink():
        path = Path(os.path.realpath(path))       # write the target; the link stays
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except (FileExistsError, NotADirectoryError):
        raise UsageError(f"cannot write {path}: a parent of it is a file, not a folder; "
                         f"choose another output path") from None
    except OSError as e:
        raise UsageError(f"cannot write {path}: {e.strerror or e} ({e.filename or path.parent}); "
                         f"choose an output path in a writable folder") from None
    os.close(fd)
    try:
        yield Path(tmp)
        if os.path.exists(tmp):
            os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise _write_error(e, path) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kw):
    """Like ``open`` for writing, but atomic (see module doc)."""
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kw) as f:
            yield f


def write_text(path: str | Path, text: str) -> None:
    """UTF-8 text, atomically; a name's bytes that are not UTF-8 (a surrogate) are written
    as ``\\xNN`` (io/names.py), never a UnicodeEncodeError."""
    from .names import ERRORS

    with atomic_open(path, "w", encoding="utf-8", errors=ERRORS) as f:
        f.write(text)


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_open(path, "wb") as f:
        f.write(data)
