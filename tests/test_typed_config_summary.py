"""The config and fuse's summary are typed, frozen objects, built once.

- ``config.Config``: one frozen dataclass a section, validated where it is built; the
  schema (SCHEMA, RANGES) is derived from the dataclasses; read by attribute.
- ``report.fuse_summary.FuseSummary``: summary.json's sections; ``to_dict()`` is the file
  (key order = field order), ``from_json`` reads it back (batch does, for its rows).
"""
from __future__ import annotations

import dataclasses
import json

import pytest

from baroins_cli import config as C
from baroins_cli.errors import ConfigError


def test_config_is_typed_frozen_and_built_once():
    cfg = C.load_config("configs/paper.toml", {"filter": {"model": "loop3"}})
    assert isinstance(cfg.filter, C.Filter) and cfg.filter.model == "loop3"
    assert cfg.baro_error.sigma2_m2 == 100.0 and cfg.input.baro_instance is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.filter.model = "paper"
    with pytest.raises(TypeError):
        cfg["filter"]["model"] = "paper"         # the mapping view is read-only
    assert cfg["filter"]["model"] == "loop3"     # ... and reads as the old nested dict did
    assert C.resolve_config(cfg) is cfg          # validated once: passed on as it is
    assert ("filter", "model") in cfg.user_set and ("filter", "output_rate_hz") not in cfg.user_set
    m = cfg.merged({"filter": {"output_rate_hz": 5}})
    assert m.filter.output_rate_hz == 5.0 and ("filter", "output_rate_hz") in m.user_set
    assert cfg.filter.output_rate_hz == 0.0
    assert json.loads(json.dumps(cfg.to_dict()))["filter"]["model"] == "loop3"


def test_a_section_is_valid_by_construction():
    with pytest.raises(ConfigError, match=r"filter.max_gap_s = 0 is outside its valid range"):
        C.Filter(max_gap_s=0)
    with pytest.raises(ConfigError, match="filter.ground_effect_mode"):
        C.Filter(ground_effect_mode="sideways")


def test_the_schema_is_the_dataclasses():
    for sec, cls in C.SECTIONS.items():
        names = [f.name for f in dataclasses.fields(cls)]
        assert list(C.SCHEMA[sec]) == names
        default = cls()
        for k in names:
            assert C.SCHEMA[sec][k][1] == getattr(default, k)
    assert C.RANGES["filter.model"] == C.MODELS
    assert C.defaults() == C.Config().to_dict()


@pytest.fixture(scope="module")
def compare_run():
    from baroins_cli.pipeline.fuse import fuse

    return fuse("sample_logs/copter_short.bin", compare=True)


def test_summary_json_is_the_typed_summary(compare_run):
    from baroins_cli.report.fuse_report import summary_text
    from baroins_cli.report.fuse_summary import ABSENT, FuseSummary

    s = compare_run.summary
    assert isinstance(s, FuseSummary)
    d = json.loads(summary_text(s))
    assert list(d) == [f.name for f in dataclasses.fields(s) if getattr(s, f.name) is not ABSENT]
    assert list(d["counts"]) == [f.name for f in dataclasses.fields(s.counts)]
    assert s.scores.rms_m["fused"] == s["scores"]["rms_m"]["fused"] == d["scores"]["rms_m"]["fused"]
    assert set(d["compare"]) == {"paper", "paper+bias", "loop3"} and "loop3_gains" not in d
    back = FuseSummary.from_json(d)
    assert type(back.compare["loop3"]).__name__ == "CompareRow"
    assert json.loads(summary_text(back)) == d           # read back: the same file
    # the optimiser's figures: one record, written into calibration's table (not nested)
    cal = s.calibration
    assert list(d["calibration"]) == ["mode", "identified", "parameters",
                                      *(f.name for f in dataclasses.fields(cal.optimiser))]
    assert cal["log_likelihood"] == cal.optimiser.log_likelihood == d["calibration"]["log_likelihood"]
    assert back.calibration.optimiser.epochs == cal.optimiser.epochs > 0


def test_an_inline_section_stands_in_its_parents_table():
    from baroins_cli.report.fuse_summary import ABSENT, Calibration, Optimiser

    opt = Optimiser(log_likelihood=-1.5, epochs=10, decimation=1, reference_samples=3,
                    evaluations=7, converged=True, message="")
    c = Calibration(mode="auto", identified=[], parameters={}, optimiser=opt)
    d = c.to_dict()
    assert list(d) == ["mode", "identified", "parameters", "log_likelihood", "epochs",
                       "decimation", "reference_samples", "evaluations", "converged", "message"]
    assert list(c) == list(d) and c["evaluations"] == 7 and "optimiser" not in c
    assert Calibration.from_json(d).optimiser.to_dict() == opt.to_dict()
    bare = Calibration.from_json({"mode": "off", "identified": [], "parameters": {}})
    assert bare.optimiser is ABSENT and list(bare.to_dict()) == ["mode", "identified", "parameters"]


