"""The filter engine: the vertical channel as a linear system at the baro rate, one Kalman pass
per run (its innovation log-likelihood, or every epoch's moments), the fault policy, and the
RTS smoother.  fuse's Kalman models run here; the identification maximises :func:`loglik`.

Why a total-state form.  The paper's feedback filter (core/fusion.py) linearises the INS about
its own corrected trajectory.  Between two baro epochs the INS adds the increments of the
measured specific force, which do not depend on the estimate (estimate/epochs.py):

    dv_k = int_{t_{k-1}}^{t_k} (-f_down - g) dt,     dh_k = int int (-f_down - g) dt dt

The true altitude and speed then follow  h_k = h_{k-1} + v_{k-1} dt + dh_k - b dt^2/2 + noise,
v_k = v_{k-1} + dv_k - b dt + noise:  a linear system with a known input, whose Kalman filter
is the feedback filter (same gains, same innovations up to the gravity linearisation; a test
checks them against core/fusion.py).  The measurement sequence does not depend on the noise
parameters, so the innovation log-likelihood costs one pass of a 4-6 state filter at the baro
rate.  The states are estimate/layout.py's.

Baro measurement: z = z0 + s (h - z0) + x1 + n, n ~ N(0, R); s the baro scale factor (baro
height change / true height change), z0 the pivot of the scale (the first baro sample).  A
physics coefficient of the parameter table (estimate/params.py ``term``) enters as a known
offset of z: the epochs' ``z_m`` minus the terms (:func:`baro_offset`).

Inputs, packed: a run's epoch arrays (:class:`EpochArrays`), the parameter vector (``PAR_*``
indices, :func:`pack_params`), the reference samples (:class:`RefArrays`) and the output arrays
(:class:`TrackArrays`).  A new per-epoch input is a field of EpochArrays; a new measurement an
update beside :func:`_baro_innovation` and :func:`_reference_updates`.

Fault policy, one, for every Kalman pass (``Policy``):
* an innovation whose NIS exceeds the gate is rejected (status REJECTED), for at most
  ``max_reject`` epochs in a row; then the INS is re-anchored: its altitude and speed variances
  are inflated by what the run of innovations says (nu^2, and (nu / run length)^2) and the
  update is taken (REANCHORED), so a wrong INS (impact, clipping, vibration) never drags the
  altitude away from a good baro;
* ground effect: the caller's per-epoch multiplier of R (:func:`ground_effect_r_mult`): above 1
  the update is de-weighted (DEWEIGHTED, never gated), negative skips it (SKIPPED);
* epochs flagged by the caller (accelerometer saturation, IMU gaps) carry extra process noise
  (``q_extra``); logging gaps split the log into runs (estimate/epochs.py), each its own pass.
Status codes: core/status.py's ``Status``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..core._kf_prims import baro_phi_q as _baro_phi_q, ins_phi_q  # the closed forms, once
from ..core._nb import njit
from ..core.status import Status
from .layout import StateLayout

# the codes the passes write (module-level ints: numba compiles them as constants)
_OK = int(Status.OK)
_REJECTED = int(Status.REJECTED)
_REANCHORED = int(Status.REANCHORED)
_SKIPPED = int(Status.SKIPPED)
_DEWEIGHTED = int(Status.DEWEIGHTED)

#: the parameter vector of a pass (pack_params): indices; from PAR_Q0 on, the PSD of each
#: random-walk state in state order (the model's walks, then the reference datum's)
(PAR_A, PAR_SB, PAR_BETA, PAR_OMEGA, PAR_SIGMA2, PAR_R, PAR_SCALE, PAR_PIVOT, PAR_R_REF,
 PAR_GATE, PAR_MAX_REJECT, PAR_HUBER, PAR_Q0) = range(13)


class EpochArrays(NamedTuple):
    """A run's per-epoch inputs as the passes read them (m epochs; see :class:`Epochs`)."""

    dt: np.ndarray
    dh: np.ndarray
    dv: np.ndarray
    z: np.ndarray
    qx: np.ndarray
    rmul: np.ndarray
    still: np.ndarray


