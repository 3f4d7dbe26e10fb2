"""One log's fuse computation: aligned arrays and FuseSettings -> FusionResult (no files, no
text, no config: pipeline/settings.py builds the settings from the config).

:func:`fuse_inputs` runs the model the settings name (core/models.py's table): the
fixed-gain loop on the paper's feedback formulation (core/fusion.py), or the paper's filter
and its bias variant on the engine (estimate/engine.py) with the self-calibration
(estimate/plans.py), then resamples to the output rate and puts the reference, truth and
onboard altitudes on the output rows.  The orchestration (reading, aligning, the summary,
writing) is pipeline/fuse.py's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..core.interp import gap_threshold, interp_no_bridge
from ..core.models import model_spec
from ..core.status import Status
from ..errors import InputError
from . import params as T
from . import physics as PH
from .engine import Epochs, Policy, Prior, ground_effect_r_mult, run as run_filter_pass
from .epochs import RunInputs, free_ins_at, regressors_for, runs_at, segment
from .identify import Problem, identify
from .layout import StateLayout
from .params import NoiseParams
from .baro_terms import has_measured_height
from .plans import MAX_EPOCHS, FuseLog, Identified, fuse_plan
from .steps import SAFE_GM_LR, safe_side


@dataclass(frozen=True)
class FuseSettings:
    """What one log's fuse computation needs (SI units in the names), built from the config by
    pipeline/settings.py.

    model, smooth : filter.model, filter.smooth
    params : the config's noise values (NoiseParams); defaults : the fallback of undetermined
        ones; free : the parameters to identify (those the config leaves out; none with
        calibration off)
    prior : estimate/engine.Prior (the initial stds)
    gate_nis : the gate's NIS threshold (inf: none); max_reject : outliers in a row before the
        INS is re-anchored
    baro_delay_s, max_gap_s, output_rate_hz : the [filter] keys
    ground_band_m, ground_skip, ground_scale : the ground-effect policy (band 0: off)
    loop3_tau_s : the third-order loop's time constant
    """

    model: str
    smooth: bool
    params: NoiseParams
    defaults: NoiseParams
    free: tuple = ()
    prior: Prior = Prior()
    gate_nis: float = math.inf
    max_reject: int = 2
    baro_delay_s: float = 0.0
    max_gap_s: float = 1.0
    output_rate_hz: float = 0.0
    ground_band_m: float = 0.0
    ground_skip: bool = False
    ground_scale: float = 10.0
    loop3_tau_s: float = 10.0

    def for_model(self, model: str | None = None, smooth: bool | None = None) -> "FuseSettings":
        """The same settings with another model / smoothing (None: as they are)."""
        return replace(self, model=self.model if model is None else model,
                       smooth=self.smooth if smooth is None else bool(smooth))

    def free_for(self, layout: StateLayout) -> list[str]:
        """The parameters to identify that this model has (no bias walk without its state)."""
        from . import params as T

        return [k for k in self.free if T.in_model(T.PARAM[k], layout)]


@dataclass(frozen=True)
class FusionResult:
    """Per-output-row fused altitude and the filter's diagnostics (m rows, n states).

    Rows are the filter epochs (one per baro sample, time = baro time - baro_delay_s) unless
    filter.output_rate_hz resamples them.  ``alt_fused_m`` is the best estimate (smoothed when
    smoothing is on); ``alt_filtered_m`` the causal filter's.
    """

    model: str
    smoothed: bool
    state_names: tuple
    t_s: np.ndarray
    alt_fused_m: np.ndarray
    alt_fused_std_m: np.ndarray
    alt_filtered_m: np.ndarray
    alt_filtered_std_m: np.ndarray
    vz_fused_mps: np.ndarray
    alt_baro_m: np.ndarray
    alt_ins_free_m: np.ndarray
    innovation_m: np.ndarray
    nis: np.ndarray
    status: np.ndarray             # per row: core/status.py Status codes
    P_diag: np.ndarray             # (m, n) filtered covariance diagonal
    K: np.ndarray                  # (m, n) gains (NaN where no update)
    cov_columns: tuple = ()
    gain_columns: tuple = ()
    alt_ref_m: np.ndarray | None = None
    alt_truth_m: np.ndarray | None = None
    alt_onboard_m: np.ndarray | None = None
    bias_mps2: np.ndarray | None = None   # total accelerometer-bias estimate (bias models)
    epoch: dict = field(default_factory=dict, repr=False)  # epoch-rate arrays when resampled
    track: object = field(default=None, repr=False)          # core FilterTrack / FuseOutcome
    calibration: object = field(default=None, repr=False)    # estimate/params.Calibration

    def status_names(self) -> np.ndarray:
        """fused.csv's status column: ok / rejected / reanchored / gap per row."""
        return np.asarray(Status.names(), dtype=object)[np.asarray(self.status, np.int64)]

    def columns(self, with_status: bool = True) -> dict:
        """fused.csv columns in docs/design.md order (the status last; ``with_status`` False leaves
        it out: the CSV writer takes it as codes, report/fuse_report.py)."""
        cols = {"time_s": self.t_s, "alt_fused_m": self.alt_fused_m,
                "alt_fused_std_m": self.alt_fused_std_m, "alt_filtered_m": self.alt_filtered_m,
                "alt_filtered_std_m": self.alt_filtered_std_m, "vz_fused_mps": self.vz_fused_mps,
                "alt_baro_m": self.alt_baro_m, "alt_ins_free_m": self.alt_ins_free_m,
                "innovation_m": self.innovation_m, "nis": self.nis}
        if self.alt_ref_m is not None:
            cols["alt_ref_m"] = self.alt_ref_m
        if self.alt_truth_m is not None:
            cols["alt_truth_m"] = self.alt_truth_m
        if with_status:
            cols["status"] = self.status_names()
        return cols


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
    calibration: object = None    # estimate/params.Calibration or None
    n_runs: int = 0
    tracks: list = field(default_factory=list)
    var_mean_error_m2: float = math.nan   # variance of the fused altitude error's mean over the log
    mode: str = "inertial"        # "inertial", or "baro-only" where the INS could not be used
    guard: list = field(default_factory=list)   # what the output guard did (warning lines)

    @property
    def nis(self) -> np.ndarray:
        return self.innovation_m ** 2 / self.S_m2