def test_batch_rows_read_the_typed_sections_and_tolerate_gaps(compare_run):
    from baroins_cli.batch.summary import numbers_from_result
    from baroins_cli.report.fuse_report import summary_text

    d = json.loads(summary_text(compare_run.summary))
    row = numbers_from_result({"fuse": d, "fit": None})
    assert row["rms_fused_m"] == d["scores"]["rms_m"]["fused"]
    assert row["updates"] == d["counts"]["updates"] and row["format"] == "dataflash"
    for broken in ({}, {"scores": None, "counts": {"updates": 3}}, {"scores": "junk"}, None):
        r = numbers_from_result({"fuse": broken})
        assert r["rms_fused_m"] is None and r["rejected_share"] is None


# ------------------------------------------------------------------------------ fit's result
@pytest.fixture(scope="module", params=["mle", "acf"])
def fit_doc(request, tmp_path_factory):
    """(run, the dict run_fit returned, the TOML it wrote) for each method, with both."""
    from baroins_cli.pipeline.fit import fit, run_fit
    from test_fit_pipeline import synthetic

    ai, _ = synthetic(duration_s=600.0, ref_gap=None, seed=5)
    out = tmp_path_factory.mktemp("fit") / "fit.toml"
    d = run_fit(ai, None, out, method=request.param, both=True)
    return fit(ai, None, method=request.param, both=True), d, out.read_text()


def test_fit_result_is_a_typed_frozen_summary_whose_dict_is_the_json(fit_doc):
    from baroins_cli.report.fit_summary import (ABSENT, FitSummary, GaussMarkovInfo,
                                                MleFitSummary, fit_summary_from_json)

    run, d, toml_text = fit_doc
    s = run.summary()
    mle = d["settings"]["method"] == "mle"
    assert isinstance(s, MleFitSummary if mle else FitSummary)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.warnings = []
    # to_dict() is the document run_fit returned (its outputs aside), key for key in order
    assert json.dumps(s.to_dict()) == json.dumps({k: v for k, v in d.items() if k != "outputs"})
    assert list(d) == [f.name for f in dataclasses.fields(s) if f.name != "outputs"] + ["outputs"]
    assert s.outputs is ABSENT and "damage" not in d["input"]      # arrays given: no reader
    back = fit_summary_from_json(json.loads(json.dumps(d)))
    assert type(back) is type(s)
    assert json.dumps(back.to_dict()) == json.dumps(d)               # read back: the same file
    assert isinstance(back.other_method, GaussMarkovInfo)
    assert back.other_method.method == ("acf" if mle else "mle")
    assert back.settings.both is True and back.input.sources["baro"] == "sim baro"
    if mle:
        assert type(back.parameters["sigma2_m2"]).__name__ == "FitParam"
        assert back.parameters["sigma2_m2"].value == d["parameters"]["sigma2_m2"]["value"]
        assert back.likelihood.n_epochs == d["likelihood"]["n_epochs"] > 0
    else:
        assert back.model_order.first.order == 1 and back.model_order.second.order == 2
        assert back.baro_error.sigma2_m2 == d["baro_error"]["sigma2_m2"]
        assert back.error_series.n_segments == d["error_series"]["n_segments"] >= 1
    # the TOML is written from the summary: its sections are the document's config
    assert run.to_toml(s) == run.to_toml() == toml_text
    import tomllib
    assert tomllib.loads(toml_text) == d["config"]


def test_batch_rows_read_the_fit_written_config_by_attribute(fit_doc):
    from baroins_cli.batch.summary import numbers_from_result

    _, d, _ = fit_doc
    row = numbers_from_result({"fuse": None, "fit": d})
    be = d["config"].get("baro_error", {})
    for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m"):
        assert row[f"fit_{k}"] == be.get(k)
    assert row["fit_sigma2_m2"] is not None
    assert row["fit_psd_m2_per_s3"] == d["config"].get("accelerometer", {}).get("psd_m2_per_s3")
    for broken in ({"config": "junk"}, {"config": {"baro_error": None}}, {"method": "mle"},
                   {"config": {"baro_error": {"sigma2_m2": "x"}}}):
        r = numbers_from_result({"fuse": None, "fit": broken})
        assert r["fit_sigma2_m2"] is None and r["fit_psd_m2_per_s3"] is None
