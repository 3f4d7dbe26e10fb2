"""fuse on every dev-set real log (MANIFEST.md): it runs where the log is usable, refuses the
no-baro log with exit 3, and on the SITL logs with SIM truth it scores fused, filtered, baro
and the onboard EKF against the truth."""
import importlib.util
import json

import numpy as np
import pytest

from baroins_cli.errors import InputError
from baroins_cli.pipeline.fuse import fuse, run_fuse

USABLE = [
    "bin/ap_copter33dev_2014_pxf_gpsflight_218.BIN",
    "bin/ap_copter344rc1_pixhawk_nkf1_log0036.bin",
    "bin/ap_copter367_chibios_dualbaro_log0041.bin",
    "bin/damaged_sitl_copter463_junkblocks_00000001.BIN",
    "bin/sitl_copter47dev_simtruth_climb9m_00000009.BIN",
    "bin/sitl_plane47dev_simtruth_climb70m_00000012.BIN",
    "tlog/sitl_quadplane310dev_vtol.tlog",
    "tlog/damaged_ardusub410_crcbug_2023-04-18.tlog",
    "csv/px4_ecl_replay_iris_gps.csv",
    "ulg/px4_cubeorange_vtol_sample_log_small.ulg",
    "ulg/px4_sitl_groundtruth_sample_logging_tagged.ulg",
]
SIM_TRUTH = ["bin/sitl_copter47dev_simtruth_climb9m_00000009.BIN",
             "bin/sitl_plane47dev_simtruth_climb70m_00000012.BIN",
             "bin/damaged_sitl_copter463_junkblocks_00000001.BIN"]
# SITL: SIM_BARO_RND = 0.2 (uniform +-0.2 m: std 0.115 m), no drift
SITL_CFG = {"baro_error": {"sigma2_m2": 0.01, "white_noise_std_m": 0.115}}


def _need_reader(rel):
    mod = {"bin": "dataflash", "tlog": "mavlink", "csv": "csv", "ulg": "ulog"}[rel.split("/")[0]]
    if importlib.util.find_spec(f"baroins_cli.io.{mod}") is None:
        pytest.skip(f"reader baroins_cli.io.{mod} not on this branch yet")


@pytest.mark.parametrize("rel", USABLE)
def test_fuse_runs_on_every_usable_log(real_logs, rel, tmp_path):
    _need_reader(rel)
    s = run_fuse(real_logs / rel, _cfg(), tmp_path, plots=False)
    c = s["counts"]
    assert c["updates"] > 10 and c["baro_samples"] >= c["updates"]
    assert s["input"]["sha256"] and s["input"]["format"] in ("dataflash", "tlog", "csv", "ulog")
    import pandas as pd
    fused = pd.read_csv(tmp_path / "fused.csv")
    assert np.isfinite(fused.alt_fused_m).all() and np.isfinite(fused.alt_fused_std_m).all()
    assert (fused.alt_fused_std_m > 0).all()
    # the fused altitude stays with the baro (no divergence), within a few baro-error sigmas
    assert np.nanmax(np.abs(fused.alt_fused_m - fused.alt_baro_m)) < 30.0
    json.dumps(s)


def test_no_baro_log_is_refused_with_exit_3(real_logs):
    _need_reader("bin/x")
    with pytest.raises(InputError, match="no barometer"):
        fuse(real_logs / "bin/ap_plane312beta_2014_pxf_nobaro_329.BIN")
    assert InputError.exit_code == 3


def test_logging_gap_is_counted(real_logs):
    _need_reader("bin/x")
    s = fuse(real_logs / "bin/ap_copter367_chibios_dualbaro_log0041.bin").summary
    assert s["counts"]["gaps"] >= 1


def _cfg():
    from baroins_cli.config import load_config
    return load_config(None)


@pytest.mark.parametrize("rel", SIM_TRUTH)
def test_sitl_scores_against_sim_truth(real_logs, rel):
    _need_reader(rel)
    # default config: the scores are there, for all four series
    s = fuse(real_logs / rel).summary
    sc = s["scores"]
    assert sc["against"] == "truth"
    for k in ("fused", "filtered", "baro", "onboard"):
        assert sc["rms_m"][k] is not None and np.isfinite(sc["rms_m"][k]), k
    assert sc["rms_m"]["baro"] == pytest.approx(0.115, rel=0.2)   # SIM_BARO_RND = 0.2
    # no config: the self-calibrated model beats the baro by half and rivals the EKF
    a = sc["rms_m"]
    assert a["fused"] < 0.5 * a["baro"], a
    assert a["filtered"] < 0.6 * a["baro"], a
    if "damaged" not in rel:  # (that one sits on the ground, where the EKF's error is ~0)
        assert a["fused"] < 1.8 * a["onboard"] + 0.01, a
    # with the baro's error model SITL simulates given (the rest identified): below the baro
    b = fuse(real_logs / rel, overrides=SITL_CFG, model="paper+bias").summary["scores"]["rms_m"]
    assert b["fused"] < 0.9 * b["baro"], b
    assert b["filtered"] < 0.9 * b["baro"], b
