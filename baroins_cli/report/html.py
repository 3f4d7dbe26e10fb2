"""Static HTML: ``report.html`` per log (``fuse --report``, and every log of ``batch``) and
``index.html`` for a batch.  Self-contained: the PNG figures are inlined as base64, the
thumbnails are inline SVG, the sorting script is inline; no server, no network.

The report shows what summary.json holds, for people: the summary numbers, the datum and the
clock, the calibration (``summary["calibration"]``, when the filter identified parameters),
the warnings (``summary["warnings"]``), the log's damage and the reader's notes, the counts of
what the filter did at each epoch, the model comparison and the figures.
"""
from __future__ import annotations

import base64
import html
import math
from pathlib import Path

import numpy as np

from .segments import dur_text

FIGURES = (("altitude.png", "Altitude: baro, free INS, fused, and the error against the "
                            "truth/reference"),
           ("covariance.png", "Diagonal of the error covariance (paper Fig. 7)"),
           ("gains.png", "Kalman gains (paper Fig. 8)"),
           ("compare.png", "Model comparison"))
THUMB_NAME = "thumbnail.svg"

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:1.5em;
color:#222;background:#fff;max-width:1400px}
h1{font-size:1.4em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;
text-align:left;font-size:.92em;vertical-align:middle}th{background:#f2f2f2}
td.num{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#176f2c;font-weight:600}.failed-check{color:#b36b00;font-weight:600}
.error{color:#b00020;font-weight:600}.not-run{color:#666}
.warn li{color:#8a4b00}img.fig{max-width:100%;border:1px solid #eee;margin:.4em 0}
th.sortable{cursor:pointer}th.sortable:after{content:" \\2195";color:#999}
.muted{color:#666}td.msg{max-width:28em;font-size:.85em}
"""

_SORT_JS = r"""
document.querySelectorAll('table.sortable').forEach(function(tbl){
  var heads = tbl.tHead ? tbl.tHead.rows[0].cells : tbl.querySelectorAll('th');
  Array.prototype.forEach.call(heads, function(th, col){
    th.classList.add('sortable');
    th.addEventListener('click', function(){
      var body = tbl.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      var asc = th.getAttribute('data-dir') !== 'asc';
      th.setAttribute('data-dir', asc ? 'asc' : 'desc');
      rows.sort(function(a, b){
        var x = a.cells[col].getAttribute('data-value'), y = b.cells[col].getAttribute('data-value');
        var fx = parseFloat(x), fy = parseFloat(y);
        var c = (!isNaN(fx) && !isNaN(fy)) ? fx - fy : String(x).localeCompare(String(y));
        return asc ? c : -c;
      });
      rows.forEach(function(r){ body.appendChild(r); });
    });
  });
});
// index.html#sort=N (or #sort=-N, descending): open sorted by column N (0-based)
(function(){
  var m = /sort=(-?)(\d+)/.exec(window.location.hash || '');
  var tbl = document.querySelector('table.sortable');
  if (!m || !tbl) return;
  var th = (tbl.tHead ? tbl.tHead.rows[0].cells : tbl.querySelectorAll('th'))[parseInt(m[2], 10)];
  if (!th) return;
  th.click();
  if (m[1] === '-') th.click();
})();
"""


def _e(x) -> str:
    return html.escape("" if x is None else str(x))


def fmt_num(v, digits: int = 3) -> str:
    """A number for a table cell: fixed decimals for ordinary sizes, else 4 significant."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(f):
        return ""
    if f != 0 and (abs(f) < 10 ** -digits or abs(f) >= 1e6):
        return f"{f:.4g}"
    return f"{f:.{digits}f}"


def _page(title: str, body: str, head: str = "") -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style>{head}</head><body>\n{body}\n"
            f"<script>{_SORT_JS}</script></body></html>\n")


def fmt_sig(v, sig: int = 6) -> str:
    """A number as the quantity needs it when its scale is unknown: integers as they are,
    others to ``sig`` significant digits (a gate probability 0.9999 stays 0.9999)."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.{sig}g}" if math.isfinite(float(v)) else ""
    return _text(v)


def _text(v) -> str:
    """A value for a cell, never a Python repr: a mapping as "k v, ...", a list joined."""
    if v is None:
        return ""
    if isinstance(v, dict):
        return ", ".join(f"{k} {_text(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return ", ".join(_text(x) for x in v)
    if isinstance(v, (bool, int, float, np.number)):
        return fmt_sig(v)
    return str(v)


def _kv_table(rows, cls="", digits: int | None = 3) -> str:
    """A two-column table; numbers to ``digits`` decimals (None: 6 significant digits)."""
    out = [f"<table class=\"{cls}\"><tbody>"]
    for k, v in rows:
        num = isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
        txt = (fmt_num(v) if digits is not None else fmt_sig(v)) if num or isinstance(v, bool) \
            else _text(v)
        out.append(f"<tr><th>{_e(k)}</th><td class=\"{'num' if num else ''}\">"
                   f"{_e(txt)}</td></tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _calibration_table(cal: dict) -> str:
    """summary["calibration"]: one row per noise parameter: value, 95 % interval, source, note."""
    rows = ["<table class=\"calibration\"><thead><tr><th>parameter</th><th>value</th>"
            "<th>95 % interval</th><th>source</th><th>note</th></tr></thead><tbody>"]
    for k, e in cal["parameters"].items():
        ci = e.get("ci95")
        ci_txt = "" if not ci else f"[{fmt_num(ci[0], 4)}, {fmt_num(ci[1], 4)}]"
        rows.append(f"<tr><th>{_e(k)}</th><td class=\"num\">{fmt_num(e.get('value'), 4)}</td>"
                    f"<td>{ci_txt}</td><td>{_e(e.get('source', ''))}</td>"
                    f"<td>{_e(e.get('note', ''))}</td></tr>")
    rows.append("</tbody></table>")
    ident = cal.get("identified") or []
    head = (f"<p>{len(ident)} parameter(s) identified from the log itself "
            f"(mode {_e(cal.get('mode', 'auto'))}); the others as the config or the defaults give "
            f"them.</p>" if ident else "<p class=\"muted\">No parameters were identified from "
            "this log (the config's values were used; see Parameters).</p>")
    return head + "".join(rows)


def _flat(d, prefix="") -> list:
    """Nested dicts/lists as (dotted key, value) rows."""
    rows = []
    if isinstance(d, dict):
        for k, v in d.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict):
                rows += _flat(v, key)
            elif isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v):
                rows.append((key, "[" + ", ".join(fmt_num(x, 4) for x in v) + "]"))
            else:
                rows.append((key, v))
    return rows


# --------------------------------------------------------------------------- SVG
def svg_lines(t, series: dict, width=320, height=90, points=400, spans=()) -> str:
    """A small inline SVG of one or more series against t (NaN and gaps break the lines)."""
    t = np.asarray(t, float)
    colors = ("#1f77b4", "#2ca02c", "#d62728", "#ff7f0e")
    if len(t) < 2:
        return f"<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\"></svg>"
    step = max(1, len(t) // points)
    ts = t[::step]
    ys = {k: np.asarray(v, float)[::step] for k, v in series.items() if v is not None}
    allv = np.concatenate([v[np.isfinite(v)] for v in ys.values()] or [np.zeros(1)])
    if len(allv) == 0:
        allv = np.zeros(1)
    lo, hi = np.percentile(allv, [1, 99]) if len(allv) > 1 else (allv[0] - 1, allv[0] + 1)
    if hi - lo < 1e-9:
        lo, hi = lo - 1, hi + 1
    t0, t1 = ts[0], ts[-1] if ts[-1] > ts[0] else ts[0] + 1

    def x(v):
        return (v - t0) / (t1 - t0) * (width - 4) + 2

    def y(v):
        return height - 2 - (np.clip(v, lo, hi) - lo) / (hi - lo) * (height - 4)

    parts = [f"<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" "
             f"viewBox=\"0 0 {width} {height}\" role=\"img\"><rect width=\"100%\" height=\"100%\" "
             f"fill=\"#fafafa\"/>"]
    for a, b in spans:
        parts.append(f"<rect x=\"{x(a):.1f}\" y=\"0\" width=\"{max(x(b) - x(a), 1):.1f}\" "
                     f"height=\"{height}\" fill=\"#d9d9d9\"/>")
    dt = np.diff(ts)
    brk = max(5 * float(np.median(dt)), 1.0) if len(dt) else np.inf
    for (name, v), col in zip(ys.items(), colors):
        segs, cur = [], []
        for i in range(len(ts)):
            if not np.isfinite(v[i]) or (i and ts[i] - ts[i - 1] > brk):
                if len(cur) > 1:
                    segs.append(cur)
                cur = []
            if np.isfinite(v[i]):
                cur.append(f"{x(ts[i]):.1f},{y(v[i]):.1f}")
        if len(cur) > 1:
            segs.append(cur)
        for sg in segs:
            parts.append(f"<polyline fill=\"none\" stroke=\"{col}\" stroke-width=\"1\" "
                         f"points=\"{' '.join(sg)}\"><title>{_e(name)}</title></polyline>")
    parts.append("</svg>")
    return "".join(parts)


def thumbnail_svg(run, width=240, height=70) -> str:
    """Baro (blue), fused (green) and truth/reference (red) altitude of a run, baro datum."""
    from .plots_fuse import gap_spans

    res = run.result
    tgt = res.alt_truth_m if res.alt_truth_m is not None else res.alt_ref_m
    series = {"baro altitude": res.alt_baro_m, "fused altitude": res.alt_fused_m}
    if tgt is not None and np.isfinite(tgt).sum() > 1:
        series["truth/reference (mean datum offset removed)"] = \
            tgt - float(np.nanmean(tgt - res.alt_fused_m))
    return svg_lines(res.t_s, series, width, height, spans=gap_spans(run, res.t_s))


# --------------------------------------------------------------------------- report.html
def status_counts(run) -> dict | None:
    """word -> number of fused.csv rows with that status (None when unknown)."""
    from .plots_fuse import _status_words

    w = _status_words(run.result)
    if w is None:
        return None
    vals, n = np.unique(np.asarray(w).astype(str), return_counts=True)
    return {str(v): int(k) for v, k in zip(vals, n)}


def _place_text(p) -> str:
    if not p:
        return "unknown (no position fix in the log)"
    lat, lon = p["lat_deg"], p["lon_deg"]
    return (f"{abs(lat):.3f}° {'N' if lat >= 0 else 'S'}, {abs(lon):.3f}° {'E' if lon >= 0 else 'W'}"
            f" (first fix, {p.get('source', 'GPS')}, rounded to about 100 m)")


def header_rows(s: dict) -> list:
    """The log's identity: vehicle, firmware, date (UTC), duration, place, format."""
    inp = s.get("input") or {}
    lg = s.get("log") or {}
    c = s.get("clock") or {}
    start = c.get("start_utc")
    rows = [("vehicle", lg.get("vehicle") or "not recorded"),
            ("firmware", lg.get("firmware") or "not recorded")]
    if lg.get("board"):
        rows.append(("board", lg["board"]))
    rows += [("date (UTC)", f"{start[:10]} {start[11:19]} to {(c.get('end_utc') or '')[11:19]}"
              if start else "the log has no GPS/UTC time"),
             ("duration", dur_text(lg.get("duration_s"), long=True)),
             ("place", _place_text(lg.get("place"))),
             ("log format", inp.get("format")),
             ("baroins", s.get("baroins_version"))]
    return rows


def settling_text(s: dict) -> str:
    """The settling time, or that the gains did not settle inside the log."""
    st = (s.get("steady_state") or {}).get("settling_time_s")
    dur = (s.get("log") or {}).get("duration_s")
    if st is None:
        return "no update: no gains"
    if dur and st >= 0.98 * dur:
        return "not settled: the gains still move at the end of the log"
    return f"{st:.1f} s"


def summary_rows(s: dict) -> list:
    sc = s.get("scores") or {}
    rms = sc.get("rms_m") or {}
    cons = s.get("consistency") or {}
    band = cons.get("nis_95_band") or [None, None]
    rows = [("model", f"{s.get('model')}{' (smoothed)' if s.get('smooth') else ''}")]
    if sc:
        rows += [("scored against", sc.get("against")),
                 ("RMS fused, m", rms.get("fused")), ("RMS filtered, m", rms.get("filtered")),
                 ("RMS baro only, m", rms.get("baro"))]
        if rms.get("onboard") is not None:
            rows.append(("RMS onboard estimate, m", rms.get("onboard")))
    else:
        rows.append(("scored against", "nothing (the log has no truth or usable reference)"))
    rows += [("mean NIS", cons.get("mean_nis")),
             ("NIS 95 % band", "" if band[0] is None else f"[{fmt_num(band[0])}, {fmt_num(band[1])}]"),
             ("mean NIS in band", cons.get("mean_nis_in_band")),
             ("share of NIS inside 95 %", cons.get("share_nis_inside_95")),
             ("settling time of the gains", settling_text(s))]
    return rows


def report_html(summary: dict, folder: Path, thumb_svg: str | None = None,
                status: dict | None = None, figures: tuple | None = None) -> str:
    """report.html's text for one log.  ``figures``: (head, html, facts) of the interactive
    figures (report/interactive.py); without them the PNGs in ``folder`` are inlined."""
    s = summary
    inp = s.get("input") or {}
    name = Path(inp.get("path") or "log").name
    lg = s.get("log") or {}
    body = [f"<h1>baroins report: {_e(name)}</h1>",
            f"<p class=\"muted\">{_e(inp.get('path'))}</p>",
            _kv_table(header_rows(s), "header")]
    body += ["<h2>Summary</h2>", _kv_table(summary_rows(s), "summary")]
    if lg.get("parameters"):
        body.append("<p>Key parameters of the log: " + ", ".join(
            f"<code>{_e(k)} = {_e(fmt_sig(v))}</code>" for k, v in lg["parameters"].items()) + "</p>")
    body += _datum_section(s)
    body += _calibration_section(s.get("calibration"))
    body += _warnings_section(list(s.get("warnings") or []))
    body += _damage_section(inp)
    body += _filter_section(s, status)
    head, figs = _figures_section(folder, thumb_svg, figures)
    body += figs
    body += ["<h2>Parameters</h2>", _kv_table(_flat(s.get("parameters") or {}), "parameters",
                                               digits=None)]
    return _page(f"baroins: {name}", "\n".join(_in_order(body)), head)


def _datum_section(s: dict) -> list:
    """Datum and clock: the baro's AMSL offset and its source, the UTC span of the log."""
    d = s.get("datum") or {}
    c = s.get("clock") or {}
    dr = [("baro to AMSL offset, m", d.get("baro_to_amsl_m")), ("offset from", d.get("source")),
          ("AMSL columns", ", ".join(d.get("columns") or []) or "none")]
    if c:
        dr += [("start (UTC)", c.get("start_utc")), ("end (UTC)", c.get("end_utc")),
               ("UTC offset of the log clock, s", fmt_num(c.get("utc_offset_s"), 3))]
    else:
        dr.append(("UTC", "the log has no GPS/UTC time"))
    return ["<h2>Datum and clock</h2>", _kv_table(dr)]


def _calibration_section(cal) -> list:
    """The identified parameters (or that none were)."""
    body = ["<h2>Calibration</h2>"]
    if cal and isinstance(cal.get("parameters"), dict) and cal["parameters"]:
        body.append(_calibration_table(cal))
    elif cal and "parameters" not in cal:
        body.append(_kv_table(_flat(cal), "calibration"))
    else:
        body.append("<p class=\"muted\">No parameters were identified from this log "
                    "(the config's values were used; see Parameters).</p>")
    return body


def _warnings_section(warns: list) -> list:
    body = ["<h2>Warnings</h2>"]
    if warns:
        body.append("<ul class=\"warn\">" + "".join(
            f"<li>{_e(w if isinstance(w, str) else w.get('message', w) if isinstance(w, dict) else w)}</li>"
            for w in warns) + "</ul>")
    else:
        body.append("<p class=\"muted\">None.</p>")
    return body


def _damage_section(inp: dict) -> list:
    body = ["<h2>Damage and notes</h2>", _kv_table([("damage", inp.get("damage") or "no damage")])]
    notes = inp.get("notes") or []
    if notes:
        body.append("<ul>" + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>")
    return body


def _filter_section(s: dict, status: dict | None) -> list:
    """What the filter did: its counts, the output rows' status, the model comparison."""
    body = ["<h2>What the filter did</h2>", _kv_table(_flat(s.get("counts") or {}), "counts")]
    if status:
        body += ["<p>Status of the output rows (fused.csv <code>status</code>):</p>",
                 _kv_table(list(status.items()), "status")]
    cmp_ = s.get("compare")
    if cmp_:
        body.append("<h2>Model comparison</h2><table class=\"sortable\"><thead><tr><th>model</th>"
                    "<th>RMS fused, m</th><th>RMS filtered, m</th><th>mean NIS</th>"
                    "<th>updates</th><th>rejected</th></tr></thead><tbody>")
        for m, r in cmp_.items():
            rr = r.get("rms_m") or {}
            cells = [m, rr.get("fused"), rr.get("filtered"), r.get("mean_nis"), r.get("updates"),
                     r.get("rejected_outliers")]
            body.append("<tr>" + "".join(_cell(v) for v in cells) + "</tr>")
        body.append("</tbody></table>")
    return body


def _figures_section(folder: Path, thumb_svg: str | None, figures: tuple | None):
    """(the page's head, the Figures section): the interactive figures, or the PNGs in
    ``folder`` inlined (compare.png always)."""
    body = ["<h2>Figures</h2>"]
    head = ""
    if figures is not None:
        head, fig_html, facts = figures
        if facts is not None:
            body.append(_figures_note(facts))
        body.append(f"<div class=\"figures\">{fig_html}</div>")
        pngs = [(n, cap) for n, cap in FIGURES if (n == "compare.png" or facts is None)
                and (Path(folder) / n).is_file()]
    else:
        pngs = [(n, cap) for n, cap in FIGURES if (Path(folder) / n).is_file()]
        if thumb_svg:
            body.append(f"<p>{thumb_svg}<br><span class=\"muted\">altitude overview: baro (blue), "
                        f"fused (green), truth/reference (red); grey: logging gaps</span></p>")
        if not pngs:
            body.append("<p class=\"muted\">No figures in this run (plots were off).</p>")
    for n, cap in pngs:
        b64 = base64.b64encode((Path(folder) / n).read_bytes()).decode("ascii")
        body.append(f"<figure><img class=\"fig\" alt=\"{_e(cap)}\" "
                    f"src=\"data:image/png;base64,{b64}\"><figcaption>{_e(cap)}"
                    f"</figcaption></figure>")
    return head, body


def _figures_note(facts: dict) -> str:
    segs, shown = facts["segments"], facts["shown"]
    parts = [f"Drag to zoom a box (the toolbar has pan, wheel zoom, reset and save); the time "
             f"axes of a segment's panels are linked; click a legend entry to hide its line; "
             f"hover a line for its values. Shaded: logging gaps (grey), rejected baro updates "
             f"(red), re-anchorings (purple)."
             + (" The top axis is UTC." if facts.get("utc") else ""),
             f"Decimated for display: each panel draws, per pixel column ({facts['columns']} "
             f"per segment), the samples with the least and the greatest value (every peak "
             f"kept); fused.csv has all {facts['rows']} rows."]
    if facts.get("kept") is not None:
        parts.append(f"The error panel scores only the {facts['kept']} epochs whose reference "
                     f"samples the reference-quality gate kept.")
    if facts.get("onboard"):
        parts.append(f"Onboard line: {facts['onboard']}.")
    out = "<p class=\"muted\">" + " ".join(_e(p) for p in parts) + "</p>"
    if len(segs) > 1:
        rows = ["<table class=\"segments\"><thead><tr><th>segment</th><th>from, s</th>"
                "<th>to, s</th><th>duration</th><th>split at</th><th>tab</th></tr></thead><tbody>"]
        for i, sg in enumerate(segs):
            rows.append(f"<tr><td>{_e(sg.label)}</td><td class=\"num\">{sg.t0_s:.1f}</td>"
                        f"<td class=\"num\">{sg.t1_s:.1f}</td><td>{_e(dur_text(sg.duration_s, long=True))}"
                        f"</td><td>{_e(sg.why)}</td><td>{'yes' if i in shown else 'overview only'}"
                        f"</td></tr>")
        rows.append("</tbody></table>")
        out += (f"<p>{len(segs)} segments (split at logging gaps longer than filter.max_gap_s"
                f" and, where logged, at arming and landing); one tab each"
                + (f" for the {len(shown)} longest" if len(shown) < len(segs) else "")
                + ":</p>" + "".join(rows))
    return out


#: report.html's sections, top to bottom: what an analyst looks at first comes first
SECTION_ORDER = ("Summary", "Warnings", "Figures", "Calibration", "Datum and clock",
                 "Damage and notes", "What the filter did", "Model comparison", "Parameters")


def _in_order(body: list) -> list:
    import re

    head, secs, cur = [], {}, None
    for item in body:
        m = re.match(r"<h2>([^<]+)</h2>", item)
        if m:
            cur = m.group(1)
            secs[cur] = []
        (secs[cur] if cur else head).append(item)
    keys = [k for k in SECTION_ORDER if k in secs] + [k for k in secs if k not in SECTION_ORDER]
    return head + [x for k in keys for x in secs[k]]


def _cell(v, digits=3) -> str:
    if isinstance(v, (int, float, np.number)) and not isinstance(v, bool):
        f = float(v)
        dv = repr(f) if math.isfinite(f) else ""
        return f"<td class=\"num\" data-value=\"{dv}\">{_e(fmt_num(v, digits))}</td>"
    return f"<td data-value=\"{_e(fmt_num(v) if isinstance(v, bool) else v)}\">" \
           f"{_e(fmt_num(v) if isinstance(v, bool) else v)}</td>"


def write_report(folder: Path, summary: dict, thumb_svg: str | None = None,
                 status: dict | None = None, run=None, js: str = "inline") -> list[str]:
    """report.html (and the thumbnail the batch index shows) into folder; with ``run`` (a
    FuseRun) the interactive figures, their JavaScript inlined (``js="inline"``) or loaded
    from the shared file ``js`` names (a path relative to the page)."""
    folder = Path(folder)
    names = []
    if thumb_svg:
        (folder / THUMB_NAME).write_text(thumb_svg, encoding="utf-8")
        names.append(THUMB_NAME)
    figures = None
    if run is not None:
        try:
            from .interactive import figures_html
            figures = figures_html(run, js=js)
        except ImportError as e:         # bokeh missing: the page says so, the run stands
            figures = ("", f"<p class=\"error\">No interactive figures: {_e(e)} (pip install "
                           f"bokeh).</p>", None)
        except Exception as e:           # noqa: BLE001 - a figure bug must not lose the run
            figures = ("", f"<p class=\"error\">The interactive figures could not be drawn "
                           f"({_e(type(e).__name__)}: {_e(e)}); the PNGs and fused.csv have "
                           f"the data. Please report it with this log.</p>", None)
    (folder / "report.html").write_text(report_html(summary, folder, thumb_svg, status, figures),
                                        encoding="utf-8")
    return names + ["report.html"]


# --------------------------------------------------------------------------- index.html
INDEX_COLUMNS = (("status", "status"), ("path", "log"), ("vehicle", "vehicle"),
                 ("date", "date (UTC)"), ("duration_s", "duration"),
                 ("rms_fused_m", "RMS fused, m"), ("rms_baro_m", "RMS baro, m"),
                 ("scored_against", "against"), ("mean_nis", "mean NIS"),
                 ("nis_in_band", "NIS in band"), ("updates", "updates"),
                 ("rejected_outliers", "rejected"), ("failed_checks", "failed checks / error"))

_INDEX_CSS = """
table#logs{table-layout:auto;width:100%}table#logs td.num{white-space:nowrap}
table#logs td.msg,table#logs td.path{overflow-wrap:anywhere}
table#logs td.msg{min-width:10em;max-width:24em}table#logs td.path{min-width:9em;max-width:18em}
table#logs td.thumb{width:202px}table#logs td.thumb svg{width:200px;height:auto}
tr.filters th{background:#fafafa;padding:2px 4px}tr.filters input{width:100%;box-sizing:border-box;
font-size:.85em;padding:1px 3px}body.index{max-width:none;margin:1em}
"""

_FILTER_JS = r"""
// per-column filters: a row is shown when every filter's text is in its cell (any case);
// a filter starting with < or > compares numbers (e.g. "> 1.5" in an RMS column)
(function(){
  var tbl = document.getElementById('logs');
  if (!tbl) return;
  var inputs = tbl.querySelectorAll('tr.filters input');
  function match(cell, f){
    if (!f) return true;
    var v = cell.getAttribute('data-value') || '', txt = (cell.textContent || '') + ' ' + v;
    var m = /^\s*([<>])\s*(-?[0-9.eE+-]+)\s*$/.exec(f);
    if (m) { var x = parseFloat(v); if (isNaN(x)) return false;
             return m[1] === '<' ? x < parseFloat(m[2]) : x > parseFloat(m[2]); }
    return txt.toLowerCase().indexOf(f.toLowerCase()) >= 0;
  }
  function apply(){
    var shown = 0, rows = tbl.tBodies[0].rows;
    for (var i = 0; i < rows.length; i++) {
      var ok = true;
      inputs.forEach(function(inp){
        var c = rows[i].cells[parseInt(inp.getAttribute('data-col'), 10)];
        if (c && !match(c, inp.value)) ok = false;
      });
      rows[i].style.display = ok ? '' : 'none';
      if (ok) shown++;
    }
    var n = document.getElementById('shown');
    if (n) n.textContent = shown + ' of ' + rows.length + ' logs shown';
  }
  inputs.forEach(function(inp){ inp.addEventListener('input', apply); });
  apply();
})();
"""


def _log_facts(folder: Path) -> dict:
    """vehicle, date (UTC) and duration of a processed log, from its summary.json."""
    import json

    try:
        s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    lg = s.get("log") or {}
    c = s.get("clock") or {}
    start = c.get("start_utc") or ""
    return {"vehicle": lg.get("vehicle"), "duration_s": lg.get("duration_s"),
            "date": f"{start[:10]} {start[11:16]}" if start else None}


def index_html(outdir: Path, rows: list[dict]) -> str:
    import os

    outdir = Path(outdir)
    counts = {}
    for r in rows:
        counts[r.get("status")] = counts.get(r.get("status"), 0) + 1
    paths = [str(r.get("path") or "") for r in rows]
    try:
        common = os.path.commonpath([os.path.dirname(p) for p in paths]) if paths else ""
    except ValueError:              # relative and absolute paths mixed
        common = ""
    labels = dict(INDEX_COLUMNS)
    order = ["status", "path", "thumb"] + [k for k, _ in INDEX_COLUMNS if k not in ("status", "path")]
    head = "".join(f"<th>{_e('altitude' if k == 'thumb' else labels[k])}</th>" for k in order)
    filters = "".join(
        "<th></th>" if k == "thumb" else
        f"<th><input type=\"search\" data-col=\"{i}\" placeholder=\"filter\" "
        f"aria-label=\"filter {_e(labels[k])}\"></th>" for i, k in enumerate(order))
    body = [f"<h1>baroins batch: {len(rows)} logs</h1>",
            "<p>" + ", ".join(f"<span class=\"{_e(k)}\">{n} {_e(k)}</span>"
                               for k, n in counts.items()) +
            " &middot; click a column title to sort, type in the row below it to filter "
            "(text, or &lt; / &gt; a number); click a log for its report"
            + (f" &middot; logs under {_e(common)}" if common else "")
            + ". <span id=\"shown\" class=\"muted\"></span></p>",
            f"<table class=\"sortable\" id=\"logs\"><thead><tr>{head}</tr>"
            f"<tr class=\"filters\">{filters}</tr></thead><tbody>"]
    for r, path in zip(rows, paths):
        cells = []
        folder = outdir / (r.get("output") or "")
        facts = _log_facts(folder) if r.get("output") and r.get("status") in ("ok", "failed-check") else {}
        for key in order:
            v = r.get(key)
            if key == "status":
                cells.append(f"<td class=\"{_e(v)}\" data-value=\"{_e(v)}\">{_e(v)}</td>")
            elif key == "path":
                shown = os.path.relpath(path, common) if common else path
                rep = folder / "report.html"
                link = (f"<a href=\"{_e((Path(r.get('output') or '') / 'report.html').as_posix())}\" "
                        f"title=\"{_e(path)}\">{_e(shown)}</a>") \
                    if r.get("output") and rep.is_file() else f"<span title=\"{_e(path)}\">{_e(shown)}</span>"
                cells.append(f"<td class=\"path\" data-value=\"{_e(path)}\">{link}</td>")
            elif key == "thumb":
                th = folder / THUMB_NAME
                svg = th.read_text(encoding="utf-8") if r.get("output") and th.is_file() else ""
                cells.append(f"<td class=\"thumb\" data-value=\"\">{svg}</td>")
            elif key == "failed_checks":
                msg = r.get("failed_checks") or r.get("error") or ""
                cells.append(f"<td class=\"msg\" data-value=\"{_e(msg)}\">{_e(msg)}</td>")
            elif key in ("vehicle", "date"):
                t = facts.get(key) or ""
                cells.append(f"<td data-value=\"{_e(t)}\">{_e(t)}</td>")
            elif key == "duration_s":
                d = facts.get("duration_s")
                cells.append(f"<td class=\"num\" data-value=\"{'' if d is None else repr(float(d))}\">"
                             f"{_e(dur_text(d))}</td>")
            else:
                cells.append(_cell(v))
        body.append("<tr>" + "".join(cells) + "</tr>")
    body.append("</tbody></table>")
    page = _page("baroins batch", "\n".join(body))
    return (page.replace("</style>", _INDEX_CSS + "</style>", 1)
            .replace("<body>", "<body class=\"index\">", 1)
            .replace("</body>", f"<script>{_FILTER_JS}</script></body>", 1))


def write_index(outdir: Path, rows: list[dict]) -> Path:
    """OUTDIR/index.html, atomically."""
    from ..io.atomic import write_text

    p = Path(outdir) / "index.html"
    # file names of any bytes: undecodable ones (surrogates) written as \x escapes
    write_text(p, index_html(outdir, rows).encode("utf-8", "backslashreplace").decode("utf-8"))
    return p
