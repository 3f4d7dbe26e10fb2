"""fuse as a library: log -> AlignedInputs -> feedback filter [+ RTS] -> FusionResult + summary.

``fuse(...)`` is pure compute (no files); ``run_fuse(...)`` also writes the DESIGN.md outputs
atomically.  Both are the contract of pipeline_contract.md (batch and the CLI call them).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ._version import __version__
from .align import AlignedInputs, interp_no_bridge
from .background import InBackground
from .config import Config, effective_config
from .errors import InputError
from .core.models import NAMES as MODEL_NAMES, model_spec
from .io.digest import sha256_or_none as _sha256

SUMMARY_SECTIONS = ("baro_error", "accelerometer", "filter", "input")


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
    status: np.ndarray             # per row: core.vertical.Status codes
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
    calibration: object = field(default=None, repr=False)    # core.calibrate.Calibration

    def status_names(self) -> np.ndarray:
        """fused.csv's status column: ok / rejected / reanchored / gap per row."""
        from .core.vertical import Status
        return np.asarray(Status.names(), dtype=object)[np.asarray(self.status, np.int64)]

    def columns(self) -> dict:
        """fused.csv columns in DESIGN.md order."""
        cols = {"time_s": self.t_s, "alt_fused_m": self.alt_fused_m,
                "alt_fused_std_m": self.alt_fused_std_m, "alt_filtered_m": self.alt_filtered_m,
                "alt_filtered_std_m": self.alt_filtered_std_m, "vz_fused_mps": self.vz_fused_mps,
                "alt_baro_m": self.alt_baro_m, "alt_ins_free_m": self.alt_ins_free_m,
                "innovation_m": self.innovation_m, "nis": self.nis}
        if self.alt_ref_m is not None:
            cols["alt_ref_m"] = self.alt_ref_m
        if self.alt_truth_m is not None:
            cols["alt_truth_m"] = self.alt_truth_m
        cols["status"] = self.status_names()
        return cols


@dataclass
class FuseRun:
    """What :func:`fuse` returns: the result, its inputs, the config used and the summary."""

    result: FusionResult
    inputs: AlignedInputs
    config: Config
    summary: dict
    compare: dict | None = None   # model -> FusionResult when compare=True

    def to_dataframe(self):
        """fused.csv's columns as a pandas DataFrame (see report/run_api.py)."""
        from .report.run_api import to_dataframe
        return to_dataframe(self)

    def write(self, outdir, *, fmt="csv", plots=True, report=False) -> list:
        """Write fuse's output files into outdir, as ``baroins fuse -o`` does."""
        from .report.run_api import write
        return write(self, outdir, fmt=fmt, plots=plots, report=report)

    def plot(self, path=None):
        """The altitude figure (matplotlib Figure), saved to path if given."""
        from .report.run_api import plot
        return plot(self, path)


# --------------------------------------------------------------------------- config helpers
def _load_cfg(config, overrides=None) -> Config:
    from .config import resolve_config

    return resolve_config(config, overrides)


def filter_model(cfg: Config, model: str | None = None):
    """FilterModel from a full config (validated: filter.loop3_tau_s > 0 and the rest)."""
    from .core.gauss_markov import GaussMarkov2
    from .core.kalman import FilterModel

    be, acc, fl = cfg.baro_error, cfg.accelerometer, cfg.filter
    return FilterModel(name=model or fl.model,
                       baro=GaussMarkov2(be.sigma2_m2, be.beta_per_s, be.omega_rad_per_s),
                       white_noise_std_m=be.white_noise_std_m,
                       accel_psd_m2_per_s3=acc.psd_m2_per_s3,
                       bias_psd_m2_per_s5=acc.bias_psd_m2_per_s5,
                       bias_init_std_mps2=acc.bias_init_std_mps2,
                       init_alt_std_m=fl.init_alt_std_m, init_vz_std_mps=fl.init_vz_std_mps,
                       loop3_tau_s=fl.loop3_tau_s)


def gate_threshold(p: float) -> float:
    """Chi-square (1 dof) NIS threshold for gate probability p; 0 or >= 1: no gate."""
    if not (0.0 < p < 1.0):
        return math.inf
    return chi2_ppf(p, 1)


