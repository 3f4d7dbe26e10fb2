"""Rauch-Tung-Striebel fixed-interval smoothing of the feedback filter.

Why it is correct with the resets.  The feedback filter keeps a nominal INS trajectory and an
error state whose INS part is zeroed after every update.  The reset moves the *mean* of the
estimate into the nominal trajectory; the estimation *error* is unchanged, so P is unchanged.
Work therefore on total-state estimates,

    X = [h, v, (b,) dh_baro, dhdot_baro],   h = h_nom - dh_ins,  v = v_nom - dv_ins,
                                              b = b_nom - b_acc,

whose errors are e_X = S e_x with S = diag(-1, -1, (-1,) 1, 1) (the INS group flips sign,
e.g. h_hat - h = -(dh_hat - dh)).  Their covariance is S P S.  With the true system linear
(constant gravity), X_pred(k+1) = Phi X_filt(k) + u_k (u: the IMU input) and RTS applies to X
with the gain C_X = (S P_k S) Phi^T (S P_{k+1|k} S)^{-1} = S C S, because S commutes with the
block-diagonal Phi (INS block, baro block).  Hence

    C_k     = P_{k|k} Phi_{k+1}^T P_{k+1|k}^{-1}
    X_s(k)  = X_f(k) + S C_k S (X_s(k+1) - X_p(k+1))
    P_s(k)  = P_{k|k} + C_k (P_s(k+1) - P_{k+1|k}) C_k^T

where X_f is the nominal after reset (filtered), X_p the nominal propagated to the next epoch
before its update (predicted).  With WGS-84 gravity the INS is weakly nonlinear and this is
the usual extended RTS.  The tests check it against an open-loop RTS smoother (no resets) on
the same inputs with constant gravity, where the two are exactly equivalent.

Reference: Rauch, Tung, Striebel, AIAA J. 3(8), 1965; Brown & Hwang, 3rd ed., sec. 6.3.
"""
from __future__ import annotations

import numpy as np

from .fusion import FilterTrack
from .kalman import baro_stationary_cov


def rts_smooth(track: FilterTrack, cov: str = "full") -> tuple[np.ndarray, np.ndarray]:
    """Smoothed total states Xs (m, n) and covariances Ps of a FilterTrack (fast).

    cov : "full" -- Ps (m, n, n); "packed" -- Ps (m, n (n + 1) / 2), the same full covariances
        as upper triangles row by row (fusion.pack_upper; unpack with fusion.unpack_upper);
        "diag" -- Ps (m, n), the variances only (fuse needs no more).  The numbers are the
        same in all three; only what is stored differs."""
    modes = {"full": 0, "diag": 1, "packed": 2}
    if cov not in modes:
        raise ValueError(f"cov must be 'full', 'packed' or 'diag', got {cov!r}")
    mode = modes[cov]
    mdl = track.model
    gm = mdl.baro
    m, nx = track.Xf.shape
    Xs = np.empty_like(track.Xf)
    Ps = np.empty((m, (nx, nx, nx * (nx + 1) // 2)[mode], nx if mode == 0 else 1))
    if m == 0:
        return Xs, (Ps if mode == 0 else Ps[:, :, 0])
    from . import _kf_unrolled

    kern = _kf_unrolled.rts5 if nx == 5 else _kf_unrolled.rts4
    use_pp = track.Pp_stored
    Pp = track.Pp if use_pp else np.zeros((1, nx, nx))
    has_qx = track.q_extra is not None
    qx = track.q_extra if has_qx else np.zeros((1, 3))
    reset = track.P_reset if track.P_reset is not None else np.zeros((m, 2))
    kern(track.t_s, track.Xf, track.Xp, track.upper(), Pp, use_pp, qx, has_qx,
         np.ascontiguousarray(track.status), reset, mdl.accel_psd_m2_per_s3,
         mdl.bias_psd_m2_per_s5, gm.beta_per_s, gm.omega_rad_per_s, gm.alpha_per_s ** 2,
         baro_stationary_cov(gm), Xs, Ps, mode)
    return Xs, (Ps if mode == 0 else Ps[:, :, 0])


def rts_smooth_reference(track: FilterTrack) -> tuple[np.ndarray, np.ndarray]:
    """Plain dense-matrix version of :func:`rts_smooth` (Van Loan Phi), for the tests."""
    mdl = track.model
    m, nx = track.Xf.shape
    from .reference import _cached_discretize

    disc = _cached_discretize(mdl)
    S = np.diag([-1.0] * mdl.n_ins + [1.0] * (nx - mdl.n_ins))
    Xs = track.Xf.copy()
    Ps = track.Pf.copy()
    for k in range(m - 2, -1, -1):
        Phi, _ = disc(track.t_s[k + 1] - track.t_s[k])
        C = track.Pf[k] @ Phi.T @ np.linalg.inv(track.Pp[k + 1])
        Xs[k] = track.Xf[k] + S @ C @ S @ (Xs[k + 1] - track.Xp[k + 1])
        Ps[k] = track.Pf[k] + C @ (Ps[k + 1] - track.Pp[k + 1]) @ C.T
    return Xs, Ps
