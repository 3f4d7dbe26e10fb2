"""The analyst's exports of ``fuse``: ``events.csv`` (``--events``), the 3-D track
(``--track kml|gpx``) and the altitudes in feet (``--units ft``).

- ``events.csv``: one row per camera trigger or log event (``AlignedInputs.events``: its
  ``t_s``, ``label``; and, where the log records the vehicle's state, ``armed``, ``disarmed``,
  ``took off``, ``landed``): ``time_s``, ``time_utc`` (when the log has UTC), ``label``,
  ``alt_fused_m``, ``alt_fused_std_m``, ``alt_fused_amsl_m`` (when the log has an absolute
  datum), ``vz_fused_mps``, ``lat_deg``, ``lon_deg`` (the GPS position at that time, when the
  log has one), ``note`` (empty, or why the altitude is missing: outside the fused span, in a
  logging gap).  The fused values are interpolated linearly between the two output epochs
  around the event; none across a logging gap.
- ``track.kml`` / ``track.gpx``: the GPS's horizontal track at its fixes with the fused
  altitude (AMSL when the log has the datum) at those times, one line (KML LineString, GPX
  trkseg) per flight segment (report/segments.py), the events as placemarks / waypoints.
  Altitudes in metres, as both formats define them.
- ``--units ft``: fused.csv and events.csv get the altitudes also in feet (``*_ft``, the
  vertical speed in ft/min ``*_fpm``) after their metre columns, whose names docs/design.md fixes;
  the result line fuse prints gives the RMS in feet.
"""
from __future__ import annotations

import math
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

FT_PER_M = 1.0 / 0.3048          # international foot
FPM_PER_MPS = FT_PER_M * 60.0
UNITS = ("m", "ft")
TRACKS = ("kml", "gpx")

#: fused.csv / events.csv metre columns and their feet names (--units ft)
FEET_COLUMNS = {"alt_fused_m": "alt_fused_ft", "alt_fused_std_m": "alt_fused_std_ft",
                "alt_filtered_m": "alt_filtered_ft", "alt_filtered_std_m": "alt_filtered_std_ft",
                "alt_baro_m": "alt_baro_ft", "alt_ins_free_m": "alt_ins_free_ft",
                "alt_ref_m": "alt_ref_ft", "alt_truth_m": "alt_truth_ft",
                "alt_fused_amsl_m": "alt_fused_amsl_ft",
                "alt_filtered_amsl_m": "alt_filtered_amsl_ft",
                "vz_fused_mps": "vz_fused_fpm"}


def feet_columns(cols: dict) -> dict:
    """The feet twins (FEET_COLUMNS) of the metre columns in ``cols``, in cols' order."""
    out = {}
    for k, v in cols.items():
        if k in FEET_COLUMNS:
            out[FEET_COLUMNS[k]] = np.asarray(v, float) * (FPM_PER_MPS if k.endswith("_mps")
                                                            else FT_PER_M)
    return out


def _datum(summary) -> tuple[float | None, float | None]:
    d = (summary.get("datum") or {}) if summary else {}
    c = (summary.get("clock") or {}) if summary else {}
    return d.get("baro_to_amsl_m"), c.get("utc_offset_s")


def _bracket(t_out, t, max_gap_s):
    """For times t: the output-epoch interval around each (i0, i1, weight of i1) and the
    note of those that have none (outside, or across a gap longer than max_gap_s)."""
    t_out = np.asarray(t_out, float)
    i1 = np.clip(np.searchsorted(t_out, t, side="left"), 0, len(t_out) - 1)
    i0 = np.clip(i1 - 1, 0, len(t_out) - 1)
    exact = t_out[i1] == t
    i0 = np.where(exact, i1, i0)
    span = t_out[i1] - t_out[i0]
    w = np.where(span > 0, (t - t_out[i0]) / np.where(span > 0, span, 1.0), 0.0)
    note = np.full(len(t), "", dtype=object)
    outside = (t < t_out[0]) | (t > t_out[-1])
    note[outside] = "outside the fused span"
    note[~outside & (span > max_gap_s)] = "in a logging gap"
    return i0, i1, w, note


def _interp(y, i0, i1, w, bad):
    y = np.asarray(y, float)
    v = (1.0 - w) * y[i0] + w * y[i1]
    return np.where(bad, np.nan, v)