def chi2_ppf(p: float, dof: float) -> float:
    """Chi-square quantile.  One degree of freedom: the square of the normal quantile (exact,
    stdlib); 10 000 or more (the NIS band of a long log): Wilson-Hilferty, relative error
    below 1e-7 for 0.01 <= p <= 0.99 (2e-6 in the far tails); otherwise scipy.special
    (importing it costs 0.1-0.3 s, scipy.stats ~1 s)."""
    from statistics import NormalDist

    if dof == 1:
        return NormalDist().inv_cdf(0.5 + 0.5 * p) ** 2
    if dof >= 10000:
        c = 2.0 / (9.0 * dof)
        return dof * (1.0 - c + NormalDist().inv_cdf(p) * math.sqrt(c)) ** 3
    from scipy.special import gammaincinv
    return float(2.0 * gammaincinv(0.5 * dof, p))


# --------------------------------------------------------------------------- compute
def _gap_process_noise(tau, gaps, sigma_a):
    """Extra INS process noise for epochs whose interval overlaps IMU gaps.

    Across an IMU gap of length L the specific force is interpolated, and the acceleration
    really flown is unknown: model it as extra white acceleration noise of PSD
    q = sigma_a^2 L during the gap, so that over the whole gap the velocity variance grows by
    sigma_a^2 L^2 (that of an unknown constant acceleration of std sigma_a).  For an overlap T
    of an epoch interval with the gap: q [[T^3/3, T^2/2], [T^2/2, T]].  Returns (m, 3)
    [q_hh m^2, q_hv m^2/s, q_vv m^2/s^2]."""
    from .core.runs import gap_noise

    return gap_noise(tau, [(g.start_s, g.end_s) for g in gaps if g.sensor == "imu"], sigma_a)


def initial_vz_from_baro(tau, zb, mdl, t_imu=None, f_down=None, lat_deg=45.0,
                         window_s: float = 2.0) -> tuple[float, float]:
    """Initial vertical speed for the INS from the first window_s seconds of baro, when it is
    significant (> 3 std: a log starting in motion, e.g. --start mid-flight), else 0 (a start
    at rest).  Returns (v0 m/s, its error variance m^2/s^2).

    The baro minus the INS integrated from rest (the IMU's own accelerations) is fitted with
    a line in time; its slope is v0.  Its error variance is the white part R / sum (t - tbar)^2
    plus the correlated baro error's, ~2 (sigma2 - phi(T)) / T^2 over the window T."""
    # tau and t_imu are increasing: the windows are index ranges
    nsel = int(np.count_nonzero(tau - tau[0] <= window_s))     # a prefix of tau
    if nsel < 3:
        return 0.0, 0.0
    tb = tau[:nsel]
    y = zb[:nsel].astype(float)
    if t_imu is not None and f_down is not None:
        from .core.ins import free_inertial

        lo = int(np.searchsorted(t_imu, tb[0] - 1.0, side="left"))
        hi = int(np.searchsorted(t_imu, tb[-1] + 1.0, side="right"))
        if hi - lo >= 2:
            tk = t_imu[lo:hi]
            ti = np.r_[tb[0], tk[tk > tb[0]]]
            fi = np.interp(ti, t_imu, f_down)
            h_rest, _ = free_inertial(ti, fi, 0.0, 0.0, lat_deg)
            y = y - np.interp(tb, ti, h_rest)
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


def _fuse_loop3(inp, cfg, mdl, fl, t_imu, tau, zb, f, allow_update):
    """The classic third-order loop (fixed gains) on the feedback kernels of core/fusion.py."""
    from .core.fusion import FilterOptions, run_filter
    from .core.vertical import Status

    qgap = None   # no IMU gap: no extra process noise (and no std of the whole IMU record)
    if any(g.sensor == "imu" for g in inp.gaps):
        sigma_a = max(0.5, float(np.std(f))) if f is not None else 1.0
        qgap = _gap_process_noise(tau, inp.gaps, sigma_a)
    v0 = 0.0
    if f is not None:
        v0, v0_var = initial_vz_from_baro(tau, zb, mdl, t_imu, f, float(inp.lat_deg))
        if v0 != 0.0:
            mdl = replace(mdl, init_vz_std_mps=math.sqrt(mdl.init_vz_std_mps ** 2 + v0_var))
    opts = FilterOptions(gate_threshold=gate_threshold(fl.gate_probability), v0_mps=v0,
                         ground_band_m=fl.ground_effect_band_m, ground_alt_m=float(zb[0]),
                         ground_skip=fl.ground_effect_mode == "skip",
                         ground_scale=fl.ground_effect_scale, lat_deg=float(inp.lat_deg),
                         gravity_alt_offset_m=float(inp.baro_to_amsl_m))
    tr = run_filter(mdl, t_imu, tau, zb, f_down_mps2=f, ins_alt_m=inp.ins_alt_m,
                    ins_vz_mps=inp.ins_vz_mps, options=opts, allow_update=allow_update,
                    q_extra=qgap)
    n = mdl.n_states
    pu = tr.upper()     # P^+ packed: the diagonal is columns 0, n, n + (n - 1), ...
    pdiag = np.empty((len(tau), n))
    for i, c in enumerate(np.cumsum(np.r_[0, np.arange(n, 1, -1)])):
        pdiag[:, i] = pu[:, c]      # column copies: much cheaper than a fancy-index gather
    st = tr.status.astype(np.int16)     # the kernels write Status codes (core/status.py)
    ep = dict(t_s=tau, alt_fused_m=tr.Xf[:, 0], alt_fused_std_m=np.sqrt(pu[:, 0]),
              alt_filtered_m=tr.Xf[:, 0], alt_filtered_std_m=np.sqrt(pu[:, 0]),
              vz_fused_mps=tr.Xf[:, 1], alt_baro_m=zb, alt_ins_free_m=tr.alt_ins_free_m,
              innovation_m=tr.innovation_m, nis=tr.nis, status=st,
              P_diag=pdiag, K=tr.K, bias_mps2=tr.Xf[:, 2] if mdl.with_bias else None)
    return ep, tr


