"""report.html on the hour log: Bokeh (what report/interactive.py writes) against the same
figures drawn with Plotly, side by side: page size, time to write it, time until headless
Chromium has drawn it.  Decides (and re-checks) the choice of the plotting library.

    python benchmarks/report_html.py [--log LOG] [--rounds 3]

The log defaults to the hour log benchmarks/run.py generates (copter_3600s_400hz.bin in its
data folder; made here if missing).  The Plotly page carries the same decimated series (min/max per pixel
column, the same panels: altitudes, error, covariance, gains, NIS; one subplot column with
shared x axes), its plotly.min.js inlined as the Bokeh page inlines bokeh.min.js.  Needs
plotly (pip install plotly; not a dependency of baroins) for the comparison; without it only
Bokeh is measured.  Prints a table and writes report_html.json into the results folder.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

RENDERED = {
    "bokeh": "window.baroins && baroins.ready && baroins.idle()",
    "plotly": "window.__plotted === 1",
}


def plotly_page(run, path: Path) -> None:
    """The report's panels with Plotly (one figure, five rows, shared x)."""
    import numpy as np
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from baroins_cli.report.interactive import COLUMNS, _Data
    from baroins_cli.report.segments import band_decimate, minmax_decimate

    d = _Data(run)
    t0, t1 = float(d.t[0]), float(d.t[-1])
    fig = make_subplots(rows=5, cols=1, shared_xaxes=True, vertical_spacing=0.03,
                        subplot_titles=("altitude", "error", "covariance", "gains", "NIS"))

    def line(row, y, name, **kw):
        x, v = minmax_decimate(d.t, y, t0, t1, COLUMNS)
        fig.add_trace(go.Scatter(x=x.astype(np.float32), y=v.astype(np.float32), name=name,
                                 mode="lines", line=kw), row=row, col=1)

    tb, lo, hi = band_decimate(d.t, d.fused - 2 * d.sd, d.fused + 2 * d.sd, t0, t1, COLUMNS)
    fig.add_trace(go.Scatter(x=tb, y=hi, mode="lines", line={"width": 0}, showlegend=False), 1, 1)
    fig.add_trace(go.Scatter(x=tb, y=lo, mode="lines", fill="tonexty", line={"width": 0},
                             name="fused ± 2σ"), 1, 1)
    for y, n in ((d.baro, "baro"), (d.free, "free INS"), (d.filtered, "filtered"),
                 (d.fused, "fused")):
        line(1, y, n)
    if d.target is not None:
        line(1, d.target - d.target_shift, d.tname)
        e = d.fused - (d.target - d.target_shift)
        line(2, e - np.nanmean(e), "fused error")
        e = d.baro - (d.target - d.target_shift)
        line(2, e - np.nanmean(e), "baro error")
    for i, c in enumerate(d.cov_cols):
        line(3, np.where(d.P[:, i] > 0, d.P[:, i], np.nan), c)
    for i, c in enumerate(d.gain_cols):
        line(4, d.K[:, i], c)
    line(5, d.nis, "NIS")
    fig.update_yaxes(type="log", row=3, col=1)
    fig.update_layout(height=1500, width=1300)
    path.write_text(fig.to_html(include_plotlyjs=True, full_html=True,
                                post_script="window.__plotted = 1;"), encoding="utf-8")


def render_s(url: str, ready: str) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the browser's processes) from navigation until the
    figures are drawn."""
    from tools.chromium_cdp import Browser

    with Browser() as b:
        b.open("about:blank", 1400, 1000)
        c0 = b.cpu_seconds()
        t = time.monotonic()
        page = b.open(url, 1400, 1000)
        page.wait_for(ready, 120)
        return time.monotonic() - t, b.cpu_seconds() - c0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--log", default=None)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    if a.log:
        log = Path(a.log)
    else:
        from benchmarks.run import ensure_log
        log = ensure_log(3600)
    import baroins_cli as bi
    from baroins_cli.report.fuse_report import write_outputs

    out = Path(tempfile.mkdtemp(prefix="report_bench_"))
    t = time.perf_counter()
    run = bi.fuse(str(log))
    print(f"fuse {log.name}: {time.perf_counter() - t:.1f} s, {len(run.result.t_s)} epochs",
          flush=True)
    libs = ["bokeh"]
    try:
        import plotly  # noqa: F401
        libs.append("plotly")
    except ImportError:
        print("plotly not installed: Bokeh alone")
    res = {lib: {"write_s": [], "render_s": [], "render_cpu_s": []} for lib in libs}
    for r in range(a.rounds):
        for lib in libs:
            t = time.perf_counter()
            if lib == "bokeh":
                write_outputs(run, out / "bokeh", plots=False, report=True)
                page = out / "bokeh" / "report.html"
            else:
                page = out / "plotly.html"
                plotly_page(run, page)
            res[lib]["write_s"].append(time.perf_counter() - t)
            res[lib]["size_mb"] = page.stat().st_size / 1e6
            wall, cpu = render_s(page.as_uri(), RENDERED[lib])
            res[lib]["render_s"].append(wall)
            res[lib]["render_cpu_s"].append(cpu)
            print(f"round {r + 1} {lib}: write {res[lib]['write_s'][-1]:.2f} s, "
                  f"{res[lib]['size_mb']:.2f} MB, rendered in {wall:.2f} s ({cpu:.2f} s CPU)",
                  flush=True)
    import os
    print(f"\nload {os.getloadavg()[0]:.1f}")
    print(f"{'library':<8}{'page MB':>9}{'write s':>9}{'render wall s':>15}{'render CPU s':>14}"
          "   (medians)")
    for lib in libs:
        m = {k: statistics.median(res[lib][k]) for k in ("write_s", "render_s", "render_cpu_s")}
        print(f"{lib:<8}{res[lib]['size_mb']:>9.2f}{m['write_s']:>9.2f}{m['render_s']:>15.2f}"
              f"{m['render_cpu_s']:>14.2f}")
    (REPO / "benchmarks" / "results").mkdir(parents=True, exist_ok=True)
    (REPO / "benchmarks" / "results" / "report_html.json").write_text(
        json.dumps({"log": str(log), "epochs": int(len(run.result.t_s)), **res}, indent=2) + "\n")


if __name__ == "__main__":
    main()