def event_rows(run) -> tuple[np.ndarray, np.ndarray]:
    """(times, labels) of the log's events: camera triggers, then the state changes."""
    inp = run.inputs
    ts, labs = [], []
    ev = getattr(inp, "events", None)
    if ev is not None and len(ev.t_s):
        ts.append(np.asarray(ev.t_s, float))
        labs.append(np.asarray(ev.label).astype(object))
    st = getattr(inp, "state", None)
    if st is not None and len(st.t_s) > 1:
        for name, on, off in (("armed", "armed", "disarmed"), ("landed", "landed", "took off")):
            v = getattr(st, name)
            if v is None:
                continue
            v = np.asarray(v, bool)
            j = np.flatnonzero(v[1:] != v[:-1]) + 1
            ts.append(np.asarray(st.t_s, float)[j])
            labs.append(np.where(v[j], on, off).astype(object))
    if not ts:
        return np.zeros(0), np.zeros(0, dtype=object)
    t = np.concatenate(ts)
    lab = np.concatenate(labs)
    o = np.argsort(t, kind="stable")
    return t[o], lab[o]


def _track(inp):
    """The inputs' GPS track (align.PositionTrack) when it has at least two fixes, else None."""
    trk = getattr(inp, "track", None)
    return trk if trk is not None and len(trk.t_s) >= 2 else None


def _position(inp, t):
    trk = _track(inp)
    if trk is None:
        return None, None
    tp = np.asarray(trk.t_s, float)
    inside = (t >= tp[0]) & (t <= tp[-1])
    lat = np.where(inside, np.interp(t, tp, trk.lat_deg), np.nan)
    lon = np.where(inside, np.interp(t, tp, trk.lon_deg), np.nan)
    return lat, lon


def events_table(run, units: str = "m") -> dict:
    """events.csv's columns (see the module docstring)."""
    from .datum import UTC_COLUMN, utc_datetime64

    res = run.result
    t, lab = event_rows(run)
    off, utc = _datum(run.summary)
    max_gap = float(run.config.filter.max_gap_s) if getattr(run, "config", None) else 1.0
    cols: dict = {"time_s": t}
    if utc is not None:
        cols[UTC_COLUMN] = utc_datetime64(t + utc)
    cols["label"] = lab.astype(str)
    if len(t) and len(res.t_s):
        i0, i1, w, note = _bracket(res.t_s, t, max_gap)
        bad = note != ""
    else:
        i0 = i1 = np.zeros(len(t), int)
        w = np.zeros(len(t))
        note = np.full(len(t), "outside the fused span", dtype=object)
        bad = np.ones(len(t), bool)
    if len(res.t_s):
        cols["alt_fused_m"] = _interp(res.alt_fused_m, i0, i1, w, bad)
        cols["alt_fused_std_m"] = _interp(res.alt_fused_std_m, i0, i1, w, bad)
        if off is not None:
            cols["alt_fused_amsl_m"] = cols["alt_fused_m"] + off
        cols["vz_fused_mps"] = _interp(res.vz_fused_mps, i0, i1, w, bad)
    lat, lon = _position(run.inputs, t)
    if lat is not None:
        cols["lat_deg"], cols["lon_deg"] = lat, lon
    if units == "ft":
        cols.update(feet_columns(cols))
    cols["note"] = note.astype(str)
    return cols


# --------------------------------------------------------------------------- tracks
def track_points(run):
    """[(t, lat, lon, alt)] per flight segment: the GPS fixes inside the segment with the
    fused altitude (AMSL when the datum is known) interpolated at them; and the altitude mode
    ("absolute" AMSL, or "relative": on the baro's own datum)."""
    from .segments import split

    res, inp = run.result, run.inputs
    trk = _track(inp)
    if trk is None or len(res.t_s) < 2:
        return [], "absolute"
    off, _ = _datum(run.summary)
    max_gap = float(run.config.filter.max_gap_s) if getattr(run, "config", None) else 1.0
    tp = np.asarray(trk.t_s, float)
    i0, i1, w, note = _bracket(res.t_s, tp, max_gap)
    alt = _interp(res.alt_fused_m, i0, i1, w, note != "") + (off if off is not None else 0.0)
    segs = split(res.t_s, max_gap, getattr(inp, "gaps", None) or (), getattr(inp, "state", None))
    out = []
    for s in segs:
        m = (tp >= s.t0_s) & (tp <= s.t1_s) & np.isfinite(alt)
        if m.sum() >= 2:
            out.append((s.label, tp[m], np.asarray(trk.lat_deg)[m],
                        np.asarray(trk.lon_deg)[m], alt[m]))
    return out, ("absolute" if off is not None else "relative")


def _event_points(ev: dict):
    """(row, lat, lon, altitude) of the events with a position and a fused altitude (AMSL
    where the log has the datum)."""
    if "lat_deg" not in ev:
        return
    alt = ev["alt_fused_amsl_m"] if "alt_fused_amsl_m" in ev else ev["alt_fused_m"]
    for i in range(len(ev["time_s"])):
        la, lo, a = ev["lat_deg"][i], ev["lon_deg"][i], alt[i]
        if np.isfinite(la) and np.isfinite(lo) and np.isfinite(a):
            yield i, la, lo, a


