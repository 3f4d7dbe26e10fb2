"""A log whose IMU disagrees with its baro for the whole flight (a stationary IMU under a
flight's baro, attitude and GPS): the likelihood cannot use the INS, so fuse gives the baro-only
smoother, says so, and is no worse than the baro against the GPS (1.05x + 1 cm).  On main
before this, A went to its upper bound and the fused altitude was 12x the baro's error."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from baroins_cli.pipeline.fuse import fuse

G = 9.80665


@pytest.fixture(scope="module")
def stationary(tmp_path_factory):
    from click.testing import CliRunner

    from baroins_cli.cli import cli

    d = tmp_path_factory.mktemp("still")
    r = CliRunner().invoke(cli, ["simulate", "-o", str(d / "sim.csv"), "--duration", "900",
                                 "--seed", "11", "--imu-rate", "400"])
    assert r.exit_code == 0, r.output
    df = pd.read_csv(d / "sim.csv")
    rng = np.random.default_rng(11)
    imu = df["acc_x_mps2"].notna()
    n = int(imu.sum())
    # a board lying still, level: gravity along body z, a little sensor noise
    df.loc[imu, "acc_x_mps2"] = 0.02 * rng.standard_normal(n)
    df.loc[imu, "acc_y_mps2"] = 0.02 * rng.standard_normal(n)
    df.loc[imu, "acc_z_mps2"] = -G + 0.02 * rng.standard_normal(n)
    for c in ("gyr_x_radps", "gyr_y_radps", "gyr_z_radps"):
        if c in df:
            df.loc[imu, c] = 0.001 * rng.standard_normal(n)
    df.to_csv(d / "still.csv", index=False)
    return d / "still.csv"


def test_stationary_imu_under_a_flight_gives_the_baro_only_smoother(stationary):
    run = fuse(str(stationary))
    r = run.result
    ok = np.isfinite(r.alt_ref_m)
    assert ok.sum() > 1000

    def rms(y):
        e = (y - r.alt_ref_m)[ok]
        return float(np.sqrt(np.mean((e - e.mean()) ** 2)))

    assert rms(r.alt_fused_m) <= 1.05 * rms(r.alt_baro_m) + 0.01
    assert run.summary["mode"] == "baro-only"
    assert any("inertial data cannot be used" in w for w in run.summary["warnings"])
