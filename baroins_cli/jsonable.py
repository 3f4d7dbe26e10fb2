"""Plain-JSON values from numpy-laden results (summary.json, fit --json, batch rows)."""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


def jsonable(x):
    """dicts (any Mapping)/lists/tuples recursively; numpy scalars and arrays to Python; NaN/inf to None
    (strict JSON has no NaN)."""
    if isinstance(x, Mapping):          # dicts, and the typed Config / FuseSummary
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    return x
