"""One datum and one clock for fuse's outputs.

``alt_fused_m`` and the baro are on the baro's datum (for ArduPilot: zero at home), while
the reference and truth are above mean sea level.  When the log places the baro above sea
level (a reference, the simulator's truth, or the absolute pressure), fused.csv also carries
``alt_fused_amsl_m`` and ``alt_filtered_amsl_m``: the same estimates plus the baro-to-AMSL
offset of the alignment (``AlignedInputs.baro_to_amsl_m``, the median of reference - baro),
so they sit on the reference's datum.  summary.json's ``datum`` section gives the offset and
its source.

When the reader found GPS/UTC time (``FlightSeries.meta["utc_offset_s"]``, see
io/gpstime.py) fused.csv carries ``time_utc`` (ISO 8601, UTC, milliseconds, ``Z``) and
summary.json's ``clock`` section the offset and the first and last epoch in UTC.
"""
from __future__ import annotations

import math

import numpy as np

#: the columns this module adds to fused.csv (after docs/design.md's, in this order)
AMSL_COLUMNS = ("alt_fused_amsl_m", "alt_filtered_amsl_m")
UTC_COLUMN = "time_utc"


def utc_datetime64(unix_s) -> np.ndarray:
    """UNIX seconds -> numpy datetime64[ms] (UTC), rounded to the millisecond."""
    return np.round(np.asarray(unix_s, float) * 1e3).astype("int64").astype("datetime64[ms]")


def iso_utc(unix_s) -> np.ndarray:
    """ISO 8601 UTC strings with milliseconds, '2026-01-01T00:00:05.250Z' (fixed width 24)."""
    ms = np.round(np.asarray(unix_s, float) * 1e3).astype("int64").astype("datetime64[ms]")
    return np.char.add(np.datetime_as_string(ms, unit="ms"), "Z").astype("U24")


def summary_sections(inp, meta: dict | None) -> dict:
    """summary.json's ``datum`` (always) and ``clock`` (when the log has UTC) sections."""
    src = getattr(inp, "baro_to_amsl_source", "none") or "none"
    off = float(getattr(inp, "baro_to_amsl_m", 0.0))
    amsl = src != "none" and math.isfinite(off)
    out = {"datum": {
        "baro_to_amsl_m": off if amsl else None,
        "source": src,
        "columns": list(AMSL_COLUMNS) if amsl else [],
        "note": ("alt_*_amsl_m = alt_* + baro_to_amsl_m: the fused and filtered altitude on the "
                 "reference's datum (above mean sea level); alt_fused_m, alt_filtered_m and "
                 "alt_baro_m stay on the baro's own datum") if amsl else
                ("the log gives no absolute altitude (reference, truth or pressure): the "
                 "altitudes stay on the baro's own datum, no *_amsl_m columns"),
    }}
    utc = (meta or {}).get("utc_offset_s")
    if utc is not None and math.isfinite(float(utc)):
        t = np.asarray(inp.t_baro_s, float)
        out["clock"] = {"utc_offset_s": float(utc), "column": UTC_COLUMN,
                        "start_utc": str(iso_utc(t[:1] + utc)[0]) if len(t) else None,
                        "end_utc": str(iso_utc(t[-1:] + utc)[0]) if len(t) else None,
                        "note": "UNIX time = time_s + utc_offset_s (from the log's GPS time)"}
    return out


def extra_columns(res, summary: dict) -> dict:
    """The columns to append to fused.csv: the AMSL altitudes and time_utc, as available."""
    cols = {}
    d = summary.get("datum") or {}
    off = d.get("baro_to_amsl_m")
    if off is not None:
        cols["alt_fused_amsl_m"] = res.alt_fused_m + off
        cols["alt_filtered_amsl_m"] = res.alt_filtered_m + off
    c = summary.get("clock") or {}
    if c.get("utc_offset_s") is not None:
        # datetime64[ms]: the CSV writer prints ISO 8601 (...T00:00:05.250Z), parquet keeps a
        # UTC timestamp, to_dataframe() a timezone-aware datetime column
        cols[UTC_COLUMN] = utc_datetime64(np.asarray(res.t_s, float) + c["utc_offset_s"])
    return cols
