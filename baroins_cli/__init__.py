"""baroins: baro-inertial altitude fusion for recorded flight logs.

Python API (for notebooks)::

    import baroins_cli as bi
    run = bi.fuse("flight.bin")          # FuseRun
    df = run.to_dataframe()              # fused.csv's columns as a pandas DataFrame
    run.write("out/")                    # the files `baroins fuse -o out/` writes
    fig = run.plot()                     # the altitude figure (matplotlib)
    fr = bi.fit("flight.bin")            # FitRun; fr.to_toml() is a config for fuse
    fs = bi.read_log("flight.bin")       # FlightSeries
"""
from __future__ import annotations

import os as _os
import signal as _signal
import sys as _sys

from ._version import __version__


def interrupted_at_start(signum, frame):      # pragma: no cover - timing
    """SIGINT while the console script still imports: one line and 130, not a traceback."""
    _os.write(2, b"Error: interrupted (Ctrl-C) while starting; nothing was done\n")
    _os._exit(130)


# the `baroins` console script only (a library's importer keeps its own Ctrl-C): a Ctrl-C
# while click and the command's modules import is one line and exit 130; the command
# (cli.LazyGroup.invoke) hands SIGINT back to Python's KeyboardInterrupt before it runs
# ("-m": `python -m baroins_cli`, while runpy still imports the package)
if (_os.path.basename(_sys.argv[0]) if _sys.argv else "") in ("baroins", "-m") and \
        _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
    _signal.signal(_signal.SIGINT, interrupted_at_start)

__all__ = ["__version__", "fuse", "fit", "read_log", "load_config"]


def __getattr__(name):  # lazy: importing the package stays cheap
    if name == "read_log":
        from .api import read_log
        return read_log
    if name == "load_config":
        from .config import load_config
        return load_config
    if name == "fuse":
        from .api import fuse
        return fuse
    if name == "fit":
        from .api import fit
        return fit
    raise AttributeError(name)
