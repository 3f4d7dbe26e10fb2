"""fuse as a library: log -> AlignedInputs -> feedback filter [+ RTS] -> FusionResult + summary.

``fuse(...)`` is pure compute (no files); ``run_fuse(...)`` also writes the DESIGN.md outputs
atomically.  Both are the contract of pipeline_contract.md (batch and the CLI call them).
"""
from __future__ import annotations

import hashlib
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import __version__
from .align import AlignedInputs, interp_no_bridge
from .background import InBackground
from .errors import ConfigError, InputError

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
    status: np.ndarray             # per row: fusion.ST_* (resampled rows: -1)
    P_diag: np.ndarray             # (m, n) filtered covariance diagonal
    K: np.ndarray                  # (m, n) gains (NaN where no update)
    cov_columns: tuple = ()
    gain_columns: tuple = ()
    alt_ref_m: np.ndarray | None = None
    alt_truth_m: np.ndarray | None = None
    alt_onboard_m: np.ndarray | None = None
    bias_mps2: np.ndarray | None = None   # total accelerometer-bias estimate (bias models)
    epoch: dict = field(default_factory=dict, repr=False)  # epoch-rate arrays when resampled
    track: object = field(default=None, repr=False)          # core FilterTrack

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
        return cols


@dataclass
class FuseRun:
    """What :func:`fuse` returns: the result, its inputs, the config used and the summary."""

    result: FusionResult
    inputs: AlignedInputs
    config: dict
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
def _load_cfg(config, overrides=None) -> dict:
    from .config import resolve_config

    return resolve_config(config, overrides)


def filter_model(cfg: dict, model: str | None = None):
    """FilterModel from a full config."""
    from .core.gauss_markov import GaussMarkov2
    from .core.kalman import FilterModel

    be, acc, fl = cfg["baro_error"], cfg["accelerometer"], cfg["filter"]
    name = model or fl["model"]
    if fl["loop3_tau_s"] <= 0:
        raise ConfigError("config key filter.loop3_tau_s must be > 0 s")
    return FilterModel(name=name,
                       baro=GaussMarkov2(be["sigma2_m2"], be["beta_per_s"], be["omega_rad_per_s"]),
                       white_noise_std_m=be["white_noise_std_m"],
                       accel_psd_m2_per_s3=acc["psd_m2_per_s3"],
                       bias_psd_m2_per_s5=acc["bias_psd_m2_per_s5"],
                       bias_init_std_mps2=acc["bias_init_std_mps2"],
                       init_alt_std_m=fl["init_alt_std_m"], init_vz_std_mps=fl["init_vz_std_mps"],
                       loop3_tau_s=fl["loop3_tau_s"])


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


def _check_filter_cfg(fl: dict):
    for k in ("baro_delay_s", "ground_effect_band_m", "output_rate_hz", "init_alt_std_m",
              "init_vz_std_mps"):
        if fl[k] < 0:
            raise ConfigError(f"config key filter.{k} must be >= 0, got {fl[k]}")
    if fl["ground_effect_scale"] < 1:
        raise ConfigError(f"config key filter.ground_effect_scale must be >= 1 (it multiplies R), "
                          f"got {fl['ground_effect_scale']}")
    if not (0.0 <= fl["gate_probability"] <= 1.0):
        raise ConfigError("config key filter.gate_probability must be in [0, 1] (0 or 1: no gate)")
    if fl["max_gap_s"] <= 0:
        raise ConfigError("config key filter.max_gap_s must be > 0 s")


# --------------------------------------------------------------------------- compute
def _gap_process_noise(tau, gaps, sigma_a):
    """Extra INS process noise for epochs whose interval overlaps IMU gaps.

    Across an IMU gap of length L the specific force is interpolated, and the acceleration
    really flown is unknown: model it as extra white acceleration noise of PSD
    q = sigma_a^2 L during the gap, so that over the whole gap the velocity variance grows by
    sigma_a^2 L^2 (that of an unknown constant acceleration of std sigma_a).  For an overlap T
    of an epoch interval with the gap: q [[T^3/3, T^2/2], [T^2/2, T]].  Returns (m, 3)
    [q_hh m^2, q_hv m^2/s, q_vv m^2/s^2]."""
    q = np.zeros((len(tau), 3))
    for g in gaps:
        if g.sensor != "imu":
            continue
        L = g.end_s - g.start_s
        lo = np.maximum(tau[:-1], g.start_s)
        hi = np.minimum(tau[1:], g.end_s)
        T = np.clip(hi - lo, 0.0, None)
        qa = sigma_a ** 2 * L
        q[1:, 0] += qa * T ** 3 / 3
        q[1:, 1] += qa * T ** 2 / 2
        q[1:, 2] += qa * T
    return q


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


