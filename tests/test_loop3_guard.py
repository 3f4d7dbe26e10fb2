"""The classic third-order loop restarts after logging gaps and at the output guard, as the
self-calibrating filter does (reproducers from `baroins simulate` output)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from baroins_cli.pipeline.fuse import fuse


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    from click.testing import CliRunner

    from baroins_cli.cli import cli

    d = tmp_path_factory.mktemp("loop3")
    r = CliRunner().invoke(cli, ["simulate", "-o", str(d / "sim.csv"), "--duration", "180",
                                  "--seed", "3"])
    assert r.exit_code == 0, r.output
    return d, pd.read_csv(d / "sim.csv"), pd.read_csv(d / "sim.truth.csv")


def _rms(res, truth):
    h = np.interp(res.t_s, truth.iloc[:, 0], truth["alt_m"])
    e = res.alt_fused_m - h
    return float(np.sqrt(np.nanmean((e - np.nanmean(e)) ** 2)))


def _write(d, name, df, truth):
    df.to_csv(d / f"{name}.csv", index=False)
    truth.to_csv(d / f"{name}.truth.csv", index=False)
    return d / f"{name}.csv"


def test_loop3_restarts_after_a_long_gap(flight):
    """60 s of every sensor missing: the loop took 350 km (RMS 5,440 m) integrating across
    it; restarted from the baro after the gap it stays near the baro (gap status there)."""
    d, df, truth = flight
    p = _write(d, "gap", df[(df.time_s < 60) | (df.time_s > 120)], truth)
    base = fuse(str(d / "sim.csv"), overrides={"filter": {"model": "loop3"}}).result
    res = fuse(str(p), overrides={"filter": {"model": "loop3"}}).result
    assert np.nanmax(np.abs(res.alt_fused_m - res.alt_baro_m)) < 20.0
    rms_b = float(np.sqrt(np.nanmean((res.alt_baro_m - np.interp(res.t_s, truth.iloc[:, 0],
                                      truth["alt_m"])) ** 2)))
    assert _rms(res, truth) < 1.5 * max(_rms(base, truth), rms_b)
    k = int(np.searchsorted(res.t_s, 120.0))
    assert res.status[k] == 3 and (res.status[:k] != 3).all()   # Status.GAP at the restart


def test_loop3_guard_restarts_where_the_imu_goes_wrong(flight):
    """20 s of the accelerometer 3 m/s^2 off: the loop leaves the baro by metres; the guard
    restarts it from the baro there (status reanchored) and says so."""
    d, df, truth = flight
    bad = df.copy()
    m = (bad.time_s > 80) & (bad.time_s < 100)
    bad.loc[m, "acc_z_mps2"] += 3.0
    p = _write(d, "bad", bad, truth)
    run = fuse(str(p), overrides={"filter": {"model": "loop3"}})
    res = run.result
    assert (res.status == 2).any()        # Status.REANCHORED
    w = " ".join(getattr(res.track, "guard", ()))
    assert "restarts from the baro" in w
    after = res.t_s > 120
    assert np.nanmax(np.abs(res.alt_fused_m[after] - res.alt_baro_m[after])) < 10.0


def test_loop3_on_a_board_at_rest_never_breaks_the_guard(real_logs):
    """A real board at rest whose IMU is far noisier than loop3's fixed gains assume: the
    loop left the baro for 57 s at a time after eight rounds of restarts (the model sweep of
    benchmarks/model_sweep.py); what it cannot follow is now the baro's, and it says so."""
    import sys
    from pathlib import Path

    log = real_logs / "realtruth" / "ap_bench_stationary_51.BIN"
    if not log.exists():
        pytest.skip("realtruth/ap_bench_stationary_51.BIN not in the dev set")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import model_sweep

    row = model_sweep.check(str(log), "loop3", False)
    assert row["outcome"] == "ok", row["departures"]
    run = fuse(str(log), overrides={"filter": {"model": "loop3"}})
    assert any("could not follow the baro" in w for w in run.result.track.guard)
