"""Read (and align) a big log in a forked child while this process loads what fuse needs next.

A fresh ``baroins fuse`` spends about 0.8 s importing numba, loading its first cached kernel
(numba installs its registries then, importing scipy.linalg) and importing scipy.optimize:
Python code holding the GIL, one core.  Reading and aligning an hour's log is as long again
and also holds the GIL much of the time (a thread doing the imports beside the read made the
hour log 0.5 s slower).  A child process does not share the GIL: it reads and aligns (the
same code on the same inputs, so the same arrays), the parent loads the compiled code
meanwhile, then takes the arrays back through a pipe (pickled, ~30 MB for an hour at
400 Hz, some 30 ms).

Only on Linux (fork), in a process that has not loaded numba yet (a fresh command, not
batch's warmed workers or the tests' in-process runs) and runs no other thread (fork copies
only the caller's), and for logs of READ_AHEAD_MIN_BYTES or more.  Whenever the child does
not hand back a result (an error in the log, a crash) the caller does the work itself, so an
error is raised exactly as without this module.
"""
from __future__ import annotations

import os
import pickle
import signal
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
    if flag == "0" or not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return False
    if "numba" in sys.modules or threading.active_count() > 1:
        return False
    try:
        return flag == "1" or os.path.getsize(log) >= READ_AHEAD_MIN_BYTES
    except (OSError, TypeError, ValueError):
        return False


class InChild:
    """``fn(*args)`` in a forked child; :meth:`result` returns its value, or None when the
    child gave none (the caller then calls fn itself)."""

    def __init__(self, fn, *args):
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:                                   # the child
            code = 1
            try:
                os.close(r)
                try:
                    out = ("ok", fn(*args))
                except BaseException:                  # noqa: BLE001 - the parent redoes it
                    out = ("failed", None)
                with os.fdopen(w, "wb") as f:
                    # protocol 4: every array is rebuilt in fresh (aligned) memory
                    pickle.dump(out, f, protocol=4)
                code = 0
            finally:
                os._exit(code)                         # no atexit handlers, no stdio flush
        os.close(w)
        self._pid, self._r = pid, r

    def result(self):
        try:
            with os.fdopen(self._r, "rb") as f:
                kind, value = pickle.load(f)
        except Exception:                              # noqa: BLE001 - the child died
            kind, value = "failed", None
        finally:
            os.waitpid(self._pid, 0)
        return value if kind == "ok" else None

    def cancel(self) -> None:
        """Stop the child (the caller is leaving on an error of its own)."""
        try:
            os.kill(self._pid, signal.SIGKILL)
            os.waitpid(self._pid, 0)
        except OSError:
            pass
        try:
            os.close(self._r)
        except OSError:
            pass


def warm_up(cfg) -> None:
    """Load what fuse_inputs will need for cfg's model: numba and the vertical channel's
    kernels (the first cached kernel loaded installs numba's registries, ~0.3 s), and
    scipy.optimize when parameters are to be identified.  No state that results depend on."""
    from ..core.fuse import filter_model, free_parameters

    mdl = filter_model(cfg, None)
    if mdl.spec.fixed_gains:
        return
    import numpy as np

    from ..core import calibrate, runs  # noqa: F401
    from ..core.vertical import preintegrate

    x = np.arange(2.0)
    preintegrate(x, x, x, x)
    if free_parameters(cfg, mdl.with_bias):
        import scipy.optimize  # noqa: F401
