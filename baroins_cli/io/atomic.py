"""Atomic file writes: a temporary name in the same folder, then ``os.replace``.

A crash or Ctrl-C never leaves a half file under the final name, and an existing file is
replaced only once the new one is complete.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from ..errors import UsageError


def _umask() -> int:
    old = os.umask(0o022)
    os.umask(old)
    return old


#: mkstemp creates 0600 files; outputs get the permissions a plain open() would give
_FILE_MODE = 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"cannot write {path}: it is a folder; give a file name")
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