class RefArrays(NamedTuple):
    """Reference samples of a run: epoch index, time after it less the delay (s), value (m),
    variance weight."""

    k: np.ndarray
    dt: np.ndarray
    z: np.ndarray
    w: np.ndarray


class TrackArrays(NamedTuple):
    """A pass's per-epoch outputs (m epochs, nx states); 1-element stand-ins when only the
    likelihood is wanted."""

    Xp: np.ndarray
    Xf: np.ndarray
    Pp: np.ndarray
    Pf: np.ndarray
    K: np.ndarray
    nu: np.ndarray
    S: np.ndarray
    status: np.ndarray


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


def ground_effect_r_mult(z_m, band_m: float, skip: bool, scale: float) -> np.ndarray:
    """The per-epoch multiplier of R of the ground-effect policy: baro samples less than
    ``band_m`` above the first one are skipped (-1) or de-weighted (``scale``); the first epoch
    never (the filter starts there).  band 0: ones."""
    rmul = np.ones(len(z_m))
    if band_m > 0:
        near = (z_m - z_m[0]) < band_m
        rmul[near] = -1.0 if skip else scale
        rmul[0] = 1.0
    return rmul


# ------------------------------------------------------------------------------ the pass
@njit(cache=True)
def _transition(dt, ni, nx, par, Phi, Q, tmp):
    """(Phi, Q) over dt into Phi, Q: the INS block, the baro pair, the random walks (the
    model's, the reference datum's)."""
    A = par[PAR_A]
    ins_phi_q(dt, nx, ni, A, par[PAR_SB], Phi, Q)
    _baro_phi_q(dt, par[PAR_BETA], par[PAR_OMEGA], par[PAR_SIGMA2], tmp)
    Phi[ni, ni] = tmp[0]
    Phi[ni, ni + 1] = tmp[1]
    Phi[ni + 1, ni] = tmp[2]
    Phi[ni + 1, ni + 1] = tmp[3]
    Q[ni, ni] = tmp[4]
    Q[ni, ni + 1] = tmp[5]
    Q[ni + 1, ni] = tmp[5]
    Q[ni + 1, ni + 1] = tmp[6]
    for j in range(ni + 2, nx):          # the random walks
        Phi[j, j] = 1.0
        Q[j, j] = par[PAR_Q0 + j - (ni + 2)] * dt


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


#: the zero-velocity pseudo-measurement at rest: its variance, (1 cm/s)^2
ZUPT_R_M2PS2 = 1e-4
_NSLOT = 256      # the pass's table of transitions (a power of 2), probed linearly _NPROBE deep
_NPROBE = 4


@njit(cache=True, inline="always")
def _transition_table(nx):
    """An empty table of transitions for :func:`_cached_transition`: (keys, Phi's, Q's, a
    float64 and its int64 view, work)."""
    fbits = np.empty(1)
    return (np.full(_NSLOT, np.nan), np.empty((_NSLOT, nx, nx)), np.empty((_NSLOT, nx, nx)),
            fbits, fbits.view(np.int64), np.zeros(7))


@njit(cache=True, inline="always")
def _cached_transition(d, ni, nx, par, table):
    """The slot of the table (:func:`_transition_table`) that holds (Phi, Q) over d, computed
    there if it is new.  The table is keyed by d's bits: a log's baro intervals take a few
    distinct values (a subset's a few hundred) but change at every other epoch, and the closed
    forms cost more than the rest of the step."""
    keys, PhiT, QT, fbits, ibits, tmp = table
    fbits[0] = d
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
        _transition(d, ni, nx, par, PhiT[slot], QT[slot], tmp)
        keys[slot] = d
        break
    return slot


@njit(cache=True, inline="always")
def _predict(x, P, Phi, Q, inc, ni, nx, d, w):
    """x <- Phi x + (dh, dv);  P <- Phi P Phi^T + Q + the epoch's extra INS noise;
    ``inc`` = (dh, dv, q_hh, q_hv, q_vv) of the epoch (scalars: see _baro_innovation)."""
    dh, dv, q00, q01, q11 = inc
    for r in range(nx):
        acc = 0.0
        for c in range(nx):
            acc += Phi[r, c] * x[c]
        w[r] = acc
    for r in range(nx):
        x[r] = w[r]
    x[0] += dh
    x[1] += dv
    _phi_left(P, ni, nx, d, Phi)
    _phi_right(P, ni, nx, d, Phi)
    for r in range(nx):
        for c in range(nx):
            P[r, c] += Q[r, c]
    P[0, 0] += q00
    P[0, 1] += q01
    P[1, 0] += q01
    P[1, 1] += q11


