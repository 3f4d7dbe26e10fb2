"""Coverage of fuse's self-calibration (docs/benchmarks.md): on simulated flights, known truth, how
often each identified parameter's 95 % interval holds the true value, and the mean relative
error, over seeds.  No config (as a user starts).

    python benchmarks/calibration_coverage.py [--seeds 20] [--cases copter30,aircraft2h]

Cases (the simulator's own truth; fixed seeds 0..N-1):
  copter30   the copter profile, 30 min, IMU 200 Hz, baro 20 Hz, GPS 5 Hz (sigma 2 m, beta 0.04,
             omega 0.17, white 0.5 m; accelerometer white 0.05 m/s^2/sqrt(Hz): A = 2.5e-3)
  aircraft2h the paper profile, 2 h, IMU 50 Hz, baro 10 Hz (the paper's baro: sigma 10 m,
             beta 0.04, omega 0.17, white 10 m; A = 2.5e-7)
A's truth is the accelerometer's white PSD; the effective A of the logged samples is larger
where the attitude is logged coarsely (it is reported, its coverage is not a goal for it).
Beside each baro parameter, the oracle (benchmarks/fit_coverage.oracle: the exact MLE of the
simulator's own baro error over the whole log), whose misses are the seeds' realisations.
Prints one table; writes benchmarks/results/calibration_coverage.json.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

CASES = {
    "copter30": dict(profile="copter", duration_s=1800.0, imu_rate_hz=200.0, baro_rate_hz=20.0,
                     att_rate_hz=50.0),
    "aircraft2h": dict(profile="paper", duration_s=7200.0, imu_rate_hz=50.0, baro_rate_hz=10.0,
                       att_rate_hz=10.0),
}
KEYS = {"baro_error.sigma2_m2": lambda p: p.baro_sigma_m ** 2,
        "baro_error.beta_per_s": lambda p: p.baro_beta_per_s,
        "baro_error.omega_rad_per_s": lambda p: p.baro_omega_rad_per_s,
        "baro_error.white_noise_std_m": lambda p: p.baro_white_m,
        "accelerometer.psd_m2_per_s3": lambda p: p.acc_noise_density ** 2}


def one(case: str, seed: int) -> dict:
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.sim.simulator import SimParams, simulate

    kw = dict(CASES[case])
    prof = kw.pop("profile")
    res = simulate(prof, kw.pop("duration_s"), seed=seed, **kw)
    t0 = time.perf_counter()
    run = fuse(res.series)
    dt = time.perf_counter() - t0
    cal = run.summary["calibration"]["parameters"]
    out = {"seed": seed, "fuse_s": dt, "params": {}}
    for k, f in KEYS.items():
        e = cal.get(k)
        if e is None:
            continue
        tv = f(res.params)
        ci = e["ci95"]
        out["params"][k] = {"true": tv, "value": e["value"], "ci95": ci, "source": e["source"],
                            "hit": bool(ci is not None and ci[0] <= tv <= ci[1])}
    sc = run.summary["scores"]["rms_m"]
    out["rms_fused_m"], out["rms_baro_m"] = sc["fused"], sc["baro"]
    u, c = run.summary["uncertainty"], run.summary["consistency"]
    out["rms_error_over_rms_std"] = u["rms_error_over_rms_std"]
    out["rms_error_m"], out["predicted_rms_error_m"] = u["rms_error_m"], u["predicted_rms_error_m"]
    out["mean_nis"], out["nis_95_band"] = c["mean_nis"], c["nis_95_band"]
    out["z_log"] = {k: _z(v) for k, v in out["params"].items()}
    # the exact MLE of the simulator's own baro error over the whole log: where it misses too,
    # the miss is the seed's realisation (fuse identifies sigma2, beta, omega on a subset)
    from benchmarks.fit_coverage import oracle
    out["oracle"] = {f"baro_error.{k}": v for k, v in oracle(res).items()}
    return out


def _z(v: dict) -> float | None:
    """(log estimate - log truth) / the interval's sd in log units: N(0, 1) for honest
    intervals (the spread of these says more than a count of 20)."""
    lo, hi = v["ci95"] or (None, None)
    if not lo or not hi or hi <= lo or v["value"] <= 0:
        return None
    sd = (math.log(hi) - math.log(lo)) / 3.92
    return (math.log(v["value"]) - math.log(v["true"])) / sd if sd > 0 else None


def main(argv=None):
    from benchmarks.fit_coverage import seed_arguments

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    seed_arguments(ap, 20, CASES)
    ap.add_argument("--out", default="calibration_coverage.json", help="file in benchmarks/results")
    a = ap.parse_args(argv)
    results = {}
    for case in a.cases.split(","):
        rows = []
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            r = one(case, seed)
            rows.append(r)
            print(f"{case} seed {seed}: fused {r['rms_fused_m']:.3f} m, baro {r['rms_baro_m']:.3f} m, "
                  f"{r['fuse_s']:.1f} s; " + ", ".join(
                      f"{k.split('.')[1]} {v['value']:.3g}{'' if v['hit'] else ' (miss)'}"
                      for k, v in r["params"].items()), flush=True)
        results[case] = rows
        print(f"\n{case}: {a.seeds} seeds")
        print(f"  {'parameter':32s} {'true':>10s} {'mean rel err':>13s} {'CI holds truth':>15s}")
        for k in KEYS:
            v = [r["params"][k] for r in rows if k in r["params"]]
            if not v:
                continue
            rel = np.mean([(x["value"] - x["true"]) / x["true"] for x in v])
            hits = sum(x["hit"] for x in v)
            zs = [r["z_log"][k] for r in rows if r["z_log"].get(k) is not None]
            ov = [r["oracle"][k] for r in rows if k in r.get("oracle", {})]
            orc = (f"   oracle {sum(x['hit'] for x in ov)}/{len(ov)}, z sd "
                   f"{np.std([_z(x) for x in ov]):.2f}" if ov else "")
            print(f"  {k:32s} {v[0]['true']:10.3g} {100 * rel:+12.1f}% {hits:7d}/{len(v)}"
                  f"   z mean {np.mean(zs):+.2f} sd {np.std(zs):.2f}{orc}")
        ratio = [r["rms_error_over_rms_std"] for r in rows]
        inb = sum(r["nis_95_band"][0] <= r["mean_nis"] <= r["nis_95_band"][1] for r in rows)
        pooled = math.sqrt(sum(r["rms_error_m"] ** 2 for r in rows)
                           / sum(r["predicted_rms_error_m"] ** 2 for r in rows))
        print(f"  RMS error / RMS std: {min(ratio):.2f}-{max(ratio):.2f} per flight (median "
              f"{np.median(ratio):.2f}, pooled over the flights {pooled:.2f}); mean NIS in its 95 % band on {inb}/{len(rows)} "
              f"(mean NIS {min(r['mean_nis'] for r in rows):.4f}-"
              f"{max(r['mean_nis'] for r in rows):.4f})")
        print()
    out = REPO / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / a.out if not a.out.startswith("/") else Path(a.out)).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
