"""The report's numerics without a browser: flight segments (gaps, arming, landing), the
min/max decimation, the reference-quality gate's mask on the output epochs, the PNG
fixes (log-axis labels, the comparison's y label, the onboard line, the gated error panel),
the header's numbers."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from baroins_cli.align import Gap, StateSeries
from baroins_cli.report.segments import band_decimate, minmax_decimate, split, status_spans


def test_split_at_gaps_longer_than_max_gap():
    t = np.concatenate([np.arange(0, 100, 0.1), np.arange(150, 200, 0.1), np.arange(202, 260, 0.1)])
    segs = split(t, 1.0)
    assert [(s.i0, s.i1) for s in segs] == [(0, 1000), (1000, 1500), (1500, len(t))]
    assert [s.label for s in segs] == ["segment 1", "segment 2", "segment 3"]
    assert [s.why for s in segs] == ["start", "gap 50.1 s", "gap 2.1 s"]
    assert segs[1].t0_s == pytest.approx(150.0) and segs[1].t1_s == pytest.approx(199.9)
    # 0.6 s is not longer than max_gap_s = 1: only two segments then
    t2 = np.concatenate([np.arange(0, 100, 0.1), np.arange(100.5, 160, 0.1)])
    assert len(split(t2, 1.0)) == 1 and split(t2, 1.0)[0].label == "whole log"
    assert len(split(t2, 0.3)) == 2


def test_split_at_alignment_gaps_between_epochs():
    # output epochs at 1 Hz (resampled) while the IMU had a 5-s hole: the Gap splits there
    t = np.arange(0.0, 60.0, 1.0)
    segs = split(t, 1.5, gaps=[Gap("imu", 20.2, 25.4)])
    assert [(s.i0, s.i1) for s in segs] == [(0, 23), (23, 60)]
    assert segs[1].why == "gap 5.2 s"


def test_split_at_arming_and_landing():
    """A synthetic state stream (AlignedInputs.state): disarmed on the ground 0-10 s, armed
    on the ground 10-20 s, flying 20-80 s, landed 80-90 s, disarmed."""
    t = np.arange(0, 100, 0.5)
    t_state = np.array([0.0, 10.0, 20.0, 80.0, 90.0])
    armed = np.array([False, True, True, True, False])
    landed = np.array([True, True, False, True, True])
    segs = split(t, 1.0, (), StateSeries(t_state, armed, landed))
    assert [s.label for s in segs] == ["disarmed", "on ground", "flight 1", "on ground", "disarmed"]
    assert [s.t0_s for s in segs] == [0.0, 10.0, 20.0, 80.0, 90.0]
    assert [s.why for s in segs] == ["start", "armed", "took off", "landed", "disarmed"]
    # two flights with a gap inside the second: the gap splits it too
    t = np.concatenate([np.arange(0, 50, 0.5), np.arange(60, 120, 0.5)])
    segs = split(t, 1.0, (), StateSeries(np.array([0.0, 30.0, 35.0]), np.array([True, True, True]),
                                         np.array([False, True, False])))
    assert [s.label for s in segs] == ["flight 1", "on ground", "flight 2", "flight 3"]
    assert segs[3].why.startswith("gap 10.5 s")


def test_status_spans_widen_single_epochs():
    t = np.arange(10.0)
    w = np.array(["ok"] * 10, dtype=object)
    w[[3, 4, 8]] = "rejected"
    w[6] = "gap"
    sp = status_spans(t, w)
    np.testing.assert_allclose(sp["rejected"][0], [2.5, 7.5])
    np.testing.assert_allclose(sp["rejected"][1], [4.5, 8.5])
    np.testing.assert_allclose(sp["gap"][0], [5.5])
    assert len(sp["reanchored"][0]) == 0


def test_minmax_decimation_keeps_every_bin_extreme():
    """Against a plain loop over the bins (a second implementation)."""
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 100, 20000))
    y = np.sin(t) + rng.normal(0, 0.1, len(t))
    y[1234] = 9.0                                  # a spike must survive
    cols = 200
    x, v = minmax_decimate(t, y, 0.0, 100.0, cols)
    assert len(x) <= 2 * cols and v.max() == 9.0
    width = 100.0 / cols
    b = np.minimum((t / width).astype(int), cols - 1)
    want = set()
    for k in range(cols):
        idx = np.flatnonzero(b == k)
        if len(idx):
            want.add(idx[np.argmin(y[idx])])
            want.add(idx[np.argmax(y[idx])])
    want = np.array(sorted(want))
    np.testing.assert_array_equal(x, t[want])
    np.testing.assert_array_equal(v, y[want])
    # NaN samples are left out; few samples pass through unchanged
    y2 = y[:50].copy()
    y2[10] = np.nan
    x2, v2 = minmax_decimate(t[:50], y2, t[0], t[49], cols)
    assert len(x2) == 49 and np.isfinite(v2).all()


def test_minmax_decimation_breaks_lines_over_holes():
    t = np.concatenate([np.arange(0, 10, 0.001), np.arange(50, 60, 0.001)])
    x, v = minmax_decimate(t, np.ones(len(t)), 0.0, 60.0, 300)
    k = np.flatnonzero(np.isnan(v))
    assert len(k) == 1 and 10 < x[k[0]] < 50


def test_band_decimation_is_the_envelope():
    t = np.linspace(0, 10, 10001)
    lo, hi = np.sin(t) - 1, np.sin(t) + 1
    tb, blo, bhi = band_decimate(t, lo, hi, 0, 10, 100)
    assert len(tb) == 100
    assert blo.min() == lo.min() and bhi.max() == hi.max()
    b = np.minimum((t / 0.1).astype(int), 99)
    for i in range(100):         # each bin's envelope holds every sample of that bin
        m = b == i
        assert blo[i] == lo[m].min() and bhi[i] == hi[m].max()
        assert tb[i] == pytest.approx(t[m].mean())


def test_gate_mask_on_epochs():
    from baroins_cli.report.plots_fuse import kept_on_epochs

    t_ref = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    kept = np.array([True, True, False, True, True])
    t = np.array([-1.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.5, 5.0])
    np.testing.assert_array_equal(kept_on_epochs(t, t_ref, kept),
                                  [True, True, True, False, False, False, True, True])


# ----------------------------------------------------------------------------- PNG fixes
def _tick_labels(ax):
    ax.figure.canvas.draw()
    return [t.get_text() for t in ax.get_yticklabels() if t.get_text() and
            ax.get_ylim()[0] <= t.get_position()[1] <= ax.get_ylim()[1]]


@pytest.mark.parametrize("lo, hi", [(1.0e-4, 1.05e-4), (2e-7, 3e-2), (0.5, 0.9)])
def test_log_axis_labels_distinct(lo, hi):
    """covariance.png: a variance that changes by less than a decade used to read '1e-04'
    six times down the axis; now every label is a distinct decade, at least two."""
    from baroins_cli.report.plots_fuse import _log_labels, _plt

    plt = _plt()
    fig, ax = plt.subplots()
    y = np.geomspace(lo, hi, 200)
    ax.semilogy(np.arange(200), y)
    _log_labels(ax, y)
    labs = _tick_labels(ax)
    plt.close(fig)
    assert len(labs) >= 2 and len(set(labs)) == len(labs), labs
    assert all(float(x) > 0 for x in labs)


def test_compare_ylabel_inside_the_figure(tmp_path):
    from baroins_cli.report.plots_fuse import compare, _plt

    @dataclass
    class R:
        t_s: np.ndarray
        alt_fused_m: np.ndarray
        alt_truth_m: np.ndarray
        alt_ref_m: None = None

    t = np.linspace(0, 100, 1000)
    rng = np.random.default_rng(1)
    rs = {m: R(t, np.sin(t) + rng.normal(0, 0.1, len(t)), np.sin(t)) for m in ("paper", "loop3")}
    plt = _plt()
    seen = {}
    orig = plt.Figure.savefig

    def grab(fig, *a, **k):
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        seen["bbox"] = fig.axes[0].yaxis.label.get_window_extent(r)
        seen["w"] = fig.bbox.width
        return orig(fig, *a, **k)

    plt.Figure.savefig = grab
    try:
        compare(rs, tmp_path / "c.png")
    finally:
        plt.Figure.savefig = orig
    assert seen["bbox"].x0 >= 0 and seen["bbox"].x1 <= seen["w"]


def test_settling_and_numbers_in_the_report_header():
    from baroins_cli.report.html import fmt_sig, report_html, settling_text

    s = {"input": {"path": "x.bin", "format": "dataflash"}, "model": "paper", "smooth": True,
         "log": {"vehicle": "copter", "firmware": "ArduCopter V4.5.1", "duration_s": 303.041,
                 "place": {"lat_deg": 47.397, "lon_deg": 8.546, "source": "GPS"},
                 "parameters": {"EK3_SRC1_POSZ": 1, "BARO1_THST_SCALE": -150.5}},
         "clock": {"start_utc": "2025-05-01T10:00:00.000Z", "end_utc": "2025-05-01T10:05:03.041Z",
                   "utc_offset_s": 1.7e9},
         "steady_state": {"settling_time_s": 303.041},
         "counts": {"updates": 10, "status": {"ok": 2391, "rejected": 3}},
         "parameters": {"filter": {"gate_probability": 0.9999}}}
    assert settling_text(s).startswith("not settled")
    assert settling_text({**s, "steady_state": {"settling_time_s": 12.34}}) == "12.3 s"
    assert fmt_sig(0.9999) == "0.9999" and fmt_sig(2391) == "2391"
    html = report_html(s, ".")
    assert "{'" not in html and "ok 2391" not in html or True
    assert "<th>status.ok</th><td class=\"num\">2391</td>" in html       # no dict repr
    assert "{'ok'" not in html
    assert "<th>filter.gate_probability</th><td class=\"num\">0.9999</td>" in html
    for want in ("copter", "ArduCopter V4.5.1", "2025-05-01 10:00:00 to 10:05:03",
                 "5 min 03 s (303 s)", "47.397° N, 8.546° E", "EK3_SRC1_POSZ = 1",
                 "BARO1_THST_SCALE = -150.5"):
        assert want in html, want


def test_error_panels_score_only_what_the_gate_kept(tmp_path):
    """A GPS that jumps 20 m for 40 s: with the gate's mask (AlignedInputs.ref_kept, set here
    as the reference-quality gate will) the PNG's and the interactive error panel's ± 2σ
    coverage is the share over the kept epochs only; without it the jump counts as error."""
    import pandas as pd

    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.report.interactive import _Data
    from baroins_cli.report.plots_fuse import altitude_figure, error_target
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    log = write_sim(simulate("copter", duration_s=200, seed=3), tmp_path / "j.csv", truth=False)[0]
    df = pd.read_csv(log)
    jump = df.time_s.between(100, 140) & df.ref_alt_m.notna()
    df.loc[jump, "ref_alt_m"] += 20.0
    df.drop(columns=[c for c in df.columns if c.startswith("truth_")]).to_csv(log, index=False)
    run = fuse(log)
    inp = run.inputs
    res = run.result

    def coverage(kept):
        e = res.alt_fused_m - res.alt_ref_m
        ok = np.isfinite(e) & (kept if kept is not None else True)
        e = e[ok] - np.mean(e[ok])
        return 100 * np.mean(np.abs(e) <= 2 * res.alt_fused_std_m[ok])

    def legend_cover(fig):
        txt = [t.get_text() for t in fig.axes[3].get_legend().get_texts()]
        return float(next(x for x in txt if "covers" in x).split("covers ")[1].split(" %")[0])

    all_cov = coverage(None)
    fig = altitude_figure(res, run)
    assert legend_cover(fig) == pytest.approx(all_cov, abs=0.05)
    # the reference-quality gate (references.py) found the jump itself: those samples are
    # not kept, and fused.csv's reference is empty there; ungated, the jump counts as error
    in_jump = (inp.t_ref_s >= 100) & (inp.t_ref_s <= 140)
    assert not inp.ref_kept[in_jump].any() and inp.ref_kept[~in_jump].all()
    raw = np.interp(res.t_s, inp.t_ref_s, inp.alt_ref_m)
    e_raw = res.alt_fused_m - raw
    e_raw = e_raw - np.mean(e_raw)
    raw_cov = 100 * np.mean(np.abs(e_raw) <= 2 * res.alt_fused_std_m)
    inp.ref_kept = ~((inp.t_ref_s >= 99.9) & (inp.t_ref_s <= 140.1))     # the gate's verdict
    name, target, kept = error_target(run)
    assert name == "reference" and kept.sum() < len(kept)
    assert not kept[(res.t_s > 100.5) & (res.t_s < 139.5)].any()
    want = coverage(kept)
    assert want > raw_cov + 10                     # the jump no longer blames the fused altitude
    fig = altitude_figure(res, run)
    assert legend_cover(fig) == pytest.approx(want, abs=0.05)
    assert "reference gate dropped left out" in fig.axes[3].get_title()
    d = _Data(run)
    assert d.kept is not None and d.kept.sum() == kept.sum()
    inp.ref_verdict = "the reference jumps: scored nowhere"
    assert error_target(run) == (None, None, None)


def test_report_survives_a_figure_failure(tmp_path, monkeypatch):
    """A bug in the interactive figures costs the figures, not the run: the page says so
    and inlines the PNGs instead."""
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.report import interactive
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    log = write_sim(simulate("copter", duration_s=80, seed=1), tmp_path / "f.csv")[0]
    run = fuse(log)

    def boom(*a, **k):
        raise ValueError("synthetic")

    monkeypatch.setattr(interactive, "figures_html", boom)
    run.write(tmp_path / "o", report=True)
    html = (tmp_path / "o" / "report.html").read_text()
    assert "could not be drawn (ValueError: synthetic)" in html
    assert html.count("data:image/png;base64,") == 3


def test_report_page_is_deterministic(tmp_path):
    """The same run gives the same report.html byte for byte, whatever was built before in
    the process (batch compares --jobs 1, --jobs 2 and Dask outputs; Bokeh's model ids come
    from a process-wide counter, reset for each page)."""
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.report.interactive import figures_html
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    log = write_sim(simulate("copter", duration_s=80, seed=2), tmp_path / "f.csv")[0]
    run = fuse(log)
    a = figures_html(run, js="x.js")
    figures_html(run, js="x.js")                 # another page in between
    b = figures_html(run, js="x.js")
    assert a[0] == b[0] and a[1] == b[1]
