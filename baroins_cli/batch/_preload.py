"""Imported once by the batch forkserver, so forked workers start warm: the heavy modules
imported and the numba kernels (DataFlash scan, filter, smoother) compiled or loaded from
numba's cache, once for all workers instead of once per worker (~3 s each on a small
machine with a warm cache, much more when cold).

Any failure is ignored here: a worker then imports (and reports) it itself.

It also quiets the one traceback a worker prints by itself: a worker forked while the batch
stops (Ctrl-C, SIGTERM) finds its parent's pipes and semaphores gone before it could run
anything, and multiprocessing printed that ``FileNotFoundError`` / ``EOFError`` under the
batch's own one-line report.  Any other start-up failure is printed as before (and the
batch reports the broken pool).
"""
import importlib
import sys

_GONE = (FileNotFoundError, EOFError, ConnectionError)


def _excepthook(typ, value, tb, _default=sys.excepthook):
    if issubclass(typ, _GONE):
        return                 # the batch that forked this worker is stopping: say nothing
    _default(typ, value, tb)


sys.excepthook = _excepthook

MODULES = ("numpy", "pandas", "scipy.linalg", "scipy.stats", "baroins_cli.config",
           "baroins_cli.io", "baroins_cli.align", "baroins_cli.pipeline.fuse",
           "baroins_cli.pipeline.fit", "baroins_cli.batch.runner")


def warm_up() -> None:
    """Run a tiny simulated flight through the DataFlash reader and fuse (in memory)."""
    import io
    import warnings

    from baroins_cli.config import load_config
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.io import read_log
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import log_bytes

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate("copter", duration_s=80, seed=0, imu_rate_hz=20, att_rate_hz=10,
                     baro_rate_hz=5, truth_rate_hz=5, gps_rate_hz=1)
        fs = read_log(io.BytesIO(log_bytes(r, "bin")))
        fuse(fs, load_config())


for _m in MODULES:
    try:
        importlib.import_module(_m)
    except BaseException:  # noqa: BLE001 - a broken optional import must not kill the server
        pass
try:
    warm_up()
except BaseException:  # noqa: BLE001
    pass
