"""Read (and align) a big log in a forked child while this process loads what fuse needs next.

A fresh ``baroins fuse`` spends about 0.8 s importing numba, loading its first cached kernel
(numba installs its registries then, importing scipy.linalg) and importing scipy.optimize:
Python code holding the GIL, one core.  Reading and aligning an hour's log is as long again
and also holds the GIL much of the time (a thread doing the imports beside the read made the
hour log 0.5 s slower).  A child process does not share the GIL: it reads and aligns (the
same code on the same inputs, so the same arrays), the parent loads the compiled code
meanwhile, then takes the arrays back from a memory file the child wrote them into (~30 MB
for an hour at 400 Hz; the arrays stay there, as views).

Only on Linux (fork), in a process that has not loaded numba yet (a fresh command, not
batch's warmed workers or the tests' in-process runs) and runs no other thread (fork copies
only the caller's) but ones marked ``fork_safe`` (the command's progress line, which only
waits then), and for logs of READ_AHEAD_MIN_BYTES or more.  Whenever the child does
not hand back a result (an error in the log, a crash) the caller does the work itself, so an
error is raised exactly as without this module.
"""
from __future__ import annotations

import mmap
import os
import pickle
import signal
import struct
import sys
import threading

#: logs from this size are read in a child (below, the read is short and the imports are not
#: worth a fork)
READ_AHEAD_MIN_BYTES = 8 * 2**20
#: BAROINS_READ_AHEAD=0 turns it off, =1 forces it on for any size (tests of the path)
ENV = "BAROINS_READ_AHEAD"


def usable(log) -> bool:
    """Whether ``log`` (a path) may be read in a forked child from this process."""
    flag = os.environ.get(ENV, "")
    if flag == "0" or not sys.platform.startswith("linux") or not hasattr(os, "memfd_create"):
        return False
    others = [t for t in threading.enumerate() if t is not threading.current_thread()]
    if "numba" in sys.modules or not all(getattr(t, "fork_safe", False) for t in others):
        return False
    try:
        return flag == "1" or os.path.getsize(log) >= READ_AHEAD_MIN_BYTES
    except (OSError, TypeError, ValueError):
        return False


_ALIGN = 64
_HEAD = struct.Struct("<QQ")      # pickle length, buffer count; then (offset, length) each


def _pack(obj, fd: int) -> None:
    """obj pickled into the memory file fd: a header, the pickle stream, then each array's
    data (protocol 5, out of band) at a 64-byte aligned offset."""
    bufs = []
    data = pickle.dumps(obj, protocol=5, buffer_callback=bufs.append)
    raws = [memoryview(b.raw()) for b in bufs]
    pos = _HEAD.size + 16 * len(raws) + len(data)
    table = []
    for r in raws:
        pos = -(-pos // _ALIGN) * _ALIGN
        table.append((pos, r.nbytes))
        pos += r.nbytes
    os.ftruncate(fd, max(pos, 1))
    with mmap.mmap(fd, max(pos, 1)) as mm:
        head = _HEAD.pack(len(data), len(raws)) + b"".join(struct.pack("<QQ", *t) for t in table)
        mm[:len(head)] = head
        mm[len(head):len(head) + len(data)] = data
        for (off, n), r in zip(table, raws):
            mm[off:off + n] = r.cast("B")


def _unpack(fd: int):
    """The object _pack wrote; its arrays are views on the memory file's pages (aligned,
    writable, no copy)."""
    size = os.fstat(fd).st_size
    mm = mmap.mmap(fd, size)
    view = memoryview(mm)
    ld, nb = _HEAD.unpack_from(mm, 0)
    table = [struct.unpack_from("<QQ", mm, _HEAD.size + 16 * i) for i in range(nb)]
    start = _HEAD.size + 16 * nb
    return pickle.loads(view[start:start + ld], buffers=[view[o:o + n] for o, n in table])


class InChild:
    """``fn(*args)`` in a forked child; :meth:`result` returns its value, or None when the
    child gave none (the caller then calls fn itself).

    The value comes back through an anonymous memory file the child fills in its own time
    (a pipe made the parent wait while 30 MB went through it 64 kB at a time, then copy it
    again into fresh arrays: 80 ms for the hour log); one byte on a pipe says it is there."""

    def __init__(self, fn, *args):
        self._fd = os.memfd_create("baroins-read-ahead", os.MFD_CLOEXEC)
        try:
            r, w = os.pipe()
        except OSError:
            os.close(self._fd)
            raise
        try:
            pid = os.fork()
        except OSError:
            for fd in (self._fd, r, w):
                os.close(fd)
            raise
        if pid == 0:                                   # the child
            code = 1
            try:
                os.close(r)
                try:
                    value = fn(*args)
                except BaseException:                  # noqa: BLE001 - the parent redoes it
                    value = None
                else:
                    _pack(value, self._fd)
                    os.write(w, b"1")
                code = 0
            finally:
                os._exit(code)                         # no atexit handlers, no stdio flush
        os.close(w)
        self._pid, self._r = pid, r

    def result(self):
        try:
            done = os.read(self._r, 1) == b"1"         # b"": the child ended without a value
            value = _unpack(self._fd) if done else None
        except Exception:                              # noqa: BLE001 - redone by the caller
            value = None
        finally:
            os.close(self._r)
            os.close(self._fd)
            # reaped beside the caller: the child is still giving its memory back
            threading.Thread(target=_reap, args=(self._pid,), daemon=True).start()
        return value

    def cancel(self) -> None:
        """Stop the child (the caller is leaving on an error of its own)."""
        try:
            os.kill(self._pid, signal.SIGKILL)
            os.waitpid(self._pid, 0)
        except OSError:
            pass
        for fd in (self._r, self._fd):
            try:
                os.close(fd)
            except OSError:
                pass


def _reap(pid: int) -> None:
    try:
        os.waitpid(pid, 0)
    except OSError:
        pass


def warm_up(cfg) -> None:
    """Load what fuse_inputs will need for cfg's model: numba and the engine's kernels (the
    first cached kernel loaded installs numba's registries, ~0.3 s), and scipy.optimize when
    parameters are to be identified.  No state that results depend on."""
    from ..core.models import model_spec
    from .settings import free_parameters

    if model_spec(cfg.filter.model).fixed_gains:
        return
    import numpy as np

    from ..estimate import fuse, plans  # noqa: F401
    from ..estimate.epochs import preintegrate

    x = np.arange(2.0)
    preintegrate(x, x, x, x)
    if free_parameters(cfg):
        import scipy.optimize  # noqa: F401
