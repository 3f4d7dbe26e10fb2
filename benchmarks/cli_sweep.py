"""Random flights end to end through the command line, as a user runs them: ``baroins simulate``
(a random profile, log format, sensor rates, baro error model, accelerometer noise, IMU logging
mode and vibration) -> ``baroins fuse`` with no config -> ``baroins fit --json``, each in its own
process.  Checks what holds for every log: exit 0, no warning of damage on our own logs, no NaN
where there is a baro sample, fused closer to the truth than the baro, and how often fit's 95 %
intervals hold the simulated sigma2, beta, omega and white noise.

    python benchmarks/cli_sweep.py [--seed 3] [--flights 14] [--workdir /tmp/baroins_sweep]

Found the simulator's heading jump at standstill (a 262 rad/s yaw-rate spike our reader dropped
as damage).  Prints a line per flight and a summary; writes benchmarks/results/cli_sweep.json.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
BIN = Path(sys.executable).parent / "baroins"
DURATION_S = {"copter": (90, 600), "plane": (300, 1200), "quadplane": (300, 900),
              "paper": (900, 3600)}
FIT_KEYS = ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m")


#: simulate's flat keyword -> its command-line option
OPTION = {"profile": "--profile", "seed": "--seed", "duration_s": "--duration",
          "imu_rate_hz": "--imu-rate", "att_rate_hz": "--att-rate", "baro_rate_hz": "--baro-rate",
          "baro_sigma_m": "--baro-sigma", "baro_white_m": "--baro-white",
          "baro_beta_per_s": "--baro-beta", "baro_omega_rad_per_s": "--baro-omega",
          "acc_noise_density": "--acc-noise-density", "imu_mode": "--imu-mode",
          "vib_rms_mps2": "--vib-rms"}


def draw(rng) -> tuple[str, dict]:
    """A log format and the flat simulate keywords of one random flight."""
    prof = str(rng.choice(["copter", "plane", "quadplane", "paper", "copter"]))
    fmt = str(rng.choice(["bin", "tlog", "ulg", "csv"]))
    lo, hi = DURATION_S[prof]
    kw = {"profile": prof, "seed": int(rng.integers(1000, 9999)),
          "duration_s": round(float(rng.uniform(lo, hi)))}
    if prof != "paper":           # the paper's aircraft keeps its own sensors
        kw.update({"imu_rate_hz": int(rng.choice([25, 50, 100, 200, 400])),
                   "att_rate_hz": int(rng.choice([10, 25, 50])),
                   "baro_rate_hz": int(rng.choice([5, 10, 20, 50])),
                   "baro_sigma_m": round(float(rng.uniform(0.1, 4)), 2),
                   "baro_white_m": round(float(rng.uniform(0.05, 1.0)), 2),
                   "baro_beta_per_s": round(float(rng.uniform(0.005, 0.2)), 3),
                   "baro_omega_rad_per_s": round(float(rng.uniform(0.0, 0.5)), 3),
                   "acc_noise_density": round(float(10 ** rng.uniform(-2.5, -0.8)), 4)})
        if rng.random() < 0.5:
            kw.update({"imu_mode": str(rng.choice(["instant", "average"])),
                       "vib_rms_mps2": round(float(rng.uniform(0, 4)), 1)})
    return fmt, kw


def truth_of(kw: dict) -> dict:
    """The baro model the simulator draws for ``kw`` (its profile's defaults filled in)."""
    from baroins_cli.sim.simulator import default_params

    b = default_params(**kw).baro
    return {"sigma2_m2": b.sigma_m ** 2, "beta_per_s": b.beta_per_s,
            "omega_rad_per_s": b.omega_rad_per_s, "white_noise_std_m": b.white_m}


def one(i: int, rng, work: Path) -> dict:
    import pandas as pd

    fmt, kw = draw(rng)
    log = work / f"flight{i}.{fmt}"
    out = work / f"out{i}"
    args = [str(x) for k, v in kw.items() for x in (OPTION[k], v)]
    row = {"flight": i, "format": fmt, "options": " ".join(args)}
    sim = subprocess.run([str(BIN), "simulate", "-o", str(log)] + args, capture_output=True,
                         text=True)
    if sim.returncode:
        return {**row, "simulate_rc": sim.returncode, "error": sim.stderr.strip()[-300:]}
    shutil.rmtree(out, ignore_errors=True)
    fu = subprocess.run([str(BIN), "fuse", str(log), "-o", str(out), "--no-plots"],
                        capture_output=True, text=True)
    row["fuse_rc"] = fu.returncode
    row["warnings"] = [ln for ln in fu.stderr.splitlines() if ln.startswith("warning")]
    if fu.returncode == 0:
        f = pd.read_csv(out / "fused.csv")
        tr = pd.read_csv(log.with_suffix(".truth.csv"))
        h = np.interp(f["time_s"], tr["time_s"], tr["alt_m"])
        has_baro = np.isfinite(f["alt_baro_m"].to_numpy())
        ef = (f["alt_fused_m"] - h).to_numpy()[has_baro]
        eb = (f["alt_baro_m"] - h).to_numpy()[has_baro]
        row["nan_fused"] = int(np.count_nonzero(~np.isfinite(ef)))
        row["fused_m"] = float(np.nanstd(ef))
        row["baro_m"] = float(np.nanstd(eb))
    fi = subprocess.run([str(BIN), "fit", str(log), "--json", "-q"], capture_output=True,
                        text=True)
    row["fit_rc"] = fi.returncode
    if fi.returncode == 0:
        par = json.loads(fi.stdout)["parameters"]
        row["fit"] = {}
        for k, tv in truth_of(kw).items():
            e = par.get(k)
            if e and e.get("determined") and e.get("ci95"):
                row["fit"][k] = {"value": e["value"], "true": tv,
                                 "hit": bool(e["ci95"][0] <= tv <= e["ci95"][1])}
    for p in (log, log.with_suffix(".truth.csv")):
        p.unlink(missing_ok=True)
    shutil.rmtree(out, ignore_errors=True)
    return row


def bad(r: dict) -> bool:
    return (r.get("simulate_rc", 0) != 0 or r.get("fuse_rc") != 0 or r.get("fit_rc") != 0
            or r.get("nan_fused", 0) > 0 or not r.get("fused_m", 1) < r.get("baro_m", 0)
            or any("damage" in w for w in r.get("warnings", [])))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--flights", type=int, default=14)
    ap.add_argument("--workdir", default="/tmp/baroins_sweep")
    a = ap.parse_args(argv)
    work = Path(a.workdir)
    work.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(a.seed)
    rows = []
    for i in range(a.flights):
        r = one(i, rng, work)
        rows.append(r)
        fit = r.get("fit", {})
        print(f"{i:3d} {r['options'][:90]:90s} fused {r.get('fused_m', float('nan')):.3f} "
              f"baro {r.get('baro_m', float('nan')):.3f} fit holds "
              f"{sum(v['hit'] for v in fit.values())}/{len(fit)}" + ("  <--" if bad(r) else ""),
              flush=True)
    hits = [v["hit"] for r in rows for v in r.get("fit", {}).values()]
    print(f"\n{len(rows)} flights: {sum(not bad(r) for r in rows)} clean (exit 0, no damage, no "
          f"NaN, fused below the baro); fit's intervals hold the truth on {sum(hits)}/{len(hits)}")
    res = REPO / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    (res / "cli_sweep.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
