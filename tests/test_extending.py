"""docs/EXTENDING.md's claims, executed: a new log format and a new filter model are one
table entry each; a new physics coefficient is one row of the parameter table plus its term;
a new model on a new state layout is a model entry and its PSD's row.  Everything else
(detection, read_log, --input-format's aliases, batch discovery, simulate's writer, fuse's
model dispatch, the engine's layout, the identification, the outputs) follows the tables.

The new format here is a toy, "tagged CSV" (``.tcsv``): a first line ``#BAROINS-TCSV`` then
the canonical CSV; its module is this file.  The new model is ``paper+bias-causal``: the
5-state model, never smoothed (a fixed-gain flag would be the other use of the table).  The
coefficient and the state-layout model are the code blocks of docs/EXTENDING.md marked
``<!-- extending: NAME -->``, read from the file and executed here.
"""
from __future__ import annotations

import dataclasses
import io
import math
import re
from pathlib import Path

import numpy as np
import pytest

from baroins_cli.core import models
from baroins_cli.estimate import params
from baroins_cli.io import formats

DOC = Path(__file__).resolve().parents[1] / "docs" / "EXTENDING.md"

MAGIC = b"#BAROINS-TCSV\n"


# --- the new format's module (what io/tcsv.py and sim/writers/tcsv.py would hold) ---------
def looks_tcsv(head: bytes) -> bool:
    return head.startswith(MAGIC)


def read_tcsv(source, options=None):
    from baroins_cli.io.common import read_head
    from baroins_cli.io.csv import read_csv

    data = source.read() if hasattr(source, "read") else open(source, "rb").read()
    assert read_head(io.BytesIO(data), len(MAGIC)) == MAGIC
    fs = read_csv(io.BytesIO(data[len(MAGIC):]), options)
    fs.format = "tcsv"
    return fs


def tcsv_bytes(result) -> bytes:
    from baroins_cli.io.csv import write_csv

    buf = io.BytesIO()
    write_csv(result.series, buf)
    return MAGIC + buf.getvalue()


@pytest.fixture
def with_tcsv(monkeypatch):
    """The one entry in io/formats.py's table (before CSV: CSV is what is left)."""
    entry = formats.LogFormat("tcsv", "tagged CSV", "tagged .tcsv", (".tcsv",), ("tagged",),
                              looks_tcsv, f"{__name__}:read_tcsv",
                              sim_bytes=f"{__name__}:tcsv_bytes")
    monkeypatch.setattr(formats, "FORMATS", formats.FORMATS[:-1] + (entry,) + formats.FORMATS[-1:])
    monkeypatch.setattr(formats, "NAMES", formats.NAMES + ("tcsv",))
    return entry


def test_a_new_format_is_one_table_entry(with_tcsv, tmp_path):
    from baroins_cli.batch.discovery import discover_logs
    from baroins_cli.io import detect_format, normalize_format, read_log
    from baroins_cli.sim import simulate, write_sim

    r = simulate("copter", duration_s=80.0, seed=1)
    log = tmp_path / "flight.tcsv"
    written = write_sim(r, log)                               # simulate's writer
    assert written[0] == log and log.read_bytes().startswith(MAGIC)
    assert detect_format(str(log)) == "tcsv"                  # detection
    assert normalize_format("tagged") == "tcsv"               # read_log(fmt=...) aliases
    fs = read_log(str(log))                                   # the reader
    assert fs.format == "tcsv" and len(fs.get("baro").t_s) > 100
    (tmp_path / "other.txt").write_text("not a log")
    names = [e.name for e in discover_logs([tmp_path])]       # batch discovery
    assert any("flight.tcsv" in n for n in names) and not any("other" in n for n in names)
    assert ".tcsv" in formats.extension_list()                # messages and help texts


@pytest.fixture
def with_causal_model(monkeypatch):
    """The one entry in core/models.py's table."""
    spec = models.ModelSpec("paper+bias-causal", "paper+bias, never smoothed", with_bias=True,
                            smoothable=False)
    monkeypatch.setattr(models, "MODELS", models.MODELS + (spec,))
    monkeypatch.setattr(models, "NAMES", models.NAMES + (spec.name,))
    monkeypatch.setitem(models._BY_NAME, spec.name, spec)
    # config.py and --model's click.Choice take the names when they are imported; an entry
    # written into core/models.py is there by then -- here it comes later, so tell them
    from baroins_cli import config
    monkeypatch.setitem(config.RANGES, "filter.model", models.NAMES)
    return spec


