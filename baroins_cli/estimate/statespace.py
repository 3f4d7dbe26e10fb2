"""``fit --method mle``: the noise model by maximum likelihood of the vertical channel's own
innovations, the reference altitude a measurement with its own noise (docs/method.md).

    AlignedInputs --gate_reference--> reference samples kept (jumps dropped, counted)
        --estimate.epochs.build_epochs--> baro epochs with INS increments (every sample, no
          decimation unless asked)
        --estimate.plans.fit_plan--> sigma2, beta, omega, baro white, scale, A (the effective
          accelerometer PSD the filter needs), reference white and datum random walk, with
          95 % intervals; undetermined ones marked

Why not baro minus reference.  Interpolating the reference to the baro times turns its white
noise into a correlated error below the reference interval, which a white + Gauss-Markov fit
of the difference reads as a larger beta and a smaller white noise.  Here the baro is a
measurement of h + x1 + white (estimate/engine.py), the reference a measurement of h + c + its
own white at its own times (c a slow datum random walk), and the INS increments tie h between
them: nothing is interpolated, and the baro's white noise comes out with the reference's share
apart (``white_split``).  A log with no reference runs the same machinery without it (the INS
alone against the baro: fuse's self-calibration).

This is the same likelihood that ``fuse`` maximises when the config leaves a parameter out, so
A written here is the one fuse would identify on the same log (the Allan figure of a stationary
segment is reported beside it, not used: on a vibrating or coarsely logged IMU it is far below
what the filter sees).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError
from .engine import Prior
from .epochs import RunInputs, references_for, regressors_for, runs_at, segment
from .params import RegressorSource
from .identify import Problem
from .layout import StateLayout
from .params import Likelihood
from .plans import fit_plan

#: the coarse climb of a long log runs on about this many epochs, then it is finished on all
COARSE_EPOCHS = 6000
#: a reference sample further than this many robust std (and JUMP_MIN_M) from the line through
#: its neighbours is a jump (multipath, a fix change), dropped
JUMP_SIGMAS = 8.0
JUMP_MIN_M = 1.0
#: a reference sample reporting a vertical accuracy worse than this many times the log's
#: median (a receiver saying it is degraded: few satellites, multipath) is dropped
ACC_GATE = 3.0
#: fewer baro samples than this in the window: nothing to fit
MIN_BARO = 20


@dataclass(frozen=True)
class FitSettings:
    """What fit's state-space identification needs from the config (pipeline/settings.py
    builds it): the model (its state layout), the [filter] keys it reads, the prior's stds and
    the fallback of undetermined parameters (the config's noise values)."""

    model: str
    defaults: object
    prior: Prior = Prior()
    baro_delay_s: float = 0.0
    max_gap_s: float = 1.0


@dataclass(frozen=True)
class RefGate:
    """What the quality gate did to the reference: samples kept, dropped, and why."""

    t_s: np.ndarray
    alt_m: np.ndarray
    n_in: int
    n_dropped_jump: int
    n_dropped_invalid: int
    n_dropped_accuracy: int = 0
    #: the kept samples' reported vertical accuracy (m; NaN where a sample has none), or None
    std_m: np.ndarray | None = None
    #: median reported accuracy of the samples that report one (m), or None
    std_median_m: float | None = None

    @property
    def n_dropped(self) -> int:
        return self.n_dropped_jump + self.n_dropped_invalid + self.n_dropped_accuracy

    @property
    def weights(self) -> np.ndarray | None:
        """Each kept sample's variance relative to a sample at the median reported accuracy,
        (acc / median)^2 (1 where a sample reports none), or None (no accuracy in the log)."""
        if self.std_m is None or not self.std_median_m:
            return None
        w = (self.std_m / self.std_median_m) ** 2
        return np.where(np.isfinite(w), w, 1.0)


def gate_reference(t_s, alt_m, std_m=None) -> RefGate:
    """Drop non-finite and repeated-time reference samples, samples whose reported vertical
    accuracy ``std_m`` (when the log has it) is worse than ACC_GATE x its median, and jumps: a
    sample further than JUMP_SIGMAS robust std (at least JUMP_MIN_M) from the line through its
    two neighbours.  (Samples without a 3D fix are already dropped by the readers, which say
    how many.)"""
    t = np.asarray(t_s, float)
    z = np.asarray(alt_m, float)
    a = None if std_m is None else np.asarray(std_m, float)
    if a is not None and not (a > 0).any():
        a = None
    n_in = len(t)
    ok = np.isfinite(t) & np.isfinite(z)
    t, z = t[ok], z[ok]
    a = None if a is None else a[ok]
    o = np.argsort(t, kind="stable")
    t, z = t[o], z[o]
    a = None if a is None else a[o]
    if len(t) > 1:
        keep = np.r_[True, np.diff(t) > 0]
        t, z = t[keep], z[keep]
        a = None if a is None else a[keep]
    n_invalid = n_in - len(t)
    n_acc = 0
    med = None
    if a is not None and not (a > 0).any():      # (the reporting samples were all invalid)
        a = None
    if a is not None:
        a = np.where(a > 0, a, np.nan)
        med = float(np.nanmedian(a))
        bad = a > ACC_GATE * med            # (NaN: no report, kept)
        n_acc = int(bad.sum())
        t, z, a = t[~bad], z[~bad], a[~bad]
        med = float(np.nanmedian(a))
    n_jump = 0
    if len(z) >= 7:
        # distance from the line through the two neighbours (time-weighted): a ramp or a
        # turn at the reference rate leaves it near the noise, a spike stands out (and half of
        # it in each neighbour: so the worst is dropped first, one at a time)
        thr = max(JUMP_SIGMAS * 1.4826 * _mad(_line_residual(t, z)), JUMP_MIN_M)
        keep = np.ones(len(z), bool)
        for _ in range(len(z) // 10):
            idx = np.flatnonzero(keep)
            r = _line_residual(t[idx], z[idx])
            j = int(np.argmax(np.abs(r)))
            if abs(r[j]) <= thr or len(idx) < 7:
                break
            keep[idx[j]] = False
        n_jump = int((~keep).sum())
        t, z = t[keep], z[keep]
        a = None if a is None else a[keep]
    return RefGate(t, z, n_in, n_jump, n_invalid, n_acc, a, med)


def _line_residual(t, z):
    w = (t[1:-1] - t[:-2]) / (t[2:] - t[:-2])
    r = np.zeros(len(z))
    r[1:-1] = z[1:-1] - (z[:-2] + w * (z[2:] - z[:-2]))
    r[0], r[-1] = r[1], r[-2]      # (an end sample is judged with its neighbour's residual)
    return r


def _mad(r):
    return float(np.median(np.abs(r - np.median(r))))


@dataclass
class StateSpaceFit:
    """The result of :func:`fit_state_space` (SI units in the names).

    estimates : NoiseParams name -> estimate.params.ParamEstimate (value, 95 % interval,
        source, determined)
    params : the NoiseParams used (undetermined ones at their fallback)
    likelihood : Likelihood (its value, epochs, reference samples, span, rates, evaluations)
    gate : RefGate or None (no reference)
    scale_bracket : the two slopes of baro on reference and back, or None
    """

    estimates: dict
    params: object
    likelihood: Likelihood
    gate: RefGate | None
    scale_bracket: tuple | None
    warnings: list = field(default_factory=list)

    def determined(self) -> list[str]:
        return [k for k, e in self.estimates.items() if e.determined and e.source == "identified"]

    def undetermined(self) -> list[str]:
        return [k for k, e in self.estimates.items() if not e.determined]

    def white_split(self) -> dict | None:
        """The white noise of baro minus reference and the shares of baro and reference."""
        b = self.estimates.get("white_noise_std_m")
        r = self.estimates.get("ref_white_std_m")
        if b is None or r is None:
            return None
        tot = math.hypot(b.value, r.value)
        return {"baro_white_std_m": b.value, "ref_white_std_m": r.value,
                "difference_white_std_m": tot,
                "baro_share_of_variance": b.value ** 2 / tot ** 2 if tot > 0 else None}


def _start(tau, z, t_imu, f_down, gate: RefGate | None, base):
    """Data-driven starting values (the climb is local): the baro's high-frequency noise, the
    variance of baro minus reference (only for a start: interpolation is harmless here), the
    logged specific force's sample-to-sample variance."""
    kw = {}
    dz = np.diff(z)
    w = float(np.std(np.diff(dz)) / math.sqrt(6.0)) if len(dz) > 3 else base.white_noise_std_m
    if gate is not None and len(gate.t_s) >= 10:
        e = z - np.interp(tau, gate.t_s, gate.alt_m)
        e = e - np.mean(e)
        v = float(np.var(e))
        kw["sigma2_m2"] = max(v - w * w, 0.05 * v, 1e-3)
        dr = np.diff(gate.alt_m, 2)
        kw["ref_white_std_m"] = max(float(np.std(dr)) / math.sqrt(6.0), 0.02)
    if w > 0 and math.isfinite(w):
        kw["white_noise_std_m"] = max(w, 5e-3)
    if f_down is not None and len(f_down) > 10:
        dti = float(np.median(np.diff(t_imu)))
        a = float(np.var(np.diff(f_down)) / 2.0 * dti)
        if a > 0 and math.isfinite(a):
            kw["accel_psd_m2_per_s3"] = min(max(a, 1e-7), 10.0)
    return replace(base, **kw)


@dataclass(frozen=True)
class BaroWindow:
    """The baro samples fit uses: finite, inside the IMU's span and the window, at strictly
    increasing times.

    tau_s : baro times minus filter.baro_delay_s (log clock), s
    alt_m : baro altitude, m
    t_imu_s : the IMU's times, s
    """

    tau_s: np.ndarray
    alt_m: np.ndarray
    t_imu_s: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.tau_s[-1] - self.tau_s[0])


def _select_baro_window(ai, baro_delay_s: float, start_s=None, end_s=None) -> BaroWindow:
    """The baro samples of AlignedInputs ``ai`` inside the IMU's span and [start_s, end_s],
    shifted by the baro delay; InputError with fewer than MIN_BARO."""
    tb = np.asarray(ai.t_baro_s, float)
    zb = np.asarray(ai.alt_baro_m, float)
    t_imu = np.asarray(ai.t_s, float)
    ok = np.isfinite(tb) & np.isfinite(zb) & (tb >= t_imu[0]) & (tb <= t_imu[-1])
    if start_s is not None:
        ok &= tb >= start_s
    if end_s is not None:
        ok &= tb <= end_s
    tau = tb[ok] - baro_delay_s
    z = zb[ok]
    if len(tau) > 1:
        keep = np.r_[True, np.diff(tau) > 0]
        tau, z = tau[keep], z[keep]
    if len(tau) < MIN_BARO:
        raise InputError(f"only {len(tau)} baro samples inside the inertial data; fit needs "
                         f"baro and IMU together (check --start/--end or the log's time base)")
    return BaroWindow(tau, z, t_imu)


def _gated_reference(ai) -> RefGate | None:
    """The reference of ``ai`` through :func:`gate_reference`, or None when the log has none
    or fewer than 10 samples are left."""
    if ai.t_ref_s is None or ai.alt_ref_m is None or len(ai.t_ref_s) < 10:
        return None
    if not hasattr(ai, "reference"):
        gate = gate_reference(ai.t_ref_s, ai.alt_ref_m, getattr(ai, "ref_std_m", None))
        return gate if len(gate.t_s) >= 10 else None
    # the alignment's reference-quality gate (references.py: shared with fuse's scores and the
    # datum) first, then this one's (on what it kept: as a rule it finds nothing more)
    used = ai.reference()
    if used is None:
        return None
    gate = gate_reference(used.t_s, used.alt_m, used.std_m)
    dropped = (ai.ref_quality or {}).get("dropped", {})
    gate = replace(gate, n_in=len(ai.t_ref_s),
                   n_dropped_jump=gate.n_dropped_jump + dropped.get("jump", 0),
                   n_dropped_invalid=gate.n_dropped_invalid + dropped.get("invalid", 0)
                   + dropped.get("range", 0),
                   n_dropped_accuracy=gate.n_dropped_accuracy + dropped.get("accuracy", 0))
    return gate if len(gate.t_s) >= 10 else None


@dataclass(frozen=True)
class FitRuns:
    """The likelihood's data: the gap-free runs of baro epochs and their reference samples.

    runs : list of estimate/engine.Epochs (every d-th baro sample, d from max_epochs)
    refs : list of estimate/engine.Reference, one per run, or None (no reference)
    coarse : (runs, refs) of a sparser subset for the first climb of a long log, or None
    n_epochs : epochs in ``runs``
    """

    runs: list
    refs: list | None
    coarse: tuple | None
    n_epochs: int


def _build_runs(ai, max_gap_s: float, win: BaroWindow, f_down, gate: RefGate | None, start,
               max_epochs: int | None) -> FitRuns:
    """Cut the baro window into runs between the logging gaps (core/interp.py's gap rule),
    build each run's epochs with its INS increments (at the starting values ``start``) and map
    the reference samples to them; InputError when no run is long enough."""
    from ..core.interp import gap_threshold

    tau, z, t_imu = win.tau_s, win.alt_m, win.t_imu_s
    ri = RunInputs(tau=tau, z=z, t_imu=t_imu, f_down=f_down, ins_alt=ai.ins_alt_m,
                   ins_vz=ai.ins_vz_mps, lat_deg=float(ai.lat_deg),
                   alt_offset_m=float(ai.baro_to_amsl_m),
                   imu_gaps=[(g.start_s, g.end_s) for g in ai.gaps if g.sensor == "imu"],
                   baro_gap_s=gap_threshold(tau, max_gap_s), r_mult=np.ones(len(tau)),
                   regressors=regressors_for(RegressorSource(
                       ai, tau, z, lat_deg=float(ai.lat_deg),
                       alt_offset_m=float(ai.baro_to_amsl_m))))
    seg = segment(ri.tau, ri.imu_gaps, t_imu[0], t_imu[-1], ri.baro_gap_s)
    pivot = float(z[0])
    total = sum(b - a for a, b in seg.runs)
    d = 1 if not max_epochs else max(1, int(math.ceil(total / max_epochs)))
    runs = runs_at(ri, seg.runs, start, pivot, d, min_len=5)
    if not runs:
        raise InputError("no stretch of baro with the INS around it is long enough to fit "
                         "(logging gaps everywhere?); check the log")

    def refs_for(rs, one_per_epoch):
        if gate is None:
            return None
        return references_for(rs, gate.t_s, gate.alt_m, one_per_epoch, w=gate.weights)

    refs = refs_for(runs, d > 1)
    n_ep = sum(len(r) for r in runs)
    coarse = None
    dc = int(math.ceil(n_ep / COARSE_EPOCHS))
    if dc > 1:
        c_runs = runs_at(ri, seg.runs, start, pivot, d * dc, min_len=5)
        coarse = (c_runs, refs_for(c_runs, True))
    return FitRuns(runs, refs, coarse, n_ep)


def _reference_warnings(gate: RefGate | None) -> list[str]:
    """What the user needs to know about the reference: none at all, samples dropped."""
    warnings = []
    if gate is None:
        warnings.append("the log has no reference altitude: the noise model comes from the INS "
                        "against the baro alone (the scale factor needs a reference)")
        return warnings
    if gate.n_dropped_accuracy:
        warnings.append(f"{gate.n_dropped_accuracy} of {gate.n_in} reference samples dropped: "
                        f"their reported vertical accuracy is worse than {ACC_GATE:g} x the "
                        f"median {gate.std_median_m:.3g} m")
    if gate.n_dropped_jump:
        warnings.append(f"{gate.n_dropped_jump} of {gate.n_in} reference samples dropped as "
                        f"jumps (> {JUMP_SIGMAS:g} robust std from their neighbours)")
    return warnings




def fit_state_space(ai, settings: FitSettings, *, start_s=None, end_s=None,
                    max_epochs: int | None = None, starts: int | None = None) -> StateSpaceFit:
    """Identify the noise model from AlignedInputs by the innovation likelihood (fit's plan,
    estimate/plans.py).

    Parameters
    ----------
    ai : AlignedInputs (baro and INS; a reference when the log has one)
    settings : FitSettings (pipeline/settings.py: the model chooses the bias state; the
        config's noise values are the fallback of undetermined parameters; its bias random
        walk is held)
    start_s, end_s : window on the log's clock, s
    max_epochs : decimate to at most this many epochs (None: every baro sample)
    starts : starting points (None: 1 for long logs, which climb first on a sparser subset)
    """
    layout = StateLayout.of(settings.model)
    win = _select_baro_window(ai, settings.baro_delay_s, start_s, end_s)
    f = None if ai.f_down_mps2 is None else np.asarray(ai.f_down_mps2, float)
    gate = _gated_reference(ai)
    defaults = settings.defaults
    start = _start(win.tau_s, win.alt_m, win.t_imu_s, f, gate, defaults)
    fr = _build_runs(ai, settings.max_gap_s, win, f, gate, start, max_epochs)
    if starts is None:
        starts = 1 if fr.coarse is not None else 3
    ref = None if gate is None else (win.tau_s, win.alt_m, gate.t_s, gate.alt_m)
    cal, bracket = fit_plan(Problem(fr.runs, fr.refs, settings.prior, layout), start, defaults,
                            coarse=fr.coarse, starts=starts, reference=ref,
                            duration_s=win.duration_s)
    if gate is not None:
        from .steps import note_reported_accuracy

        cal = note_reported_accuracy(cal, gate.std_median_m)
    # what the identification held (the bias walk; the scale with no reference) is not fit's
    est = {k: e for k, e in cal.estimates.items() if e.source != "config"}
    rr = None
    if gate is not None and len(gate.t_s) > 1:
        rr = 1.0 / float(np.median(np.diff(gate.t_s)))
    lk = Likelihood(loglik=cal.loglik, n_epochs=fr.n_epochs, n_ref=cal.n_ref,
                    duration_s=win.duration_s,
                    baro_rate_hz=1.0 / float(np.median(np.diff(win.tau_s))), ref_rate_hz=rr,
                    bias_state=layout.with_bias, evaluations=cal.evaluations)
    return StateSpaceFit(estimates=est, params=cal.params, likelihood=lk, gate=gate,
                         scale_bracket=bracket, warnings=_reference_warnings(gate))