def noise_params(cfg: Config):
    """core.vertical.NoiseParams from a full config (or what config.resolve_config takes)."""
    from .core.vertical import NoiseParams

    cfg = _load_cfg(cfg)
    be, acc = cfg.baro_error, cfg.accelerometer
    return NoiseParams(accel_psd_m2_per_s3=acc.psd_m2_per_s3,
                       bias_psd_m2_per_s5=acc.bias_psd_m2_per_s5, sigma2_m2=be.sigma2_m2,
                       beta_per_s=be.beta_per_s, omega_rad_per_s=be.omega_rad_per_s,
                       white_noise_std_m=be.white_noise_std_m, scale=be.scale)


def free_parameters(cfg: Config, with_bias: bool) -> list[str]:
    """The noise parameters that self-calibration identifies: those the config leaves out."""
    from .core.calibrate import CONFIG_KEY

    if cfg.filter.calibrate != "auto":
        return []
    given = cfg.user_set
    return [p for p, key in CONFIG_KEY.items() if key not in given
            and (with_bias or p != "bias_psd_m2_per_s5")]


def _fuse_selfcal(inp, cfg, mdl, fl, t_imu, tau, zb, f, smoothed):
    """The paper's filter (and +bias) on the linear vertical channel of core/vertical.py, the
    noise model identified from the log where the config leaves it out (core/calibrate.py)."""
    from .core.runs import RunInputs, fuse_runs
    from .core.vertical import Policy, Prior

    params = noise_params(cfg)
    free = free_parameters(cfg, mdl.with_bias)
    m = len(tau)
    rmul = np.ones(m)
    band = fl.ground_effect_band_m
    if band > 0:
        near = (zb - zb[0]) < band
        rmul[near] = -1.0 if fl.ground_effect_mode == "skip" else fl.ground_effect_scale
        rmul[0] = 1.0
    ri = RunInputs(tau=tau, z=zb, t_imu=t_imu, f_down=f, ins_alt=inp.ins_alt_m,
                   ins_vz=inp.ins_vz_mps, lat_deg=float(inp.lat_deg),
                   alt_offset_m=float(inp.baro_to_amsl_m),
                   imu_gaps=[(g.start_s, g.end_s) for g in inp.gaps if g.sensor == "imu"],
                   baro_gap_s=max(fl.max_gap_s, 5.0 * float(np.median(np.diff(tau)))),
                   r_mult=rmul, saturated=_saturation_mask(inp, t_imu))
    prior = Prior(init_alt_std_m=fl.init_alt_std_m, init_vz_std_mps=fl.init_vz_std_mps,
                  bias_init_std_mps2=cfg.accelerometer.bias_init_std_mps2)
    policy = Policy(gate_nis=gate_threshold(fl.gate_probability), max_reject=2)
    out = fuse_runs(ri, params, prior, with_bias=mdl.with_bias, policy=policy, smooth=smoothed,
                    free=free, defaults=noise_params(Config()),
                    t_ref=inp.t_ref_s, alt_ref=inp.alt_ref_m)
    ep = dict(t_s=tau, alt_fused_m=out.alt_fused_m, alt_fused_std_m=out.alt_fused_std_m,
              alt_filtered_m=out.alt_filtered_m, alt_filtered_std_m=out.alt_filtered_std_m,
              vz_fused_mps=out.vz_fused_mps, alt_baro_m=zb,
              alt_ins_free_m=_free_ins(inp, t_imu, f, tau, zb, out),
              innovation_m=out.innovation_m, nis=out.nis, status=out.status.astype(np.int16),
              P_diag=out.P_diag, K=out.K, bias_mps2=out.bias_mps2, _outcome=out)
    return ep, out.calibration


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
    from .core.vertical import free_ins_at
    v0 = float(out.vz_fused_mps[0]) if np.isfinite(out.vz_fused_mps[0]) else 0.0
    h = free_ins_at(t_imu, f, tau, float(zb[0]), v0, float(inp.lat_deg), float(inp.baro_to_amsl_m))
    h[~(np.abs(h) < 1e7)] = np.nan
    return h


