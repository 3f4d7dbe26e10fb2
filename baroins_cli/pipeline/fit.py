"""``fit``: from a log, the parameters ``fuse`` needs (paper sec. 2.1).

``--method mle`` (the default; docs/method.md, benchmarks/fit_coverage.py):

    log --read_log--> FlightSeries --align--> AlignedInputs
        --estimate.statespace.fit_state_space--> sigma2, beta, omega, baro white, scale, A, the
          reference's own noise: maximum likelihood of the vertical channel's innovations,
          the reference a measurement with its own noise (never interpolated), 95 % intervals,
          undetermined parameters marked and left out of the TOML (a partial model)
    IMU (stationary segment) --allan_noise--> the Allan figure, reported beside A

``--method acf`` (and the old error-series MLE it reports beside it with ``both``):

    AlignedInputs --baro_error--> ErrorSeries (baro - reference on the baro clock, datum
          removed, segments)
        --fit_error_model--> sigma2, beta, omega, white noise (ACF GLS fit and/or MLE) with CIs
    IMU (stationary segment) --allan_noise--> accelerometer PSD A, bias instability
        --> FitRun.config_dict() -> TOML (config.dump_config), JSON, table, plot

``--params ardupilot|px4`` (docs/firmware_params.md):

    run.physics (the baro physics coefficients the identification adopted) + run.firmware
    (report/firmware_params.firmware_info of the log read) --build_firmware_params-->
    the Mission Planner .param / QGroundControl .params file (atomically), ``physics`` and
    ``firmware_params`` in the JSON

:func:`fit` is pure compute; :func:`run_fit` writes the TOML (atomically) and the plot.
This module is the orchestration only: the numerics are core/'s (gm_fit, allan) and
estimate/statespace.py's, the results and their TOML, JSON and table report/fit_report.py's.
Errors are :mod:`baroins_cli.errors` classes (InputError: exit 3).
"""
from __future__ import annotations

import copy
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..align import AlignedInputs
from ..config import Config
from ..core.allan import accel_noise
from ..core.gm_fit import undetermined_parameters
from ..errors import InputError
from ..report.firmware_params import (FirmwareInfo, build_firmware_params, firmware_info,
                                      physics_json)
from ..report.fit_report import SS_KEYS, FitRun, StateSpaceFitRun
from ..report.fit_summary import AcfSettings, FitInput, MleSettings


def _load(log, cfg: Config, start_s, end_s, input_format=None):
    """log (path, FlightSeries or AlignedInputs) -> (AlignedInputs, FitInput, FirmwareInfo:
    what the log says about its firmware, for ``fit --params``)."""
    from ..align import align
    from ..series import FlightSeries

    if isinstance(log, AlignedInputs):
        ai = log
        return (ai, FitInput(path=None, format="arrays", sources=dict(ai.sources)),
                firmware_info(None, ai))
    if isinstance(log, FlightSeries):
        fs = log
    else:
        from ..io import read_log
        from ..io.common import ReadOptions

        p = Path(log)
        if not p.exists():
            raise InputError(f"{p} does not exist; give the path of a flight log")
        fs = read_log(str(p), ReadOptions.from_config(cfg), fmt=input_format)
    ai = align(fs, cfg, need=("baro",), start_s=start_s, end_s=end_s)
    return ai, FitInput(path=fs.path, format=fs.format, sources=dict(ai.sources),
                        damage=fs.damage.summary()), firmware_info(fs, ai)


def _with_firmware(run, fw: FirmwareInfo):
    """The run with ``run.firmware`` (report/firmware_params.FirmwareInfo) set: the firmware
    facts ``fit --params`` names its parameters by, and ``run.physics``: the baro physics
    coefficients (:func:`physics_coefficients`)."""
    run.firmware = fw
    run.physics, note = physics_coefficients(run.inputs, run.config)
    if note:
        run.warnings.append(note)
    return run


def physics_coefficients(ai: AlignedInputs, cfg: Config) -> tuple[dict, str]:
    """The baro physics coefficients of the log: key -> (value, (lo95, hi95), adopted).

    They are identified as fuse identifies them (estimate/physics.py: the same innovation
    likelihood as the noise model, the reference a measurement where the log has one), each
    with its 95 % interval, adopted where the likelihood-ratio test says so.  A coefficient
    whose input the log lacks (no thrust, no airspeed, no rangefinder) or does not excite is
    absent.  Returns ({...}, "") or ({}, a warning) when the identification cannot run."""
    from .fuse import fuse_aligned

    if ai.t_s is None or len(ai.t_s) < 2 or (ai.f_down_mps2 is None and ai.ins_alt_m is None):
        return {}, ""
    try:
        res = fuse_aligned(ai, cfg, model="paper+bias", smooth=False)
    except InputError as e:
        return {}, f"baro physics coefficients not identified: {e}"
    cal = res.calibration
    out = {}
    for k, (v, ci, adopted, _lr) in sorted((getattr(cal, "physics", None) or {}).items()):
        if ci is not None and all(np.isfinite(ci)):
            out[k] = (float(v), (float(ci[0]), float(ci[1])), bool(adopted))
    return out, ""


