"""``fit``: from a log, the parameters ``fuse`` needs (paper sec. 2.1).

``--method mle`` (the default; issue 12, benchmarks/fit_coverage.py):

    log --read_log--> FlightSeries --align--> AlignedInputs
        --fit_statespace.fit_state_space--> sigma2, beta, omega, baro white, scale, A, the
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

:func:`fit` is pure compute; :func:`run_fit` writes the TOML (atomically) and the plot.
Errors are :mod:`baroins_cli.errors` classes (InputError: exit 3).
"""
from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._version import __version__
from .align import AlignedInputs
from .config import defaults, dump_config
from .errors import ConfigError, InputError, UsageError

SEGMENTS = ("all", "flying", "stationary")
MIN_ALLAN_S = 8.0


@dataclass(frozen=True)
class AccelFit:
    """Accelerometer noise result.

    allan : AllanResult or None (not estimated: see ``reason``)
    segment_s : (start, end) on the log's clock of the stationary segment used, or None
    segment_source : "auto" (detected before take-off) | "given" (--stationary)
    reason : why it was not estimated ("" when it was)
    """

    allan: object | None
    segment_s: tuple | None
    segment_source: str
    reason: str = ""

    @property
    def psd_m2_per_s3(self) -> float | None:
        return None if self.allan is None else self.allan.psd_m2_per_s3

    def as_dict(self) -> dict:
        d = {"estimated": self.allan is not None, "segment_s": list(self.segment_s) if self.segment_s else None,
             "segment_source": self.segment_source, "reason": self.reason or None}
        a = self.allan
        if a is not None:
            d.update({
                "psd_m2_per_s3": a.psd_m2_per_s3, "psd_ci95": list(a.psd_ci),
                "white_noise_coeff_mps2_per_rthz": a.n_mps2_per_rthz,
                "adev_at_1s_mps2": a.adev_at_1s_mps2,
                "bias_instability_mps2": a.bias_instability_mps2,
                "bias_instability_tau_s": a.bias_instability_tau_s,
                "bias_instability_is_upper_bound": a.min_at_end,
                "bias_rw_psd_m2_per_s5": a.bias_rw_psd_m2_per_s5,
                "duration_s": a.duration_s, "dt_s": a.dt_s, "n_samples": a.n_samples,
            })
        return d