def test_a_new_model_is_one_table_entry(with_causal_model):
    from baroins_cli.config import load_config
    from baroins_cli.pipeline.fuse import fuse

    cfg = load_config()
    run = fuse("sample_logs/copter_short.bin", cfg, model="paper+bias-causal")
    assert run.result.model == "paper+bias-causal"
    assert not run.result.smoothed                     # the table's smoothable, not a name test
    assert run.result.state_names == models.BIAS_STATES
    assert np.isfinite(run.result.alt_fused_m).mean() > 0.9


# --- the walk-throughs whose code is docs/EXTENDING.md's ------------------------------------
def doc_block(name: str) -> dict:
    """Execute the code block of docs/EXTENDING.md marked ``<!-- extending: name -->`` with
    the tables' vocabulary in scope; returns what it defines."""
    m = re.search(r"<!-- extending: " + re.escape(name) + r" -->\s*```python\n(.*?)```",
                  DOC.read_text(encoding="utf-8"), re.S)
    assert m, f"docs/EXTENDING.md has no block {name!r}"
    ns = {k: getattr(params, k) for k in ("Param", "Term", "linear_term", "NEUTRAL", "DEFAULT",
                                          "REFERENCE", "BIAS_STATE", "LIKELIHOOD_RATIO")}

    ns.update(ModelSpec=models.ModelSpec, Walk=models.Walk, np=np)
    exec(compile(m.group(1), f"{DOC}:{name}", "exec"), ns)
    return ns


def _add_rows(monkeypatch, *rows):
    """The parameter table with ``rows`` added (what a row written into PARAMS gives)."""
    for k, v in params.derived(params.PARAMS + rows).items():
        monkeypatch.setattr(params, k, v)


def _flight_with_reference(duration_s, seed, drift_mps=0.0):
    """A simulated copter flight (tests/fuse_truth.py) with a 5 Hz reference of 0.8 m white
    noise and, on the baro, a drift of ``drift_mps``."""
    from fuse_truth import make_flight

    fl = make_flight("copter", duration_s, seed=seed)
    inp = fl.inputs
    rng = np.random.default_rng(seed + 100)
    t_ref = np.arange(inp.t_s[0], inp.t_s[-1], 0.2)
    alt_ref = np.interp(t_ref, fl.t_s, fl.alt_true_m) + 0.8 * rng.standard_normal(len(t_ref))
    baro = inp.alt_baro_m + drift_mps * (inp.t_baro_s - inp.t_baro_s[0])
    return dataclasses.replace(inp, alt_baro_m=baro, t_ref_s=t_ref, alt_ref_m=alt_ref)


def _rms(e) -> float:
    return float(np.sqrt(np.nanmean(np.asarray(e) ** 2)))


def test_a_new_physics_coefficient_is_one_table_row_plus_its_term(monkeypatch):
    """A baro drift of 12 mm/s over 240 s (2.9 m), the config giving the true noise model:
    without the row the drift is in the fused altitude; with it, the likelihood identifies it
    (its interval holds the truth and excludes none) and the fused error is a third."""
    from fuse_truth import config_for

    from baroins_cli.pipeline.fuse import fuse_aligned
    from baroins_cli.report.fuse_summary import calibration_section

    inp = _flight_with_reference(240.0, seed=3, drift_mps=0.012)
    cfg = config_for("copter", model="paper+bias")
    before = fuse_aligned(inp, cfg)
    assert "baro_drift_m_per_s" not in before.calibration.estimates
    _add_rows(monkeypatch, doc_block("coefficient")["row"])
    after = fuse_aligned(inp, cfg)
    e = after.calibration.estimates["baro_drift_m_per_s"]
    assert e.source == "identified" and e.determined
    assert e.ci95[0] < 0.012 < e.ci95[1] and e.ci95[0] > 0.0
    assert abs(e.value - 0.012) < 0.003
    err_before = _rms(before.alt_fused_m - before.alt_truth_m)
    err_after = _rms(after.alt_fused_m - after.alt_truth_m)
    assert err_before > 1.2 and err_after < 0.4 * err_before
    # summary.json names it by its row (not a config key: not in calibrated.toml)
    sec = calibration_section(after.calibration, cfg)
    assert sec.parameters["baro_error.baro_drift_m_per_s"].source == "identified"
    assert "baro_error.baro_drift_m_per_s" not in sec.identified


