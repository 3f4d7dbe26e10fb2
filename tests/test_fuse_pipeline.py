"""fuse's library API, output files and CLI (docs/pipeline.md, docs/design.md outputs)."""
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.pipeline.fuse import fuse, run_fuse
from fuse_truth import config_for, make_flight

FUSED = ["time_s", "alt_fused_m", "alt_fused_std_m", "alt_filtered_m", "alt_filtered_std_m",
         "vz_fused_mps", "alt_baro_m", "alt_ins_free_m", "innovation_m", "nis"]
SUMMARY_KEYS = {"baroins_version", "input", "model", "smooth", "parameters", "counts",
                "consistency", "steady_state", "scores", "timing_s"}


@pytest.fixture(scope="module")
def flight():
    return make_flight("copter", 200.0, seed=11)


def test_api_contract_and_summary_schema(flight):
    from baroins_cli import fuse as api_fuse

    run = api_fuse(flight.inputs, config_for("copter"))
    s = run.summary
    assert SUMMARY_KEYS <= set(s)
    assert s["model"] == "paper" and s["smooth"] is True
    assert set(s["input"]) >= {"path", "format", "sha256", "sources", "damage"}
    c = s["counts"]
    for k in ("imu_samples", "baro_samples", "updates", "rejected_outliers",
              "skipped_ground_effect", "gaps"):
        assert isinstance(c[k], int), k
    assert c["imu_samples"] == len(flight.inputs.t_s)
    assert c["updates"] + c["rejected_outliers"] == c["baro_samples"] - 1
    k = s["consistency"]
    assert k["nis_95_band"][0] < 1 < k["nis_95_band"][1]
    assert set(s["steady_state"]["gains"]) == {"dh_ins", "dv_ins", "dh_baro", "dhdot_baro"}
    assert s["steady_state"]["settling_time_s"] >= 0
    sc = s["scores"]
    assert sc["against"] == "truth"
    assert set(sc["rms_m"]) == {"fused", "filtered", "baro", "onboard", "ins_free"}
    assert sc["rms_m"]["fused"] < sc["rms_m"]["baro"]
    assert sc["rms_m"]["onboard"] is None
    json.dumps(s.to_dict())  # typed sections; to_dict() is summary.json, JSON-able as is
    # options override the config
    r2 = fuse(flight.inputs, config_for("copter"), model="paper+bias", smooth=False)
    assert r2.summary["model"] == "paper+bias" and r2.summary["smooth"] is False
    assert r2.summary["parameters"]["filter"]["model"] == "paper+bias"
    np.testing.assert_array_equal(r2.result.alt_fused_m, r2.result.alt_filtered_m)


def test_scores_remove_a_datum_offset(flight):
    inp = flight.inputs
    shifted = replace(inp, truth=replace(inp.truth, alt_m=inp.truth.alt_m + 123.0))
    a = fuse(inp, config_for("copter")).summary["scores"]
    b = fuse(shifted, config_for("copter")).summary["scores"]
    # target - fused (the sign of datum.baro_to_amsl_m: add it to the fused altitude)
    assert b["datum_offset_m"] == pytest.approx(a["datum_offset_m"] + 123.0, abs=1e-6)
    for k in ("fused", "filtered", "baro"):
        assert b["rms_m"][k] == pytest.approx(a["rms_m"][k], rel=1e-6)


def test_run_fuse_writes_the_design_outputs(flight, tmp_path):
    out = tmp_path / "new" / "out"
    s = run_fuse(flight.inputs, config_for("copter"), out, compare=True)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["fused.csv", "covariance.csv", "gains.csv", "summary.json",
                            "calibrated.toml", "altitude.png", "covariance.png", "gains.png",
                            "compare.png"])
    assert json.loads((out / "summary.json").read_text()) == s
    assert set(s["timing_s"]) >= {"read", "filter", "write", "total"}
    fused = pd.read_csv(out / "fused.csv")
    assert list(fused.columns) == FUSED + ["alt_truth_m", "status"]
    assert set(fused.status) <= {"ok", "rejected", "reanchored", "gap"}
    assert len(fused) == len(flight.inputs.t_baro_s)   # one row per baro sample
    np.testing.assert_allclose(fused.time_s, flight.inputs.t_baro_s)
    assert np.isnan(fused.innovation_m[0]) and np.isfinite(fused.innovation_m[1:]).all()
    cov = pd.read_csv(out / "covariance.csv")
    assert list(cov.columns) == ["time_s", "P_dh_ins_m2", "P_dv_ins_m2ps2", "P_dh_baro_m2",
                                 "P_dhdot_baro_m2ps2"]
    assert (cov.iloc[:, 1:] > 0).all().all()
    gains = pd.read_csv(out / "gains.csv")
    assert list(gains.columns) == ["time_s", "K_dh_ins", "K_dv_ins_per_s", "K_dh_baro",
                                   "K_dhdot_baro_per_s"]
    assert gains.K_dh_ins.iloc[-1] == pytest.approx(s["steady_state"]["gains"]["dh_ins"])
    assert set(s["compare"]) == {"paper", "paper+bias", "loop3"}
    assert s["compare"]["paper"]["rms_m"]["fused"] < s["compare"]["loop3"]["rms_m"]["fused"]


