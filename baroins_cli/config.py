"""Configuration: TOML files in ``configs/``, written by ``fit``, read by ``fuse`` and ``batch``.

The schema below is the single list of valid keys.  Unknown sections or keys are an error
that names the key and the nearest valid one (like black's key spell-check).  Command-line
options override file values; ``-c`` may be omitted (the defaults below, a small-UAV setup).

The keys of docs/design.md (``baro_error.*``, ``accelerometer.psd_m2_per_s3``, ``filter.model``,
``filter.smooth``) are a public contract: other tools rely on them.
"""
from __future__ import annotations

import copy
import difflib
import math
import sys
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar, get_args, get_type_hints

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .core.models import NAMES as MODEL_NAMES
from .errors import ConfigError
from .estimate import params as _params
from .estimate.params import default_of   # the noise keys' defaults: the parameter table's

def _key(default: Any, help: str, valid: tuple | None = None):
    """One config key: its default, its help line (``baroins config show``) and, for a number,
    its valid closed interval (lo, hi), for an enum the tuple of allowed strings (RANGES)."""
    meta = {"help": help, "valid": valid}
    if isinstance(default, dict):
        return field(default_factory=lambda: dict(default), metadata=meta)
    return field(default=default, metadata=meta)


def _row_key(name: str):
    """A config key that is a row of the parameter table (estimate/params.py): its default,
    help line and valid range are the row's (``default``, ``doc``, and ``config_range`` or,
    where the row gives none, its bounds)."""
    row = _params.PARAM[name]
    return _key(row.default, row.doc, row.config_range or (row.lo, row.hi))


class _Section:
    """A config section: a frozen dataclass whose fields are the section's keys.  A section
    object is valid by construction (``__post_init__`` checks every value's range); build a
    whole config with :func:`load_config` / :func:`resolve_config`, which also check types."""

    section: ClassVar[str]

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None and not isinstance(value, (bool, dict)):
                _check_range(f"{self.section}.{f.name}", value)

    def as_dict(self) -> dict[str, Any]:
        """The section's keys and values, in schema order (a fresh dict)."""
        return {f.name: copy.copy(getattr(self, f.name)) for f in fields(self)}


# The schema: one frozen dataclass a section, one field a key.  The bounds are physical or
# numerical limits, wide enough for any real setup: beyond them the filter overflows, divides
# by zero or allocates without bound (output_rate_hz).
@dataclass(frozen=True)
class BaroError(_Section):
    """[baro_error]: phi(tau) = sigma2 * exp(-beta*|tau|) * cos(omega*tau), plus white noise."""

    section: ClassVar[str] = "baro_error"
    sigma2_m2: float = _key(default_of("sigma2_m2"),
                            "variance of the correlated baro error, m^2", (1e-6, 1e6))
    beta_per_s: float = _key(default_of("beta_per_s"), "decay rate beta of phi(tau), 1/s",
                             (1e-6, 1e3))
    omega_rad_per_s: float = _key(default_of("omega_rad_per_s"),
                                  "oscillation omega of phi(tau), rad/s (0: first order)",
                                  (0.0, 1e3))
    white_noise_std_m: float = _key(default_of("white_noise_std_m"),
                                    "white baro noise std, m (the measurement noise R)",
                                    (1e-4, 1e3))
    scale: float = _key(default_of("scale"), "baro height change / true height change (air "
                                             "warmer or colder than ISA)", (0.5, 2.0))
    # the baro's own physics (core/physics.py): the raw static pressure reads p_true +
    # thrust_pa * thrust_norm + wcf_<dir> * 0.5 * rho * V_dir^2 (+ ground effect, temperature);
    # signs as ArduPilot's BARO1_THST_SCALE and BARO1_WCF_*; each key's help line, default and
    # valid range are its row's in the parameter table
    thrust_pa: float = _row_key("thrust_pa")
    wcf_fwd: float = _row_key("wcf_fwd")
    wcf_bck: float = _row_key("wcf_bck")
    wcf_rgt: float = _row_key("wcf_rgt")
    wcf_lft: float = _row_key("wcf_lft")
    wcf_up: float = _row_key("wcf_up")
    wcf_dn: float = _row_key("wcf_dn")
    ground_offset_m: float = _row_key("ground_offset_m")
    ground_height_m: float = _row_key("ground_height_m")
    temp_coef_m_per_c: float = _row_key("temp_coef_m_per_c")


