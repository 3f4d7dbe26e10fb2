"""Work in a background thread whose result or error the caller collects (numpy gathers and
hashlib release the GIL, so such work overlaps the caller's on a second core)."""
from __future__ import annotations

import threading

#: the thread-count variables of the BLAS/OpenMP libraries numpy and scipy load (read once,
#: when the library loads): batch's workers and the fuse command set them to 1
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_blas() -> None:
    """One BLAS/OpenMP thread for the libraries loaded from now on (a value the user set is
    kept); a no-op for a library already loaded."""
    import os

    for k in THREAD_ENV:
        os.environ.setdefault(k, "1")


class InBackground:
    """``fn(*args)`` in a daemon thread; :meth:`result` waits for it and returns its value or
    re-raises its exception in the caller's thread."""

    def __init__(self, fn, *args):
        self._out = self._err = None
        self._th = threading.Thread(target=self._run, args=(fn, args), daemon=True)
        self._th.start()

    def _run(self, fn, args):
        try:
            self._out = fn(*args)
        except BaseException as e:  # noqa: BLE001 - handed to the caller in result()
            self._err = e

    def join(self) -> None:
        self._th.join()

    def result(self):
        self._th.join()
        if self._err is not None:
            raise self._err
        return self._out
