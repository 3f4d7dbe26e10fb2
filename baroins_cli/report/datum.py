"""One datum and one clock for fuse's outputs.

``alt_fused_m`` and the baro are on the baro's datum (for ArduPilot: zero at home), while
the reference and truth are above mean sea level.  When the log places the fused altitude
above sea level, fused.csv also carries ``alt_fused_amsl_m`` and ``alt_filtered_amsl_m``: the
same estimates plus one offset, summary.json's ``datum.baro_to_amsl_m``, estimated once here
from the fused altitude against the best AMSL target the log has:

1. the simulator's truth when it is above sea level (SITL's SIM, PX4's global ground truth);
2. else the reference when it is (GPS, RTK, a CSV ``ref_alt_m``) and passed its quality gate
   (only the samples the gate kept);
3. else the absolute pressure by the standard atmosphere (ISA, 1013.25 hPa at sea level: the
   day's sea-level pressure is unknown, so this can be 100 m off; no std is given);
4. else none (no ``*_amsl_m`` columns).

For 1 and 2 the offset is the mean of ``target - alt_fused_m`` over the rows fuse scores
(target, fused and baro finite): the very number, sign and rows of ``scores.datum_offset_m``
when the scores are against the same target, so the AMSL column has no mean error against it.
Its std (``std_m``) comes from batch means and the residual's autocorrelation
(references.datum_offset).  The alignment's own offset (``AlignedInputs.baro_to_amsl_m``)
only places the baro for the gravity model.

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


def _is_amsl(inp, role: str) -> bool:
    """Whether the truth / the reference of ``inp`` is above mean sea level: the alignment's
    flag, else (inputs built by hand) whether the alignment placed the baro with it."""
    flag = (getattr(getattr(inp, "truth", None), "amsl", None) if role == "truth"
            else getattr(inp, "ref_amsl", None))
    if flag is not None:
        return bool(flag)
    src = getattr(inp, "baro_to_amsl_source", "none") or "none"
    origin = (getattr(inp, "sources", None) or {}).get("truth" if role == "truth" else "ref", "")
    return bool(origin) and src not in ("none",) and origin.startswith(src)


def estimate(inp, res) -> dict:
    """The datum (see the module docstring): offset, std_m, source, against, rows."""
    from ..references import datum_offset

    sources = getattr(inp, "sources", None) or {}
    if res is not None:
        for role, rows in (("truth", res.alt_truth_m), ("reference", res.alt_ref_m)):
            key = "truth" if role == "truth" else "ref"
            if rows is None or not _is_amsl(inp, key):
                continue
            ok = (np.isfinite(rows) & np.isfinite(res.alt_fused_m)
                  & np.isfinite(res.alt_baro_m))
            off, sd, n = datum_offset(res.t_s, np.where(ok, res.alt_fused_m, np.nan), rows)
            if n >= 3 and math.isfinite(off):
                return {"offset": off, "std_m": sd, "source": sources.get(key, role).split(" (")[0],
                        "against": role, "rows": n}
    src = getattr(inp, "baro_to_amsl_source", "none") or "none"
    off = float(getattr(inp, "baro_to_amsl_m", 0.0))
    if src != "none" and math.isfinite(off):
        against = "pressure" if src.startswith("pressure") else "alignment"
        return {"offset": off, "std_m": None, "source": src, "against": against, "rows": None}
    return {"offset": None, "std_m": None, "source": "none", "against": None, "rows": None}


def summary_sections(inp, meta: dict | None, res=None) -> dict:
    """summary.json's ``datum`` (always) and ``clock`` (when the log has UTC) sections;
    ``res`` (the FusionResult) for the datum of the fused altitude against its target."""
    e = estimate(inp, res)
    off = e["offset"]
    amsl = off is not None and math.isfinite(off)
    how = {"truth": "the mean of truth - alt_fused_m over the scored rows",
           "reference": "the mean of reference - alt_fused_m over the scored rows (the "
                        "samples its quality gate kept)",
           "pressure": "the absolute pressure by the ISA (standard sea-level pressure: can be "
                       "100 m off)",
           "alignment": "the alignment's offset of the baro"}.get(e["against"], "")
    out = {"datum": {
        "baro_to_amsl_m": off if amsl else None,
        "std_m": e["std_m"] if amsl else None,
        "source": e["source"],
        "against": e["against"] if amsl else None,
        "rows": e["rows"],
        "method": how,
        "columns": list(AMSL_COLUMNS) if amsl else [],
        "note": ("alt_*_amsl_m = alt_* + baro_to_amsl_m: the fused and filtered altitude on the "
                 "datum of " + e["source"] + " (above mean sea level); alt_fused_m, "
                 "alt_filtered_m and alt_baro_m stay on the baro's own datum; "
                 "scores.datum_offset_m is the same offset when the scores are against the "
                 "same target") if amsl else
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
    out["log"] = log_section(inp, meta)
    return out


#: the firmware parameters the report's header shows, when the log records them: what decides
#: the onboard height estimate and the baro's own corrections
KEY_PARAMS = ("AHRS_EKF_TYPE", "EK3_SRC1_POSZ", "EK2_ALT_SOURCE", "EK3_ALT_M_NSE", "EK2_ALT_M_NSE",
              "BARO_PRIMARY", "BARO1_THST_SCALE", "BARO1_WCF_ENABLE", "GND_ALT_OFFSET",
              "INS_ACCEL_FILTER", "SCHED_LOOP_RATE", "LOG_BITMASK",
              "EKF2_HGT_REF", "EKF2_HGT_MODE", "EKF2_BARO_NOISE", "EKF2_BARO_DELAY",
              "EKF2_GPS_V_NOISE", "IMU_ACCEL_CUTOFF", "SENS_BARO_QNH", "MAV_TYPE")
#: decimals of the place shown (first fix): 0.001 deg is about 100 m
PLACE_DECIMALS = 3


def log_section(inp, meta: dict | None) -> dict:
    """summary.json's ``log``: what the report's header shows of the log itself: vehicle,
    firmware, board, duration (first to last baro sample, s), the place of the first fix
    (rounded to PLACE_DECIMALS) and the key parameters (KEY_PARAMS) the log records."""
    meta = meta or {}
    t = np.asarray(getattr(inp, "t_baro_s", []), float)
    out = {"vehicle": meta.get("vehicle"), "firmware": meta.get("firmware"),
           "board": meta.get("board") or meta.get("hardware"),
           "duration_s": float(t[-1] - t[0]) if len(t) > 1 else None}
    lat, lon = meta.get("lat_deg"), meta.get("lon_deg")
    out["place"] = ({"lat_deg": round(float(lat), PLACE_DECIMALS),
                     "lon_deg": round(float(lon), PLACE_DECIMALS),
                     "source": meta.get("latlon_source") or "GPS"}
                    if lat is not None and lon is not None and math.isfinite(float(lat))
                    and math.isfinite(float(lon)) else None)
    params = meta.get("params") or {}
    out["parameters"] = {k: _plain_number(params[k]) for k in KEY_PARAMS if k in params}
    return out


def _plain_number(v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    return int(f) if f.is_integer() else f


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