@dataclass
class FitRun:
    """Everything ``fit`` found (see module doc).

    model : core.gm_fit.ErrorModelFit (chosen fit, both orders, the other method, the ACF)
    accel : AccelFit
    errors : core.gm_fit.ErrorSeries
    inputs : AlignedInputs
    config : the full config used (load_config form)
    settings : method, both, segment, detrend, max_lag_s, first_order, start_s, end_s
    info : path, format, sources
    warnings : list of str
    notes : list of str
        The reader's, alignment's and error series' notes (also in warnings): details
        ``baroins fit`` shows with -v only.
    """

    model: object
    accel: AccelFit
    errors: object
    inputs: AlignedInputs
    config: dict
    settings: dict
    info: dict
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def fit(self):
        """The chosen GaussMarkovFit."""
        return self.model.chosen

    @property
    def other(self):
        return self.model.other

    def config_dict(self) -> dict:
        """The TOML sections for ``fuse``: DESIGN.md's keys from the fit, plus every key of the
        input config that differs from the defaults (so -c settings are carried over)."""
        f = self.fit
        base = defaults()
        und = set(undetermined_parameters(f))
        be_in = self.config["baro_error"]
        out = {
            "baro_error": {
                "sigma2_m2": float(f.sigma2_m2),
                "beta_per_s": float(be_in["beta_per_s"] if "beta_per_s" in und else f.beta_per_s),
                "omega_rad_per_s": float(be_in["omega_rad_per_s"] if "omega_rad_per_s" in und
                                         else f.omega_rad_per_s),
                "white_noise_std_m": float(f.white_noise_std_m if f.white_resolved
                                           else self.config["baro_error"]["white_noise_std_m"]),
            },
            "accelerometer": {"psd_m2_per_s3": float(self.accel.psd_m2_per_s3
                                                     if self.accel.psd_m2_per_s3 is not None
                                                     else self.config["accelerometer"]["psd_m2_per_s3"])},
            "filter": {"model": self.config["filter"]["model"],
                       "smooth": bool(self.config["filter"]["smooth"])},
        }
        for sec, body in self.config.items():
            for k, v in body.items():
                if sec in out and k in out[sec]:
                    continue
                if v != base.get(sec, {}).get(k) and v is not None:
                    out.setdefault(sec, {})[k] = copy.deepcopy(v)
        return out

    def header(self) -> str:
        """Comment header for the TOML: where the numbers came from, with their intervals."""
        f = self.fit
        ci = f.ci
        es = self.errors

        def iv(name, fmt="{:.4g}"):
            lo, hi = ci.get(name, (float("nan"), float("nan")))
            return "[" + ", ".join("?" if v is None or not math.isfinite(v) else fmt.format(v)
                                   for v in (lo, hi)) + "]"

        lines = [
            f"Written by baroins {__version__} fit from {self.info.get('path') or 'a log'}"
            f" ({self.info.get('format', '?')}).",
            f"Baro error = {self.info['sources'].get('baro', 'baro')} - "
            f"{self.info['sources'].get('ref', 'reference')}: {es.duration_s:.0f} s in "
            f"{len(es.segments())} segment(s) at {1 / es.dt_s:.3g} Hz, segment choice "
            f"'{self.settings['segment']}', datum offset {es.datum_offset_m:.3f} m removed"
            + (f", trend {es.trend_m_per_s:.3g} m/s removed" if self.settings["detrend"] else "") + ".",
            f"Method {f.method} ({'first' if f.order == 1 else 'second'}-order Gauss-Markov), "
            f"lags <= {self.model.max_lag_s:.0f} s; 95 % intervals:",
            f"  sigma2_m2 {f.sigma2_m2:.4g} {iv('sigma2_m2')}, beta_per_s {f.beta_per_s:.4g} "
            f"{iv('beta_per_s')}, omega_rad_per_s {f.omega_rad_per_s:.4g} {iv('omega_rad_per_s')},",
            (f"  white_noise_std_m {f.white_noise_std_m:.4g} {iv('white_noise_std_m')}." if f.white_resolved
             else f"  white_noise_std_m not resolved (fit {f.white_noise_std_m:.3g}, 95 % upper bound "
                  f"{f.ci['white_noise_std_m'][1]:.3g}): kept the input config's "
                  f"{self.config['baro_error']['white_noise_std_m']:.4g} m."),
            "First order (omega = 0): "
            + (f"AIC difference {self.model.delta_aic:.1f}" if math.isfinite(self.model.delta_aic)
               else f"omega interval {_ci_text(self.model.second.ci['omega_rad_per_s'])[8:]}")
            + (" -> fits as well." if self.model.first_order_fits_as_well else " -> worse."),
        ]
        o = self.other
        if o is not None:
            lines.append(f"Other method ({o.method}): sigma2 {o.sigma2_m2:.4g}, beta {o.beta_per_s:.4g}, "
                         f"omega {o.omega_rad_per_s:.4g}, white std {o.white_noise_std_m:.4g}.")
        a = self.accel
        if a.allan is not None:
            s0, s1 = a.segment_s
            lines.append(f"Accelerometer: Allan deviation of the vertical specific force over "
                         f"{s0:.1f}-{s1:.1f} s ({a.segment_source}): A = N^2 = {a.allan.psd_m2_per_s3:.4g} "
                         f"m^2/s^3 [{a.allan.psd_ci[0]:.3g}, {a.allan.psd_ci[1]:.3g}], bias instability "
                         f"{a.allan.bias_instability_mps2:.3g} m/s^2.")
        else:
            lines.append(f"Accelerometer PSD not estimated ({a.reason}); value from the input config.")
        for w in self.warnings:
            lines.append(f"Warning: {w}")
        return "\n".join(lines)

    def to_toml(self) -> str:
        f = self.fit
        und = set(undetermined_parameters(f))
        nd = "not determined by the fit (95 % interval unbounded or > 4 decades): from the input config"
        comments = {
            "baro_error.sigma2_m2": f"95 % CI [{f.ci['sigma2_m2'][0]:.4g}, {f.ci['sigma2_m2'][1]:.4g}]",
            "baro_error.beta_per_s": (nd if "beta_per_s" in und else
                                      f"95 % CI [{f.ci['beta_per_s'][0]:.4g}, {f.ci['beta_per_s'][1]:.4g}]"),
            "baro_error.omega_rad_per_s": nd if "omega_rad_per_s" in und else _ci_text(f.ci["omega_rad_per_s"]),
            "baro_error.white_noise_std_m": (_ci_text(f.ci["white_noise_std_m"]) if f.white_resolved
                                             else "not resolved by the fit: from the input config"),
            "accelerometer.psd_m2_per_s3": ("A from the Allan deviation at 1 s (white-noise line)"
                                            if self.accel.allan is not None else "not estimated: from the input config"),
        }
        return dump_config(self.config_dict(), comments=comments, header=self.header())

    def to_json(self) -> dict:
        es = self.errors
        m = self.model
        d = {
            "baroins_version": __version__,
            "input": dict(self.info),
            "settings": dict(self.settings),
            "error_series": {
                "n_samples": int(len(es.err_m)), "duration_s": es.duration_s, "dt_s": es.dt_s,
                "n_segments": len(es.segments()), "segments_s": [list(s) for s in es.segment_spans()],
                "datum_offset_m": es.datum_offset_m, "trend_m_per_s": es.trend_m_per_s,
                "std_m": float(np.std(es.err_m)) if len(es.err_m) else None,
            },
            "baro_error": m.chosen.as_dict(),
            "model_order": {
                "second": m.second.as_dict(), "first": m.first.as_dict(),
                "delta_aic_first_minus_second": m.delta_aic,
                "first_order_fits_as_well": m.first_order_fits_as_well,
            },
            "other_method": None if m.other is None else m.other.as_dict(),
            "accelerometer": self.accel.as_dict(),
            "config": self.config_dict(),
            "warnings": list(self.warnings),
            "notes": list(self.notes),
        }
        return _jsonable(d)