@dataclass(frozen=True)
class Accelerometer(_Section):
    """[accelerometer]: the vertical specific-force noise and the bias random walk."""

    section: ClassVar[str] = "accelerometer"
    psd_m2_per_s3: float = _key(default_of("accel_psd_m2_per_s3"),
                                "PSD A of the vertical specific-force noise, m^2/s^3",
                                (1e-12, 1e3))
    bias_psd_m2_per_s5: float = _key(default_of("bias_psd_m2_per_s5"),
                                     "random-walk PSD of the accelerometer bias, m^2/s^5",
                                     (0.0, 1e2))
    bias_init_std_mps2: float = _key(0.2, "initial std of the accelerometer bias, m/s^2",
                                     (0.0, 50.0))


@dataclass(frozen=True)
class Filter(_Section):
    """[filter]: the model (core/models.py's table), smoothing, calibration and policy."""

    section: ClassVar[str] = "filter"
    model: str = _key("paper+bias", " | ".join(MODEL_NAMES) + " (small-UAV default: paper+bias)",
                      MODEL_NAMES)
    smooth: bool = _key(True, "fixed-interval RTS smoothing over the whole log")
    calibrate: str = _key("auto", "auto: identify from the log every noise parameter the config "
                                  "leaves out | off", ("auto", "off"))
    gate_probability: float = _key(0.9999, "chi-square gate on the innovation (0 or 1: off)",
                                   (0.0, 1.0))
    baro_delay_s: float = _key(0.0, "baro measurement delay, s", (0.0, 10.0))
    ground_effect_band_m: float = _key(0.0, "height band above ground where baro is "
                                            "de-weighted, m", (0.0, 1000.0))
    ground_effect_mode: str = _key("deweight", "deweight | skip", ("deweight", "skip"))
    ground_effect_scale: float = _key(10.0, "R multiplier inside the ground-effect band",
                                      (1.0, 1e6))
    loop3_tau_s: float = _key(10.0, "time constant of the third-order loop, s", (0.1, 1e4))
    init_alt_std_m: float = _key(1.0, "initial INS altitude std beyond the first baro sample it "
                                      "starts from, m", (0.0, 1e4))
    init_vz_std_mps: float = _key(0.5, "initial INS vertical speed error std, m/s", (0.0, 1e3))
    max_gap_s: float = _key(1.0, "IMU/baro interval treated as a logging gap, s", (1e-3, 3600.0))
    output_rate_hz: float = _key(0.0, "fused.csv rate, Hz (0: the baro rate)", (0.0, 1000.0))


@dataclass(frozen=True)
class Input(_Section):
    """[input]: which sensors of the log to use (None: the reader's choice)."""

    section: ClassVar[str] = "input"
    baro_instance: int | None = _key(None, "baro instance to use (default: the primary)", (0, 15))
    imu_instance: int | None = _key(None, "IMU instance to use (default: the primary)", (0, 15))
    ref_source: str = _key("auto", "reference altitude: auto (the best by quality) | gps | rtk | "
                                   "mocap | vision | rangefinder | truth | csv",
                           ("auto", "gps", "rtk", "mocap", "vision", "rangefinder", "truth",
                            "csv"))
    sysid: int | None = _key(None, "MAVLink system id to select in a tlog", (0, 255))
    compid: int | None = _key(None, "MAVLink component id to select in a tlog", (0, 255))
    lat_deg: float | None = _key(None, "latitude for the gravity model (overrides the log's)",
                                 (-90.0, 90.0))


