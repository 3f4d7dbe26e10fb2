"""fit's result as typed objects: one frozen dataclass a ``baroins fit --json`` section, one
field a key, in the document's key order (report/sections.py).

``FitSummary`` is the ACF method's document, ``MleFitSummary`` the state-space (mle) one;
report/fit_report.py's ``FitRun.summary()`` / ``StateSpaceFitRun.summary()`` build them,
``to_dict()`` is the JSON (``outputs``, the files written, is set by pipeline/fit.run_fit),
:func:`fit_summary_from_json` reads one back (batch does, for its rows).  The sections hold
the values as computed (an unbounded interval is inf, which the TOML comments print);
``to_dict()`` gives their plain-JSON form (NaN and inf as null).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import ClassVar

from ..estimate.params import Likelihood as _LikelihoodFigures
from ..jsonable import jsonable
from .sections import ABSENT, CalibratedParam, _Section


@dataclass(frozen=True, eq=False)
class Likelihood(_Section, _LikelihoodFigures):
    """``likelihood``: the innovation likelihood's figures (their fields:
    estimate/params.Likelihood's)."""

    @classmethod
    def of(cls, lk) -> "Likelihood":
        """The section of the state-space fit's figures."""
        return cls(**asdict(lk))


@dataclass(frozen=True, eq=False)
class FitInput(_Section):
    """``input``: the log read (path, reader, which streams, damage)."""

    path: str | None
    format: str | None
    sources: dict
    damage: str = ABSENT          # absent for AlignedInputs given directly


@dataclass(frozen=True, eq=False)
class AcfSettings(_Section):
    """``settings`` of ``--method acf``: the options the fit ran with."""

    method: str
    both: bool
    segment: str
    detrend: bool
    max_lag_s: float
    first_order: bool
    start_s: float | None
    end_s: float | None
    stationary_s: list | None


@dataclass(frozen=True, eq=False)
class MleSettings(_Section):
    """``settings`` of ``--method mle``."""

    method: str
    both: bool
    start_s: float | None
    end_s: float | None
    stationary_s: list | None


@dataclass(frozen=True, eq=False)
class ErrorSeriesInfo(_Section):
    """``error_series``: baro - reference on the baro clock (core.gm_fit.ErrorSeries)."""

    n_samples: int
    duration_s: float
    dt_s: float
    n_segments: int
    segments_s: list
    datum_offset_m: float
    trend_m_per_s: float
    std_m: float | None

    @classmethod
    def of(cls, es) -> "ErrorSeriesInfo":
        import numpy as np

        return cls(n_samples=int(len(es.err_m)), duration_s=es.duration_s, dt_s=es.dt_s,
                   n_segments=len(es.segments()),
                   segments_s=[list(s) for s in es.segment_spans()],
                   datum_offset_m=es.datum_offset_m, trend_m_per_s=es.trend_m_per_s,
                   std_m=float(np.std(es.err_m)) if len(es.err_m) else None)


@dataclass(frozen=True, eq=False)
class GaussMarkovInfo(_Section):
    """A fitted baro error model (core.gm_fit.GaussMarkovFit): ``baro_error``,
    ``model_order.first`` / ``.second``, ``other_method``."""

    method: str
    order: int
    sigma2_m2: float
    beta_per_s: float
    omega_rad_per_s: float
    white_var_m2: float
    white_noise_std_m: float
    ci95: dict                    # parameter -> [lo, hi]
    se: dict
    quality: dict
    white_resolved: bool
    n_samples: int
    duration_s: float
    dt_s: float

    @classmethod
    def of(cls, f) -> "GaussMarkovInfo":
        return cls(method=f.method, order=f.order, sigma2_m2=f.sigma2_m2,
                   beta_per_s=f.beta_per_s, omega_rad_per_s=f.omega_rad_per_s,
                   white_var_m2=f.white_var_m2, white_noise_std_m=f.white_noise_std_m,
                   ci95={k: [float(v[0]), float(v[1])] for k, v in f.ci.items()},
                   se={k: float(v) for k, v in f.se.items()}, quality=dict(f.quality),
                   white_resolved=f.white_resolved, n_samples=f.n_samples,
                   duration_s=f.duration_s, dt_s=f.dt_s)


@dataclass(frozen=True, eq=False)
class ModelOrder(_Section):
    """``model_order``: the second- and first-order fits and the choice between them."""

    second: GaussMarkovInfo
    first: GaussMarkovInfo
    delta_aic_first_minus_second: float
    first_order_fits_as_well: bool


@dataclass(frozen=True, eq=False)
class AllanFigures(_Section):
    """The accelerometer noise of an Allan deviation (core.allan.AllanResult, without the
    curve), written into its AccelInfo's table."""

    psd_m2_per_s3: float
    psd_ci95: list
    white_noise_coeff_mps2_per_rthz: float
    adev_at_1s_mps2: float
    bias_instability_mps2: float
    bias_instability_tau_s: float
    bias_instability_is_upper_bound: bool
    bias_rw_psd_m2_per_s5: float
    duration_s: float
    dt_s: float
    n_samples: int

    @classmethod
    def of(cls, r) -> "AllanFigures":
        return cls(psd_m2_per_s3=r.psd_m2_per_s3, psd_ci95=list(r.psd_ci),
                   white_noise_coeff_mps2_per_rthz=r.n_mps2_per_rthz,
                   adev_at_1s_mps2=r.adev_at_1s_mps2,
                   bias_instability_mps2=r.bias_instability_mps2,
                   bias_instability_tau_s=r.bias_instability_tau_s,
                   bias_instability_is_upper_bound=r.min_at_end,
                   bias_rw_psd_m2_per_s5=r.bias_rw_psd_m2_per_s5,
                   duration_s=r.duration_s, dt_s=r.dt_s, n_samples=r.n_samples)


