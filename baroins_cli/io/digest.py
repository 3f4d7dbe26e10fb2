"""sha256 of a log file: the one implementation (fuse's summary, batch's cache and manifests).

A batch hashes every log in the parent (to decide whether its outputs are current) and the
worker's fuse would hash it again for summary.json; :func:`remember` lets the worker hand
the parent's digest down, so each log is read for hashing once.  A remembered digest is
used only while the file's size and modification time are those seen when it was
remembered.
"""
from __future__ import annotations

import hashlib
import os

_KNOWN: dict[str, tuple[tuple[int, int], str]] = {}


def file_sha256(path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file's content (OSError when it cannot be read)."""
    key = _stat_key(path)
    known = _KNOWN.get(os.fspath(path))
    if known is not None and key is not None and known[0] == key:
        return known[1]
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def sha256_or_none(path) -> str | None:
    """:func:`file_sha256`, or None when ``path`` is no readable file (or not a path)."""
    try:
        return file_sha256(path)
    except (OSError, TypeError):
        return None


def remember(path, digest: str) -> None:
    """Record ``digest`` as the sha256 of ``path`` as it is now (this process only)."""
    key = _stat_key(path)
    if key is not None:
        _KNOWN[os.fspath(path)] = (key, digest)


def _stat_key(path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except (OSError, TypeError, ValueError):
        return None
    return st.st_size, st.st_mtime_ns