@njit(cache=True, inline="always")
def _predict_at_rest(x, P, Phi, Q, ni, nx, d, w, sb):
    """At rest the INS does not move: its states held, no INS process noise but the bias walk
    (``sb`` its PSD); the baro error and the walks evolve as ever."""
    for r in range(ni, nx):
        acc = 0.0
        for c in range(ni, nx):
            acc += Phi[r, c] * x[c]
        w[r] = acc
    for r in range(ni, nx):
        x[r] = w[r]
    _phi_left(P, ni, nx, 0.0, Phi)
    _phi_right(P, ni, nx, 0.0, Phi)
    for r in range(ni, nx):
        for c in range(ni, nx):
            P[r, c] += Q[r, c]
    if ni == 3:
        P[2, 2] += sb * d


@njit(cache=True, inline="always")
def _zero_velocity(x, P, ph, kg, nx, huber, kappa):
    """The zero-velocity update at rest (H = e_v, z = 0, R = ZUPT_R_M2PS2): its
    log-likelihood term."""
    for r in range(nx):
        ph[r] = P[r, 1]
    Sz = ph[1] + ZUPT_R_M2PS2
    nuz = -x[1]
    ll = _ll_term(Sz, nuz * nuz / Sz, huber, kappa)
    _update(x, P, ph, kg, Sz, nuz, nx)
    return ll


@njit(cache=True, inline="always")
def _baro_ph(P, ph, s, ni, nx, nbw):
    """ph = P H^T of the baro measurement, H = [s, 0, (0), 1, 0, (1 on each of the nbw walks
    on the baro), (0)]; returns H P H^T."""
    for r in range(nx):
        ph[r] = s * P[r, 0] + P[r, ni]
        for i in range(ni + 2, ni + 2 + nbw):
            ph[r] += P[r, i]
    hph = s * ph[0] + ph[ni]
    for i in range(ni + 2, ni + 2 + nbw):
        hph += ph[i]
    return hph


@njit(cache=True, inline="always")
def _baro_innovation(x, P, ph, meas, pol, run, ni, nx, nbw):
    """The baro innovation under the fault policy: (nu, S, NIS, status, run), ph its P H^T.
    ``meas`` = (z, R multiplier, dt, at rest, k) of the epoch; ``pol`` = (scale, pivot, R, gate
    NIS, outliers in a row before re-anchoring); ``run`` = (outliers in a row, their duration),
    carried between epochs.  A re-anchoring inflates P before the update (see the module doc).
    Scalars in tuples, not ``par``: an array element would be read again after every store
    into P (an array that may alias it), ~1.5x the pass's time."""
    z, rm, dtk, still, k = meas
    s, z0, R, gate_nis, max_reject = pol
    nrej, run_t = run
    pred = z0 + s * (x[0] - z0) + x[ni]
    for i in range(ni + 2, ni + 2 + nbw):
        pred += x[i]
    nu = z - pred
    Rk = R * rm if rm > 0 else R
    Sk = _baro_ph(P, ph, s, ni, nx, nbw) + Rk
    nis = nu * nu / Sk
    status = _OK
    if rm < 0:
        status = _SKIPPED
    elif k > 0 and nis > gate_nis and rm <= 1.0:
        nrej += 1.0
        run_t += dtk
        if nrej > max_reject:
            # re-anchor: the INS is wrong, not the baro; inflate its variances by what the
            # run of innovations says, then take the update
            if still:
                # at rest the INS is right: the baro has stepped (re-zeroed)
                P[ni, ni] += nu * nu
            else:
                vr = nu / max(run_t, dtk)
                P[0, 0] += nu * nu
                P[1, 1] += vr * vr
            Sk = _baro_ph(P, ph, s, ni, nx, nbw) + Rk
            nis = nu * nu / Sk
            status = _REANCHORED
            nrej = 0.0
            run_t = 0.0
        else:
            status = _REJECTED
    else:
        nrej = 0.0
        run_t = 0.0
        if rm > 1.0:
            status = _DEWEIGHTED
    return nu, Sk, nis, status, (nrej, run_t)


