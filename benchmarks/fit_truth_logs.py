"""``fit`` then ``fuse -c`` on SITL logs with altitude truth (docs/benchmarks.md): the baro scale
fit finds against the slope of baro on truth, and fuse's error with that config against the
baro's and the onboard EKF's (RMS against truth, datum offsets removed).

    python benchmarks/fit_truth_logs.py [DIR]     # DIR: ../shared/real_logs/truth by default

The slope is the least-squares slope of the baro altitude on the true altitude (truth
interpolated at the baro times), as in real_logs/truth/README.md.  Prints one table; writes
benchmarks/results/fit_truth_logs.txt.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DEFAULT_DIR = REPO.parent / "shared" / "real_logs" / "truth"


def slope_against_truth(ai) -> float:
    zt = np.interp(ai.t_baro_s, ai.truth.t_s, ai.truth.alt_m)
    sel = (ai.t_baro_s >= ai.truth.t_s[0]) & (ai.t_baro_s <= ai.truth.t_s[-1])
    x = zt[sel] - zt[sel].mean()
    y = ai.alt_baro_m[sel] - ai.alt_baro_m[sel].mean()
    return float(x @ y / (x @ x))


def one(path: Path) -> dict:
    from baroins_cli.pipeline.fit import fit
    from baroins_cli.pipeline.fuse import fuse

    t0 = time.perf_counter()
    run = fit(str(path), method="mle")
    t_fit = time.perf_counter() - t0
    d = run.to_json()
    sc = d["parameters"].get("scale", {})
    slope = slope_against_truth(run.inputs)
    with tempfile.TemporaryDirectory() as td:
        cfg = Path(td) / "fit.toml"
        cfg.write_text(run.to_toml())
        fr = fuse(str(path), str(cfg))
    rms = fr.summary["scores"]["rms_m"]
    return {"log": path.name, "slope": slope, "scale": sc.get("value"), "scale_ci": sc.get("ci95"),
            "scale_determined": sc.get("determined"), "ref": run.inputs.sources.get("ref"),
            "fused": rms["fused"], "baro": rms["baro"], "onboard": rms["onboard"], "fit_s": t_fit}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0]) if argv else DEFAULT_DIR
    rows = [one(p) for p in sorted(root.glob("*.bin"))]
    lines = [f"{'log':52s} {'slope':>7s} {'fit scale':>9s} {'95 % CI':>17s} {'diff':>7s} "
             f"{'fused':>7s} {'baro':>7s} {'onboard':>7s} {'fused/min':>9s}"]
    for r in rows:
        ci = r["scale_ci"]
        cis = f"[{ci[0]:.4f}, {ci[1]:.4f}]" if ci else ""
        diff = (r["scale"] - r["slope"]) / r["slope"] if r["scale"] is not None else float("nan")
        ref = min(x for x in (r["baro"], r["onboard"]) if x is not None)
        und = "" if r["scale_determined"] else "*"
        lines.append(f"{r['log']:52s} {r['slope']:7.4f} {r['scale']:8.4f}{und:1s} {cis:>17s} "
                     f"{100 * diff:+6.2f}% {r['fused']:7.3f} {r['baro']:7.3f} "
                     f"{r['onboard'] if r['onboard'] is not None else float('nan'):7.3f} "
                     f"{r['fused'] / ref:9.3f}")
    lines.append("RMS against truth, m (datum offsets removed); * scale undetermined (1 used); "
                 "fused/min = fused / min(baro, onboard)")
    txt = "\n".join(lines)
    print(txt)
    out = REPO / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "fit_truth_logs.txt").write_text("python benchmarks/fit_truth_logs.py\n\n" + txt + "\n")


if __name__ == "__main__":
    main()
