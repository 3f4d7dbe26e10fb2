"""Every model over every log: no exit-0 run whose fused altitude breaks the output guard.

    python benchmarks/model_sweep.py [--logs DIR ...] [--jobs 2]

For each log (the dev set, ../shared/real_logs, and sample_logs/ by default) and each of the
models ``paper``, ``paper+bias``, ``loop3``, with and without smoothing, fuse runs with no
config.  A run that completes is checked by core/guard.py's own rule against its own model
(the calibration's parameters, or the config's for loop3): the fused and the filtered
altitude may not leave the baro beyond 5 sigma of the model's baro-error bound for longer than
a few correlation times, except in a stretch where the run says it restarted (status
``reanchored`` or ``gap``).  A refused run (exit 3, its one line) is counted apart.  Prints
one line per run that breaks the guard and the totals; writes
model_sweep.json into the results folder.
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
MODELS = [(m, s) for m in ("paper", "paper+bias", "loop3") for s in (True, False)]
SUFFIXES = (".bin", ".tlog", ".ulg", ".csv", ".gz", ".xz")


def _real_logs() -> Path:
    """The dev set: $BAROINS_REAL_LOGS, else ../shared/real_logs beside the repository, else
    /work/shared/real_logs (as tests/conftest.py looks for it)."""
    import os

    for c in ([os.environ["BAROINS_REAL_LOGS"]] if os.environ.get("BAROINS_REAL_LOGS") else []) + [
            REPO.parent / "shared" / "real_logs", "/work/shared/real_logs"]:
        if Path(c).is_dir():
            return Path(c)
    return REPO.parent / "shared" / "real_logs"


def logs_in(dirs) -> list[Path]:
    out = []
    for d in dirs:
        d = Path(d)
        if not d.exists():
            continue
        for p in sorted(d.rglob("*")):
            n = p.name.lower()
            if p.is_file() and n.endswith(SUFFIXES) and ".truth." not in n and \
                    not n.endswith(".window.json"):
                out.append(p)
    return out


def check(log: str, model: str, smooth: bool) -> dict:
    from baroins_cli.pipeline.settings import noise_params
    from baroins_cli.core.guard import departures
    from baroins_cli.errors import BaroinsError
    from baroins_cli.pipeline.fuse import fuse

    row = dict(log=log, model=model, smooth=smooth)
    try:
        run = fuse(log, overrides={"filter": {"model": model, "smooth": smooth}})
    except BaroinsError as e:
        row.update(outcome="refused", message=str(e).splitlines()[0][:200])
        return row
    r = run.result
    cal = r.calibration
    p = cal.params if cal is not None else noise_params(run.config)
    pivot = float(r.alt_baro_m[np.isfinite(r.alt_baro_m)][0])
    zb = pivot + (np.asarray(r.alt_baro_m, float) - pivot) / p.scale
    rate = max(p.beta_per_s, p.omega_rad_per_s)
    restarted = np.isin(np.asarray(r.status), (2, 3))     # reanchored, gap
    bad = []
    for y, sd in ((r.alt_fused_m, r.alt_fused_std_m), (r.alt_filtered_m, r.alt_filtered_std_m)):
        for a, b in departures(r.t_s, y, sd, zb, p.sigma2_m2, rate, p.white_noise_std_m):
            if not restarted[a:b].any():
                bad.append([float(r.t_s[a]), float(r.t_s[b - 1])])
    row.update(outcome="breaks the guard" if bad else "ok", departures=bad,
               mode=_mode(run.summary))
    return row


def _mode(summary):
    try:
        return summary["mode"]
    except (KeyError, TypeError):
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", nargs="*",
                    default=[str(_real_logs()), str(REPO / "sample_logs")])
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "model_sweep.json"))
    a = ap.parse_args(argv)
    cases = [(str(p), m, s) for p in logs_in(a.logs) for m, s in MODELS]
    t0 = time.time()
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as ex:
            rows = list(ex.map(check, *zip(*cases)))
    else:
        rows = [check(*c) for c in cases]
    for r in rows:
        if r["outcome"] == "breaks the guard":
            print(f"{r['log']}  {r['model']}{' smoothed' if r['smooth'] else ''}: departures "
                  f"{r['departures'][:3]}")
    n_ok = sum(r["outcome"] == "ok" for r in rows)
    n_bad = sum(r["outcome"] == "breaks the guard" for r in rows)
    n_ref = sum(r["outcome"] == "refused" for r in rows)
    print(f"{len(rows)} runs over {len(rows) // len(MODELS)} logs: {n_ok} ok, {n_bad} break the "
          f"guard, {n_ref} refused (exit 3); {time.time() - t0:.0f} s")
    Path(a.out).write_text(json.dumps(dict(n_runs=len(rows), n_ok=n_ok, n_broken=n_bad,
                                           n_refused=n_ref, rows=rows), indent=1))
    return 1 if n_bad else 0


if __name__ == "__main__":
    sys.exit(main())
