"""From aligned arrays to the engine's runs: the INS increments between baro epochs
(pre-integration), the logging gaps that split a log into independent runs, the extra INS noise
of the epochs whose IMU data cannot be trusted, each run's initial speed, and the decimated
subsets the identification runs on.

Policy, in one place:
* a gap longer than ``baro_gap_s`` in the baro (the gap rule of core/interp.py), or any IMU
  gap, ends a run; the filter restarts from the baro after it and the smoother never crosses
  it; baro epochs with no INS around them (inside an IMU gap, or a run too short to filter)
  get the baro itself, status ``gap``;
* an IMU sample beyond ``SPIKE_MPS2`` of vertical acceleration, or flagged saturated by the
  reader, makes the velocity increment of its interval uncertain by the whole of its part.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core._nb import njit
from ..core.gravity import G0_MPS2, gravity_mps2
from .engine import Epochs, Reference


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
    from ..core.gravity import gravity_coeffs

    g0, c1, c2 = gravity_coeffs(lat_deg, alt_offset_m)
    out = np.empty(len(t_epoch_s))
    if len(out):
        with np.errstate(all="ignore"):
            _free_ins(np.ascontiguousarray(t_imu_s, float), np.ascontiguousarray(f_down_mps2, float),
                      np.ascontiguousarray(t_epoch_s, float), float(h0_m), float(v0_mps), g0, c1, c2, out)
    return out


SPIKE_MPS2 = 3.0 * G0_MPS2    # |vertical acceleration| above this: an impact, a launch, a clip
MIN_RUN_EPOCHS = 3


@dataclass
class Segmentation:
    """Epoch index ranges [start, stop) of the runs, and the epochs left to the baro alone."""

    runs: list = field(default_factory=list)
    baro_only: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def segment(tau, imu_gaps, t_imu0, t_imu1, baro_gap_s: float, bridged=(),
            restarts=()) -> Segmentation:
    """Split epochs at baro gaps (> baro_gap_s) and at IMU gaps [(start, end), ...], but
    not at the gaps ``bridged`` (logging gaps at rest, core/rest.py); a run also starts at
    each epoch of ``restarts`` (where the output guard restarts the filter)."""
    m = len(tau)
    has_ins = (tau >= t_imu0) & (tau <= t_imu1)
    brk = np.zeros(m, bool)           # brk[k]: a run cannot continue from k-1 to k
    if m > 1:
        brk[1:] = np.diff(tau) > baro_gap_s
    bridged = [k for k in bridged if 0 < k < m]
    # an IMU gap inside a bridged interval does not end the run either
    imu_gaps = [(a, b) for a, b in imu_gaps
                if not any(a < tau[k] and b > tau[k - 1] for k in bridged)]
    for a, b in imu_gaps:
        has_ins &= ~((tau > a) & (tau < b))
        if m > 1:
            brk[1:] |= (tau[:-1] < b) & (tau[1:] > a)
    if bridged:
        brk[np.asarray(bridged, np.int64)] = False
    for k in restarts:                # the output guard restarts the filter there
        if 0 < k < m:
            brk[k] = True
    # a run starts at an epoch with INS after one without, or at a break; it ends at the next
    # start or the next epoch without INS
    start = has_ins.copy()
    start[1:] &= ~has_ins[:-1] | brk[1:]
    first = np.flatnonzero(start)
    bounds = np.append(np.flatnonzero(start | ~has_ins), m)
    stop = bounds[np.searchsorted(bounds, first, side="right")]
    seg = Segmentation()
    lone = ~has_ins
    for k, j in zip(first.tolist(), stop.tolist()):
        if j - k >= MIN_RUN_EPOCHS:
            seg.runs.append((k, j))
        else:
            lone[k:j] = True
    seg.baro_only = np.flatnonzero(lone).astype(np.int64)
    return seg


def spike_noise(t_imu, f_down, tau, g, saturated=None):
    """(m, 3) extra INS process noise per epoch: the velocity increment of the IMU samples that
    cannot be trusted (|f_down + g| > SPIKE_MPS2, or saturated) counts as unknown."""
    m = len(tau)
    q = np.zeros((m, 3))
    if f_down is None or len(t_imu) < 2:
        return q
    bad = np.abs(f_down + g) > SPIKE_MPS2
    if saturated is not None:
        # the reader has repaired a lone saturated sample (a stuck value, a glitch) from its
        # neighbours; a run of them is real clipping, whose true increment is unknown
        sat = np.asarray(saturated, bool)
        run = sat.copy()
        run[1:-1] = sat[1:-1] & (sat[:-2] | sat[2:])
        run[0] = sat[0] and len(sat) > 1 and sat[1]
        run[-1] = sat[-1] and len(sat) > 1 and sat[-2]
        bad |= run
    if not bad.any():
        return q
    idx = np.nonzero(bad)[0]
    dti = np.gradient(t_imu)[idx]
    gg = np.broadcast_to(g, f_down.shape)[idx]
    dv = (np.abs(f_down[idx] + gg) + G0_MPS2) * dti     # the whole increment, and a g more
    k = np.clip(np.searchsorted(tau, t_imu[idx], side="left"), 0, m - 1)
    acc = np.zeros(m)
    np.add.at(acc, k, dv)
    vv = acc ** 2
    q[:, 2] = vv
    dt = np.diff(tau, prepend=tau[0])
    q[:, 1] = vv * dt / 2.0
    q[:, 0] = vv * dt * dt / 3.0
    return q


def gap_noise(tau, imu_gaps, sigma_a):
    """Extra INS noise for epoch intervals that overlap short IMU gaps (interpolated force)."""
    q = np.zeros((len(tau), 3))
    for a, b in imu_gaps:
        L = b - a
        lo = np.maximum(tau[:-1], a)
        hi = np.minimum(tau[1:], b)
        T = np.clip(hi - lo, 0.0, None)
        qa = sigma_a ** 2 * L
        q[1:, 0] += qa * T ** 3 / 3
        q[1:, 1] += qa * T ** 2 / 2
        q[1:, 2] += qa * T
    return q


def initial_speed(ep_t, ep_z, dt, dh, dv, p, window_s: float = 2.0):
    """(v0, extra variance): slope of baro minus the INS integrated from rest over the first
    window_s seconds, when significant (> 3 std); else (0, 0): a start at rest.

    The slope's variance is the model's (``p``: white noise over the window, the correlated
    error's change across it) but never below what the window's own scatter about the line
    says: ``p`` is often the identification's starting guess (a UAV's 0.5 m baro), and a
    10 m baro's 2-s slope taken as 0.5 m/s-sure started a parked aircraft climbing at 6 m/s
    (its filter 20 m off for two minutes, its identification pulled to a larger sigma2)."""
    n = int(np.count_nonzero(ep_t - ep_t[0] <= window_s))
    if n < 3:
        return 0.0, 0.0
    h = np.zeros(n)
    v = 0.0
    for k in range(1, n):
        h[k] = h[k - 1] + v * dt[k] + dh[k]
        v += dv[k]
    y = ep_z[:n] - h
    t = ep_t[:n] - ep_t[:n].mean()
    T = float(t[-1] - t[0])
    if T <= 0:
        return 0.0, 0.0
    stt = float(np.sum(t * t))
    slope = float(np.sum(t * (y - y.mean())) / stt)
    acf_T = p.sigma2_m2 * math.exp(-p.beta_per_s * T) * math.cos(p.omega_rad_per_s * T)
    var = p.white_noise_std_m ** 2 / stt + 2.0 * (p.sigma2_m2 - acf_T) / T ** 2
    if n > 3:
        resid = y - y.mean() - slope * t
        var = max(var, float(resid @ resid) / (n - 2) / stt)
    if abs(slope) <= 3.0 * math.sqrt(var):
        return 0.0, 0.0
    return slope, var


@dataclass
class RunInputs:
    """Everything the runs need, as arrays (SI)."""

    tau: np.ndarray
    z: np.ndarray
    t_imu: np.ndarray
    f_down: np.ndarray | None
    ins_alt: np.ndarray | None
    ins_vz: np.ndarray | None
    lat_deg: float
    alt_offset_m: float
    imu_gaps: list
    baro_gap_s: float
    r_mult: np.ndarray
    saturated: np.ndarray | None = None
    #: name -> (m,) known regressors of the baro measurement on ``tau`` (the parameter table's
    #: terms, estimate/params.py), or None
    regressors: dict | None = None
    quiet_stretches: list | None = None     # core.rest.QuietStretch of the IMU
    ground: np.ndarray | None = None        # bool per epoch: the log's state says on the ground
    still: np.ndarray | None = None         # int8 per epoch: at rest (estimate/fuse.py sets it)
    rest_gaps: tuple = ()                   # epochs continuing a run across a gap at rest
    measured_height: bool = False           # the log measures the height above ground


def regressors_for(src, terms=None) -> dict | None:
    """The baro regressors the parameter table's terms (default: all of them) read
    (estimate/params.Term), built from a params.RegressorSource (the aligned inputs on the
    baro epochs): name -> (m,) array; those the log lacks left out; None when no term has
    any."""
    from . import params as T

    regs = {}
    for term in (T.terms() if terms is None else terms):
        for name, build in term.regressors.items():
            if name not in regs:
                v = build(src)
                if v is not None:
                    regs[name] = np.asarray(v, float)
    return regs or None


def build_epochs(ri: RunInputs, idx: np.ndarray, p, pivot_m: float | None = None) -> Epochs:
    """The Epochs of the epoch indices idx (increasing, one run), the scale pivoting at
    ``pivot_m`` (None: the run's first baro sample); ``p`` (NoiseParams) for the initial
    speed's significance."""
    t = ri.tau[idx]
    z = ri.z[idx]
    g = gravity_mps2(ri.lat_deg, z + ri.alt_offset_m)
    gk = np.empty(len(idx))
    gk[0] = g[0]
    gk[1:] = 0.5 * (g[1:] + g[:-1])
    if ri.f_down is not None:
        dh, dv = preintegrate(ri.t_imu, ri.f_down, t, gk)
    else:
        vz = ri.ins_vz if ri.ins_vz is not None else np.gradient(ri.ins_alt, ri.t_imu)
        dh, dv = ins_increments_from_external(ri.t_imu, ri.ins_alt, vz, t)
    dt = np.diff(t, prepend=t[0])
    q = np.zeros((len(t), 3))
    if ri.f_down is not None:
        lo = int(np.searchsorted(ri.t_imu, t[0], side="left"))
        hi = int(np.searchsorted(ri.t_imu, t[-1], side="right"))
        sl = slice(max(lo - 1, 0), hi + 1)
        ti = ri.t_imu[sl]
        gi = np.interp(ti, t, g)
        sat = None if ri.saturated is None else ri.saturated[sl]
        q += spike_noise(ti, ri.f_down[sl], t, gi, sat)
        short = [(a, b) for a, b in ri.imu_gaps if b > t[0] and a < t[-1]]
        if short:
            q += gap_noise(t, short, max(0.5, float(np.std(ri.f_down[sl] + gi))))
    v0, v0_var = initial_speed(t, z, dt, dh, dv, p)
    still = None
    if ri.still is not None and ri.still.any():
        # the interval between two kept epochs is at rest when every interval in it is
        c = np.concatenate([[0], np.cumsum(1 - ri.still.astype(np.int64))])
        st = np.zeros(len(idx), np.int8)
        st[1:] = (c[idx[1:] + 1] - c[idx[:-1] + 1]) == 0
        still = st
        if st[1]:
            v0, v0_var = 0.0, 0.0
    regs = None if ri.regressors is None else {k: v[idx] for k, v in ri.regressors.items()}
    return Epochs(t_s=t, z_m=z, dt_s=dt, dh_m=dh, dv_mps=dv, q_extra=q,
                  r_mult=np.ascontiguousarray(ri.r_mult[idx]), v0_mps=v0, v0_var=v0_var,
                  pivot_m=pivot_m, regressors=regs, still=still)


def runs_at(ri: RunInputs, ranges, p, pivot_m: float, stride: int = 1,
            min_len: int = 0) -> list[Epochs]:
    """The Epochs of every ``stride``-th epoch of each index range [a, b) of ``ranges`` (the
    runs of :func:`segment`), those with at least ``min_len`` epochs."""
    idx = (np.arange(a, b, stride) for a, b in ranges)
    return [build_epochs(ri, i, p, pivot_m) for i in idx if len(i) >= min_len]


def subset_runs(ri: RunInputs, ranges, p, pivot_m: float, d: int,
                min_len: int = 5) -> list[Epochs]:
    """The Epochs of :func:`cal_subset`'s subset (about every d-th epoch) of each run."""
    idx = (cal_subset(a, b, d) for a, b in ranges)
    return [build_epochs(ri, i, p, pivot_m) for i in idx if len(i) >= min_len]


def references_for(runs: list[Epochs], t_ref_s, alt_ref_m, decimated: bool,
                   w=None) -> list[Reference]:
    """The reference samples mapped to each run's epochs (one an epoch where the epochs are
    ``decimated``: a decimated run's epoch stands for the samples around it)."""
    return [Reference.map_to(r.t_s, t_ref_s, alt_ref_m, max_per_epoch=1 if decimated else None,
                             w=w) for r in runs]


def cal_subset(a: int, b: int, d: int, burst: int = 20) -> np.ndarray:
    """About every d-th epoch of [a, b), for identifying a long log: half of them every 2d-th
    (the slow error, over the whole log), half in bursts of ``burst`` consecutive epochs spread
    over it (the fast part: white noise and a quickly decorrelating error look alike once
    sampled seconds apart, and are told apart only at the full rate).  One subset, one exact
    likelihood of the model (the INS increments are integrated between the epochs kept)."""
    strided = np.arange(a, b, 2 * d)
    n_burst = max(1, len(strided) // burst)
    first = np.linspace(a, max(a, b - burst), n_burst).astype(np.int64)
    bursts = (first[:, None] + np.arange(burst)).ravel()
    return np.unique(np.concatenate([strided, bursts[bursts < b]]))


#: the joint refinement (estimate/steps.refine_on_all_epochs) takes at most this many epochs
#: evenly spread over the log, and no fewer than JOINT_MIN_EPOCHS where a sample every
#: JOINT_SPACING of the baro error's shortest time constant, 1 / max(beta, omega), leaves fewer
JOINT_EPOCHS = 36000
JOINT_MIN_EPOCHS = 8000
JOINT_SPACING = 0.1


def joint_stride(total: int, dt_s: float, p) -> int:
    """Every how many epochs the joint refinement takes one: no more than JOINT_EPOCHS in all,
    and fewer where a sample every JOINT_SPACING of the baro error's shortest time constant
    still leaves JOINT_MIN_EPOCHS (its slow shape is seen as well at that spacing)."""
    k_max = max(1, int(math.ceil(total / JOINT_EPOCHS)))
    rate = max(p.beta_per_s, p.omega_rad_per_s, 1e-6)
    k_time = int(JOINT_SPACING / rate / max(dt_s, 1e-6))
    k_min_n = max(1, total // JOINT_MIN_EPOCHS)
    return max(k_max, min(k_time, k_min_n))