def test_output_rate_and_parquet(flight, tmp_path):
    cfg = config_for("copter", output_rate_hz=2.0)
    s = run_fuse(flight.inputs, cfg, tmp_path, plots=False, fmt="parquet")
    df = pd.read_parquet(tmp_path / "fused.parquet")
    assert list(df.columns)[:10] == FUSED
    assert np.allclose(np.diff(df.time_s), 0.5)
    assert (tmp_path / "covariance.parquet").exists() and (tmp_path / "gains.parquet").exists()
    assert s["counts"]["baro_samples"] == len(flight.inputs.t_baro_s)


def test_a_failed_run_leaves_no_files(flight, tmp_path, monkeypatch):
    from baroins_cli.report import plots_fuse

    def boom(*a, **k):
        raise RuntimeError("disk full")
    monkeypatch.setattr(plots_fuse, "gains", boom)
    with pytest.raises(RuntimeError):
        run_fuse(flight.inputs, config_for("copter"), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_parquet_without_pyarrow_is_a_clear_usage_error(flight, tmp_path, monkeypatch):
    from baroins_cli.errors import UsageError

    monkeypatch.setitem(sys.modules, "pyarrow", None)
    with pytest.raises(UsageError, match="pyarrow"):
        run_fuse(flight.inputs, config_for("copter"), tmp_path, fmt="parquet")
    assert list(tmp_path.iterdir()) == []


def test_external_ins_altitude_is_corrected_by_the_estimated_error(flight):
    """AlignedInputs with ins_alt_m (CSV): same answer as integrating the specific force."""
    from baroins_cli.core.fusion import run_filter
    from baroins_cli.estimate.feedback import filter_model as _fm
    from baroins_cli.pipeline.settings import fuse_settings

    def filter_model(cfg):
        return _fm(fuse_settings(cfg))

    inp = flight.inputs
    cfg = config_for("copter")
    a = run_filter(filter_model(cfg), inp.t_s, inp.t_baro_s, inp.alt_baro_m,
                   f_down_mps2=inp.f_down_mps2)
    # an external INS: the same mechanisation from the first baro sample, on the IMU clock
    from baroins_cli.core.ins import free_inertial
    h, v = free_inertial(inp.t_s, inp.f_down_mps2, inp.alt_baro_m[0], 0.0, inp.lat_deg)
    ext = type(inp)(**{**inp.__dict__, "f_down_mps2": None, "ins_alt_m": h + 7.0, "ins_vz_mps": v})
    r = fuse(ext, cfg, smooth=False).result
    # gravity feedback differs slightly (external INS is not corrected inside), so not 1e-9
    assert np.sqrt(np.mean((r.alt_filtered_m - a.Xf[:, 0]) ** 2)) < 0.05
    # the free INS column is the external INS, on the baro's datum at the first epoch
    ext_h = np.interp(r.t_s, inp.t_s, h + 7.0)
    np.testing.assert_allclose(r.alt_ins_free_m, ext_h - ext_h[0] + r.alt_baro_m[0], atol=1e-9)


def test_cli_errors_and_help(tmp_path):
    runner = CliRunner()
    r = runner.invoke(cli, ["fuse", "--help"])
    assert r.exit_code == 0 and "baroins fuse flight.bin -o out/" in r.output
    bad = tmp_path / "bad.toml"
    bad.write_text("[filter]\nmodle = 'paper'\n")
    r = runner.invoke(cli, ["fuse", str(tmp_path / "nolog.bin"), "-c", str(bad), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "filter.model" in r.output
    r = runner.invoke(cli, ["fuse", str(tmp_path / "nolog.bin"), "-o", str(tmp_path / "o")])
    assert r.exit_code == 3
    assert r.output.strip() == f"Error: log file {tmp_path / 'nolog.bin'} does not exist; give the path of a flight log"
    r = runner.invoke(cli, ["fuse", "x.bin"])
    assert r.exit_code == 2 and "-o" in r.output


def _write_csv(flight, path):
    inp = flight.inputs
    df = pd.DataFrame({"time_s": inp.t_s, "acc_down_mps2": inp.f_down_mps2})
    b = pd.DataFrame({"time_s": inp.t_baro_s + 1e-4, "baro_alt_m": inp.alt_baro_m,
                      "ref_alt_m": np.interp(inp.t_baro_s, flight.t_s, flight.alt_true_m)})
    df = pd.concat([df, b]).sort_values("time_s", kind="stable")
    df.to_csv(path, index=False)


def test_cli_end_to_end_on_a_csv(flight, tmp_path):
    pytest.importorskip("baroins_cli.io.csv")
    log = tmp_path / "f.csv"
    _write_csv(flight, log)
    out = tmp_path / "o"
    r = CliRunner().invoke(cli, ["fuse", str(log), "-o", str(out), "--no-plots", "--model",
                                 "paper+bias", "--no-smooth", "--start", "20", "--end", "150"])
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    assert s["model"] == "paper+bias" and s["smooth"] is False
    assert s["input"]["format"] == "csv" and len(s["input"]["sha256"]) == 64
    assert s["scores"]["against"] == "reference"
    fused = pd.read_csv(out / "fused.csv")
    assert fused.time_s.min() >= 20 and fused.time_s.max() <= 150
    assert "alt_ref_m" in fused.columns and not list(out.glob("*.png"))
    # fused beats the baro against the reference
    assert s["scores"]["rms_m"]["fused"] < s["scores"]["rms_m"]["baro"]
