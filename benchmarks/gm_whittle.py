"""The ideal problem behind ``fit_coverage``'s aircraft case (docs/benchmarks.md): the baro error
alone (second-order Gauss-Markov + white noise, the true altitude known), fitted by the Whittle
likelihood, with intervals from its curvature.  What the intervals and the scatter of the
estimates are when nothing else (INS, reference, scale) is in the way.

    python benchmarks/gm_whittle.py [--seeds 100] [--duration 7200]

Defaults: the paper's baro (sigma2 100 m^2, beta 0.04 /s, omega 0.17 rad/s, white 10 m) at
10 Hz for 2 h, seeds 1000.. (numpy default_rng).  Prints and writes
benchmarks/results/gm_whittle.txt: per parameter the empirical sd of log(estimate), the median
interval sd, and the z spread.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

NAMES = ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m")


def main(argv=None):
    from scipy.optimize import minimize

    from baroins_cli.core.gauss_markov import GaussMarkov2
    from baroins_cli.sim.sensors import gauss_markov2_fast

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--duration", type=float, default=7200.0)
    a = ap.parse_args(argv)
    dt = 0.1
    truth = np.array([100.0, 0.04, 0.17, 10.0])
    n = int(round(a.duration / dt))
    g = GaussMarkov2(*truth[:3])
    kk = np.minimum(np.arange(n), n - np.arange(n))

    def nll(u, per):
        s2, b, w, wn = np.exp(u)
        r = s2 * np.exp(-b * kk * dt) * np.cos(w * kk * dt)
        r[0] += wn * wn
        f = np.real(np.fft.fft(r))
        if np.any(f[1:] <= 0):
            return 1e30
        return 0.5 * np.sum(np.log(f[1:]) + per[1:] / f[1:])     # (frequency 0: the mean)

    u0 = np.log(truth)
    z, est, sds = [], [], []
    for seed in range(a.seeds):
        rng = np.random.default_rng(1000 + seed)
        y = gauss_markov2_fast(g, n, dt, rng)[:, 0] + truth[3] * rng.standard_normal(n)
        per = np.abs(np.fft.fft(y)) ** 2 / n
        uh = minimize(nll, u0, args=(per,), method="L-BFGS-B",
                      options={"ftol": 1e-12, "gtol": 1e-8}).x
        h = 1e-3
        H = np.zeros((4, 4))
        for i in range(4):
            for j in range(4):
                ei, ej = np.eye(4)[i] * h, np.eye(4)[j] * h
                H[i, j] = (nll(uh + ei + ej, per) - nll(uh + ei - ej, per)
                           - nll(uh - ei + ej, per) + nll(uh - ei - ej, per)) / (4 * h * h)
        sd = np.sqrt(np.diag(np.linalg.inv(H)))
        z.append((uh - u0) / sd)
        est.append(uh)
        sds.append(sd)
    z, est, sds = np.array(z), np.array(est), np.array(sds)
    rows = [f"python benchmarks/gm_whittle.py --seeds {a.seeds} --duration {a.duration:g}", "",
            f"{'parameter':20s} {'emp. sd log':>12s} {'interval sd':>12s} {'z mean':>7s} {'z sd':>6s}"]
    for i, k in enumerate(NAMES):
        rows.append(f"{k:20s} {est[:, i].std(ddof=1):12.4f} {np.median(sds[:, i]):12.4f} "
                    f"{z[:, i].mean():+7.2f} {z[:, i].std(ddof=1):6.2f}")
    txt = "\n".join(rows) + "\n"
    print(txt)
    out = REPO / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "gm_whittle.txt").write_text(txt)


if __name__ == "__main__":
    main()
