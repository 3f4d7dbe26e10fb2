"""fuse's PNG plots: altitude (paper Fig. 6 a-c, plus an error panel), covariance (Fig. 7),
gains (Fig. 8), and the model comparison.  matplotlib is imported here only (Agg backend).

Plots that tell the truth:

- lines break at logging gaps (no straight segment drawn across them) and the gaps are
  shaded;
- a series that runs away (the free INS) is clipped to the axis the other series set, drawn
  dotted at the edge where it is off scale and marked with where it left and how far it went,
  instead of setting the scale itself;
- every axis and legend entry says in words what it is, with units;
- where truth or a reference exists, an error panel shows fused - target, baro - target and
  the fused estimate's +/-2 sigma, with the share of the error the band really covers.
"""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

MAX_POINTS = 4000

#: state -> (words, unit of the state, unit of its variance, unit of its gain)
STATE_WORDS = {
    "dh_ins": ("INS altitude error", "m", "m²", "per m of innovation"),
    "dv_ins": ("INS vertical-speed error", "m/s", "(m/s)²", "1/s"),
    "b_acc": ("accelerometer bias", "m/s²", "(m/s²)²", "1/s²"),
    "dh_baro": ("baro altitude error", "m", "m²", "per m of innovation"),
    "dhdot_baro": ("baro error rate", "m/s", "(m/s)²", "1/s"),
}
GAP_COLOR = "0.85"
#: a target whose mean offset from the plotted fused altitude is below this is on its datum
DATUM_TOLERANCE_M = 20.0
#: one colour per series in every panel
C_BARO, C_FREE, C_FUSED, C_TARGET, C_FILT, C_ONBOARD = "C0", "C1", "C2", "C3", "C4", "C5"


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _dec(n: int, most: int = MAX_POINTS) -> slice:
    return slice(None, None, max(1, n // most))


# Fixed margins instead of fig.tight_layout(): tight_layout draws every text of the figure
# to measure it and was half the plotting time of an hour-long log.
_STACK = dict(left=0.13, right=0.98, bottom=0.06, top=0.93, hspace=0.15)


def _log_labels(ax, y=None) -> None:
    """Plain tick labels ('1e-05', '0.001') at the decades of a log axis, minor ticks
    unlabelled: the default mathtext labels cost a TeX-like layout each (most of the
    covariance plot's time), and labelled minor ticks of a variance that changes by less than
    a decade all read '1e-04'.  The axis spans whole decades around the finite values of y,
    so that at least two distinct decade labels show."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    if y is not None:
        v = np.asarray(y, float)
        v = v[np.isfinite(v) & (v > 0)]
        if len(v):
            lo, hi = np.floor(np.log10(v.min())), np.ceil(np.log10(v.max()))
            if hi <= lo:
                hi = lo + 1
            ax.set_ylim(10.0 ** lo, 10.0 ** hi)
    ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=6))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0e}" if v < 1e-3 or v >= 1e4
                                               else f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


# --------------------------------------------------------------------------- helpers
def gap_spans(run_or_res, t=None) -> list[tuple[float, float]]:
    """Logging gaps to shade: those alignment found (IMU, baro), and any hole in the output
    rows themselves (core/interp.py's gap rule: more than 5 median intervals and the run's
    filter.max_gap_s)."""
    from ..config import Filter
    from ..core.interp import gap_threshold

    spans = []
    inputs = getattr(run_or_res, "inputs", None)
    for g in getattr(inputs, "gaps", None) or []:
        spans.append((float(g.start_s), float(g.end_s)))
    if t is not None and len(t) > 2:
        dt = np.diff(t)
        cfg = getattr(run_or_res, "config", None)
        thr = gap_threshold(t, cfg.filter.max_gap_s if cfg is not None else Filter().max_gap_s)
        for i in np.flatnonzero(dt > thr):
            spans.append((float(t[i]), float(t[i + 1])))
    spans.sort()
    merged = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(b, merged[-1][1]))
        else:
            merged.append((a, b))
    return merged


def broken(t, y, spans):
    """(t, y) with a NaN row inside every gap span, so that a line breaks there."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if not spans or len(t) < 2:
        return t, y
    mids = np.array([0.5 * (a + b) for a, b in spans])
    idx = np.searchsorted(t, mids)
    inside = (idx > 0) & (idx < len(t))
    return np.insert(t, idx[inside], mids[inside]), np.insert(y, idx[inside], np.nan)


def shade(ax, spans, label=True) -> None:
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color=GAP_COLOR, zorder=0, lw=0,
                   label=f"logging gap ({len(spans)})" if label and i == 0 else None)


def robust_limits(*series, pad_frac=0.15, min_pad=1.0):
    """y-limits from the 0.5-99.5 percentiles of the finite values of the series."""
    v = np.concatenate([np.asarray(s, float)[np.isfinite(s)] for s in series if s is not None]
                       or [np.zeros(0)])
    if len(v) == 0:
        return None
    lo, hi = np.percentile(v, [0.5, 99.5])
    pad = pad_frac * (hi - lo) + min_pad
    return float(lo - pad), float(hi + pad)


def plot_clipped(ax, t, y, lim, label, spans, **kw):
    """Plot y, clipped to lim: the off-scale part dotted at the axis edge and marked.
    Returns the first time it is off scale (None if it never is)."""
    y = np.asarray(y, float)
    if lim is None:
        ax.plot(*broken(t, np.where(np.isfinite(y), y, np.nan), spans), label=label, **kw)
        return None
    lo, hi = lim
    off = (y < lo) | (y > hi)
    inside = np.where(off, np.nan, y)
    ln, = ax.plot(*broken(t, inside, spans), label=label, **kw)
    if not off.any():
        return None
    i0 = int(np.argmax(off))
    edge = np.where(off, np.clip(y, lo, hi), np.nan)
    ax.plot(*broken(t, edge, spans), ls=":", lw=2.0, color=ln.get_color())
    fin = y[off][np.isfinite(y[off])]
    worst = fin[np.argmax(np.maximum(lo - fin, fin - hi))] if len(fin) else \
        (np.inf if y[i0] > hi else -np.inf)
    yi = hi if y[i0] > hi else lo
    ax.plot([t[i0]], [yi], marker="^" if y[i0] > hi else "v", ms=9, color=ln.get_color(),
            ls="none", label=f"  off scale from t = {t[i0]:.0f} s (reaches {worst:.3g} m"
                             + (", then overflows)" if np.isinf(y[off]).any() and len(fin) else ")"))
    return float(t[i0])


def _target(res):
    if res.alt_truth_m is not None and np.isfinite(res.alt_truth_m).sum() >= 2:
        return "truth", res.alt_truth_m
    if res.alt_ref_m is not None and np.isfinite(res.alt_ref_m).sum() >= 2:
        return "reference", res.alt_ref_m
    return None, None


def kept_on_epochs(t_s, t_ref_s, ref_kept):
    """The reference-quality gate's mask (``AlignedInputs.ref_kept``, on t_ref_s) on the output
    epochs t_s: an epoch is kept when the reference samples on both sides of it (the ones its
    interpolated reference value comes from) were kept; outside the reference's span, the
    nearest sample decides."""
    t = np.asarray(t_s, float)
    tr = np.asarray(t_ref_s, float)
    k = np.asarray(ref_kept, bool)
    if len(tr) == 0:
        return np.zeros(len(t), bool)
    i = np.searchsorted(tr, t, side="left")
    hi = np.clip(i, 0, len(tr) - 1)
    lo = np.clip(i - 1, 0, len(tr) - 1)
    exact = (i < len(tr)) & (tr[hi] == t)
    return np.where(exact, k[hi], k[lo] & k[hi])


def error_target(run):
    """(name, target altitude on the output epochs, kept mask or None) of the error panel:
    the truth when the log has it, else the reference unless the reference-quality gate
    refused it (``AlignedInputs.ref_verdict``; then (None, None, None)); the mask holds the
    epochs the gate kept (``AlignedInputs.ref_kept``; None: all)."""
    res = getattr(run, "result", run)
    tname, target = _target(res)
    if tname != "reference":
        return tname, target, None
    inp = getattr(run, "inputs", None)
    if getattr(inp, "ref_verdict", None):
        return None, None, None
    kept = getattr(inp, "ref_kept", None)
    if kept is None or getattr(inp, "t_ref_s", None) is None:
        return tname, target, None
    return tname, target, kept_on_epochs(res.t_s, inp.t_ref_s, kept)


def onboard_label(inputs, shift_m: float = 0.0) -> str:
    """The legend of the onboard estimate's line: "not independent" (with the reason) when the
    onboard EKF used the reference's source for its height (``AlignedInputs.onboard_independent``
    False), and its datum shift when it was moved onto the plotted one."""
    lab = "onboard estimate (EKF)"
    if shift_m:
        lab += f" shifted {-shift_m:+.1f} m"
    if getattr(inputs, "onboard_independent", True) is False:
        note = getattr(inputs, "onboard_note", None)
        lab += " — not independent" + (f" ({note})" if note else "")
    return lab


def _status_words(res):
    """Per row status words: fused.csv's status column when it holds words (ok, rejected,
    reanchored, gap), else from the filter's codes."""
    try:
        col = res.columns().get("status")
    except Exception:         # a result without columns() (tests' stand-ins)
        col = None
    if col is not None and np.asarray(col).dtype.kind in "USO":
        return np.asarray(col).astype(str)
    st = getattr(res, "status", None)
    if st is None:
        return None
    st = np.asarray(st)
    if st.dtype.kind in "USO":
        return st.astype(str)
    from ..core.status import Status

    return np.asarray(Status.names(), dtype=object)[st.astype(np.int64)]


def _onboard_on_datum(res, run, fused):
    """The onboard estimate on the plotted datum (moved by its mean offset from the fused
    altitude when that is over DATUM_TOLERANCE_M) and its legend, or (None, None)."""
    ob = getattr(res, "alt_onboard_m", None)
    if ob is None or np.isfinite(ob).sum() < 2:
        return None, None
    o = float(np.nanmean(ob - fused))
    o = o if abs(o) >= DATUM_TOLERANCE_M else 0.0
    return ob - o, onboard_label(getattr(run, "inputs", None), o)


def _utc_axis(ax, run) -> None:
    """A second time axis on top in UTC (hh:mm:ss) when the log has UTC."""
    c = (getattr(run, "summary", None) or {}).get("clock") or {}
    off = c.get("utc_offset_s")
    if off is None:
        return
    from matplotlib.ticker import FuncFormatter

    sec = ax.secondary_xaxis("top", functions=(lambda t: t + off, lambda u: u - off))
    sec.xaxis.set_major_formatter(FuncFormatter(
        lambda u, _: np.datetime_as_string(np.datetime64(int(round(u)), "s"))[11:19]))
    sec.set_xlabel(f"UTC, {str(c.get('start_utc') or '')[:10]}", fontsize=8)
    sec.tick_params(labelsize=7)


def _datum_offset(run):
    d = (getattr(run, "summary", None) or {}).get("datum") or {}
    return d.get("baro_to_amsl_m"), d.get("source")


# --------------------------------------------------------------------------- figures
def altitude(res, path: Path, run=None) -> None:
    """Fig. 6: (a) baro and free INS, (b) baro, INS and fused with the reference or truth on
    the same datum, (c) magnified view of (b), (d) error against truth/reference."""
    plt = _plt()
    fig = altitude_figure(res, run)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def altitude_figure(res, run=None):
    """The matplotlib Figure of :func:`altitude` (``FuseRun.plot()``)."""
    plt = _plt()
    run = run if run is not None else res
    d = _altitude_series(res, run)
    n_panels = 4 if d.target is not None else 3
    fig, ax = plt.subplots(n_panels, 1, figsize=(13, 3.4 * n_panels))
    _baro_and_free_panel(ax[0], d)
    _fused_panel(ax[1], d, res)
    if d.lim:
        ax[0].set_ylim(*d.lim)
        ax[1].set_ylim(*d.lim)
    ax[1].set_title("(b) Baro, INS and baro-INS fused")
    sp_w = _magnified_panel(ax[2], d, res, run)
    if d.target is not None:
        _error_panel(ax[3], d, res)
    for i, x in enumerate(ax):
        shade(x, d.spans if i != 2 else sp_w)
        x.set_xlabel("time since boot (log clock), s")
        if i < 3:
            x.set_ylabel(f"altitude {d.datum_word}, m")
        # outside the axes: never over the data ("best" would scan every point: slow)
        x.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
        x.grid(alpha=0.3)
    _utc_axis(ax[0], run)
    src = f"; AMSL offset {d.shift:+.1f} m from {d.off_src}" if d.amsl else ""
    fig.suptitle(f"Altitude ({res.model}{', smoothed' if res.smoothed else ''}{src})")
    fig.subplots_adjust(left=0.07, right=0.71, bottom=0.04, top=0.95, hspace=0.42)
    return fig


def _altitude_series(res, run) -> SimpleNamespace:
    """What the altitude panels draw, on the plotted datum (AMSL when the run placed the baro
    there): the times and their decimation, the gaps, baro, free INS, fused, the target and
    the onboard estimate, the y limits."""
    d = SimpleNamespace()
    d.t = np.asarray(res.t_s, float)
    d.s = _dec(len(d.t))
    d.ts = d.t[d.s]
    d.spans = gap_spans(run, d.ts)
    d.tname, d.target, d.kept = error_target(run)
    off, d.off_src = _datum_offset(run)
    d.amsl = off is not None
    d.shift = float(off) if d.amsl else 0.0
    d.datum_word = "above mean sea level" if d.amsl else "baro datum"
    d.baro = res.alt_baro_m + d.shift
    d.fused = res.alt_fused_m + d.shift
    d.free = res.alt_ins_free_m + d.shift
    d.tgt_plot, d.toff, d.lab = None, 0.0, None
    if d.target is not None:
        # the target on the plotted datum: as logged when it agrees with it (AMSL truth or
        # GPS beside an AMSL-placed baro), else moved by its mean offset, and said so (a
        # truth relative to home beside an AMSL baro, a reference beside a baro-datum plot)
        d.toff = float(np.nanmean(d.target - d.fused))
        if abs(d.toff) < DATUM_TOLERANCE_M:
            d.toff = 0.0
        d.tgt_plot = d.target - d.toff
        d.lab = d.tname if d.toff == 0.0 else f"{d.tname} shifted {-d.toff:+.1f} m to this datum"
    d.lim = robust_limits(d.baro[d.s], d.fused[d.s],
                          None if d.tgt_plot is None else d.tgt_plot[d.s])
    d.onboard, d.ob_lab = _onboard_on_datum(res, run, d.fused)
    return d


def _baro_and_free_panel(x, d: SimpleNamespace) -> None:
    """(a) baro and free INS."""
    s, ts, spans = d.s, d.ts, d.spans
    x.plot(*broken(ts, d.baro[s], spans), lw=0.6, label="baro altitude", color=C_BARO)
    plot_clipped(x, ts, d.free[s], d.lim, "free (uncorrected) INS altitude", spans, lw=1.0,
                 color=C_FREE)
    x.set_title("(a) Baro and free INS")


def _fused_panel(x, d: SimpleNamespace, res) -> None:
    """(b) (a) and fused and the target on one datum, the rejected and re-anchored baro
    updates marked."""
    s, ts, spans, t, baro, lim = d.s, d.ts, d.spans, d.t, d.baro, d.lim
    x.plot(*broken(ts, baro[s], spans), lw=0.6, label="baro altitude", color=C_BARO)
    plot_clipped(x, ts, d.free[s], lim, "free INS altitude", spans, lw=0.8, color=C_FREE)
    x.plot(*broken(ts, d.fused[s], spans), lw=1.0, label="baro-INS fused altitude",
           color=C_FUSED)
    if d.tgt_plot is not None:
        x.plot(*broken(ts, d.tgt_plot[s], spans), lw=0.8, label=d.lab, color=C_TARGET)
    if d.onboard is not None:
        x.plot(*broken(ts, d.onboard[s], spans), lw=0.8, ls="-.", label=d.ob_lab, color=C_ONBOARD)
    words = _status_words(res)
    if words is not None and len(words) == len(t):
        for w, mk, col in (("rejected", "x", "red"), ("reanchored", "D", "purple")):
            sel = np.flatnonzero(words == w)
            n_sel = len(sel)
            every = max(1, n_sel // 1500)          # thousands of markers: a sample of them
            sel = sel[::every]
            if n_sel:
                x.plot(t[sel], np.clip(baro[sel], *lim) if lim else baro[sel], mk, ms=4,
                       color=col, ls="none", label=f"baro update {w} ({n_sel}"
                       + (f", every {every}th shown)" if every > 1 else ")"))


def _magnified_panel(x, d: SimpleNamespace, res, run) -> list:
    """(c) the middle tenth of the flight, every sample; its gap spans."""
    t, fused, shift = d.t, d.fused, d.shift
    n = len(t)
    a, b = int(0.45 * n), max(int(0.55 * n), int(0.45 * n) + 2)
    w = slice(a, b, _dec(b - a, MAX_POINTS // 2).step)
    tw = t[w]
    sp_w = [(max(a, tw[0]), min(b, tw[-1])) for a, b in gap_spans(run, tw)
            if b > tw[0] and a < tw[-1]] if len(tw) else []
    x.plot(tw, d.baro[w], ".", ms=2, label="baro altitude (samples)", color=C_BARO)
    x.plot(*broken(tw, fused[w], sp_w), lw=1.2, label="fused altitude (smoothed)"
           if res.smoothed else "fused altitude", color=C_FUSED)
    sd = res.alt_fused_std_m[w]
    tb, lo2 = broken(tw, fused[w] - 2 * sd, sp_w)
    x.fill_between(tb, lo2, broken(tw, fused[w] + 2 * sd, sp_w)[1], alpha=0.2, color=C_FUSED,
                   label="fused ± 2σ (its own uncertainty)")
    x.plot(*broken(tw, res.alt_filtered_m[w] + shift, sp_w), lw=0.8,
           label="filtered altitude (causal)", color=C_FILT)
    if d.tgt_plot is not None:
        x.plot(*broken(tw, d.tgt_plot[w], sp_w), lw=0.8, label=d.lab, color=C_TARGET)
    if d.onboard is not None:
        x.plot(*broken(tw, d.onboard[w], sp_w), lw=0.8, ls="-.", label=d.ob_lab, color=C_ONBOARD)
    x.set_title("(c) Magnified view of (b), middle tenth of the log")
    if len(tw) > 1:
        x.set_xlim(tw[0], tw[-1])
    return sp_w


def _error_panel(x, d: SimpleNamespace, res) -> None:
    """(d) the error against the target (what the reference-quality gate kept), means removed,
    with fused's ± 2σ band and how much of the error it covers."""
    s, ts, spans, kept, tname = d.s, d.ts, d.spans, d.kept, d.tname
    tg = d.target if d.tgt_plot is None else d.tgt_plot
    if kept is not None:           # only what the reference-quality gate kept is scored
        tg = np.where(kept, tg, np.nan)
    e_f = d.fused - tg
    e_b = d.baro - tg
    of, ob = float(np.nanmean(e_f)), float(np.nanmean(e_b))
    e_f, e_b = e_f - of, e_b - ob
    sd_all = res.alt_fused_std_m
    ok = np.isfinite(e_f) & np.isfinite(sd_all)
    cover = float(np.mean(np.abs(e_f[ok]) <= 2 * sd_all[ok])) if ok.any() else float("nan")
    rms_f = float(np.sqrt(np.nanmean(e_f ** 2)))
    ratio = float(np.median(sd_all[ok])) / rms_f if ok.any() and rms_f > 0 else float("nan")
    rms_b = float(np.sqrt(np.nanmean(e_b ** 2)))
    elim = robust_limits(e_f[s], e_b[s], min_pad=0.5)
    tb, band = broken(ts, 2 * sd_all[s], spans)
    x.fill_between(tb, -band, band, color=C_FUSED, alpha=0.2,
                   label=f"fused ± 2σ (covers {100 * cover:.1f} % of the error; "
                         f"σ = {ratio:.2g} × the RMS error)")
    plot_clipped(x, ts, e_b[s], elim, f"baro − {tname} (RMS {rms_b:.2f} m)", spans,
                 lw=0.6, color=C_BARO)
    plot_clipped(x, ts, e_f[s], elim, f"fused − {tname} (RMS {rms_f:.2f} m)", spans,
                 lw=1.0, color=C_FUSED)
    if elim:
        x.set_ylim(*elim)
    x.axhline(0.0, color="0.4", lw=0.5)
    gate = "" if kept is None else \
        f"; {int((~kept).sum())} epochs the reference gate dropped left out"
    x.set_title(f"(d) Error against the {tname} (mean offsets removed: fused {of:+.2f} m, "
                f"baro {ob:+.2f} m{gate})", fontsize=10)
    x.set_ylabel("altitude error, m")


def _stacked(t, Y, names, labels, title: str, path: Path, log: bool, spans) -> None:
    """One panel per column of Y (n, k) against t, shared time axis; log scale if ``log``."""
    plt = _plt()
    s = _dec(len(t))
    ts = np.asarray(t, float)[s]
    fig, ax = plt.subplots(len(names), 1, figsize=(9, 2.3 * len(names)), sharex=True)
    for i, (c, lab) in enumerate(zip(names, labels)):
        y = Y[s, i]
        if log:
            y = np.where(y > 0, y, np.nan)
        tb, yb = broken(ts, y, spans)
        if log:
            ax[i].semilogy(tb, yb, lw=1.0)
            _log_labels(ax[i], yb)
        else:
            m = np.isfinite(y)        # gains exist at updates only: draw them joined
            ax[i].plot(*broken(ts[m], y[m], spans), lw=1.0)
        shade(ax[i], spans, label=False)
        ax[i].set_ylabel(lab, fontsize=8)
        ax[i].grid(alpha=0.3, which="both" if log else "major")
    if spans:
        ax[0].plot([], [], color=GAP_COLOR, lw=6, label=f"logging gap ({len(spans)})")
        ax[0].legend(loc="upper right", fontsize=7)
    ax[-1].set_xlabel("time since boot (log clock), s")
    fig.suptitle(title)
    fig.subplots_adjust(**_STACK)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _state_of(column: str, states) -> str:
    return next((st for st in sorted(states, key=len, reverse=True) if f"_{st}" in column), "")


def _labels(columns, states, label) -> list[str]:
    """label(words) for each column of a known state (STATE_WORDS), else the column name."""
    out = []
    for c in columns:
        w = STATE_WORDS.get(_state_of(c, states))
        out.append(label(w) if w else c)
    return out


def covariance_labels(res) -> list[str]:
    return _labels(res.cov_columns, res.state_names, lambda w: f"variance of\n{w[0]}, {w[2]}")


def gain_labels(res) -> list[str]:
    return _labels(res.gain_columns, res.state_names, lambda w: f"gain on\n{w[0]},\n{w[3]}")


def covariance(res, path: Path, run=None) -> None:
    """Fig. 7: diagonal elements of P (filtered)."""
    _stacked(res.t_s, res.P_diag, res.cov_columns, covariance_labels(res),
             "Diagonal elements of the error covariance matrix (filtered)", path, log=True,
             spans=gap_spans(run if run is not None else res, np.asarray(res.t_s)[_dec(len(res.t_s))]))


def gains(res, path: Path, run=None) -> None:
    """Fig. 8: Kalman gains."""
    _stacked(res.t_s, res.K, res.gain_columns, gain_labels(res),
             "Kalman filter gains (at each baro update)", path, log=False,
             spans=gap_spans(run if run is not None else res, np.asarray(res.t_s)[_dec(len(res.t_s))]))


def compare(results: dict, path: Path, run=None) -> None:
    """Altitude error of each model against truth/reference (or the altitudes if neither)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    spans = []
    curves = []
    for m, r in results.items():
        tname, tgt = _target(r)
        s = _dec(len(r.t_s))
        ts = np.asarray(r.t_s, float)[s]
        spans = gap_spans(run if run is not None else r, ts)
        if tgt is not None:
            e = r.alt_fused_m - tgt
            e = e - np.nanmean(e)
            rms = float(np.sqrt(np.nanmean(e ** 2)))
            curves.append((ts, e[s], f"{m} (RMS {rms:.2f} m)"))
            ax.set_ylabel(f"fused − {tname}, m\n(mean removed)")
        else:
            curves.append((ts, r.alt_fused_m[s], m))
            ax.set_ylabel("fused altitude (baro datum), m")
    # the scale of the models that behave: one that runs away is clipped to it and marked
    lim = robust_limits(*[c[1] for c in curves], pad_frac=0.3) if curves else None
    for i, (ts, y, lab) in enumerate(curves):
        plot_clipped(ax, ts, y, lim, lab, spans, lw=0.8, color=f"C{i}")
    if lim:
        ax.set_ylim(*lim)
    shade(ax, spans)
    ax.set_xlabel("time since boot (log clock), s")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title("Model comparison")
    fig.subplots_adjust(left=0.11, right=0.98, bottom=0.12, top=0.92)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def draw_all(run, outdir: Path) -> list[str]:
    res = run.result
    outdir = Path(outdir)
    altitude(res, outdir / "altitude.png", run)
    covariance(res, outdir / "covariance.png", run)
    gains(res, outdir / "gains.png", run)
    names = ["altitude.png", "covariance.png", "gains.png"]
    if run.compare:
        compare(run.compare, outdir / "compare.png", run)
        names.append("compare.png")
    return names
