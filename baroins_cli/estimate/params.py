"""The parameter table: one row per quantity the likelihood identifies, and what follows from
the rows (``NoiseParams``, the config keys, the coordinates the optimiser climbs in).

A row says everything the identification needs to know about its quantity: where it lives in
the config (or that it is the reference's own), its bounds, whether it is climbed in natural-log
or linear coordinates, its default, what it needs to be observable, its fallback when the log
does not determine it, how an estimate at a bound is read, and which steps and plans take it
(``estimate/identify.py``, ``estimate/steps.py``, ``estimate/plans.py`` read these fields;
nothing there tests a parameter's name).

A new quantity is one row here, plus, for a physics coefficient on the baro measurement, its
term (``term``: the baro altitude error it makes at each epoch, from the epochs' regressors);
docs/EXTENDING.md walks through one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, make_dataclass, replace
from types import MappingProxyType
from typing import Callable

#: fallback rules of an undetermined parameter (``Param.fallback``)
DEFAULT = "default"                     # the default, clipped into what the log allows
DEFAULT_AT_MOST_BEST = "default <= best"  # ... and no larger than the likelihood's best
BEST_IF_DEFAULT_EXCLUDED = "best if the default is excluded"  # the best, where the log
#                                         rejects the default; else the default
NEUTRAL = "neutral"                     # its neutral value (no effect), whatever the log says

#: how an estimate at a bound is read (``Param.at_bound``)
ONE_SIDED = "one-sided"                 # determined: the log shows it is at most / at least that
UNTRUSTED = "untrusted"                 # the data that teach it disagree beyond physics: default

#: what a parameter needs (``Param.needs``): a reference, or a state of the model (its name)
REFERENCE = "reference"                 # observable only with a reference altitude
MEASURED_HEIGHT = "measured height"     # a physics term determined only with a measured height
#                                         above ground (a rangefinder): from the baro it is as
#                                         wrong as the baro's own error
BIAS_STATE = "b_acc"                    # in the model only with the accelerometer-bias state

#: how an identified value is adopted (``Param.adopt``): as the identification finds it, or only
#: where the likelihood-ratio test against the model without it says so (estimate/physics.py)
AS_IDENTIFIED = "as identified"
LIKELIHOOD_RATIO = "likelihood-ratio test"

#: refinement phases (``Param.refine``): with the baro error on many epochs, then on all
JOINT = "joint"
EVERY_EPOCH = "every epoch"

#: linear coordinates: u = value x LIN_PER_UNIT (the scale factor in units of 2 %, the delay in
#: 20 ms: their curvatures alike the log ones')
LIN_PER_UNIT = 50.0


@dataclass(frozen=True)
class Param:
    """One identified quantity (a row of :data:`PARAMS`).

    name : the NoiseParams field (SI units in the name)
    section, key : where the summary and the config hold it (``section`` "reference" and
        ``in_config`` False: the reference's own, identified beside the others, not a key)
    doc : one line: what it is
    lo, hi : bounds of the search (and of every interval)
    log : natural-log coordinates (a positive scale); else linear, u = value x u_per_unit
    default : the value when nothing else gives one (the config's default for its key)
    neutral : the value at which it has no effect (a scale of 1, a delay of 0), or None
    needs : REFERENCE, or the name of the model state it belongs to (BIAS_STATE, a walk's:
        the row is in the model only with that state), or None
    unobservable : the note of a config key asked for but not observable (needs unmet)
    flat_halfwidth : linear coordinates: undetermined when its 95 % half-width exceeds this
    fallback : the rule for an undetermined value (DEFAULT, DEFAULT_AT_MOST_BEST,
        BEST_IF_DEFAULT_EXCLUDED, NEUTRAL)
    at_bound : ONE_SIDED or UNTRUSTED
    adopt_loose : an undetermined value whose fallback fits the log worse (chi2 95 %) keeps
        the likelihood's best
    shape_of : the variance row of the process this one shapes (a time constant): at that
        variance's lower bound there is no process, and this falls back to its default
    absent : (a variance row) the note of its shape rows when it is at its lower bound
    flat_note : (a NEUTRAL row) the note of an undetermined value, a format of ``pct`` (the
        95 % half-width in per cent of one unit), ``lo``, ``hi`` (the interval) and ``neutral``
    start_factors : multipliers of the start in the search's other starting points
    grid : values of the search's grid of starts (over every free row that has one)
    refine : (JOINT or EVERY_EPOCH, rank): refined on more epochs after the identification
    hold_at_best : while the joint refinement runs, an undetermined value is held at the
        likelihood's best, not at its fallback
    vetted : a step after the identification may replace its value (fuse's plan refits the
        others given it)
    fit : ``baroins fit`` identifies it
    profile : fit's 95 % interval comes from the profile likelihood
    term : for a coefficient on the baro measurement, its Term (the rows of one term share
        it); None for the noise model's parameters
    identified : False: a config key the filter uses as given, never identified (the ground
        effect's height scale)
    lower_fallback : the fallback of a value undetermined at its lower bound, where it differs
        from ``fallback`` (an oscillation the log bounds near zero is none: DEFAULT_AT_MOST_BEST)
    adopt : AS_IDENTIFIED, or LIKELIHOOD_RATIO: tested against the model without it first and
        adopted where the test says so (the baro's physics coefficients, estimate/physics.py)
    typical : (LIKELIHOOD_RATIO rows) the coefficient's typical size: its term is worth
        testing where the regressor times this moves the baro by MIN_EXCITATION_M (std)
    config_range : a config key declared from its row (config.py ``_row_key``): the key's
        valid closed interval (config.RANGES), where it is not (lo, hi); ``doc`` is then its
        help line and ``default`` its default
    """

    name: str
    section: str
    key: str
    doc: str
    lo: float
    hi: float
    log: bool
    default: float
    neutral: float | None = None
    needs: str | None = None
    in_config: bool = True
    unobservable: str = ""
    flat_halfwidth: float | None = None
    fallback: str = DEFAULT
    at_bound: str = ONE_SIDED
    adopt_loose: bool = True
    shape_of: str | None = None
    absent: str = ""
    flat_note: str = ("the likelihood is flat (95 % interval {lo:.3g}-{hi:.3g}); its neutral "
                      "{neutral:g} is used")
    start_factors: tuple | None = None
    grid: tuple | None = None
    refine: tuple | None = None
    hold_at_best: bool = False
    vetted: bool = False
    fit: bool = True
    profile: bool = False
    u_per_unit: float = LIN_PER_UNIT
    term: Callable | None = field(default=None, compare=False)
    identified: bool = True
    lower_fallback: str | None = None
    adopt: str = AS_IDENTIFIED
    typical: float | None = None
    config_range: tuple | None = None

    @property
    def config_key(self) -> str:
        """``section.key`` (the summary's and fit's name for it)."""
        return f"{self.section}.{self.key}"

    def to_u(self, v: float) -> float:
        """The optimiser's coordinate of value v (clipped into the bounds first)."""
        v = min(max(v, self.lo), self.hi)
        return math.log(v) if self.log else v * self.u_per_unit

    def from_u(self, u: float) -> float:
        """The value at coordinate u (clipped into the bounds)."""
        v = math.exp(u) if self.log else u / self.u_per_unit
        return min(max(v, self.lo), self.hi)

    def u_bounds(self) -> tuple[float, float]:
        """The bounds in the optimiser's coordinates."""
        if self.log:
            return math.log(self.lo), math.log(self.hi)
        return self.lo * self.u_per_unit, self.hi * self.u_per_unit


@dataclass(frozen=True, eq=False)
class Term:
    """A known-regressor term of the baro measurement, z = truth + ... + term + white.

    regressors : name -> build(src): the regressor on the baro epochs (m,) from a
        :class:`RegressorSource` (the aligned inputs, the epochs, their baro...), or None when
        the log lacks what it needs (then the term's rows are not identified and the term is
        left out)
    offset : (regressors, p) -> the baro altitude error (m) at each epoch with NoiseParams p
    order : its place in the sum of the terms (:func:`terms`; equal ones in the table's order):
        a floating-point sum depends on its order, and the baro physics terms keep
        core/physics.py's
    """

    regressors: dict
    offset: Callable
    order: int = 0

    def available(self, names) -> bool:
        """Every regressor it reads is among ``names``."""
        return all(r in names for r in self.regressors)


@dataclass
class RegressorSource:
    """What a term's regressors are built from: the aligned inputs (align.AlignedInputs'
    fields: thrust, air speed, temperature...), the baro epochs ``tau_s`` and their baro
    ``z_m``, the gravity model's latitude and datum, the longest gap a regressor is
    interpolated across, and the config's noise values ``params`` (NoiseParams)."""

    inputs: object
    tau_s: object
    z_m: object
    _cache: dict = field(default_factory=dict, repr=False)
    #: the gravity model's (core/physics.py: rho g turns a pressure into a height)
    lat_deg: float = 45.0
    alt_offset_m: float = 0.0
    #: (s) a regressor is not interpolated across a gap longer than this
    max_gap_s: float = 1.0
    params: object = None

    def cached(self, key, make):
        """make() once per source (regressors that share one computation)."""
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]


def linear_term(name: str, regressor: str, build: Callable, order: int = 0) -> Term:
    """The term of a coefficient ``name`` that multiplies one known regressor: value x
    regressor (``build`` makes the regressor, see Term)."""
    return Term({regressor: build}, lambda regs, p: getattr(p, name) * regs[regressor], order)


def terms(rows=None) -> list[Term]:
    """The distinct terms of the rows (default: the table's), by their ``order`` (equal ones in
    the table's order): the order the baro's offset sums them in."""
    if rows is None:
        return list(_table_terms()[1])
    return _terms_of(rows)


def _terms_of(rows) -> list[Term]:
    out = []
    for p in rows:
        if p.term is not None and all(p.term is not t for t in out):
            out.append(p.term)
    return sorted(out, key=lambda t: t.order)


def rows_of(term: Term) -> list[Param]:
    """The table's rows whose coefficients the term holds."""
    return list(_table_terms()[2].get(id(term), ()))


#: (the PARAMS they were made from, its terms, id(term) -> its rows): the likelihood asks for
#: them at every pass; made again when PARAMS is another table (a test's added row)
_TERMS: tuple = (None, (), {})


def _table_terms() -> tuple:
    global _TERMS
    if _TERMS[0] is not PARAMS:
        ts = tuple(_terms_of(PARAMS))
        _TERMS = (PARAMS, ts, {id(t): tuple(p for p in PARAMS if p.term is t) for t in ts})
    return _TERMS


#: the baro's physics coefficients: (name, doc, bound, linear coordinate per unit, typical size,
#: the config key's bound): the search's bounds are +-bound, the config's valid range
#: +-(the config key's bound), wider (a config may hold what no search would reach)
_PHYSICS_ROWS = (
    ("thrust_pa", "propwash: static-pressure error at full normalised thrust, Pa", 2000.0,
     0.01, 100.0, 5000.0),
    *((f"wcf_{d}", f"static-port error / dynamic pressure, air along {ax} body ({d})", 2.0,
       10.0, 0.1, 5.0) for d, ax in (("fwd", "+x"), ("bck", "-x"), ("rgt", "+y"), ("lft", "-y"),
                                     ("up", "-z"), ("dn", "+z"))),
    ("ground_offset_m", "ground effect: baro altitude offset on the ground, m (decays as "
     "exp(-height / ground_height_m))", 10.0, 5.0, 0.3, 50.0),
    ("temp_coef_m_per_c", "baro altitude offset per degC of the baro's own temperature change, "
     "m/degC", 2.0, 20.0, 0.05, 10.0),
)
#: a linear coefficient is never undetermined by its interval's width (the likelihood-ratio
#: test decides it)
_NO_FLAT = 1e9


def _physics_term(name: str) -> Term:
    """The term of a physics coefficient (core/physics.py's regressor of it; the ground
    effect's from the height above ground and the ground_height_m row)."""
    from . import baro_terms as PH

    order = 1 + PH.SUM_ORDER.index(name)
    if name == "ground_offset_m":
        return Term({PH.HAG_REGRESSOR: PH.regressor(PH.HAG_REGRESSOR)}, PH.ground_offset, order)
    return linear_term(name, name, PH.regressor(name), order)


def _physics_row(name, doc, bound, u_per_unit, typical, config_bound) -> Param:
    return Param(name, "baro_error", name, doc, -bound, bound, False, 0.0, neutral=0.0,
                 needs=MEASURED_HEIGHT if name == "ground_offset_m" else None,
                 flat_halfwidth=_NO_FLAT, fit=False, u_per_unit=u_per_unit,
                 term=_physics_term(name), adopt=LIKELIHOOD_RATIO, typical=typical,
                 config_range=(-config_bound, config_bound))


#: the table, in the order every listing follows (the summary, fit's TOML, the search vector)
PARAMS: tuple[Param, ...] = (
    Param("accel_psd_m2_per_s3", "accelerometer", "psd_m2_per_s3",
          "PSD A of the white noise on the vertical acceleration, m^2/s^3", 1e-7, 1e2, True,
          1e-2, start_factors=(100.0, 0.01, 1.0), refine=(EVERY_EPOCH, 1), hold_at_best=True),
    Param("bias_psd_m2_per_s5", "accelerometer", "bias_psd_m2_per_s5",
          "random-walk PSD of the accelerometer bias, m^2/s^5", 1e-12, 1e-2, True, 1e-8,
          needs=BIAS_STATE, fallback=BEST_IF_DEFAULT_EXCLUDED, hold_at_best=True, fit=False),
    Param("sigma2_m2", "baro_error", "sigma2_m2",
          "variance of the correlated baro error, m^2", 1e-4, 1e3, True, 4.0,
          fallback=DEFAULT_AT_MOST_BEST, start_factors=(0.01, 1.0, 0.0001),
          absent="no correlated baro error in this log (sigma2 at its lower bound)",
          grid=(1e-2, 1.0, 1e2), refine=(JOINT, 0), profile=True),
    Param("beta_per_s", "baro_error", "beta_per_s",
          "decay rate of the correlated baro error, 1/s", 1e-3, 2.0, True, 0.04,
          shape_of="sigma2_m2", refine=(JOINT, 1), profile=True),
    Param("omega_rad_per_s", "baro_error", "omega_rad_per_s",
          "oscillation of the correlated baro error, rad/s (0: first order)", 1e-3, 3.0, True,
          0.17, shape_of="sigma2_m2", refine=(JOINT, 2), profile=True,
          lower_fallback=DEFAULT_AT_MOST_BEST),
    Param("white_noise_std_m", "baro_error", "white_noise_std_m",
          "white baro noise std, m (R is its square)", 2e-3, 30.0, True, 0.5,
          grid=(0.05, 0.5, 5.0), refine=(EVERY_EPOCH, 0), hold_at_best=True, profile=True),
    # the scale: air 30 degC colder .. warmer than ISA; only a reference shows it, and a
    # scale known to worse than +-2 % would only add the reference's errors
    Param("scale", "baro_error", "scale",
          "baro height change / true height change", 0.9, 1.1, False, 1.0, neutral=1.0,
          needs=REFERENCE, unobservable="no usable reference: the scale is not observable",
          flat_halfwidth=0.02, fallback=NEUTRAL, at_bound=UNTRUSTED, adopt_loose=False,
          vetted=True, flat_note="known to no better than +-{pct:.0f} % (95 % interval "
                                 "{lo:.3f}-{hi:.3f}): {neutral:g} is used"),
    Param("ref_white_std_m", "reference", "ref_white_std_m",
          "the reference's white noise std, m", 5e-3, 50.0, True, 1.0, in_config=False,
          needs=REFERENCE),
    Param("ref_rw_psd_m2_per_s", "reference", "ref_rw_psd_m2_per_s",
          "random-walk PSD of the reference's datum, m^2/s", 1e-8, 1.0, True, 1e-4,
          in_config=False, needs=REFERENCE),
    # the reference's latency: a sample stamped t measures the altitude at t - ref_delay_s
    # (a GPS fix is a tenth of a second or more old when it is logged)
    Param("ref_delay_s", "reference", "ref_delay_s",
          "the reference's latency, s", -0.2, 1.0, False, 0.0, in_config=False, neutral=0.0,
          needs=REFERENCE, flat_halfwidth=0.05, vetted=True),
    # the baro's own physics (core/physics.py): coefficients of known regressors, adopted only
    # where the likelihood-ratio test says so; signs as ArduPilot's BARO1_THST_SCALE/_WCF_*
    *(_physics_row(*row) for row in _PHYSICS_ROWS),
    # (identified=False: the filter uses it as the config gives it)
    Param("ground_height_m", "baro_error", "ground_height_m",
          "ground effect: its height scale, m", 0.01, 100.0, True, 1.0, identified=False,
          fit=False),
)


def derived(rows) -> dict:
    """What follows from the rows: the module attributes PARAMS, PARAM (name -> row), NAMES,
    CONFIG_KEY (name -> (section, key), config keys only) and NoiseParams (a test that adds a
    row sets them all: docs/EXTENDING.md's walk-through)."""
    rows = tuple(rows)
    return dict(PARAMS=rows, PARAM=MappingProxyType({p.name: p for p in rows}),
                NAMES=tuple(p.name for p in rows),
                CONFIG_KEY=MappingProxyType({p.name: (p.section, p.key) for p in rows
                                             if p.in_config and p.identified}),
                NoiseParams=_noise_params_class(rows))


def _noise_params_class(rows):
    cls = make_dataclass("NoiseParams", [(p.name, float, field(default=p.default)) for p in rows],
                         frozen=True)
    cls.__module__ = __name__       # (pickled by reference: batch's workers send results back)
    cls.__doc__ = ("The parameters the filter and the likelihood use (SI units in the names), "
                   "one field a row of the parameter table (estimate/params.py):\n\n"
                   + "\n".join(f"{p.name} : {p.doc}" for p in rows))
    return cls


_D = derived(PARAMS)
PARAM = _D["PARAM"]
NAMES: tuple[str, ...] = _D["NAMES"]
#: parameter -> (config section, key), the config keys only
CONFIG_KEY = _D["CONFIG_KEY"]
#: the filter's and the likelihood's parameters: one field per row, its default the row's
NoiseParams = _D["NoiseParams"]
del _D


def in_model(p: Param, layout) -> bool:
    """The row belongs to the model of ``layout`` (estimate/layout.StateLayout): it needs no
    state, or one the model has."""
    return p.needs in (None, REFERENCE, MEASURED_HEIGHT) or layout.has(p.needs)


def observable(p: Param, layout, has_ref: bool) -> bool:
    """The row is in the model and the log can show it (a reference where it needs one)."""
    return in_model(p, layout) and (has_ref or p.needs != REFERENCE)


def default_of(name: str) -> float:
    """The table's default of ``name`` (config.py takes its noise keys' defaults from here)."""
    return PARAM[name].default


@dataclass(frozen=True)
class ParamEstimate:
    """One parameter: the value used, its 95 % interval, and where the value comes from."""

    value: float
    ci95: tuple | None
    source: str               # "config" | "identified" | "default (undetermined)" | "default"
    determined: bool
    note: str = ""
    #: "lower" / "upper": identified at that bound of the search (the log shows it is at most /
    #: at least that; its interval one-sided), else None
    bound: str | None = None


@dataclass(frozen=True)
class Likelihood:
    """The innovation likelihood's figures of a state-space fit (estimate/statespace.py;
    ``fit --json``'s ``likelihood`` section, report/fit_summary.py)."""

    loglik: float | None
    n_epochs: int
    n_ref: int
    duration_s: float
    baro_rate_hz: float
    ref_rate_hz: float | None
    bias_state: bool             # the model has the accelerometer-bias state
    evaluations: int = 0


#: ParamEstimate.source values
CONFIG = "config"
IDENTIFIED = "identified"
UNDETERMINED = "default (undetermined)"


@dataclass(frozen=True)
class Calibration:
    """What the identification found: the parameters used and how each was found.

    A step (estimate/steps.py) never modifies one: it returns a new one (:meth:`with_`).

    params : NoiseParams used (undetermined ones at their fallback)
    estimates : parameter -> ParamEstimate, in the table's order of the held then the free
    ml : parameter -> the likelihood's joint best (the free ones)
    """

    params: object
    estimates: dict = field(default_factory=dict)
    loglik: float | None = None
    n_epochs: int = 0
    decimation: int = 1
    n_ref: int = 0
    evaluations: int = 0
    converged: bool = True
    message: str = ""
    ml: dict = field(default_factory=dict)
    #: physics coefficient -> (estimate, (lo95, hi95) or None, adopted, likelihood ratio): the
    #: likelihood-ratio test's estimate whether adopted or not (estimate/physics.py)
    physics: dict = field(default_factory=dict)

    def identified(self) -> list[str]:
        return [k for k, e in self.estimates.items() if e.source == IDENTIFIED]

    def with_(self, estimates: dict | None = None, values: dict | None = None,
              **changes) -> "Calibration":
        """A new Calibration: ``estimates`` merged over these (order kept, new ones last),
        ``values`` set in the parameters, the other fields as ``changes`` say."""
        est = dict(self.estimates)
        est.update(estimates or {})
        params = replace(self.params, **values) if values else self.params
        return replace(self, estimates=est, params=params, **changes)

    def with_note(self, message: str) -> "Calibration":
        """A new Calibration with ``message`` appended to its message."""
        return replace(self, message=(self.message + "; " if self.message else "") + message)
