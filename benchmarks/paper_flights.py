"""Self-calibrated fuse on the paper's aircraft (the simulator's ``paper`` profile with its own
defaults: IMU 100 Hz, attitude 25 Hz, baro 10 Hz with sigma 10 m and 10 m white noise, GPS 1 Hz
with 5 m noise and a random walk), no config, against the same filter and smoother given the
true model (sim/presets.true_config) and against the baro.

    python benchmarks/paper_flights.py [--seeds 12]

Flights of 900, 1800 and 3600 s in turn (seed 0, 1, 2, ...).  Goals (issue 11, as for the
unkind presets): filter RMS <= 1.15x and smoother RMS <= 1.20x the true-parameter ones, below the
baro.  Prints a line per flight and a summary; writes benchmarks/results/paper_flights.json.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DURATIONS_S = (900.0, 1800.0, 3600.0)


def rms(e) -> float:
    e = np.asarray(e, float)
    return float(np.sqrt(np.mean(e[np.isfinite(e)] ** 2)))


def one(seed: int) -> dict:
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.sim import presets
    from baroins_cli.sim.simulator import simulate

    dur = DURATIONS_S[seed % len(DURATIONS_S)]
    res = simulate("paper", dur, seed=seed)
    r = fuse(res.series)
    t = fuse(res.series, presets.true_config(res.params))
    h = np.interp(r.result.t_s, res.truth.t_imu_s, res.truth.alt_imu_m)
    out = {"seed": seed, "duration_s": dur,
           "filter_m": rms(r.result.alt_filtered_m - h), "smoother_m": rms(r.result.alt_fused_m - h),
           "true_filter_m": rms(t.result.alt_filtered_m - h),
           "true_smoother_m": rms(t.result.alt_fused_m - h), "baro_m": rms(r.result.alt_baro_m - h),
           "calibration": {k: v["value"] for k, v in
                           r.summary["calibration"]["parameters"].items()}}
    out["filter_ratio"] = out["filter_m"] / out["true_filter_m"]
    out["smoother_ratio"] = out["smoother_m"] / out["true_smoother_m"]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    a = ap.parse_args(argv)
    rows = []
    for s in range(a.seeds):
        r = one(s)
        rows.append(r)
        print(f"seed {s:3d} {r['duration_s']:6.0f} s: filter {r['filter_m']:.3f} "
              f"({r['filter_ratio']:.2f}x) smoother {r['smoother_m']:.3f} "
              f"({r['smoother_ratio']:.2f}x) baro {r['baro_m']:.3f}", flush=True)
    fr = [r["filter_ratio"] for r in rows]
    sr = [r["smoother_ratio"] for r in rows]
    print(f"\n{len(rows)} flights: filter within 1.15x on {sum(x <= 1.15 for x in fr)}, smoother "
          f"within 1.20x on {sum(x <= 1.20 for x in sr)}, below the baro on "
          f"{sum(r['smoother_m'] < r['baro_m'] for r in rows)}; worst {max(fr):.2f}x, {max(sr):.2f}x")
    out = REPO / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "paper_flights.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