def _ci_text(ci) -> str:
    lo, hi = ci
    f = lambda v: "?" if v is None or not math.isfinite(v) else f"{v:.4g}"  # noqa: E731
    return f"95 % CI [{f(lo)}, {f(hi)}]"


from .jsonable import jsonable as _jsonable  # noqa: E402


# ----------------------------------------------------------------------------------------------
def _load(log, cfg: dict, start_s, end_s, input_format=None):
    """log (path, FlightSeries or AlignedInputs) -> (AlignedInputs, info)."""
    from .align import align
    from .series import FlightSeries

    if isinstance(log, AlignedInputs):
        ai = log
        info = {"path": None, "format": "arrays", "sources": dict(ai.sources)}
        return ai, info
    if isinstance(log, FlightSeries):
        fs = log
    else:
        from .io import read_log
        from .io.common import ReadOptions

        p = Path(log)
        if not p.exists():
            raise InputError(f"{p} does not exist; give the path of a flight log")
        fs = read_log(str(p), ReadOptions.from_config(cfg), fmt=input_format)
    ai = align(fs, cfg, need=("baro",), start_s=start_s, end_s=end_s)
    info = {"path": fs.path, "format": fs.format, "sources": dict(ai.sources),
            "damage": fs.damage.summary()}
    return ai, info