@njit(cache=True, inline="always")
def _reference_updates(x, P, ref, k, ir, rpar, ph, kg, ll, nx):
    """The reference samples mapped to epoch k (from index ir on), each an update with
    H = [1, d, 0.., 1] (d: its time after the epoch): returns (next ir, ll with their terms).
    ``rpar`` = (R of the reference, Huber NIS, kappa)."""
    Rr, huber, kappa = rpar
    ic = nx - 1
    while ir < len(ref.k) and ref.k[ir] == k:
        d = ref.dt[ir]
        for r in range(nx):
            ph[r] = P[r, 0] + d * P[r, 1] + P[r, ic]
        Sr = ph[0] + d * ph[1] + ph[ic] + Rr * ref.w[ir]
        nur = ref.z[ir] - (x[0] + d * x[1] + x[ic])
        ll += _ll_term(Sr, nur * nur / Sr, huber, kappa)
        _update(x, P, ph, kg, Sr, nur, nx)
        ir += 1
    return ir, ll


@njit(cache=True, inline="always")
def _store(X, PP, k, x, P, nx):
    """The epoch's moments into the outputs (X, PP: predicted or filtered)."""
    for r in range(nx):
        X[k, r] = x[r]
        for c in range(nx):
            PP[k, r, c] = P[r, c]


def _kf_kernel(ni: int, nx: int, nbw: int):
    """The pass compiled for one state layout: ni INS states, nx in all, nbw random walks on
    the baro after the baro pair (closure constants).
    With the sizes known numba unrolls the small matrix loops, ~2x faster than one kernel
    taking them as arguments; the arithmetic is that of the generic loops, operation for
    operation (no fast-math), so the results are the same to the bit."""

    @njit(cache=True, nogil=True)
    def _kf(ep, x0, P0, par, ref, out, store):
        """One pass over a run (EpochArrays ``ep`` from (x0, P0), parameters ``par``, reference
        samples ``ref``); returns the innovation log-likelihood (baro and reference updates);
        with ``store`` writes every epoch's moments into ``out`` (TrackArrays)."""
        x = x0.copy()
        P = P0.copy()
        table = _transition_table(nx)
        ph = np.zeros(nx)
        kg = np.zeros(nx)
        # the parameters as scalars, once (see _baro_innovation)
        sb = par[PAR_SB]
        pol = (par[PAR_SCALE], par[PAR_PIVOT], par[PAR_R], par[PAR_GATE], par[PAR_MAX_REJECT])
        huber = par[PAR_HUBER]
        kappa = math.erf(math.sqrt(0.5 * huber))   # 1 with no Huber (huber = inf)
        rpar = (par[PAR_R_REF], huber, kappa)
        dt, dh, dv, z, qx, rmul, still = ep
        Xp, Xf, Pp, Pf, K, NU, S, ST = out
        run = (0.0, 0.0)
        ll = 0.0
        dt_last = -1.0
        Phi, Q = table[1][0], table[2][0]
        ir = 0
        for k in range(len(z)):
            if k > 0:
                d = dt[k]
                if d != dt_last:
                    slot = _cached_transition(d, ni, nx, par, table)
                    Phi, Q = table[1][slot], table[2][slot]
                    dt_last = d
                if still[k]:
                    _predict_at_rest(x, P, Phi, Q, ni, nx, d, kg, sb)
                else:
                    _predict(x, P, Phi, Q, (dh[k], dv[k], qx[k, 0], qx[k, 1], qx[k, 2]), ni, nx,
                             d, kg)
            nu, Sk, nis, status, run = _baro_innovation(
                x, P, ph, (z[k], rmul[k], dt[k], still[k], k), pol, run, ni, nx, nbw)
            if store:
                _store(Xp, Pp, k, x, P, nx)
                NU[k] = nu if k > 0 else np.nan
                S[k] = Sk
                ST[k] = status
            if k > 0 and status != _REJECTED and status != _SKIPPED:
                # ok, reanchored, de-weighted: update (none at k = 0: the prior is that of the
                # first baro sample itself)
                ll += _ll_term(Sk, nis, huber, kappa)
                _update(x, P, ph, kg, Sk, nu, nx)
                if store:
                    for r in range(nx):
                        K[k, r] = kg[r]
            elif store:
                for r in range(nx):
                    K[k, r] = np.nan
            if still[k]:
                ll += _zero_velocity(x, P, ph, kg, nx, huber, kappa)
            ir, ll = _reference_updates(x, P, ref, k, ir, rpar, ph, kg, ll, nx)
            if store:
                _store(Xf, Pf, k, x, P, nx)
        return ll

    return _kf


