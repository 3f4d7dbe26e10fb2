"""Honest uncertainty on simulated flights (no config, the simulator's truth): after the
self-calibration the reported std is what the error really is (RMS error / RMS predicted std
within 0.7-1.4, both mean-removed: summary.json ``uncertainty``) and the mean NIS is inside its
95 % band (``consistency``).  The paper's aircraft error over half an hour has few independent
slow samples, so one flight's ratio scatters (0.54-1.2 over four seeds); it is pooled over four."""
from __future__ import annotations

import math

import pytest

from baroins_cli.pipeline.fuse import fuse
from baroins_cli.sim.simulator import simulate


def _run(profile, duration_s, seed, **kw):
    res = simulate(profile, duration_s, seed=seed, **kw)
    run = fuse(res.series)
    return run.summary["uncertainty"], run.summary["consistency"], run.summary["scores"]["rms_m"]


@pytest.mark.parametrize("profile, kw", [
    ("copter", dict(imu_rate_hz=200.0, baro_rate_hz=20.0, att_rate_hz=50.0)),
    ("plane", {}),
    ("quadplane", {}),
])
def test_std_honest_and_nis_in_band(profile, kw):
    u, c, sc = _run(profile, 600.0, 0, **kw)
    assert u["against"] == "truth"
    assert 0.7 <= u["rms_error_over_rms_std"] <= 1.4, u
    lo, hi = c["nis_95_band"]
    assert lo <= c["mean_nis"] <= hi, c
    assert sc["fused"] < sc["baro"]


def test_paper_aircraft_pooled_over_seeds():
    err2 = pred2 = 0.0
    for seed in range(4):
        u, c, _ = _run("paper", 1800.0, seed, imu_rate_hz=50.0, baro_rate_hz=10.0,
                       att_rate_hz=10.0)
        err2 += u["rms_error_m"] ** 2
        pred2 += u["predicted_rms_error_m"] ** 2
        lo, hi = c["nis_95_band"]
        assert lo <= c["mean_nis"] <= hi, (seed, c)
    assert 0.7 <= math.sqrt(err2 / pred2) <= 1.4
