"""fuse's summary as typed objects: one frozen dataclass a summary.json section, one field a key.

:func:`build_summary` computes it from a FusionResult; ``FuseSummary.to_dict()`` is
summary.json's content (``summary_text`` writes it), with docs/design.md's schema: the field
order is the key order, and a field holding :data:`ABSENT` is a key the file leaves out
(``loop3_gains`` of a filter with computed gains, ``clock`` of a log without UTC, ...).
Every section also reads as a mapping of its JSON keys (``run.summary["scores"]["rms_m"]``),
as the summary dict did.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._version import __version__
from ..core.stats import chi2_ppf
from ..core.models import model_spec
from ..core.status import Status
from .sections import ABSENT, CalibratedParam, _Section

if TYPE_CHECKING:     # numba comes with it: not at import (pipeline/readahead.py)
    from ..estimate.fuse import FusionResult

#: the config sections summary.json's ``parameters`` holds (what the filter used)
SUMMARY_SECTIONS = ("baro_error", "accelerometer", "filter", "input")


@dataclass(frozen=True, eq=False)
class InputInfo(_Section):
    """``input``: the log read (path, reader, sha256, which streams, damage, notes), and the
    baro samples the filter's innovation gate rejected (the baro's outlier rule: counted in
    ``damage`` too, see :func:`gate_damage`)."""

    path: str | None
    format: str | None
    sha256: str | None
    sources: dict
    damage: str
    notes: list
    baro_outliers_rejected: int = 0


@dataclass(frozen=True, eq=False)
class Optimiser(_Section):
    """The self-calibration's optimiser figures (estimate.params.Calibration's bookkeeping),
    written into ``calibration``'s table."""

    log_likelihood: float
    epochs: int
    decimation: int
    reference_samples: int
    evaluations: int
    converged: bool
    message: str

    @classmethod
    def of(cls, calib) -> "Optimiser":
        """The figures of a estimate.params.Calibration."""
        return cls(log_likelihood=calib.loglik, epochs=calib.n_epochs,
                   decimation=calib.decimation, reference_samples=calib.n_ref,
                   evaluations=calib.evaluations, converged=calib.converged,
                   message=calib.message)


@dataclass(frozen=True, eq=False)
class Calibration(_Section):
    """``calibration``: the mode, what was identified, each parameter; the optimiser's
    figures (absent when nothing was calibrated)."""

    _values_of: ClassVar[dict] = {"parameters": CalibratedParam}
    _inline: ClassVar[tuple] = ("optimiser",)
    mode: str
    identified: list
    parameters: dict             # "section.key" -> CalibratedParam
    optimiser: Optimiser = ABSENT


@dataclass(frozen=True, eq=False)
class Counts(_Section):
    """``counts``: samples, epochs and what the filter did at them (core/status.py)."""

    imu_samples: int
    baro_samples: int
    epochs: int
    updates: int
    rejected_outliers: int
    reanchored: int
    gate_resets: int
    gap_epochs: int
    runs: int
    skipped_ground_effect: int
    deweighted_ground_effect: int
    gaps: int
    gaps_imu: int
    gaps_baro: int
    status: dict                 # fused.csv's status name -> rows


@dataclass(frozen=True, eq=False)
class Consistency(_Section):
    """``consistency``: NIS statistics over the accepted updates."""

    mean_nis: float | None
    nis_95_band: list | None     # [lo, hi] for the mean of n chi-square(1) values
    mean_nis_in_band: bool
    share_nis_inside_95: float | None
    n: int


@dataclass(frozen=True, eq=False)
class Uncertainty(_Section):
    """``uncertainty``: is alt_fused_std_m the size of the real error?"""

    against: str
    rms_error_m: float
    predicted_rms_error_m: float
    mean_error_std_m: float | None
    rms_error_over_rms_std: float


@dataclass(frozen=True, eq=False)
class SteadyState(_Section):
    """``steady_state``: the gains at the last update and the settling time."""

    gains: dict                  # state name -> gain (None: no update)
    settling_time_s: float | None
    tolerance: float = ABSENT


@dataclass(frozen=True, eq=False)
class Scores(_Section):
    """``scores``: RMS of each series against truth or the reference, datum offsets removed.

    ``datum_offset_m`` is what the fused altitude needs added to sit on the target's datum
    (the mean of target - alt_fused_m over the scored rows: the same number, sign and rows
    as summary.json's ``datum.baro_to_amsl_m`` when the datum was estimated against this
    target); ``datum_offsets_m`` the same for every series.  ``kind`` and ``source`` say what
    the target is (``truth`` / ``mocap`` / ``gps`` ..., its stream); ``dropped_reference`` how
    many reference samples the quality gate kept out (not scored)."""

    against: str
    rms_m: dict                  # series -> m or None
    datum_offset_m: float | None
    datum_offsets_m: dict
    n_scored: int
    datum_note: str
    kind: str = ABSENT
    source: str = ABSENT
    dropped_reference: int = ABSENT