def _cfg(config, overrides) -> Config:
    from ..config import resolve_config

    return resolve_config(config, overrides)


def fit(log, config=None, *, method: str | None = None, start_s: float | None = None,
        end_s: float | None = None, segment: str | None = None, both: bool = False,
        first_order: bool | None = None, detrend: bool | None = None,
        max_lag_s: float | None = None, stationary_s: tuple | None = None,
        overrides: dict | None = None, input_format: str | None = None) -> FitRun:
    """Estimate the baro error model and the accelerometer noise from a log with a reference.

    Parameters
    ----------
    log : path, FlightSeries or AlignedInputs
    config : path, full config dict, or None (defaults)
    method : "acf" | "mle" (default: fit.method of the config)
    start_s, end_s : time window on the log's clock, s
    segment : "all" | "flying" | "stationary" (default: fit.segment)
    both : also run the other method (reported as ``FitRun.other``)
    first_order, detrend, max_lag_s : override fit.first_order, fit.detrend, fit.max_lag_s
    stationary_s : (start, end) of the stationary segment for the Allan deviation, s
        (default: detected before take-off)
    overrides : nested dict of further config overrides
    input_format : force the reader ("dataflash", "tlog", "ulog", "csv"); None: detect

    Returns
    -------
    FitRun

    Raises
    ------
    InputError (exit 3): no reference altitude, no baro, record too short, empty segment.
    ConfigError / UsageError (exit 2): bad options.
    """
    ov = copy.deepcopy(overrides) if overrides else {}
    fo = ov.setdefault("fit", {})
    for k, v in (("method", method), ("segment", segment), ("first_order", first_order),
                 ("detrend", detrend), ("max_lag_s", max_lag_s)):
        if v is not None:
            fo[k] = v
    cfg = _cfg(config, ov)
    fc = cfg.fit
    if fc.method == "mle":
        return _fit_mle(log, cfg, start_s=start_s, end_s=end_s, both=both,
                        stationary_s=stationary_s, input_format=input_format)
    return _fit_acf(log, cfg, start_s=start_s, end_s=end_s, both=both,
                    stationary_s=stationary_s, input_format=input_format)


def _fit_acf(log, cfg, *, start_s, end_s, both, stationary_s, input_format) -> FitRun:
    """``--method acf``: the baro error series against the reference, its autocorrelation's
    fit (and the error series' MLE with ``both``), the Allan figure."""
    from ..core.gm_fit import RecordTooShort, baro_error, fit_error_model, motion_mask

    fc = cfg.fit
    ai, info, fw = _load(log, cfg, start_s, end_s, input_format)
    name = info.path or "the log"
    _refuse_failed_reference(ai, name)
    if ai.t_ref_s is None or ai.alt_ref_m is None or len(ai.t_ref_s) < 2:
        raise InputError(f"{name} has no reference altitude (GPS, RTK, truth): fit needs one; "
                         f"use a log with a GPS 3D fix or simulator truth, or a CSV with ref_alt_m")
    used = ai.reference() if hasattr(ai, "reference") else None
    if used is not None:          # the samples the reference-quality gate kept
        ai = replace(ai, t_ref_s=used.t_s, alt_ref_m=used.alt_m, ref_std_m=used.std_m,
                     ref_kept=None)
    if ai.t_baro_s is None or len(ai.t_baro_s) < 2:
        raise InputError(f"{name} has no barometer samples: fit needs a baro altitude or pressure")
    warnings = list(ai.notes)
    have_imu = ai.f_down_mps2 is not None and ai.t_s is not None and len(ai.t_s) > 8
    keep = None
    if fc.segment != "all":
        mm = motion_mask(ai.t_baro_s, ai.alt_baro_m, ai.t_s if have_imu else None,
                         ai.f_down_mps2 if have_imu else None, t_alt_s=ai.t_ref_s,
                         alt_m=ai.alt_ref_m)
        keep = mm.flying if fc.segment == "flying" else ~mm.flying
        if not have_imu:
            warnings.append("no specific force in the log: flying/stationary decided from the "
                            "altitude change alone")
        if not keep.any():
            raise InputError(f"no {fc.segment} baro samples found in {name}; use "
                             f"--segment all (fit.segment = \"all\")")
    es = baro_error(ai.t_baro_s, ai.alt_baro_m, ai.t_ref_s, ai.alt_ref_m,
                    max_gap_s=float(cfg.filter.max_gap_s), detrend=bool(fc.detrend),
                    start_s=start_s, end_s=end_s, keep=keep)
    warnings += es.notes
    if len(es.err_m) == 0:
        raise InputError(f"{name}: no baro sample overlaps the reference altitude; check the "
                         f"log's time base (--start/--end) or input.ref_source")
    try:
        mf = fit_error_model(es.segments(), es.dt_s, method=fc.method,
                             max_lag_s=float(fc.max_lag_s), first_order=bool(fc.first_order),
                             both=both)
    except RecordTooShort as e:
        raise InputError(f"{name} is too short to fit the baro error model: {e}; fit needs "
                         f"minutes of baro and reference together (ideally >= 20 correlation "
                         f"times)") from None
    warnings += mf.warnings

    accel = accel_noise(ai, have_imu, stationary_s)
    if accel.allan is None:
        warnings.append(f"accelerometer PSD not estimated: {accel.reason}")
    for k in undetermined_parameters(mf.chosen):
        if k != "sigma2_m2":
            warnings.append(f"{k} not determined by this record (95 % interval unbounded or over 4 "
                            f"decades): the written config keeps the input config's value")
    settings = AcfSettings(method=fc.method, both=bool(both), segment=fc.segment,
                           detrend=bool(fc.detrend), max_lag_s=float(fc.max_lag_s),
                           first_order=bool(fc.first_order), start_s=start_s, end_s=end_s,
                           stationary_s=list(stationary_s) if stationary_s else None)
    return _with_firmware(FitRun(model=mf, accel=accel, errors=es, inputs=ai, config=cfg,
                                 settings=settings, info=info, warnings=warnings,
                                 notes=list(ai.notes) + list(es.notes)), fw)


