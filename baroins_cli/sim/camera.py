"""Camera triggers for a simulated flight (``baroins simulate --camera-interval S``): a
survey camera fired every S seconds while the vehicle is airborne, as the stream of kind
``event`` (``label`` "CAM N", ``image`` N) that every writer logs in its format: DataFlash
``CAM``, ULog ``camera_capture``, tlog ``CAMERA_FEEDBACK``, CSV ``camera_image``."""
from __future__ import annotations

import numpy as np

#: airborne: the truth at least this far above its lowest altitude
AIRBORNE_M = 2.0


def trigger_times(t_s, alt_m, interval_s: float) -> np.ndarray:
    """Every ``interval_s`` from the first epoch the truth is AIRBORNE_M above its lowest
    altitude, while it stays above that (triggers stop at landing)."""
    t = np.asarray(t_s, float)
    a = np.asarray(alt_m, float)
    up = a > np.nanmin(a) + AIRBORNE_M
    if not up.any():
        return np.zeros(0)
    t0, t1 = t[np.argmax(up)], t[len(up) - 1 - np.argmax(up[::-1])]
    tt = np.arange(t0 + interval_s, t1, interval_s)
    i = np.clip(np.searchsorted(t, tt), 0, len(t) - 1)
    return tt[up[i]]


def add_camera_triggers(result, interval_s: float) -> np.ndarray:
    """Add the ``event`` stream (camera triggers every ``interval_s`` in the air) to
    ``result.series``; returns the trigger times (s, the log clock)."""
    if not interval_s > 0:
        from ..errors import UsageError
        raise UsageError(f"--camera-interval must be > 0 seconds, got {interval_s:g}")
    tr = result.truth
    t = trigger_times(tr.t_baro_s, tr.alt_baro_true_m, float(interval_s))
    result.series.streams = [s for s in result.series.streams if s.kind != "event"]
    result.series.add(_stream(t))
    return t


def _stream(times):
    from ..series import Stream

    n = len(times)
    img = np.arange(1, n + 1, dtype=np.float64)
    return Stream(kind="event", instance=0, origin="simulated camera",
                  data={"t_s": np.asarray(times, float),
                        "label": np.array([f"CAM {k}" for k in range(1, n + 1)], dtype=str),
                        "image": img})
