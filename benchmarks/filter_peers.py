"""Our filter + RTS smoother against FilterPy and statsmodels on the same data (in process).

    python benchmarks/filter_peers.py LOG [--quick]

The log is read and aligned once (``baroins_cli.io.read_log``, ``baroins_cli.align.align``)
with the default config; then, on those AlignedInputs:

ours
    ``core.fusion.run_filter`` (INS mechanisation at the IMU rate + the paper's feedback Kalman
    filter at the baro rate, the 4-state ``paper`` model; the feedback formulation has no gate:
    the fault policy is the engine's) and ``benchmarks/feedback_smoother.rts_smooth`` over the
    whole log: one warm-up call (numba cache load /
    compile, reported as ``ours_first_call_s``), then the median of a few runs.  ``ours_s``
    includes the 400 Hz INS integration and the per-step (Phi, Q); the peers get those for
    free.  ``ours_filter_only_s`` is the peers' problem exactly: run_filter's external-INS
    path with the free INS altitude given at the epochs (no IMU work) + rts_smooth.
FilterPy
    ``filterpy.kalman.KalmanFilter`` predict/update (4 states, Phi and Q from
    ``core.gauss_markov.van_loan`` for the actual dt, precomputed and not timed), one
    measurement per baro sample, then ``KalmanFilter.rts_smoother``: timed on the first
    ``subset_share`` of the epochs and extrapolated linearly to the whole log.
statsmodels
    ``statsmodels.tsa.statespace.kalman_smoother.KalmanSmoother`` at the baro rate (the epochs;
    time-invariant matrices when every baro interval is the same, as in the simulated logs,
    else time-varying per epoch), the same model, NaN for the first epoch (no update there):
    the whole log, median of a few runs (and the subset, for the check).

Like for like.  The peers run the *open-loop* linear filter on z_k = h_free(t_k) - h_baro_k
(the free INS at the epochs, constant gravity), which is exactly equivalent to our feedback
filter with constant gravity (tests/test_kalman.py proves the equivalence).  The
check runs ours that way on the subset and compares the smoothed altitude
h_free - dh_ins_smoothed with both peers'; the maximum differences are returned and printed.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from baroins_cli.core.gravity import G0_MPS2 as G_CONST  # noqa: E402


def _inputs(log_path):
    """(AlignedInputs, full config) of a log, defaults."""
    from baroins_cli.align import align
    from baroins_cli.config import load_config
    from baroins_cli.io import read_log
    from baroins_cli.io.common import ReadOptions

    cfg = load_config(None)
    fs = read_log(Path(log_path), ReadOptions())
    return align(fs, cfg, need=("imu", "baro")), cfg


def _epochs(inp, cfg):
    """Filter epochs and baro altitudes as fuse_inputs builds them (default baro delay)."""
    t_imu = np.asarray(inp.t_s, float)
    tau = np.asarray(inp.t_baro_s, float) - cfg.filter.baro_delay_s
    zb = np.asarray(inp.alt_baro_m, float)
    keep = (tau >= t_imu[0]) & (tau <= t_imu[-1]) & np.isfinite(zb)
    return t_imu, tau[keep], zb[keep]


def _ours(mdl, t_imu, tau, zb, f, opts):
    from baroins_cli.core.fusion import run_filter
    from benchmarks.feedback_smoother import rts_smooth

    tr = run_filter(mdl, t_imu, tau, zb, f_down_mps2=f, options=opts)
    Xs, Ps = rts_smooth(tr)
    return tr, Xs, Ps


def _timed(fn, wall: list, cpu: list):
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    wall.append(time.perf_counter() - w0)
    cpu.append(time.process_time() - c0)


def _ours_ext(mdl, tau, zb, ins_alt_at_epochs, opts):
    """Our filter + smoother with the INS altitude given at the epochs (no IMU work)."""
    from baroins_cli.core.fusion import run_filter
    from benchmarks.feedback_smoother import rts_smooth

    tr = run_filter(mdl, tau, tau, zb, ins_alt_m=ins_alt_at_epochs,
                    ins_vz_mps=np.zeros(len(tau)), options=opts)
    Xs, Ps = rts_smooth(tr)
    return tr, Xs, Ps


def _discretizer(mdl):
    from baroins_cli.core.gauss_markov import van_loan

    F, L = mdl.F(), mdl.L()
    cache = {}

    def disc(dt):
        key = round(float(dt) * 1e9)
        if key not in cache:
            cache[key] = van_loan(F, L, dt)
        return cache[key]
    return disc


def filterpy_smooth(mdl, tau, z, Phis, Qs):
    """FilterPy KalmanFilter predict/update at each epoch (no update at the first) + rts_smoother.
    Returns (smoothed error states (m, n), wall and CPU seconds of predict/update + rts)."""
    from filterpy.kalman import KalmanFilter

    n = mdl.n_states
    kf = KalmanFilter(dim_x=n, dim_z=1)
    kf.x = np.zeros((n, 1))
    kf.P = mdl.P0()
    kf.H = mdl.H().reshape(1, n)
    kf.R = np.array([[mdl.R_m2]])
    m = len(tau)
    xs = np.zeros((m, n))
    Ps = np.zeros((m, n, n))
    t0, c0 = time.perf_counter(), time.process_time()
    xs[0] = kf.x[:, 0]
    Ps[0] = kf.P
    for k in range(1, m):
        kf.predict(F=Phis[k], Q=Qs[k])
        kf.update(z[k])
        xs[k] = kf.x[:, 0]
        Ps[k] = kf.P
    # the method's convention: Fs[k+1], Qs[k+1] take step k to k+1 (the module-level
    # filterpy.kalman.rts_smoother uses Fs[k] for that step instead)
    xsm, _, _, _ = kf.rts_smoother(xs, Ps, Phis, Qs)
    return xsm, time.perf_counter() - t0, time.process_time() - c0


def statsmodels_smooth(mdl, tau, z, Phis=None, Qs=None, time_invariant=True):
    """statsmodels KalmanSmoother on the epochs.  Returns (smoothed states (m, n), seconds).

    statsmodels' timing: a_{t+1} = T_t a_t + eta_t, y_t = Z a_t + eps_t, a_0 ~ N(0, P0); so
    T_t = Phi(tau[t+1] - tau[t]).  y_0 = NaN (our filter does not update at the first epoch)."""
    from statsmodels.tsa.statespace.kalman_smoother import (SMOOTHER_STATE, SMOOTHER_STATE_COV,
                                                            KalmanSmoother)

    n = mdl.n_states
    m = len(tau)
    y = np.asarray(z, float).copy()
    y[0] = np.nan
    t0 = time.perf_counter()
    ks = KalmanSmoother(k_endog=1, k_states=n, k_posdef=n,
                        smoother_output=SMOOTHER_STATE | SMOOTHER_STATE_COV)
    ks.bind(y.reshape(1, m))
    ks["design"] = mdl.H().reshape(1, n)
    ks["obs_cov"] = np.array([[mdl.R_m2]])
    ks["selection"] = np.eye(n)
    if time_invariant:
        ks["transition"] = Phis[1]
        ks["state_cov"] = Qs[1]
    else:
        T = np.empty((n, n, m))
        Q = np.empty((n, n, m))
        T[:, :, :-1] = np.moveaxis(Phis[1:], 0, -1)
        Q[:, :, :-1] = np.moveaxis(Qs[1:], 0, -1)
        T[:, :, -1] = Phis[-1]
        Q[:, :, -1] = Qs[-1]
        ks["transition"] = T
        ks["state_cov"] = Q
    ks.initialize_known(np.zeros(n), mdl.P0())
    res = ks.smooth()
    xs = np.asarray(res.smoothed_state).T.copy()
    return xs, time.perf_counter() - t0


def compare_filters(log_path, quick: bool = False, subset_share: float = 0.03,
                    repeats: int | None = None, verbose: bool = True) -> dict:
    """Time our filter + smoother over the whole log against FilterPy (subset, extrapolated)
    and statsmodels (whole log) on the same data; check all three agree on the subset.

    Returns a dict of seconds and the check's differences (see the module doc); keys
    ours_s, ours_first_call_s, ours_runs_s, filterpy_s (extrapolated), filterpy_subset_s,
    filterpy_subset_steps, statsmodels_s, statsmodels_subset_s, epochs, imu_samples,
    check_max_abs_diff_m (filterpy, statsmodels), statsmodels_mode.
    """
    say = print if verbose else (lambda *a, **k: None)
    c = _problem(log_path, repeats or (3 if quick else 5), say)
    _time_ours(c, say)
    _subset_check(c, subset_share, say)
    _extrapolate_filterpy(c, say)
    _time_statsmodels(c, quick, say)
    return {"ours_s": c.ours_s, "ours_first_call_s": c.first, "ours_runs_s": c.runs,
            "ours_filter_only_s": c.ours_ext_s, "ours_filter_only_runs_s": c.runs_ext,
            "ours_best_s": min(c.runs), "ours_filter_only_best_s": min(c.runs_ext),
            "filterpy_best_s": c.fp_best_s, "filterpy_subset_runs_s": c.fp_runs,
            "cpu_s": c.cpu_s, "check_filter_only_vs_ours_m": c.d_ext,
            "filterpy_s": c.fp_s, "filterpy_subset_s": c.fp_sub, "filterpy_subset_steps": c.ms,
            "statsmodels_s": c.sm_s, "statsmodels_runs_s": c.sm_runs,
            "statsmodels_subset_s": c.sm_sub, "statsmodels_mode": c.mode,
            "epochs": c.m, "imu_samples": int(len(c.t_imu)), "model": c.mdl.name,
            "check_subset_epochs": c.ms,
            "check_max_abs_diff_m": {"filterpy": c.d_fp, "statsmodels": c.d_sm},
            "check_max_abs_diff_baro_err_m": {"filterpy": c.d_fp_b, "statsmodels": c.d_sm_b},
            "per_epoch_us": {"ours": c.ours_s / c.m * 1e6,
                             "filterpy": c.fp_sub / (c.ms - 1) * 1e6,
                             "statsmodels": c.sm_s / c.m * 1e6}}


def _problem(log_path, reps: int, say) -> SimpleNamespace:
    """The log read and aligned, the paper model, the epochs and the filter options: the
    namespace every stage of compare_filters reads and adds its results to."""
    from baroins_cli.core.fusion import FilterOptions
    from baroins_cli.estimate.feedback import filter_model
    from baroins_cli.pipeline.settings import fuse_settings

    c = SimpleNamespace(reps=reps)
    t0 = time.perf_counter()
    inp, cfg = _inputs(log_path)
    say(f"    read + align: {time.perf_counter() - t0:.2f} s", flush=True)
    c.mdl = filter_model(fuse_settings(cfg, "paper"))
    c.t_imu, c.tau, c.zb = _epochs(inp, cfg)
    c.f = np.asarray(inp.f_down_mps2, float)
    c.m = len(c.tau)
    c.lat = float(inp.lat_deg)
    c.opts = FilterOptions(lat_deg=c.lat)
    return c


def _time_ours(c: SimpleNamespace, say) -> None:
    """Ours over the whole log: the first call (numba cache load or compile), then the
    median; and the filter + smoother only: the INS given at the epochs (the external-INS
    path of run_filter), i.e. exactly the peers' problem -- 4-state KF on
    z = h_ins - h_baro + RTS."""
    from baroins_cli.core.fusion import FilterOptions

    c0 = time.perf_counter()
    _ours(c.mdl, c.t_imu, c.tau, c.zb, c.f, c.opts)
    c.first = time.perf_counter() - c0
    c.runs, c.cpu = [], []
    for _ in range(c.reps):
        _timed(lambda: _ours(c.mdl, c.t_imu, c.tau, c.zb, c.f, c.opts), c.runs, c.cpu)
    c.ours_s = statistics.median(c.runs)
    say(f"    ours: first call {c.first:.3f} s, then median {c.ours_s * 1e3:.1f} ms over "
        f"{c.m} epochs / {len(c.t_imu)} IMU samples", flush=True)
    c.ins_all = _ours(c.mdl, c.t_imu, c.tau, c.zb, c.f, c.opts)[0].alt_ins_free_m
    c.ext_opts = FilterOptions(lat_deg=c.lat)
    _ours_ext(c.mdl, c.tau, c.zb, c.ins_all, c.ext_opts)
    c.runs_ext, c.cpu_ext = [], []
    for _ in range(c.reps):
        _timed(lambda: _ours_ext(c.mdl, c.tau, c.zb, c.ins_all, c.ext_opts), c.runs_ext,
               c.cpu_ext)
    c.ours_ext_s = statistics.median(c.runs_ext)
    say(f"    ours, filter + smoother only (INS given at the epochs): median "
        f"{c.ours_ext_s * 1e3:.1f} ms", flush=True)


def _transition_mats(c: SimpleNamespace, taus):
    """(Phi, Q) of the model at each epoch of taus (identity and zero at the first)."""
    disc = _discretizer(c.mdl)
    n = c.mdl.n_states
    Phis = np.empty((len(taus), n, n))
    Qs = np.empty((len(taus), n, n))
    Phis[0], Qs[0] = np.eye(n), np.zeros((n, n))
    for k in range(1, len(taus)):
        Phis[k], Qs[k] = disc(taus[k] - taus[k - 1])
    return Phis, Qs


def _subset_check(c: SimpleNamespace, subset_share: float, say) -> None:
    """The like-for-like subset (constant gravity, no gate: the open-loop equivalence):
    FilterPy timed there, interleaved with further runs of ours, and the three smoothed
    altitudes and baro errors compared."""
    from baroins_cli.core.fusion import FilterOptions

    ms = c.ms = max(50, int(round(subset_share * c.m)))
    sel_imu = c.t_imu <= c.tau[ms - 1] + 1.0
    ti, fi = c.t_imu[sel_imu], c.f[sel_imu]
    ts, zs = c.tau[:ms], c.zb[:ms]
    opts_lin = FilterOptions(g_const_mps2=G_CONST, lat_deg=c.lat)
    tr, Xs, _ = _ours(c.mdl, ti, ts, zs, fi, opts_lin)
    h_free = tr.alt_ins_free_m            # free INS (constant gravity) at the epochs
    z = h_free - zs                       # open-loop measurement h_ins - h_baro
    c.Phis, c.Qs = Phis, Qs = _transition_mats(c, ts)
    xs_fp, fp_sub, fp_cpu0 = filterpy_smooth(c.mdl, ts, z, Phis, Qs)
    # the machine is shared: interleave further runs of ours and FilterPy so both see the
    # same load; report the median and the best (least disturbed) of each, wall and CPU time
    c.fp_runs, c.fp_cpu = [fp_sub], [fp_cpu0]
    for _ in range(c.reps - 1):
        _, w, cp = filterpy_smooth(c.mdl, ts, z, Phis, Qs)
        c.fp_runs.append(w)
        c.fp_cpu.append(cp)
        _timed(lambda: _ours(c.mdl, c.t_imu, c.tau, c.zb, c.f, c.opts), c.runs, c.cpu)
        _timed(lambda: _ours_ext(c.mdl, c.tau, c.zb, c.ins_all, c.ext_opts), c.runs_ext,
               c.cpu_ext)
    c.fp_sub = statistics.median(c.fp_runs)
    c.ours_s = statistics.median(c.runs)
    c.ours_ext_s = statistics.median(c.runs_ext)
    dts = np.diff(c.tau)
    c.ti_ok = bool(np.ptp(dts) < 1e-9)
    xs_sm, c.sm_sub = statsmodels_smooth(c.mdl, ts, z, Phis, Qs, time_invariant=c.ti_ok)
    h_ours = Xs[:, 0]
    _, Xs_ext, _ = _ours_ext(c.mdl, ts, zs, h_free, FilterOptions(lat_deg=c.lat))
    c.d_ext = float(np.max(np.abs(Xs_ext[:, 0] - h_ours)))
    c.d_fp = float(np.max(np.abs((h_free - xs_fp[:, 0]) - h_ours)))
    c.d_sm = float(np.max(np.abs((h_free - xs_sm[:, 0]) - h_ours)))
    # smoothed baro error estimates too (state dh_baro, same sign in both)
    c.d_fp_b = float(np.max(np.abs(xs_fp[:, 2] - Xs[:, 2])))
    c.d_sm_b = float(np.max(np.abs(xs_sm[:, 2] - Xs[:, 2])))
    say(f"    check on {ms} epochs (constant g, no gate): max |smoothed alt ours - FilterPy| "
        f"{c.d_fp:.2e} m, - statsmodels {c.d_sm:.2e} m; smoothed baro error "
        f"{c.d_fp_b:.2e} m, {c.d_sm_b:.2e} m; ours INS-at-epochs path vs ours {c.d_ext:.2e} m",
        flush=True)


def _extrapolate_filterpy(c: SimpleNamespace, say) -> None:
    """FilterPy's subset times extrapolated to the whole log; the CPU times."""
    m, ms = c.m, c.ms
    c.fp_s = c.fp_sub * (m - 1) / (ms - 1)
    c.fp_best_s = min(c.fp_runs) * (m - 1) / (ms - 1)
    scale = (m - 1) / (ms - 1)
    cpu_s = c.cpu_s = {"ours": statistics.median(c.cpu),
                       "ours_filter_only": statistics.median(c.cpu_ext),
                       "filterpy": statistics.median(c.fp_cpu) * scale}
    say(f"    CPU time (median): ours {cpu_s['ours'] * 1e3:.1f} ms, KF + RTS only "
        f"{cpu_s['ours_filter_only'] * 1e3:.1f} ms, FilterPy {cpu_s['filterpy']:.1f} s "
        f"(extrapolated): {cpu_s['filterpy'] / cpu_s['ours']:.0f}x, "
        f"{cpu_s['filterpy'] / cpu_s['ours_filter_only']:.0f}x", flush=True)
    say(f"    FilterPy: median {c.fp_sub:.3f} s on {ms} epochs -> {c.fp_s:.1f} s extrapolated to "
        f"{m} (best {c.fp_best_s:.1f} s); ours median {c.ours_s * 1e3:.1f} ms (best "
        f"{min(c.runs) * 1e3:.1f}), KF + RTS only {c.ours_ext_s * 1e3:.1f} ms (best "
        f"{min(c.runs_ext) * 1e3:.1f})", flush=True)


