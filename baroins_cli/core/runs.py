"""From aligned arrays to the runs of the vertical channel: logging gaps split the log into
independent runs, each with its INS increments, its initial speed and the extra INS noise of
the epochs whose IMU data cannot be trusted (saturation, impacts, IMU gaps).  Then the whole
fuse over the runs: identification, filter, smoother, and the per-epoch result.

Policy, in one place:
* a gap longer than ``max_gap_s`` in the IMU, or in the baro (or 5x its median interval),
  ends a run; the filter restarts from the baro after it and the smoother never crosses it;
  baro epochs with no INS around them (inside an IMU gap, or a run too short to filter) get the
  baro itself, status ``gap``;
* an IMU sample beyond ``SPIKE_MPS2`` of vertical acceleration, or flagged saturated by the
  reader, makes the velocity increment of its interval uncertain by the whole of its part;
* the gate and the re-anchoring are the filter's (core/vertical.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .gravity import gravity_mps2
from .vertical import (Epochs, NoiseParams, Policy, Prior, Reference, RunTrack, Status,
                       preintegrate, ins_increments_from_external, run as run_filter_pass)

SPIKE_MPS2 = 3.0 * 9.80665     # |vertical acceleration| above this: an impact, a launch, a clip
MIN_RUN_EPOCHS = 3


@dataclass
class Segmentation:
    """Epoch index ranges [start, stop) of the runs, and the epochs left to the baro alone."""

    runs: list = field(default_factory=list)
    baro_only: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def segment(tau, imu_gaps, t_imu0, t_imu1, baro_gap_s: float, bridged=(),
            restarts=()) -> Segmentation:
    """Split epochs at baro gaps (> baro_gap_s) and at IMU gaps [(start, end), ...], but
    not at the gaps ``bridged`` (logging gaps at rest, core/rest.py)."""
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
    dv = (np.abs(f_down[idx] + gg) + 9.80665) * dti     # the whole increment, and a g more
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


def initial_speed(ep_t, ep_z, dt, dh, dv, p: NoiseParams, window_s: float = 2.0):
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
    quiet_stretches: list | None = None     # core.rest.QuietStretch of the IMU
    ground: np.ndarray | None = None        # bool per epoch: the log's state says on the ground
    still: np.ndarray | None = None         # int8 per epoch, set by fuse_runs
    rest_gaps: tuple = ()                   # epochs continuing a run across a gap at rest
    physics: object = None                  # core.physics.PhysicsInputs
    reg: dict | None = None                 # its regressors on every epoch (fuse_runs)
    hag_m: np.ndarray | None = None         # height above ground on every epoch


def build_epochs(ri: RunInputs, idx: np.ndarray, p: NoiseParams) -> Epochs:
    """The Epochs of the epoch indices idx (increasing, one run)."""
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
    reg = None if not ri.reg else {k: np.ascontiguousarray(u[idx]) for k, u in ri.reg.items()}
    hag = None if ri.hag_m is None else np.ascontiguousarray(ri.hag_m[idx])
    return Epochs(t_s=t, z_m=z, dt_s=dt, dh_m=dh, dv_mps=dv, q_extra=q,
                  r_mult=np.ascontiguousarray(ri.r_mult[idx]), v0_mps=v0, v0_var=v0_var,
                  still=still, reg=reg, hag_m=hag)


@dataclass
class FuseOutcome:
    """Per-epoch results over the whole log (m epochs, n states) and how they were made."""

    t_s: np.ndarray
    alt_baro_m: np.ndarray
    alt_fused_m: np.ndarray
    alt_fused_std_m: np.ndarray
    alt_filtered_m: np.ndarray
    alt_filtered_std_m: np.ndarray
    vz_fused_mps: np.ndarray
    bias_mps2: np.ndarray | None
    innovation_m: np.ndarray
    S_m2: np.ndarray
    status: np.ndarray            # Status codes
    P_diag: np.ndarray            # filtered covariance diagonal
    K: np.ndarray
    params: NoiseParams
    calibration: object = None    # core.calibrate.Calibration or None
    n_runs: int = 0
    tracks: list = field(default_factory=list)
    var_mean_error_m2: float = math.nan   # variance of the fused altitude error's mean over the log
    mode: str = "inertial"        # "inertial", or "baro-only" where the INS could not be used
    guard: list = field(default_factory=list)   # what the output guard did (warning lines)

    @property
    def nis(self) -> np.ndarray:
        return self.innovation_m ** 2 / self.S_m2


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


def _scale_with_drifting_reference(cal, runs, refs, with_bias, prior, defaults) -> None:
    """The scale is learnt from the reference's height changes, so its interval depends on how
    far the reference may drift; when the log does not determine that drift (a random walk
    over a few minutes) or bounds it from above only (at its floor), the scale is identified
    again with the drift at the top of its interval (the safe side: a GPS drifting along a
    climb looks like a scale), in place.  Where that fit cannot pin the scale, it is
    undetermined; where it can, the estimate stays the joint optimum's and its interval
    becomes the hull of both: with the reference drifting that much the scale is taught by the
    INS alone, whose model (A, bias walk) is surest of itself exactly where the log says least,
    so that fit's value is a bound on the assumption, not a better estimate (on a simulated
    30-min paper flight it moved the scale from 1.0005 to 0.9956, 0.5 % outside what baro and
    GPS allow, at a lower likelihood: 14 m at 3 km, fused 8 m where 1 gives 0.9 m)."""
    from . import calibrate as C

    e, rw = cal.estimates.get("scale"), cal.estimates.get("ref_rw_psd_m2_per_s")
    at_floor = rw is not None and rw.note.startswith("at its lower")
    if (e is None or rw is None or e.source != "identified" or (rw.determined and not at_floor)
            or rw.ci95 is None or not refs):
        return
    hi = min(float(rw.ci95[1]), C.BOUNDS["ref_rw_psd_m2_per_s"][1])
    if hi <= rw.value:
        return
    p = replace(cal.params, ref_rw_psd_m2_per_s=hi)
    c2 = C.calibrate(runs, p, ["scale"], with_bias=with_bias, prior=prior, refs=refs,
                     defaults=replace(defaults or p, ref_rw_psd_m2_per_s=hi), starts=1)
    e2 = c2.estimates.get("scale")
    if e2 is None or e2.ci95 is None:
        return
    if e2.source != "identified":
        # with that drift the log does not determine the scale at all: it is undetermined
        # (the baro/reference slopes may still give it, _vet_scale)
        cal.estimates["scale"] = C.ParamEstimate(
            e2.value, e2.ci95, e2.source, e2.determined,
            (e2.note + "; " if e2.note else "") + f"with the reference's drift at the top of "
            f"its interval ({hi:.2g} m^2/s; the log does not determine it)")
        cal.params = replace(cal.params, scale=1.0)
        return
    lo_hi = (min(e.ci95[0], e2.ci95[0]), max(e.ci95[1], e2.ci95[1])) if e.ci95 else e2.ci95
    cal.estimates["scale"] = C.ParamEstimate(
        e.value, lo_hi, e.source, e.determined,
        (e.note + "; " if e.note else "") + f"interval widened to take in the scale with the "
        f"reference's drift at the top of its interval ({hi:.2g} m^2/s, the log does not "
        f"determine it: {e2.value:.4f})")


def _vet_scale(cal, br, ri: RunInputs, t_ref, alt_ref) -> None:
    """The scale fuse applies, in place: the likelihood's only inside what baro and reference
    alone allow (calibrate.guard_scale); where the likelihood cannot pin it but the two slopes
    agree, their midpoint; and 1 wherever the log cannot tell it from the standard atmosphere."""
    from . import calibrate as C

    e = cal.estimates.get("scale")
    g = C.guard_scale(e, br)
    if g is not None:
        cal.estimates["scale"] = e = g
        cal.params = replace(cal.params, scale=1.0)
    if (e is not None and e.source.startswith("default") and br is not None
            and br[1] - br[0] <= C.BRACKET_TIGHT and 0.9 <= br[0] and br[1] <= 1.1):
        # the likelihood could not pin it, but baro against reference does, whatever the INS;
        # as far as the slow disagreement of the two (baro error, reference drift: the std
        # of their 10 s averages) over the height range lets it
        mid = 0.5 * (br[0] + br[1])
        span = float(np.ptp(ri.z)) if len(ri.z) else 0.0
        slow = C.slow_residual_std(ri.tau, ri.z, t_ref, alt_ref, mid)
        hw = C.BRACKET_TIGHT + 2.0 * slow / max(span, 1e-9)
        cal.estimates["scale"] = e = C.ParamEstimate(
            mid, (mid - hw, mid + hw), "identified", True,
            f"from the slopes of baro on reference and back ({br[0]:.4f}-{br[1]:.4f})")
        cal.params = replace(cal.params, scale=mid)
    if (e is not None and e.source == "identified" and e.ci95 is not None
            and e.ci95[0] <= 1.0 <= e.ci95[1] and e.value != 1.0):
        # a scale the log does not tell from the standard atmosphere's: applying it would
        # add its error (a reference's slow drift along a climb looks like one) for nothing
        cal.estimates["scale"] = C.ParamEstimate(
            1.0, e.ci95, "default", True,
            f"the log's {e.value:.4f} (95 % {e.ci95[0]:.4f}-{e.ci95[1]:.4f}) is consistent "
            f"with 1, the standard atmosphere: 1 is used")
        cal.params = replace(cal.params, scale=1.0)

SHAPE = ("beta_per_s", "omega_rad_per_s")


def vet_delay(cal) -> None:
    """A reference latency the log cannot tell from none is not applied (in place)."""
    from . import calibrate as C

    e = cal.estimates.get("ref_delay_s")
    if e is None or e.ci95 is None or e.value == 0.0:
        return
    if e.source == "identified" and not (e.ci95[0] <= 0.0 <= e.ci95[1]):
        return
    cal.estimates["ref_delay_s"] = C.ParamEstimate(
        0.0, e.ci95, "default", e.determined,
        f"the log's {e.value:.3f} s (95 % {e.ci95[0]:.3f}-{e.ci95[1]:.3f}) is consistent with "
        f"no latency: 0 is used")
    cal.params = replace(cal.params, ref_delay_s=0.0)


def _refit_given_held(cal, cal_runs, refs, free, with_bias, prior, defaults, ml) -> None:
    """The identification ends with some parameters not at the likelihood's joint best: a
    time constant the log cannot pin takes its default, the scale is replaced by what the
    reference vouches for.  The others were found beside the values left behind (a large slow
    error and a scale trade off along a climb), so they are identified again with those held
    (in place).  Without it a short log keeps, say, a 4 m^2 correlated error beside the default
    time constants that the log rejects, and its std is many times its error."""
    from . import calibrate as C

    est = cal.estimates
    s2 = est.get("sigma2_m2")
    gm_gone = s2 is not None and s2.value <= C.BOUNDS["sigma2_m2"][0] * (1 + 1e-9)
    shape_default = [k for k in SHAPE if k in free and k in est and not gm_gone
                     and est[k].source.startswith("default")]
    def far(k):
        # moved by more than half its own sd: the others were found beside another value
        d = abs(getattr(cal.params, k) - ml[k])
        ci = est[k].ci95
        sd = (ci[1] - ci[0]) / 3.92 if ci is not None and math.isfinite(ci[1] - ci[0]) else 0.0
        return d > 1e-9 and d > 0.5 * sd
    moved = [k for k in ("scale", "ref_delay_s") if k in free and k in est and far(k)]
    if not shape_default and not moved:
        return
    free2 = [k for k in free if k not in moved and k not in ("scale", "ref_delay_s")
             and k not in shape_default and k in est and est[k].source != "config"]
    if not free2:
        return
    c2 = C.calibrate(cal_runs, cal.params, free2, with_bias=with_bias, prior=prior, refs=refs,
                     defaults=defaults, starts=3)
    why = " and ".join(([", ".join(shape_default) + " at the default"] if shape_default else [])
                       + [f"{k} at {getattr(cal.params, k):.4g}" for k in moved])
    for k in free2:
        e = c2.estimates.get(k)
        if e is not None:
            est[k] = C.ParamEstimate(e.value, e.ci95, e.source, e.determined,
                                     (e.note + "; " if e.note else "") + f"given {why}")
    cal.params = c2.params            # the held ones (not in free2) as they were given
    cal.ml.update({k: v for k, v in c2.ml.items() if k in free2})
    cal.loglik = c2.loglik
    cal.evaluations += c2.evaluations


#: chi2(3) 95 %: the correlated baro error's three parameters (sigma2, beta, omega)
SAFE_GM_LR = 7.815
#: a correlated baro error completing fewer than this many e-folds or radians over the log is
#: slow: over it, it looks like the INS's own drift (a bias, a random walk)
SAFE_SLOW_RATE_T = 6.0


def _gm_in_doubt(cal, duration_s: float) -> bool:
    """The correlated baro error as identified is one the log may not tell from INS drift: one
    of its parameters undetermined or at a bound, or slower than the log."""
    est = cal.estimates
    es = [est.get(k) for k in GM_REFINE]
    if any(e is not None and (e.source != "identified" or not e.determined
                              or e.note.startswith("at its")) for e in es):
        return True
    p = cal.params
    return max(p.beta_per_s, p.omega_rad_per_s) * duration_s < SAFE_SLOW_RATE_T


def _safe_side(cal, cal_runs, refs, free, with_bias, prior, defaults, duration_s,
               force: bool = False) -> bool:
    """When the log cannot tell the INS's drift from a slow baro error, the explanation that
    keeps the fused altitude with the baro at low frequency: no correlated baro error, unless
    the likelihood rejects that (a likelihood-ratio test, SAFE_GM_LR), in place.  Without it a
    51-s flight indoors (mocap truth) read its INS drift as a 0.5-m baro error at beta 0.001
    and the fused altitude followed the INS away from the baro (1.9x the baro's error)."""
    from . import calibrate as C

    est = cal.estimates
    floor = C.BOUNDS["sigma2_m2"][0]
    s2 = est.get("sigma2_m2")
    if ("sigma2_m2" not in free or s2 is None or s2.source == "config" or cal.loglik is None
            or s2.value <= floor * (1 + 1e-9) or not (force or _gm_in_doubt(cal, duration_s))):
        return False
    free0 = [k for k in free if k not in GM_REFINE and k in est and est[k].source != "config"]
    p0 = replace(cal.params, sigma2_m2=floor)
    c0 = C.calibrate(cal_runs, p0, free0, with_bias=with_bias, prior=prior, refs=refs,
                     defaults=defaults, starts=3)
    if c0.loglik is None:
        return False
    lr = 2.0 * (cal.loglik - c0.loglik)
    if lr >= SAFE_GM_LR and not force:
        return False
    why = (f"the log cannot tell a slow baro error from the INS's drift (likelihood ratio "
           f"{max(lr, 0.0):.2f} < {SAFE_GM_LR}): none is assumed, the safe side (the fused "
           f"altitude follows the baro at low frequency)")
    for k in free0:
        e = c0.estimates.get(k)
        if e is not None:
            est[k] = e
    est["sigma2_m2"] = C.ParamEstimate(floor, s2.ci95, "default (undetermined)", False, why)
    for k in SHAPE:
        e = est.get(k)
        if e is not None and e.source != "config":
            dv = getattr(defaults or cal.params, k)
            est[k] = C.ParamEstimate(dv, None, "default (undetermined)", False,
                                     "no correlated baro error assumed (see sigma2_m2)")
            c0.params = replace(c0.params, **{k: dv})
    cal.params = c0.params
    cal.ml.update(c0.ml)
    cal.loglik = c0.loglik
    cal.evaluations += c0.evaluations
    cal.message = (cal.message + "; " if cal.message else "") + why
    return True


# the white noise and the accelerometer's set the size of the innovations the fused output
# rests on; they are refined last, on the baro's innovations at every epoch: a long log's
# subset leaves them 2 % off (the mean NIS of an hour's 10^5 updates is then far outside its
# +-0.6 % band), and a reference's own misfit (its lag, its drift) pulls them from the values
# that make the baro's innovations consistent
FULL_REFINE = ("white_noise_std_m", "accel_psd_m2_per_s3")
# the baro error's size and time constants are refined with them first (and with the
# reference, its own parameters held, when the identification had one), on many more epochs
# evenly spread over the log (joint_stride): the subset the identification runs on
# (core/calibrate.MAX_EPOCHS) holds a fraction of what a long log says about them (on a 2-h
# aircraft flight omega's interval was 2.3x as wide as the exact likelihood's of the
# simulator's own baro error), and A identified with them held has the interval of A given
# them, too narrow where they trade off (the INS's slow drift and the baro error's slow part
# look alike).  Without the reference a short log's baro alone mistook the slow error's shape
# (a 300-s catapult flight: beta 0.026 /s for a true 0.04, filter 1.13x the true-parameter one)
GM_REFINE = ("sigma2_m2", "beta_per_s", "omega_rad_per_s")
JOINT_EPOCHS = 36000
JOINT_MIN_EPOCHS = 8000
JOINT_SPACING = 0.1        # of the baro error's shortest time constant, 1 / max(beta, omega)


def joint_stride(total: int, dt_s: float, p: NoiseParams) -> int:
    """Every how many epochs the joint refinement takes one: no more than JOINT_EPOCHS in all,
    and fewer where a sample every JOINT_SPACING of the baro error's shortest time constant
    still leaves JOINT_MIN_EPOCHS (its slow shape is seen as well at that spacing)."""
    k_max = max(1, int(math.ceil(total / JOINT_EPOCHS)))
    rate = max(p.beta_per_s, p.omega_rad_per_s, 1e-6)
    k_time = int(JOINT_SPACING / rate / max(dt_s, 1e-6))
    k_min_n = max(1, total // JOINT_MIN_EPOCHS)
    return max(k_max, min(k_time, k_min_n))


CHI2_95_HALF = 1.92          # half the 95 % point of chi2(1)


def _refine_candidate(e) -> bool:
    if e.source == "identified":
        return e.determined and not e.note.startswith("at its")
    # flat where the reference's share decided, the baro's innovations may pin it
    return (e.source == "default (undetermined)" and e.ci95 is not None
            and not e.note.startswith("at its"))


def _newton(nll, u, lo, hi, h):
    """Newton steps from u inside [lo, hi] (a parameter that reaches a bound with the
    likelihood rising away from it is held there, the others stepped on their own block).
    Returns (u, f, g, H, at) with the gradient and Hessian at the end and ``at`` the indices
    held at a bound, or None when the curvature is not positive there."""
    from . import calibrate as C

    f0 = nll(u)
    u_start = u.copy()
    g, H = C.central_grad_hess(nll, u, f0, h)
    if not np.all(np.isfinite(H)) or np.any(np.linalg.eigvalsh(H) <= 0):
        return None
    n = len(u)

    def held(u, g):
        return [j for j in range(n) if (u[j] <= lo[j] + 1e-3 and g[j] > 0)
                or (u[j] >= hi[j] - 1e-3 and g[j] < 0)]
    fresh = True          # g is the gradient at u
    for it in range(6):
        at = held(u, g)
        fr = [j for j in range(n) if j not in at]
        if not fr:
            break
        step = np.zeros(n)
        step[fr] = np.clip(-np.linalg.solve(H[np.ix_(fr, fr)], g[fr]), -0.3, 0.3)
        un = np.clip(u + step, lo, hi)
        fn = nll(un)
        while fn > f0 and np.max(np.abs(un - u)) > 1e-4:
            un = u + 0.5 * (un - u)
            fn = nll(un)
        if fn > f0:
            break
        u, f0 = un, fn
        fresh = False
        if np.max(np.abs(step)) < 2e-3:
            break
        g, _ = C.central_grad_hess(nll, u, f0, h, with_hess=False)
        fresh = True
    at_bound = np.any(u <= lo + 1e-3) or np.any(u >= hi - 1e-3)
    if np.max(np.abs(u - u_start)) > 0.05 or (at_bound and not fresh):
        # moved far (or ended at a bound): the curvature and gradient where it ended
        g, H = C.central_grad_hess(nll, u, f0, h)
        if not np.all(np.isfinite(H)) or np.any(np.linalg.eigvalsh(H) <= 0):
            return None
    return u, f0, g, H, held(u, g)


def _bound_reach(g_j, v_j, lo_j, hi_j, x_j, lower: bool) -> float:
    """How far from its bound the likelihood lets a parameter held there move (u units): the
    profile likelihood, quadratic with the slope g_j (the others at their best, so the partial
    derivative is the profile's) and the curvature 1/v_j (v_j its variance, the others free),
    rises by 1.92 there."""
    s = abs(g_j)
    t = v_j * (-s + math.sqrt(s * s + 2 * CHI2_95_HALF / v_j))
    return min(x_j + t, hi_j) if lower else max(x_j - t, lo_j)


def _refine_on_all_epochs(cal, runs, with_bias, prior, joint_runs=None, joint_refs=None) -> None:
    """Newton steps on the baro's innovations for FULL_REFINE (those identified inside their
    bounds) on every epoch of the log, the others held; their intervals from its curvature (in
    place).  With ``joint_runs`` (the log at joint_stride's epochs, or ``runs`` itself) and
    their reference samples ``joint_refs`` (or None), GM_REFINE are refined jointly with them
    there first (the reference's own parameters held), and the intervals of FULL_REFINE on every
    epoch then widened by what the others' uncertainty adds to theirs on the joint epochs.
    About 20 passes over the log (~0.5 s on an hour at 50 Hz), and 60 over the joint epochs."""
    from . import calibrate as C

    est = cal.estimates
    names = [k for k in FULL_REFINE if k in est and _refine_candidate(est[k])]
    gm = [k for k in GM_REFINE if k in est and _refine_candidate(est[k])]
    if cal.params.sigma2_m2 <= C.BOUNDS["sigma2_m2"][0] * (1 + 1e-9):
        gm = []          # no correlated baro error: its time constants mean nothing
    inflate = {}
    if gm and joint_runs is not None:
        keep = (cal.params, dict(est))
        # the undetermined noise parameters at the likelihood's best, not at their fallbacks:
        # the baro error is refined where it was identified (along a flat A the two trade off:
        # a 155-s copter's baro error given A's default 0.01 was sigma2 8.6, beta 0.18 against
        # the joint best's 14.3, 0.11 and a true 11.6, 0.14); the fallbacks are used after
        at_ml = {k: cal.ml[k] for k in ("accel_psd_m2_per_s3", "bias_psd_m2_per_s5",
                                        "white_noise_std_m")
                 if k in est and k in cal.ml and est[k].source.startswith("default")}
        every = joint_runs is runs and joint_refs is None
        where = ("at every epoch" if joint_runs is runs else
                 f"at {sum(len(r) for r in joint_runs)} epochs over the log")
        inflate, at = _refine(cal, joint_runs, with_bias, prior, gm + names, {},
                              (f"refined with the reference {where}" if joint_refs is not None
                               else f"refined on the baro's innovations {where}"), joint_refs,
                              replace(cal.params, **at_ml))
        if any(k in GM_REFINE for k in at):
            # the baro error's size or a time constant ran to a bound in the joint
            # refinement: the identification's estimate stands
            cal.params, cal.estimates = keep[0], keep[1]
            inflate = {}
        elif every:
            return
    if names:
        _refine(cal, runs, with_bias, prior, names, inflate,
                "refined on the baro's innovations at every epoch")


def _refine(cal, runs, with_bias, prior, names, inflate, note, refs=None,
            base=None) -> tuple[dict, list]:
    """One refinement of ``names`` on ``runs`` (with their reference samples ``refs``, or
    None; see :func:`_refine_on_all_epochs`), the others at their values in ``base`` (default
    ``cal.params``) meanwhile; the variances of the parameters in ``inflate`` multiplied by its
    factors, ``note`` appended to theirs.  Returns (per parameter of
    FULL_REFINE refined, the factor by which its variance with the others free exceeds that
    with the others held: the next refinement's ``inflate``; the parameters that ended at a
    bound)."""
    from . import calibrate as C
    from .vertical import loglik

    est = cal.estimates
    if not names:
        return {}, []
    base = cal.params if base is None else base
    policy = Policy(huber_nis=C.HUBER_NIS)
    ok = [(r, None if refs is None else refs[i]) for i, r in enumerate(runs) if len(r) >= 5]

    def nll(u):
        # not clipped into the bounds: the difference stencil of a parameter at its bound
        # reaches past it (all of these are positive scales, in log coordinates)
        p = replace(base, **{k: math.exp(x) for k, x in zip(names, u)})
        tot = 0.0
        for r, ref in ok:
            tot += loglik(r, p, prior, with_bias, policy, ref)
        return -tot if math.isfinite(tot) else math.inf

    n = len(names)
    assert all(C.BOUNDS[k][2] for k in names)
    u = np.array([C._to_u(k, getattr(cal.params, k)) for k in names])
    lo = np.array([C._u_bounds(k)[0] for k in names])
    hi = np.array([C._u_bounds(k)[1] for k in names])
    res = _newton(nll, u, lo, hi, np.full(n, 0.01))
    if res is None:
        return {}, []
    u, _, g, H, at = res
    fr = [j for j in range(n) if j not in at]
    cov_all = np.linalg.inv(H)
    var = np.full(n, np.nan)
    if fr:
        var[fr] = np.diag(np.linalg.inv(H[np.ix_(fr, fr)]))
    for j, k in enumerate(names):
        var[j] *= inflate.get(k, 1.0)
    wide = [k for j, k in enumerate(names) if j in fr and math.exp(3.92 * math.sqrt(var[j]))
            > C.FLAT_FACTOR]
    for j in at:          # held at a bound that the log allows it far from: flat too
        lower = u[j] <= lo[j] + 1e-3
        r = _bound_reach(g[j], cov_all[j, j] * inflate.get(names[j], 1.0), lo[j], hi[j], u[j],
                         lower)
        if abs(r - u[j]) > math.log(C.FLAT_FACTOR):
            wide.append(names[j])
    if wide:      # still flat: the others alone (and these as they were)
        rest = [k for k in names if k not in wide]
        return (_refine(cal, runs, with_bias, prior, rest, inflate, note, refs, base) if rest
                else ({}, []))
    out = {}
    nf = [j for j, k in enumerate(names) if k in FULL_REFINE and j in fr]
    if len(nf) < len(fr) and nf:
        sub = np.diag(np.linalg.inv(H[np.ix_(nf, nf)]))
        for q, j in enumerate(nf):
            out[names[j]] = float(var[j] / sub[q])
    used = {}
    for j, k in enumerate(names):
        lo_k, hi_k, _ = C.BOUNDS[k]
        x = u[j]
        v = C._from_u(k, x)
        if j in at:
            lower = x <= lo[j] + 1e-3
            reach = C._from_u(k, _bound_reach(g[j], cov_all[j, j] * inflate.get(k, 1.0), lo[j],
                                              hi[j], x, lower))
            ci = (lo_k, reach) if lower else (reach, hi_k)
            why = f"{note}, at its {'lower' if lower else 'upper'} bound"
        else:
            s = math.sqrt(var[j])
            ci = (max(math.exp(x - 1.96 * s), lo_k), min(math.exp(x + 1.96 * s), hi_k))
            why = note + (" (its interval widened by the baro error's uncertainty)"
                          if inflate.get(k, 1.0) > 1.0 else "")
        earlier = est[k].note.split("; refined on the baro")[0]
        if earlier.startswith("refined on the baro"):
            earlier = ""
        est[k] = C.ParamEstimate(v, ci, "identified", True,
                                 (earlier + "; " if earlier else "") + why)
        used[k] = v
    cal.params = replace(cal.params, **used)
    return out, [names[j] for j in at]


def _identify(ri, seg, runs, mk, params, free, with_bias, prior, defaults, t_ref, alt_ref,
              max_cal_epochs):
    """The identification of the free parameters on the runs (decimated to at most
    max_cal_epochs epochs, the reference a measurement where there is one): (calibration,
    the decimated runs, their references, the free parameters with the reference's)."""
    from . import calibrate as C

    total = sum(len(r) for r in runs)
    cap = max_cal_epochs or C.MAX_EPOCHS
    d = int(math.ceil(total / cap))
    cal_runs = runs if d <= 1 else [mk(i) for i in (cal_subset(a, b, d) for a, b in seg.runs)
                                    if len(i) >= 5]
    refs = None
    free = list(free)
    has_ref = t_ref is not None and alt_ref is not None and len(t_ref) >= 10
    br = C.scale_bracket(ri.tau, ri.z, t_ref, alt_ref) if has_ref else None
    ref_note = ""
    if br is not None and (br[1] < 0.9 or br[0] > 1.1):
        # no plausible scale maps the reference's height changes onto the baro's: the
        # reference is wrong (or another quantity); it would teach the model its own errors
        has_ref = False
        ref_note = (f"the reference's height changes disagree with the baro's (slopes "
                    f"{br[0]:.2f}-{br[1]:.2f}, air temperature allows 0.9-1.1): the "
                    f"reference was left out of the identification")
    def refs_for(rs, stride):
        # one sample an epoch where the epochs are decimated
        return [Reference.map_to(r.t_s, t_ref, alt_ref, max_per_epoch=1 if stride > 1
                                 else None) for r in rs]
    if has_ref:
        refs = refs_for(cal_runs, d)
        free += ["ref_white_std_m", "ref_rw_psd_m2_per_s", "ref_delay_s"]
    cal = C.calibrate(cal_runs, params, list(free), with_bias=with_bias, prior=prior,
                      refs=refs, defaults=defaults, starts=3)
    cal.decimation = d
    ml = {k: cal.ml.get(k, getattr(cal.params, k)) for k in ("scale", "ref_delay_s")}
    vet_delay(cal)
    _scale_with_drifting_reference(cal, cal_runs, refs, with_bias, prior, defaults)
    if ref_note:
        cal.message = (cal.message + "; " if cal.message else "") + ref_note
    t_ref_at = t_ref
    if has_ref and br is not None and cal.params.ref_delay_s != 0.0:
        # the reference's samples where they belong in time: a lagging GPS along a climb
        # tilts the baro/reference slopes by the lag times the climb rate
        t_ref_at = np.asarray(t_ref, float) - cal.params.ref_delay_s
        br = C.scale_bracket(ri.tau, ri.z, t_ref_at, alt_ref) or br
    _vet_scale(cal, br, ri, t_ref_at, alt_ref)
    _refit_given_held(cal, cal_runs, refs, free, with_bias, prior, defaults, ml)
    _safe_side(cal, cal_runs, refs, free, with_bias, prior, defaults,
               float(ri.tau[-1] - ri.tau[0]))
    joint_runs = joint_refs = None
    if d > 1:          # (a log identified on every epoch has nothing more to tell)
        k_joint = joint_stride(total, float(np.median(np.diff(ri.tau))), cal.params)
        joint_runs = runs if k_joint <= 1 else [
            r for r in (mk(np.arange(a, b, k_joint)) for a, b in seg.runs) if len(r) >= 5]
        if refs is not None:     # as on the subset (its latency is the likelihood's)
            joint_refs = refs_for(joint_runs, k_joint)
    _refine_on_all_epochs(cal, runs, with_bias, prior, joint_runs, joint_refs)
    return cal, cal_runs, refs, free


def fuse_runs(ri: RunInputs, params: NoiseParams, prior: Prior, *, with_bias: bool,
              policy: Policy, smooth: bool, free=(), defaults: NoiseParams | None = None,
              t_ref=None, alt_ref=None, max_cal_epochs: int | None = None) -> FuseOutcome:
    """Identify the free parameters (if any), then filter and smooth every run."""
    from . import calibrate as C

    m = len(ri.tau)
    if ri.quiet_stretches and ri.still is None:
        from .rest import rest_plan
        plan = rest_plan(ri.tau, ri.z, ri.quiet_stretches, params.white_noise_std_m, ri.ground)
        ri = replace(ri, still=plan.still, rest_gaps=plan.bridged)
    seg = segment(ri.tau, ri.imu_gaps, ri.t_imu[0], ri.t_imu[-1], ri.baro_gap_s, ri.rest_gaps)
    # the scale pivots on the first baro sample with INS (baro-only epochs before the inertial
    # data starts must not move the fused altitude where the INS is)
    pivot = float(ri.z[seg.runs[0][0]] if seg.runs else ri.z[0])
    free = list(free)
    phys, idle = [], []
    if ri.physics is not None and ri.reg is None:
        before = [k for k in free if k in C.PHYSICS]
        ri, free = _with_physics(ri, free, params)
        phys = [k for k in free if k in C.PHYSICS]
        idle = [k for k in before if k not in phys]

    def mk(idx):
        ep = build_epochs(ri, idx, params)
        return Epochs(**{**ep.__dict__, "pivot_m": pivot})

    runs = [mk(np.arange(a, b)) for a, b in seg.runs]
    cal = cal_runs = refs = None
    if free and runs:
        cal, cal_runs, refs, free = _identify(ri, seg, runs, mk, params,
                                              [k for k in free if k not in phys], with_bias,
                                              prior, defaults, t_ref, alt_ref, max_cal_epochs)
        quiet = {}
        if phys:
            phys, quiet = _physics_screen(cal, cal_runs, phys, with_bias, prior)
        if phys:
            verdict = _physics_test(cal, cal_runs, refs, free, phys, with_bias, prior, defaults)
            adopted = [k for k in phys if verdict.get(k, (0, 0, False))[2]]
            veto = ""
            if adopted:     # identified again with the adopted coefficients free
                before = cal, cal_runs, refs, free
                cal, cal_runs, refs, free = _identify(
                    ri, seg, runs, mk, replace(cal.params, **{k: verdict[k][0] for k in adopted}),
                    [k for k in free if k not in C.REF_ONLY or k == "scale"] + adopted,
                    with_bias, prior, defaults, t_ref, alt_ref, max_cal_epochs)
                veto = _reference_veto(ri, seg, runs, before[0], cal, prior, with_bias, policy,
                                       smooth, pivot, t_ref, alt_ref)
                if veto:
                    cal, cal_runs, refs, free = before
                    verdict = {k: (v, ci, False, lr) for k, (v, ci, _, lr) in verdict.items()}
            _physics_estimates(cal, {**quiet, **verdict}, idle, veto)
        elif idle or quiet:
            _physics_estimates(cal, quiet, idle)
        params = cal.params
    out, tracks, var_mean = _filter_all(ri, seg, runs, params, prior, with_bias, policy, smooth,
                                        pivot, cal)
    mode = "inertial"
    guard = []
    dep = _departures(out, ri, params, pivot)
    if dep and cal is not None and _safe_side(cal, cal_runs, refs, free, with_bias, prior,
                                              defaults, float(ri.tau[-1] - ri.tau[0]), force=True):
        params = cal.params
        guard.append(f"the fused altitude left the baro beyond its error model for "
                     f"{_dep_s(ri.tau, dep):.0f} s: identified again on the safe side (no slow "
                     f"baro error)")
        out, tracks, var_mean = _filter_all(ri, seg, runs, params, prior, with_bias, policy,
                                            smooth, pivot, cal)
        dep = _departures(out, ri, params, pivot)
    if dep:
        seg = segment(ri.tau, ri.imu_gaps, ri.t_imu[0], ri.t_imu[-1], ri.baro_gap_s, ri.rest_gaps,
                      restarts=[a for a, _ in dep])
        runs = [mk(np.arange(a, b)) for a, b in seg.runs]
        guard.append(f"the fused altitude left the baro beyond its error model at "
                     f"{', '.join(f'{ri.tau[a]:.1f} s' for a, _ in dep[:5])}"
                     f"{' ...' if len(dep) > 5 else ''} ({_dep_s(ri.tau, dep):.0f} s in all): the "
                     f"filter restarts from the baro there (status reanchored); the inertial data "
                     f"cannot be trusted there (check the IMU and attitude: baroins inspect)")
        out, tracks, var_mean = _filter_all(ri, seg, runs, params, prior, with_bias, policy,
                                            smooth, pivot, cal, restarts=set(a for a, _ in dep))
    why = _ins_unusable(cal, out, dep, ri.tau) if cal is not None else None
    if why:
        bo = _baro_only(ri, seg, runs, cal, free, with_bias, prior, defaults, refs_all=None)
        if bo is not None and (_ins_loglik(bo[0], bo[1], with_bias, prior)
                               >= _ins_loglik(cal, runs, with_bias, prior) - SAFE_GM_LR / 2):
            cal, bruns = bo
            params = cal.params
            mode = "baro-only"
            guard = [g for g in guard if "restarts from the baro" not in g]
            guard.append(f"the inertial data cannot be used ({why}): a baro-only smoother "
                         f"(summary.json mode baro-only); the fused altitude is the baro's, "
                         f"smoothed; check the IMU and attitude (baroins inspect)")
            seg = segment(ri.tau, ri.imu_gaps, ri.t_imu[0], ri.t_imu[-1], ri.baro_gap_s,
                          ri.rest_gaps)
            runs = bruns
            out, tracks, var_mean = _filter_all(ri, seg, runs, params, prior, with_bias, policy,
                                                smooth, pivot, cal)
        else:
            guard.append(f"the inertial data are suspect ({why}), but the baro alone explains "
                         f"the log worse: the fused altitude is kept; check the IMU and attitude "
                         f"(baroins inspect)")
    return FuseOutcome(t_s=ri.tau, alt_baro_m=ri.z, alt_fused_m=out["fused"],
                       alt_fused_std_m=out["fstd"], alt_filtered_m=out["filt"],
                       alt_filtered_std_m=out["filtstd"], vz_fused_mps=out["vz"],
                       bias_mps2=out["bias"] if with_bias else None, innovation_m=out["nu"],
                       S_m2=out["S"], status=out["st"], P_diag=out["P"], K=out["K"],
                       params=params, calibration=cal, n_runs=len(runs), tracks=tracks,
                       var_mean_error_m2=float(var_mean) if smooth else math.nan,
                       mode=mode, guard=guard)


#: baro-only epochs within this of a run's first or last epoch take the run's state carried
#: to them (constant vertical speed), weighed with the baro
EDGE_S = 5.0


def _edges(out, tau, seg, tracks, params, bstd) -> None:
    """The baro-only epochs just before the first run starts or after the last one ends (the
    baro logging a moment before the IMU, or after it stops): the run's edge state carried
    there at constant vertical speed, its variance grown by the accelerometer noise, weighed
    with the baro (inverse variances; in place).  The filtered altitude takes the filter's last
    state after a run only: before one, it has seen nothing of it."""
    if not seg.runs:
        return
    vb = bstd ** 2
    q = params.accel_psd_m2_per_s3
    a0, b1 = seg.runs[0][0], seg.runs[-1][1]
    # the log's own edges only: inside the log, epochs between two runs (an IMU gap) stay the
    # baro's, as the filter that restarts after them knows nothing of them.  (tracks, the
    # edge's index in its track, the edge epoch, the baro-only epochs beyond it, causal)
    sides = ((tracks[0], 0, a0, range(a0 - 1, -1, -1), False),
             (tracks[-1], -1, b1 - 1, range(b1, len(tau)), True))
    for tr, j, e, ks, causal in sides:
        Xs = tr.Xs if tr.Xs is not None else tr.Xf
        Ps = tr.Ps if tr.Ps is not None else tr.Pf
        series = [("fused", "fstd", Xs, Ps)] + ([("filt", "filtstd", tr.Xf, tr.Pf)] if causal else [])
        for k in ks:
            dt = float(tau[k] - tau[e])
            if abs(dt) > EDGE_S:
                break
            for key, skey, X, P in series:
                xe = X[j, 0] + X[j, 1] * dt
                ve = P[j, 0, 0] + 2 * P[j, 0, 1] * dt + P[j, 1, 1] * dt * dt + q * abs(dt) ** 3 / 3
                w = (1 / ve) / (1 / ve + 1 / vb)
                out[key][k] = w * xe + (1 - w) * out[key][k]
                out[skey][k] = math.sqrt(1 / (1 / ve + 1 / vb))
            out["vz"][k] = Xs[j, 1]


def _filter_all(ri, seg, runs, params, prior, with_bias, policy, smooth, pivot, cal,
                restarts=frozenset()):
    """Filter (and smooth) every run; the per-epoch arrays over the log (epochs outside the
    runs get the baro), the run tracks and the variance of the mean error.  ``restarts``: run
    starts where the output guard restarted the filter (status reanchored, not gap)."""
    m = len(ri.tau)
    ni = 3 if with_bias else 2
    nx = ni + 2
    out = dict(fused=np.array(ri.z, float), fstd=np.full(m, np.nan), filt=np.array(ri.z, float),
               filtstd=np.full(m, np.nan), vz=np.full(m, np.nan), bias=np.full(m, np.nan),
               nu=np.full(m, np.nan), S=np.full(m, np.nan),
               st=np.full(m, int(Status.GAP), np.int8), P=np.full((m, nx), np.nan),
               K=np.full((m, nx), np.nan))
    s = params.scale
    # baro alone: the scale undone, its whole error as the std
    bstd = math.sqrt(params.sigma2_m2 + params.white_noise_std_m ** 2) / s
    out["fused"] = pivot + (out["fused"] - pivot) / s
    out["filt"] = out["fused"].copy()
    out["fstd"][:] = bstd
    out["filtstd"][:] = bstd
    tracks = []
    for (a, b), ep in zip(seg.runs, runs):
        tr = run_filter_pass(ep, params, prior, with_bias, policy, smooth)
        tracks.append(tr)
        sl = slice(a, b)
        Xs = tr.Xs if tr.Xs is not None else tr.Xf
        Ps = tr.Ps if tr.Ps is not None else tr.Pf
        out["fused"][sl] = Xs[:, 0]
        out["fstd"][sl] = np.sqrt(np.maximum(Ps[:, 0, 0], 0.0))
        out["filt"][sl] = tr.Xf[:, 0]
        out["filtstd"][sl] = np.sqrt(np.maximum(tr.Pf[:, 0, 0], 0.0))
        out["vz"][sl] = Xs[:, 1]
        if with_bias:
            out["bias"][sl] = Xs[:, 2]
        # reported in the error-state convention of core/kalman.py: z = h_ins - h_baro,
        # so the innovation is INS minus baro and the baro states' gains change sign
        out["nu"][sl] = -tr.innovation_m
        out["S"][sl] = tr.S_m2
        st = tr.status.copy()
        if a > 0:                         # the filter restarts here
            st[0] = int(Status.REANCHORED if a in restarts else Status.GAP)
        out["st"][sl] = st
        out["P"][sl] = np.diagonal(tr.Pf, axis1=1, axis2=2)
        Kr = tr.K.copy()
        Kr[:, ni:] *= -1.0
        out["K"][sl] = Kr
    _edges(out, ri.tau, seg, tracks, params, bstd)
    # an identified scale is known only to its interval: that uncertainty grows with the height
    # above the pivot and is in no filter covariance (the filter takes the scale as given)
    e = cal.estimates.get("scale") if cal is not None else None
    # the variance of the mean altitude error over the log (what a mean-removed comparison
    # with a reference on another datum takes out): runs independent, the scale's share common
    n_all = max(m, 1)
    var_mean = (sum(t.sum_cov_hh_m2 for t in tracks) + bstd ** 2 * (m - sum(len(t.t_s) for t in tracks))
                ) / n_all ** 2
    if e is not None and e.source == "identified" and e.ci95 is not None:
        sd_s = (e.ci95[1] - e.ci95[0]) / 3.92
        add = (sd_s * (out["fused"] - pivot) / s) ** 2
        out["fstd"] = np.sqrt(out["fstd"] ** 2 + add)
        out["filtstd"] = np.sqrt(out["filtstd"] ** 2 + add)
        var_mean += (sd_s * np.mean(out["fused"] - pivot) / s) ** 2
    return out, tracks, var_mean


def _departures(out, ri, params, pivot) -> list:
    """core/guard.py's departures of the fused (and the filtered) altitude from the baro."""
    from .guard import departures

    zb = pivot + (np.asarray(ri.z, float) - pivot) / params.scale
    rate = max(params.beta_per_s, params.omega_rad_per_s)
    s2 = params.sigma2_m2
    dep = departures(ri.tau, out["fused"], out["fstd"], zb, s2, rate, params.white_noise_std_m)
    dep += departures(ri.tau, out["filt"], out["filtstd"], zb, s2, rate, params.white_noise_std_m)
    if not dep:
        return []
    dep.sort()
    merged = [list(dep[0])]
    for a, b in dep[1:]:
        if a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


def _dep_s(tau, dep) -> float:
    return float(sum(tau[b - 1] - tau[a] for a, b in dep))


#: the INS is unusable when the identified accelerometer noise reaches this share of its bound
A_UNUSABLE_SHARE = 0.5
#: an identified A beyond this (m^2/s^3: 0.3 m/s/sqrt(s) of velocity random walk, 5x the
#: noisiest real log of the dev set, a vibrating 25 Hz copter's 0.06) says the INS disagrees
#: with the baro: the baro-only model is tried against it
A_SUSPECT_M2_PER_S3 = 0.3


def _ins_unusable(cal, out, dep, tau) -> str | None:
    """Why the inertial data cannot be used (A at its upper bound, the innovations' NIS far out
    of band, the output guard restarting over a quarter of the log), or None."""
    from . import calibrate as C

    e = cal.estimates.get("accel_psd_m2_per_s3")
    if e is not None and e.source != "config" and e.value >= A_UNUSABLE_SHARE * C.BOUNDS[
            "accel_psd_m2_per_s3"][1]:
        return f"the accelerometer noise the likelihood needs is {e.value:.3g} m^2/s^3, at its bound"
    if e is not None and e.source != "config" and e.value >= A_SUSPECT_M2_PER_S3:
        return (f"the accelerometer noise the likelihood needs is {e.value:.3g} m^2/s^3, beyond "
                f"any IMU's: the INS barely constrains the altitude")
    nis = out["nu"] ** 2 / out["S"]
    nis = nis[np.isfinite(nis)]
    if len(nis) > 30:
        m = float(np.mean(np.minimum(nis, 100.0)))
        if m > 3.0:
            return f"mean NIS {m:.1f}"
    if dep and _dep_s(tau, dep) > 0.25 * float(tau[-1] - tau[0]):
        return f"the fused altitude left the baro for {_dep_s(tau, dep):.0f} s"
    return None


def _ins_loglik(cal, runs, with_bias, prior) -> float:
    """The innovation log-likelihood of the runs with the INS, at cal's parameters."""
    from . import calibrate as C
    from .vertical import loglik

    pol = Policy(huber_nis=C.HUBER_NIS)
    return float(sum(loglik(r, cal.params, prior, with_bias, pol) for r in runs if len(r) >= 5))


def _baro_only(ri, seg, runs, cal, free, with_bias, prior, defaults, refs_all=None):
    """(calibration, runs) of the baro alone: the INS increments zeroed, so that the INS states
    become a kinematic model (white acceleration of PSD A: the vehicle's own motion) and the
    filter a smoother of the baro; A and the baro error identified again.  None when nothing
    can be identified."""
    from . import calibrate as C

    bruns = [Epochs(**{**ep.__dict__, "dh_m": np.zeros(len(ep)), "dv_mps": np.zeros(len(ep)),
                       "q_extra": np.zeros((len(ep), 3)), "v0_mps": 0.0, "v0_var": 0.0})
             for ep in runs]
    fr = [k for k in free if k in C.CONFIG_KEY and k not in C.REF_ONLY]
    if not fr:
        return None
    p = replace(cal.params, accel_psd_m2_per_s3=1.0)
    n = sum(len(r) for r in bruns)
    d = int(math.ceil(n / C.MAX_EPOCHS))
    sub = bruns if d <= 1 else [Epochs(**{k: (v[i] if isinstance(v, np.ndarray) and len(v) == len(r)
                                              else v) for k, v in r.__dict__.items()})
                                for r in bruns for i in [np.arange(0, len(r), d)] if len(i) >= 5]
    if d > 1:      # the decimated epochs: their intervals are the sum of what they skip
        sub = [Epochs(**{**r.__dict__, "dt_s": np.diff(r.t_s, prepend=r.t_s[0])}) for r in sub]
    c = C.calibrate(sub, p, fr, with_bias=with_bias, prior=prior, defaults=defaults, starts=3)
    return c, bruns



def _with_physics(ri: RunInputs, free: list, params):
    """ri with the physics regressors on every epoch, and ``free`` less the physics
    coefficients the log does not excite (their regressors too small to see)."""
    from . import calibrate as C
    from .physics import excited, regressors

    reg = regressors(ri.tau, ri.z, ri.lat_deg, ri.alt_offset_m, ri.physics,
                     ground_height_m=params.ground_height_m, max_gap_s=max(ri.baro_gap_s, 1.0))
    from .physics import HAG

    on = set(excited(reg))
    if ri.physics.hag_m is None:
        # the ground effect needs the height above ground: from the baro it is as wrong as the
        # baro's own error (metres), so only a rangefinder determines it
        on.discard("ground_offset_m")
    hag = reg.pop(HAG, None)
    reg.pop("ground_offset_m", None)       # made from hag with the height scale (Epochs.baro)
    free = [k for k in free if k not in C.PHYSICS or k in on]
    return replace(ri, reg=reg or None, hag_m=hag), free


#: a physics candidate whose score test (its likelihood ratio freed alone from the model
#: identified without it, a quadratic from three likelihoods) stays below this goes no further
SCREEN_LR = 1.0


def _physics_screen(cal, cal_runs, cand, with_bias, prior) -> tuple[list, dict]:
    """(the candidates worth the likelihood-ratio test, {the others: (estimate, (lo95, hi95),
    False, ratio)}).  Each is freed alone at the model identified without the physics terms:
    the log-likelihood at 0 and at +-h gives its slope and curvature, the one-step estimate
    -g/H, its conditional 95 % interval and ratio g^2/(-H).  Three likelihood passes a
    candidate, where the full test takes a calibration: on an hour's log whose baro has no
    such terms the full test of seven candidates took 0.5 s of a 3.7-s fuse."""
    from . import calibrate as C

    def ll(p):
        return _ins_loglik(C.Calibration(params=p), cal_runs, with_bias, prior)

    l0 = ll(cal.params)
    keep, quiet = [], {}
    for k in cand:
        h = 0.5 / C.LIN_U.get(k, C.LIN_SCALE)       # half a unit of its linear coordinate
        lp = ll(replace(cal.params, **{k: h}))
        lm = ll(replace(cal.params, **{k: -h}))
        g = (lp - lm) / (2 * h)
        H = (lp - 2 * l0 + lm) / (h * h)
        if not (np.isfinite(g) and np.isfinite(H)) or H >= 0:
            keep.append(k)
            continue
        lr = g * g / -H
        if lr >= SCREEN_LR:
            keep.append(k)
            continue
        v, sd = -g / H, 1.0 / math.sqrt(-H)
        quiet[k] = (float(v), (float(v - 1.96 * sd), float(v + 1.96 * sd)), False, float(lr))
    return keep, quiet


def _physics_test(cal, cal_runs, refs, free, cand, with_bias, prior, defaults) -> dict:
    """The likelihood-ratio test of each physics coefficient (in ``cand``) against the model
    identified without them (``cal``, on ``cal_runs``): the coefficients identified together
    with the others, then each held at 0 with the others identified again.  Adopted where the
    ratio reaches chi2(1) 95 %.  Returns coefficient -> (estimate, (lo95, hi95) or None,
    adopted, likelihood ratio).

    The test is the baro's innovations against the INS alone, the reference left out: a GPS
    altitude's own errors follow the flight (its filter's lag along climbs and speed changes,
    multipath near the ground) and would be taken for the baro's (on ArduPilot SITL logs,
    whose baro has no such terms, four coefficients passed with the GPS in the test and the
    fused error doubled; none without it)."""
    from . import calibrate as C

    allf = [k for k in free if k not in C.REF_ONLY or k == "scale"] + list(cand)
    refs = None
    c1 = C.calibrate(cal_runs, cal.params, allf, with_bias=with_bias, prior=prior, refs=refs,
                     defaults=defaults, starts=1)
    out = {}
    for k in cand:
        e = c1.estimates.get(k)
        if e is None or c1.loglik is None:
            continue
        c0 = C.calibrate(cal_runs, replace(c1.params, **{k: 0.0}), [q for q in allf if q != k],
                         with_bias=with_bias, prior=prior, refs=refs, defaults=defaults,
                         starts=1)
        lr = 2.0 * (c1.loglik - c0.loglik) if c0.loglik is not None else math.inf
        ok = e.source == "identified" and lr >= C.CHI2_1_95
        out[k] = (float(e.value), e.ci95, bool(ok), float(max(lr, 0.0)))
    return out


def _reference_veto(ri, seg, runs, cal0, cal1, prior, with_bias, policy, smooth, pivot, t_ref,
                    alt_ref) -> str:
    """Why the adopted physics terms are not kept, or "": with a reference, the fused altitude
    they give may not be farther from it (error std, datums removed) than the one without
    them.  The likelihood ratio can prefer a term that explains a baro error the INS shows by
    one it does not (a baro that lags, an accelerometer's scale): the reference, an
    independent height, vetoes it (a 2014 copter's 24 Pa of 'propwash', likelihood ratio 99,
    moved the fused altitude 6 % farther from its GPS than the baro is)."""
    if t_ref is None or alt_ref is None or len(t_ref) < 10:
        return ""
    tr = np.asarray(t_ref, float)
    ar = np.asarray(alt_ref, float)

    def spread(cal):
        out = _filter_all(ri, seg, runs, cal.params, prior, with_bias, policy, smooth, pivot,
                          cal)[0]
        ok = np.isfinite(out["fused"])
        inside = (tr >= ri.tau[ok][0]) & (tr <= ri.tau[ok][-1]) & np.isfinite(ar)
        e = np.interp(tr[inside], ri.tau[ok], out["fused"][ok]) - ar[inside]
        return float(np.std(e)) if len(e) >= 10 else math.nan

    s0, s1 = spread(cal0), spread(cal1)
    if np.isfinite(s0) and np.isfinite(s1) and s1 > s0:
        return (f"with it the fused altitude is farther from the reference (error std {s1:.3f} "
                f"m against {s0:.3f} m without)")
    return ""


def _physics_estimates(cal, verdict: dict, idle=(), veto: str = "") -> None:
    """The calibration's entries for the physics coefficients tested (in place): adopted
    ones as identified (their estimate from the final identification), the others held at 0
    with the log's estimate, interval and likelihood ratio in the note.  ``cal.physics`` keeps
    the test's joint estimates and intervals of every coefficient tested (all of them free
    together: the interval of one includes what its trade with the others allows, where the
    final identification's is conditional on the ones not adopted being 0)."""
    from . import calibrate as C

    cal.physics = dict(verdict)
    for k in idle:
        cal.estimates[k] = C.ParamEstimate(0.0, None, "default (not excited)", False,
                                           "the log does not excite it (its input is missing "
                                           "or too small to see): 0 is used")
    for k, (v, ci, ok, lr) in verdict.items():
        e = cal.estimates.get(k)
        if ok and e is not None:
            cal.estimates[k] = C.ParamEstimate(e.value, e.ci95, e.source, e.determined,
                                               (e.note + "; " if e.note else "") +
                                               f"adopted: likelihood ratio {lr:.1f} >= "
                                               f"{C.CHI2_1_95}")
            continue
        cal.params = replace(cal.params, **{k: 0.0})
        why = (f"likelihood ratio {lr:.2f} >= {C.CHI2_1_95}, but {veto}" if veto and
               lr >= C.CHI2_1_95 else f"likelihood ratio {lr:.2f} < {C.CHI2_1_95}")
        cal.estimates[k] = C.ParamEstimate(
            0.0, ci, "default (not adopted)", True,
            (f"the log's {v:.4g} (95 % {ci[0]:.4g}-{ci[1]:.4g}) " if ci else
             f"the log's {v:.4g} ") + f"is not adopted: {why}")