@dataclass(frozen=True)
class Fit(_Section):
    """[fit]: how ``baroins fit`` estimates the baro error model."""

    section: ClassVar[str] = "fit"
    method: str = _key("mle", "mle: innovation likelihood, reference a measurement "
                              "(benchmarks/fit_coverage.py) | acf", ("acf", "mle"))
    max_lag_s: float = _key(60.0, "longest ACF lag fitted, s", (0.1, 86400.0))
    segment: str = _key("all", "all | flying | stationary", ("all", "flying", "stationary"))
    detrend: bool = _key(False, "remove a linear trend from the baro error")
    first_order: bool = _key(False, "fit the first-order Gauss-Markov model (omega = 0)")


@dataclass(frozen=True)
class Check(_Section):
    """[check]: batch thresholds (None: not checked), ``batch.summary.Checks``.

    ``max_rms_m``: fail a log whose fused altitude RMS against truth/reference exceeds this,
    metres (logs without a reference are not checked on RMS); ``max_rejected_share``: fail
    above this share of rejected baro updates, rejected / (accepted + rejected);
    ``nis_band``: fail a log whose mean NIS lies outside its 95 % band.
    """

    section: ClassVar[str] = "check"
    max_rms_m: float | None = _key(None, "batch: fail a log whose fused RMS vs reference "
                                         "exceeds this", (0.0, 1e5))
    max_rejected_share: float | None = _key(None, "batch: fail above this share of rejected "
                                                  "updates", (0.0, 1.0))
    nis_band: bool = _key(False, "batch: fail when mean NIS is outside its 95 % band")


@dataclass(frozen=True)
class Csv(_Section):
    """[csv]: how to read a CSV log whose columns are not the canonical names."""

    section: ClassVar[str] = "csv"
    columns: dict = _key({}, "mapping canonical name -> column name in the file")
    time_scale: float = _key(1.0, "multiply the time column by this to get seconds",
                             (1e-12, 3600.0))


#: section name -> its dataclass, in file order
SECTIONS: dict[str, type] = {c.section: c for c in (BaroError, Accelerometer, Filter, Input, Fit,
                                                     Check, Csv)}


def _schema_of(cls) -> dict[str, tuple[Any, Any, str]]:
    hints = get_type_hints(cls)
    out = {}
    for f in fields(cls):
        typ = hints[f.name]
        typ = next((a for a in get_args(typ) if a is not type(None)), typ)   # X | None -> X
        default = f.default if f.default is not MISSING else f.default_factory()
        out[f.name] = (typ, default, f.metadata["help"])
    return out


#: section -> key -> (type, default, help), derived from the dataclasses.  A default of None
#: means "unset".
SCHEMA: dict[str, dict[str, tuple[Any, Any, str]]] = {s: _schema_of(c) for s, c in SECTIONS.items()}

MODELS = MODEL_NAMES            # the model table's names (core/models.py)

#: section.key -> valid closed interval (lo, hi) of a number key (every float and int key is
#: here), or the tuple of allowed strings of an enum key, from the dataclasses' fields.  A
#: value outside is refused in one line naming the nearest valid value.
RANGES: dict[str, tuple] = {f"{s}.{f.name}": f.metadata["valid"] for s, c in SECTIONS.items()
                            for f in fields(c) if f.metadata["valid"] is not None}
#: the noise keys fuse's self-calibration identifies from the log when a config leaves them
#: out (the parameter table's config rows, estimate/params.py; bias_psd only with a bias
#: model); ``config show`` writes them commented out, so that a saved file means what the
#: defaults mean
NOISE_KEYS = tuple((p.section, p.key) for p in _params.PARAMS
                   if p.in_config and p.identified and p.adopt == _params.AS_IDENTIFIED)
#: the baro physics coefficients fuse tests where a config leaves them out
PHYSICS_KEYS = tuple((p.section, p.key) for p in _params.PARAMS
                     if p.in_config and p.adopt == _params.LIKELIHOOD_RATIO)
IDENTIFIED_KEYS = NOISE_KEYS + PHYSICS_KEYS
#: a config file larger than this is refused unread
MAX_CONFIG_BYTES = 1 << 20
#: longest string accepted in a string key or a csv.columns entry
MAX_STR_LEN = 200
#: a value is echoed in an error message cut to this many characters
ECHO_CHARS = 80