def test_a_coefficient_whose_regressor_the_log_lacks_is_left_out(monkeypatch):
    """A term whose builder finds nothing in the log (returns None): the row is not
    identified and the outputs are those without it, bit for bit."""
    from fuse_truth import config_for

    from baroins_cli.pipeline.fuse import fuse_aligned

    row = doc_block("coefficient")["row"]
    absent = dataclasses.replace(row, term=params.linear_term(
        row.name, "thrust_norm", lambda src: None))
    inp = _flight_with_reference(80.0, seed=5)
    cfg = config_for("copter", model="paper+bias")
    before = fuse_aligned(inp, cfg)
    _add_rows(monkeypatch, absent)
    after = fuse_aligned(inp, cfg)
    assert row.name not in after.calibration.estimates
    np.testing.assert_array_equal(after.alt_fused_m, before.alt_fused_m)


def test_a_tested_coefficient_is_adopted_by_the_likelihood_ratio_only_where_the_log_earns_it(
        monkeypatch):
    """The heater row of docs/EXTENDING.md (adopt=LIKELIHOOD_RATIO, as the baro's physics
    rows): on a flight whose baro reads 1 m high while the heater is on it is adopted (its
    ratio beyond 3x chi2(1) 95 %, the estimate within 0.3 m of the truth, the fused error
    smaller than without the row; a 0.3-m offset hides in the simulated copter's correlated
    baro error: ratio 0.3); on the same flight without the offset it is not (held at
    0, the fused altitude that of the table without the row, bit for bit)."""
    from fuse_truth import config_for

    from baroins_cli.estimate import physics
    from baroins_cli.pipeline.fuse import fuse_aligned

    tested = doc_block("tested-coefficient")["tested"]
    cfg = config_for("copter", model="paper+bias")
    clean = _flight_with_reference(240.0, seed=3)
    on = np.floor(clean.t_baro_s / 20.0) % 2          # (the config's baro delay is 0)
    heated = dataclasses.replace(clean, alt_baro_m=clean.alt_baro_m + 1.0 * on)
    before = fuse_aligned(heated, cfg)
    plain = fuse_aligned(clean, cfg)
    _add_rows(monkeypatch, tested)
    assert physics.tested_rows() == [*physics.tested_rows()[:-1], "heater_m"]
    after = fuse_aligned(heated, cfg)
    e = after.calibration.estimates["heater_m"]
    v, ci, adopted, lr = after.calibration.physics["heater_m"]
    assert adopted and lr > 3 * 3.841 and "adopted: likelihood ratio" in e.note
    assert e.source == "identified" and abs(e.value - 1.0) < 0.3
    assert _rms(after.alt_fused_m - after.alt_truth_m) < _rms(before.alt_fused_m
                                                              - before.alt_truth_m)
    none = fuse_aligned(clean, cfg)
    e0 = none.calibration.estimates["heater_m"]
    assert e0.value == 0.0 and e0.source == physics.NOT_ADOPTED
    np.testing.assert_array_equal(none.alt_fused_m, plain.alt_fused_m)


@pytest.fixture
def with_drift_model(monkeypatch):
    """docs/EXTENDING.md's model on a new state layout, written into the tables."""
    ns = doc_block("model")
    spec = ns["spec"]
    monkeypatch.setattr(models, "MODELS", models.MODELS + (spec,))
    monkeypatch.setattr(models, "NAMES", models.NAMES + (spec.name,))
    monkeypatch.setitem(models._BY_NAME, spec.name, spec)
    for k, v in ns["unit"].items():
        monkeypatch.setitem(models.STATE_UNITS, k, v)
    _add_rows(monkeypatch, ns["row"])
    from baroins_cli import config
    monkeypatch.setitem(config.RANGES, "filter.model", models.NAMES)
    return spec


