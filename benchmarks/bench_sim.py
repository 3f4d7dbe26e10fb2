"""Simulator speed: an hour at 400 Hz IMU, simulated and written (DataFlash, ULog).

    python benchmarks/bench_sim.py [--duration S] [--imu-rate HZ] [--out DIR]

Prints wall-clock seconds per stage; writes into a temporary folder unless --out is given.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--imu-rate", type=float, default=400.0)
    ap.add_argument("--baro-rate", type=float, default=50.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    from baroins_cli.sim import simulate, write_sim

    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_sim_"))
    for profile in ("paper", "copter"):
        t0, c0 = time.perf_counter(), time.process_time()
        r = simulate(profile, duration_s=a.duration, seed=0, imu_rate_hz=a.imu_rate,
                     baro_rate_hz=a.baro_rate)
        t1, c1 = time.perf_counter(), time.process_time()
        print(f"{profile}: simulate {a.duration:g} s at IMU {a.imu_rate:g} Hz, baro "
              f"{a.baro_rate:g} Hz: {t1 - t0:.2f} s wall, {c1 - c0:.2f} s CPU "
              f"({len(r.series.get('imu'))} IMU samples)")
        for ext in ("bin", "ulg"):
            t1, c1 = time.perf_counter(), time.process_time()
            paths = write_sim(r, out / f"{profile}.{ext}")
            t2, c2 = time.perf_counter(), time.process_time()
            print(f"  write .{ext} (+ truth csv): {t2 - t1:.2f} s wall, {c2 - c1:.2f} s CPU, "
                  f"{paths[0].stat().st_size / 1e6:.1f} MB")
    r = simulate("copter", duration_s=120.0, seed=0)
    t1 = time.perf_counter()
    paths = write_sim(r, out / "copter.tlog")
    print(f"copter 120 s .tlog (per-message pymavlink): {time.perf_counter() - t1:.2f} s, "
          f"{paths[0].stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