#: StateLayout.kernel_key -> the pass for that layout (the paper's models, with and without
#: the reference datum, made at import; others on first use)
_KF = {(ni, nx, 0): _kf_kernel(ni, nx, 0) for ni in (2, 3) for nx in (ni + 2, ni + 3)}


def _kf_for(key):
    if key not in _KF:
        _KF[key] = _kf_kernel(*key)
    return _KF[key]


# ------------------------------------------------------------------------------ the smoother
@njit(cache=True, inline="always")
def _matmul(A, B, out, nx):
    """out = A B (nx x nx), each entry summed over q in order."""
    for r in range(nx):
        for c in range(nx):
            acc = 0.0
            for q in range(nx):
                acc += A[r, q] * B[q, c]
            out[r, c] = acc


@njit(cache=True, inline="always")
def _rts_gain(Pf, Pp, Phi, C, work, nx):
    """C = Pf Phi^T Pp^{-1} (``work`` = (B, L, y) scratch).  Pp by a small Cholesky in place of
    LAPACK's call overhead; a pivot lost to rounding (a state fixed by the others: omega = 0
    makes the two baro states one) is dropped: that direction carries no information back (a
    pseudo-inverse)."""
    B, L, y = work
    # B = Pf Phi^T  (n x n);  C = B Pp^{-1}  ->  C^T = Pp^{-1} B^T (Pp symmetric)
    _matmul(Pf, Phi.T, B, nx)
    for r in range(nx):
        for c in range(r + 1):
            acc = Pp[r, c]
            for q in range(c):
                acc -= L[r, q] * L[c, q]
            if r == c:
                if acc > 1e-9 * Pp[r, r] and acc > 0.0:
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


@njit(cache=True, inline="always")
def _rts_step(tr, k, C, Xs, Ps, work, nx):
    """Xs[k], Ps[k] from epoch k + 1's smoothed moments with the gain C; a smoothed variance
    below zero or above the filter's is rounding from a near-singular prediction (two baro
    states nearly one): the filter's moments are kept there (and C zeroed), the safe side."""
    dx, dP, B = work
    for r in range(nx):
        dx[r] = Xs[k + 1, r] - tr.Xp[k + 1, r]
    for r in range(nx):
        acc = tr.Xf[k, r]
        for c in range(nx):
            acc += C[r, c] * dx[c]
        Xs[k, r] = acc
    for r in range(nx):
        for c in range(nx):
            dP[r, c] = Ps[k + 1, r, c] - tr.Pp[k + 1, r, c]
    _matmul(C, dP, B, nx)
    for r in range(nx):
        for c in range(r, nx):
            acc = tr.Pf[k, r, c]
            for q in range(nx):
                acc += B[r, q] * C[c, q]
            Ps[k, r, c] = acc
            Ps[k, c, r] = acc
    bad = False
    for r in range(nx):
        if not (-1e-12 <= Ps[k, r, r] <= tr.Pf[k, r, r] * (1.0 + 1e-6) + 1e-12):
            bad = True
    if bad:
        for r in range(nx):
            Xs[k, r] = tr.Xf[k, r]
            for c in range(nx):
                Ps[k, r, c] = tr.Pf[k, r, c]
                C[r, c] = 0.0