# --------------------------------------------------------------------------- the runs
@dataclass(frozen=True)
class _Log:
    """One log's runs as fuse_runs filters them: the inputs, the segmentation, the runs'
    Epochs, the pivot, how to filter (prior, layout, policy, smooth) and the config's noise
    values the epochs were built with."""

    ri: RunInputs
    seg: object
    runs: list
    pivot: float
    how: tuple
    params: object

    def rebuilt(self, seg, params=None, runs=None) -> "_Log":
        """The log cut as ``seg`` says, its runs built again with NoiseParams ``params`` (their
        initial speeds' significance) unless ``runs`` are given."""
        if runs is None:
            runs = runs_at(self.ri, seg.runs, params, self.pivot)
        return replace(self, seg=seg, runs=runs)

    def segment(self, restarts=()):
        ri = self.ri
        return segment(ri.tau, ri.imu_gaps, ri.t_imu[0], ri.t_imu[-1], ri.baro_gap_s,
                       ri.rest_gaps, restarts=restarts)


def _at_rest(ri: RunInputs, params) -> RunInputs:
    """ri with its epochs at rest (core/rest.py's plan from the IMU's quiet stretches)."""
    if not ri.quiet_stretches or ri.still is not None:
        return ri
    from ..core.rest import rest_plan

    plan = rest_plan(ri.tau, ri.z, ri.quiet_stretches, params.white_noise_std_m, ri.ground)
    return replace(ri, still=plan.still, rest_gaps=plan.bridged)