def fuse_inputs(inp: AlignedInputs, cfg: dict, *, model: str | None = None,
                smooth: bool | None = None, allow_update=None) -> FusionResult:
    """Run the filter (and smoother) on AlignedInputs with a full config."""
    from .core.fusion import FilterOptions, run_filter
    from .core.smoother import rts_smooth

    fl = cfg["filter"]
    _check_filter_cfg(fl)
    mdl = filter_model(cfg, model)
    smooth = fl["smooth"] if smooth is None else bool(smooth)
    smoothed = smooth and mdl.name != "loop3"
    t_imu = np.asarray(inp.t_s, float)
    if len(t_imu) < 2:
        raise InputError("fewer than 2 inertial samples; fuse needs IMU specific force "
                         "(or an external INS altitude) over the flight")
    tb = np.asarray(inp.t_baro_s, float)
    zb = np.asarray(inp.alt_baro_m, float)
    ok = np.isfinite(tb) & np.isfinite(zb)
    tau = tb[ok] - fl["baro_delay_s"]
    zb = zb[ok]
    keep = (tau >= t_imu[0]) & (tau <= t_imu[-1])
    if len(tau):
        keep[1:] &= np.diff(tau) > 0
    tau, zb = tau[keep], zb[keep]
    if len(tau) < 2:
        raise InputError(f"only {len(tau)} baro samples fall inside the inertial data "
                         f"({t_imu[0]:.1f}-{t_imu[-1]:.1f} s, baro delay {fl['baro_delay_s']} s); "
                         f"check the log's time base or --start/--end")
    f = None if inp.f_down_mps2 is None else np.asarray(inp.f_down_mps2, float)
    if f is None and inp.ins_alt_m is None:
        raise InputError("no specific force and no external INS altitude; fuse needs one of them")
    qgap = None   # no IMU gap: no extra process noise (and no std of the whole IMU record)
    if any(g.sensor == "imu" for g in inp.gaps):
        sigma_a = max(0.5, float(np.std(f))) if f is not None else 1.0
        qgap = _gap_process_noise(tau, inp.gaps, sigma_a)
    v0 = 0.0
    if f is not None:
        v0, v0_var = initial_vz_from_baro(tau, zb, mdl, t_imu, f, float(inp.lat_deg))
        if v0 != 0.0:
            mdl = replace(mdl, init_vz_std_mps=math.sqrt(mdl.init_vz_std_mps ** 2 + v0_var))
    opts = FilterOptions(gate_threshold=gate_threshold(fl["gate_probability"]), v0_mps=v0,
                         ground_band_m=fl["ground_effect_band_m"], ground_alt_m=float(zb[0]),
                         ground_skip=fl["ground_effect_mode"] == "skip",
                         ground_scale=fl["ground_effect_scale"], lat_deg=float(inp.lat_deg),
                         gravity_alt_offset_m=float(inp.baro_to_amsl_m))
    tr = run_filter(mdl, t_imu, tau, zb, f_down_mps2=f, ins_alt_m=inp.ins_alt_m,
                    ins_vz_mps=inp.ins_vz_mps, options=opts, allow_update=allow_update,
                    q_extra=qgap)
    n = mdl.n_states
    pu = tr.upper()     # P^+ packed: the diagonal is columns 0, n, n + (n - 1), ...
    pdiag = np.empty((len(tau), n))
    for i, c in enumerate(np.cumsum(np.r_[0, np.arange(n, 1, -1)])):
        pdiag[:, i] = pu[:, c]      # column copies: much cheaper than a fancy-index gather
    if smoothed:
        Xs, Ps_diag = rts_smooth(tr, cov="diag")
    else:
        Xs, Ps_diag = tr.Xf, pdiag
    pc, kc = mdl.column_names()
    ep = dict(t_s=tau, alt_fused_m=Xs[:, 0], alt_fused_std_m=np.sqrt(Ps_diag[:, 0]),
              alt_filtered_m=tr.Xf[:, 0], alt_filtered_std_m=np.sqrt(pu[:, 0]),
              vz_fused_mps=Xs[:, 1], alt_baro_m=zb, alt_ins_free_m=tr.alt_ins_free_m,
              innovation_m=tr.innovation_m, nis=tr.nis, status=tr.status.astype(np.int16),
              P_diag=pdiag, K=tr.K, bias_mps2=Xs[:, 2] if mdl.with_bias else None)
    rows = dict(ep)
    rate = fl["output_rate_hz"]
    bgap = max(fl["max_gap_s"], 5.0 * float(np.median(np.diff(tau))))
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
            elif k == "status":
                rows[k] = np.full(len(t_out), -1, np.int16)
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
        gap = max(fl["max_gap_s"], 5.0 * float(np.median(np.diff(t))))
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
        epoch=ep, track=tr)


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
    st = ep["status"]
    nis = ep["nis"][(st == 1) | (st == 5)]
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