def run_fit(log_path, cfg: dict | None, out_toml=None, *, method: str | None = None, plot=None,
            start_s: float | None = None, end_s: float | None = None, both: bool = False,
            params: str | None = None, params_out=None, **kw) -> dict:
    """fit(), then write the TOML (atomically) and the plot when asked, and with ``params``
    ("ardupilot" | "px4") the firmware parameter file ``params_out`` that compensates the
    adopted baro physics terms (report/firmware_params.py).

    Returns the JSON-able dict of ``baroins fit --json`` (with ``outputs``): the run's typed
    summary (report/fit_summary.py) as a document, plus ``physics`` (the coefficients, when
    the fit identified any) and ``firmware_params`` (with ``params``).
    Extra keyword arguments go to :func:`fit` (segment, first_order, detrend, max_lag_s,
    stationary_s, overrides).

    Raises InputError (exit 3) when terms were adopted but the log's firmware has no
    parameter for any of them, UsageError (exit 2) when ``params`` names the other firmware;
    both before any file is written.  No adopted term: no parameter file, and
    ``firmware_params.reason`` says so (exit 0).
    """
    run = fit(log_path, cfg, method=method, start_s=start_s, end_s=end_s, both=both, **kw)
    fp = _firmware_params(run, params) if params else None
    if fp is not None:
        run.warnings.extend(w for w in fp.warnings if w not in run.warnings)
    if isinstance(run, StateSpaceFitRun):
        d = _write_mle(run, out_toml, plot, log_path, cfg, start_s, end_s, kw)
    else:
        d = _write_acf(run, out_toml, plot, log_path)
    return _physics_sections(d, run, fp, params_out)


def _physics(run) -> dict:
    """The baro physics coefficients the fit identified (``run.physics``: key ->
    (value, (lo95, hi95), adopted), report/firmware_params.COEFF_KEYS), or {}."""
    return dict(getattr(run, "physics", None) or {})


def _firmware_params(run, target: str):
    fw = getattr(run, "firmware", None) or FirmwareInfo()
    return build_firmware_params(_physics(run), fw, target)


def _physics_sections(d: dict, run, fp, params_out) -> dict:
    """``physics`` and ``firmware_params`` of the document; the parameter file written
    (atomically) when there is one."""
    phys = _physics(run)
    if phys:
        d["physics"] = physics_json(phys)
    if fp is not None:
        d["firmware_params"] = fp.to_dict()
        if fp.text and params_out is not None:
            from ..io.atomic import write_text

            write_text(params_out, fp.text)
            d.setdefault("outputs", {})["params"] = str(params_out)
    return d


def _write_acf(run, out_toml, plot, log_path) -> dict:
    """run_fit's writing for the ACF method: the TOML and the plot."""
    if "sigma2_m2" in undetermined_parameters(run.fit):
        name = log_path if isinstance(log_path, (str, os.PathLike)) else "the log"
        raise InputError(
            f"{name}: the baro error record is too short or too flat to determine the error "
            f"variance sigma2_m2 (its 95 % interval is unbounded or spans more than 4 decades; "
            f"{run.fit.duration_s:.0f} s of error); nothing written -- fit a longer flight with "
            f"altitude changes, or keep your config's values")
    summary, outputs = _write_toml(run, out_toml)
    if plot is not None:
        from ..report.plots_fit import plot_fit

        plot_fit(run, plot)
        outputs["plot"] = str(plot)
    return replace(summary, outputs=outputs).to_dict()