def _cfg(config, overrides) -> dict:
    from .config import resolve_config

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
    from .core.gm_fit import RecordTooShort, baro_error, fit_error_model, motion_mask

    ov = copy.deepcopy(overrides) if overrides else {}
    fo = ov.setdefault("fit", {})
    for k, v in (("method", method), ("segment", segment), ("first_order", first_order),
                 ("detrend", detrend), ("max_lag_s", max_lag_s)):
        if v is not None:
            fo[k] = v
    cfg = _cfg(config, ov)
    fc = cfg["fit"]
    if fc["method"] == "mle":
        return _fit_mle(log, cfg, start_s=start_s, end_s=end_s, both=both,
                        stationary_s=stationary_s, input_format=input_format)
    if fc["segment"] not in SEGMENTS:
        raise ConfigError(f"config key fit.segment is {fc['segment']!r}; use one of {', '.join(SEGMENTS)}")
    if fc["max_lag_s"] <= 0:
        raise ConfigError(f"config key fit.max_lag_s must be > 0, got {fc['max_lag_s']}")
    ai, info = _load(log, cfg, start_s, end_s, input_format)
    name = info.get("path") or "the log"
    if ai.t_ref_s is None or ai.alt_ref_m is None or len(ai.t_ref_s) < 2:
        raise InputError(f"{name} has no reference altitude (GPS, RTK, truth): fit needs one; "
                         f"use a log with a GPS 3D fix or simulator truth, or a CSV with ref_alt_m")
    if ai.t_baro_s is None or len(ai.t_baro_s) < 2:
        raise InputError(f"{name} has no barometer samples: fit needs a baro altitude or pressure")
    warnings = list(ai.notes)
    have_imu = ai.f_down_mps2 is not None and ai.t_s is not None and len(ai.t_s) > 8
    keep = None
    if fc["segment"] != "all":
        mm = motion_mask(ai.t_baro_s, ai.alt_baro_m, ai.t_s if have_imu else None,
                         ai.f_down_mps2 if have_imu else None, t_alt_s=ai.t_ref_s,
                         alt_m=ai.alt_ref_m)
        keep = mm.flying if fc["segment"] == "flying" else ~mm.flying
        if not have_imu:
            warnings.append("no specific force in the log: flying/stationary decided from the "
                            "altitude change alone")
        if not keep.any():
            raise InputError(f"no {fc['segment']} baro samples found in {name}; use "
                             f"--segment all (fit.segment = \"all\")")
    es = baro_error(ai.t_baro_s, ai.alt_baro_m, ai.t_ref_s, ai.alt_ref_m,
                    max_gap_s=float(cfg["filter"]["max_gap_s"]), detrend=bool(fc["detrend"]),
                    start_s=start_s, end_s=end_s, keep=keep)
    warnings += es.notes
    if len(es.err_m) == 0:
        raise InputError(f"{name}: no baro sample overlaps the reference altitude; check the "
                         f"log's time base (--start/--end) or input.ref_source")
    try:
        mf = fit_error_model(es.segments(), es.dt_s, method=fc["method"],
                             max_lag_s=float(fc["max_lag_s"]), first_order=bool(fc["first_order"]),
                             both=both)
    except RecordTooShort as e:
        raise InputError(f"{name} is too short to fit the baro error model: {e}; fit needs "
                         f"minutes of baro and reference together (ideally >= 20 correlation "
                         f"times)") from None
    warnings += mf.warnings

    accel = _allan(ai, have_imu, stationary_s)
    if accel.allan is None:
        warnings.append(f"accelerometer PSD not estimated: {accel.reason}")
    for k in undetermined_parameters(mf.chosen):
        if k != "sigma2_m2":
            warnings.append(f"{k} not determined by this record (95 % interval unbounded or over 4 "
                            f"decades): the written config keeps the input config's value")
    settings = {"method": fc["method"], "both": bool(both), "segment": fc["segment"],
                "detrend": bool(fc["detrend"]), "max_lag_s": float(fc["max_lag_s"]),
                "first_order": bool(fc["first_order"]), "start_s": start_s, "end_s": end_s,
                "stationary_s": list(stationary_s) if stationary_s else None}
    return FitRun(model=mf, accel=accel, errors=es, inputs=ai, config=cfg, settings=settings,
                  info=info, warnings=warnings, notes=list(ai.notes) + list(es.notes))


def _allan(ai, have_imu: bool, stationary_s) -> AccelFit:
    """The Allan deviation of the vertical specific force over a stationary segment (given, or
    detected before take-off)."""
    from .core.allan import allan_noise
    from .core.gm_fit import initial_stationary

    accel = AccelFit(None, None, "auto", "no specific force in the log")
    if have_imu:
        if stationary_s is not None:
            s0, s1 = float(stationary_s[0]), float(stationary_s[1])
            if not s1 > s0:
                raise UsageError(f"--stationary {s0}:{s1}: the end must be after the start")
            src = "given"
            seg = (s0, s1)
        else:
            src = "auto"
            seg = initial_stationary(ai.t_s, ai.f_down_mps2, ai.t_baro_s, ai.alt_baro_m,
                                     t_alt_s=ai.t_ref_s, alt_m=ai.alt_ref_m)
        if seg is None:
            accel = AccelFit(None, None, src, "no stationary period before take-off found; give "
                                              "one with --stationary START:END")
        else:
            m = (ai.t_s >= seg[0]) & (ai.t_s <= seg[1]) & np.isfinite(ai.f_down_mps2)
            y, t = ai.f_down_mps2[m], ai.t_s[m]
            dur = float(t[-1] - t[0]) if len(t) > 1 else 0.0
            if dur < MIN_ALLAN_S or len(y) < 16:
                accel = AccelFit(None, seg, src, f"stationary segment {seg[0]:.1f}-{seg[1]:.1f} s "
                                 f"holds {dur:.1f} s of IMU data, need >= {MIN_ALLAN_S:.0f} s; "
                                 f"give a longer one with --stationary START:END")
            else:
                dt = float(np.median(np.diff(t)))
                accel = AccelFit(allan_noise(y, dt), (float(t[0]), float(t[-1])), src)
    return accel