@dataclass(frozen=True, eq=False)
class CompareRow(_Section):
    """One model of ``compare`` (``--compare``)."""

    smooth: bool
    against: str | None
    rms_m: dict | None
    mean_nis: float | None
    updates: int
    rejected_outliers: int


@dataclass(frozen=True, eq=False)
class FuseSummary(_Section):
    """summary.json: every section, in the file's key order."""

    _values_of: ClassVar[dict] = {"compare": CompareRow}
    baroins_version: str
    input: InputInfo
    model: str
    smooth: bool
    mode: str                    # "inertial", or "baro-only" where the INS could not be used
    parameters: dict             # config section -> key -> value used
    calibration: Calibration
    counts: Counts
    consistency: Consistency
    uncertainty: Uncertainty | None
    warnings: list
    steady_state: SteadyState
    scores: Scores | None
    timing_s: dict = field(default_factory=dict)
    loop3_gains: dict = ABSENT                 # fixed-gain models
    accelerometer_bias_mps2: dict = ABSENT     # bias models: final and mean
    reference: dict = ABSENT                   # the reference used, its quality, candidates
    datum: dict = ABSENT                       # report/datum.py
    clock: dict = ABSENT                       # report/datum.py, logs with UTC
    log: dict = ABSENT                         # report/datum.py: vehicle, firmware, place...
    compare: dict = ABSENT                     # model -> CompareRow (--compare)

    def with_timing(self, **seconds: float) -> "FuseSummary":
        """The same summary with more ``timing_s`` phases (write, total)."""
        return replace(self, timing_s={**self.timing_s, **seconds})