def fuse_inputs(inp: AlignedInputs, cfg: Config, *, model: str | None = None,
                smooth: bool | None = None, allow_update=None) -> FusionResult:
    """Run the filter (and smoother) on AlignedInputs with a full config (a Config, or
    anything :func:`config.resolve_config` takes)."""
    cfg = _load_cfg(cfg)            # a Config as it is: validated where it was built
    fl = cfg.filter
    mdl = filter_model(cfg, model)
    smooth = fl.smooth if smooth is None else bool(smooth)
    smoothed = smooth and mdl.spec.smoothable
    t_imu = np.asarray(inp.t_s, float)
    if len(t_imu) < 2:
        raise InputError("fewer than 2 inertial samples; fuse needs IMU specific force "
                         "(or an external INS altitude) over the flight")
    tb = np.asarray(inp.t_baro_s, float)
    zb = np.asarray(inp.alt_baro_m, float)
    ok = np.isfinite(tb) & np.isfinite(zb)
    tau = tb[ok] - fl.baro_delay_s
    zb = zb[ok]
    keep = (tau >= t_imu[0]) & (tau <= t_imu[-1])
    if len(tau):
        keep[1:] &= np.diff(tau) > 0
    tau, zb = tau[keep], zb[keep]
    if len(tau) < 2:
        raise InputError(f"only {len(tau)} baro samples fall inside the inertial data "
                         f"({t_imu[0]:.1f}-{t_imu[-1]:.1f} s, baro delay {fl.baro_delay_s} s); "
                         f"check the log's time base or --start/--end")
    f = None if inp.f_down_mps2 is None else np.asarray(inp.f_down_mps2, float)
    if f is None and inp.ins_alt_m is None:
        raise InputError("no specific force and no external INS altitude; fuse needs one of them")
    calib = None
    if mdl.spec.fixed_gains:
        ep, tr = _fuse_loop3(inp, cfg, mdl, fl, t_imu, tau, zb, f, allow_update)
    else:
        ep, calib = _fuse_selfcal(inp, cfg, mdl, fl, t_imu, tau, zb, f, smoothed)
        tr = ep.pop("_outcome")
    pc, kc = mdl.column_names()
    rows = dict(ep)
    rate = fl.output_rate_hz
    bgap = max(fl.max_gap_s, 5.0 * float(np.median(np.diff(tau))))
    if rate > 0:
        t_out = np.arange(tau[0], tau[-1] + 0.5 / rate, 1.0 / rate)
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
            elif v.ndim == 1:
                rows[k] = interp_no_bridge(t_out, tau, v, bgap)
            else:
                rows[k] = np.column_stack([interp_no_bridge(t_out, tau, v[:, i], bgap)
                                           for i in range(v.shape[1])])
    t_out = rows["t_s"]

    def side(t, y):
        if t is None or y is None or len(t) < 2:
            return None
        t = np.asarray(t, float)
        y = np.asarray(y, float)
        gap = max(fl.max_gap_s, 5.0 * float(np.median(np.diff(t))))
        return interp_no_bridge(t_out, t, y, gap)

    return FusionResult(
        model=mdl.name, smoothed=smoothed, state_names=mdl.state_names, t_s=t_out,
        alt_fused_m=rows["alt_fused_m"], alt_fused_std_m=rows["alt_fused_std_m"],
        alt_filtered_m=rows["alt_filtered_m"], alt_filtered_std_m=rows["alt_filtered_std_m"],
        vz_fused_mps=rows["vz_fused_mps"], alt_baro_m=rows["alt_baro_m"],
        alt_ins_free_m=rows["alt_ins_free_m"], innovation_m=rows["innovation_m"],
        nis=rows["nis"], status=rows["status"], P_diag=rows["P_diag"], K=rows["K"],
        cov_columns=tuple(pc), gain_columns=tuple(kc),
        alt_ref_m=side(inp.t_ref_s, inp.alt_ref_m), alt_truth_m=side(inp.t_truth_s, inp.alt_truth_m),
        alt_onboard_m=side(inp.t_onboard_s, inp.alt_onboard_m), bias_mps2=rows["bias_mps2"],
        epoch=ep, track=tr, calibration=calib)