def fuse_runs(ri: RunInputs, params, prior: Prior, *, layout: StateLayout, policy: Policy,
              smooth: bool, free=(), defaults=None, t_ref=None, alt_ref=None,
              max_cal_epochs: int | None = None) -> FuseOutcome:
    """Identify the free parameters (if any: fuse's plan, then the physics coefficients'
    test), filter and smooth every run, and guard the output (:func:`_guarded`)."""
    ri = _at_rest(ri, params)
    seg = segment(ri.tau, ri.imu_gaps, ri.t_imu[0], ri.t_imu[-1], ri.baro_gap_s, ri.rest_gaps)
    # the scale pivots on the first baro sample with INS (baro-only epochs before the inertial
    # data starts must not move the fused altitude where the INS is)
    pivot = float(ri.z[seg.runs[0][0]] if seg.runs else ri.z[0])
    log = _Log(ri, seg, runs_at(ri, seg.runs, params, pivot), pivot,
               (prior, layout, policy, smooth), params)
    free = list(free)
    phys, idle = [], []
    if ri.regressors is not None:
        tested = [k for k in free if k in PH.tested_rows()]
        phys = PH.candidates(free, ri.regressors, params, ri.measured_height)
        idle = [k for k in tested if k not in phys]
        free = [k for k in free if k not in idle]
    found = None
    if free and log.runs:
        found = _identified(log, free, phys, idle, defaults, (t_ref, alt_ref), max_cal_epochs)
        params = found.cal.params
    out, (tracks, n_runs), var_mean, mode, guard, found = _guarded(log, params, found, defaults)
    cal = None if found is None else found.cal
    params = params if cal is None else cal.params
    return FuseOutcome(t_s=ri.tau, alt_baro_m=ri.z, alt_fused_m=out["fused"],
                       alt_fused_std_m=out["fstd"], alt_filtered_m=out["filt"],
                       alt_filtered_std_m=out["filtstd"], vz_fused_mps=out["vz"],
                       bias_mps2=out["bias"] if layout.with_bias else None,
                       innovation_m=out["nu"], S_m2=out["S"], status=out["st"],
                       P_diag=out["P"], K=out["K"], params=params, calibration=cal,
                       n_runs=n_runs, tracks=tracks,
                       var_mean_error_m2=float(var_mean) if smooth else math.nan,
                       mode=mode, guard=guard)


def _identified(log: _Log, free, phys, idle, defaults, ref, max_epochs) -> Identified:
    """fuse's plan on the rows of ``free`` but the physics candidates ``phys``, then those
    screened, tested and adopted (estimate/physics.py), identified again with the adopted
    ones, unless the reference vetoes them (:func:`_reference_veto`)."""
    prior, layout = log.how[0], log.how[1]
    t_ref, alt_ref = ref
    flog = FuseLog(log.ri, log.seg.runs, log.runs, log.pivot, log.params, t_ref, alt_ref)

    def plan(start, rows):
        return fuse_plan(flog, rows, layout=layout, prior=prior, defaults=defaults,
                         max_epochs=max_epochs, start=start)
    found = plan(None, [k for k in free if k not in phys])
    quiet = {}
    if phys:
        phys, quiet = PH.screen(found.cal, found.sub, phys)
    if not phys:
        if idle or quiet:
            found = replace(found, cal=PH.estimates(found.cal, quiet, idle))
        return found
    verdict = PH.test(found.cal, found.sub, found.free, phys, defaults)
    adopted = [k for k in phys if verdict.get(k, (0, 0, False))[2]]
    veto = ""
    if adopted:     # identified again with the adopted coefficients free
        before = found
        found = plan(replace(found.cal.params, **{k: verdict[k][0] for k in adopted}),
                     PH.without_reference(found.free) + adopted)
        veto = _reference_veto(log, before.cal, found.cal, t_ref, alt_ref)
        if veto:
            found = before
            verdict = {k: (v, ci, False, lr) for k, (v, ci, _, lr) in verdict.items()}
    return replace(found, cal=PH.estimates(found.cal, {**quiet, **verdict}, idle, veto))


def _reference_veto(log: _Log, cal0, cal1, t_ref, alt_ref) -> str:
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
    tau = log.ri.tau

    def spread(cal):
        out = _filter_all(log, cal.params, cal)[0]
        ok = np.isfinite(out["fused"])
        inside = (tr >= tau[ok][0]) & (tr <= tau[ok][-1]) & np.isfinite(ar)
        e = np.interp(tr[inside], tau[ok], out["fused"][ok]) - ar[inside]
        return float(np.std(e)) if len(e) >= 10 else math.nan

    s0, s1 = spread(cal0), spread(cal1)
    if np.isfinite(s0) and np.isfinite(s1) and s1 > s0:
        return (f"with it the fused altitude is farther from the reference (error std {s1:.3f} "
                f"m against {s0:.3f} m without)")
    return ""