def undetermined_parameters(f) -> list[str]:
    """Names of sigma2/beta/omega whose 95 % interval is unbounded or spans > 4 decades.

    Such a value is an artefact of the optimiser's bounds, not an estimate: writing it into a
    config would make fuse trust a meaningless model.  (omega's interval may reach 0: that is
    the first-order model, a legitimate answer.)"""
    bad = []
    for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s"):
        if k == "omega_rad_per_s" and f.order == 1:
            continue
        lo, hi = f.ci.get(k, (math.nan, math.nan))
        lo = math.nan if lo is None else float(lo)
        hi = math.nan if hi is None else float(hi)
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= 0:
            bad.append(k)
        elif k != "omega_rad_per_s" and (lo <= 0 or hi / lo > 1e4):
            bad.append(k)
        elif k == "omega_rad_per_s" and lo > 0 and hi / lo > 1e4:
            bad.append(k)
    return bad


def run_fit(log_path, cfg: dict | None, out_toml=None, *, method: str | None = None, plot=None,
            start_s: float | None = None, end_s: float | None = None, both: bool = False,
            **kw) -> dict:
    """fit(), then write the TOML (atomically) and the plot when asked.

    Returns the JSON-able dict of ``baroins fit --json`` (with ``outputs``).
    Extra keyword arguments go to :func:`fit` (segment, first_order, detrend, max_lag_s,
    stationary_s, overrides).
    """
    from .io.atomic import write_text

    run = fit(log_path, cfg, method=method, start_s=start_s, end_s=end_s, both=both, **kw)
    if isinstance(run, StateSpaceFitRun):
        return _write_mle(run, out_toml, plot, log_path, cfg, start_s, end_s, kw)
    if "sigma2_m2" in undetermined_parameters(run.fit):
        name = log_path if isinstance(log_path, (str, os.PathLike)) else "the log"
        raise InputError(
            f"{name}: the baro error record is too short or too flat to determine the error "
            f"variance sigma2_m2 (its 95 % interval is unbounded or spans more than 4 decades; "
            f"{run.fit.duration_s:.0f} s of error); nothing written -- fit a longer flight with "
            f"altitude changes, or keep your config's values")
    d = run.to_json()
    outputs = {}
    if out_toml is not None:
        write_text(out_toml, run.to_toml())
        outputs["toml"] = str(out_toml)
    if plot is not None:
        from .report.plots_fit import plot_fit

        plot_fit(run, plot)
        outputs["plot"] = str(plot)
    d["outputs"] = outputs
    return d


def render_table(d: dict, verbose: bool = True) -> str:
    """People's view of the run_fit dict; ``verbose`` False leaves out the notes (d["notes"])
    among the warnings."""
    if d.get("method") == "mle":
        return render_table_mle(d, verbose)
    be = d["baro_error"]
    rows = [f"baro error model ({be['method']}, {'second' if be['order'] == 2 else 'first'} order) "
            f"from {d['error_series']['duration_s']:.0f} s of baro - reference "
            f"({d['error_series']['n_segments']} segment(s), {1 / d['error_series']['dt_s']:.3g} Hz, "
            f"datum offset {d['error_series']['datum_offset_m']:.2f} m)"]
    hdr = f"  {'parameter':<22}{'value':>12}{'95 % CI':>28}"
    rows.append(hdr)

    def fmt(v):
        return "?" if v is None else f"{v:.4g}"

    fits = [("", be)]
    if d.get("other_method"):
        fits.append((f" [{d['other_method']['method']}]", d["other_method"]))
    for tag, f in fits:
        for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m"):
            lo, hi = f["ci95"].get(k, [None, None])
            rows.append(f"  {k + tag:<22}{fmt(f[k]):>12}{'[' + fmt(lo) + ', ' + fmt(hi) + ']':>28}")
    mo = d["model_order"]
    da = mo["delta_aic_first_minus_second"]
    rows.append(f"  first order (omega = 0): "
                + (f"delta AIC {da:.1f}" if da is not None else "no AIC for a WLS fit, omega interval test")
                + f" -> {'fits as well' if mo['first_order_fits_as_well'] else 'worse'}")
    a = d["accelerometer"]
    if a["estimated"]:
        rows.append(f"accelerometer ({a['segment_source']} stationary segment "
                    f"{a['segment_s'][0]:.1f}-{a['segment_s'][1]:.1f} s, Allan deviation):")
        rows.append(f"  {'psd_m2_per_s3':<22}{a['psd_m2_per_s3']:>12.4g}"
                    f"{'[' + fmt(a['psd_ci95'][0]) + ', ' + fmt(a['psd_ci95'][1]) + ']':>28}")
        rows.append(f"  {'bias instability m/s2':<22}{a['bias_instability_mps2']:>12.4g}"
                    f"{('(upper bound)' if a['bias_instability_is_upper_bound'] else ''):>28}")
    else:
        rows.append(f"accelerometer: not estimated ({a['reason']})")
    return _with_warnings_and_outputs(rows, d, verbose)


