"""The reference's reported vertical accuracy (docs/formats.md): read from logs (DataFlash GPA.VAcc,
MAVLink GPS_RAW_INT.v_acc, ULog epv, CSV ref_alt_std_m), carried through alignment, and used
by fit to gate reference samples and to weight each one's noise.

Known answers: the real logs' own fields (checked by hand against the files: VAcc 0.75-0.98 m
on the Pixhawk copter, 0.3 m constant in SITL, epv 1.79-3.07 m on the PX4 SITL ULog), and
seeded simulations whose reference noise and reported accuracy are set here.
"""
import io

import numpy as np
import pandas as pd
import pytest

from baroins_cli.estimate.statespace import ACC_GATE, gate_reference

from conftest import real_logs_dir


def _real(rel):
    d = real_logs_dir()          # the one lookup of the dev set (tests/conftest.py)
    if d is None or not (d / rel).exists():
        pytest.skip(f"dev-set log {rel} not available")
    return d / rel


def test_dataflash_gpa_vacc_reaches_the_aligned_inputs():
    from baroins_cli.align import align
    from baroins_cli.io import read_log

    fs = read_log(_real("bin/ap_copter344rc1_pixhawk_nkf1_log0036.bin"))
    ref = fs.get("ref")
    assert ref.has("alt_std_m")
    v = ref.column("alt_std_m")
    assert np.isfinite(v).all() and 0.74 < v.min() and v.max() < 0.99   # GPA.VAcc, m (C: /100)
    ai = align(fs, need=("imu", "baro", "ref"))
    assert ai.ref_std_m is not None and len(ai.ref_std_m) == len(ai.t_ref_s)
    assert np.nanmedian(ai.ref_std_m) == pytest.approx(np.median(v), rel=0.05)


def test_sitl_dataflash_reports_its_constant_accuracy():
    from baroins_cli.io import read_log

    fs = read_log(_real("truth/sitl_copter410dev_mission_196s_climb48m_land.bin"))
    v = fs.get("ref").column("alt_std_m")
    assert np.allclose(v, 0.3)


def test_old_dataflash_without_gpa_has_no_accuracy():
    from baroins_cli.align import align
    from baroins_cli.io import read_log

    fs = read_log(_real("bin/ap_copter33dev_2014_pxf_gpsflight_218.BIN"))
    assert not fs.get("ref").has("alt_std_m")
    assert align(fs, need=("imu", "baro", "ref")).ref_std_m is None


def test_ulog_epv_is_read_in_metres():
    from baroins_cli.io import read_log

    fs = read_log(_real("ulg/px4_sitl_groundtruth_sample_logging_tagged.ulg"))
    v = fs.get("ref").column("alt_std_m")
    assert 1.78 < np.nanmin(v) and np.nanmax(v) < 3.08


def test_tlog_without_v_acc_reports_none():
    from baroins_cli.io import read_log

    fs = read_log(_real("tlog/sitl_quadplane310dev_vtol.tlog"))
    assert not fs.get("ref").has("alt_std_m")      # MAVLink 1 GPS_RAW_INT: no v_acc


def test_csv_ref_alt_std_m_column_is_optional_and_carried():
    from baroins_cli.align import align
    from baroins_cli.io.csv import read_csv

    t = np.arange(0, 60, 0.1)
    rows = {"time_s": t, "acc_down_mps2": np.full(len(t), -9.80665),
            "baro_alt_m": np.zeros(len(t)), "ref_alt_m": np.zeros(len(t)),
            "ref_alt_std_m": np.where(t < 30, 0.5, 1.5)}
    buf = io.StringIO()
    pd.DataFrame(rows).to_csv(buf, index=False)
    fs = read_csv(io.BytesIO(buf.getvalue().encode()))
    ai = align(fs, need=("imu", "baro", "ref"))
    assert np.array_equal(ai.ref_std_m, np.where(ai.t_ref_s < 30, 0.5, 1.5))
    del rows["ref_alt_std_m"]                     # DESIGN's columns alone stay valid
    buf = io.StringIO()
    pd.DataFrame(rows).to_csv(buf, index=False)
    ai = align(read_csv(io.BytesIO(buf.getvalue().encode())), need=("imu", "baro", "ref"))
    assert ai.ref_std_m is None


