"""fuse's PNG plots: altitude (paper Fig. 6 a-c), covariance (Fig. 7), gains (Fig. 8), and the
model comparison.  matplotlib is imported here only (Agg backend)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

MAX_POINTS = 4000


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _dec(n: int, most: int = MAX_POINTS) -> slice:
    return slice(None, None, max(1, n // most))


# Fixed margins instead of fig.tight_layout(): tight_layout draws every text of the figure
# to measure it and was half the plotting time of an hour-long log.  The ylabels are short
# (fontsize 8) and the tick labels at most "-0.025" wide, so these margins hold them.
_STACK = dict(left=0.11, right=0.98, bottom=0.06, top=0.93, hspace=0.12)


def _log_labels(ax) -> None:
    """Plain tick labels ('3', '1e-05') on a log axis: the default mathtext labels cost a
    TeX-like layout each and were most of the covariance plot's time."""
    from matplotlib.ticker import LogFormatter

    ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=False))
    ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False))


def altitude(res, path: Path) -> None:
    """Fig. 6: (a) baro and free INS, (b) baro, INS and fused, (c) magnified view of (b)."""
    plt = _plt()
    t = res.t_s
    s = _dec(len(t))
    fig, ax = plt.subplots(3, 1, figsize=(10, 11))
    ax[0].plot(t[s], res.alt_baro_m[s], lw=0.6, label="baro")
    ax[0].plot(t[s], res.alt_ins_free_m[s], lw=1.0, label="free INS")
    ax[0].set_title("(a) Baro, free INS")
    ax[1].plot(t[s], res.alt_baro_m[s], lw=0.6, label="baro")
    ax[1].plot(t[s], res.alt_ins_free_m[s], lw=1.0, label="free INS")
    ax[1].plot(t[s], res.alt_fused_m[s], lw=1.0, label="baro-INS fused")
    fin = np.isfinite(res.alt_baro_m)
    if fin.any():
        lo, hi = np.nanpercentile(res.alt_baro_m, [0.5, 99.5])
        pad = 0.2 * (hi - lo) + 1.0
        ax[1].set_ylim(lo - pad, hi + pad)
    ax[1].set_title("(b) Baro, INS, Baro-INS")
    # (c) magnified: the middle tenth of the flight
    n = len(t)
    a, b = int(0.45 * n), max(int(0.55 * n), int(0.45 * n) + 2)
    w = slice(a, b, _dec(b - a, MAX_POINTS // 2).step)
    ax[2].plot(t[w], res.alt_baro_m[w], ".", ms=2, label="baro")
    ax[2].plot(t[w], res.alt_fused_m[w], lw=1.2, label="fused")
    sd = res.alt_fused_std_m[w]
    ax[2].fill_between(t[w], res.alt_fused_m[w] - 2 * sd, res.alt_fused_m[w] + 2 * sd, alpha=0.25,
                       label="fused +/- 2 std")
    ax[2].plot(t[w], res.alt_filtered_m[w], lw=0.8, label="filtered (causal)")
    for name, y in (("reference", res.alt_ref_m), ("truth", res.alt_truth_m)):
        if y is not None and np.isfinite(y[w]).any():
            # other datum (e.g. AMSL vs above ground): shift by the mean offset, and say so
            off = float(np.nanmean(y - res.alt_fused_m))
            lab = name if abs(off) < 0.5 else f"{name} {-off:+.1f} m (datum)"
            ax[2].plot(t[w], y[w] - (off if abs(off) >= 0.5 else 0.0), lw=0.8, label=lab)
    ax[2].set_title("(c) Magnified view of (b)")
    for x in ax:
        x.set_xlabel("time, s")
        x.set_ylabel("altitude, m")
        x.legend(loc="upper right", fontsize=8)     # "best" scans every point: slow
        x.grid(alpha=0.3)
    fig.suptitle(f"Altitude ({res.model}{', smoothed' if res.smoothed else ''})")
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.05, top=0.94, hspace=0.32)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _stacked(t, Y, names, title: str, path: Path, log: bool) -> None:
    """One panel per column of Y (n, k) against t, shared time axis; log scale if ``log``."""
    plt = _plt()
    s = _dec(len(t))
    fig, ax = plt.subplots(len(names), 1, figsize=(9, 2.2 * len(names)), sharex=True)
    for i, c in enumerate(names):
        if log:
            ax[i].semilogy(t[s], Y[s, i], lw=1.0)
            _log_labels(ax[i])
        else:
            ax[i].plot(t[s], Y[s, i], lw=1.0)
        ax[i].set_ylabel(c, fontsize=8)
        ax[i].grid(alpha=0.3, which="both" if log else "major")
    ax[-1].set_xlabel("time, s")
    fig.suptitle(title)
    fig.subplots_adjust(**_STACK)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def covariance(res, path: Path) -> None:
    """Fig. 7: diagonal elements of P (filtered)."""
    _stacked(res.t_s, res.P_diag, res.cov_columns,
             "Diagonal elements of the error covariance matrix", path, log=True)


def gains(res, path: Path) -> None:
    """Fig. 8: Kalman gains."""
    _stacked(res.t_s, res.K, res.gain_columns, "Filter gains", path, log=False)


def compare(results: dict, path: Path) -> None:
    """Altitude error of each model against truth/reference (or the altitudes if neither)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for m, r in results.items():
        tgt = r.alt_truth_m if r.alt_truth_m is not None else r.alt_ref_m
        s = _dec(len(r.t_s))
        if tgt is not None:
            e = r.alt_fused_m - tgt
            e = e - np.nanmean(e)
            ax.plot(r.t_s[s], e[s], lw=0.8, label=m)
            ax.set_ylabel("fused - " + ("truth" if r.alt_truth_m is not None else "reference")
                          + " (mean removed), m")
        else:
            ax.plot(r.t_s[s], r.alt_fused_m[s], lw=0.8, label=m)
            ax.set_ylabel("fused altitude, m")
    ax.set_xlabel("time, s")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title("Model comparison")
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.12, top=0.92)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def draw_all(run, outdir: Path) -> list[str]:
    res = run.result
    outdir = Path(outdir)
    altitude(res, outdir / "altitude.png")
    covariance(res, outdir / "covariance.png")
    gains(res, outdir / "gains.png")
    names = ["altitude.png", "covariance.png", "gains.png"]
    if run.compare:
        compare(run.compare, outdir / "compare.png")
        names.append("compare.png")
    return names
