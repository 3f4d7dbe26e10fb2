"""The models on the paper's feedback formulation (core/fusion.py: the INS mechanised at the
IMU rate, its error state reset after every update): ``loop3``, the third-order loop's fixed
gains.  Its start: the initial speed from the first seconds of baro.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..core.gauss_markov import GaussMarkov2
from ..core.kalman import FilterModel
from .epochs import gap_noise


def filter_model(st) -> FilterModel:
    """The error-state FilterModel (core/kalman.py) of FuseSettings ``st``: its model, the
    config's noise values, the prior's stds and the loop's time constant."""
    p, pr = st.params, st.prior
    return FilterModel(name=st.model,
                       baro=GaussMarkov2(p.sigma2_m2, p.beta_per_s, p.omega_rad_per_s),
                       white_noise_std_m=p.white_noise_std_m,
                       accel_psd_m2_per_s3=p.accel_psd_m2_per_s3,
                       bias_psd_m2_per_s5=p.bias_psd_m2_per_s5,
                       bias_init_std_mps2=pr.bias_init_std_mps2,
                       init_alt_std_m=pr.init_alt_std_m, init_vz_std_mps=pr.init_vz_std_mps,
                       loop3_tau_s=st.loop3_tau_s)


def initial_vz_from_baro(tau, zb, mdl, t_imu=None, f_down=None, lat_deg=45.0,
                         window_s: float = 2.0) -> tuple[float, float]:
    """Initial vertical speed for the INS from the first window_s seconds of baro, when it is
    significant (> 3 std: a log starting in motion, e.g. --start mid-flight), else 0 (a start
    at rest).  Returns (v0 m/s, its error variance m^2/s^2).

    The baro minus the INS integrated from rest (the IMU's own accelerations) is fitted with
    a line in time; its slope is v0.  Its error variance is the white part R / sum (t - tbar)^2
    plus the correlated baro error's, ~2 (sigma2 - phi(T)) / T^2 over the window T."""
    win = baro_start_window(tau, zb, t_imu, f_down, lat_deg, window_s)
    if win is None:
        return 0.0, 0.0
    return start_slope(*win, mdl)


def baro_start_window(tau, zb, t_imu=None, f_down=None, lat_deg=45.0, window_s: float = 2.0):
    """(times, baro minus the INS integrated from rest) over the first window_s seconds of
    baro, or None when it holds fewer than 3 samples (initial_vz_from_baro's data)."""
    # tau and t_imu are increasing: the windows are index ranges
    nsel = int(np.count_nonzero(tau - tau[0] <= window_s))     # a prefix of tau
    if nsel < 3:
        return None
    tb = tau[:nsel]
    y = zb[:nsel].astype(float)
    if t_imu is not None and f_down is not None:
        from ..core.ins import free_inertial

        lo = int(np.searchsorted(t_imu, tb[0] - 1.0, side="left"))
        hi = int(np.searchsorted(t_imu, tb[-1] + 1.0, side="right"))
        if hi - lo >= 2:
            tk = t_imu[lo:hi]
            ti = np.r_[tb[0], tk[tk > tb[0]]]
            fi = np.interp(ti, t_imu, f_down)
            h_rest, _ = free_inertial(ti, fi, 0.0, 0.0, lat_deg)
            y = y - np.interp(tb, ti, h_rest)
    return tb, y


def start_slope(tb, y, mdl) -> tuple[float, float]:
    """The line fitted to (tb, y): (its slope, the slope's error variance) when the slope is
    significant (> 3 std), else (0, 0) (initial_vz_from_baro)."""
    t = tb - tb.mean()
    T = float(t[-1] - t[0])
    if T <= 0:
        return 0.0, 0.0
    slope = float(np.sum(t * (y - y.mean())) / np.sum(t * t))
    gm = mdl.baro
    var = mdl.R_m2 / float(np.sum(t * t)) + 2.0 * (gm.sigma2_m2 - float(gm.acf(T))) / T ** 2
    if abs(slope) <= 3.0 * math.sqrt(var):
        return 0.0, 0.0
    return slope, var