def defaults() -> dict[str, dict[str, Any]]:
    """A fresh nested dict of every key's default."""
    return {sec: {k: copy.deepcopy(v[1]) for k, v in keys.items()} for sec, keys in SCHEMA.items()}


def _nearest(name: str, options) -> str:
    m = difflib.get_close_matches(name, list(options), n=1, cutoff=0.0)
    return m[0] if m else ""


def _show(value: Any) -> str:
    """repr of a config value for a message: bounded in depth and cut to ECHO_CHARS."""
    import reprlib

    r = reprlib.Repr()
    r.maxlevel, r.maxstring, r.maxother, r.maxlong = 2, ECHO_CHARS, ECHO_CHARS, ECHO_CHARS
    r.maxdict = r.maxlist = 4
    try:
        text = r.repr(value)
    except (RecursionError, ValueError):       # pragma: no cover - reprlib bounds the depth
        text = f"<{type(value).__name__}>"
    return text if len(text) <= ECHO_CHARS else text[:ECHO_CHARS - 3] + "..."


def _num(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _check_range(where: str, value: Any, given: Any = None) -> None:
    rng = RANGES.get(where)
    if rng is None:
        return
    if isinstance(rng[0], str):
        if value not in rng:
            near = _nearest(str(value)[:ECHO_CHARS], rng)
            raise ConfigError(f"config key {where} is {_show(value)}; use one of "
                              f"{', '.join(rng)} (nearest: {near!r})")
        return
    lo, hi = rng
    if not (lo <= value <= hi):
        nearest = lo if value < lo else hi
        sign = " (it must be > 0)" if lo > 0 >= value else ""
        raise ConfigError(f"config key {where} = {_show(value if given is None else given)} is "
                          f"outside its valid range {_num(lo)} .. {_num(hi)}{sign}; the nearest "
                          f"valid value is {_num(nearest)}")


def _coerce(section: str, key: str, value: Any) -> Any:
    typ, _, _ = SCHEMA[section][key]
    where = f"{section}.{key}"
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key {where} must be a number, got {_show(value)}")
        given = value
        try:
            value = float(value)
        except OverflowError:          # an integer beyond 1.8e308
            value = math.inf if value > 0 else -math.inf
        if math.isnan(value):
            raise ConfigError(f"config key {where} must be a finite number, got nan")
        _check_range(where, value, given)
        if not math.isfinite(value):
            raise ConfigError(f"config key {where} must be finite, got {_show(given)}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key {where} must be a whole number, got {_show(value)}")
        _check_range(where, value)
        return value
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key {where} must be true or false, got {_show(value)}")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key {where} must be a string, got {_show(value)}")
        if len(value) > MAX_STR_LEN:
            raise ConfigError(f"config key {where} is a string of {len(value)} characters "
                              f"({_show(value)}); give one of at most {MAX_STR_LEN}")
        _check_range(where, value)
        return value
    if typ is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"config key {where} must be a table, got {_show(value)}")
        for k, v in value.items():
            if not isinstance(v, str) or len(v) > MAX_STR_LEN or len(str(k)) > MAX_STR_LEN:
                raise ConfigError(f"config key {where} maps names to column names (strings of "
                                  f"at most {MAX_STR_LEN} characters); entry {_show(k)} is "
                                  f"{_show(v)}")
        return dict(value)
    return value  # pragma: no cover


