"""fit's results and everything written from them: the typed summary (``summary()``,
report/fit_summary.py: the ``--json`` document, ``to_json()`` its dict), the TOML for
``fuse`` (``to_toml``, from the summary's attributes) and the table people read
(``render_table``).

``FitRun`` is the ACF method's result, ``StateSpaceFitRun`` the state-space (mle) one;
pipeline/fit.py builds them, core/ computes what they hold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from .._version import __version__
from ..config import Config, dump_config, non_default
from ..core.allan import AccelFit
from ..core.gm_fit import undetermined_parameters
from .fit_summary import (AccelInfo, AcfSettings, ErrorSeriesInfo, FitInput, FitParam,
                          FitSummary, GaussMarkovInfo, Likelihood, MleAccel, MleBaroError,
                          MleFitSummary, MleSettings, ModelOrder, ReferenceGate,
                          fit_summary_from_json)

if TYPE_CHECKING:
    from ..align import AlignedInputs


@dataclass
class FitRun:
    """Everything ``fit`` found (see module doc).

    model : core.gm_fit.ErrorModelFit (chosen fit, both orders, the other method, the ACF)
    accel : AccelFit
    errors : core.gm_fit.ErrorSeries
    inputs : AlignedInputs
    config : the full config used (load_config form)
    settings : AcfSettings (method, both, segment, detrend, max_lag_s, first_order, ...)
    info : FitInput (path, format, sources, damage)
    warnings : list of str
    notes : list of str
        The reader's, alignment's and error series' notes (also in warnings): details
        ``baroins fit`` shows with -v only.
    """

    model: object
    accel: AccelFit
    errors: object
    inputs: AlignedInputs
    config: Config
    settings: AcfSettings
    info: FitInput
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
        """The TOML sections for ``fuse``: docs/design.md's keys from the fit, plus every key of the
        input config that differs from the defaults (so -c settings are carried over)."""
        f = self.fit
        und = set(undetermined_parameters(f))
        be_in = self.config.baro_error
        out = {
            "baro_error": {
                "sigma2_m2": float(f.sigma2_m2),
                "beta_per_s": float(be_in.beta_per_s if "beta_per_s" in und else f.beta_per_s),
                "omega_rad_per_s": float(be_in.omega_rad_per_s if "omega_rad_per_s" in und
                                         else f.omega_rad_per_s),
                "white_noise_std_m": float(f.white_noise_std_m if f.white_resolved
                                           else be_in.white_noise_std_m),
            },
            "accelerometer": {"psd_m2_per_s3": float(self.accel.psd_m2_per_s3
                                                     if self.accel.psd_m2_per_s3 is not None
                                                     else self.config.accelerometer.psd_m2_per_s3)},
            "filter": {"model": self.config.filter.model,
                       "smooth": bool(self.config.filter.smooth)},
        }
        for sec, k, v in non_default(self.config):
            if not (sec in out and k in out[sec]):
                out.setdefault(sec, {})[k] = v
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
            f"Written by baroins {__version__} fit from {self.info.path or 'a log'}"
            f" ({self.info.format or '?'}).",
            f"Baro error = {self.info.sources.get('baro', 'baro')} - "
            f"{self.info.sources.get('ref', 'reference')}: {es.duration_s:.0f} s in "
            f"{len(es.segments())} segment(s) at {1 / es.dt_s:.3g} Hz, segment choice "
            f"'{self.settings.segment}', datum offset {es.datum_offset_m:.3f} m removed"
            + (f", trend {es.trend_m_per_s:.3g} m/s removed" if self.settings.detrend else "") + ".",
            f"Method {f.method} ({'first' if f.order == 1 else 'second'}-order Gauss-Markov), "
            f"lags <= {self.model.max_lag_s:.0f} s; 95 % intervals:",
            f"  sigma2_m2 {f.sigma2_m2:.4g} {iv('sigma2_m2')}, beta_per_s {f.beta_per_s:.4g} "
            f"{iv('beta_per_s')}, omega_rad_per_s {f.omega_rad_per_s:.4g} {iv('omega_rad_per_s')},",
            (f"  white_noise_std_m {f.white_noise_std_m:.4g} {iv('white_noise_std_m')}." if f.white_resolved
             else f"  white_noise_std_m not resolved (fit {f.white_noise_std_m:.3g}, 95 % upper bound "
                  f"{f.ci['white_noise_std_m'][1]:.3g}): kept the input config's "
                  f"{self.config.baro_error.white_noise_std_m:.4g} m."),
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

    def summary(self) -> FitSummary:
        """The typed ``--json`` document (report/fit_summary.py)."""
        m = self.model
        return FitSummary(
            baroins_version=__version__, input=self.info, settings=self.settings,
            error_series=ErrorSeriesInfo.of(self.errors), baro_error=GaussMarkovInfo.of(m.chosen),
            model_order=ModelOrder(second=GaussMarkovInfo.of(m.second),
                                   first=GaussMarkovInfo.of(m.first),
                                   delta_aic_first_minus_second=m.delta_aic,
                                   first_order_fits_as_well=m.first_order_fits_as_well),
            other_method=None if m.other is None else GaussMarkovInfo.of(m.other),
            accelerometer=AccelInfo.of(self.accel), config=self.config_dict(),
            warnings=list(self.warnings), notes=list(self.notes))

    def to_toml(self, summary: FitSummary | None = None) -> str:
        """fit.toml: the summary's config with each value's interval (or origin) beside it."""
        s = summary or self.summary()
        be = s.baro_error
        und = set(undetermined_parameters(self.fit))
        nd = "not determined by the fit (95 % interval unbounded or > 4 decades): from the input config"
        comments = {
            "baro_error.sigma2_m2": f"95 % CI [{be.ci95['sigma2_m2'][0]:.4g}, {be.ci95['sigma2_m2'][1]:.4g}]",
            "baro_error.beta_per_s": (nd if "beta_per_s" in und else
                                      f"95 % CI [{be.ci95['beta_per_s'][0]:.4g}, {be.ci95['beta_per_s'][1]:.4g}]"),
            "baro_error.omega_rad_per_s": nd if "omega_rad_per_s" in und else _ci_text(be.ci95["omega_rad_per_s"]),
            "baro_error.white_noise_std_m": (_ci_text(be.ci95["white_noise_std_m"]) if be.white_resolved
                                             else "not resolved by the fit: from the input config"),
            "accelerometer.psd_m2_per_s3": ("A from the Allan deviation at 1 s (white-noise line)"
                                            if s.accelerometer.estimated else "not estimated: from the input config"),
        }
        return dump_config(s.config, comments=comments, header=self.header())

    def to_json(self) -> dict:
        """``baroins fit --json``'s document (without ``outputs``)."""
        return self.summary().to_dict()