def _iso(unix_s) -> str:
    from .datum import iso_utc
    return str(iso_utc([unix_s])[0])


def kml_text(run) -> str:
    """track.kml: a LineString per segment (altitudeMode absolute: AMSL), the events as
    Points."""
    segs, mode = track_points(run)
    name = Path((run.summary.get("input") or {}).get("path") or "log").name
    km = "absolute" if mode == "absolute" else "relativeToGround"
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>',
           f"<name>{escape(name)}: baroins fused track</name>",
           '<Style id="track"><LineStyle><color>ff00a000</color><width>3</width></LineStyle>'
           '</Style>']
    for label, t, lat, lon, alt in segs:
        coords = " ".join(f"{lo:.7f},{la:.7f},{a:.2f}" for la, lo, a in zip(lat, lon, alt))
        out.append(f"<Placemark><name>{escape(label)} ({t[0]:.1f}-{t[-1]:.1f} s)</name>"
                   f"<styleUrl>#track</styleUrl><LineString><extrude>0</extrude>"
                   f"<altitudeMode>{km}</altitudeMode><coordinates>{coords}</coordinates>"
                   f"</LineString></Placemark>")
    ev = events_table(run)
    for i, la, lo, a in _event_points(ev):
        out.append(f"<Placemark><name>{escape(str(ev['label'][i]))}</name><description>"
                   f"t = {ev['time_s'][i]:.3f} s, fused {a:.2f} m ± "
                   f"{ev['alt_fused_std_m'][i]:.2f} m</description><Point>"
                   f"<altitudeMode>{km}</altitudeMode><coordinates>{lo:.7f},{la:.7f},"
                   f"{a:.2f}</coordinates></Point></Placemark>")
    out.append("</Document></kml>")
    return "\n".join(out) + "\n"


def gpx_text(run) -> str:
    """track.gpx: GPX 1.1, a trkseg per segment (ele: the fused altitude, m; time: UTC where
    the log has it), the events as waypoints."""
    segs, mode = track_points(run)
    _, utc = _datum(run.summary)
    name = Path((run.summary.get("input") or {}).get("path") or "log").name
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<gpx version="1.1" creator="baroins" xmlns="http://www.topografix.com/GPX/1/1">',
           f"<metadata><name>{escape(name)}</name><desc>"
           + escape("baroins fused altitude: " + ("metres above mean sea level" if mode == "absolute"
                                                  else "metres on the baro's own datum (no AMSL datum in the log)"))
           + "</desc></metadata>"]
    ev = events_table(run)
    for i, la, lo, a in _event_points(ev):
        tm = f"<time>{_iso(ev['time_s'][i] + utc)}</time>" if utc is not None else ""
        out.append(f"<wpt lat={quoteattr(f'{la:.7f}')} lon={quoteattr(f'{lo:.7f}')}>"
                   f"<ele>{a:.2f}</ele>{tm}<name>{escape(str(ev['label'][i]))}</name></wpt>")
    out.append(f"<trk><name>{escape(name)}</name>")
    for label, t, lat, lon, alt in segs:
        out.append("<trkseg>")
        for j in range(len(t)):
            tm = f"<time>{_iso(t[j] + utc)}</time>" if utc is not None else ""
            out.append(f'<trkpt lat="{lat[j]:.7f}" lon="{lon[j]:.7f}"><ele>{alt[j]:.2f}</ele>'
                       f"{tm}</trkpt>")
        out.append("</trkseg>")
    out.append("</trk></gpx>")
    return "\n".join(out) + "\n"


def write_exports(run, folder: Path, *, events: bool = False, track: str | None = None,
                  units: str = "m") -> list[str]:
    """events.csv and track.kml|gpx into folder (fuse's staging folder); their names."""
    from ..errors import InputError
    from .csvfast import write_csv_tables

    folder = Path(folder)
    names = []
    if events:
        write_csv_tables([(events_table(run, units), folder / "events.csv")])
        names.append("events.csv")
    if track:
        if _track(run.inputs) is None:
            raise InputError("--track needs the GPS's horizontal position (lat/lon), which this "
                             "log does not have; drop --track")
        text = kml_text(run) if track == "kml" else gpx_text(run)
        (folder / f"track.{track}").write_text(text, encoding="utf-8")
        names.append(f"track.{track}")
    return names


def rms_feet(v):
    return None if v is None or not math.isfinite(float(v)) else float(v) * FT_PER_M
