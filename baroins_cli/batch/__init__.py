"""``baroins batch``: fuse (and fit) over many logs, in parallel, with CI checks.

Modules: :mod:`.discovery` (finding logs, naming output folders), :mod:`.runner` (worker
processes, crash isolation, interruption, :func:`run_batch`), :mod:`.cache` (manifests,
resumable re-runs), :mod:`.summary` (rows, checks, exit code), :mod:`.junit` (JUnit XML),
:mod:`.dask_backend` (``--scheduler``), :mod:`.progress`.
"""
from __future__ import annotations

__all__ = ["run_batch", "discover_logs", "Checks", "BatchResult"]


def __getattr__(name):
    if name in ("run_batch", "BatchResult"):
        from . import runner
        return getattr(runner, name)
    if name == "discover_logs":
        from .discovery import discover_logs
        return discover_logs
    if name == "Checks":
        from .summary import Checks
        return Checks
    raise AttributeError(name)