@njit(cache=True, inline="always")
def _rest_transition(Phi, PhiS, ni, nx):
    """PhiS = Phi with the INS block the identity (the pass's transition at rest)."""
    for r in range(nx):
        for c in range(nx):
            PhiS[r, c] = Phi[r, c]
    for r in range(ni):
        for c in range(nx):
            PhiS[r, c] = 1.0 if r == c else 0.0
            PhiS[c, r] = 1.0 if r == c else 0.0


def _rts_kernel(ni: int, nx: int):
    """The RTS smoother compiled for one state layout, as :func:`_kf_kernel`."""

    @njit(cache=True)
    def _rts(dt, still, par, tr, Xs, Ps, sum_hh):
        """Rauch-Tung-Striebel over one run: Xs, Ps from the filter's stored moments ``tr``
        (TrackArrays).  sum_hh[0] receives the sum over every pair of epochs (i, j) of the
        smoothed altitude errors' covariance (the variance of their mean, times m^2), from
        P(k, j) = C_k P(k+1, j) for k < j: U_k = sum_{j >= k} P(k, j) e_h = Ps_k e_h + C_k U_{k+1}."""
        m = tr.Xf.shape[0]
        tmp = np.zeros(7)
        C = np.zeros((nx, nx))
        B = np.zeros((nx, nx))
        gain_work = (B, np.zeros((nx, nx)), np.zeros(nx))
        step_work = (np.zeros(nx), np.zeros((nx, nx)), B)
        U = np.zeros(nx)
        U1 = np.zeros(nx)
        for r in range(nx):
            Xs[m - 1, r] = tr.Xf[m - 1, r]
            for c in range(nx):
                Ps[m - 1, r, c] = tr.Pf[m - 1, r, c]
            U[r] = tr.Pf[m - 1, r, 0]
        tot = U[0]
        # the transitions of the last two intervals met: a log's baro intervals mostly
        # alternate between two values (the hour log: 13 computed instead of 39 000)
        Phi2 = np.zeros((2, nx, nx))
        Q = np.zeros((nx, nx))
        d2 = np.full(2, -1.0)
        last = 0
        Phi = Phi2[0]
        PhiS = np.zeros((nx, nx))
        for k in range(m - 2, -1, -1):
            d = dt[k + 1]
            if d != d2[last]:
                last = 1 - last
                if d != d2[last]:
                    _transition(d, ni, nx, par, Phi2[last], Q, tmp)
                    d2[last] = d
                Phi = Phi2[last]
            if still[k + 1]:
                _rest_transition(Phi, PhiS, ni, nx)
                _rts_gain(tr.Pf[k], tr.Pp[k + 1], PhiS, C, gain_work, nx)
            else:
                _rts_gain(tr.Pf[k], tr.Pp[k + 1], Phi, C, gain_work, nx)
            _rts_step(tr, k, C, Xs, Ps, step_work, nx)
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


_RTS = {(ni, nx): _rts_kernel(ni, nx) for ni, nx, _ in _KF}


def _rts_for(ni: int, nx: int):
    if (ni, nx) not in _RTS:
        _RTS[(ni, nx)] = _rts_kernel(ni, nx)
    return _RTS[(ni, nx)]


