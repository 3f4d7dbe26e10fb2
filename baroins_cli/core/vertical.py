"""The vertical channel as a linear system at the baro rate: pre-integrated INS increments, a
total-state Kalman filter whose innovations give the likelihood of the noise parameters, the
fault policy (gating, re-anchoring), and the RTS smoother.

Why a total-state form.  The feedback filter of the paper (core/fusion.py) linearises the INS
about its own corrected trajectory.  Between two baro epochs the INS adds the increments of
the measured specific force, which do not depend on the estimate:

    dv_k = int_{t_{k-1}}^{t_k} (-f_down - g) dt,     dh_k = int int (-f_down - g) dt dt

(trapezoid at the IMU rate, as in core/ins.py; gravity at the baro altitude of the interval,
which differs from the INS's own by the fused error, a few 1e-6 m/s^2 per metre).  The true
altitude and speed then follow  h_k = h_{k-1} + v_{k-1} dt + dh_k - b dt^2/2 + noise,
v_k = v_{k-1} + dv_k - b dt + noise:  a linear system with a known input, whose Kalman filter
is the feedback filter (same gains, same innovations up to the gravity linearisation; a test
checks them against core/fusion.py).  The measurement sequence does not depend on the noise
parameters, so the innovation log-likelihood costs one pass of a 4-6 state filter at the baro
rate: what the self-calibration (core/calibrate.py) maximises.

State (estimate minus truth is the error; altitude up, on the baro's datum at the first epoch):

=====  ==========  =======  =================================================================
index  name        unit     meaning
=====  ==========  =======  =================================================================
0      h           m        true altitude
1      v           m/s      true vertical speed (up)
2      b           m/s^2    accelerometer bias along up-acceleration (bias layout only):
                            the INS acceleration is -f_down - g, the truth that minus b
ni     x1          m        baro error, Gauss-Markov shaping state 1 (baro = truth + x1 + white)
ni+1   x2          m/s      its second shaping state
ni+2   c           m        reference datum offset (calibration with a reference only):
                            reference = h + c + white, c a slow random walk
=====  ==========  =======  =================================================================

Baro measurement: z = z0 + s (h - z0) + x1 + n, n ~ N(0, R); s the baro scale factor (baro
height change / true height change), z0 the first baro sample (the pivot of the scale).

Fault policy (what a flight-test engineer expects of a post-processor):
* an innovation whose NIS exceeds the gate is rejected, for at most ``max_reject`` epochs
  in a row; then the INS is re-anchored: its altitude and speed variances are inflated by what
  the run of innovations says (nu^2, and (nu / run length)^2) and the update is taken, so a
  wrong INS (impact, clipping, vibration) never drags the altitude away from a good baro;
* epochs flagged by the caller (accelerometer saturation, IMU gaps) carry extra process noise.
Status codes: see ``Status``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._kf_prims import baro_phi_q as _baro_phi_q, ins_phi_q  # the closed forms, once
from ._nb import njit
from .status import Status  # noqa: F401  (the one enum of epoch codes; re-exported)


# ------------------------------------------------------------------------------ pre-integration
@njit(cache=True, inline="always")
def _f_at(t, t_imu, f, j):
    """The specific force at t, linear between IMU samples j and j + 1 (held after the last)."""
    n = len(t_imu)
    if j < n - 1:
        w = (t - t_imu[j]) / (t_imu[j + 1] - t_imu[j])
        return f[j] + w * (f[j + 1] - f[j])
    return f[n - 1]


@njit(cache=True)
def _preintegrate(t_imu, f, tau, g_tau, dh, dv):
    n = len(t_imu)
    m = len(tau)
    j = 0
    while j < n - 1 and t_imu[j + 1] <= tau[0]:
        j += 1
    # invariant: t_imu[j] <= t_prev < t_imu[j + 1] (or j == n - 1)
    for k in range(1, m):
        ta = tau[k - 1]
        tb = tau[k]
        g = g_tau[k]
        fp = _f_at(ta, t_imu, f, j)
        tp = ta
        V = 0.0
        H = 0.0
        while j < n - 1 and t_imu[j + 1] < tb:
            dtt = t_imu[j + 1] - tp
            Vn = V + 0.5 * ((-fp - g) + (-f[j + 1] - g)) * dtt
            H += 0.5 * (V + Vn) * dtt
            V = Vn
            tp = t_imu[j + 1]
            fp = f[j + 1]
            j += 1
        if j < n - 1:
            w = (tb - t_imu[j]) / (t_imu[j + 1] - t_imu[j])
            fb = f[j] + w * (f[j + 1] - f[j])
        else:
            fb = f[n - 1]
        dtt = tb - tp
        Vn = V + 0.5 * ((-fp - g) + (-fb - g)) * dtt
        H += 0.5 * (V + Vn) * dtt
        dv[k] = Vn
        dh[k] = H
        if j < n - 1 and t_imu[j + 1] <= tb:
            j += 1


def preintegrate(t_imu_s, f_down_mps2, t_epoch_s, g_epoch_mps2):
    """INS increments between consecutive epochs.

    Parameters
    ----------
    t_imu_s : (n,) strictly increasing IMU times, s
    f_down_mps2 : (n,) specific force along NED down (about -9.8 at rest), m/s^2
    t_epoch_s : (m,) strictly increasing epoch times inside [t_imu_s[0], t_imu_s[-1]], s
    g_epoch_mps2 : (m,) gravity over the interval ending at each epoch, m/s^2

    Returns
    -------
    dh_m, dv_mps : (m,) arrays; element k is the increment over (t_{k-1}, t_k] of a
        trajectory starting at rest (element 0 is 0).
    """
    m = len(t_epoch_s)
    dh = np.zeros(m)
    dv = np.zeros(m)
    if m >= 2:
        _preintegrate(np.ascontiguousarray(t_imu_s, float), np.ascontiguousarray(f_down_mps2, float),
                      np.ascontiguousarray(t_epoch_s, float), np.ascontiguousarray(g_epoch_mps2, float),
                      dh, dv)
    return dh, dv


def ins_increments_from_external(t_ins_s, alt_m, vz_mps, t_epoch_s):
    """Increments of an external free INS (altitude and speed given): dh_k, dv_k such that
    h_k = h_{k-1} + v_{k-1} dt + dh_k, v_k = v_{k-1} + dv_k along the INS trajectory."""
    h = np.interp(t_epoch_s, t_ins_s, alt_m)
    v = np.interp(t_epoch_s, t_ins_s, vz_mps)
    dt = np.diff(t_epoch_s, prepend=t_epoch_s[0])
    dh = np.zeros(len(h))
    dv = np.zeros(len(h))
    dh[1:] = h[1:] - h[:-1] - v[:-1] * dt[1:]
    dv[1:] = v[1:] - v[:-1]
    return dh, dv


@njit(cache=True)
def _free_ins(t_imu, f, tau, h0, v0, g0, c1, c2, out):
    n = len(t_imu)
    m = len(tau)
    j = 0
    while j < n - 1 and t_imu[j + 1] <= tau[0]:
        j += 1
    fp = _f_at(tau[0], t_imu, f, j)     # start at tau[0]: f interpolated there
    tp = tau[0]
    h = h0
    v = v0
    out[0] = h
    for k in range(1, m):
        tb = tau[k]
        while True:
            if j < n - 1 and t_imu[j + 1] < tb:
                tn = t_imu[j + 1]
                fn = f[j + 1]
                j += 1
                last = False
            else:
                tn = tb
                fn = _f_at(tb, t_imu, f, j)
                last = True
            dt = tn - tp
            hm = h + 0.5 * v * dt
            g = g0 * (1.0 - c1 * hm + c2 * hm * hm)
            vn = v + (-0.5 * (fp + fn) - g) * dt
            h = h + 0.5 * (v + vn) * dt
            v = vn
            tp = tn
            fp = fn
            if last:
                break
        out[k] = h


def free_ins_at(t_imu_s, f_down_mps2, t_epoch_s, h0_m, v0_mps, lat_deg, alt_offset_m=0.0):
    """The free (uncorrected) inertial altitude at the epochs, from h0_m, v0_mps at the first
    one; gravity at its own altitude (core/ins.py's mechanisation, the unstable channel)."""
    from .gravity import gravity_coeffs

    g0, c1, c2 = gravity_coeffs(lat_deg, alt_offset_m)
    out = np.empty(len(t_epoch_s))
    if len(out):
        with np.errstate(all="ignore"):
            _free_ins(np.ascontiguousarray(t_imu_s, float), np.ascontiguousarray(f_down_mps2, float),
                      np.ascontiguousarray(t_epoch_s, float), float(h0_m), float(v0_mps), g0, c1, c2, out)
    return out


# ------------------------------------------------------------------------------ parameters
@dataclass(frozen=True)
class NoiseParams:
    """The noise model the filter and the likelihood use (SI units in the names).

    accel_psd_m2_per_s3 : A, PSD of the white noise on the vertical acceleration
    bias_psd_m2_per_s5 : random-walk PSD of the accelerometer bias (0 with no bias state)
    sigma2_m2, beta_per_s, omega_rad_per_s : the correlated baro error (omega 0: first order)
    white_noise_std_m : white baro noise std (R = its square)
    scale : baro height change / true height change
    ref_white_std_m, ref_rw_psd_m2_per_s : reference noise (calibration with a reference)
    ref_delay_s : the reference's latency: a sample stamped t measures the altitude at
        t - ref_delay_s (a GPS's fix is a tenth of a second or more old when it is logged)
    """

    accel_psd_m2_per_s3: float
    bias_psd_m2_per_s5: float
    sigma2_m2: float
    beta_per_s: float
    omega_rad_per_s: float
    white_noise_std_m: float
    scale: float = 1.0
    ref_white_std_m: float = 1.0
    ref_rw_psd_m2_per_s: float = 1e-4
    ref_delay_s: float = 0.0
    # the baro's physics (core/physics.py): coefficients of known regressors of the baro
    thrust_pa: float = 0.0
    wcf_fwd: float = 0.0
    wcf_bck: float = 0.0
    wcf_rgt: float = 0.0
    wcf_lft: float = 0.0
    wcf_up: float = 0.0
    wcf_dn: float = 0.0
    ground_offset_m: float = 0.0
    ground_height_m: float = 1.0
    temp_coef_m_per_c: float = 0.0


@dataclass(frozen=True)
class Policy:
    """Fault policy of a pass (see the module doc).

    gate_nis : NIS above which an innovation is an outlier (inf: no gate)
    max_reject : outliers in a row before the INS is re-anchored to the baro
    huber_nis : in the likelihood, an innovation's NIS above this counts linearly in its
        square root (Huber), so that a fault of the INS does not decide the noise model
    """

    gate_nis: float = math.inf
    max_reject: int = 3
    huber_nis: float = math.inf


@njit(cache=True)
def _transition(dt, ni, nx, A, Sb, beta, omega, sigma2, qrw, Phi, Q, tmp):
    ins_phi_q(dt, nx, ni, A, Sb, Phi, Q)
    _baro_phi_q(dt, beta, omega, sigma2, tmp)
    Phi[ni, ni] = tmp[0]
    Phi[ni, ni + 1] = tmp[1]
    Phi[ni + 1, ni] = tmp[2]
    Phi[ni + 1, ni + 1] = tmp[3]
    Q[ni, ni] = tmp[4]
    Q[ni, ni + 1] = tmp[5]
    Q[ni + 1, ni] = tmp[5]
    Q[ni + 1, ni + 1] = tmp[6]
    if nx > ni + 2:                      # reference datum: a random walk
        Phi[ni + 2, ni + 2] = 1.0
        Q[ni + 2, ni + 2] = qrw * dt


@njit(cache=True, inline="always")
def _phi_left(P, ni, nx, dt, Phi):
    """P <- Phi P in place (rows), Phi block-diagonal: INS polynomial block, baro 2x2, ref 1."""
    if ni == 3:
        h2 = -0.5 * dt * dt
        for c in range(nx):
            P[0, c] += dt * P[1, c] + h2 * P[2, c]
            P[1, c] += -dt * P[2, c]
    else:
        for c in range(nx):
            P[0, c] += dt * P[1, c]
    p00 = Phi[ni, ni]
    p01 = Phi[ni, ni + 1]
    p10 = Phi[ni + 1, ni]
    p11 = Phi[ni + 1, ni + 1]
    for c in range(nx):
        a = P[ni, c]
        b = P[ni + 1, c]
        P[ni, c] = p00 * a + p01 * b
        P[ni + 1, c] = p10 * a + p11 * b


@njit(cache=True, inline="always")
def _phi_right(P, ni, nx, dt, Phi):
    """P <- P Phi^T in place (columns): Phi applied to the rows of P^T, the same arithmetic."""
    _phi_left(P.T, ni, nx, dt, Phi)


@njit(cache=True, inline="always")
def _ll_term(S, nis, huber, kappa):
    """One innovation's log-likelihood; beyond ``huber`` its NIS counts in |nu| (Huber).

    ``kappa`` = erf(sqrt(huber / 2)) = E[rho'(x) x] for x ~ chi2(1) weighs log S, so that the
    estimating equations are unbiased for Gaussian innovations (Fisher-consistent: Huber's
    Proposal 2).  Without it the variances came out low by 1 - kappa (0.27 % at huber 9: the
    white noise 0.14 %, half its sd on a 2-h log, every seed on the same side)."""
    if nis > huber:
        return -0.5 * (math.log(2.0 * math.pi) + kappa * math.log(S)
                       + huber * (2.0 * math.sqrt(nis / huber) - 1.0))
    return -0.5 * (math.log(2.0 * math.pi) + kappa * math.log(S) + nis)


@njit(cache=True, inline="always")
def _update(x, P, ph, kg, S, nu, nx):
    """Scalar measurement update: ph = P H^T, S its variance, nu the innovation."""
    for r in range(nx):
        kg[r] = ph[r] / S
    for r in range(nx):
        x[r] += kg[r] * nu
    for r in range(nx):
        for c in range(r, nx):
            v = P[r, c] - kg[r] * ph[c]
            P[r, c] = v
            P[c, r] = v


ZUPT_R_M2PS2 = 1e-4     # zero-velocity pseudo-measurement: (1 cm/s)^2
_NSLOT = 256      # _kf's table of transitions (a power of 2), probed linearly _NPROBE deep
_NPROBE = 4


def _kf_kernel(ni: int, nx: int):
    """The filter pass compiled for one state layout: ni INS states, nx in all (closure
    constants).  With the sizes known numba unrolls the small matrix loops, ~2x faster than
    one kernel taking them as arguments; the arithmetic is that of the generic loops,
    operation for operation (no fast-math), so the results are the same to the bit."""

    @njit(cache=True, nogil=True)
    def _kf(dt, dh, dv, z, qx, rmul, still, rz, x0, P0, A, Sb, beta, omega, sigma2, R, s, z0,
            ref_k, ref_dt, ref_z, ref_w, Rr, qrw, gate, max_reject, huber,
            store, Xp, Xf, Pp, Pf, K, NU, S, ST):
        """One pass; returns the innovation log-likelihood (baro and reference updates).

        rmul: (m,) multiplier of R per epoch (ground effect); a negative value skips the update
        (status SKIPPED).  store: write per-epoch outputs (Xp, Xf, Pp, Pf, K, NU, S, ST); else
        only the likelihood.  ref_w: (len(ref_k),) multiplier of Rr per reference sample (its
        reported accuracy relative to the others; ones when the log reports none).
        """
        m = len(z)
        x = x0.copy()
        P = P0.copy()
        Phi = np.zeros((nx, nx))
        Q = np.zeros((nx, nx))
        # (Phi, Q) of each interval dt met so far, in a small hash table keyed by dt's bits: a
        # log's baro intervals take a few distinct values (a subset's a few hundred) but change
        # at every other epoch, and the closed forms cost more than the rest of the step
        keys = np.full(_NSLOT, np.nan)
        PhiT = np.empty((_NSLOT, nx, nx))
        QT = np.empty((_NSLOT, nx, nx))
        dbits = np.empty(1)
        ibits = dbits.view(np.int64)
        T = np.zeros((nx, nx))
        tmp = np.zeros(7)
        ph = np.zeros(nx)
        kg = np.zeros(nx)
        ll = 0.0
        kappa = math.erf(math.sqrt(0.5 * huber))      # 1 with no Huber (huber = inf)
        dt_last = -1.0
        nrej = 0
        run_nu = 0.0
        run_t = 0.0
        ir = 0
        nref = len(ref_k)
        for k in range(m):
            if k > 0:
                d = dt[k]
                if d != dt_last:
                    dbits[0] = d
                    b = ibits[0]
                    b ^= b >> 29                # fold every bit of dt into the slot
                    b ^= b >> 13
                    b ^= b >> 7
                    slot = b & (_NSLOT - 1)
                    for _probe in range(_NPROBE):
                        if keys[slot] == d:
                            break
                        if _probe < _NPROBE - 1 and keys[slot] == keys[slot]:   # taken: next
                            slot = (slot + 1) & (_NSLOT - 1)
                            continue
                        _transition(d, ni, nx, A, Sb, beta, omega, sigma2, qrw, PhiT[slot],
                                    QT[slot], tmp)
                        keys[slot] = d
                        break
                    Phi = PhiT[slot]
                    Q = QT[slot]
                    dt_last = d
                if still[k]:
                    # at rest: the INS does not move (its states held, no INS process noise but
                    # the bias walk); the baro error evolves as ever
                    for r in range(ni, nx):
                        acc = 0.0
                        for c in range(ni, nx):
                            acc += Phi[r, c] * x[c]
                        kg[r] = acc
                    for r in range(ni, nx):
                        x[r] = kg[r]
                    _phi_left(P, ni, nx, 0.0, Phi)
                    _phi_right(P, ni, nx, 0.0, Phi)
                    for r in range(ni, nx):
                        for c in range(ni, nx):
                            P[r, c] += Q[r, c]
                    if ni == 3:
                        P[2, 2] += Sb * d
                else:
                    # x = Phi x + u
                    for r in range(nx):
                        acc = 0.0
                        for c in range(nx):
                            acc += Phi[r, c] * x[c]
                        kg[r] = acc
                    for r in range(nx):
                        x[r] = kg[r]
                    x[0] += dh[k]
                    x[1] += dv[k]
                    # P = Phi P Phi^T + Q (+ extra INS noise), Phi's structure written out
                    _phi_left(P, ni, nx, d, Phi)
                    _phi_right(P, ni, nx, d, Phi)
                    for r in range(nx):
                        for c in range(nx):
                            P[r, c] += Q[r, c]
                    P[0, 0] += qx[k, 0]
                    P[0, 1] += qx[k, 1]
                    P[1, 0] += qx[k, 1]
                    P[1, 1] += qx[k, 2]
            # ---- baro update: H = [s, 0, (0), 1, 0, (0)]
            pred = z0 + s * (x[0] - z0) + x[ni]
            nu = z[k] - pred
            for r in range(nx):
                ph[r] = s * P[r, 0] + P[r, ni]
            Rk = R * rmul[k] if rmul[k] > 0 else R
            Sk = s * ph[0] + ph[ni] + Rk
            nis = nu * nu / Sk
            status = 0
            if rmul[k] < 0:
                status = 4
            elif k > 0 and nis > gate and rmul[k] <= 1.0:
                nrej += 1
                run_nu = nu
                run_t += dt[k]
                if nrej > max_reject:
                    # re-anchor: the INS is wrong, not the baro; inflate its variances by what the
                    # run of innovations says, then take the update
                    infl_h = nu * nu
                    if still[k]:
                        # at rest the INS is right: the baro has stepped (re-zeroed)
                        P[ni, ni] += infl_h
                    else:
                        vr = nu / max(run_t, dt[k])
                        P[0, 0] += infl_h
                        P[1, 1] += vr * vr
                    for r in range(nx):
                        ph[r] = s * P[r, 0] + P[r, ni]
                    Sk = s * ph[0] + ph[ni] + Rk
                    nis = nu * nu / Sk
                    status = 2
                    nrej = 0
                    run_t = 0.0
                else:
                    status = 1
            else:
                nrej = 0
                run_t = 0.0
                if rmul[k] > 1.0:
                    status = 5
            if store:
                for r in range(nx):
                    Xp[k, r] = x[r]
                    for c in range(nx):
                        Pp[k, r, c] = P[r, c]
                NU[k] = nu if k > 0 else np.nan
                S[k] = Sk
                ST[k] = status
            if k > 0 and status != 1 and status != 4:   # ok, reanchored, de-weighted: update
                # (none at k = 0: the prior is that of the first baro sample itself)
                ll += _ll_term(Sk, nis, huber, kappa)
                _update(x, P, ph, kg, Sk, nu, nx)
                if store:
                    for r in range(nx):
                        K[k, r] = kg[r]
            elif store:
                for r in range(nx):
                    K[k, r] = np.nan
            # ---- zero-velocity update at rest: H = e_v, z = 0
            if still[k]:
                for r in range(nx):
                    ph[r] = P[r, 1]
                Sz = ph[1] + rz
                nuz = -x[1]
                ll += _ll_term(Sz, nuz * nuz / Sz, huber, kappa)
                _update(x, P, ph, kg, Sz, nuz, nx)
            # ---- reference updates mapped to this epoch: H = [1, d, 0.., 1]
            while ir < nref and ref_k[ir] == k:
                d = ref_dt[ir]
                ic = nx - 1
                for r in range(nx):
                    ph[r] = P[r, 0] + d * P[r, 1] + P[r, ic]
                Sr = ph[0] + d * ph[1] + ph[ic] + Rr * ref_w[ir]
                nur = ref_z[ir] - (x[0] + d * x[1] + x[ic])
                ll += _ll_term(Sr, nur * nur / Sr, huber, kappa)
                _update(x, P, ph, kg, Sr, nur, nx)
                ir += 1
            if store:
                for r in range(nx):
                    Xf[k, r] = x[r]
                    for c in range(nx):
                        Pf[k, r, c] = P[r, c]
        return ll

    return _kf


#: (ni, nx) -> the pass for that layout: no bias / bias, no reference / reference
_KF = {(ni, nx): _kf_kernel(ni, nx) for ni in (2, 3) for nx in (ni + 2, ni + 3)}


def _rts_kernel(ni: int, nx: int):
    """The RTS smoother compiled for one state layout, as :func:`_kf_kernel`."""

    @njit(cache=True)
    def _rts(dt, still, A, Sb, beta, omega, sigma2, Xp, Xf, Pp, Pf, Xs, Ps, sum_hh):
        """Rauch-Tung-Striebel over one run: Xs, Ps from the filter's stored Xp, Xf, Pp, Pf.

        sum_hh[0] receives the sum over every pair of epochs (i, j) of the smoothed altitude
        errors' covariance (the variance of their mean, times m^2), from P(k, j) = C_k P(k+1, j)
        for k < j: U_k = sum_{j >= k} P(k, j) e_h = Ps_k e_h + C_k U_{k+1}."""
        m = Xf.shape[0]
        Phi = np.zeros((nx, nx))
        PhiS = np.zeros((nx, nx))
        PhiU = Phi
        tmp = np.zeros(7)
        C = np.zeros((nx, nx))
        B = np.zeros((nx, nx))
        dx = np.zeros(nx)
        dP = np.zeros((nx, nx))
        L = np.zeros((nx, nx))
        y = np.zeros(nx)
        U = np.zeros(nx)
        U1 = np.zeros(nx)
        for r in range(nx):
            Xs[m - 1, r] = Xf[m - 1, r]
            for c in range(nx):
                Ps[m - 1, r, c] = Pf[m - 1, r, c]
            U[r] = Pf[m - 1, r, 0]
        tot = U[0]
        # the transitions of the last two intervals met: a log's baro intervals mostly
        # alternate between two values (the hour log: 13 computed instead of 39 000)
        Phi2 = np.zeros((2, nx, nx))
        Q = np.zeros((nx, nx))
        d2 = np.full(2, -1.0)
        last = 0
        for k in range(m - 2, -1, -1):
            d = dt[k + 1]
            if d != d2[last]:
                last = 1 - last
                if d != d2[last]:
                    _transition(d, ni, nx, A, Sb, beta, omega, sigma2, 0.0, Phi2[last], Q, tmp)
                    d2[last] = d
                Phi = Phi2[last]
            if still[k + 1]:
                # at rest the INS block is the identity (kernel _kf)
                for r in range(nx):
                    for c in range(nx):
                        PhiS[r, c] = Phi[r, c]
                for r in range(ni):
                    for c in range(nx):
                        PhiS[r, c] = 1.0 if r == c else 0.0
                        PhiS[c, r] = 1.0 if r == c else 0.0
                PhiU = PhiS
            else:
                PhiU = Phi
            # B = Pf Phi^T  (n x n);  C = B Pp^{-1}  ->  C^T = Pp^{-1} B^T (Pp symmetric)
            for r in range(nx):
                for c in range(nx):
                    acc = 0.0
                    for q in range(nx):
                        acc += Pf[k, r, q] * PhiU[c, q]
                    B[r, c] = acc
            # C = B Pp^{-1}: Cholesky of Pp (small, in place of LAPACK's call overhead).  A pivot
            # lost to rounding (a state fixed by the others: omega = 0 makes the two baro states
            # one) is dropped: that direction carries no information back (a pseudo-inverse)
            for r in range(nx):
                for c in range(r + 1):
                    acc = Pp[k + 1, r, c]
                    for q in range(c):
                        acc -= L[r, q] * L[c, q]
                    if r == c:
                        if acc > 1e-9 * Pp[k + 1, r, r] and acc > 0.0:
                            L[r, r] = math.sqrt(acc)
                        else:
                            L[r, r] = 0.0
                    elif L[c, c] > 0.0:
                        L[r, c] = acc / L[c, c]
                    else:
                        L[r, c] = 0.0
            for i in range(nx):          # row i of C solves C_i Pp = B_i: L L^T C_i^T = B_i^T
                for r in range(nx):
                    if L[r, r] == 0.0:
                        y[r] = 0.0
                        continue
                    acc = B[i, r]
                    for q in range(r):
                        acc -= L[r, q] * y[q]
                    y[r] = acc / L[r, r]
                for r in range(nx - 1, -1, -1):
                    if L[r, r] == 0.0:
                        C[i, r] = 0.0
                        continue
                    acc = y[r]
                    for q in range(r + 1, nx):
                        acc -= L[q, r] * C[i, q]
                    C[i, r] = acc / L[r, r]
            for r in range(nx):
                dx[r] = Xs[k + 1, r] - Xp[k + 1, r]
            for r in range(nx):
                acc = Xf[k, r]
                for c in range(nx):
                    acc += C[r, c] * dx[c]
                Xs[k, r] = acc
            for r in range(nx):
                for c in range(nx):
                    dP[r, c] = Ps[k + 1, r, c] - Pp[k + 1, r, c]
            for r in range(nx):
                for c in range(nx):
                    acc = 0.0
                    for q in range(nx):
                        acc += C[r, q] * dP[q, c]
                    B[r, c] = acc
            for r in range(nx):
                for c in range(r, nx):
                    acc = Pf[k, r, c]
                    for q in range(nx):
                        acc += B[r, q] * C[c, q]
                    Ps[k, r, c] = acc
                    Ps[k, c, r] = acc
            # smoothing never adds variance: a diagonal below zero or above the filter's is
            # rounding from a near-singular prediction (two baro states nearly one): keep the
            # filter's moments there, the safe side
            bad = False
            for r in range(nx):
                if not (-1e-12 <= Ps[k, r, r] <= Pf[k, r, r] * (1.0 + 1e-6) + 1e-12):
                    bad = True
            if bad:
                for r in range(nx):
                    Xs[k, r] = Xf[k, r]
                    for c in range(nx):
                        Ps[k, r, c] = Pf[k, r, c]
                        C[r, c] = 0.0
            for r in range(nx):
                acc = Ps[k, r, 0]
                for c in range(nx):
                    acc += C[r, c] * U[c]
                U1[r] = acc
            for r in range(nx):
                U[r] = U1[r]
            tot += 2.0 * U[0] - Ps[k, 0, 0]
        sum_hh[0] = tot

    return _rts


_RTS = {(ni, nx): _rts_kernel(ni, nx) for ni, nx in _KF}


# ------------------------------------------------------------------------------ public pieces
@dataclass(frozen=True)
class Epochs:
    """One run of the linear system (no logging gap inside): the baro epochs and increments.

    t_s, z_m : (m,) epoch times and baro altitudes; dt_s, dh_m, dv_mps : (m,) increments over
    the interval ending at each epoch (element 0 unused); q_extra : (m, 3) extra INS process
    noise [q_hh m^2, q_hv m^2/s, q_vv m^2/s^2] added at each epoch; r_mult : (m,) multiplier
    of R (ground effect; negative: no update); v0_mps, v0_var : initial
    vertical speed and its extra variance.
    """

    t_s: np.ndarray
    z_m: np.ndarray
    dt_s: np.ndarray
    dh_m: np.ndarray
    dv_mps: np.ndarray
    q_extra: np.ndarray
    r_mult: np.ndarray
    v0_mps: float = 0.0
    v0_var: float = 0.0
    pivot_m: float | None = None      # baro altitude at which the scale pivots (None: z_m[0])
    still: np.ndarray | None = None   # (m,) int8: the interval ending at the epoch is at rest
    reg: dict | None = None           # physics regressors (core/physics.py) on the epochs
    hag_m: np.ndarray | None = None   # height above ground on the epochs (the ground effect)

    def baro(self, p) -> np.ndarray:
        """The baro altitude with the physics terms of p taken off (z_m itself without them)."""
        if self.reg is None:
            return self.z_m
        corr = None
        for k, u in self.reg.items():
            c = getattr(p, k, 0.0)
            if c:
                corr = c * u if corr is None else corr + c * u
        if p.ground_offset_m and self.hag_m is not None:
            g = p.ground_offset_m * np.exp(-self.hag_m / max(p.ground_height_m, 1e-3))
            corr = g if corr is None else corr + g
        return self.z_m if corr is None else self.z_m - corr

    def still_mask(self) -> np.ndarray:
        if self.still is None:
            return np.zeros(len(self.t_s), np.int8)
        return self.still

    def __len__(self):
        return len(self.t_s)

    @property
    def pivot(self) -> float:
        return float(self.z_m[0]) if self.pivot_m is None else float(self.pivot_m)


@dataclass(frozen=True)
class Prior:
    """Initial uncertainty beyond the first baro sample: altitude, speed, bias (SI)."""

    init_alt_std_m: float = 1.0
    init_vz_std_mps: float = 0.5
    bias_init_std_mps2: float = 0.2
    ref_datum_std_m: float = 1e3


def initial(ep: Epochs, p: NoiseParams, prior: Prior, with_bias: bool, ref_z0: float | None):
    """(x0, P0) at the first epoch: h from the first baro sample (z0 = h + x1 + n at s's pivot),
    so the altitude error is x1 + n (+ the extra init std), correlated with the baro states."""
    ni = 3 if with_bias else 2
    nx = ni + 2 + (ref_z0 is not None)
    z0 = float(ep.baro(p)[0])
    zp = ep.pivot
    x = np.zeros(nx)
    x[0] = zp + (z0 - zp) / p.scale
    x[1] = ep.v0_mps
    P = np.zeros((nx, nx))
    a2 = p.beta_per_s ** 2 + p.omega_rad_per_s ** 2
    cc = math.sqrt(a2) - 2.0 * p.beta_per_s
    Pb = p.sigma2_m2 * np.array([[1.0, -p.beta_per_s], [-p.beta_per_s, 0.5 * (a2 + cc * cc)]])
    s = p.scale
    # h_hat - h = (x1 + n) / s (first sample at the pivot), x1_hat - x1 = -x1
    P[0, 0] = (Pb[0, 0] + p.white_noise_std_m ** 2) / (s * s) + prior.init_alt_std_m ** 2
    P[ni:ni + 2, ni:ni + 2] = Pb
    P[0, ni:ni + 2] = -Pb[0, :] / s
    P[ni:ni + 2, 0] = -Pb[:, 0] / s
    P[1, 1] = prior.init_vz_std_mps ** 2 + ep.v0_var
    if with_bias:
        P[2, 2] = prior.bias_init_std_mps2 ** 2
    if ref_z0 is not None:
        x[-1] = ref_z0 - x[0]
        P[-1, -1] = prior.ref_datum_std_m ** 2
    return x, P


@dataclass
class Reference:
    """Reference samples mapped to epochs of a run: epoch index, time after it (s), value (m),
    and optionally each one's variance weight (w: R of the sample / R; None: all 1)."""

    k: np.ndarray
    dt_s: np.ndarray
    z_m: np.ndarray
    w: np.ndarray | None = None

    @classmethod
    def empty(cls):
        return cls(np.zeros(0, np.int64), np.zeros(0), np.zeros(0))

    @classmethod
    def map_to(cls, t_epoch_s, t_ref_s, alt_ref_m, max_per_epoch=None, w=None):
        """Each reference sample inside the run goes to the epoch nearest before it (w: its
        variance weight, carried along)."""
        t_ref = np.asarray(t_ref_s, float)
        z = np.asarray(alt_ref_m, float)
        ok = np.isfinite(t_ref) & np.isfinite(z) & (t_ref >= t_epoch_s[0]) & (t_ref <= t_epoch_s[-1])
        t_ref, z = t_ref[ok], z[ok]
        w = None if w is None else np.asarray(w, float)[ok]
        k = np.searchsorted(t_epoch_s, t_ref, side="right") - 1
        k = np.clip(k, 0, len(t_epoch_s) - 1)
        o = np.argsort(k, kind="stable")
        k, d, z = k[o].astype(np.int64), (t_ref - t_epoch_s[k])[o], z[o]
        w = None if w is None else w[o]
        if max_per_epoch is not None and len(k):
            first = np.r_[True, k[1:] != k[:-1]]      # one sample per epoch (decimated runs)
            k, d, z = k[first], d[first], z[first]
            w = None if w is None else w[first]
        return cls(k, d, z, w)

    def __len__(self):
        return len(self.k)


def loglik(ep: Epochs, p: NoiseParams, prior: Prior, with_bias: bool, policy: Policy,
           ref: Reference | None = None) -> float:
    """Innovation log-likelihood of one run (baro, and reference when given)."""
    has_ref = ref is not None and len(ref) > 0
    x0, P0 = initial(ep, p, prior, with_bias, float(ref.z_m[0]) if has_ref else None)
    ni = 3 if with_bias else 2
    nx = len(x0)
    r = ref if has_ref else Reference.empty()
    e1, e2, e3 = np.zeros((1, 1)), np.zeros((1, 1, 1)), np.zeros(1)
    e2d = np.zeros((1, 1))
    kf = _KF[(ni, nx)]
    return float(kf(ep.dt_s, ep.dh_m, ep.dv_mps, ep.baro(p), ep.q_extra, ep.r_mult, ep.still_mask(),
                     ZUPT_R_M2PS2, x0, P0,
                     p.accel_psd_m2_per_s3, p.bias_psd_m2_per_s5 if with_bias else 0.0,
                     p.beta_per_s, p.omega_rad_per_s, p.sigma2_m2, p.white_noise_std_m ** 2,
                     p.scale, ep.pivot, r.k, r.dt_s - p.ref_delay_s, r.z_m,
                     np.ones(len(r.k)) if r.w is None else r.w, p.ref_white_std_m ** 2,
                     p.ref_rw_psd_m2_per_s, policy.gate_nis, policy.max_reject,
                     policy.huber_nis, False, e2d, e2d, e2, e2, e1, e3, e3,
                     np.zeros(1, np.int8)))


@dataclass(frozen=True)
class RunTrack:
    """Filter (and smoother) output of one run (m epochs, n states, total state)."""

    t_s: np.ndarray
    z_m: np.ndarray
    Xp: np.ndarray
    Xf: np.ndarray
    Pp: np.ndarray
    Pf: np.ndarray
    K: np.ndarray
    innovation_m: np.ndarray
    S_m2: np.ndarray
    status: np.ndarray
    Xs: np.ndarray | None = None
    Ps: np.ndarray | None = None
    R_m2: float = 0.0
    sum_cov_hh_m2: float = math.nan   # sum over all epoch pairs of the smoothed altitude errors' covariance


def run(ep: Epochs, p: NoiseParams, prior: Prior, with_bias: bool, policy: Policy,
        smooth: bool = True) -> RunTrack:
    """Filter one run (no reference) and, with smooth, the RTS smoother over it."""
    x0, P0 = initial(ep, p, prior, with_bias, None)
    ni = 3 if with_bias else 2
    nx = len(x0)
    m = len(ep)
    Xp, Xf = np.empty((m, nx)), np.empty((m, nx))
    Pp, Pf = np.empty((m, nx, nx)), np.empty((m, nx, nx))
    K = np.empty((m, nx))
    nu, S = np.empty(m), np.empty(m)
    st = np.zeros(m, np.int8)
    r = Reference.empty()
    Sb = p.bias_psd_m2_per_s5 if with_bias else 0.0
    kf = _KF[(ni, nx)]
    kf(ep.dt_s, ep.dh_m, ep.dv_mps, ep.baro(p), ep.q_extra, ep.r_mult, ep.still_mask(), ZUPT_R_M2PS2,
       x0, P0,
       p.accel_psd_m2_per_s3, Sb, p.beta_per_s, p.omega_rad_per_s, p.sigma2_m2,
       p.white_noise_std_m ** 2, p.scale, ep.pivot, r.k, r.dt_s, r.z_m, np.zeros(0), 1.0, 0.0,
       policy.gate_nis, policy.max_reject, policy.huber_nis, True, Xp, Xf, Pp, Pf, K, nu, S, st)
    Xs = Ps = None
    if smooth and m >= 2:
        Xs, Ps = np.empty((m, nx)), np.empty((m, nx, nx))
        sum_hh = np.zeros(1)
        _RTS[(ni, nx)](ep.dt_s, ep.still_mask(), p.accel_psd_m2_per_s3, Sb, p.beta_per_s, p.omega_rad_per_s,
                       p.sigma2_m2, Xp, Xf, Pp, Pf, Xs, Ps, sum_hh)
        cov_sum = float(sum_hh[0])
    elif smooth:
        Xs, Ps = Xf.copy(), Pf.copy()
        cov_sum = float(Pf[0, 0, 0]) if m else math.nan
    else:
        cov_sum = math.nan
    return RunTrack(t_s=ep.t_s, z_m=ep.z_m, Xp=Xp, Xf=Xf, Pp=Pp, Pf=Pf, K=K, innovation_m=nu,
                    S_m2=S, status=st, Xs=Xs, Ps=Ps, R_m2=p.white_noise_std_m ** 2,
                    sum_cov_hh_m2=cov_sum)