def _guarded(log: _Log, params, found, defaults):
    """Filter every run, then the output guard (core/guard.py): where the fused altitude leaves
    the baro beyond its error model, identified again on the safe side; where it still does,
    the filter restarts from the baro there; where the inertial data cannot be used at all,
    the baro-only smoother when the baro alone explains the log as well.  Returns (the
    per-epoch columns, the tracks, the variance of the mean error, the mode, the guard's
    warnings, the identification)."""
    ri, tau = log.ri, log.ri.tau
    cal = None if found is None else found.cal
    out, tracks, var_mean = _filter_all(log, params, cal)
    mode, guard = "inertial", []
    dep = _departures(out, ri, params, log.pivot)
    if dep and cal is not None:
        cal2, changed = safe_side(cal, found.sub, found.free, defaults,
                                  float(tau[-1] - tau[0]), force=True)
        if changed:
            found, cal, params = replace(found, cal=cal2), cal2, cal2.params
            guard.append(f"the fused altitude left the baro beyond its error model for "
                         f"{_dep_s(tau, dep):.0f} s: identified again on the safe side (no slow "
                         f"baro error)")
            out, tracks, var_mean = _filter_all(log, params, cal)
            dep = _departures(out, ri, params, log.pivot)
    if dep:
        log = log.rebuilt(log.segment(restarts=[a for a, _ in dep]), params)
        guard.append(f"the fused altitude left the baro beyond its error model at "
                     f"{', '.join(f'{tau[a]:.1f} s' for a, _ in dep[:5])}"
                     f"{' ...' if len(dep) > 5 else ''} ({_dep_s(tau, dep):.0f} s in all): the "
                     f"filter restarts from the baro there (status reanchored); the inertial data "
                     f"cannot be trusted there (check the IMU and attitude: baroins inspect)")
        out, tracks, var_mean = _filter_all(log, params, cal, restarts=set(a for a, _ in dep))
    why = _ins_unusable(cal, out, dep, tau) if cal is not None else None
    if why:
        prior, layout = log.how[0], log.how[1]
        bo = _baro_only(log, cal, found.free, defaults)
        if bo is not None and (_ins_loglik(bo[0], bo[1], prior, layout)
                               >= _ins_loglik(cal, log.runs, prior, layout) - SAFE_GM_LR / 2):
            cal, bruns = bo
            found, params, mode = replace(found, cal=cal), cal.params, "baro-only"
            guard = [g for g in guard if "restarts from the baro" not in g]
            guard.append(f"the inertial data cannot be used ({why}): a baro-only smoother "
                         f"(summary.json mode baro-only); the fused altitude is the baro's, "
                         f"smoothed; check the IMU and attitude (baroins inspect)")
            # (the runs as they were cut, the segmentation without the guard's restarts)
            log = log.rebuilt(log.segment(), runs=bruns)
            out, tracks, var_mean = _filter_all(log, params, cal)
        else:
            guard.append(f"the inertial data are suspect ({why}), but the baro alone explains "
                         f"the log worse: the fused altitude is kept; check the IMU and attitude "
                         f"(baroins inspect)")
    return out, (tracks, len(log.runs)), var_mean, mode, guard, found


def _departures(out, ri, params, pivot) -> list:
    """core/guard.py's departures of the fused (and the filtered) altitude from the baro."""
    from ..core.guard import departures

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
#: the innovations' mean NIS (each capped at NIS_CAP) beyond this: the INS is unusable
NIS_UNUSABLE = 3.0
NIS_CAP = 100.0
#: the output guard restarting the filter over more than this share of the log: unusable
RESTARTED_SHARE = 0.25


def _ins_unusable(cal, out, dep, tau) -> str | None:
    """Why the inertial data cannot be used (A at its upper bound, the innovations' NIS far out
    of band, the output guard restarting over a quarter of the log), or None."""
    row = T.PARAM["accel_psd_m2_per_s3"]
    e = cal.estimates.get(row.name)
    if e is not None and e.source != T.CONFIG and e.value >= A_UNUSABLE_SHARE * row.hi:
        return f"the accelerometer noise the likelihood needs is {e.value:.3g} m^2/s^3, at its bound"
    if e is not None and e.source != T.CONFIG and e.value >= A_SUSPECT_M2_PER_S3:
        return (f"the accelerometer noise the likelihood needs is {e.value:.3g} m^2/s^3, beyond "
                f"any IMU's: the INS barely constrains the altitude")
    nis = out["nu"] ** 2 / out["S"]
    nis = nis[np.isfinite(nis)]
    if len(nis) > 30:
        m = float(np.mean(np.minimum(nis, NIS_CAP)))
        if m > NIS_UNUSABLE:
            return f"mean NIS {m:.1f}"
    if dep and _dep_s(tau, dep) > RESTARTED_SHARE * float(tau[-1] - tau[0]):
        return f"the fused altitude left the baro for {_dep_s(tau, dep):.0f} s"
    return None