# ---------------------------------------------------------------------------------------------
# --method mle: the state-space likelihood with the reference as a measurement (issue 12)

#: the parameters fit writes, in the order shown
SS_KEYS = ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m", "scale",
           "accel_psd_m2_per_s3", "ref_white_std_m", "ref_rw_psd_m2_per_s")
SS_UNITS = {"ref_white_std_m": "reference white noise std, m",
            "ref_rw_psd_m2_per_s": "reference datum random-walk PSD, m^2/s"}


@dataclass
class StateSpaceFitRun:
    """What ``fit --method mle`` found: the state-space fit (fit_statespace.StateSpaceFit),
    the Allan figure of a stationary segment beside it, and, with ``both``, the ACF fit."""

    ss: object
    accel: AccelFit
    inputs: AlignedInputs
    config: dict
    settings: dict
    info: dict
    other: object = None            # FitRun of the ACF method (both), or None
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def written(self) -> dict:
        """(section, key) -> value of the determined parameters (what the TOML carries)."""
        from .core.calibrate import CONFIG_KEY

        out = {}
        for k, e in self.ss.estimates.items():
            if k in CONFIG_KEY and e.determined and e.source == "identified":
                out[CONFIG_KEY[k]] = float(e.value)
        return out

    def config_dict(self) -> dict:
        """Determined parameters, the filter model, and every input-config key that differs
        from the defaults; undetermined parameters are left out (fuse's self-calibration, or
        its defaults, fills them)."""
        from .core.calibrate import CONFIG_KEY

        base = defaults()
        out = {"baro_error": {}, "accelerometer": {},
               "filter": {"model": self.config["filter"]["model"],
                          "smooth": bool(self.config["filter"]["smooth"])}}
        for (sec, key), v in self.written().items():
            out[sec][key] = v
        skip = {CONFIG_KEY[k] for k in self.ss.undetermined() if k in CONFIG_KEY}
        from .config import user_set
        given = user_set(self.config)
        for sec, body in self.config.items():
            for k, v in body.items():
                if sec in out and k in out[sec]:
                    continue
                if (sec, k) in skip and (sec, k) not in given:
                    continue
                if v != base.get(sec, {}).get(k) and v is not None:
                    out.setdefault(sec, {})[k] = copy.deepcopy(v)
        return {s: b for s, b in out.items() if b}

    def header(self) -> str:
        ss = self.ss
        lines = [f"Written by baroins {__version__} fit --method mle from "
                 f"{self.info.get('path') or 'a log'} ({self.info.get('format', '?')}).",
                 f"Innovation likelihood of the vertical channel (INS + baro"
                 + (" + reference as a measurement with its own noise" if ss.gate is not None
                    else ", no reference") + f"): {ss.duration_s:.0f} s, {ss.n_epochs} baro "
                 f"epochs at {ss.baro_rate_hz:.3g} Hz, {ss.n_ref} reference samples"
                 + (f" ({ss.gate.n_dropped} dropped by the quality gate)" if ss.gate else "") + ".",
                 "95 % intervals:"]
        for k in SS_KEYS:
            e = ss.estimates.get(k)
            if e is None:
                continue
            lines.append(f"  {k} {_est_text(e)}")
        sp = ss.white_split()
        if sp:
            lines.append(f"White noise of baro - reference {sp['difference_white_std_m']:.4g} m = "
                         f"baro {sp['baro_white_std_m']:.4g} m (+) reference "
                         f"{sp['ref_white_std_m']:.4g} m; the baro's own is written.")
        a = self.accel
        if a.allan is not None:
            lines.append(f"Allan figure (stationary {a.segment_s[0]:.1f}-{a.segment_s[1]:.1f} s, "
                         f"white-noise line, not written): A = {a.allan.psd_m2_per_s3:.4g} m^2/s^3.")
        und = [k for k in ss.undetermined() if k in SS_KEYS]
        if und:
            lines.append("Undetermined by this log, not written (fuse identifies them or uses its "
                         "defaults): " + ", ".join(und) + ".")
        for w in self.warnings:
            lines.append(f"Warning: {w}")
        return "\n".join(lines)

    def to_toml(self) -> str:
        from .core.calibrate import CONFIG_KEY

        comments = {}
        for k, e in self.ss.estimates.items():
            if k in CONFIG_KEY and e.ci95 is not None:
                sec, key = CONFIG_KEY[k]
                comments[f"{sec}.{key}"] = (f"95 % CI [{e.ci95[0]:.4g}, {e.ci95[1]:.4g}]"
                                            + (f" ({e.note})" if e.note else ""))
        if "accelerometer.psd_m2_per_s3" in comments:
            comments["accelerometer.psd_m2_per_s3"] += " effective PSD, innovation likelihood"
        return dump_config(self.config_dict(), comments=comments, header=self.header())

    def to_json(self) -> dict:
        from .core.calibrate import CONFIG_KEY

        ss = self.ss
        params = {}
        for k in SS_KEYS:
            e = ss.estimates.get(k)
            if e is None:
                continue
            params[k] = {"value": e.value, "ci95": list(e.ci95) if e.ci95 else None,
                         "source": e.source, "determined": bool(e.determined and e.source == "identified"),
                         "note": e.note or None,
                         "config_key": ".".join(CONFIG_KEY[k]) if k in CONFIG_KEY else None}
        be = {k: params[k]["value"] for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s",
                                              "white_noise_std_m") if k in params}
        be["method"] = "mle"
        be["ci95"] = {k: params[k]["ci95"] for k in be if k in params}
        g = ss.gate
        d = {
            "baroins_version": __version__,
            "input": dict(self.info),
            "settings": dict(self.settings),
            "method": "mle",
            "likelihood": {"loglik": ss.loglik, "n_epochs": ss.n_epochs, "n_ref": ss.n_ref,
                           "duration_s": ss.duration_s, "baro_rate_hz": ss.baro_rate_hz,
                           "ref_rate_hz": ss.ref_rate_hz, "bias_state": ss.with_bias,
                           "evaluations": ss.evaluations},
            "parameters": params,
            "baro_error": be,
            "undetermined": [k for k in ss.undetermined() if k in SS_KEYS],
            "white_split": ss.white_split(),
            "reference": None if g is None else {
                "n_samples": g.n_in, "n_used": len(g.t_s), "n_dropped_jump": g.n_dropped_jump,
                "n_dropped_invalid": g.n_dropped_invalid,
                "n_dropped_accuracy": g.n_dropped_accuracy,
                "reported_accuracy_median_m": g.std_median_m,
                "scale_bracket": list(ss.scale_bracket) if ss.scale_bracket else None},
            "accelerometer": {
                "psd_m2_per_s3": params.get("accel_psd_m2_per_s3", {}).get("value"),
                "source": "innovation likelihood (effective PSD of the logged samples)",
                "allan": self.accel.as_dict()},
            "other_method": None if self.other is None else self.other.fit.as_dict(),
            "config": self.config_dict(),
            "warnings": list(self.warnings),
            "notes": list(self.notes),
        }
        return _jsonable(d)


