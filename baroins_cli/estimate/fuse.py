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
from dataclasses import dataclass, field, replace

import numpy as np

from ..core.interp import gap_threshold, interp_no_bridge
from ..core.models import model_spec
from ..core.status import Status
from ..errors import InputError
from .engine import Policy, Prior, ground_effect_r_mult, run as run_filter_pass
from .epochs import RunInputs, free_ins_at, regressors_for, runs_at, segment
from .layout import StateLayout
from .params import NoiseParams
from .plans import FuseLog, fuse_plan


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

    @property
    def nis(self) -> np.ndarray:
        return self.innovation_m ** 2 / self.S_m2


# --------------------------------------------------------------------------- the runs
def fuse_runs(ri: RunInputs, params, prior: Prior, *, layout: StateLayout, policy: Policy,
              smooth: bool, free=(), defaults=None, t_ref=None, alt_ref=None,
              max_cal_epochs: int | None = None) -> FuseOutcome:
    """Identify the free parameters (if any, fuse's plan), then filter and smooth every run."""
    m = len(ri.tau)
    seg = segment(ri.tau, ri.imu_gaps, ri.t_imu[0], ri.t_imu[-1], ri.baro_gap_s)
    pivot = float(ri.z[0])
    runs = runs_at(ri, seg.runs, params, pivot)
    cal = None
    if free and runs:
        log = FuseLog(ri, seg.runs, runs, pivot, params, t_ref, alt_ref)
        cal = fuse_plan(log, free, layout=layout, prior=prior, defaults=defaults,
                        max_epochs=max_cal_epochs)
        params = cal.params
    out, tracks = _filter_runs(ri, seg, runs, params, (prior, layout, policy, smooth), pivot)
    # the variance of the mean altitude error over the log (what a mean-removed comparison
    # with a reference on another datum takes out): runs independent, the scale's share common
    s = params.scale
    bstd = math.sqrt(params.sigma2_m2 + params.white_noise_std_m ** 2) / s
    n_all = max(m, 1)
    var_mean = (sum(t.sum_cov_hh_m2 for t in tracks) + bstd ** 2 * (m - sum(len(t.t_s) for t in tracks))
                ) / n_all ** 2
    # an identified scale is known only to its interval: that uncertainty grows with the height
    # above the pivot and is in no filter covariance (the filter takes the scale as given)
    e = cal.estimates.get("scale") if cal is not None else None
    if e is not None and e.source == "identified" and e.ci95 is not None:
        from .intervals import Z95

        sd_s = (e.ci95[1] - e.ci95[0]) / (2 * Z95)
        add = (sd_s * (out["fused"] - pivot) / s) ** 2
        out["fstd"] = np.sqrt(out["fstd"] ** 2 + add)
        out["filtstd"] = np.sqrt(out["filtstd"] ** 2 + add)
        var_mean += (sd_s * np.mean(out["fused"] - pivot) / s) ** 2
    return FuseOutcome(t_s=ri.tau, alt_baro_m=ri.z, alt_fused_m=out["fused"],
                       alt_fused_std_m=out["fstd"], alt_filtered_m=out["filt"],
                       alt_filtered_std_m=out["filtstd"], vz_fused_mps=out["vz"],
                       bias_mps2=out["bias"] if layout.with_bias else None,
                       innovation_m=out["nu"], S_m2=out["S"], status=out["st"],
                       P_diag=out["P"], K=out["K"], params=params, calibration=cal,
                       n_runs=len(runs), tracks=tracks,
                       var_mean_error_m2=float(var_mean) if smooth else math.nan)


def _filter_runs(ri, seg, runs, params, how, pivot) -> tuple[dict, list]:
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
        if a > 0:
            st[0] = int(Status.GAP)       # the filter restarts here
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
    ri = RunInputs(tau=tau, z=zb, t_imu=t_imu, f_down=f, ins_alt=inp.ins_alt_m,
                   ins_vz=inp.ins_vz_mps, lat_deg=float(inp.lat_deg),
                   alt_offset_m=float(inp.baro_to_amsl_m),
                   imu_gaps=[(g.start_s, g.end_s) for g in inp.gaps if g.sensor == "imu"],
                   baro_gap_s=gap_threshold(tau, st.max_gap_s),
                   r_mult=ground_effect_r_mult(zb, st.ground_band_m, st.ground_skip,
                                               st.ground_scale),
                   saturated=_saturation_mask(inp, t_imu),
                   regressors=regressors_for(inp, tau, zb))
    policy = Policy(gate_nis=st.gate_nis, max_reject=st.max_reject)
    out = fuse_runs(ri, st.params, st.prior, layout=layout, policy=policy,
                    smooth=st.smooth and spec.smoothable, free=st.free_for(layout),
                    defaults=st.defaults, t_ref=inp.t_ref_s, alt_ref=inp.alt_ref_m)
    ep = dict(t_s=tau, alt_fused_m=out.alt_fused_m, alt_fused_std_m=out.alt_fused_std_m,
              alt_filtered_m=out.alt_filtered_m, alt_filtered_std_m=out.alt_filtered_std_m,
              vz_fused_mps=out.vz_fused_mps, alt_baro_m=zb,
              alt_ins_free_m=_free_ins(inp, t_imu, f, tau, zb, out),
              innovation_m=out.innovation_m, nis=out.nis, status=out.status.astype(np.int16),
              P_diag=out.P_diag, K=out.K, bias_mps2=out.bias_mps2)
    return ep, out, out.calibration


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
        return h - h[0] + zb[0]
    v0 = float(out.vz_fused_mps[0]) if np.isfinite(out.vz_fused_mps[0]) else 0.0
    h = free_ins_at(t_imu, f, tau, float(zb[0]), v0, float(inp.lat_deg), float(inp.baro_to_amsl_m))
    h[~(np.abs(h) < 1e7)] = np.nan
    return h


def _epochs_of(inp, st: FuseSettings):
    """(IMU times, filter epochs, their baro, specific force or None) of aligned inputs: the
    finite baro samples inside the IMU's span at increasing times, less the baro delay;
    InputError with too little to filter."""
    t_imu = np.asarray(inp.t_s, float)
    if len(t_imu) < 2:
        raise InputError("fewer than 2 inertial samples; fuse needs IMU specific force "
                         "(or an external INS altitude) over the flight")
    tb = np.asarray(inp.t_baro_s, float)
    zb = np.asarray(inp.alt_baro_m, float)
    ok = np.isfinite(tb) & np.isfinite(zb)
    tau = tb[ok] - st.baro_delay_s
    zb = zb[ok]
    keep = (tau >= t_imu[0]) & (tau <= t_imu[-1])
    if len(tau):
        keep[1:] &= np.diff(tau) > 0
    tau, zb = tau[keep], zb[keep]
    if len(tau) < 2:
        raise InputError(f"only {len(tau)} baro samples fall inside the inertial data "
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
        ep, tr = feedback.fuse_loop3(inp, settings, t_imu, tau, zb, f)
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
        alt_ref_m=side(inp.t_ref_s, inp.alt_ref_m), alt_truth_m=side(inp.t_truth_s, inp.alt_truth_m),
        alt_onboard_m=side(inp.t_onboard_s, inp.alt_onboard_m), bias_mps2=rows["bias_mps2"],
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
