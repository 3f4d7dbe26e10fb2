"""What the filter did at an epoch: the one enum of status codes.

The engine (estimate/engine.py, the fault policy's codes) and the feedback formulation's
generated kernels (core/_kf_unrolled.py, whose generator, tools/gen_kf_kernels.py, writes
them in as constants from this enum: OK and REJECTED) write these codes.  fused.csv's
``status`` column holds their names (:meth:`Status.names`).  Importing this module costs
nothing (no numpy): the generator and the CLI may.
"""
from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
    """What the filter did at an epoch (fused.csv's ``status`` column: the names, lower case)."""

    OK = 0            # measurement update taken (also the first epoch, where the filter starts)
    REJECTED = 1      # innovation outside the gate, or the update switched off by the caller
    REANCHORED = 2    # INS re-anchored to the baro (variances inflated), then updated
    GAP = 3           # first epoch after a logging gap (the filter restarts) or no INS: the baro
    #                   (within 5 s of the log's first or last INS epoch, weighed with the run's
    #                   state carried there: estimate/fuse.py EDGE_S)
    SKIPPED = 4       # update skipped by request (ground-effect band, mode "skip"); "rejected" in fused.csv
    DEWEIGHTED = 5    # updated with R times the ground-effect scale; "ok" in fused.csv

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return ("ok", "rejected", "reanchored", "gap", "rejected", "ok")

    @classmethod
    def updated(cls) -> tuple["Status", ...]:
        """The codes of epochs whose measurement update was taken."""
        return (cls.OK, cls.DEWEIGHTED, cls.REANCHORED)