def _ci_text(ci) -> str:
    lo, hi = ci
    f = lambda v: "?" if v is None or not math.isfinite(v) else f"{v:.4g}"  # noqa: E731
    return f"95 % CI [{f(lo)}, {f(hi)}]"


def render_table(d: dict, verbose: bool = True) -> str:
    """People's view of the run_fit dict, read through its typed summary (fit_summary);
    ``verbose`` False leaves out the notes among the warnings."""
    s = fit_summary_from_json(d)
    if isinstance(s, MleFitSummary):
        return render_table_mle(s, verbose)
    be, es = s.baro_error, s.error_series
    rows = [f"baro error model ({be.method}, {'second' if be.order == 2 else 'first'} order) "
            f"from {es.duration_s:.0f} s of baro - reference "
            f"({es.n_segments} segment(s), {1 / es.dt_s:.3g} Hz, "
            f"datum offset {es.datum_offset_m:.2f} m)"]
    hdr = f"  {'parameter':<22}{'value':>12}{'95 % CI':>28}"
    rows.append(hdr)
    fits = [("", be)]
    if s.other_method:
        fits.append((f" [{s.other_method.method}]", s.other_method))
    for tag, f in fits:
        for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m"):
            lo, hi = f.ci95.get(k, [None, None])
            rows.append(f"  {k + tag:<22}{_fmt(getattr(f, k)):>12}"
                        f"{'[' + _fmt(lo) + ', ' + _fmt(hi) + ']':>28}")
    mo = s.model_order
    da = mo.delta_aic_first_minus_second
    rows.append(f"  first order (omega = 0): "
                + (f"delta AIC {da:.1f}" if da is not None else "no AIC for a WLS fit, omega interval test")
                + f" -> {'fits as well' if mo.first_order_fits_as_well else 'worse'}")
    a = s.accelerometer
    if a.estimated:
        rows.append(f"accelerometer ({a.segment_source} stationary segment "
                    f"{a.segment_s[0]:.1f}-{a.segment_s[1]:.1f} s, Allan deviation):")
        n = a.noise
        rows.append(f"  {'psd_m2_per_s3':<22}{n.psd_m2_per_s3:>12.4g}"
                    f"{'[' + _fmt(n.psd_ci95[0]) + ', ' + _fmt(n.psd_ci95[1]) + ']':>28}")
        rows.append(f"  {'bias instability m/s2':<22}{n.bias_instability_mps2:>12.4g}"
                    f"{('(upper bound)' if n.bias_instability_is_upper_bound else ''):>28}")
    else:
        rows.append(f"accelerometer: not estimated ({a.reason})")
    return _with_warnings_and_outputs(rows, s, verbose)


