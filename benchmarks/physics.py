"""The baro's physics terms (docs/method.md, "The barometer's physics"): on simulated copter and
plane flights with propwash and static-port error (``sim.presets.physics_flight``, level
``typical``), no config, against the same filter and smoother given the true coefficients (the
baro compensated by the simulator's own terms, the true noise model), and the coverage of
``fit``'s 95 % intervals for ``thrust_pa`` and ``wcf_*``.

    python benchmarks/physics.py [--seeds 10] [--profiles copter,plane] [--jobs 1]

Goals (docs/benchmarks.md): filter <= 1.15x and smoother <= 1.25x the true-coefficient filter
and smoother (median over the seeds, and on every seed for the record); fit's intervals hold
the truth of every coefficient the simulator sets (thrust_pa, wcf_fwd) on >= 90 % of the
seeds (>= 18 of 20).  A coefficient fit does not report (the log does not excite it) counts as
a miss.  Prints one table; writes physics.json into the results folder.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

#: the coefficients whose coverage is scored (the simulator's propwash and static-port terms)
SCORED = ("thrust_pa", "wcf_fwd", "wcf_bck", "wcf_rgt", "wcf_lft", "wcf_up", "wcf_dn")
PHYSICS_KEYS = SCORED + ("ground_offset_m", "ground_height_m", "temp_coef_m_per_c")
GOAL_FILTER, GOAL_SMOOTHER, GOAL_COVERAGE = 1.15, 1.25, 0.90


def _rms(e) -> float:
    e = np.asarray(e, float)
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean((e - e.mean()) ** 2)))


def run_case(profile: str, seed: int, level: str = "typical") -> dict:
    """One simulated flight: fused (no config) and fused with the true coefficients, their
    error std against the truth, and fit's physics intervals against the truth."""
    from baroins_cli.pipeline.fit import fit
    from baroins_cli.pipeline.fuse import fuse
    from baroins_cli.sim import presets

    res = presets.physics_flight(profile, level, seed=seed)
    tn = presets.true_noise(res.params)
    truth = {k: float(tn.get(f"baro_{k}", 0.0)) for k in PHYSICS_KEYS}
    r = fuse(res.series)
    h = np.interp(r.result.t_s, res.truth.t_imu_s, res.truth.alt_imu_m)
    tc = presets.true_config(res.params)
    tc = {sec: {k: v for k, v in kv.items() if k not in PHYSICS_KEYS} for sec, kv in tc.items()}
    t = fuse(presets.compensated(res), tc)
    ht = np.interp(t.result.t_s, res.truth.t_imu_s, res.truth.alt_imu_m)
    out = dict(profile=profile, seed=seed, level=level,
               filter_m=_rms(r.result.alt_filtered_m - h), smoother_m=_rms(r.result.alt_fused_m - h),
               true_filter_m=_rms(t.result.alt_filtered_m - ht),
               true_smoother_m=_rms(t.result.alt_fused_m - ht),
               baro_m=_rms(r.result.alt_baro_m - h), truth=truth)
    out["filter_ratio"] = out["filter_m"] / out["true_filter_m"]
    out["smoother_ratio"] = out["smoother_m"] / out["true_smoother_m"]
    fr = fit(res.series)
    phys = dict(getattr(fr, "physics", None) or {})
    cov = {}
    for k in SCORED:
        if truth[k] == 0.0:
            continue
        c = phys.get(k)
        if c is None:
            cov[k] = dict(value=None, ci95=None, adopted=False, holds=False)
            continue
        v, (lo, hi), adopted = c
        cov[k] = dict(value=v, ci95=[lo, hi], adopted=bool(adopted), holds=bool(lo <= truth[k] <= hi))
    out["fit"] = cov
    return out


def summarise(rows: list[dict]) -> dict:
    fr = [r["filter_ratio"] for r in rows]
    sr = [r["smoother_ratio"] for r in rows]
    held = [c["holds"] for r in rows for c in r["fit"].values()]
    per = {}
    for r in rows:
        for k, c in r["fit"].items():
            per.setdefault(k, []).append(c["holds"])
    seeds_held = sum(all(c["holds"] for c in r["fit"].values()) for r in rows)
    return dict(n=len(rows), seeds_all_held=int(seeds_held), filter_ratio_median=float(np.median(fr)), filter_ratio_max=max(fr),
                smoother_ratio_median=float(np.median(sr)), smoother_ratio_max=max(sr),
                coverage=float(np.mean(held)) if held else None, n_intervals=len(held),
                n_held=int(np.sum(held)),
                coverage_by_coefficient={k: f"{sum(v)}/{len(v)}" for k, v in per.items()},
                goals=dict(filter=GOAL_FILTER, smoother=GOAL_SMOOTHER, coverage=GOAL_COVERAGE))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..N per profile")
    ap.add_argument("--profiles", default="copter,plane")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "physics.json"))
    a = ap.parse_args(argv)
    cases = [(p, s) for p in a.profiles.split(",") for s in range(1, a.seeds + 1)]
    t0 = time.time()
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as ex:
            rows = list(ex.map(run_case, *zip(*cases)))
    else:
        rows = [run_case(p, s) for p, s in cases]
    print(f"{'case':<12}{'filter':>8}{'true':>8}{'ratio':>7}{'smooth':>8}{'true':>8}{'ratio':>7}"
          f"{'baro':>7}  fit 95 % intervals (truth)")
    for r in rows:
        fits = "; ".join(f"{k} {c['value']:.4g} [{c['ci95'][0]:.4g}, {c['ci95'][1]:.4g}] "
                         f"({r['truth'][k]:g}){'' if c['holds'] else ' MISS'}"
                         if c["ci95"] else f"{k} not reported MISS" for k, c in r["fit"].items())
        print(f"{r['profile'] + ' ' + str(r['seed']):<12}{r['filter_m']:8.3f}"
              f"{r['true_filter_m']:8.3f}{r['filter_ratio']:7.2f}{r['smoother_m']:8.3f}"
              f"{r['true_smoother_m']:8.3f}{r['smoother_ratio']:7.2f}{r['baro_m']:7.3f}  {fits}")
    s = summarise(rows)
    print(f"filter ratio median {s['filter_ratio_median']:.2f} (max {s['filter_ratio_max']:.2f}, "
          f"goal <= {GOAL_FILTER}); smoother ratio median {s['smoother_ratio_median']:.2f} (max "
          f"{s['smoother_ratio_max']:.2f}, goal <= {GOAL_SMOOTHER}); fit intervals hold the truth "
          f"{s['n_held']}/{s['n_intervals']} ({s['coverage_by_coefficient']}; every interval on "
          f"{s['seeds_all_held']}/{s['n']} seeds; goal >= "
          f"{GOAL_COVERAGE:.0%}); {time.time() - t0:.0f} s")
    Path(a.out).write_text(json.dumps(dict(summary=s, rows=rows), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
