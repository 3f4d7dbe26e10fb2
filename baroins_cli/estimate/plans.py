"""The identification plans: fuse's and fit's, each the search (estimate/identify.py) then the
steps of estimate/steps.py it takes, in order.  Both start from the table's rows
(estimate/params.py) and share the steps (the delay's and the scale's vetting).

fuse (:func:`fuse_plan`): the log decimated to about MAX_EPOCHS epochs (estimate/epochs.py
``cal_subset``), the reference left out when its height changes disagree with the baro's,
the reference's own noise identified beside the others; then vet_delay,
widen_scale_for_drift, vet_scale, refit_given_held, safe_side (no slow baro error where the
log cannot tell one from the INS's drift) and refine_on_all_epochs (the joint refinement on
many more epochs of a decimated log).  estimate/fuse.py then tests the physics coefficients
(estimate/physics.py) and guards the output.

fit (:func:`fit_plan`): every epoch (a sparser subset for the first climb of a long log),
fit's Huber threshold, profile-likelihood intervals and reference floor; then vet_delay,
guard_scale and gm_needs_correlation_times.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import params as T
from . import steps as S
from .epochs import joint_stride, references_for, runs_at, subset_runs
from .identify import Problem, identify

#: fuse identifies a long log on a subset of about this many epochs
MAX_EPOCHS = 2000
#: fewer reference samples than this: no reference
MIN_REF_SAMPLES = 10
#: fit's likelihood: Huber threshold (NIS) of 5 sigma, no bias on Gaussian data (fuse: 9)
FIT_HUBER_NIS = 25.0
#: fit lets the reference's white noise go down to 0.1 mm (fuse's floor is its row's, 5 mm):
#: a reference that is the truth held at 5 mm made the model explain the INS's own
#: short-term error by it and brought A out 25 % low (-5.5 % with this floor on the
#: benchmark's truthref case, 40 seeds; the rest is the trapezoid integration of white IMU
#: samples)
FIT_REF_WHITE_FLOOR_M = 1e-4


@dataclass(frozen=True)
class FuseLog:
    """What fuse's plan identifies from: the log's runs and how to rebuild them.

    ri : estimate/epochs.RunInputs of the log;  ranges : the runs' epoch ranges [a, b)
    runs : their Epochs at every epoch;  pivot_m : the scale's pivot;  params : the NoiseParams
    the epochs were built with (their initial speeds' significance)
    t_ref_s, alt_ref_m : the reference (or None)
    """

    ri: object
    ranges: list
    runs: list
    pivot_m: float
    params: object
    t_ref_s: np.ndarray | None = None
    alt_ref_m: np.ndarray | None = None


def _reference_rows() -> list[str]:
    """The reference's own rows, identified beside the others whenever there is one."""
    return [p.name for p in T.PARAMS if p.needs == T.REFERENCE and not p.in_config]


@dataclass(frozen=True)
class Identified:
    """What fuse's plan found: the calibration, the problem it was identified on (the
    decimated runs and their reference samples) and the rows identified (the reference's
    with a reference): what the later steps (the safe side, the physics test) reuse."""

    cal: T.Calibration
    sub: Problem
    free: list


def fuse_plan(log: FuseLog, free, *, layout, prior, defaults,
              max_epochs: int | None = None, start=None) -> Identified:
    """fuse's identification of the ``free`` parameters (see the module doc), from ``start``
    (NoiseParams; default the ones the log's epochs were built with)."""
    ri, params = log.ri, log.params
    total = sum(len(r) for r in log.runs)
    d = int(math.ceil(total / (max_epochs or MAX_EPOCHS)))
    cal_runs = log.runs if d <= 1 else subset_runs(ri, log.ranges, params, log.pivot_m, d)
    t_ref, alt_ref = log.t_ref_s, log.alt_ref_m
    free = list(free)
    has_ref = t_ref is not None and alt_ref is not None and len(t_ref) >= MIN_REF_SAMPLES
    br = S.scale_bracket(ri.tau, ri.z, t_ref, alt_ref) if has_ref else None
    ref_note = ""
    if br is not None and not S.plausible_bracket(br):
        # no plausible scale maps the reference's height changes onto the baro's: the
        # reference is wrong (or another quantity); it would teach the model its own errors
        row = T.PARAM["scale"]
        has_ref = False
        ref_note = (f"the reference's height changes disagree with the baro's (slopes "
                    f"{br[0]:.2f}-{br[1]:.2f}, air temperature allows {row.lo:g}-{row.hi:g}): "
                    f"the reference was left out of the identification")
    refs = None
    if has_ref:
        refs = references_for(cal_runs, t_ref, alt_ref, d > 1)
        free += _reference_rows()
    sub = Problem(cal_runs, refs, prior, layout)
    cal = identify(cal_runs, params if start is None else start, list(free), layout=layout,
                   prior=prior, refs=refs, defaults=defaults, starts=3)
    cal = replace(cal, decimation=d)
    ml = {k: cal.ml.get(k, getattr(cal.params, k)) for k in (p.name for p in T.PARAMS
                                                            if p.vetted)}
    cal = S.vet_delay(cal)
    cal = S.widen_scale_for_drift(cal, sub, defaults)
    if ref_note:
        cal = cal.with_note(ref_note)
    t_ref_at = t_ref
    if has_ref and br is not None and cal.params.ref_delay_s != 0.0:
        # the reference's samples where they belong in time: a lagging GPS along a climb
        # tilts the baro/reference slopes by the lag times the climb rate
        t_ref_at = np.asarray(t_ref, float) - cal.params.ref_delay_s
        br = S.scale_bracket(ri.tau, ri.z, t_ref_at, alt_ref) or br
    cal = S.vet_scale(cal, br, ri.tau, ri.z, t_ref_at, alt_ref)
    cal = S.refit_given_held(cal, sub, free, defaults, ml)
    cal, _ = S.safe_side(cal, sub, free, defaults, float(ri.tau[-1] - ri.tau[0]))
    joint, every = None, False
    if d > 1:          # (a log identified on every epoch has nothing more to tell)
        k_joint = joint_stride(total, float(np.median(np.diff(ri.tau))), cal.params)
        joint_runs = (log.runs if k_joint <= 1 else
                      runs_at(ri, log.ranges, params, log.pivot_m, k_joint, min_len=5))
        joint_refs = None
        if refs is not None:     # as on the subset (its latency is the likelihood's)
            joint_refs = references_for(joint_runs, t_ref, alt_ref, k_joint > 1)
        joint = Problem(joint_runs, joint_refs, prior, layout)
        every = joint_runs is log.runs and joint_refs is None
    cal = S.refine_on_all_epochs(cal, Problem(log.runs, None, prior, layout), joint, every)
    return Identified(cal, sub, free)


def fit_plan(prob: Problem, start, defaults, *, coarse=None, starts: int = 3,
             reference=None, duration_s: float) -> tuple[T.Calibration, tuple | None]:
    """fit's identification (see the module doc): the rows fit identifies (the reference's and
    the scale only with a reference) on ``prob``'s runs from ``start``, undetermined ones
    falling back to ``defaults``; ``reference`` = (window times, window baro, reference times,
    reference altitudes) for the scale's guard, or None.  Returns (the calibration, the
    baro/reference slopes or None)."""
    free = [p.name for p in T.PARAMS if p.fit and (prob.refs is not None
                                                   or p.needs != T.REFERENCE)]
    floor = T.PARAM["ref_white_std_m"]
    cal = identify(prob.runs, start, free, layout=prob.layout, prior=prob.prior, refs=prob.refs,
                   defaults=defaults, starts=starts, coarse=coarse, huber_nis=FIT_HUBER_NIS,
                   profile=tuple(p.name for p in T.PARAMS if p.profile),
                   bounds={floor.name: (FIT_REF_WHITE_FLOOR_M, floor.hi, True)})
    br = None
    if reference is not None:
        tau, z, t_ref, alt_ref = reference
        cal = S.vet_delay(cal)
        # the reference where it belongs in time (a lagging GPS tilts the slopes on a climb)
        br = S.scale_bracket(tau, z, np.asarray(t_ref, float) - cal.params.ref_delay_s, alt_ref)
        cal = S.guard_scale(cal, br)
    return S.gm_needs_correlation_times(cal, defaults, duration_s), br