def counts(res: FusionResult, inp: AlignedInputs) -> dict:
    st = res.epoch["status"]
    return {"imu_samples": int(len(inp.t_s)), "baro_samples": int(len(inp.t_baro_s)),
            "epochs": int(len(st)),
            "updates": int(np.sum((st == 1) | (st == 5) | (st == 6))),
            "rejected_outliers": int(np.sum(st == 2)), "gate_resets": int(np.sum(st == 6)),
            "skipped_ground_effect": int(np.sum(st == 3)),
            "deweighted_ground_effect": int(np.sum(st == 5)), "gaps": int(len(inp.gaps)),
            "gaps_imu": int(sum(g.sensor == "imu" for g in inp.gaps)),
            "gaps_baro": int(sum(g.sensor == "baro" for g in inp.gaps))}


def _sha256(path) -> str | None:
    try:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for blk in iter(lambda: f.read(1 << 20), b""):
                h.update(blk)
        return h.hexdigest()
    except (OSError, TypeError):
        return None


def build_summary(res: FusionResult, inp: AlignedInputs, cfg: dict, *, path=None, fmt=None,
                  damage="", timing=None, sha256=None) -> dict:
    """summary.json's content.  ``sha256``: the log's digest if already known (fuse hashes
    the file in the background while it reads it: 0.1-0.3 s for an hour at 400 Hz)."""
    sc = scores(res)
    if sha256 is None and path is not None:
        sha256 = _sha256(path)
    summ = {
        "baroins_version": __version__,
        "input": {"path": None if path is None else str(path), "format": fmt,
                  "sha256": sha256,
                  "sources": dict(inp.sources), "damage": damage, "notes": list(inp.notes)},
        "model": res.model, "smooth": bool(res.smoothed),
        "parameters": {s: dict(cfg[s]) for s in SUMMARY_SECTIONS if s in cfg},
        "counts": counts(res, inp),
        "consistency": consistency(res),
        "steady_state": steady_state(res),
        "scores": sc,
        "timing_s": dict(timing or {}),
    }
    summ["parameters"]["filter"]["model"] = res.model
    summ["parameters"]["filter"]["smooth"] = bool(res.smoothed)
    if res.model == "loop3":
        from .core.loop3 import loop3_gains
        k1, k2, k3 = loop3_gains(cfg["filter"]["loop3_tau_s"])
        summ["loop3_gains"] = {"k1_per_s": k1, "k2_per_s2": k2, "k3_per_s3": k3,
                               "tau_s": cfg["filter"]["loop3_tau_s"]}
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
    cfg = _load_cfg(config, ov)
    _check_filter_cfg(cfg["filter"])
    digest = None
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
        for m in ("paper", "paper+bias", "loop3"):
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
                  "mean_nis": c["mean_nis"], "updates": int(np.sum((st == 1) | (st == 5) | (st == 6))),
                  "rejected_outliers": int(np.sum(st == 2))}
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
