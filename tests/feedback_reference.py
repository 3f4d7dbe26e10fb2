"""Plain reference implementations of the paper's feedback filter and its RTS smoother (dense
matrices, Van Loan (Phi, Q) per step, one Python loop).  Slow; the tests hold the fast path
(:func:`baroins_cli.core.fusion.run_filter`, benchmarks/feedback_smoother.py) to them at
1e-9 m.  Same semantics, built differently: the INS runs on a merged time grid (IMU samples
and epochs, f by np.interp)."""
from __future__ import annotations

import numpy as np

from baroins_cli.core.fusion import FilterOptions, FilterTrack
from baroins_cli.core.gravity import gravity_mps2
from baroins_cli.core.kalman import FilterModel, joseph_update
from baroins_cli.core.loop3 import loop3_gains
from baroins_cli.core.status import Status


def reference_filter(model: FilterModel, t_imu_s, t_epoch_s, alt_baro_m, *, f_down_mps2,
                     options: FilterOptions = FilterOptions(), allow_update=None,
                     q_extra=None) -> FilterTrack:
    """Same contract as run_filter (internal INS only)."""
    t_imu = np.asarray(t_imu_s, float)
    tau = np.asarray(t_epoch_s, float)
    zb = np.asarray(alt_baro_m, float)
    m, nx, ni = len(tau), model.n_states, model.n_ins
    inside = t_imu[(t_imu > tau[0]) & (t_imu < tau[-1])]
    grid = np.union1d(inside, tau)
    f = np.interp(grid, t_imu, np.asarray(f_down_mps2, float))
    epoch_idx = np.searchsorted(grid, tau)
    H = model.H()
    R = model.R_m2
    Xp = np.zeros((m, nx)); Xf = np.zeros((m, nx))
    Pp = np.zeros((m, nx, nx)); Pf = np.zeros((m, nx, nx))
    K_all = np.full((m, nx), np.nan); nu_all = np.full(m, np.nan); S_all = np.full(m, np.nan)
    R_all = np.full(m, np.nan); status = np.zeros(m, np.int8); h_free = np.zeros(m)
    allow = np.ones(m, bool) if allow_update is None else np.asarray(allow_update, bool)
    k1, k2, k3 = loop3_gains(model.loop3_tau_s)
    disc = _cached_discretize(model)

    def g_of(h):
        return options.g_const_mps2 if options.g_const_mps2 else gravity_mps2(options.lat_deg, h)

    def step(h, v, fa, fb, dt, b):
        hm = h + 0.5 * v * dt
        vn = v + (-0.5 * (fa + fb) - g_of(hm) - b) * dt
        return h + 0.5 * (v + vn) * dt, vn

    h = hf = zb[0]
    v = vf = options.v0_mps
    bhat = 0.0
    x = np.zeros(nx)
    P = model.P0()
    Xp[0, :2] = Xf[0, :2] = h, v
    Pp[0] = Pf[0] = P
    h_free[0] = h
    g = 0  # grid index of the current time
    for j in range(1, m):
        while g < epoch_idx[j]:
            dt = grid[g + 1] - grid[g]
            h, v = step(h, v, f[g], f[g + 1], dt, bhat)
            hf, vf = step(hf, vf, f[g], f[g + 1], dt, 0.0)
            g += 1
        h_free[j] = hf
        dt = tau[j] - tau[j - 1]
        Phi, Q = disc(dt)
        xm = Phi @ x
        Pm = Phi @ P @ Phi.T + Q
        if q_extra is not None:
            Pm[:2, :2] += np.array([[q_extra[j, 0], q_extra[j, 1]], [q_extra[j, 1], q_extra[j, 2]]])
        sign = np.r_[-np.ones(ni), np.ones(nx - ni)]
        nominal = np.r_[h, v, bhat][:ni]
        Xp[j] = np.r_[nominal, np.zeros(nx - ni)] + sign * xm
        Pp[j] = Pm
        nu = (h - zb[j]) - H @ xm
        S = H @ Pm @ H + R
        nu_all[j], S_all[j], R_all[j] = nu, S, R
        status[j] = Status.OK if allow[j] else Status.REJECTED
        if allow[j]:
            Kfix = None
            if model.spec.fixed_gains:
                Kfix = np.zeros(nx)
                Kfix[:3] = k1 * dt, k2 * dt, -k3 * dt
            x, P, K, _ = joseph_update(xm, Pm, H, R, nu, K=Kfix)
            K_all[j] = K
        else:
            x, P = xm, Pm
        h -= x[0]
        v -= x[1]
        if ni == 3:
            bhat -= x[2]
        x = x.copy()
        x[:ni] = 0.0
        Xf[j] = np.r_[np.r_[h, v, bhat][:ni], x[ni:]]
        Pf[j] = P
    return FilterTrack(t_s=tau, alt_baro_m=zb, Xp=Xp, Xf=Xf, Pp=Pp, Pf=Pf, K=K_all,
                       innovation_m=nu_all, S_m2=S_all, R_m2=R_all, status=status,
                       alt_ins_free_m=h_free, model=model)


def _cached_discretize(model: FilterModel):
    """model.discretize cached by dt rounded to 1 ns (logs have few distinct intervals; the
    rounding changes Phi, Q by ~1e-9 relative at most, far below the tests' tolerances)."""
    cache = {}

    def disc(dt):
        key = round(dt * 1e9)
        if key not in cache:
            cache[key] = model.discretize(dt)
        return cache[key]
    return disc


def rts_smooth_reference(track: FilterTrack) -> tuple[np.ndarray, np.ndarray]:
    """Plain dense-matrix RTS smoother of a feedback track (Van Loan Phi; the track's P^-,
    ``track.Pp``, given): smoothed total states Xs (m, n) and covariances Ps (m, n, n).

    Why it is correct with the resets.  The feedback filter keeps a nominal INS trajectory and
    an error state whose INS part is zeroed after every update; the reset moves the *mean* of
    the estimate into the nominal trajectory, the estimation *error* is unchanged, so P is.
    On total-state estimates X = [h, v, (b,) dh_baro, dhdot_baro] (h = h_nom - dh_ins, ...)
    the errors are e_X = S e_x with S = diag(-1 (INS), 1 (baro)), and RTS applies to X with
    the gain S C S, C_k = P_{k|k} Phi^T P_{k+1|k}^{-1}:  X_s(k) = X_f(k) + S C_k S (X_s(k+1) -
    X_p(k+1)), P_s(k) = P_{k|k} + C_k (P_s(k+1) - P_{k+1|k}) C_k^T (Rauch, Tung, Striebel,
    AIAA J. 3(8), 1965; Brown & Hwang, 3rd ed., sec. 6.3)."""
    mdl = track.model
    m, nx = track.Xf.shape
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
