"""fuse on the project's simulator (baroins_cli.sim: full 3-D attitude, body-frame IMU with
bias, ISA baro), in memory (no file format in the way), against its truth.  The simulator's
accelerometer is biased by default, so the bias model is the one expected to shine."""
import numpy as np
import pytest

sim = pytest.importorskip("baroins_cli.sim.simulator")

from baroins_cli.pipeline.fuse import fuse  # noqa: E402

CASES = [("copter", 300.0, None, 0.6), ("paper", 1200.0, "configs/paper.toml", 0.15)]


def rms(e):
    return float(np.sqrt(np.nanmean(np.asarray(e) ** 2)))


@pytest.mark.parametrize("prof,dur,cfg,limit", CASES)
@pytest.mark.parametrize("seed", [0, 1])
def test_against_the_project_simulator(prof, dur, cfg, limit, seed):
    from pathlib import Path

    if cfg is not None:
        cfg = Path(__file__).resolve().parents[1] / cfg
    res = sim.simulate(prof, dur, seed=seed)
    out = {}
    for m in ("paper", "paper+bias", "loop3"):
        run = fuse(res.series, cfg, model=m)
        r = run.result
        h = np.interp(r.t_s, res.truth.t_imu_s, res.truth.alt_imu_m)
        out[m] = dict(baro=rms(r.alt_baro_m - h), filt=rms(r.alt_filtered_m - h),
                      fused=rms(r.alt_fused_m - h), nis=run.summary["consistency"]["mean_nis"],
                      scores=run.summary["scores"])
    b = out["paper+bias"]
    assert b["fused"] < limit * b["baro"], out
    assert b["fused"] < b["filt"] < b["baro"], out
    assert b["fused"] < out["paper"]["fused"] and b["filt"] < out["paper"]["filt"], out
    assert out["paper"]["fused"] < out["loop3"]["fused"], out
    assert 0.9 < b["nis"] < 1.1, out
    sc = b["scores"]
    assert sc["against"] == "truth"
    assert sc["rms_m"]["fused"] <= b["fused"] + 1e-9   # datum-removed RMS is never larger