def _dense_loglik(ep, p, prior, spec):
    """A plain numpy Kalman filter of the engine's system on the model's states (Phi, Q of the
    5-state block by Van Loan on core/kalman.FilterModel's matrices, the walk's by hand; dense
    H with the walk on the baro): the innovation log-likelihood."""
    from baroins_cli.core.gauss_markov import GaussMarkov2
    from baroins_cli.core.kalman import FilterModel
    from baroins_cli.estimate.engine import initial
    from baroins_cli.estimate.layout import StateLayout

    base = FilterModel(name="paper+bias", baro=GaussMarkov2(p.sigma2_m2, p.beta_per_s,
                                                            p.omega_rad_per_s),
                       white_noise_std_m=p.white_noise_std_m,
                       accel_psd_m2_per_s3=p.accel_psd_m2_per_s3,
                       bias_psd_m2_per_s5=p.bias_psd_m2_per_s5)
    x, P = initial(ep, p, prior, StateLayout.of(spec), None)
    n = len(x)
    assert n == 6
    H = np.array([p.scale, 0.0, 0.0, 1.0, 0.0, 1.0])
    q = getattr(p, spec.walks[0].psd)
    ll = 0.0
    for k in range(len(ep)):
        if k:
            Phi, Q = np.eye(n), np.zeros((n, n))
            Phi[:5, :5], Q[:5, :5] = base.discretize(ep.dt_s[k])
            Q[5, 5] = q * ep.dt_s[k]
            x = Phi @ x
            x[0] += ep.dh_m[k]
            x[1] += ep.dv_mps[k]
            P = Phi @ P @ Phi.T + Q
            nu = ep.z_m[k] - (ep.pivot + p.scale * (x[0] - ep.pivot) + x[3] + x[5])
            S = H @ P @ H + p.white_noise_std_m ** 2
            ll += -0.5 * (math.log(2 * math.pi * S) + nu * nu / S)
            K = P @ H / S
            x = x + K * nu
            P = P - np.outer(K, K) * S
    return ll


def test_a_new_state_layout_is_a_model_entry_and_its_psd_row(with_drift_model):
    """The engine runs the 6-state layout: its likelihood equals a dense filter's of the same
    system; fuse writes the state's covariance and gain columns, smooths it, and identifies
    its PSD from the log."""
    from fuse_truth import config_for

    from baroins_cli.estimate import engine as E
    from baroins_cli.estimate.layout import StateLayout
    from baroins_cli.pipeline.fuse import fuse_aligned

    spec = with_drift_model
    layout = StateLayout.of(spec)
    assert layout.nx == 6 and layout.n_baro_walks == 1 and layout.states[-1] == "d_baro"
    rng = np.random.default_rng(2)
    m = 300
    t = np.cumsum(np.r_[0.0, 0.1 * (1 + 0.2 * rng.random(m - 1))])
    ep = E.Epochs(t_s=t, z_m=5.0 * np.sin(t / 7.0) + rng.normal(0, 0.3, m),
                  dt_s=np.diff(t, prepend=t[0]), dh_m=rng.normal(0, 0.01, m),
                  dv_mps=rng.normal(0, 0.05, m), q_extra=np.zeros((m, 3)), r_mult=np.ones(m),
                  v0_mps=0.3, v0_var=0.01, pivot_m=1.5)
    p = params.NoiseParams(accel_psd_m2_per_s3=0.02, bias_psd_m2_per_s5=1e-5, sigma2_m2=2.0,
                           beta_per_s=0.05, omega_rad_per_s=0.2, white_noise_std_m=0.4,
                           scale=1.04, baro_drift_psd_m2_per_s=3e-3)
    ours = E.loglik(ep, p, E.Prior(), layout, E.Policy())
    assert ours == pytest.approx(_dense_loglik(ep, p, E.Prior(), spec), rel=1e-9, abs=1e-7)
    # a different PSD is a different likelihood: the walk is in the pass
    assert E.loglik(ep, dataclasses.replace(p, baro_drift_psd_m2_per_s=3e-6), E.Prior(),
                    layout, E.Policy()) != pytest.approx(ours, rel=1e-6)
    inp = _flight_with_reference(80.0, seed=7)
    cfg = config_for("copter", model="paper+bias")
    r = fuse_aligned(inp, cfg, model=spec.name)
    assert r.state_names == spec.states and r.smoothed
    assert r.cov_columns[-1] == "P_d_baro_m2" and r.gain_columns[-1] == "K_d_baro"
    assert np.isfinite(r.P_diag).all() and np.isfinite(r.alt_fused_m).all()
    assert "baro_drift_psd_m2_per_s" in r.calibration.estimates
    # (fuse filters without the reference: a baro offset is then not observable, and the
    # model does no better than paper+bias; on a baro with no drift, no worse)
    r0 = fuse_aligned(inp, cfg, model="paper+bias")
    e, e0 = _rms(r.alt_fused_m - r.alt_truth_m), _rms(r0.alt_fused_m - r0.alt_truth_m)
    assert abs(e - e0) < 0.1 * e0 + 0.05