def _fmt(v) -> str:
    return "?" if v is None else f"{v:.4g}"


# ---------------------------------------------------------------------------------------------
# --method mle: the state-space likelihood with the reference as a measurement (docs/method.md)

#: the parameters fit writes, in the order shown
SS_KEYS = ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m", "scale",
           "accel_psd_m2_per_s3", "ref_white_std_m", "ref_rw_psd_m2_per_s")
SS_UNITS = {"ref_white_std_m": "reference white noise std, m",
            "ref_rw_psd_m2_per_s": "reference datum random-walk PSD, m^2/s"}


@dataclass
class StateSpaceFitRun:
    """What ``fit --method mle`` found: the state-space fit (estimate/statespace.StateSpaceFit),
    the Allan figure of a stationary segment beside it, and, with ``both``, the ACF fit."""

    ss: object
    accel: AccelFit
    inputs: AlignedInputs
    config: Config
    settings: MleSettings
    info: FitInput
    other: object = None            # FitRun of the ACF method (both), or None
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def written(self) -> dict:
        """(section, key) -> value of the determined parameters (what the TOML carries)."""
        from ..estimate.params import CONFIG_KEY

        out = {}
        for k, e in self.ss.estimates.items():
            if k in CONFIG_KEY and e.determined and e.source == "identified":
                out[CONFIG_KEY[k]] = float(e.value)
        return out

    def config_dict(self) -> dict:
        """Determined parameters, the filter model, and every input-config key that differs
        from the defaults; undetermined parameters are left out (fuse's self-calibration, or
        its defaults, fills them)."""
        from ..estimate.params import CONFIG_KEY

        out = {"baro_error": {}, "accelerometer": {},
               "filter": {"model": self.config.filter.model,
                          "smooth": bool(self.config.filter.smooth)}}
        for (sec, key), v in self.written().items():
            out[sec][key] = v
        skip = {CONFIG_KEY[k] for k in self.ss.undetermined() if k in CONFIG_KEY}
        given = self.config.user_set
        for sec, k, v in non_default(self.config):
            if not (sec in out and k in out[sec]) and ((sec, k) not in skip or (sec, k) in given):
                out.setdefault(sec, {})[k] = v
        return {s: b for s, b in out.items() if b}

    def header(self) -> str:
        ss = self.ss
        lk = ss.likelihood
        lines = [f"Written by baroins {__version__} fit --method mle from "
                 f"{self.info.path or 'a log'} ({self.info.format or '?'}).",
                 f"Innovation likelihood of the vertical channel (INS + baro"
                 + (" + reference as a measurement with its own noise" if ss.gate is not None
                    else ", no reference") + f"): {lk.duration_s:.0f} s, {lk.n_epochs} baro "
                 f"epochs at {lk.baro_rate_hz:.3g} Hz, {lk.n_ref} reference samples"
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

    def summary(self) -> MleFitSummary:
        """The typed ``--json`` document (report/fit_summary.py)."""
        from ..estimate.params import CONFIG_KEY

        ss = self.ss
        params = {}
        for k in SS_KEYS:
            e = ss.estimates.get(k)
            if e is None:
                continue
            params[k] = FitParam(value=e.value, ci95=list(e.ci95) if e.ci95 else None,
                                 source=e.source,
                                 determined=bool(e.determined and e.source == "identified"),
                                 note=e.note or None,
                                 config_key=".".join(CONFIG_KEY[k]) if k in CONFIG_KEY else None)
        baro = [k for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m")
                if k in params]
        g = ss.gate
        psd = params.get("accel_psd_m2_per_s3")
        return MleFitSummary(
            baroins_version=__version__, input=self.info, settings=self.settings, method="mle",
            likelihood=Likelihood.of(ss.likelihood),
            parameters=params,
            baro_error=MleBaroError(**{k: params[k].value for k in baro},
                                    ci95={k: params[k].ci95 for k in baro}),
            undetermined=[k for k in ss.undetermined() if k in SS_KEYS],
            white_split=ss.white_split(),
            reference=None if g is None else ReferenceGate(
                n_samples=g.n_in, n_used=len(g.t_s), n_dropped_jump=g.n_dropped_jump,
                n_dropped_invalid=g.n_dropped_invalid, n_dropped_accuracy=g.n_dropped_accuracy,
                reported_accuracy_median_m=g.std_median_m,
                scale_bracket=list(ss.scale_bracket) if ss.scale_bracket else None),
            accelerometer=MleAccel(
                psd_m2_per_s3=None if psd is None else psd.value,
                source="innovation likelihood (effective PSD of the logged samples)",
                allan=AccelInfo.of(self.accel)),
            other_method=None if self.other is None else GaussMarkovInfo.of(self.other.fit),
            config=self.config_dict(), warnings=list(self.warnings), notes=list(self.notes))

    def to_toml(self, summary: MleFitSummary | None = None) -> str:
        """fit.toml: the summary's config with each written value's interval beside it (every
        estimate's: the bias PSD, which the document's parameters leave out, too)."""
        from ..estimate.params import CONFIG_KEY

        s = summary or self.summary()
        comments = {}
        for k, e in self.ss.estimates.items():
            if k in CONFIG_KEY and e.ci95 is not None:
                sec, key = CONFIG_KEY[k]
                comments[f"{sec}.{key}"] = (f"95 % CI [{e.ci95[0]:.4g}, {e.ci95[1]:.4g}]"
                                            + (f" ({e.note})" if e.note else ""))
        if "accelerometer.psd_m2_per_s3" in comments:
            comments["accelerometer.psd_m2_per_s3"] += " effective PSD, innovation likelihood"
        return dump_config(s.config, comments=comments, header=self.header())

    def to_json(self) -> dict:
        """``baroins fit --json``'s document (without ``outputs``)."""
        return self.summary().to_dict()


def _est_text(e) -> str:
    ci = "" if e.ci95 is None else f" [{e.ci95[0]:.4g}, {e.ci95[1]:.4g}]"
    if e.determined and e.source == "identified":
        return f"{e.value:.4g}{ci}" + (f" ({e.note})" if e.note else "")
    return f"undetermined{ci}" + (f": {e.note}" if e.note else "")


def render_table_mle(s: MleFitSummary, verbose: bool = True) -> str:
    lk, g = s.likelihood, s.reference
    rows = [f"noise model (mle: innovation likelihood, INS + baro"
            + (" + reference" if g else ", no reference") + f") from "
            f"{lk.duration_s:.0f} s, {lk.n_epochs} baro epochs at {lk.baro_rate_hz:.3g} Hz, "
            f"{lk.n_ref} reference samples"
            + (f" ({g.n_dropped_jump} jumps dropped"
               + (f", {g.n_dropped_accuracy} by reported accuracy"
                  if g.reported_accuracy_median_m else "") + ")"
               if g else "")]
    rows.append(f"  {'parameter':<22}{'value':>12}{'95 % CI':>28}")
    for k, e in s.parameters.items():
        ci = e.ci95 or [None, None]
        val = _fmt(e.value) if e.determined else "undetermined"
        rows.append(f"  {k:<22}{val:>12}{'[' + _fmt(ci[0]) + ', ' + _fmt(ci[1]) + ']':>28}")
    sp = s.white_split
    if sp:
        rows.append(f"  white noise of baro - reference {sp['difference_white_std_m']:.4g} m = baro "
                    f"{sp['baro_white_std_m']:.4g} m (+) reference {sp['ref_white_std_m']:.4g} m")
    a = s.accelerometer.allan
    if a.estimated:
        rows.append(f"  Allan figure beside it (stationary {a.segment_s[0]:.1f}-"
                    f"{a.segment_s[1]:.1f} s): psd {a.noise.psd_m2_per_s3:.4g} m^2/s^3 (not written)")
    o = s.other_method
    if o:
        rows.append(f"  [acf] sigma2 {_fmt(o.sigma2_m2)}, beta {_fmt(o.beta_per_s)}, omega "
                    f"{_fmt(o.omega_rad_per_s)}, white (baro - reference) {_fmt(o.white_noise_std_m)}")
    return _with_warnings_and_outputs(rows, s, verbose)


def _with_warnings_and_outputs(rows: list, s, verbose: bool) -> str:
    """The table's last lines: the warnings (notes too when verbose) and the files written."""
    hide = set() if verbose else set(s.notes or [])
    for w in s.warnings:
        if w not in hide:
            rows.append(f"warning: {w}")
    for k, v in (s.outputs if isinstance(s.outputs, dict) else {}).items():
        rows.append(f"wrote {k}: {v}")
    return "\n".join(rows)