@dataclass(frozen=True, eq=False)
class Config(Mapping):
    """A full, validated config: one frozen section object an attribute (``cfg.filter.model``,
    ``cfg.baro_error.sigma2_m2``), and ``user_set``, the (section, key) pairs that a file, a
    dict or the command line gave, as opposed to the defaults: the self-calibration identifies
    exactly the noise parameters nobody set.

    Built (and validated) once, by :func:`load_config` or :func:`resolve_config`, and passed
    down.  It also reads as a mapping, section name -> a read-only view of that section's keys
    (``cfg["filter"]["model"]``), for callers that take a plain nested dict too (the readers'
    ``ReadOptions.from_config``, old scripts); :meth:`to_dict` gives a nested plain dict (JSON,
    TOML) and :meth:`merged` a new Config with overrides applied.
    """

    baro_error: BaroError = field(default_factory=BaroError)
    accelerometer: Accelerometer = field(default_factory=Accelerometer)
    filter: Filter = field(default_factory=Filter)
    input: Input = field(default_factory=Input)
    fit: Fit = field(default_factory=Fit)
    check: Check = field(default_factory=Check)
    csv: Csv = field(default_factory=Csv)
    user_set: frozenset = frozenset()

    def __getitem__(self, section: str):
        if section not in SECTIONS:
            raise KeyError(section)
        return MappingProxyType(getattr(self, section).as_dict())

    def __iter__(self):
        return iter(SECTIONS)

    def __len__(self) -> int:
        return len(SECTIONS)

    def __eq__(self, other):
        """Equal values (as a dict's ``==``); which keys were given does not count."""
        if isinstance(other, Config):
            return self.to_dict() == other.to_dict()
        return Mapping.__eq__(self, other)

    __hash__ = None

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """section -> key -> value, plain (fresh) dicts in schema order."""
        return {s: getattr(self, s).as_dict() for s in SECTIONS}

    def merged(self, overrides: dict, origin: str = "overrides") -> "Config":
        """A new Config: this one with a nested dict of overrides applied (checked as a file's
        keys are); the overridden keys count as given."""
        return merge(self, overrides, origin=origin)


def _build(values: dict, given) -> Config:
    """A Config from a full nested dict of coerced values (each section checks its ranges)."""
    return Config(**{s: cls(**values[s]) for s, cls in SECTIONS.items()},
                  user_set=frozenset(given))


def user_set(cfg) -> frozenset:
    """The (section, key) pairs of cfg that were given, not defaulted."""
    return getattr(cfg, "user_set", frozenset())


def non_default(cfg: Config):
    """(section, key, value) of every key whose value is set and differs from its default, in
    schema order: what a config that fit writes carries over from the input one."""
    for sec in SECTIONS:
        for key, value in getattr(cfg, sec).as_dict().items():
            if value is not None and value != SCHEMA[sec][key][1]:
                yield sec, key, value


def merge(base, overrides: dict, origin: str = "config") -> Config:
    """Merge a nested dict of overrides into base (a Config or a full nested dict), checking
    every key against the schema; a new Config."""
    out = base.to_dict() if isinstance(base, Config) else copy.deepcopy(dict(base))
    given = set(user_set(base))
    for sec, body in overrides.items():
        if sec not in SCHEMA:
            raise ConfigError(f"unknown config section [{str(sec)[:ECHO_CHARS]}] in {origin}; "
                              f"did you mean [{_nearest(str(sec)[:ECHO_CHARS], SCHEMA)}]?")
        if not isinstance(body, Mapping):
            raise ConfigError(f"[{sec}] in {origin} must be a table of keys, got {_show(body)}")
        for key, value in body.items():
            if key not in SCHEMA[sec]:
                k = str(key)[:ECHO_CHARS]
                raise ConfigError(f"unknown config key {sec}.{k} in {origin}; did you mean "
                                  f"{sec}.{_nearest(k, SCHEMA[sec])}?")
            if value is None:
                continue
            out[sec][key] = _coerce(sec, key, value)
            given.add((sec, key))
    return _build(out, given)


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> dict:
    """Defaults, then the TOML file (if any), then command-line overrides; validated.  The
    result remembers which keys the file and the overrides set (``user_set``)."""
    cfg = Config()
    if path is not None:
        from .io.names import display_path

        p = Path(path)
        raw = read_config_bytes(p)
        text = _decode_config(raw, p)
        _check_nesting(text, p)
        try:
            data = tomllib.loads(text)     # a BOM (Windows editors) is fine
        except RecursionError:
            raise ConfigError(f"config file {display_path(p)} nests tables or arrays too "
                              f"deeply; a baroins config has one level of [sections] (see "
                              f"configs/)") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ConfigError(f"config file {display_path(p)} is not valid TOML "
                              f"({str(e)[:ECHO_CHARS]}); fix the line it names") from None
        cfg = merge(cfg, data, origin=str(p))
    if overrides:
        cfg = merge(cfg, overrides, origin="command line")
    return cfg