def test_gate_drops_samples_reporting_degraded_accuracy_and_counts_them():
    rng = np.random.default_rng(1)
    t = np.arange(2000) * 0.2
    z = 0.3 * rng.standard_normal(len(t))
    acc = np.full(len(t), 0.5)
    bad = np.array([10, 11, 12, 500, 1500])
    acc[bad] = ACC_GATE * 0.5 * 1.2                 # 20 % beyond the gate
    acc[700] = np.nan                               # a sample without a report: kept, weight 1
    acc[800] = 2.0 * 0.5                            # within the gate: kept, weight 4
    g = gate_reference(t, z, acc)
    assert g.n_dropped_accuracy == len(bad) and g.n_dropped == len(bad)
    assert len(g.t_s) == len(t) - len(bad)
    assert g.std_median_m == 0.5
    w = g.weights
    assert w[np.searchsorted(g.t_s, t[800])] == pytest.approx(4.0)
    assert w[np.searchsorted(g.t_s, t[700])] == 1.0
    assert np.count_nonzero(w != 1.0) == 1
    assert gate_reference(t, z).weights is None     # no accuracy: no weights, nothing dropped


def _hetero_flight(seed):
    """A 20-min simulated copter whose GPS noise is 0.3 m for two thirds of the samples and
    0.6 m for the rest (blocks of 60 s), with a receiver reporting 1.5x its true std, and 1 %
    of the samples reporting 4x the median with 3 m of noise (degraded fixes)."""
    from baroins_cli.sim.simulator import simulate

    r = simulate("copter", 1200.0, seed=seed, baro_rate_hz=10.0, gps_rate_hz=5.0,
                 gps_noise_m=0.3, gps_rw_m_per_sqrt_s=0.0)
    ref = r.series.get("ref")
    t = ref.t_s
    true_alt = ref.column("alt_m") - r.truth.ref_error_m
    rng = np.random.default_rng(100 + seed)
    std = np.where((t // 60) % 3 == 2, 0.6, 0.3)
    deg = rng.random(len(t)) < 0.01
    noise = std * rng.standard_normal(len(t))
    noise[deg] = 3.0 * rng.standard_normal(deg.sum())
    rep = 1.5 * std
    rep[deg] = 4.0 * 0.45
    df = ref.data.copy()
    df["alt_m"] = true_alt + noise
    df["alt_std_m"] = rep
    ref.data = df
    return r, int(deg.sum())


def test_fit_weights_reference_samples_by_reported_accuracy():
    """The reference's white noise comes out at the median reported accuracy scaled by the
    likelihood (truth 0.3 m where the receiver says 0.45 m: factor 0.667), the degraded
    samples are dropped and counted, and the baro's own white noise (0.5 m) is unbiased."""
    from baroins_cli.pipeline.fit import fit

    r, n_deg = _hetero_flight(5)
    run = fit(r.series, method="mle")
    ss = run.ss
    assert ss.gate.n_dropped_accuracy == n_deg and n_deg > 0
    assert ss.gate.std_median_m == pytest.approx(0.45)
    rw = ss.estimates["ref_white_std_m"]
    assert rw.value == pytest.approx(0.3, rel=0.04)
    assert rw.ci95[0] <= 0.3 <= rw.ci95[1]
    assert "median reported vertical accuracy 0.45 m" in rw.note
    w = ss.estimates["white_noise_std_m"]
    assert w.value == pytest.approx(0.5, rel=0.02) and w.ci95[0] <= 0.5 <= w.ci95[1]
    assert any("reported vertical accuracy is worse than" in x for x in ss.warnings)
    d = run.to_json()
    assert d["reference"]["n_dropped_accuracy"] == n_deg
    assert d["reference"]["reported_accuracy_median_m"] == pytest.approx(0.45)