# --------------------------------------------------------------------------- the sections
def _rms(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if len(x) else None


def _target(res: FusionResult):
    """(against, target rows): truth (preferred) or the reference, or (None, None)."""
    if res.alt_truth_m is not None:
        return "truth", res.alt_truth_m
    if res.alt_ref_m is not None:
        return "reference", res.alt_ref_m
    return None, None


def _scored_rows(res: FusionResult, target) -> np.ndarray:
    """The rows scored: target, fused and baro all finite."""
    return np.isfinite(target) & np.isfinite(res.alt_fused_m) & np.isfinite(res.alt_baro_m)


def scores(res: FusionResult, inp=None) -> Scores | None:
    """RMS against truth (preferred) or reference, each series' mean (datum) offset removed.
    ``inp`` (AlignedInputs, optional) names what the target is."""
    against, target = _target(res)
    if target is None:
        return None
    series = {"fused": res.alt_fused_m, "filtered": res.alt_filtered_m, "baro": res.alt_baro_m,
              "onboard": res.alt_onboard_m, "ins_free": res.alt_ins_free_m}
    base = _scored_rows(res, target)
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
        e = target[sel] - s[sel]
        offs[k] = float(np.mean(e))
        rms[k] = _rms(e - offs[k])
    extra = {}
    if inp is not None:
        src = (inp.sources or {}).get("truth" if against == "truth" else "ref")
        kind = _target_kind(inp, against)
        if kind:
            extra["kind"] = kind
        if src:
            extra["source"] = src
        if against == "reference" and getattr(inp, "ref_kept", None) is not None:
            extra["dropped_reference"] = int(np.size(inp.ref_kept) - np.count_nonzero(inp.ref_kept))
    return Scores(against=against, rms_m=rms, datum_offset_m=offs["fused"], datum_offsets_m=offs,
                  n_scored=int(base.sum()),
                  datum_note="each series' mean offset against the " + against
                             + " over the scored rows is removed before the RMS; the offsets "
                             "are target - series (add one to its series to put it on the "
                             "target's datum)", **extra)


def _target_kind(inp, against: str) -> str | None:
    """What the scored target is: the reference's kind, or for truth the simulator's
    (``truth``) or a motion capture / vision used as truth."""
    if against == "reference":
        return getattr(inp, "ref_kind", None)
    src = (inp.sources or {}).get("truth", "")
    for c in getattr(inp, "ref_candidates", None) or []:
        if c.get("source") == src:
            return c.get("kind")
    return "truth" if src else None


def _updated(ep) -> np.ndarray:
    """Epochs whose baro update was taken normally (status ok, with an innovation)."""
    return (((ep["status"] == Status.OK) | (ep["status"] == Status.DEWEIGHTED))
            & np.isfinite(ep["K"][:, 0]))


def consistency(res: FusionResult) -> Consistency:
    """NIS statistics over the accepted updates (not gated-out, skipped or reset ones).

    mean_nis and its two-sided 95 % band for the mean of N chi-square(1) values,
    [chi2(0.025, N)/N, chi2(0.975, N)/N]; share_nis_inside_95: the share of single NIS values
    inside [chi2(0.025, 1), chi2(0.975, 1)] (0.95 for a consistent filter)."""
    ep = res.epoch
    nis = ep["nis"][_updated(ep)]
    nis = nis[np.isfinite(nis)]
    N = len(nis)
    if N == 0:
        return Consistency(mean_nis=None, nis_95_band=None, mean_nis_in_band=False,
                           share_nis_inside_95=None, n=0)
    lo, hi = chi2_ppf(0.025, N) / N, chi2_ppf(0.975, N) / N
    m = float(np.mean(nis))
    a, b = chi2_ppf(0.025, 1), chi2_ppf(0.975, 1)
    return Consistency(mean_nis=m, nis_95_band=[float(lo), float(hi)],
                       mean_nis_in_band=bool(lo <= m <= hi),
                       share_nis_inside_95=float(np.mean((nis >= a) & (nis <= b))), n=N)


def steady_state(res: FusionResult, rel_tol: float = 0.05) -> SteadyState:
    """Gains at the last update and the time after which every gain stays within rel_tol
    (5 %) of it (seconds from the first epoch)."""
    ep = res.epoch
    K = ep["K"]
    t = ep["t_s"]
    upd = np.isfinite(K).all(axis=1)
    if not upd.any():
        return SteadyState(gains={s: None for s in res.state_names}, settling_time_s=None)
    Ku, tu = K[upd], t[upd]
    kss = Ku[-1]
    big = np.abs(kss) > 1e-12
    if not big.any():
        return SteadyState(gains=dict(zip(res.state_names, map(float, kss))), settling_time_s=0.0)
    dev = np.abs(Ku[:, big] - kss[big]) > rel_tol * np.abs(kss[big])
    out_idx = np.nonzero(dev.any(axis=1))[0]
    ts = float(tu[out_idx[-1] + 1] - t[0]) if len(out_idx) and out_idx[-1] + 1 < len(tu) else \
        (0.0 if not len(out_idx) else float(tu[-1] - t[0]))
    return SteadyState(gains=dict(zip(res.state_names, map(float, kss))), settling_time_s=ts,
                       tolerance=rel_tol)


def uncertainty_check(res: FusionResult) -> Uncertainty | None:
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
    return Uncertainty(against="truth" if res.alt_truth_m is not None else "reference",
                       rms_error_m=rms_e, predicted_rms_error_m=pred,
                       mean_error_std_m=math.sqrt(var_mean) if math.isfinite(var_mean) else None,
                       rms_error_over_rms_std=rms_e / max(pred, 1e-12))


def counts(res: FusionResult, inp) -> Counts:
    """What the filter did: updates, rejections, re-anchorings, gaps (inp: AlignedInputs)."""
    ep = res.epoch
    st = ep["status"]
    names = np.asarray(Status.names(), dtype=object)[np.asarray(st, np.int64)]   # fused.csv's
    upd = np.isfinite(ep["K"][:, 0])
    out = res.track if hasattr(res.track, "n_runs") else None
    return Counts(imu_samples=int(len(inp.t_s)), baro_samples=int(len(inp.t_baro_s)),
                  epochs=int(len(st)),
                  updates=int(np.sum(upd)),
                  rejected_outliers=int(np.sum(st == Status.REJECTED)),
                  reanchored=int(np.sum(st == Status.REANCHORED)),
                  gate_resets=int(np.sum(st == Status.REANCHORED)),
                  gap_epochs=int(np.sum(st == Status.GAP)),
                  runs=int(out.n_runs) if out is not None else 1,
                  skipped_ground_effect=int(np.sum(st == Status.SKIPPED)),
                  deweighted_ground_effect=int(np.sum(st == Status.DEWEIGHTED)),
                  gaps=int(len(inp.gaps)),
                  gaps_imu=int(sum(g.sensor == "imu" for g in inp.gaps)),
                  gaps_baro=int(sum(g.sensor == "baro" for g in inp.gaps)),
                  status={n: int(np.sum(names == n))
                          for n in ("ok", "rejected", "reanchored", "gap")})


def calibration_section(calib, cfg) -> Calibration:
    """summary.json's calibration: every noise parameter, its value, 95 % interval, source."""
    from ..estimate.params import CONFIG_KEY, PARAM

    mode = cfg.filter.calibrate
    if calib is None:
        return Calibration(mode=mode, identified=[], parameters={})
    params = {}
    for name, e in calib.estimates.items():
        params[PARAM[name].config_key] = CalibratedParam(value=e.value,
                                                 ci95=list(e.ci95) if e.ci95 else None,
                                                 source=e.source, determined=bool(e.determined),
                                                 note=e.note)
    return Calibration(mode=mode, identified=[f"{CONFIG_KEY[k][0]}.{CONFIG_KEY[k][1]}"
                                              for k in calib.identified() if k in CONFIG_KEY],
                       parameters=params, optimiser=Optimiser.of(calib))


def repeat_share(z) -> float:
    """Share of baro samples equal to the one before (a quantized or stale baro)."""
    z = np.asarray(z, float)
    z = z[np.isfinite(z)]
    return float(np.mean(z[1:] == z[:-1])) if len(z) > 1 else 0.0


def warnings_for(res: FusionResult, cons: Consistency, cnt: Counts, calib) -> list[str]:
    """One line per problem a user must know of: what is wrong and what to try."""
    w = list(getattr(res.track, "guard", None) or [])
    n_upd = max(cnt.updates + cnt.rejected_outliers, 1)
    share = cnt.rejected_outliers / n_upd
    if share > 0.02:
        w.append(f"the gate rejected {100 * share:.1f} % of the baro updates: the noise model does "
                 f"not fit this log; check the IMU and attitude data (baroins inspect), or set "
                 f"[filter] calibrate = \"auto\" and leave the noise keys out of the config")
    if cnt.reanchored > max(5, 0.02 * n_upd):
        w.append(f"the INS was re-anchored to the baro {cnt.reanchored} times: its specific "
                 f"force disagrees with the baro (impacts, clipping, vibration, a wrong attitude); "
                 f"the fused altitude follows the baro there")
    m = cons.mean_nis
    band = cons.nis_95_band
    # outside its band, and off by more than 10 % in variance: on a long log the band is a
    # per cent wide, and a 3 % misfit of the std's square matters to no one
    if m is not None and band is not None and not (band[0] <= m <= band[1]) and abs(m - 1) > 0.1:
        rep = repeat_share(res.epoch["alt_baro_m"])
        if rep > 0.3:
            why = (f"; the baro repeats its previous value on {100 * rep:.0f} % of the samples "
                   f"(coarsely quantized or stale): its error is then not white noise, which "
                   f"no model here has; the fused altitude is still usable, its std is not")
        elif calib is not None and calib.identified():
            why = ("; the self-calibration could not find a model that fits: check the log for "
                   "faults (baroins inspect)")
        else:
            why = "; try [filter] calibrate = \"auto\" without the noise keys"
        w.append(f"mean NIS {m:.2f} is outside its 95 % band [{band[0]:.2f}, {band[1]:.2f}]: the "
                 f"reported std is {'too small' if m > band[1] else 'too large'} for this log's "
                 f"errors" + why)
    ep = res.epoch
    if res.track is not None and hasattr(res.track, "params"):
        p = res.track.params
        zb = np.asarray(ep["alt_baro_m"], float)
        fin = np.flatnonzero(np.isfinite(zb))
        if getattr(p, "scale", 1.0) != 1.0 and len(fin):
            # against the baro with its scale undone (about its first sample, as the filter)
            zb = zb[fin[0]] + (zb - zb[fin[0]]) / p.scale
        d = np.abs(ep["alt_fused_m"] - zb)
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


def gate_damage(damage: str, n: int) -> str:
    """The log's damage line with the gate's baro outliers counted in it (docs/robustness.md):
    ``...; 3 baro samples rejected by the filter's innovation gate (outliers)``."""
    if not n:
        return damage
    txt = (f"{n} baro sample{'s' if n != 1 else ''} rejected by the filter's innovation gate "
           f"(outliers)")
    return txt if damage in ("", "no damage") else f"{damage}; {txt}"


def build_summary(res: FusionResult, inp, cfg, *, path=None, fmt=None, damage="", timing=None,
                  sha256=None) -> FuseSummary:
    """summary.json's content (inp: AlignedInputs, cfg: config.Config).  ``sha256``: the
    log's digest if already known (fuse hashes the file in the background while it reads it:
    0.1-0.3 s for an hour at 400 Hz)."""
    from ..config import effective_config
    from ..io.digest import sha256_or_none

    sc = scores(res, inp)
    if sha256 is None and path is not None:
        sha256 = sha256_or_none(path)
    used = effective_config(cfg, res.calibration)
    cons = consistency(res)
    cnt = counts(res, inp)
    n_out = cnt.rejected_outliers      # the engine's gate decided them (status rejected)
    params = {s: getattr(used, s).as_dict() for s in SUMMARY_SECTIONS}
    params["filter"]["model"] = res.model
    params["filter"]["smooth"] = bool(res.smoothed)
    extra = {}
    if model_spec(res.model).fixed_gains:
        from ..core.loop3 import loop3_gains
        k1, k2, k3 = loop3_gains(cfg.filter.loop3_tau_s)
        extra["loop3_gains"] = {"k1_per_s": k1, "k2_per_s2": k2, "k3_per_s3": k3,
                                "tau_s": cfg.filter.loop3_tau_s}
    if res.bias_mps2 is not None:
        b = res.epoch["bias_mps2"]
        extra["accelerometer_bias_mps2"] = {"final": float(b[-1]), "mean": float(np.mean(b))}
    return FuseSummary(
        baroins_version=__version__,
        input=InputInfo(path=None if path is None else str(path), format=fmt, sha256=sha256,
                        sources=dict(inp.sources), damage=gate_damage(damage, n_out),
                        notes=list(inp.notes), baro_outliers_rejected=n_out),
        model=res.model, smooth=bool(res.smoothed),
        mode=getattr(res.track, "mode", "inertial"), parameters=params,
        calibration=calibration_section(res.calibration, cfg),
        counts=cnt, consistency=cons, uncertainty=uncertainty_check(res),
        warnings=list(getattr(inp, "warnings", None) or [])
        + warnings_for(res, cons, cnt, res.calibration) + reference_warnings(inp),
        steady_state=steady_state(res), scores=sc, timing_s=dict(timing or {}),
        reference=reference_section(inp, sc), **extra)


def reference_warnings(inp) -> list[str]:
    """A reference that failed the quality gate is not scored: say why (one line)."""
    verdict = getattr(inp, "ref_verdict", None)
    if not verdict:
        return []
    src = (inp.sources or {}).get("ref", "the reference")
    return [f"the reference {src} is not scored and not used (self-calibration, datum): "
            f"{verdict}; choose another with [input] ref_source (see baroins inspect)"]


def reference_section(inp, sc: Scores | None = None):
    """summary.json's ``reference``: the reference used (kind, source, how chosen), what its
    quality gate kept and why, the latency the log declares for it, whether the onboard
    estimate is independent of it, and every candidate the log offers (ABSENT when the log
    has none, or for inputs built without the alignment)."""
    cands = getattr(inp, "ref_candidates", None)
    if not cands:
        return ABSENT
    q = getattr(inp, "ref_quality", None) or {}
    return {
        "kind": getattr(inp, "ref_kind", None),
        "source": (inp.sources or {}).get("ref"),
        "choice": getattr(inp, "ref_choice", ""),
        "samples": q.get("samples"), "kept": q.get("kept"), "dropped": q.get("dropped", {}),
        "verdict": getattr(inp, "ref_verdict", None),
        "scored": bool(sc is not None and (sc.against == "reference" or (
            (inp.sources or {}).get("truth") == (inp.sources or {}).get("ref")))),
        "truth": (inp.sources or {}).get("truth"),
        "latency_declared_s": getattr(inp, "ref_latency_declared_s", None),
        "latency_note": getattr(inp, "ref_latency_note", ""),
        "onboard_independent": bool(getattr(inp, "onboard_independent", True)),
        "onboard_note": getattr(inp, "onboard_note", ""),
        "candidates": list(cands),
    }


def compare_table(results: dict) -> dict:
    """model -> CompareRow (smooth, rms_m (fused, filtered, baro) or None, mean_nis,
    updates, rejected)."""
    out = {}
    for m, r in results.items():
        sc = scores(r)
        st = r.epoch["status"]
        out[m] = CompareRow(smooth=bool(r.smoothed), against=sc.against if sc else None,
                            rms_m=({k: sc.rms_m[k] for k in ("fused", "filtered", "baro")}
                                   if sc else None),
                            mean_nis=consistency(r).mean_nis,
                            updates=int(np.sum(np.isfinite(r.epoch["K"][:, 0]))),
                            rejected_outliers=int(np.sum(st == Status.REJECTED)))
    return out
