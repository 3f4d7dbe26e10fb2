"""report.html's interactive figures (Bokeh): one tab per flight segment, each a column of
panels on one linked time axis (altitudes, error against the reference or truth, covariance,
gains, NIS), shaded by fused.csv's ``status``, with a UTC axis where the log has UTC, and an
overview strip of the whole log with the segments on it.

Why Bokeh, not Plotly (measured, benchmarks/report_html.py, docs/report.md): the JavaScript
Bokeh needs here is bokeh.min.js alone, 1.27 MB, against plotly.min.js's 4.8 MB (over the
3 MB budget of the hour log's page before any data); Bokeh sends the arrays as base64
binary, Plotly as JSON text.

What is drawn is decimated for display: per segment, each series keeps the samples with the
least and the greatest value of each of ``columns`` time bins (min/max per pixel column:
every peak and spike is kept); the page says so.  fused.csv keeps every epoch.

Bokeh is imported only here (and only when a report is written).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .segments import band_decimate, dur_text, minmax_decimate, split, status_spans

#: pixel columns of a segment's panels (about the plot's width at 1400 px)
COLUMNS = 1400
#: most segments given their own tab (the longest ones; the others are on the overview)
MAX_TABS = 16
#: fewest epochs of a segment given a tab
MIN_TAB_ROWS = 10
WIDTH = 1250
STATUS_COLORS = {"gap": "#bdbdbd", "rejected": "#ef9a9a", "reanchored": "#ce93d8"}
C = {"baro": "#1f77b4", "free": "#ff7f0e", "fused": "#2ca02c", "target": "#d62728",
     "filtered": "#9467bd", "onboard": "#8c564b", "event": "#17becf"}
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
TOOLS = "xpan,box_zoom,xwheel_zoom,reset,save"
LEGEND_WIDTH = 190


def bokeh_version() -> str:
    import bokeh

    return bokeh.__version__


def _f32(a):
    """float32 on the page: half the bytes; a metre at 10 km still to 1 mm (times are
    relative to the segment's start, see _rel)."""
    return np.asarray(a, dtype=np.float32)


class _Data:
    """The arrays the figures read, on the output epochs (one place: tests feed it too)."""

    def __init__(self, run):
        res = run.result
        inp = run.inputs
        summ = run.summary
        self.t = np.asarray(res.t_s, float)
        d = (summ.get("datum") or {}) if summ else {}
        off = d.get("baro_to_amsl_m")
        self.shift = float(off) if off is not None else 0.0
        self.datum_word = "above mean sea level" if off is not None else "on the baro's datum"
        s = self.shift
        self.baro = res.alt_baro_m + s
        self.fused = res.alt_fused_m + s
        self.sd = np.asarray(res.alt_fused_std_m, float)
        self.filtered = res.alt_filtered_m + s
        self.free = res.alt_ins_free_m + s
        self.nis = np.asarray(res.nis, float)
        from .plots_fuse import DATUM_TOLERANCE_M, _status_words, error_target, onboard_label

        self.words = _status_words(res)
        self.tname, self.target, self.kept = error_target(run)
        self.target_shift = 0.0
        if self.target is not None:
            o = float(np.nanmean(self.target - self.fused))
            self.target_shift = o if abs(o) >= DATUM_TOLERANCE_M else 0.0
        self.onboard, self.onboard_label = None, None
        if getattr(res, "alt_onboard_m", None) is not None and np.isfinite(res.alt_onboard_m).sum() > 1:
            ob = np.asarray(res.alt_onboard_m, float)
            o = float(np.nanmean(ob - self.fused))
            self.onboard = ob - (o if abs(o) >= DATUM_TOLERANCE_M else 0.0)
            self.onboard_label = onboard_label(inp, o if abs(o) >= DATUM_TOLERANCE_M else 0.0)
        self.P, self.K = np.asarray(res.P_diag, float), np.asarray(res.K, float)
        self.cov_cols, self.gain_cols = res.cov_columns, res.gain_columns
        self.state_names = res.state_names
        c = (summ.get("clock") or {}) if summ else {}
        self.utc_offset_s = c.get("utc_offset_s")
        self.events = None
        ev = getattr(inp, "events", None)
        if ev is not None and len(ev.t_s):
            self.events = (np.asarray(ev.t_s, float), np.asarray(ev.label).astype(str))
        cfg = getattr(run, "config", None)
        self.max_gap_s = float(cfg.filter.max_gap_s) if cfg is not None else 1.0
        self.segments = split(self.t, self.max_gap_s, getattr(inp, "gaps", None) or (),
                              getattr(inp, "state", None))
        self.spans = status_spans(self.t, self.words) if self.words is not None else {}


def _utc_formatter(offset_s: float):
    from bokeh.models import CustomJSTickFormatter

    return CustomJSTickFormatter(args={"off": float(offset_s)}, code="""
        const d = new Date(Math.round((tick + off) * 1000));
        return d.toISOString().substring(11, 19);""")


def _figure(x_range, title, y_label, height=230, y_axis_type="linear", x_label=None):
    from bokeh.models import Legend
    from bokeh.plotting import figure

    f = figure(width=WIDTH, height=height, x_range=x_range, tools=TOOLS,
               active_drag="box_zoom", title=title, y_axis_type=y_axis_type,
               output_backend="canvas")
    f.yaxis.axis_label = y_label
    f.xaxis.axis_label = x_label or "time since boot (log clock), s"
    f.toolbar.logo = None
    f.title.text_font_size = "11pt"
    f.add_layout(Legend(items=[]))       # one legend from the start: the strips add to it too
    return f


def _shade(f, data: _Data, t0, t1):
    """The status strips (gap, rejected, reanchored) inside [t0, t1] as VStrip glyphs."""
    from bokeh.models import ColumnDataSource, VStrip

    for k, (a, b) in data.spans.items():
        m = (b >= t0) & (a <= t1)
        if not m.any():
            continue
        src = ColumnDataSource({"x0": _f32(a[m]), "x1": _f32(b[m])})
        r = f.add_glyph(src, VStrip(x0="x0", x1="x1", fill_color=STATUS_COLORS[k],
                                    fill_alpha=0.55 if k == "gap" else 0.35, line_alpha=0))
        r.level = "underlay"
        f.legend.items.append(_legend_item(f"{k} ({int(m.sum())})", r))


def _legend_item(label, *renderers):
    from bokeh.models import LegendItem

    return LegendItem(label=label, renderers=list(renderers))


class _Window(NamedTuple):
    """One segment's window: its slice of the epochs, their times, the shown span [t0, t1],
    the decimation's column count and the shared x range."""
    sl: slice
    t: np.ndarray
    t0: float
    t1: float
    cols: int
    xr: object


def _line(f, w: _Window, y, label, color, unit, *, width=1.2, dash="solid", hover=True):
    """A min/max-decimated line over the window, with hover (time and value with its unit)."""
    from bokeh.models import ColumnDataSource

    x, v = minmax_decimate(w.t, y, w.t0, w.t1, w.cols)
    if not len(x):
        return None
    src = ColumnDataSource({"x": _f32(x), "y": _f32(v)})
    r = f.line("x", "y", source=src, color=color, line_width=width, line_dash=dash,
               legend_label=label, name=f"{label[:48]}" + (f" [{unit}]" if unit else ""))
    r.tags = ["hover"] if hover else []
    return r


def _hover(f) -> None:
    """One hover tool per panel for all its lines: the line's name (with its unit), the
    time and the value (one tool per line made a toolbar of 25 hover buttons)."""
    from bokeh.models import HoverTool

    rs = [r for r in f.renderers if "hover" in (r.tags or [])]
    if rs:
        f.add_tools(HoverTool(renderers=rs, tooltips=[("", "$name"), ("t", "@x{0.00} s"),
                                                      ("value", "@y{0.000}")], mode="mouse"))


def _robust(*series):
    v = np.concatenate([np.asarray(s, float)[np.isfinite(s)] for s in series if s is not None]
                       or [np.zeros(0)])
    if not len(v):
        return None
    lo, hi = np.percentile(v, [0.5, 99.5])
    pad = 0.15 * (hi - lo) + 1.0
    return float(lo - pad), float(hi + pad)


def _segment_panels(data: _Data, seg, cols: int, k: int = 1):
    """The panels of one segment, on one shared x range."""
    from bokeh.models import Range1d

    sl = slice(seg.i0, seg.i1)
    t = data.t[sl]
    t0, t1 = float(t[0]), float(t[-1])
    if t1 <= t0:
        t1 = t0 + 1.0
    xr = Range1d(t0, t1, bounds=(t0 - 0.05 * (t1 - t0), t1 + 0.05 * (t1 - t0)),
                 name=f"x_seg{k}")
    w = _Window(sl, t, t0, t1, cols, xr)
    figs = [_altitude_panel(data, w)]
    if data.target is not None:
        figs.append(_error_panel(data, w))
    figs += [_covariance_panel(data, w), _gain_panel(data, w), _nis_panel(data, w)]
    for g in figs:
        _hover(g)
        _legend_right(g)
    return figs


def _altitude_panel(data: _Data, w: _Window):
    """Baro, free INS, fused ± 2σ, filtered, the target and the onboard estimate, the events."""
    from bokeh.models import ColumnDataSource, HoverTool, LinearAxis, Range1d

    sl, t, t0, t1 = w.sl, w.t, w.t0, w.t1
    tgt = None if data.target is None else data.target[sl] - data.target_shift
    lim = _robust(data.baro[sl], data.fused[sl], tgt)
    f = _figure(w.xr, f"Altitude {data.datum_word}: baro, free INS, fused ± 2σ, filtered"
                + (f", {data.tname}" if tgt is not None else "")
                + (", onboard estimate" if data.onboard is not None else ""),
                f"altitude {data.datum_word}, m", height=320)
    if lim:
        f.y_range = Range1d(*lim)
    _shade(f, data, t0, t1)
    tb, lo, hi = band_decimate(t, data.fused[sl] - 2 * data.sd[sl], data.fused[sl] + 2 * data.sd[sl],
                               t0, t1, w.cols)
    f.varea(x=_f32(tb), y1=_f32(lo), y2=_f32(hi), fill_color=C["fused"], fill_alpha=0.2,
            legend_label="fused ± 2σ")
    _line(f, w, data.baro[sl], "baro", C["baro"], "m", width=0.8)
    free = data.free[sl]
    left = ""
    if lim is not None:
        off = np.flatnonzero((free < lim[0]) | (free > lim[1]))
        if len(off):
            left = f" (off scale from t = {t[off[0]]:.0f} s)"
    _line(f, w, free, "free INS" + left, C["free"], "m", width=0.8, dash="dashed")
    _line(f, w, data.filtered[sl], "filtered (causal)", C["filtered"], "m", width=0.8)
    if tgt is not None:
        lab = data.tname if data.target_shift == 0 else \
            f"{data.tname} shifted {-data.target_shift:+.1f} m"
        _line(f, w, tgt, lab, C["target"], "m", width=0.9)
    if data.onboard is not None:
        _line(f, w, data.onboard[sl], data.onboard_label, C["onboard"], "m",
              width=0.9, dash="dotdash")
    _line(f, w, data.fused[sl], "fused", C["fused"], "m", width=1.4)
    if data.events is not None:
        te, lab = data.events
        m = (te >= t0) & (te <= t1)
        if m.any():
            y = np.interp(te[m], data.t, data.fused)
            src = ColumnDataSource({"x": _f32(te[m]), "y": _f32(y), "label": lab[m]})
            r = f.scatter("x", "y", source=src, marker="triangle", size=8, color=C["event"],
                          legend_label=f"events ({int(m.sum())})")
            f.add_tools(HoverTool(renderers=[r], tooltips=[("event", "@label"), ("t", "@x{0.000} s"),
                                                           ("fused", "@y{0.000} m")]))
    if data.utc_offset_s is not None:
        f.add_layout(LinearAxis(formatter=_utc_formatter(data.utc_offset_s),
                                axis_label="UTC (hh:mm:ss)"), "above")
    return f


def _error_panel(data: _Data, w: _Window):
    """The error against the target (the samples the reference-quality gate kept), means
    removed, with fused's ± 2σ band."""
    from bokeh.models import Range1d, Span

    sl, t = w.sl, w.t
    keep = data.kept[sl] if data.kept is not None else np.ones(len(t), bool)
    tg = data.target[sl] - data.target_shift
    e_f = np.where(keep, data.fused[sl] - tg, np.nan)
    e_b = np.where(keep, data.baro[sl] - tg, np.nan)
    of, ob = np.nanmean(e_f), np.nanmean(e_b)
    ok = np.isfinite(e_f)
    e_f, e_b = e_f - of, e_b - ob
    cover = float(np.mean(np.abs(e_f[ok]) <= 2 * data.sd[sl][ok])) if ok.any() else float("nan")
    dropped = int((~keep & np.isfinite(tg)).sum())
    title = (f"Error against the {data.tname} (mean removed; fused ± 2σ covers "
             f"{100 * cover:.1f} % of the error)")
    if dropped:
        title += f"; {dropped} epochs the reference gate dropped are left out"
    f = _figure(w.xr, title, "altitude error, m")
    elim = _robust(e_f, e_b)
    if elim:
        f.y_range = Range1d(*elim)
    _shade(f, data, w.t0, w.t1)
    tb, lo, hi = band_decimate(t, -2 * data.sd[sl], 2 * data.sd[sl], w.t0, w.t1, w.cols)
    f.varea(x=_f32(tb), y1=_f32(lo), y2=_f32(hi), fill_color=C["fused"], fill_alpha=0.2,
            legend_label="± 2σ of fused")
    rms = lambda e: float(np.sqrt(np.nanmean(e ** 2))) if np.isfinite(e).any() else float("nan")  # noqa: E731
    _line(f, w, e_b, f"baro − {data.tname} (RMS {rms(e_b):.2f} m)", C["baro"], "m", width=0.8)
    _line(f, w, e_f, f"fused − {data.tname} (RMS {rms(e_f):.2f} m)", C["fused"], "m")
    f.add_layout(Span(location=0, dimension="width", line_color="#666", line_width=0.6))
    return f


def _covariance_panel(data: _Data, w: _Window):
    """The diagonal of the filtered covariance P, log scale."""
    from .plots_fuse import STATE_WORDS, _state_of

    f = _figure(w.xr, "Diagonal of the error covariance P (filtered)", "variance (log scale)",
                y_axis_type="log")
    _shade(f, data, w.t0, w.t1)
    for i, c in enumerate(data.cov_cols):
        sw = STATE_WORDS.get(_state_of(c, data.state_names))
        y = data.P[w.sl, i]
        _line(f, w, np.where(y > 0, y, np.nan),
              f"{sw[0]}, {sw[2]}" if sw else c, PALETTE[i % len(PALETTE)], sw[2] if sw else "")
    return f


def _gain_panel(data: _Data, w: _Window):
    """The Kalman gains at each baro update."""
    from .plots_fuse import STATE_WORDS, _state_of

    f = _figure(w.xr, "Kalman gains (at each baro update)", "gain")
    _shade(f, data, w.t0, w.t1)
    for i, c in enumerate(data.gain_cols):
        sw = STATE_WORDS.get(_state_of(c, data.state_names))
        _line(f, w, data.K[w.sl, i], f"{sw[0]}, {sw[3]}" if sw else c,
              PALETTE[i % len(PALETTE)], sw[3] if sw else "")
    return f


def _nis_panel(data: _Data, w: _Window):
    """The NIS, its running mean and the lines at 1 and at the χ² 95 % point."""
    from bokeh.models import Range1d, Span

    f = _figure(w.xr, "Normalised innovation squared (NIS; 1 on average when the model fits, "
                      "95 % of single values below 3.84)", "NIS")
    _shade(f, data, w.t0, w.t1)
    _line(f, w, data.nis[w.sl], "NIS", "#444", "", width=0.7)
    nis = data.nis[w.sl]
    fin = np.isfinite(nis)
    if fin.sum() > 10:
        k = max(5, int(fin.sum() // 200))
        cs = np.cumsum(np.where(fin, nis, 0.0))
        cn = np.cumsum(fin)
        lo_i = np.maximum(np.arange(len(nis)) - k, 0)
        mean = (cs - np.r_[0, cs][lo_i]) / np.maximum(cn - np.r_[0, cn][lo_i], 1)
        _line(f, w, mean, f"running mean of {k} epochs", C["target"], "", width=1.2)
        top = float(np.nanpercentile(nis, 99.5))
        f.y_range = Range1d(0, max(5.0, 1.1 * top))
    for v, lab in ((1.0, "1"), (3.841, "3.84")):
        f.add_layout(Span(location=v, dimension="width", line_color="#999", line_dash="dashed",
                          line_width=0.8))
    return f


def _legend_right(g) -> None:
    """The panel's legend outside the frame, on the right (never over the data); a click
    hides a line."""
    leg = g.legend[0]
    leg.click_policy = "hide"
    leg.label_text_font_size = "8pt"
    leg.spacing = 0
    leg.padding = 4
    leg.label_width = LEGEND_WIDTH
    leg.glyph_width = 16
    g.legend.location = "top_left"
    g.right = [x for x in g.right if x is not leg]    # outside the frame: never over data
    g.center = [x for x in g.center if x is not leg]
    g.add_layout(leg, "right")


def _overview(data: _Data, segs, shown):
    """The whole log in one strip: baro and fused altitude, each segment shaded, named."""
    from bokeh.models import ColumnDataSource, LabelSet, Range1d
    from bokeh.plotting import figure

    t0, t1 = float(data.t[0]), float(data.t[-1])
    if t1 <= t0:
        t1 = t0 + 1.0
    f = figure(width=WIDTH, height=150, x_range=Range1d(t0, t1), tools="xpan,xwheel_zoom,reset",
               title="Overview of the whole log: flight segments (a tab each below)",
               output_backend="canvas")
    f.toolbar.logo = None
    lim = _robust(data.baro, data.fused)
    if lim:
        f.y_range = Range1d(*lim)
    x0 = [s.t0_s for s in segs]
    x1 = [s.t1_s for s in segs]
    color = ["#c8e6c9" if i in shown else "#eeeeee" for i in range(len(segs))]
    # a label where it fits: segments of at least 4 % of the log's span
    wide = [(b - a) >= 0.04 * (t1 - t0) for a, b in zip(x0, x1)]
    src = ColumnDataSource({"x0": x0, "x1": x1, "c": color,
                            "label": [s.label if w else "" for s, w in zip(segs, wide)],
                            "xm": [0.5 * (a + b) for a, b in zip(x0, x1)],
                            "y": [lim[1] if lim else 0.0] * len(segs)})
    from bokeh.models import VStrip

    f.add_glyph(src, VStrip(x0="x0", x1="x1", fill_color="c", fill_alpha=0.8,
                            line_color="#81c784", line_width=0.5)).level = "underlay"
    cols = 1000
    for y, c, lab in ((data.baro, C["baro"], "baro"), (data.fused, C["fused"], "fused")):
        x, v = minmax_decimate(data.t, y, t0, t1, cols)
        f.line(_f32(x), _f32(v), color=c, line_width=0.8, legend_label=lab)
    if any(wide):
        f.add_layout(LabelSet(x="xm", y="y", text="label", source=src, text_font_size="8pt",
                              text_align="center", text_baseline="top"))
    f.yaxis.axis_label = "altitude, m"
    f.xaxis.axis_label = "time since boot (log clock), s"
    f.legend.location = "top_right"
    f.legend.label_text_font_size = "8pt"
    return f


def build_layouts(run):
    """(overview figure or None, [(tab title, segment layout)], the data, the segments, the
    indices of those with a tab, the pixel columns per segment)."""
    from bokeh.layouts import gridplot

    data = _Data(run)
    segs = data.segments
    # a tab for each of the longest MAX_TABS segments that hold something to look at (a few
    # epochs cut off by gaps are on the overview and in the segment table only)
    worth = [i for i, s in enumerate(segs) if s.i1 - s.i0 >= MIN_TAB_ROWS and s.duration_s >= 1.0]
    order = sorted(worth or range(len(segs)), key=lambda i: -segs[i].duration_s)
    shown = sorted(order[:MAX_TABS])
    # the page's data budget: COLUMNS x 3 pixel columns over all tabs (at least 200 each)
    cols = max(200, min(COLUMNS, int(3 * COLUMNS / max(len(shown), 1))))
    overview = _overview(data, segs, set(shown)) if len(segs) > 1 else None
    tabs = []
    for k, i in enumerate(shown, start=1):
        s = segs[i]
        figs = _segment_panels(data, s, cols, k)
        title = f"{s.label}: {s.t0_s:.0f}-{s.t1_s:.0f} s ({dur_text(s.duration_s)})"
        figs[0].name = f"alt_seg{k}"
        # one toolbar for the segment's panels (they share the time axis)
        tabs.append((title, gridplot([[g] for g in figs], merge_tools=True,
                                     toolbar_location="right")))
    return overview, tabs, data, segs, shown, cols


#: the page's script: each segment's figures are a Bokeh document of their own, embedded
#: when its tab is first shown (a log with 14 segments drew 70 panels at load: 50 s);
#: window.baroins.ready once the first is drawn, baroins.model(name) finds a model by name
_TABS_JS = r"""
(function(){
  var B = window.baroins = {ready: false, embedded: {}};
  function item(id){ return JSON.parse(document.getElementById(id).textContent); }
  B.model = function(name){
    for (var i = 0; i < Bokeh.documents.length; i++) {
      var m = Bokeh.documents[i].get_model_by_name(name); if (m) return m; }
    return null; };
  B.idle = function(){ return Bokeh.documents.every(function(d){ return d.is_idle; }); };
  B.show = function(k){
    document.querySelectorAll('.seg').forEach(function(d){
      d.style.display = d.getAttribute('data-k') === String(k) ? '' : 'none'; });
    document.querySelectorAll('.seg-tabs button').forEach(function(b){
      b.classList.toggle('active', b.getAttribute('data-k') === String(k)); });
    if (B.embedded[k]) return B.embedded[k];
    B.embedded[k] = Bokeh.embed.embed_item(item('bk-seg-' + k), 'seg-' + k);
    return B.embedded[k];
  };
  function start(){
    if (!window.Bokeh) return;
    var first = [];
    if (document.getElementById('bk-overview'))
      first.push(Bokeh.embed.embed_item(item('bk-overview'), 'overview'));
    if (document.getElementById('bk-seg-1')) first.push(B.show(1));
    Promise.all(first).then(function(){ B.ready = true; });
    document.querySelectorAll('.seg-tabs button').forEach(function(b){
      b.addEventListener('click', function(){ B.show(parseInt(b.getAttribute('data-k'), 10)); });
    });
  }
  if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', start);
  else start();
})();
"""

TABS_CSS = """
.seg-tabs{margin:.6em 0 0;border-bottom:2px solid #2ca02c}
.seg-tabs button{font:inherit;font-size:.88em;border:1px solid #ccc;border-bottom:none;
background:#f4f4f4;padding:4px 10px;margin:0 2px 0 0;cursor:pointer;border-radius:4px 4px 0 0}
.seg-tabs button.active{background:#2ca02c;color:#fff;border-color:#2ca02c}
.seg{min-height:200px}
"""


#: one report's figures built at a time in a process (their ids come from Bokeh's counter)
_IDS = __import__("threading").Lock()


def _json_script(elem_id: str, item) -> str:
    import json

    text = json.dumps(item, separators=(",", ":")).replace("</", "<\\/")
    return f'<script type="application/json" id="{elem_id}">{text}</script>'


def figures_html(run, js: str = "inline") -> tuple[str, str, dict]:
    """(what goes in <head>, the figures' HTML, facts about them for the page's notes).

    ``js``: "inline" puts bokeh.min.js in the page (self-contained); a path relative to the
    page (batch: ``"../" + shared_js_name()``) loads it from that shared file instead.
    """
    import html as _html

    from bokeh.embed import json_item

    with _IDS:       # the same page for the same run: Bokeh's model ids counted from its start
        import bokeh.util.serialization as ser

        with ser._simple_id_lock:
            ser._simple_id = 999
        overview, tabs, data, segs, shown, cols = build_layouts(run)
        items = [json_item(overview) if overview is not None else None] + \
            [json_item(lay) for _, lay in tabs]
    if js == "inline":          # bokeh.min.js alone: no widget, table, GL or MathJax model used
        head = "<script>" + bokeh_js_path().read_text(encoding="utf-8").replace(
            "</script", "<\\/script") + "</script>"
    else:                       # a page whose shared script is missing says so
        head = (f'<script src="{_html.escape(js)}"></script>'
                "<script>if (!window.Bokeh) {"
                " document.addEventListener('DOMContentLoaded', function () {"
                " var d = document.querySelector('.figures'); if (d) d.insertAdjacentHTML("
                "'afterbegin', '<p class=\"error\">The figures need " + js.replace("'", "")
                + ", which is missing beside this page.</p>'); }); }</script>")
    head += f"<style>{TABS_CSS}</style>"
    parts = []
    if overview is not None:
        parts += ['<div id="overview"></div>', _json_script("bk-overview", items[0])]
    if len(tabs) > 1:
        parts.append('<div class="seg-tabs">' + "".join(
            f'<button type="button" data-k="{k}">{_html.escape(t)}</button>'
            for k, (t, _) in enumerate(tabs, start=1)) + "</div>")
    for k, (t, lay) in enumerate(tabs, start=1):
        parts += [f'<div class="seg" id="seg-{k}" data-k="{k}"></div>',
                  _json_script(f"bk-seg-{k}", items[k])]
    parts.append(f"<script>{_TABS_JS}</script>")
    facts = {"segments": segs, "shown": shown, "columns": cols, "rows": len(data.t),
             "utc": data.utc_offset_s is not None, "target": data.tname,
             "kept": None if data.kept is None else int(np.sum(data.kept)),
             "onboard": data.onboard_label}
    return head, "\n".join(parts), facts


def bokeh_js_path() -> "Path":
    """bokeh.min.js of the installed Bokeh (for a shared asset file)."""
    from pathlib import Path

    import bokeh

    return Path(bokeh.__file__).parent / "server" / "static" / "js" / "bokeh.min.js"


def shared_js_name() -> str:
    """The shared asset's name in the batch folder, beside index.html: ``bokeh-VERSION.min.js``."""
    return f"bokeh-{bokeh_version()}.min.js"


def write_shared_js(folder) -> str:
    """Copy bokeh.min.js to ``folder/`` + :func:`shared_js_name` (once per version,
    atomically); returns that name."""
    import shutil
    from pathlib import Path

    name = shared_js_name()
    dst = Path(folder) / name
    if not dst.is_file():
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_name(dst.name + f".{__import__('os').getpid()}.tmp")
        shutil.copyfile(bokeh_js_path(), tmp)
        tmp.replace(dst)
    return name


def finite(v) -> bool:
    try:
        return v is not None and math.isfinite(float(v))
    except (TypeError, ValueError):
        return False