# ------------------------------------------------------------------------------ public pieces
@dataclass(frozen=True)
class Epochs:
    """One run of the linear system (no logging gap inside): the baro epochs and increments.

    t_s, z_m : (m,) epoch times and baro altitudes; dt_s, dh_m, dv_mps : (m,) increments over
    the interval ending at each epoch (element 0 unused); q_extra : (m, 3) extra INS process
    noise [q_hh m^2, q_hv m^2/s, q_vv m^2/s^2] added at each epoch; r_mult : (m,) multiplier
    of R (ground effect; negative: no update); v0_mps, v0_var : initial vertical speed and
    its extra variance; pivot_m : the baro altitude at which the scale pivots (None: z_m[0]);
    regressors : name -> (m,) known regressors of the baro measurement (the parameter table's
    terms read them), or None.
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
    pivot_m: float | None = None
    regressors: dict | None = None
    still: np.ndarray | None = None   # (m,) int8: the interval ending at the epoch is at rest
    #: what the passes ask for again at every pass (the no-rest mask, the terms this log's
    #: regressors serve); not a field a copy carries over
    _memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __len__(self):
        return len(self.t_s)

    @property
    def pivot(self) -> float:
        return float(self.z_m[0]) if self.pivot_m is None else float(self.pivot_m)

    def arrays(self, p, measured: np.ndarray | None = None) -> EpochArrays:
        """What a pass reads, with NoiseParams ``p``'s terms taken off the baro (``measured``:
        that baro, when the caller has it already)."""
        return EpochArrays(self.dt_s, self.dh_m, self.dv_mps,
                           self.measured(p) if measured is None else measured, self.q_extra,
                           self.r_mult, self.still_mask())

    def still_mask(self) -> np.ndarray:
        """(m,) int8: 1 where the interval ending at the epoch is at rest."""
        if self.still is None:
            if self._memo.get("still") is None:
                self._memo["still"] = np.zeros(len(self.t_s), np.int8)
            return self._memo["still"]
        return self.still

    def measured(self, p) -> np.ndarray:
        """The baro as the filter sees it: z_m less the terms of the parameter table's physics
        coefficients (estimate/params.py) at their values in ``p``."""
        if not self.regressors:
            return self.z_m
        if "terms" not in self._memo:
            self._memo["terms"] = available_terms(self.regressors)
        off = baro_offset(self.regressors, p, self._memo["terms"])
        return self.z_m if off is None else self.z_m - off


def available_terms(regressors: dict) -> tuple:
    """(term, its rows) of the parameter table's terms whose regressors are all in
    ``regressors``, in the order the offset sums them."""
    from . import params as T

    return tuple((t, tuple(T.rows_of(t))) for t in T.terms() if t.available(regressors))


def baro_offset(regressors: dict, p, terms: tuple) -> np.ndarray | None:
    """The baro altitude error the parameter table's terms make at each epoch with their rows'
    values in NoiseParams ``p`` (m), or None when no term applies (``terms``:
    :func:`available_terms` of ``regressors``; a term whose rows are all at their neutral
    value is left out)."""
    off = None
    for term, rows in terms:
        if all(getattr(p, r.name) == r.neutral for r in rows):
            continue
        t = np.asarray(term.offset(regressors, p), float)
        off = t if off is None else off + t
    return off


@dataclass(frozen=True)
class Prior:
    """Initial uncertainty beyond the first baro sample: altitude, speed, bias (SI)."""

    init_alt_std_m: float = 1.0
    init_vz_std_mps: float = 0.5
    bias_init_std_mps2: float = 0.2
    ref_datum_std_m: float = 1e3


def initial(ep: Epochs, p, prior: Prior, layout: StateLayout, ref_z0: float | None,
            measured: np.ndarray | None = None):
    """(x0, P0) at the first epoch: h from the first baro sample (z0 = h + x1 + n at s's pivot),
    so the altitude error is x1 + n (+ the extra init std), correlated with the baro states.
    ``layout`` without its reference datum; ``ref_z0`` the first reference sample (the datum
    follows) or None; ``measured``: ep.measured(p), when the caller has it."""
    ni = layout.n_ins
    nx = len(layout.states) + (ref_z0 is not None)     # (the walks start at 0, known)
    z0 = float((ep.measured(p) if measured is None else measured)[0])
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
    if layout.with_bias:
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
    #: the last pass's arrays (delay -> RefArrays): the delay changes only with the latency
    #: parameter, and a pass's arrays cost 0.25 ms a pass on an hour log's GPS
    _memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)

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

    def arrays(self, delay_s: float) -> RefArrays:
        """What a pass reads, the samples ``delay_s`` late (the kernel does not write them)."""
        got = self._memo.get("arrays")
        if got is None or got[0] != delay_s:
            got = (delay_s, RefArrays(self.k, self.dt_s - delay_s, self.z_m,
                                      np.ones(len(self.k)) if self.w is None else self.w))
            self._memo["arrays"] = got
        return got[1]


def pack_params(p, layout: StateLayout, policy: Policy, pivot: float,
                with_ref: bool) -> np.ndarray:
    """The parameter vector of a pass (``PAR_*``): NoiseParams ``p`` (the bias walk 0 without
    the bias state; the reference's noise ones without a reference), the pivot, the policy,
    the walks' PSDs."""
    walks = layout.walk_psds
    par = np.empty(PAR_Q0 + len(walks) + 1)
    par[PAR_A] = p.accel_psd_m2_per_s3
    par[PAR_SB] = p.bias_psd_m2_per_s5 if layout.with_bias else 0.0
    par[PAR_BETA] = p.beta_per_s
    par[PAR_OMEGA] = p.omega_rad_per_s
    par[PAR_SIGMA2] = p.sigma2_m2
    par[PAR_R] = p.white_noise_std_m ** 2
    par[PAR_SCALE] = p.scale
    par[PAR_PIVOT] = pivot
    par[PAR_R_REF] = p.ref_white_std_m ** 2 if with_ref else 1.0
    par[PAR_GATE] = policy.gate_nis
    par[PAR_MAX_REJECT] = policy.max_reject
    par[PAR_HUBER] = policy.huber_nis
    for i, name in enumerate(walks):
        par[PAR_Q0 + i] = getattr(p, name)
    par[PAR_Q0 + len(walks)] = p.ref_rw_psd_m2_per_s if with_ref else 0.0
    return par


_NO_TRACK = None


def _no_track() -> TrackArrays:
    """1-element stand-ins for a pass that stores nothing (the likelihood's)."""
    global _NO_TRACK
    if _NO_TRACK is None:
        e1, e2, e3 = np.zeros((1, 1)), np.zeros((1, 1, 1)), np.zeros(1)
        _NO_TRACK = TrackArrays(e1, e1, e2, e2, e1, e3, e3, np.zeros(1, np.int8))
    return _NO_TRACK


def loglik(ep: Epochs, p, prior: Prior, layout: StateLayout, policy: Policy,
           ref: Reference | None = None) -> float:
    """Innovation log-likelihood of one run (baro, and reference when given)."""
    has_ref = ref is not None and len(ref) > 0
    z = ep.measured(p)
    x0, P0 = initial(ep, p, prior, layout, float(ref.z_m[0]) if has_ref else None, z)
    r = ref if has_ref else Reference.empty()
    par = pack_params(p, layout, policy, ep.pivot, True)
    kf = _kf_for(layout.with_reference(has_ref).kernel_key)
    return float(kf(ep.arrays(p, z), x0, P0, par, r.arrays(p.ref_delay_s), _no_track(), False))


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


def run(ep: Epochs, p, prior: Prior, layout: StateLayout, policy: Policy,
        smooth: bool = True) -> RunTrack:
    """Filter one run (no reference) and, with smooth, the RTS smoother over it."""
    z = ep.measured(p)
    x0, P0 = initial(ep, p, prior, layout, None, z)
    nx = len(x0)
    m = len(ep)
    out = TrackArrays(np.empty((m, nx)), np.empty((m, nx)), np.empty((m, nx, nx)),
                      np.empty((m, nx, nx)), np.empty((m, nx)), np.empty(m), np.empty(m),
                      np.zeros(m, np.int8))
    par = pack_params(p, layout, policy, ep.pivot, False)
    lay = layout.with_reference(False)
    _kf_for(lay.kernel_key)(ep.arrays(p, z), x0, P0, par, Reference.empty().arrays(0.0), out,
                            True)
    Xs = Ps = None
    if smooth and m >= 2:
        Xs, Ps = np.empty((m, nx)), np.empty((m, nx, nx))
        sum_hh = np.zeros(1)
        _rts_for(lay.n_ins, nx)(ep.dt_s, ep.still_mask(), par, out, Xs, Ps, sum_hh)
        cov_sum = float(sum_hh[0])
    elif smooth:
        Xs, Ps = out.Xf.copy(), out.Pf.copy()
        cov_sum = float(out.Pf[0, 0, 0]) if m else math.nan
    else:
        cov_sum = math.nan
    return RunTrack(t_s=ep.t_s, z_m=ep.z_m, Xp=out.Xp, Xf=out.Xf, Pp=out.Pp, Pf=out.Pf, K=out.K,
                    innovation_m=out.nu, S_m2=out.S, status=out.status, Xs=Xs, Ps=Ps,
                    R_m2=p.white_noise_std_m ** 2, sum_cov_hh_m2=cov_sum)