def _time_statsmodels(c: SimpleNamespace, quick: bool, say) -> None:
    """statsmodels over the whole log (same data: z from our free INS needs the whole-log
    INS run)."""
    from baroins_cli.core.fusion import FilterOptions

    tr_all = _ours(c.mdl, c.t_imu, c.tau, c.zb, c.f,
                   FilterOptions(g_const_mps2=G_CONST, lat_deg=c.lat))[0]
    z_all = tr_all.alt_ins_free_m - c.zb
    if c.ti_ok:
        Pa, Qa = c.Phis[:2], c.Qs[:2]
    else:
        Pa, Qa = _transition_mats(c, c.tau)
    c.sm_runs = []
    for _ in range(1 if quick else 3):
        _, s = statsmodels_smooth(c.mdl, c.tau, z_all, Pa, Qa, time_invariant=c.ti_ok)
        c.sm_runs.append(s)
    c.sm_s = statistics.median(c.sm_runs)
    c.mode = "time-invariant at the baro rate" if c.ti_ok else "time-varying at the baro epochs"
    say(f"    statsmodels KalmanSmoother ({c.mode}): {c.sm_s:.3f} s over {c.m} epochs",
        flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--subset", type=float, default=0.03, help="share of epochs for FilterPy")
    a = ap.parse_args(argv)
    r = compare_filters(a.log, quick=a.quick, subset_share=a.subset)
    print(f"filter+smoother: ours {r['ours_s'] * 1e3:.1f} ms, FilterPy {r['filterpy_s']:.1f} s "
          f"({r['filterpy_s'] / r['ours_s']:.0f}x), statsmodels {r['statsmodels_s']:.2f} s "
          f"({r['statsmodels_s'] / r['ours_s']:.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
