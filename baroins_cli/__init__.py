"""baroins: baro-inertial altitude fusion for recorded flight logs.

Python API (for notebooks)::

    from baroins_cli import read_log, load_config
    fs = read_log("flight.bin")
"""
from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__", "read_log", "load_config"]


def __getattr__(name):  # lazy: importing the package stays cheap
    if name == "read_log":
        from .io import read_log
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