# --------------------------------------------------------------------------- summary
def _rms(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if len(x) else None


def scores(res: FusionResult) -> dict | None:
    """RMS against truth (preferred) or reference, each series' mean (datum) offset removed."""
    against, target = (("truth", res.alt_truth_m) if res.alt_truth_m is not None
                       else ("reference", res.alt_ref_m))
    if target is None:
        return None
    series = {"fused": res.alt_fused_m, "filtered": res.alt_filtered_m, "baro": res.alt_baro_m,
              "onboard": res.alt_onboard_m, "ins_free": res.alt_ins_free_m}
    base = np.isfinite(target) & np.isfinite(res.alt_fused_m) & np.isfinite(res.alt_baro_m)
    if base.sum() < 2:
        return None
    rms, offs = {}, {}
    for k, s in series.items():
        if s is None:
            rms[k] = None
            offs[k] = None
            continue
        sel = base & np.isfinite(s)
        if sel.sum() < 2:
            rms[k] = offs[k] = None
            continue
        e = s[sel] - target[sel]
        offs[k] = float(np.mean(e))
        rms[k] = _rms(e - offs[k])
    return {"against": against, "rms_m": rms, "datum_offset_m": offs["fused"],
            "datum_offsets_m": offs, "n_scored": int(base.sum()),
            "datum_note": "each series' mean offset against the " + against
                          + " over the scored rows is removed before the RMS (datum offsets)"}


def consistency(res: FusionResult) -> dict:
    """NIS statistics over the accepted updates (not gated-out, skipped or reset ones).

    mean_nis and its two-sided 95 % band for the mean of N chi-square(1) values,
    [chi2(0.025, N)/N, chi2(0.975, N)/N]; share_nis_inside_95: the share of single NIS values
    inside [chi2(0.025, 1), chi2(0.975, 1)] (0.95 for a consistent filter)."""
    ep = res.epoch
    nis = ep["nis"][_updated(ep)]
    nis = nis[np.isfinite(nis)]
    N = len(nis)
    if N == 0:
        return {"mean_nis": None, "nis_95_band": None, "mean_nis_in_band": False,
                "share_nis_inside_95": None, "n": 0}
    lo, hi = chi2_ppf(0.025, N) / N, chi2_ppf(0.975, N) / N
    m = float(np.mean(nis))
    a, b = chi2_ppf(0.025, 1), chi2_ppf(0.975, 1)
    return {"mean_nis": m, "nis_95_band": [float(lo), float(hi)],
            "mean_nis_in_band": bool(lo <= m <= hi),
            "share_nis_inside_95": float(np.mean((nis >= a) & (nis <= b))), "n": N}


def steady_state(res: FusionResult, rel_tol: float = 0.05) -> dict:
    """Gains at the last update and the time after which every gain stays within rel_tol
    (5 %) of it (seconds from the first epoch)."""
    ep = res.epoch
    K = ep["K"]
    t = ep["t_s"]
    upd = np.isfinite(K).all(axis=1)
    if not upd.any():
        return {"gains": {s: None for s in res.state_names}, "settling_time_s": None}
    Ku, tu = K[upd], t[upd]
    kss = Ku[-1]
    big = np.abs(kss) > 1e-12
    if not big.any():
        return {"gains": dict(zip(res.state_names, map(float, kss))), "settling_time_s": 0.0}
    dev = np.abs(Ku[:, big] - kss[big]) > rel_tol * np.abs(kss[big])
    out_idx = np.nonzero(dev.any(axis=1))[0]
    ts = float(tu[out_idx[-1] + 1] - t[0]) if len(out_idx) and out_idx[-1] + 1 < len(tu) else \
        (0.0 if not len(out_idx) else float(tu[-1] - t[0]))
    return {"gains": dict(zip(res.state_names, map(float, kss))), "settling_time_s": ts,
            "tolerance": rel_tol}


def _updated(ep) -> np.ndarray:
    """Epochs whose baro update was taken normally (status ok, with an innovation)."""
    from .core.vertical import Status
    return (((ep["status"] == Status.OK) | (ep["status"] == Status.DEWEIGHTED))
            & np.isfinite(ep["K"][:, 0]))


def uncertainty_check(res: FusionResult) -> dict | None:
    """Is alt_fused_std_m what the error really is?  Against truth (else the reference), on
    another datum: the mean error is removed, and so is its share of the predicted variance
    (the smoother's variance of the mean error over the log: the baro's slow error and the
    scale, common to all epochs).  About 1 when the reported std is honest."""
    target = res.alt_truth_m if res.alt_truth_m is not None else res.alt_ref_m
    if target is None:
        return None
    e = res.alt_fused_m - target
    s = res.alt_fused_std_m
    ok = np.isfinite(e) & np.isfinite(s)
    if ok.sum() < 10:
        return None
    e = e[ok] - np.mean(e[ok])
    var_mean = float(getattr(res.track, "var_mean_error_m2", math.nan))
    ms = float(np.mean(s[ok] ** 2))
    if not 0.0 <= var_mean <= ms:
        var_mean = math.nan
    pred = math.sqrt(max(ms - var_mean, 1e-24)) if math.isfinite(var_mean) else math.sqrt(ms)
    rms_e = float(np.sqrt(np.mean(e ** 2)))
    return {"against": "truth" if res.alt_truth_m is not None else "reference",
            "rms_error_m": rms_e, "predicted_rms_error_m": pred,
            "mean_error_std_m": math.sqrt(var_mean) if math.isfinite(var_mean) else None,
            "rms_error_over_rms_std": rms_e / max(pred, 1e-12)}


def counts(res: FusionResult, inp: AlignedInputs) -> dict:
    from .core.vertical import Status

    ep = res.epoch
    st = ep["status"]
    names = np.asarray(Status.names(), dtype=object)[np.asarray(st, np.int64)]   # fused.csv's
    upd = np.isfinite(ep["K"][:, 0])
    out = res.track if hasattr(res.track, "n_runs") else None
    return {"imu_samples": int(len(inp.t_s)), "baro_samples": int(len(inp.t_baro_s)),
            "epochs": int(len(st)),
            "updates": int(np.sum(upd)),
            "rejected_outliers": int(np.sum(st == Status.REJECTED)),
            "reanchored": int(np.sum(st == Status.REANCHORED)),
            "gate_resets": int(np.sum(st == Status.REANCHORED)),
            "gap_epochs": int(np.sum(st == Status.GAP)),
            "runs": int(out.n_runs) if out is not None else 1,
            "skipped_ground_effect": int(np.sum(st == Status.SKIPPED)),
            "deweighted_ground_effect": int(np.sum(st == Status.DEWEIGHTED)),
            "gaps": int(len(inp.gaps)),
            "gaps_imu": int(sum(g.sensor == "imu" for g in inp.gaps)),
            "gaps_baro": int(sum(g.sensor == "baro" for g in inp.gaps)),
            "status": {n: int(np.sum(names == n)) for n in ("ok", "rejected", "reanchored", "gap")}}


def calibration_section(calib, cfg: Config) -> dict:
    """summary.json's calibration: every noise parameter, its value, 95 % interval, source."""
    from .core.calibrate import CONFIG_KEY

    mode = cfg.filter.calibrate
    if calib is None:
        return {"mode": mode, "identified": [], "parameters": {}}
    params = {}
    for name, e in calib.estimates.items():
        sec, key = CONFIG_KEY.get(name, ("reference", name))
        params[f"{sec}.{key}"] = {"value": e.value, "ci95": list(e.ci95) if e.ci95 else None,
                                  "source": e.source, "determined": bool(e.determined),
                                  "note": e.note}
    return {"mode": mode, "identified": [f"{CONFIG_KEY[k][0]}.{CONFIG_KEY[k][1]}"
                                         for k in calib.identified() if k in CONFIG_KEY],
            "parameters": params, "log_likelihood": calib.loglik, "epochs": calib.n_epochs,
            "decimation": calib.decimation, "reference_samples": calib.n_ref,
            "evaluations": calib.evaluations, "converged": calib.converged,
            "message": calib.message}


def warnings_for(res: FusionResult, cons: dict, cnt: dict, calib) -> list[str]:
    """One line per problem a user must know of: what is wrong and what to try."""
    w = []
    n_upd = max(cnt["updates"] + cnt["rejected_outliers"], 1)
    share = cnt["rejected_outliers"] / n_upd
    if share > 0.02:
        w.append(f"the gate rejected {100 * share:.1f} % of the baro updates: the noise model does "
                 f"not fit this log; check the IMU and attitude data (baroins inspect), or set "
                 f"[filter] calibrate = \"auto\" and leave the noise keys out of the config")
    if cnt.get("reanchored", 0) > max(5, 0.02 * n_upd):
        w.append(f"the INS was re-anchored to the baro {cnt['reanchored']} times: its specific "
                 f"force disagrees with the baro (impacts, clipping, vibration, a wrong attitude); "
                 f"the fused altitude follows the baro there")
    m = cons.get("mean_nis")
    band = cons.get("nis_95_band")
    # outside its band, and off by more than 10 % in variance: on a long log the band is a
    # per cent wide, and a 3 % misfit of the std's square matters to no one
    if m is not None and band is not None and not (band[0] <= m <= band[1]) and abs(m - 1) > 0.1:
        w.append(f"mean NIS {m:.2f} is outside its 95 % band [{band[0]:.2f}, {band[1]:.2f}]: the "
                 f"reported std is {'too small' if m > band[1] else 'too large'} for this log's "
                 f"errors" + ("; the self-calibration could not find a model that fits: check "
                              "the log for faults (baroins inspect)" if calib is not None and calib.identified()
                              else "; try [filter] calibrate = \"auto\" without the noise keys"))
    ep = res.epoch
    d = np.abs(ep["alt_fused_m"] - ep["alt_baro_m"])
    if res.track is not None and hasattr(res.track, "params"):
        p = res.track.params
        lim = 5.0 * math.sqrt(p.sigma2_m2 + p.white_noise_std_m ** 2) + 5.0 * np.nan_to_num(
            ep["alt_fused_std_m"], nan=0.0)
        far = d > lim
        if far.any():
            t = ep["t_s"]
            # longest stretch of consecutive far epochs
            idx = np.flatnonzero(far)
            brk = np.flatnonzero(np.diff(idx) > 1)
            starts = np.r_[idx[0], idx[brk + 1]]
            ends = np.r_[idx[brk], idx[-1]]
            longest = float(np.max(t[ends] - t[starts]))
            if longest > 10.0:
                w.append(f"the fused altitude leaves the baro by more than 5 baro sigmas for "
                         f"{longest:.0f} s: the inertial data cannot be trusted there; compare "
                         f"with --model loop3 and check the IMU (baroins inspect)")
    return w


def build_summary(res: FusionResult, inp: AlignedInputs, cfg: dict, *, path=None, fmt=None,
                  damage="", timing=None, sha256=None) -> dict:
    """summary.json's content.  ``sha256``: the log's digest if already known (fuse hashes
    the file in the background while it reads it: 0.1-0.3 s for an hour at 400 Hz)."""
    sc = scores(res)
    if sha256 is None and path is not None:
        sha256 = _sha256(path)
    used = effective_config(cfg, res.calibration)
    cons = consistency(res)
    cnt = counts(res, inp)
    summ = {
        "baroins_version": __version__,
        "input": {"path": None if path is None else str(path), "format": fmt,
                  "sha256": sha256,
                  "sources": dict(inp.sources), "damage": damage, "notes": list(inp.notes)},
        "model": res.model, "smooth": bool(res.smoothed),
        "parameters": {s: getattr(used, s).as_dict() for s in SUMMARY_SECTIONS},
        "calibration": calibration_section(res.calibration, cfg),
        "counts": cnt,
        "consistency": cons,
        "uncertainty": uncertainty_check(res),
        "warnings": warnings_for(res, cons, cnt, res.calibration),
        "steady_state": steady_state(res),
        "scores": sc,
        "timing_s": dict(timing or {}),
    }
    summ["parameters"]["filter"]["model"] = res.model
    summ["parameters"]["filter"]["smooth"] = bool(res.smoothed)
    if model_spec(res.model).fixed_gains:
        from .core.loop3 import loop3_gains
        k1, k2, k3 = loop3_gains(cfg.filter.loop3_tau_s)
        summ["loop3_gains"] = {"k1_per_s": k1, "k2_per_s2": k2, "k3_per_s3": k3,
                               "tau_s": cfg.filter.loop3_tau_s}
    if res.bias_mps2 is not None:
        b = res.epoch["bias_mps2"]
        summ["accelerometer_bias_mps2"] = {"final": float(b[-1]), "mean": float(np.mean(b))}
    return summ


# --------------------------------------------------------------------------- public API
def _read(log, cfg, input_format=None):
    from .io import read_log
    from .io.common import ReadOptions
    from .series import FlightSeries

    if isinstance(log, FlightSeries):
        return log, log.path, log.format
    p = Path(log)
    if not p.exists():
        raise InputError(f"log file {p} does not exist; give the path of a flight log")
    if p.is_dir():
        raise InputError(f"{p} is a folder; give the path of one flight log (batch takes folders)")
    fs = read_log(p, ReadOptions.from_config(cfg), fmt=input_format)
    return fs, str(p), fs.format


def fuse(log, config=None, *, overrides=None, start_s=None, end_s=None, model=None,
         smooth=None, compare=False, input_format=None) -> FuseRun:
    """Fuse one log (pure compute, no files written).

    Parameters
    ----------
    log : path or FlightSeries
    config : path of a TOML, a (full or partial) config dict, or None (built-in defaults)
    overrides : nested dict of config overrides (the command line's)
    start_s, end_s : window on the log's clock, seconds
    model : "paper" | "paper+bias" | "loop3" (overrides filter.model)
    smooth : bool (overrides filter.smooth)
    compare : also run all three models (``FuseRun.compare``, summary["compare"])
    input_format : force the reader ("dataflash", "tlog", "ulog", "csv"); None: detect

    Returns
    -------
    FuseRun

    Examples
    --------
    >>> from baroins_cli import fuse
    >>> run = fuse("flight.bin", "configs/uav.toml")          # doctest: +SKIP
    >>> run.summary["scores"]["rms_m"]["fused"]               # doctest: +SKIP
    """
    from .align import align

    t0 = time.perf_counter()
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    if model is not None:
        ov.setdefault("filter", {})["model"] = model
    if smooth is not None:
        ov.setdefault("filter", {})["smooth"] = bool(smooth)
    cfg = _load_cfg(config, ov)           # built and validated once, here (or by the caller)
    digest = None
    if isinstance(log, (str, os.PathLike)):
        from .io import read_log
        from .io.common import ReadOptions
        from .io.source import check_regular_file

        if os.fspath(log) == "-":            # standard input: read (and screened) here
            log = read_log("-", ReadOptions.from_config(cfg))
        else:
            check_regular_file(log)          # before the hash thread opens it (a FIFO hangs)
    if isinstance(log, AlignedInputs):
        inp, path, fmt, damage = log, None, None, ""
    else:
        digest = InBackground(_sha256, log) if isinstance(log, (str, os.PathLike)) else None
        fs, path, fmt = _read(log, cfg, input_format)
        damage = fs.damage.summary()
        inp = align(fs, cfg, need=("imu", "baro"), start_s=start_s, end_s=end_s)
    t1 = time.perf_counter()
    res = fuse_inputs(inp, cfg)
    t2 = time.perf_counter()
    summ = build_summary(res, inp, cfg, path=path, fmt=fmt, damage=damage,
                         timing={"read": t1 - t0, "filter": t2 - t1},
                         sha256=None if digest is None else digest.result())
    from .report.datum import summary_sections      # datum and clock (report/datum.py)
    summ.update(summary_sections(inp, None if isinstance(log, AlignedInputs) else fs.meta))
    cmp = None
    if compare:
        cmp = {}
        for m in MODEL_NAMES:
            cmp[m] = res if m == res.model else fuse_inputs(inp, cfg, model=m)
        summ["compare"] = compare_table(cmp)
    return FuseRun(result=res, inputs=inp, config=cfg, summary=summ, compare=cmp)


def compare_table(results: dict) -> dict:
    """model -> {smooth, rms_m (fused, filtered) or None, mean_nis, updates, rejected}."""
    out = {}
    for m, r in results.items():
        sc = scores(r)
        c = consistency(r)
        st = r.epoch["status"]
        out[m] = {"smooth": bool(r.smoothed),
                  "against": sc["against"] if sc else None,
                  "rms_m": ({k: sc["rms_m"][k] for k in ("fused", "filtered", "baro")} if sc else None),
                  "mean_nis": c["mean_nis"], "updates": int(np.sum(np.isfinite(r.epoch["K"][:, 0]))),
                  "rejected_outliers": int(np.sum(st == 1))}
    return out


def run_fuse(log_path, cfg: dict, outdir, *, plots=True, fmt="csv", start_s=None, end_s=None,
             compare=False, report=False, input_format=None) -> dict:
    """Fuse and write fused.csv (or .parquet), covariance, gains, summary.json and plots into
    outdir, atomically (all files staged, then renamed; summary.json last).  Returns the
    summary (identical to summary.json's content)."""
    from .report.fuse_report import _jsonable, check_format, write_outputs

    t0 = time.perf_counter()
    check_format(fmt)
    run = fuse(log_path, cfg, start_s=start_s, end_s=end_s, compare=compare,
               input_format=input_format)
    t1 = time.perf_counter()

    def hook(summ):
        t2 = time.perf_counter()
        summ["timing_s"]["write"] = t2 - t1
        summ["timing_s"]["total"] = t2 - t0

    write_outputs(run, outdir, fmt=fmt, plots=plots, summary_hook=hook, report=report)
    return _jsonable(run.summary)
