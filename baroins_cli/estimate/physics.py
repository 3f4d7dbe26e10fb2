"""The baro's physics coefficients (the parameter table's rows whose ``adopt`` is
LIKELIHOOD_RATIO: thrust_pa, wcf_*, ground_offset_m, temp_coef_m_per_c) tested and adopted
after the noise model is identified without them (estimate/fuse.py strings the steps).

1. :func:`candidates` -- the rows worth testing on this log: their term's regressors present
   and moving the baro by MIN_EXCITATION_M at the coefficient's typical size (the row's
   ``typical``), the ground effect only with a measured height above ground;
2. :func:`screen` -- a score test: each freed alone at the model identified without them,
   three likelihood passes (slope, curvature); below SCREEN_LR it goes no further;
3. :func:`test` -- the likelihood-ratio test: the candidates identified together with the
   noise model, then each held at 0 with the others identified again; adopted where the
   ratio reaches chi2(1) 95 %;
4. :func:`estimates` -- the calibration's entries: adopted ones as identified, the others
   held at 0 with the log's estimate, interval and ratio in the note.

The tests use the baro's innovations against the INS alone, the reference left out: a GPS
altitude's own errors follow the flight (its filter's lag along climbs, multipath near the
ground) and would be taken for the baro's (on ArduPilot SITL logs, whose baro has no such
terms, four coefficients passed with the GPS in the test and the fused error doubled).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..core.physics import MIN_EXCITATION_M
from ..core.stats import CHI2_1_95
from . import params as T
from .identify import Problem, identify
from .intervals import Z95

#: a candidate whose score test (its likelihood ratio freed alone, a quadratic from three
#: likelihoods) stays below this goes no further
SCREEN_LR = 1.0
#: ParamEstimate.source of the coefficients not tested or not adopted
NOT_EXCITED = "default (not excited)"
NOT_ADOPTED = "default (not adopted)"


def tested_rows() -> list[str]:
    """The rows adopted by the likelihood-ratio test, in the table's order."""
    return [p.name for p in T.PARAMS if p.adopt == T.LIKELIHOOD_RATIO]


def candidates(free, regressors: dict | None, params, measured_height: bool) -> list[str]:
    """The rows of ``free`` the likelihood-ratio test takes on this log (see the module doc)."""
    regs = regressors or {}
    out = []
    for k in free:
        row = T.PARAM[k]
        if row.adopt != T.LIKELIHOOD_RATIO or row.term is None or not row.term.available(regs):
            continue
        if row.needs == T.MEASURED_HEIGHT and not measured_height:
            continue
        unit = np.asarray(row.term.offset(regs, replace(params, **{k: 1.0})), float)
        if float(np.std(unit)) * row.typical >= MIN_EXCITATION_M:
            out.append(k)
    return out


def _ins_only(prob: Problem) -> Problem:
    return Problem(prob.runs, None, prob.prior, prob.layout)


def screen(cal: T.Calibration, prob: Problem, cand) -> tuple[list, dict]:
    """(the candidates worth the likelihood-ratio test, {the others: (estimate, (lo95, hi95),
    False, ratio)}).  Each is freed alone at ``cal``'s model: the log-likelihood at 0 and at
    +-h (half a unit of its linear coordinate) gives its slope and curvature, the one-step
    estimate -g/H, its conditional 95 % interval and ratio g^2/(-H).  Three likelihood passes
    a candidate, where the full test takes an identification: on an hour's log whose baro has
    no such terms the full test of seven candidates took 0.5 s of a 3.7-s fuse."""
    ins = _ins_only(prob)
    l0 = ins.loglik(cal.params)
    keep, quiet = [], {}
    for k in cand:
        h = 0.5 / T.PARAM[k].u_per_unit
        lp = ins.loglik(replace(cal.params, **{k: h}))
        lm = ins.loglik(replace(cal.params, **{k: -h}))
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
        quiet[k] = (float(v), (float(v - Z95 * sd), float(v + Z95 * sd)), False, float(lr))
    return keep, quiet


def without_reference(free) -> list[str]:
    """``free`` less the reference's own rows (those it adds back where there is one)."""
    return [k for k in free if T.PARAM[k].in_config or T.PARAM[k].needs != T.REFERENCE]


def test(cal: T.Calibration, prob: Problem, free, cand, defaults) -> dict:
    """The likelihood-ratio test of each candidate against the model identified without them
    (``cal``, on ``prob``'s runs; the reference left out): the candidates identified together
    with the others, then each held at 0 with the others identified again.  Returns
    coefficient -> (estimate, (lo95, hi95) or None, adopted, likelihood ratio)."""
    allf = without_reference(free) + list(cand)
    ins = _ins_only(prob)

    def ident(start, names):
        return identify(ins.runs, start, names, layout=ins.layout, prior=ins.prior, refs=None,
                        defaults=defaults, starts=1)
    c1 = ident(cal.params, allf)
    out = {}
    for k in cand:
        e = c1.estimates.get(k)
        if e is None or c1.loglik is None:
            continue
        c0 = ident(replace(c1.params, **{k: 0.0}), [q for q in allf if q != k])
        lr = 2.0 * (c1.loglik - c0.loglik) if c0.loglik is not None else math.inf
        ok = e.source == T.IDENTIFIED and lr >= CHI2_1_95
        out[k] = (float(e.value), e.ci95, bool(ok), float(max(lr, 0.0)))
    return out


def estimates(cal: T.Calibration, verdict: dict, idle=(), veto: str = "") -> T.Calibration:
    """The calibration with its entries for the coefficients tested: adopted ones as
    identified (their estimate from the final identification), the others held at 0 with the
    log's estimate, interval and likelihood ratio in the note; ``idle`` (not excited) at 0.
    ``physics`` keeps the test's joint estimates and intervals of every coefficient tested
    (all of them free together: the interval of one includes what its trade with the others
    allows, where the final identification's is conditional on the ones not adopted being 0)."""
    new, zero = {}, {}
    for k in idle:
        new[k] = T.ParamEstimate(0.0, None, NOT_EXCITED, False,
                                 "the log does not excite it (its input is missing or too "
                                 "small to see): 0 is used")
    for k, (v, ci, ok, lr) in verdict.items():
        e = cal.estimates.get(k)
        if ok and e is not None:
            new[k] = replace(e, note=(e.note + "; " if e.note else "") +
                             f"adopted: likelihood ratio {lr:.1f} >= {CHI2_1_95}")
            continue
        zero[k] = 0.0
        why = (f"likelihood ratio {lr:.2f} >= {CHI2_1_95}, but {veto}" if veto and
               lr >= CHI2_1_95 else f"likelihood ratio {lr:.2f} < {CHI2_1_95}")
        new[k] = T.ParamEstimate(
            0.0, ci, NOT_ADOPTED, True,
            (f"the log's {v:.4g} (95 % {ci[0]:.4g}-{ci[1]:.4g}) " if ci else
             f"the log's {v:.4g} ") + f"is not adopted: {why}")
    return cal.with_(new, values=zero or None, physics=dict(verdict))
