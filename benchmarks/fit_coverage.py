"""Coverage of ``baroins fit`` (docs/benchmarks.md): on simulated flights with known truth, the mean
relative error of each baro-error parameter and how often its 95 % interval holds the truth,
over fixed seeds, with no config (as a user starts: ``fit LOG -o m.toml``).

    python benchmarks/fit_coverage.py [--seeds 40] [--cases copter10,copter50,aircraft2h,truthref]
                                      [--method mle] [--jobs 2] [--duration S]

Cases (the simulator's own truth; seeds 0..N-1):
  copter10   copter profile, 30 min, IMU 200 Hz, baro 10 Hz (sigma2 4 m^2, beta 0.04 1/s,
             omega 0.17 rad/s, white 0.5 m), reference 5 Hz with 0.3 m white noise
  copter50   the same with the baro at 50 Hz
  aircraft2h paper profile, 2 h, IMU 50 Hz, baro 10 Hz (the paper's baro: sigma2 100, beta 0.04,
             omega 0.17, white 10 m), reference 5 Hz with 3 m white noise
  truthref   copter10 with the reference equal to the truth, at the baro rate
Goal (docs/benchmarks.md): mean relative error of sigma2, beta, omega, baro white +-5 %, each
95 % interval holding the truth in 90-99 % of the seeds.  Beside each row, the oracle: the
exact MLE of the simulator's own baro error (``oracle``), which says how many of these seeds'
realisations any efficient estimator with honest intervals would miss.  Prints one table; writes
benchmarks/results/fit_coverage.json and fit_coverage.txt.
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

_COPTER = dict(profile="copter", duration_s=1800.0, imu_rate_hz=200.0, att_rate_hz=50.0,
               baro_rate_hz=10.0, gps_rate_hz=5.0, gps_noise_m=0.3, gps_rw_m_per_sqrt_s=0.0)
CASES = {
    "copter10": dict(_COPTER),
    "copter50": dict(_COPTER, baro_rate_hz=50.0),
    "aircraft2h": dict(profile="paper", duration_s=7200.0, imu_rate_hz=50.0, att_rate_hz=10.0,
                       baro_rate_hz=10.0, gps_rate_hz=5.0, gps_noise_m=3.0,
                       gps_rw_m_per_sqrt_s=0.0),
    "truthref": dict(_COPTER, gps_rate_hz=10.0, gps_noise_m=0.0),
}
#: parameter -> truth from SimParams; GOAL are those the issue sets goals for
TRUTH = {"sigma2_m2": lambda p: p.baro_sigma_m ** 2,
         "beta_per_s": lambda p: p.baro_beta_per_s,
         "omega_rad_per_s": lambda p: p.baro_omega_rad_per_s,
         "white_noise_std_m": lambda p: p.baro_white_m,
         "scale": lambda p: p.baro_scale,
         "ref_white_std_m": lambda p: p.gps_noise_m,
         "accel_psd_m2_per_s3": lambda p: p.acc_noise_density ** 2}
GOAL = ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m")


def oracle(res) -> dict:
    """The exact-likelihood MLE (core.mle, Kalman innovations of GM2 + white) of the
    simulator's own baro error at the baro epochs (truth.baro_gm_m + baro_white_m: what any
    estimator could know at best, with no reference noise, INS or scale in the way), with its
    curvature intervals.  Where it misses too, a miss is the seed's realisation, not fit's."""
    from baroins_cli.core.mle import fit_mle

    tr, p = res.truth, res.params
    e = np.asarray(tr.baro_gm_m, float) + np.asarray(tr.baro_white_m, float)
    f = fit_mle([e], 1.0 / p.baro_rate_hz, (p.baro_sigma_m ** 2, p.baro_beta_per_s,
                                            p.baro_omega_rad_per_s, p.baro_white_m ** 2))
    lo, hi = f.ci["white_var_m2"]
    vals = {"sigma2_m2": (f.sigma2_m2, f.ci["sigma2_m2"]),
            "beta_per_s": (f.beta_per_s, f.ci["beta_per_s"]),
            "omega_rad_per_s": (f.omega_rad_per_s, f.ci["omega_rad_per_s"]),
            "white_noise_std_m": (float(np.sqrt(f.white_var_m2)),
                                  (float(np.sqrt(lo)), float(np.sqrt(hi))))}
    out = {}
    for k, (v, ci) in vals.items():
        tv = float(TRUTH[k](p))
        out[k] = {"true": tv, "value": float(v), "ci95": [float(ci[0]), float(ci[1])],
                  "determined": True, "hit": bool(ci[0] <= tv <= ci[1])}
    return out


def one(case: str, seed: int, method: str = "mle", duration_s: float | None = None,
        with_oracle: bool = False) -> dict:
    """Simulate one flight, fit it, compare with the truth (and the oracle's, ``oracle``)."""
    from baroins_cli.pipeline.fit import fit
    from baroins_cli.sim.simulator import simulate

    kw = dict(CASES[case])
    prof = kw.pop("profile")
    dur = kw.pop("duration_s") if duration_s is None else (kw.pop("duration_s") and duration_s)
    res = simulate(prof, dur, seed=seed, **kw)
    t0 = time.perf_counter()
    run = fit(res.series, method=method)
    dt = time.perf_counter() - t0
    d = run.to_json()
    out = {"case": case, "seed": seed, "fit_s": dt, "params": {}}
    if "parameters" not in d:            # --method acf: baro - reference, one white noise
        be = d["baro_error"]
        d["parameters"] = {k: {"value": be[k], "ci95": be["ci95"].get(k), "determined": True}
                           for k in GOAL}
    for k, f in TRUTH.items():
        e = d["parameters"].get(k)
        if e is None:
            continue
        tv = float(f(res.params))
        ci = e["ci95"]
        out["params"][k] = {"true": tv, "value": e["value"], "ci95": ci,
                            "determined": e["determined"],
                            "hit": bool(ci is not None and ci[0] <= tv <= ci[1])}
    if with_oracle:
        out["oracle"] = oracle(res)
    return out


def _job(args):
    return one(*args)


def zscores(k: str, v: list) -> np.ndarray:
    """(log estimate - log truth) / the interval's sd ((log hi - log lo) / 3.92; linear for the
    scale): with intervals that are right these have sd ~1, the real evidence beside the counts
    (a count of 40 seeds lands in 36..39 with probability 0.82 only, 40/40 with 0.13).  Seeds
    with a one-sided or no interval, or a zero truth, are left out."""
    z = []
    for x in v:
        ci, tv, val = x["ci95"], x["true"], x["value"]
        if ci is None or not x["determined"]:
            continue
        lo, hi = ci
        if k == "scale":
            sd = (hi - lo) / 3.92
            if sd > 0:
                z.append((val - tv) / sd)
        elif tv > 0 and lo > 0 and hi > lo and val > 0:
            z.append((np.log(val) - np.log(tv)) / ((np.log(hi) - np.log(lo)) / 3.92))
    return np.array(z)


def table(results: dict) -> str:
    rows = []
    for case, rs in results.items():
        rows.append(f"{case}: {len(rs)} seeds, fit {np.mean([r['fit_s'] for r in rs]):.1f} s each")
        rows.append(f"  {'parameter':22s} {'true':>9s} {'mean rel err':>13s} {'sd':>7s} "
                    f"{'CI holds truth':>15s} {'z mean':>7s} {'z sd':>6s}  goal     oracle: holds   z sd")
        for k in TRUTH:
            v = [r["params"][k] for r in rs if k in r["params"]]
            if not v:
                continue
            tv = v[0]["true"]
            hits = sum(x["hit"] for x in v)
            if tv > 0:
                rel = np.array([(x["value"] - tv) / tv for x in v])
                m, s = f"{100 * rel.mean():+12.1f}%", f"{100 * rel.std():6.1f}%"
            else:
                m, s = f"{'(0 true)':>13s}", f"{'':7s}"
            ok = ""
            if k in GOAL:
                share = hits / len(v)
                ok = "met" if (abs(rel.mean()) <= 0.05 and 0.90 <= share <= 0.99) else "NOT met"
            z = zscores(k, v)
            zm, zs = ((f"{np.mean(z):+7.2f}", f"{np.std(z, ddof=1):6.2f}") if len(z) > 1
                      else (f"{'':7s}", f"{'':6s}"))
            orc = ""
            ov = [r["oracle"][k] for r in rs if k in r.get("oracle", {})]
            if ov:
                oz = zscores(k, ov)
                orc = (f"{sum(x['hit'] for x in ov):6d}/{len(ov):<4d}"
                       + (f" {np.std(oz, ddof=1):6.2f}" if len(oz) > 1 else ""))
            rows.append(f"  {k:22s} {tv:9.4g} {m:>13s} {s:>7s} {hits:7d}/{len(v):<7d} {zm} {zs}"
                        f"  {ok:8s} {orc}".rstrip())
        rows.append("")
    return "\n".join(rows)


def seed_arguments(ap, seeds: int, cases: dict) -> None:
    """--seeds, --first-seed (an independent set beside the fixed 0..N-1) and --cases."""
    ap.add_argument("--seeds", type=int, default=seeds)
    ap.add_argument("--first-seed", type=int, default=0,
                    help="seeds FIRST..FIRST+N-1 (an independent set beside the fixed 0..N-1)")
    ap.add_argument("--cases", default=",".join(cases))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    seed_arguments(ap, 40, CASES)
    ap.add_argument("--method", default="mle")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--duration", type=float, default=None, help="override every case's duration, s")
    a = ap.parse_args(argv)
    jobs = [(c, s, a.method, a.duration, True) for c in a.cases.split(",")
            for s in range(a.first_seed, a.first_seed + a.seeds)]
    t0 = time.perf_counter()
    if a.jobs > 1:
        from multiprocessing import get_context
        with get_context("spawn").Pool(a.jobs) as pool:
            out = []
            for r in pool.imap(_job, jobs):
                out.append(r)
                print(_line(r), flush=True)
    else:
        out = []
        for j in jobs:
            r = _job(j)
            out.append(r)
            print(_line(r), flush=True)
    results = {}
    for r in out:
        results.setdefault(r["case"], []).append(r)
    txt = table(results)
    print()
    print(txt)
    print(f"total {time.perf_counter() - t0:.0f} s")
    res_dir = REPO / "benchmarks" / "results"
    res_dir.mkdir(parents=True, exist_ok=True)
    tag = (("" if a.method == "mle" else f"_{a.method}")
           + (f"_from{a.first_seed}" if a.first_seed else ""))
    (res_dir / f"fit_coverage{tag}.json").write_text(json.dumps(results, indent=1))
    (res_dir / f"fit_coverage{tag}.txt").write_text(
        f"python benchmarks/fit_coverage.py --seeds {a.seeds} --cases {a.cases} --method "
        f"{a.method}" + (f" --first-seed {a.first_seed}" if a.first_seed else "") + "\n\n"
        + txt + f"\ntotal {time.perf_counter() - t0:.0f} s\n")


def _line(r):
    return (f"{r['case']} seed {r['seed']}: {r['fit_s']:.1f} s; " + ", ".join(
        f"{k} {v['value']:.4g}{'' if v['hit'] else ' (miss)'}" for k, v in r["params"].items()))


if __name__ == "__main__":
    main()