def fuse_loop3(inp, st, t_imu, tau, zb, f):
    """The classic third-order loop (fixed gains) on the feedback kernels of core/fusion.py:
    (the epoch-rate columns, the FilterTrack).  IMU gaps add the process noise of an unknown
    acceleration over the missing time (epochs.gap_noise); the loop has no gate and no
    ground-effect handling (core/loop3.py)."""
    from ..core.fusion import FilterOptions, run_filter

    mdl = filter_model(st)
    qgap = None   # no IMU gap: no extra process noise (and no std of the whole IMU record)
    if any(g.sensor == "imu" for g in inp.gaps):
        sigma_a = max(0.5, float(np.std(f))) if f is not None else 1.0
        qgap = gap_noise(tau, [(g.start_s, g.end_s) for g in inp.gaps if g.sensor == "imu"],
                         sigma_a)
    v0 = 0.0
    if f is not None:
        v0, v0_var = initial_vz_from_baro(tau, zb, mdl, t_imu, f, float(inp.lat_deg))
        if v0 != 0.0:
            mdl = replace(mdl, init_vz_std_mps=math.sqrt(mdl.init_vz_std_mps ** 2 + v0_var))
    opts = FilterOptions(v0_mps=v0, lat_deg=float(inp.lat_deg),
                         gravity_alt_offset_m=float(inp.baro_to_amsl_m))

    def run(sl):
        ti = slice(max(int(np.searchsorted(t_imu, tau[sl.start], "left")) - 1, 0),
                   int(np.searchsorted(t_imu, tau[sl.stop - 1], "right")) + 1)
        ff = None if f is None else f[ti]
        ia = None if inp.ins_alt_m is None else np.asarray(inp.ins_alt_m, float)[ti]
        iv = None if inp.ins_vz_mps is None else np.asarray(inp.ins_vz_mps, float)[ti]
        o = opts if sl.start == 0 else replace(opts, v0_mps=0.0)
        return run_filter(mdl, t_imu[ti], tau[sl], zb[sl], f_down_mps2=ff, ins_alt_m=ia,
                          ins_vz_mps=iv, options=o, q_extra=None if qgap is None else qgap[sl])

    tr = _loop3_runs(inp, st, t_imu, tau, zb, run)
    n = mdl.n_states
    pu = tr.upper()     # P^+ packed: the diagonal is columns 0, n, n + (n - 1), ...
    pdiag = np.empty((len(tau), n))
    for i, c in enumerate(np.cumsum(np.r_[0, np.arange(n, 1, -1)])):
        pdiag[:, i] = pu[:, c]      # column copies: much cheaper than a fancy-index gather
    sts = tr.status.astype(np.int16)     # the kernels write Status codes (core/status.py)
    ep = dict(t_s=tau, alt_fused_m=tr.Xf[:, 0], alt_fused_std_m=np.sqrt(pu[:, 0]),
              alt_filtered_m=tr.Xf[:, 0], alt_filtered_std_m=np.sqrt(pu[:, 0]),
              vz_fused_mps=tr.Xf[:, 1], alt_baro_m=zb, alt_ins_free_m=tr.alt_ins_free_m,
              innovation_m=tr.innovation_m, nis=tr.nis, status=sts,
              P_diag=pdiag, K=tr.K, bias_mps2=tr.Xf[:, 2] if mdl.with_bias else None)
    return ep, tr


#: the loop's output guard restarts it, looks again, at most this many times
LOOP3_GUARD_ROUNDS = 8


def _loop3_runs(inp, st, t_imu, tau, zb, run):
    """The fixed-gain loop run by run: split where the INS or the baro has a gap longer than
    filter.max_gap_s (the loop restarts from the baro after it, as the self-calibrating
    filter does: integrating a gap's missing specific force took a loop 350 km away), and
    restarted from the baro wherever its output leaves the baro beyond the config's own
    baro-error bound (core/guard.py), ``track.guard`` saying where.  ``run(slice)`` runs
    core.fusion.run_filter on the epochs of one run."""
    from ..core.guard import GUARD_MIN_S, departures
    from ..core.interp import gap_threshold
    from .epochs import segment

    p = st.params
    gaps = [(g.start_s, g.end_s) for g in inp.gaps if g.sensor == "imu"]
    gap_s = gap_threshold(tau, st.max_gap_s)
    rate = max(p.beta_per_s, p.omega_rad_per_s)
    restarts = []
    for attempt in range(LOOP3_GUARD_ROUNDS + 1):
        seg = segment(tau, gaps, t_imu[0], t_imu[-1], gap_s, restarts=restarts)
        if len(seg.runs) == 1 and seg.runs[0] == (0, len(tau)):
            tr = run(slice(0, len(tau)))
        else:
            tr = _joined([(a, b, run(slice(a, b))) for a, b in seg.runs], tau, zb,
                         p.white_noise_std_m, set(restarts))
        dep = departures(tau, tr.Xf[:, 0], np.sqrt(np.abs(tr.upper()[:, 0])), zb, p.sigma2_m2,
                         rate, p.white_noise_std_m)
        if attempt == LOOP3_GUARD_ROUNDS:
            break
        new = _new_restarts(tau, dep, restarts, GUARD_MIN_S)
        if not new:
            break
        restarts = sorted(restarts + new)
    left = dep
    if left:
        _baro_where_left(tr, left, zb, p)
        restarts = sorted(set(restarts) | {a for a, _ in left})
    object.__setattr__(tr, "guard", tuple(_loop3_guard_lines(tau, left, restarts)))
    return tr