def _write_toml(run, out_toml):
    """The run's summary, and fit.toml written from it (atomically) when out_toml is given:
    (summary, outputs so far)."""
    from ..io.atomic import write_text

    summary = run.summary()
    outputs = {}
    if out_toml is not None:
        write_text(out_toml, run.to_toml(summary))
        outputs["toml"] = str(out_toml)
    return summary, outputs


def _refuse_failed_reference(ai, name: str) -> None:
    """InputError (exit 3) when the log's reference failed the quality gate (align's
    ``ref_verdict``): fit needs a reference it can trust."""
    verdict = getattr(ai, "ref_verdict", None)
    if verdict:
        src = (ai.sources or {}).get("ref", "its reference")
        raise InputError(f"{name}: the reference {src} cannot be used: {verdict}; fit needs a "
                         f"trustworthy reference altitude (choose another with [input] "
                         f"ref_source, see baroins inspect)")


def _fit_mle(log, cfg, *, start_s, end_s, both, stationary_s, input_format) -> StateSpaceFitRun:
    from ..estimate.statespace import fit_state_space
    from .settings import fit_settings

    ai, info, fw = _load(log, cfg, start_s, end_s, input_format)
    name = info.path or "the log"
    if ai.t_baro_s is None or len(ai.t_baro_s) < 2:
        raise InputError(f"{name} has no barometer samples: fit needs a baro altitude or pressure")
    if ai.t_s is None or len(ai.t_s) < 2 or (ai.f_down_mps2 is None and ai.ins_alt_m is None):
        raise InputError(f"{name} has no inertial data: fit --method mle needs the IMU (or use "
                         f"--method acf, which needs only baro and a reference)")
    _refuse_failed_reference(ai, name)
    if ai.t_ref_s is None or ai.alt_ref_m is None or len(ai.t_ref_s) < 10:
        # docs/design.md: the reference is needed by fit (fit_state_space could run without it, as
        # fuse's self-calibration does: that is where a log without one goes)
        raise InputError(f"{name} has no reference altitude (GPS, RTK, truth): fit needs one; "
                         f"use a log with a GPS 3D fix or simulator truth, or a CSV with "
                         f"ref_alt_m (without one, `baroins fuse` identifies the noise model "
                         f"from the INS and baro alone)")
    ss = fit_state_space(ai, fit_settings(cfg), start_s=start_s, end_s=end_s)
    warnings = list(ai.notes) + list(ss.warnings)
    und = [k for k in ss.undetermined() if k in SS_KEYS and not k.startswith("ref_")]
    if und:
        warnings.append(f"partial model: {', '.join(und)} not determined by this log "
                        f"({ss.likelihood.duration_s:.0f} s); left out of the written config (fuse "
                        f"identifies them from its own log, or uses its defaults)")
    have_imu = ai.f_down_mps2 is not None and len(ai.t_s) > 8
    accel = accel_noise(ai, have_imu, stationary_s)
    other = None
    if both and ai.t_ref_s is not None:
        try:
            other = fit(log if not isinstance(log, AlignedInputs) else ai, cfg, method="acf",
                        start_s=start_s, end_s=end_s, input_format=input_format)
        except InputError as e:
            warnings.append(f"ACF fit not possible: {e}")
    settings = MleSettings(method="mle", both=bool(both), start_s=start_s, end_s=end_s,
                           stationary_s=list(stationary_s) if stationary_s else None)
    return _with_firmware(StateSpaceFitRun(ss=ss, accel=accel, inputs=ai, config=cfg,
                                           settings=settings, info=info, other=other,
                                           warnings=warnings, notes=list(ai.notes)), fw)


def _write_mle(run, out_toml, plot, log_path, cfg, start_s, end_s, kw) -> dict:
    """run_fit's writing for the state-space fit; the plot is the ACF method's figure of the
    same log (baro - reference and its autocorrelation), when the log allows one."""
    _, outputs = _write_toml(run, out_toml)
    if plot is not None:
        acf_run = run.other
        if acf_run is None:
            try:
                acf_run = fit(log_path, cfg, method="acf", start_s=start_s, end_s=end_s,
                              input_format=kw.get("input_format"))
            except InputError as e:
                run.warnings.append(f"no plot: the ACF figure needs a reference ({e})")
        if acf_run is not None:
            from ..report.plots_fit import plot_fit

            plot_fit(acf_run, plot)
            outputs["plot"] = str(plot)
    # the summary again: the plot's failure is one of its warnings
    return replace(run.summary(), outputs=outputs).to_dict()
