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

from ._version import __version__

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