#: a pipe that gives a config (``-c <(...)``) must finish within this
CONFIG_PIPE_TIMEOUT_S = 10.0
#: deepest nesting of tables, arrays and dotted keys accepted (a baroins config needs 2:
#: [section] key, and csv.columns' inline table)
MAX_CONFIG_DEPTH = 16


def read_config_bytes(p: Path) -> bytes:
    """The bytes of a config file, bounded before anything is parsed: a regular file up to
    MAX_CONFIG_BYTES (more is refused unread), a pipe or FIFO (``-c <(...)``) up to the same
    size and within CONFIG_PIPE_TIMEOUT_S; a device (``/dev/zero``: 3 GB read, then a
    MemoryError), a socket or a folder refused.  ConfigError (exit 2) in one line."""
    import os
    import select
    import stat
    import time

    from .io.names import display_path

    shown = display_path(p)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise ConfigError(f"config file {shown} does not exist; give an existing TOML file to "
                          f"-c (see configs/)") from None
    except OSError as e:
        raise ConfigError(f"cannot read config file {shown}: {e.strerror}") from None
    too_big = (f"config file {shown} is more than {MAX_CONFIG_BYTES >> 20} MiB; a baroins "
               f"config is a few kB: check it is the right file")
    if stat.S_ISREG(st.st_mode):
        if st.st_size > MAX_CONFIG_BYTES:
            raise ConfigError(too_big)
        try:
            with open(p, "rb") as f:
                raw = f.read(MAX_CONFIG_BYTES + 1)
        except OSError as e:
            raise ConfigError(f"cannot read config file {shown}: {e.strerror}") from None
        if len(raw) > MAX_CONFIG_BYTES:
            raise ConfigError(too_big)
        return raw
    if not stat.S_ISFIFO(st.st_mode):
        what = ("a folder" if stat.S_ISDIR(st.st_mode) else "a character device"
                if stat.S_ISCHR(st.st_mode) else "a block device" if stat.S_ISBLK(st.st_mode)
                else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise ConfigError(f"config file {shown} is {what}, not a file; give a TOML file to -c")
    # a named pipe or an anonymous one (-c <(cat c.toml)): non-blocking, bounded in size and
    # time (a FIFO nobody writes used to hang)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise ConfigError(f"cannot read config file {shown}: {e.strerror}") from None
    chunks, n = [], 0
    deadline = time.monotonic() + CONFIG_PIPE_TIMEOUT_S
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise ConfigError(f"config pipe {shown} gave no complete config within "
                                  f"{CONFIG_PIPE_TIMEOUT_S:g} s; write the config to a file "
                                  f"and give that to -c")
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                continue
            try:
                b = os.read(fd, 65536)
            except BlockingIOError:
                continue
            if not b:
                if n == 0 and time.monotonic() < deadline and _no_writer_yet(fd):
                    time.sleep(0.05)          # a FIFO whose writer has not opened it yet
                    continue
                break
            chunks.append(b)
            n += len(b)
            if n > MAX_CONFIG_BYTES:
                raise ConfigError(too_big)
    finally:
        os.close(fd)
    return b"".join(chunks)


def _no_writer_yet(fd: int) -> bool:
    """True while a FIFO read end sees EOF only because no writer has opened it yet (Linux
    reports POLLHUP only after a writer came and went)."""
    import select

    if not hasattr(select, "poll"):       # pragma: no cover
        return False
    po = select.poll()
    po.register(fd, select.POLLIN)
    return not any(ev & select.POLLHUP for _, ev in po.poll(0))


def _decode_config(raw: bytes, p: Path) -> str:
    from .io.names import display_path

    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ConfigError(f"config file {display_path(p)} is not UTF-8 text (byte "
                          f"{e.start}); a config is a TOML text file (see configs/)") from None


def _check_nesting(text: str, p: Path) -> None:
    """ConfigError when tables, arrays or dotted keys nest deeper than MAX_CONFIG_DEPTH,
    found in one pass before the TOML parser sees the text (a 400 kB nested-table file took
    130 s of CPU in tomllib before its refusal).  Strings and comments are skipped."""
    from .io.names import display_path

    depth = worst = 0
    dots = 0                    # dotted-key components on this line's key, outside strings
    in_value = False            # after the line's "=": a float's "." is no key
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in "\"'":
            q3 = text.startswith(c * 3, i)
            end = text.find(c * 3 if q3 else c, i + (3 if q3 else 1))
            while end > 0 and c == '"' and not q3:
                k = end - 1               # an odd run of backslashes escapes the quote
                while text[k] == "\\":
                    k -= 1
                if (end - 1 - k) % 2 == 0:
                    break
                end = text.find(c, end + 1)
            if end < 0:
                break           # unterminated: the parser says so
            i = end + (3 if q3 else 1)
            continue
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if c in "[{":
            depth += 1
        elif c in "]}":
            depth = max(0, depth - 1)
        elif c == "." and not in_value:
            dots += 1
        elif c == "=" and depth == 0:
            in_value = True
        elif c == "\n":
            dots, in_value = 0, False
        worst = max(worst, depth + dots)
        if worst > MAX_CONFIG_DEPTH:
            raise ConfigError(f"config file {display_path(p)} nests tables, arrays or dotted "
                              f"keys too deeply (more than {MAX_CONFIG_DEPTH} levels); a "
                              f"baroins config has one level of [sections] (see configs/)")
        i += 1


def resolve_config(config=None, overrides: dict | None = None) -> Config:
    """A full, validated config from a TOML path, a (partial or full) nested dict, a Config or
    None (the defaults); ``overrides`` (command-line options) are applied last.  A Config
    without overrides is returned as it is: it was validated where it was built."""
    if config is None or isinstance(config, (str, Path)):
        return load_config(config, overrides)
    if isinstance(config, Config):
        return merge(config, overrides, origin="overrides") if overrides else config
    if isinstance(config, dict):
        cfg = merge(defaults(), config, origin="config dict")
        return merge(cfg, overrides, origin="overrides") if overrides else cfg
    raise ConfigError(f"config must be a path, a dict or None, got {type(config).__name__}")


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        r = repr(v)
        return r if ("e" in r or "." in r or "inf" in r or "nan" in r) else r + ".0"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def dump_config(cfg: dict, comments: dict[str, str] | None = None, header: str = "") -> str:
    """TOML text for a (partial or full) nested config; floats round-trip exactly (repr)."""
    lines = []
    if header:
        lines += [f"# {h}" if h else "#" for h in header.splitlines()] + [""]
    for sec, body in cfg.items():
        items = [(k, v) for k, v in body.items() if v is not None and not (isinstance(v, dict) and not v)]
        if not items:
            continue
        lines.append(f"[{sec}]")
        for k, v in items:
            c = (comments or {}).get(f"{sec}.{k}")
            lines.append(f"{k} = {_toml_value(v)}" + (f"  # {c}" if c else ""))
        lines.append("")
    return "\n".join(lines)


def effective_config(cfg: Config, calib) -> Config:
    """cfg with the identified (or defaulted) noise parameters in place: what the filter used."""
    if calib is None:
        return cfg
    used: dict[str, dict[str, float]] = {}
    for name, e in calib.estimates.items():
        if name in _params.CONFIG_KEY and e.source != "config":
            sec, key = _params.CONFIG_KEY[name]
            used.setdefault(sec, {})[key] = float(e.value)
    return replace(cfg, **{s: replace(getattr(cfg, s), **kv) for s, kv in used.items()})