def _est_text(e) -> str:
    ci = "" if e.ci95 is None else f" [{e.ci95[0]:.4g}, {e.ci95[1]:.4g}]"
    if e.determined and e.source == "identified":
        return f"{e.value:.4g}{ci}" + (f" ({e.note})" if e.note else "")
    return f"undetermined{ci}" + (f": {e.note}" if e.note else "")


def _fit_mle(log, cfg, *, start_s, end_s, both, stationary_s, input_format) -> StateSpaceFitRun:
    from .fit_statespace import fit_state_space

    ai, info = _load(log, cfg, start_s, end_s, input_format)
    name = info.get("path") or "the log"
    if ai.t_baro_s is None or len(ai.t_baro_s) < 2:
        raise InputError(f"{name} has no barometer samples: fit needs a baro altitude or pressure")
    if ai.t_s is None or len(ai.t_s) < 2 or (ai.f_down_mps2 is None and ai.ins_alt_m is None):
        raise InputError(f"{name} has no inertial data: fit --method mle needs the IMU (or use "
                         f"--method acf, which needs only baro and a reference)")
    if ai.t_ref_s is None or ai.alt_ref_m is None or len(ai.t_ref_s) < 10:
        # DESIGN.md: the reference is needed by fit (fit_state_space could run without it, as
        # fuse's self-calibration does: that is where a log without one goes)
        raise InputError(f"{name} has no reference altitude (GPS, RTK, truth): fit needs one; "
                         f"use a log with a GPS 3D fix or simulator truth, or a CSV with "
                         f"ref_alt_m (without one, `baroins fuse` identifies the noise model "
                         f"from the INS and baro alone)")
    ss = fit_state_space(ai, cfg, start_s=start_s, end_s=end_s)
    warnings = list(ai.notes) + list(ss.warnings)
    und = [k for k in ss.undetermined() if k in SS_KEYS and not k.startswith("ref_")]
    if und:
        warnings.append(f"partial model: {', '.join(und)} not determined by this log "
                        f"({ss.duration_s:.0f} s); left out of the written config (fuse "
                        f"identifies them from its own log, or uses its defaults)")
    have_imu = ai.f_down_mps2 is not None and len(ai.t_s) > 8
    accel = _allan(ai, have_imu, stationary_s)
    other = None
    if both and ai.t_ref_s is not None:
        try:
            other = fit(log if not isinstance(log, AlignedInputs) else ai, cfg, method="acf",
                        start_s=start_s, end_s=end_s, input_format=input_format)
        except InputError as e:
            warnings.append(f"ACF fit not possible: {e}")
    settings = {"method": "mle", "both": bool(both), "start_s": start_s, "end_s": end_s,
                "stationary_s": list(stationary_s) if stationary_s else None}
    return StateSpaceFitRun(ss=ss, accel=accel, inputs=ai, config=cfg, settings=settings,
                            info=info, other=other, warnings=warnings, notes=list(ai.notes))


