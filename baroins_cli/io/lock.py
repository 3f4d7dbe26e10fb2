"""One run at a time in an output folder: ``OUTDIR/.baroins.lock``, an exclusive ``flock``.

Two runs writing one folder undo each other (fuse removes the outputs of an earlier run that
it does not write: one run exited 0 after the other deleted its report.html and PNGs).  The
second run refuses at once, in one line naming the first (its pid and command), before any
work; ``fuse`` and ``batch`` take the same lock, so they exclude each other too.  The lock
goes with the process (the kernel releases a dead run's ``flock``): a lock file left by a
crash stops nobody.  On release the file is removed, and a folder the run created and left
empty (it failed before writing anything) too.  A no-op where ``fcntl`` is missing.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import UsageError

LOCK_NAME = ".baroins.lock"


class OutputLock:
    """``with OutputLock(outdir, "fuse"):`` -- see the module docstring."""

    def __init__(self, outdir, command: str, create: bool = True):
        self.folder = Path(outdir)
        self.path = self.folder / LOCK_NAME
        self.command = command
        self.create = create
        self.fd = None
        self.created = False

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            return self
        from .names import display_path

        if self.create and not self.folder.exists():
            try:
                self.folder.mkdir(parents=True)
                self.created = True
            except FileExistsError:
                pass
            except OSError as e:
                raise UsageError(f"cannot create output folder {display_path(self.folder)}: "
                                 f"{e.strerror}; choose a writable -o") from None
        if not self.folder.is_dir():
            raise UsageError(f"output path {display_path(self.folder)} exists and is not a "
                             f"folder; choose another -o")
        for _ in range(10):      # the holder may remove the file between our open and flock
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise UsageError(f"cannot write in output folder {display_path(self.folder)}: "
                                 f"{e.strerror}; choose a writable -o") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                try:
                    other = os.read(fd, 64).decode("ascii", "replace").split()
                except OSError:
                    other = []
                os.close(fd)
                pid = other[0] if other else "?"
                what = other[1] if len(other) > 1 else "run"
                raise UsageError(f"another baroins {what} (pid {pid}) is writing to "
                                 f"{display_path(self.folder)}; wait for it to finish or give "
                                 f"another -o") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)              # locked a file its holder had just removed: again
        else:  # pragma: no cover - ten removals in a row
            raise UsageError(f"cannot lock output folder {display_path(self.folder)}; try again")
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {self.command}\n".encode())
        self.fd = fd
        return self

    def __exit__(self, *exc):
        if self.fd is None:
            return False
        import fcntl

        try:
            os.unlink(self.path)
        except OSError:
            pass
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = None
        if self.created:
            try:
                self.folder.rmdir()         # only when empty: a run that wrote nothing
            except OSError:
                pass
        return False
