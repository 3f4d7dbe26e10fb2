"""GPS time -> UTC, and the log clock -> UTC offset the readers put in ``meta["utc_offset_s"]``.

``meta["utc_offset_s"]``: add it to a time on the log's clock (``t_s``) to get UNIX time
(seconds since 1970-01-01T00:00:00Z, UTC).  Readers set it only when the log carries GPS or
UTC time (DataFlash GPS.GWk/GMS, ULog vehicle_gps_position.time_utc_usec, MAVLink
SYSTEM_TIME); ``fuse`` then writes a ``time_utc`` column.
"""
from __future__ import annotations

import numpy as np

#: UNIX time of the GPS epoch, 1980-01-06T00:00:00Z
GPS_EPOCH_UNIX_S = 315964800.0
#: (UNIX time from which it holds, GPS - UTC in seconds); leap seconds since 2009
_LEAPS = ((1230768000.0, 15), (1341100800.0, 16), (1435708800.0, 17), (1483228800.0, 18))
#: earliest plausible UNIX time of a flight log (2009-01-01)
MIN_UNIX_S = 1230768000.0


def gps_leap_s(unix_s: float) -> int:
    """GPS - UTC (leap seconds) at UNIX time unix_s (15 before 2012-07-01 ... 18 since 2017)."""
    leap = _LEAPS[0][1]
    for since, n in _LEAPS:
        if unix_s >= since:
            leap = n
    return leap


def gps_to_unix_s(week, ms_of_week) -> np.ndarray:
    """UTC as UNIX seconds from GPS week and milliseconds of the week."""
    g = GPS_EPOCH_UNIX_S + np.asarray(week, float) * 604800.0 + np.asarray(ms_of_week, float) * 1e-3
    if g.size == 0:
        return g
    return g - gps_leap_s(float(np.nanmedian(g)))


def clock_offset_s(t_s, unix_s) -> float | None:
    """Median of unix_s - t_s over the plausible samples (after 2009, finite), or None."""
    t = np.asarray(t_s, float)
    u = np.asarray(unix_s, float)
    ok = np.isfinite(t) & np.isfinite(u) & (u > MIN_UNIX_S)
    if ok.sum() < 1:
        return None
    return float(np.median(u[ok] - t[ok]))
