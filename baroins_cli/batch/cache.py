"""Per-log manifests: what makes a batch resumable and re-runs cheap.

Each log's outputs are produced in a temporary sibling folder (``.NAME.tmp-PID``), renamed
onto ``NAME`` when complete, and only then is ``NAME/manifest.json`` written (atomically).
A folder with a valid manifest is complete; anything else (no manifest, a stale temporary
folder left by a killed run) is redone.

A log is *current*, and skipped on a re-run, when its manifest records the same input
content (sha256, and that of its ``.truth.csv`` side file if any), the same effective config (sha256 of the canonical JSON of every config
section except ``[check]``, plus the batch options that change outputs), the same baroins
version, and every file it lists still exists with the recorded size.  Check thresholds are
not part of the key: they are re-evaluated from the recorded numbers on every run.
A log that could not be used (an input error) has a manifest too, with ``error`` and no
files, so it is not retried until its content, the config or the version changes; crashes
and internal errors leave no manifest and are retried.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from pathlib import Path

from .discovery import MANIFEST_NAME

MANIFEST_SCHEMA = 1
TMP_MARK = ".tmp-"
OLD_MARK = ".old-"


def write_text(path, text: str) -> None:
    """Atomic text write (:mod:`baroins_cli.io.atomic`; importing it does not pull in pandas)."""
    from ..io.atomic import atomic_open
    from ..io.names import ERRORS

    with atomic_open(path, "w", encoding="utf-8", newline="", errors=ERRORS) as f:
        f.write(text)


def write_bytes(path, data: bytes) -> None:
    """Atomic binary write (see :func:`write_text`)."""
    from ..io.atomic import write_bytes as _wb

    _wb(path, data)


from ..io.digest import file_sha256  # noqa: E402,F401  (the one implementation)


def config_key(cfg, options: dict | None = None) -> str:
    """sha256 of the effective config (without ``[check]``) and output-changing options."""
    body = {k: v for k, v in cfg.to_dict().items() if k != "check"}
    doc = {"config": body, "options": options or {}}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def tmp_dir_for(final: Path, pid: int | None = None) -> Path:
    """The temporary sibling folder a worker builds ``final`` in."""
    return final.parent / f".{final.name}{TMP_MARK}{os.getpid() if pid is None else pid}"


def stale_tmp_dirs(final: Path) -> list[Path]:
    """Temporary (and set-aside old) folders of ``final`` left by interrupted attempts."""
    prefixes = (f".{final.name}{TMP_MARK}", f".{final.name}{OLD_MARK}")
    if not final.parent.is_dir():
        return []
    return sorted(p for p in final.parent.iterdir() if p.name.startswith(prefixes))


def remove_tree(p: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        shutil.rmtree(p)


def list_files(folder: Path) -> dict[str, dict]:
    """{relative posix name: {"bytes": n, "sha256": hex}} of every file under folder."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != MANIFEST_NAME:
            out[p.relative_to(folder).as_posix()] = {"bytes": p.stat().st_size,
                                                     "sha256": file_sha256(p)}
    return out


def read_manifest(folder: Path) -> dict | None:
    """The manifest in folder, or None when missing or unreadable."""
    try:
        m = json.loads((Path(folder) / MANIFEST_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and m.get("schema") == MANIFEST_SCHEMA else None


def write_manifest(folder: Path, manifest: dict) -> None:
    write_text(Path(folder) / MANIFEST_NAME, json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def sidecar_path(log_path) -> Path | None:
    """The simulator truth file read with a log (``flight.truth.csv`` or
    ``flight.bin.truth.csv`` beside ``flight.bin``): baroins_cli.io's own rule."""
    from ..io import sidecar_truth_path

    return sidecar_truth_path(Path(log_path))


def sidecar_sha256(log_path) -> str | None:
    """sha256 of the log's truth side file, None when it has none."""
    side = sidecar_path(log_path)
    return file_sha256(side) if side is not None else None


def is_current(folder: Path, *, input_sha256: str, config_sha256: str, version: str,
               sidecar: str | None = None) -> dict | None:
    """The manifest when folder holds complete, current outputs for this input; else None."""
    m = read_manifest(folder)
    if m is None:
        return None
    if (m.get("input_sha256"), m.get("config_sha256"), m.get("baroins_version"),
            m.get("sidecar_sha256")) != (input_sha256, config_sha256, version, sidecar):
        return None
    for name, info in (m.get("files") or {}).items():
        p = Path(folder) / name
        try:
            if p.stat().st_size != info.get("bytes"):
                return None
        except OSError:
            return None
    return m


def install(tmp: Path, final: Path) -> None:
    """Move a completed temporary folder onto ``final``, replacing an older one.

    The old folder (if any) is first renamed aside, so at every moment ``final`` is either
    absent, the complete old outputs, or the complete new outputs (the caller writes the
    manifest into ``tmp`` first).
    """
    old = None
    if final.exists():
        old = final.parent / f".{final.name}{OLD_MARK}{os.getpid()}"
        remove_tree(old)
        os.replace(final, old)
    os.replace(tmp, final)
    if old is not None:
        remove_tree(old)


class OutdirLock:
    """An exclusive lock on OUTDIR (io/lock.py, the lock fuse takes too) so two batches, or a
    batch and a fuse, never write, or clean up after, each other in the same folder."""

    def __new__(cls, outdir: Path):
        from ..io.lock import OutputLock

        return OutputLock(outdir, "batch", create=False)
        return False
