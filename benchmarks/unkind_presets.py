"""Self-calibrated fuse on the simulator's unkind flights (docs/benchmarks.md): no config,
against the same filter and smoother given the true baro model and the logged samples'
effective accelerometer PSD (sim/presets.true_noise), and against the baro.

    python benchmarks/unkind_presets.py [--seeds 4] [--duration 300] [--presets a,b] [--baros uav,sitl]

Goals (docs/benchmarks.md): filter RMS <= 1.15x, smoother <= 1.20x the true-parameter ones (+1 cm),
never worse than the baro.  Prints one line per flight and a summary; writes
benchmarks/results/unkind_presets.json.  Seeds are fixed (0..N-1 plus 100 x the preset index).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def rms(e) -> float:
    e = np.asarray(e, float)
    return float(np.sqrt(np.mean(e[np.isfinite(e)] ** 2)))


def compare(res) -> dict:
    """A simulated flight fused with no config and with its true model (presets.true_config):
    RMS of the filter, the smoother and the baro against the truth, and the goals."""
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.sim import presets

    r = fuse(res.series).result
    t = fuse(res.series, presets.true_config(res.params)).result
    h = np.interp(r.t_s, res.truth.t_imu_s, res.truth.alt_imu_m)
    out = {"filter_m": rms(r.alt_filtered_m - h), "smoother_m": rms(r.alt_fused_m - h),
           "true_filter_m": rms(t.alt_filtered_m - h), "true_smoother_m": rms(t.alt_fused_m - h),
           "baro_m": rms(r.alt_baro_m - h)}
    out["filter_ok"] = out["filter_m"] <= 1.15 * out["true_filter_m"] + 0.01
    out["smoother_ok"] = out["smoother_m"] <= 1.20 * out["true_smoother_m"] + 0.01
    out["below_baro"] = out["smoother_m"] < out["baro_m"]
    return out


def line(r: dict) -> str:
    """One flight's figures against the true-parameter filter and smoother."""
    return (f"filter {r['filter_m']:.3f} (true {r['true_filter_m']:.3f}, "
            f"{r['filter_m'] / r['true_filter_m']:.2f}x) smoother {r['smoother_m']:.3f} (true "
            f"{r['true_smoother_m']:.3f}, {r['smoother_m'] / r['true_smoother_m']:.2f}x) baro "
            f"{r['baro_m']:.3f}" + ("" if r["filter_ok"] and r["smoother_ok"] and r["below_baro"]
                                    else "  <--"))


def summary(rows: list) -> str:
    return (f"{len(rows)} flights: filter within 1.15x on {sum(r['filter_ok'] for r in rows)}, "
            f"smoother within 1.20x on {sum(r['smoother_ok'] for r in rows)}, below the baro on "
            f"{sum(r['below_baro'] for r in rows)}; worst filter ratio "
            f"{max(r['filter_m'] / r['true_filter_m'] for r in rows):.2f}, worst smoother ratio "
            f"{max(r['smoother_m'] / r['true_smoother_m'] for r in rows):.2f}")


def one(name: str, baro: str, seed: int, duration_s: float) -> dict:
    from baroins_cli.sim import presets

    res = presets.flight(name, seed=seed, duration_s=duration_s, baro=baro)
    return {"preset": name, "baro": baro, "seed": seed, **compare(res)}


def main(argv=None):
    from baroins_cli.sim import presets

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--presets", default=",".join(presets.PRESETS))
    ap.add_argument("--baros", default="uav,sitl")
    a = ap.parse_args(argv)
    rows = []
    for i, name in enumerate(a.presets.split(",")):
        for baro in a.baros.split(","):
            for s in range(a.seeds):
                r = one(name, baro, 100 * i + s, a.duration)
                rows.append(r)
                print(f"{name:15s} {baro:4s} seed {r['seed']:3d}: {line(r)}", flush=True)
    report(rows, "unkind_presets.json")


def report(rows: list, name: str) -> None:
    """Print the summary line; write the rows to benchmarks/results/<name>."""
    print("\n" + summary(rows))
    out = REPO / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / name).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
