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
    tr = run_filter(mdl, t_imu, tau, zb, f_down_mps2=f, ins_alt_m=inp.ins_alt_m,
                    ins_vz_mps=inp.ins_vz_mps, options=opts, q_extra=qgap)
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
