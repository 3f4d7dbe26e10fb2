"""Simulator with known truth: trajectories, sensor models, writers of every format.

Python API::

    from baroins_cli.sim import simulate, write_sim
    r = simulate("copter", duration_s=120, seed=1, acc_bias_mps2=(0.05, 0, 0.1))
    write_sim(r, "flight.bin")          # + flight.truth.csv

    from baroins_cli.sim import presets
    r = presets.flight("copter_vibe25", seed=3, duration_s=600)   # named unkind flights
"""
from __future__ import annotations

__all__ = ["simulate", "write_sim", "SimResult", "SimParams", "SimTruth", "default_params",
           "presets"]


def __getattr__(name):
    if name in ("simulate", "SimResult", "SimParams", "SimTruth", "default_params"):
        from . import simulator
        return getattr(simulator, name)
    if name == "presets":
        import importlib
        return importlib.import_module(__name__ + ".presets")
    if name == "write_sim":
        from .writers import write_sim
        return write_sim
    raise AttributeError(name)