def _ins_loglik(cal, runs, prior, layout) -> float:
    """The innovation log-likelihood of the runs with the INS, at cal's parameters."""
    return Problem(runs, None, prior, layout).loglik(cal.params)


def _decimated(ep: Epochs, d: int) -> Epochs:
    """Every d-th epoch of a run of the baro alone (its intervals the sum of what it skips)."""
    i = np.arange(0, len(ep), d)
    n = len(ep)
    kw = {f.name: getattr(ep, f.name) for f in fields(ep) if f.init}   # (not the memo)
    kw = {k: (v[i] if isinstance(v, np.ndarray) and len(v) == n else v) for k, v in kw.items()}
    if ep.regressors:
        kw["regressors"] = {k: v[i] for k, v in ep.regressors.items()}
    kw["dt_s"] = np.diff(kw["t_s"], prepend=kw["t_s"][0])
    return Epochs(**kw)


def _baro_only(log: _Log, cal, free, defaults):
    """(calibration, runs) of the baro alone: the INS increments zeroed, so that the INS states
    become a kinematic model (white acceleration of PSD A: the vehicle's own motion) and the
    filter a smoother of the baro; A and the baro error identified again.  None when nothing
    can be identified."""
    prior, layout = log.how[0], log.how[1]
    bruns = [replace(ep, dh_m=np.zeros(len(ep)), dv_mps=np.zeros(len(ep)),
                     q_extra=np.zeros((len(ep), 3)), v0_mps=0.0, v0_var=0.0) for ep in log.runs]
    fr = [k for k in free if T.PARAM[k].in_config and T.PARAM[k].needs != T.REFERENCE]
    if not fr:
        return None
    p = replace(cal.params, accel_psd_m2_per_s3=1.0)
    n = sum(len(r) for r in bruns)
    d = int(math.ceil(n / MAX_EPOCHS))
    sub = bruns if d <= 1 else [_decimated(r, d) for r in bruns if len(range(0, len(r), d)) >= 5]
    c = identify(sub, p, fr, layout=layout, prior=prior, defaults=defaults, starts=3)
    return c, bruns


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


def _filter_all(log: _Log, params, cal, restarts=frozenset()) -> tuple[dict, list, float]:
    """Every run filtered (and smoothed) with ``params`` (:func:`_filter_runs`), the log's
    edges (:func:`_edges`), and the scale's interval: (the per-epoch columns, the runs'
    tracks, the variance of the fused altitude error's mean over the log).  ``restarts``: run
    starts where the output guard restarted the filter (status reanchored, not gap)."""
    ri, pivot = log.ri, log.pivot
    m = len(ri.tau)
    out, tracks = _filter_runs(ri, log.seg, log.runs, params, log.how, pivot, restarts)
    s = params.scale
    bstd = math.sqrt(params.sigma2_m2 + params.white_noise_std_m ** 2) / s
    _edges(out, ri.tau, log.seg, tracks, params, bstd)
    # the variance of the mean altitude error over the log (what a mean-removed comparison
    # with a reference on another datum takes out): runs independent, the scale's share common
    n_all = max(m, 1)
    var_mean = (sum(t.sum_cov_hh_m2 for t in tracks) + bstd ** 2 * (m - sum(len(t.t_s) for t in tracks))
                ) / n_all ** 2
    # an identified scale is known only to its interval: that uncertainty grows with the height
    # above the pivot and is in no filter covariance (the filter takes the scale as given)
    e = cal.estimates.get("scale") if cal is not None else None
    if e is not None and e.source == T.IDENTIFIED and e.ci95 is not None:
        from .intervals import Z95

        sd_s = (e.ci95[1] - e.ci95[0]) / (2 * Z95)
        add = (sd_s * (out["fused"] - pivot) / s) ** 2
        out["fstd"] = np.sqrt(out["fstd"] ** 2 + add)
        out["filtstd"] = np.sqrt(out["filtstd"] ** 2 + add)
        var_mean += (sd_s * np.mean(out["fused"] - pivot) / s) ** 2
    return out, tracks, var_mean


