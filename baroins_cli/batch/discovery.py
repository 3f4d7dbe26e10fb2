"""Finding the logs of a batch and naming their output folders.

``discover_logs`` expands the PATHS of ``baroins batch``: files (taken as given, whatever
their extension), folders (searched recursively for log extensions) and glob patterns
(``logs/**/*.bin``).  Inside folders it skips simulator truth side files (``*.truth.csv``),
hidden files and folders, and our own outputs: anything inside the batch output folder and
any folder holding a batch manifest or a ``fused.csv`` (a ``fuse`` output folder), so
running a batch over a tree that contains earlier results does not feed them back in.

``output_name`` gives each log a stable, unique folder name: its parent folder's name and
its file name joined by ``__``, plus 8 hex digits of the sha1 of its absolute resolved path
(``fleet__f0.bin-1a2b3c4d``).  Two ``flight.bin`` in different folders never collide, and
the name does not depend on how the log was named on the command line (folder, glob or
file), so re-runs find the same folder again.
"""
from __future__ import annotations

import glob
import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import UsageError
from ..io import formats

LOG_EXTENSIONS = formats.extensions()   # compared case-insensitively (io/formats.py)
OUR_OUTPUT_FILES = ("fused.csv", "covariance.csv", "gains.csv", "summary.csv")
MANIFEST_NAME = "manifest.json"


@dataclass(frozen=True)
class LogEntry:
    """One log found for the batch.

    Parameters
    ----------
    path : str
        The path as the user would write it (relative when found through a relative argument).
    abs_path : str
        Absolute, resolved path (what workers open).
    rel : str
        Path relative to the argument it was found through (the file name for file arguments);
        used for the output folder name and the JUnit classname/name.
    name : str
        The output folder name (see :func:`output_name`).
    skip : str or None
        Why the batch skips it without reading (``"a named pipe (FIFO)"``, ``"a symbolic
        link loop"``...): only regular files are read.  None: a regular file.
    """

    path: str
    abs_path: str
    rel: str
    name: str
    skip: str | None = None


def is_log_name(name: str) -> bool:
    """True for names with a log extension that are not side files or our outputs."""
    low = name.lower()
    if name.startswith("."):
        return False
    if low.endswith(".truth.csv"):
        return False
    if low in OUR_OUTPUT_FILES:
        return False
    return low.endswith(formats.extensions())      # the format table, read now


def _is_output_folder(d: Path) -> bool:
    return ((d / MANIFEST_NAME).exists() or (d / "fused.csv").exists()
            or ((d / "summary.csv").exists() and (d / "summary.json").exists()))


def output_name(abs_path: str) -> str:
    """Stable, unique output folder name for a log (see module doc)."""
    p = Path(abs_path)
    parts = [x for x in (p.parent.name, p.name) if x not in ("", ".", "/")]
    stem = "__".join(parts)
    stem = re.sub(r"[^A-Za-z0-9._+-]", "_", stem).lstrip(".") or "log"
    if len(stem) > 120:
        stem = stem[:120]
    h = hashlib.sha1(os.fsencode(abs_path)).hexdigest()[:8]
    return f"{stem}-{h}"


def _walk(root: Path, skip: list[Path]):
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        d = Path(dirpath)
        keep = []
        for dn in sorted(dirnames):
            sub = d / dn
            if dn.startswith(".") or dn == "__pycache__":
                continue
            rs = sub.resolve()
            if any(rs == s or s in rs.parents for s in skip):
                continue
            if _is_output_folder(sub):
                continue
            keep.append(dn)
        dirnames[:] = keep
        if d != root and _is_output_folder(d):
            continue
        for fn in sorted(filenames):
            if is_log_name(fn):
                yield d / fn


def _has_magic(s: str) -> bool:
    return any(c in s for c in "*?[")


def discover_logs(paths, outdir=None) -> list[LogEntry]:
    """Expand batch PATHS into a sorted, de-duplicated list of logs.

    Parameters
    ----------
    paths : iterable of str or Path
        Files, folders (recursive) and glob patterns.
    outdir : str or Path, optional
        The batch output folder, never searched.

    Raises
    ------
    UsageError
        A path that does not exist or a pattern that matches nothing.
    """
    skip = [Path(outdir).resolve()] if outdir is not None else []
    found: dict[str, LogEntry] = {}

    def add(p: Path, rel: str):
        from ..io.source import special_file_kind

        try:
            ap = str(p.resolve())
        except (RuntimeError, OSError):          # a symbolic link loop
            ap = os.path.abspath(p)
        if ap in found:
            return
        if any(s == Path(ap) or s in Path(ap).parents for s in skip):
            return
        try:
            why = special_file_kind(p)
        except FileNotFoundError:
            why = "a file that vanished while the batch looked"
        except OSError as e:
            why = f"unreadable ({e.strerror or e})"
        found[ap] = LogEntry(path=str(p), abs_path=ap, rel=rel, name=output_name(ap), skip=why)

    for arg in paths:
        s = str(arg)
        if _has_magic(s) and not Path(s).exists():
            matches = sorted(glob.glob(s, recursive=True))
            if not matches:
                raise UsageError(f"pattern {s!r} matches no file; check the path (quote it so "
                                 f"the shell does not expand it)")
            base = Path(s.split("*")[0].split("?")[0].split("[")[0])
            base = base if s.endswith(os.sep) or base.is_dir() else base.parent
            for m in matches:
                mp = Path(m)
                if mp.is_dir():
                    for f in _walk(mp, skip):
                        add(f, os.path.relpath(f, base))
                elif (mp.is_file() or os.path.lexists(mp)) and is_log_name(mp.name):
                    add(mp, os.path.relpath(mp, base))
            continue
        p = Path(s)
        if p.is_dir():
            for f in _walk(p, skip):
                add(f, os.path.join(p.resolve().name, os.path.relpath(f, p)))
        elif p.is_file() or os.path.lexists(s):       # a FIFO or a broken link: skipped
            add(p, p.name)
        else:
            raise UsageError(f"{s} does not exist; give log files, folders or glob patterns")
    return sorted(found.values(), key=lambda e: (e.rel, e.abs_path))