def _new_restarts(tau, dep, restarts, every_s) -> list:
    """The epochs where the next round restarts the loop: each departure's first epoch, and a
    departure from a restart (the INS stays wrong) every ``every_s`` through it."""
    new = []
    for a, b in dep:
        if a not in restarts:
            new.append(a)
            continue
        k = a
        while True:
            k = int(np.searchsorted(tau, tau[k] + every_s, "left"))
            if k >= b:
                break
            if k not in restarts:
                new.append(k)
    return new


def _baro_where_left(tr, left, zb, p) -> None:
    """What still leaves the baro after the last round is the baro's (in place): the loop
    cannot follow the baro there (an IMU far noisier than its fixed gains assume)."""
    from ..core.status import Status

    pu = tr.upper()
    for a, b in left:
        tr.Xf[a:b, 0] = zb[a:b]
        pu[a:b, 0] = p.sigma2_m2 + p.white_noise_std_m ** 2
        tr.status[a:b] = int(Status.REANCHORED)


def _loop3_guard_lines(tau, left, restarts) -> list[str]:
    guard = []
    if left:
        guard.append(f"the loop could not follow the baro for "
                     f"{sum(float(tau[b - 1] - tau[a]) for a, b in left):.0f} s (from "
                     f"{tau[left[0][0]]:.1f} s): the baro is its output there (status "
                     f"reanchored); the IMU is far noisier than the loop's fixed gains assume "
                     f"(use the paper models, which identify its noise)")
    if restarts:
        guard.append(f"the fused altitude left the baro beyond the model's bound at "
                     f"{', '.join(f'{tau[a]:.1f} s' for a in restarts[:5])}"
                     f"{' ...' if len(restarts) > 5 else ''}: the loop restarts from the baro "
                     f"there (status reanchored); check the IMU and attitude (baroins inspect)")
    return guard


def _joined(parts, tau, zb, white_m: float, restarts=frozenset()):
    """One FilterTrack over every epoch from the runs' (start, stop, track): epochs in no run
    (no INS there) are the baro, status gap; a run's first epoch after another's is gap, or
    reanchored where the output guard restarted it."""
    from ..core.fusion import FilterTrack
    from ..core.status import Status

    m = len(tau)
    t0 = parts[0][2]
    n = t0.Xf.shape[1]
    nu = t0.upper().shape[1]
    Xp = np.full((m, n), np.nan)
    Xf = np.full((m, n), np.nan)
    Xp[:, 0] = Xf[:, 0] = zb
    K = np.full((m, n), np.nan)
    Pu = np.zeros((m, nu))
    Pu[:, 0] = white_m ** 2
    nuv = np.full(m, np.nan)
    S = np.full(m, np.nan)
    R = np.full(m, white_m ** 2)
    st = np.full(m, int(Status.GAP), np.int8)
    free = np.full(m, np.nan)
    for i, (a, b, t) in enumerate(parts):
        Xp[a:b], Xf[a:b], K[a:b], Pu[a:b] = t.Xp, t.Xf, t.K, t.upper()
        nuv[a:b], S[a:b], R[a:b], st[a:b] = t.innovation_m, t.S_m2, t.R_m2, t.status
        free[a:b] = t.alt_ins_free_m
        if a > 0:
            st[a] = int(Status.REANCHORED if a in restarts else Status.GAP)
    return FilterTrack(t_s=np.asarray(tau, float), alt_baro_m=np.asarray(zb, float), Xp=Xp,
                       Xf=Xf, Pp=None, Pf=None, K=K, innovation_m=nuv, S_m2=S, R_m2=R,
                       status=st, alt_ins_free_m=free, model=t0.model, Pf_upper=Pu)


def baro_outside(ep: dict, tau, zb, ins, params) -> dict:
    """The loop's epoch arrays (on the epochs ``ins``, inside the inertial data) on every
    epoch: outside it the baro alone, its whole error as the std, status gap (as
    estimate/fuse.py gives the paper models' epochs without INS)."""
    from ..core.status import Status

    bstd = math.sqrt(params.sigma2_m2 + params.white_noise_std_m ** 2)
    out = {}
    for k, v in ep.items():
        if v is None or k == "t_s":
            continue
        v = np.asarray(v)
        full = np.full((len(tau),) + v.shape[1:], np.nan if v.dtype.kind == "f" else 0,
                       dtype=v.dtype if v.dtype.kind != "f" else float)
        full[ins] = v
        out[k] = full
    for k in ("alt_fused_m", "alt_filtered_m"):
        out[k][~ins] = zb[~ins]
    for k in ("alt_fused_std_m", "alt_filtered_std_m"):
        out[k][~ins] = bstd
    out["alt_baro_m"] = zb
    out["status"][~ins] = int(Status.GAP)
    out["t_s"] = tau
    out.update({k: None for k, v in ep.items() if v is None})
    return out