def _filter_runs(ri, seg, runs, params, how, pivot, restarts=frozenset()) -> tuple[dict, list]:
    """Every run filtered (and smoothed) with ``params``; the epochs no run covers get the baro
    itself (its scale undone, its whole error as the std; status GAP).  ``how`` = (prior,
    layout, policy, smooth).  Returns (the per-epoch columns, the runs' tracks)."""
    prior, layout, policy, smooth = how
    m = len(ri.tau)
    ni, nx = layout.n_ins, layout.nx
    out = dict(fused=np.array(ri.z, float), fstd=np.full(m, np.nan), filt=np.array(ri.z, float),
               filtstd=np.full(m, np.nan), vz=np.full(m, np.nan), bias=np.full(m, np.nan),
               nu=np.full(m, np.nan), S=np.full(m, np.nan),
               st=np.full(m, int(Status.GAP), np.int8), P=np.full((m, nx), np.nan),
               K=np.full((m, nx), np.nan))
    s = params.scale
    bstd = math.sqrt(params.sigma2_m2 + params.white_noise_std_m ** 2) / s
    out["fused"] = pivot + (out["fused"] - pivot) / s
    out["filt"] = out["fused"].copy()
    out["fstd"][:] = bstd
    out["filtstd"][:] = bstd
    tracks = []
    for (a, b), ep in zip(seg.runs, runs):
        tr = run_filter_pass(ep, params, prior, layout, policy, smooth)
        tracks.append(tr)
        sl = slice(a, b)
        Xs = tr.Xs if tr.Xs is not None else tr.Xf
        Ps = tr.Ps if tr.Ps is not None else tr.Pf
        out["fused"][sl] = Xs[:, 0]
        out["fstd"][sl] = np.sqrt(np.maximum(Ps[:, 0, 0], 0.0))
        out["filt"][sl] = tr.Xf[:, 0]
        out["filtstd"][sl] = np.sqrt(np.maximum(tr.Pf[:, 0, 0], 0.0))
        out["vz"][sl] = Xs[:, 1]
        if layout.with_bias:
            out["bias"][sl] = Xs[:, layout.b]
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
    return out, tracks


# --------------------------------------------------------------------------- the models
def _fuse_kalman(inp, st: FuseSettings, spec, t_imu, tau, zb, f):
    """The paper's filter (and +bias) on the engine, the noise model identified from the log
    where the config leaves it out (estimate/plans.py)."""
    layout = StateLayout.of(spec)
    gap_s = gap_threshold(tau, st.max_gap_s)
    src = T.RegressorSource(inp, tau, zb, lat_deg=float(inp.lat_deg),
                            alt_offset_m=float(inp.baro_to_amsl_m), max_gap_s=max(gap_s, 1.0),
                            params=st.params)
    ri = RunInputs(tau=tau, z=zb, t_imu=t_imu, f_down=f, ins_alt=inp.ins_alt_m,
                   ins_vz=inp.ins_vz_mps, lat_deg=float(inp.lat_deg),
                   alt_offset_m=float(inp.baro_to_amsl_m),
                   imu_gaps=[(g.start_s, g.end_s) for g in inp.gaps if g.sensor == "imu"],
                   baro_gap_s=gap_s,
                   r_mult=ground_effect_r_mult(zb, st.ground_band_m, st.ground_skip,
                                               st.ground_scale),
                   saturated=_saturation_mask(inp, t_imu),
                   regressors=regressors_for(src),
                   quiet_stretches=getattr(inp, "quiet_stretches", None),
                   ground=ground_state(inp, tau), measured_height=has_measured_height(inp))
    policy = Policy(gate_nis=st.gate_nis, max_reject=st.max_reject)
    ref = inp.reference() if hasattr(inp, "reference") else None   # the gate's kept samples
    out = fuse_runs(ri, st.params, st.prior, layout=layout, policy=policy,
                    smooth=st.smooth and spec.smoothable, free=st.free_for(layout),
                    defaults=st.defaults, t_ref=None if ref is None else ref.t_s,
                    alt_ref=None if ref is None else ref.alt_m)
    ep = dict(t_s=tau, alt_fused_m=out.alt_fused_m, alt_fused_std_m=out.alt_fused_std_m,
              alt_filtered_m=out.alt_filtered_m, alt_filtered_std_m=out.alt_filtered_std_m,
              vz_fused_mps=out.vz_fused_mps, alt_baro_m=zb,
              alt_ins_free_m=_free_ins(inp, t_imu, f, tau, zb, out),
              innovation_m=out.innovation_m, nis=out.nis, status=out.status.astype(np.int16),
              P_diag=out.P_diag, K=out.K, bias_mps2=out.bias_mps2)
    return ep, out, out.calibration


