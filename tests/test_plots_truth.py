"""Plots that tell the truth (README, outputs): breaks and shading at gaps, a runaway series clipped
to the axis and marked, labels in words with units, the error panel with the real coverage
of the +/-2 sigma band.  Synthetic runs with known answers (no filter run needed)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from baroins_cli.align import Gap
from baroins_cli.report import plots_fuse as pf


def fake_run(truth=True, gap=(40.0, 60.0)):
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 100.0, 0.1)
    keep = ~((t > gap[0]) & (t < gap[1]))
    t = t[keep]
    h = 10 * np.sin(t / 15)
    err = rng.uniform(-1.0, 1.0, len(t))                # fused - truth: uniform on [-1, 1]
    free = h + 0.01 * t ** 4                            # runs away ...
    free[-5:] = -np.inf                                 # ... and overflows
    res = SimpleNamespace(
        t_s=t, alt_baro_m=h + rng.normal(0, 0.5, len(t)), alt_fused_m=h + err,
        alt_fused_std_m=np.full(len(t), 0.25), alt_filtered_m=h + err, alt_ins_free_m=free,
        alt_truth_m=h if truth else None, alt_ref_m=None, status=np.zeros(len(t), np.int16),
        model="paper", smoothed=True, state_names=("dh_ins", "dv_ins", "dh_baro", "dhdot_baro"),
        cov_columns=("P_dh_ins_m2", "P_dv_ins_m2ps2", "P_dh_baro_m2", "P_dhdot_baro_m2ps2"),
        gain_columns=("K_dh_ins", "K_dv_ins_per_s", "K_dh_baro", "K_dhdot_baro_per_s"))
    res.status[10] = 1                                  # Status.REJECTED
    return SimpleNamespace(result=res, inputs=SimpleNamespace(gaps=[Gap("imu", *gap)]),
                           summary={"datum": {"baro_to_amsl_m": None, "source": "none"}})


def test_broken_and_gap_spans():
    t = np.array([0.0, 1.0, 2.0, 10.0, 11.0])
    tb, yb = pf.broken(t, t * 2, [(2.0, 10.0)])
    assert list(tb[:3]) == [0, 1, 2] and tb[3] == 6.0 and np.isnan(yb[3]) and tb[4] == 10.0
    run = SimpleNamespace(inputs=SimpleNamespace(gaps=[Gap("baro", 1.5, 3.0)]))
    assert pf.gap_spans(run, t) == [(1.5, 10.0)]       # the alignment's gap and the hole merged


def test_altitude_figure_truthful():
    run = fake_run()
    fig = pf.altitude_figure(run.result, run)
    ax = fig.axes
    assert len(ax) == 4                                 # (a)-(c) and the error panel
    lo, hi = ax[0].get_ylim()
    assert -15 < lo < -10 and 10 < hi < 15              # the baro's scale, not the runaway's
    texts = [tx.get_text() for a in ax for tx in a.get_legend().get_texts()]
    off = [s for s in texts if "off scale" in s]
    first = run.result.t_s[np.argmax(run.result.alt_ins_free_m > hi)]
    far = run.result.alt_ins_free_m[np.isfinite(run.result.alt_ins_free_m)].max()
    assert off[0] == f"  off scale from t = {first:.0f} s (reaches {far:.3g} m, then overflows)"
    assert "logging gap (1)" in texts
    # the band's legend says how much of the error it really covers: |U(-1,1)| <= 0.5: 50 %
    e = run.result.alt_fused_m - run.result.alt_truth_m
    e = e - e.mean()
    cover = np.mean(np.abs(e) <= 0.5)
    ratio = 0.25 / np.sqrt(np.mean(e ** 2))            # sigma / RMS error: 0.25 / (1/sqrt 3)
    assert f"fused ± 2σ (covers {100 * cover:.1f} % of the error; σ = {ratio:.2g} × the RMS error)" in texts
    assert abs(ratio - 0.25 * np.sqrt(3)) < 0.03
    assert 0.4 < cover < 0.6
    assert "baro update rejected (1)" in texts
    # every line breaks in the gap: no segment joins a point before 40 s to one after 60 s
    for line in ax[0].get_lines() + ax[3].get_lines():
        x, y = (np.asarray(v, float) for v in line.get_data())
        if len(x) < 3:
            continue
        ok = np.isfinite(y)
        for i in range(len(x) - 1):
            if ok[i] and ok[i + 1]:
                assert not (x[i] <= 40.0 and x[i + 1] >= 60.0), line.get_label()
    # the gap is shaded on every time panel
    for a in (ax[0], ax[1], ax[3]):
        assert any(abs(p.get_x() - 40.0) < 1e-9 and abs(p.get_width() - 20.0) < 1e-9
                   for p in a.patches if hasattr(p, "get_x")), a.get_title()
    for a in ax:
        assert a.get_xlabel() == "time since boot (log clock), s"
        assert a.get_ylabel().endswith(", m")
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_target_on_another_datum_is_moved_and_said_so():
    """A truth relative to home beside a baro placed above sea level (PX4 SITL): moved by
    its mean offset onto the plotted datum, and the legend says by how much."""
    run = fake_run()
    run.summary["datum"] = {"baro_to_amsl_m": 488.0, "source": "GPS"}
    fig = pf.altitude_figure(run.result, run)
    texts = [tx.get_text() for tx in fig.axes[1].get_legend().get_texts()]
    off = float(np.mean(run.result.alt_truth_m - (run.result.alt_fused_m + 488.0)))
    assert f"truth shifted {-off:+.1f} m to this datum" in texts
    lo, hi = fig.axes[1].get_ylim()
    assert 470 < lo < hi < 505                      # the AMSL datum's scale, not 0 .. 500
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_no_target_no_error_panel_and_words_for_states(tmp_path):
    run = fake_run(truth=False)
    fig = pf.altitude_figure(run.result, run)
    assert len(fig.axes) == 3
    labels = pf.covariance_labels(run.result) + pf.gain_labels(run.result)
    assert not any(lab.startswith(("P_", "K_")) for lab in labels)
    assert pf.covariance_labels(run.result)[1] == "variance of\nINS vertical-speed error, (m/s)²"
    assert pf.gain_labels(run.result)[1] == "gain on\nINS vertical-speed error,\n1/s"
