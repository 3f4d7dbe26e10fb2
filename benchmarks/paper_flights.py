"""Self-calibrated fuse on the paper's aircraft (the simulator's ``paper`` profile with its own
defaults: IMU 100 Hz, attitude 25 Hz, baro 10 Hz with sigma 10 m and 10 m white noise, GPS 1 Hz
with 5 m noise and a random walk), no config, against the same filter and smoother given the
true model (sim/presets.true_config) and against the baro.

    python benchmarks/paper_flights.py [--seeds 12]

Flights of 900, 1800 and 3600 s in turn (seed 0, 1, 2, ...).  Goals (docs/benchmarks.md, as for the
unkind presets): filter RMS <= 1.15x and smoother RMS <= 1.20x the true-parameter ones, below the
baro.  Prints a line per flight and a summary; writes benchmarks/results/paper_flights.json.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DURATIONS_S = (900.0, 1800.0, 3600.0)


def one(seed: int) -> dict:
    from baroins_cli.sim.simulator import simulate
    from benchmarks.unkind_presets import compare

    dur = DURATIONS_S[seed % len(DURATIONS_S)]
    return {"seed": seed, "duration_s": dur, **compare(simulate("paper", dur, seed=seed))}


def main(argv=None):
    from benchmarks.unkind_presets import line, report

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    a = ap.parse_args(argv)
    rows = []
    for s in range(a.seeds):
        r = one(s)
        rows.append(r)
        print(f"seed {s:3d} {r['duration_s']:6.0f} s: {line(r)}", flush=True)
    report(rows, "paper_flights.json")


if __name__ == "__main__":
    main()