def ground_state(inp, tau):
    """bool per epoch: the log's state says the vehicle is on the ground (landed, or disarmed
    in a log that shows it armed at least once: a log that never sets the armed flag says
    nothing by its absence), the last state before each epoch holding; None without a state."""
    st = getattr(inp, "state", None)
    if st is None or len(st.t_s) == 0:
        return None
    t = np.asarray(st.t_s, float)
    k = np.searchsorted(t, tau, side="right") - 1
    seen = k >= 0
    k = np.clip(k, 0, len(t) - 1)
    out = np.zeros(len(tau), bool)
    landed = st.landed
    if landed is not None and len(landed) == len(t):
        out |= np.asarray(landed, bool)[k]
    armed = st.armed
    if armed is not None and len(armed) == len(t) and np.asarray(armed, bool).any():
        out |= ~np.asarray(armed, bool)[k]
    out &= seen
    return out if out.any() else None


def _saturation_mask(inp, t_imu):
    """The reader's saturated-sample flags on the IMU clock, if it gives any."""
    sat = getattr(inp, "acc_saturated", None)
    if sat is None:
        return None
    sat = np.asarray(sat, bool)
    return sat if len(sat) == len(t_imu) else None


def _free_ins(inp, t_imu, f, tau, zb, out):
    """The uncorrected inertial altitude from the first epoch (the one that diverges), at the
    epochs; NaN once it has left any physical range (|h| > 1e7 m)."""
    if f is None:
        h = np.interp(tau, t_imu, inp.ins_alt_m)
        h = h - h[0] + zb[0]
    else:
        v0 = float(out.vz_fused_mps[0]) if np.isfinite(out.vz_fused_mps[0]) else 0.0
        h = free_ins_at(t_imu, f, tau, float(zb[0]), v0, float(inp.lat_deg),
                        float(inp.baro_to_amsl_m))
        h[~(np.abs(h) < 1e7)] = np.nan
    h[(tau < t_imu[0]) | (tau > t_imu[-1])] = np.nan      # no inertial data there
    return h


def _epochs_of(inp, st: FuseSettings):
    """(IMU times, filter epochs, their baro, specific force or None) of aligned inputs: the
    finite baro samples at increasing times, less the baro delay (those outside the inertial
    data kept: the baro alone there, status gap, so that an INS stream that ends early never
    truncates the output); InputError with too little to filter."""
    t_imu = np.asarray(inp.t_s, float)
    if len(t_imu) < 2:
        raise InputError("fewer than 2 inertial samples; fuse needs IMU specific force "
                         "(or an external INS altitude) over the flight")
    tb = np.asarray(inp.t_baro_s, float)
    zb = np.asarray(inp.alt_baro_m, float)
    ok = np.isfinite(tb) & np.isfinite(zb)
    tau = tb[ok] - st.baro_delay_s
    zb = zb[ok]
    keep = np.ones(len(tau), bool)
    if len(tau):
        keep[1:] &= np.diff(tau) > 0
    tau, zb = tau[keep], zb[keep]
    inside = int(np.count_nonzero((tau >= t_imu[0]) & (tau <= t_imu[-1])))
    if inside < 2:
        raise InputError(f"only {inside} baro samples fall inside the inertial data "
                         f"({t_imu[0]:.1f}-{t_imu[-1]:.1f} s, baro delay {st.baro_delay_s} s); "
                         f"check the log's time base or --start/--end")
    f = None if inp.f_down_mps2 is None else np.asarray(inp.f_down_mps2, float)
    if f is None and inp.ins_alt_m is None:
        raise InputError("no specific force and no external INS altitude; fuse needs one of them")
    return t_imu, tau, zb, f


