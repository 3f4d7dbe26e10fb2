"""A flight whose IMU disagrees with its baro for the whole flight: a stationary IMU (a board
lying level: gravity along body z, 0.02 m/s^2 of noise, 400 Hz) under a simulated hour-long
copter flight's baro, attitude and GPS.  Goal (docs/benchmarks.md): fused no worse than the
baro against the GPS (1.05x + 1 cm), with the warning that the INS cannot be used.

    python benchmarks/stationary_imu.py [--duration 3600] [--seed 7]

Prints one line; writes stationary_imu.json into the results folder.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
G = 9.80665


def run(duration_s: float, seed: int) -> dict:
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.sim.simulator import simulate

    res = simulate("copter", duration_s, seed=seed, imu_rate_hz=400.0)
    imu = res.series.get("imu")
    rng = np.random.default_rng(seed)
    n = len(imu.data)
    for c, v in (("acc_x_mps2", 0.0), ("acc_y_mps2", 0.0), ("acc_z_mps2", -G)):
        imu.data[c] = v + 0.02 * rng.standard_normal(n)
    for c in ("gyr_x_radps", "gyr_y_radps", "gyr_z_radps"):
        if c in imu.data:
            imu.data[c] = 0.001 * rng.standard_normal(n)
    t0 = time.time()
    r = fuse(res.series)
    el = time.time() - t0
    x = r.result
    ok = np.isfinite(x.alt_ref_m)

    def sd(y):
        e = (y - x.alt_ref_m)[ok]
        return float(np.std(e))

    s = r.summary
    return dict(duration_s=duration_s, seed=seed, fused_vs_gps_m=sd(x.alt_fused_m),
                baro_vs_gps_m=sd(x.alt_baro_m), ratio=sd(x.alt_fused_m) / sd(x.alt_baro_m),
                goal_m=1.05 * sd(x.alt_baro_m) + 0.01, mode=s["mode"],
                warning=[w for w in s["warnings"] if "inertial data" in w], fuse_s=el)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "stationary_imu.json"))
    a = ap.parse_args(argv)
    d = run(a.duration, a.seed)
    print(f"stationary IMU under a {d['duration_s']:.0f}-s flight: fused {d['fused_vs_gps_m']:.3f} m, "
          f"baro {d['baro_vs_gps_m']:.3f} m against the GPS ({d['ratio']:.3f}x; goal <= "
          f"{d['goal_m']:.3f} m); mode {d['mode']}; warning: {bool(d['warning'])}; fuse "
          f"{d['fuse_s']:.0f} s")
    Path(a.out).write_text(json.dumps(d, indent=1))
    return 0 if d["fused_vs_gps_m"] <= d["goal_m"] and d["warning"] else 1


if __name__ == "__main__":
    sys.exit(main())