@dataclass(frozen=True, eq=False)
class AccelInfo(_Section):
    """The Allan deviation of a stationary segment (core.allan.AccelFit); the figures are
    absent when it was not estimated (``reason`` says why)."""

    _inline: ClassVar[tuple] = ("noise",)
    estimated: bool
    segment_s: list | None
    segment_source: str
    reason: str | None
    noise: AllanFigures = ABSENT

    @classmethod
    def of(cls, a) -> "AccelInfo":
        r = a.allan
        return cls(estimated=r is not None, segment_s=list(a.segment_s) if a.segment_s else None,
                   segment_source=a.segment_source, reason=a.reason or None,
                   noise=AllanFigures.of(r) if r is not None else ABSENT)


@dataclass(frozen=True, eq=False)
class WrittenNoise:
    """The noise figures of the config fit wrote (``config.baro_error``,
    ``config.accelerometer``: fit.toml's sections), as written; None where it wrote none."""

    sigma2_m2: float | None = None
    beta_per_s: float | None = None
    omega_rad_per_s: float | None = None
    white_noise_std_m: float | None = None
    psd_m2_per_s3: float | None = None


class _Written:
    """What both fit documents share: ``config``, the TOML sections written for fuse."""

    config: dict

    @property
    def written_noise(self) -> WrittenNoise:
        cfg = self.config if isinstance(self.config, dict) else {}
        be, acc = cfg.get("baro_error") or {}, cfg.get("accelerometer") or {}
        be, acc = (d if isinstance(d, dict) else {} for d in (be, acc))
        return WrittenNoise(**{k: be.get(k) for k in (
            "sigma2_m2", "beta_per_s", "omega_rad_per_s", "white_noise_std_m")},
            psd_m2_per_s3=acc.get("psd_m2_per_s3"))

    def to_dict(self) -> dict:
        return jsonable(super().to_dict())


@dataclass(frozen=True, eq=False)
class FitSummary(_Written, _Section):
    """``baroins fit --method acf --json``: every section, in the document's key order."""

    baroins_version: str
    input: FitInput
    settings: AcfSettings
    error_series: ErrorSeriesInfo
    baro_error: GaussMarkovInfo          # the chosen fit
    model_order: ModelOrder
    other_method: GaussMarkovInfo | None  # the other estimator's fit (both)
    accelerometer: AccelInfo
    config: dict                         # the TOML sections written (section -> key -> value)
    warnings: list
    notes: list
    outputs: dict = ABSENT               # run_fit: what it wrote ("toml", "plot")


# ------------------------------------------------------------------------------ --method mle
@dataclass(frozen=True, eq=False)
class FitParam(CalibratedParam):
    """One parameter of ``parameters``: a parameter estimate as fuse's summary gives it
    (``determined`` here: determined and identified, i.e. written), and where it goes."""

    config_key: str | None       # "section.key" it is written to, if any


@dataclass(frozen=True, eq=False)
class MleBaroError(_Section):
    """``baro_error`` of the mle document: the baro parameters it has, method, intervals."""

    sigma2_m2: float = ABSENT
    beta_per_s: float = ABSENT
    omega_rad_per_s: float = ABSENT
    white_noise_std_m: float = ABSENT
    method: str = "mle"
    ci95: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ReferenceGate(_Section):
    """``reference``: the reference samples and what its quality gate dropped."""

    n_samples: int
    n_used: int
    n_dropped_jump: int
    n_dropped_invalid: int
    n_dropped_accuracy: int
    reported_accuracy_median_m: float | None
    scale_bracket: list | None


@dataclass(frozen=True, eq=False)
class MleAccel(_Section):
    """``accelerometer`` of the mle document: the likelihood's effective PSD, the Allan
    figure beside it."""

    psd_m2_per_s3: float | None
    source: str
    allan: AccelInfo


@dataclass(frozen=True, eq=False)
class MleFitSummary(_Written, _Section):
    """``baroins fit --json`` (``--method mle``): every section, in the document's key order."""

    _values_of: ClassVar[dict] = {"parameters": FitParam}
    baroins_version: str
    input: FitInput
    settings: MleSettings
    method: str
    likelihood: Likelihood               # estimate/statespace.StateSpaceFit's figures
    parameters: dict                     # name -> FitParam, in SS_KEYS order
    baro_error: MleBaroError
    undetermined: list
    white_split: dict | None
    reference: ReferenceGate | None
    accelerometer: MleAccel
    other_method: GaussMarkovInfo | None  # the ACF fit beside it (both)
    config: dict
    warnings: list
    notes: list
    outputs: dict = ABSENT


def fit_summary_from_json(d) -> FitSummary | MleFitSummary:
    """A fit document read back (a worker's result, fit.json): by its ``method`` key."""
    mle = isinstance(d, dict) and d.get("method") == "mle"
    return (MleFitSummary if mle else FitSummary).from_json(d)