def fuse_inputs(inp, settings: FuseSettings) -> FusionResult:
    """Run the filter (and smoother) on aligned inputs (align.AlignedInputs, or anything with
    its fields) with the settings pipeline/settings.py built from a config."""
    from . import feedback

    spec = model_spec(settings.model)
    smoothed = settings.smooth and spec.smoothable
    t_imu, tau, zb, f = _epochs_of(inp, settings)
    calib = None
    if spec.fixed_gains:
        ins = (tau >= t_imu[0]) & (tau <= t_imu[-1])
        ep, tr = feedback.fuse_loop3(inp, settings, t_imu, tau[ins], zb[ins], f)
        if not ins.all():
            ep = feedback.baro_outside(ep, tau, zb, ins, settings.params)
    else:
        ep, tr, calib = _fuse_kalman(inp, settings, spec, t_imu, tau, zb, f)
    pc, kc = feedback.filter_model(settings).column_names()
    rows = dict(ep) if settings.output_rate_hz <= 0 else _resampled(
        ep, tau, settings.output_rate_hz, gap_threshold(tau, settings.max_gap_s))
    t_out = rows["t_s"]

    def side(t, y):
        if t is None or y is None or len(t) < 2:
            return None
        t = np.asarray(t, float)
        y = np.asarray(y, float)
        return interp_no_bridge(t_out, t, y, gap_threshold(t, settings.max_gap_s))

    return FusionResult(
        model=spec.name, smoothed=smoothed, state_names=tuple(spec.states), t_s=t_out,
        alt_fused_m=rows["alt_fused_m"], alt_fused_std_m=rows["alt_fused_std_m"],
        alt_filtered_m=rows["alt_filtered_m"], alt_filtered_std_m=rows["alt_filtered_std_m"],
        vz_fused_mps=rows["vz_fused_mps"], alt_baro_m=rows["alt_baro_m"],
        alt_ins_free_m=rows["alt_ins_free_m"], innovation_m=rows["innovation_m"],
        nis=rows["nis"], status=rows["status"], P_diag=rows["P_diag"], K=rows["K"],
        cov_columns=tuple(pc), gain_columns=tuple(kc),
        alt_ref_m=side(*(inp.reference_scored() if hasattr(inp, "reference_scored")
                         else (inp.t_ref_s, inp.alt_ref_m))),
        alt_truth_m=None if inp.truth is None else side(inp.truth.t_s, inp.truth.alt_m),
        alt_onboard_m=None if inp.onboard is None else side(inp.onboard.t_s, inp.onboard.alt_m),
        bias_mps2=rows["bias_mps2"],
        epoch=ep, track=tr, calibration=calib)


def _resampled(ep: dict, tau, rate_hz: float, gap_s: float) -> dict:
    """The epoch-rate arrays ``ep`` (keyed by FusionResult field) on a regular clock of
    rate_hz over [tau[0], tau[-1]] (filter.output_rate_hz): states and variances interpolated
    (not across baro gaps longer than gap_s), the innovation, NIS and gain only on rows that
    coincide with an epoch, the status of the epoch at or before each row."""
    t_out = np.arange(tau[0], tau[-1] + 0.5 / rate_hz, 1.0 / rate_hz)
    t_out = t_out[t_out <= tau[-1]]
    rows = {"t_s": t_out}
    for k, v in ep.items():
        if k == "t_s":
            continue
        if v is None:
            rows[k] = v
        elif k in ("innovation_m", "nis", "K"):
            # defined at updates only: on the rows that coincide with an epoch
            idx = np.searchsorted(tau, t_out)
            idx = np.clip(idx, 0, len(tau) - 1)
            hit = np.abs(tau[idx] - t_out) < 1e-9
            out = np.full((len(t_out),) + v.shape[1:], np.nan)
            out[hit] = v[idx[hit]]
            rows[k] = out
        elif k == "status":       # the status of the epoch at or before the row
            idx = np.clip(np.searchsorted(tau, t_out + 1e-9, side="right") - 1, 0, len(tau) - 1)
            rows[k] = v[idx]
        else:                     # (m,) or (m, n): interp_no_bridge takes columns
            rows[k] = interp_no_bridge(t_out, tau, v, gap_s)
    return rows