def render_table_mle(d: dict, verbose: bool = True) -> str:
    lk = d["likelihood"]
    rows = [f"noise model (mle: innovation likelihood, INS + baro"
            + (" + reference" if d["reference"] else ", no reference") + f") from "
            f"{lk['duration_s']:.0f} s, {lk['n_epochs']} baro epochs at {lk['baro_rate_hz']:.3g} Hz, "
            f"{lk['n_ref']} reference samples"
            + (f" ({d['reference']['n_dropped_jump']} jumps dropped"
               + (f", {d['reference']['n_dropped_accuracy']} by reported accuracy"
                  if d["reference"].get("reported_accuracy_median_m") else "") + ")"
               if d["reference"] else "")]
    rows.append(f"  {'parameter':<22}{'value':>12}{'95 % CI':>28}")

    def fmt(v):
        return "?" if v is None else f"{v:.4g}"

    for k, e in d["parameters"].items():
        ci = e["ci95"] or [None, None]
        val = fmt(e["value"]) if e["determined"] else "undetermined"
        rows.append(f"  {k:<22}{val:>12}{'[' + fmt(ci[0]) + ', ' + fmt(ci[1]) + ']':>28}")
    sp = d.get("white_split")
    if sp:
        rows.append(f"  white noise of baro - reference {sp['difference_white_std_m']:.4g} m = baro "
                    f"{sp['baro_white_std_m']:.4g} m (+) reference {sp['ref_white_std_m']:.4g} m")
    a = d["accelerometer"]["allan"]
    if a["estimated"]:
        rows.append(f"  Allan figure beside it (stationary {a['segment_s'][0]:.1f}-"
                    f"{a['segment_s'][1]:.1f} s): psd {a['psd_m2_per_s3']:.4g} m^2/s^3 (not written)")
    o = d.get("other_method")
    if o:
        rows.append(f"  [acf] sigma2 {fmt(o['sigma2_m2'])}, beta {fmt(o['beta_per_s'])}, omega "
                    f"{fmt(o['omega_rad_per_s'])}, white (baro - reference) {fmt(o['white_noise_std_m'])}")
    return _with_warnings_and_outputs(rows, d, verbose)


def _write_mle(run, out_toml, plot, log_path, cfg, start_s, end_s, kw) -> dict:
    """run_fit's writing for the state-space fit; the plot is the ACF method's figure of the
    same log (baro - reference and its autocorrelation), when the log allows one."""
    from .io.atomic import write_text

    outputs = {}
    if out_toml is not None:
        write_text(out_toml, run.to_toml())
        outputs["toml"] = str(out_toml)
    if plot is not None:
        acf_run = run.other
        if acf_run is None:
            try:
                acf_run = fit(log_path, cfg, method="acf", start_s=start_s, end_s=end_s,
                              input_format=kw.get("input_format"))
            except InputError as e:
                run.warnings.append(f"no plot: the ACF figure needs a reference ({e})")
        if acf_run is not None:
            from .report.plots_fit import plot_fit

            plot_fit(acf_run, plot)
            outputs["plot"] = str(plot)
    d = run.to_json()
    d["outputs"] = outputs
    return d


def _with_warnings_and_outputs(rows: list, d: dict, verbose: bool) -> str:
    """The table's last lines: the warnings (notes too when verbose) and the files written."""
    hide = set() if verbose else set(d.get("notes") or [])
    for w in d["warnings"]:
        if w not in hide:
            rows.append(f"warning: {w}")
    for k, v in d.get("outputs", {}).items():
        rows.append(f"wrote {k}: {v}")
    return "\n".join(rows)
