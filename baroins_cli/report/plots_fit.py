"""Plots of ``baroins fit``: the baro error, its autocorrelation with the fitted curve and
95 % band (the paper's Figs. 2-3), and the accelerometer's Allan deviation.

matplotlib is imported here only, lazily, with the Agg backend.
"""
from __future__ import annotations

import numpy as np


def plot_fit(run, path) -> None:
    """Write a PNG of a FitRun to ``path`` (atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..core.acf import gm_acf
    from ..io.atomic import atomic_path

    es = run.errors
    m = run.model
    f = m.chosen
    has_allan = run.accel.allan is not None
    nrow = 3 if has_allan else 2
    fig, axes = plt.subplots(nrow, 1, figsize=(9, 3.2 * nrow), constrained_layout=True)

    ax = axes[0]
    cuts = np.flatnonzero(np.diff(es.seg_id)) + 1
    for i, (t, e) in enumerate(zip(np.split(es.t_s, cuts), np.split(es.err_m, cuts))):
        ax.plot(t, e, lw=0.6, color="C0", label="baro - reference" if i == 0 else None)
    ax.set_xlabel("time (s, log clock)")
    ax.set_ylabel("baro error (m)")
    ax.set_title(f"Baro error ({es.duration_s:.0f} s, {len(cuts) + 1} segment(s), "
                 f"datum offset {es.datum_offset_m:.2f} m removed)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")

    ax = axes[1]
    acv = m.acv
    lag = acv.lag_s
    ax.plot(lag, acv.acov_m2, color="k", lw=1.0, label=f"empirical ({acv.estimator})")
    ax.plot(lag, gm_acf(lag, f.sigma2_m2, f.beta_per_s, f.omega_rad_per_s), color="C3", lw=1.5,
            label=(f"{f.method} fit: $\\sigma^2$={f.sigma2_m2:.3g} m$^2$, $\\beta$={f.beta_per_s:.3g}/s, "
                   f"$\\omega$={f.omega_rad_per_s:.3g} rad/s"))
    if m.acf_band is not None:
        ax.fill_between(lag, m.acf_band[0], m.acf_band[1], color="C3", alpha=0.2,
                        label="95 % band of the fit")
    o = m.other
    if o is not None:
        ax.plot(lag, gm_acf(lag, o.sigma2_m2, o.beta_per_s, o.omega_rad_per_s), color="C2",
                lw=1.0, ls="--", label=f"{o.method} fit")
    alt = m.first if f.order == 2 else m.second
    ax.plot(lag, gm_acf(lag, alt.sigma2_m2, alt.beta_per_s, alt.omega_rad_per_s), color="C1",
            lw=0.8, ls=":", label=f"{'first' if alt.order == 1 else 'second'} order")
    ax.axvline(m.max_lag_s, color="0.5", lw=0.6, ls="--")
    ax.set_xlabel("lag $\\tau$ (s)")
    ax.set_ylabel("autocovariance (m$^2$)")
    ax.set_title(f"Baro error autocorrelation (white noise std {f.white_noise_std_m:.3g} m at lag 0)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)

    if has_allan:
        a = run.accel.allan
        ax = axes[2]
        ax.loglog(a.tau_s, a.adev_mps2, "k.-", lw=0.8, label="overlapping ADEV")
        ax.loglog(a.tau_s, np.sqrt(a.psd_m2_per_s3 / a.tau_s), color="C3", lw=1.0,
                  label=f"white noise N/$\\sqrt{{\\tau}}$, A = N$^2$ = {a.psd_m2_per_s3:.3g} m$^2$/s$^3$")
        ax.axhline(a.bias_instability_mps2 * 0.664, color="C1", lw=0.8, ls=":",
                   label=f"min: bias instability {a.bias_instability_mps2:.3g} m/s$^2$")
        ax.axvline(1.0, color="0.5", lw=0.6, ls="--")
        s0, s1 = run.accel.segment_s
        ax.set_title(f"Vertical specific force, stationary {s0:.1f}-{s1:.1f} s ({run.accel.segment_source})")
        ax.set_xlabel("$\\tau$ (s)")
        ax.set_ylabel("Allan deviation (m/s$^2$)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
