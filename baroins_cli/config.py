"""Configuration: TOML files in ``configs/``, written by ``fit``, read by ``fuse`` and ``batch``.

The schema below is the single list of valid keys.  Unknown sections or keys are an error
that names the key and the nearest valid one (like black's key spell-check).  Command-line
options override file values; ``-c`` may be omitted (the defaults below, a small-UAV setup).

The keys of DESIGN.md (``baro_error.*``, ``accelerometer.psd_m2_per_s3``, ``filter.model``,
``filter.smooth``) are a public contract: other tools rely on them.
"""
from __future__ import annotations

import copy
import difflib
import math
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .core.models import NAMES as MODEL_NAMES
from .errors import ConfigError

# section -> key -> (type or tuple of types, default, help).  A default of None means "unset".
SCHEMA: dict[str, dict[str, tuple[Any, Any, str]]] = {
    "baro_error": {
        "sigma2_m2": (float, 4.0, "variance of the correlated baro error, m^2"),
        "beta_per_s": (float, 0.04, "decay rate beta of phi(tau), 1/s"),
        "omega_rad_per_s": (float, 0.17, "oscillation omega of phi(tau), rad/s (0: first order)"),
        "white_noise_std_m": (float, 0.5, "white baro noise std, m (the measurement noise R)"),
        "scale": (float, 1.0, "baro height change / true height change (air warmer or colder than ISA)"),
    },
    "accelerometer": {
        "psd_m2_per_s3": (float, 1e-2, "PSD A of the vertical specific-force noise, m^2/s^3"),
        "bias_psd_m2_per_s5": (float, 1e-8, "random-walk PSD of the accelerometer bias, m^2/s^5"),
        "bias_init_std_mps2": (float, 0.2, "initial std of the accelerometer bias, m/s^2"),
    },
    "filter": {
        "model": (str, "paper+bias", " | ".join(MODEL_NAMES) + " (small-UAV default: paper+bias)"),
        "smooth": (bool, True, "fixed-interval RTS smoothing over the whole log"),
        "calibrate": (str, "auto", "auto: identify from the log every noise parameter the config leaves out | off"),
        "gate_probability": (float, 0.9999, "chi-square gate on the innovation (0 or 1: off)"),
        "baro_delay_s": (float, 0.0, "baro measurement delay, s"),
        "ground_effect_band_m": (float, 0.0, "height band above ground where baro is de-weighted, m"),
        "ground_effect_mode": (str, "deweight", "deweight | skip"),
        "ground_effect_scale": (float, 10.0, "R multiplier inside the ground-effect band"),
        "loop3_tau_s": (float, 10.0, "time constant of the third-order loop, s"),
        "init_alt_std_m": (float, 1.0, "initial INS altitude std beyond the first baro sample it starts from, m"),
        "init_vz_std_mps": (float, 0.5, "initial INS vertical speed error std, m/s"),
        "max_gap_s": (float, 1.0, "IMU/baro interval treated as a logging gap, s"),
        "output_rate_hz": (float, 0.0, "fused.csv rate, Hz (0: the baro rate)"),
    },
    "input": {
        "baro_instance": (int, None, "baro instance to use (default: the primary)"),
        "imu_instance": (int, None, "IMU instance to use (default: the primary)"),
        "ref_source": (str, "auto", "auto | gps | truth | csv"),
        "sysid": (int, None, "MAVLink system id to select in a tlog"),
        "compid": (int, None, "MAVLink component id to select in a tlog"),
        "lat_deg": (float, None, "latitude for the gravity model (overrides the log's)"),
    },
    "fit": {
        "method": (str, "mle", "mle: innovation likelihood, reference a measurement (benchmarks/fit_coverage.py) | acf"),
        "max_lag_s": (float, 60.0, "longest ACF lag fitted, s"),
        "segment": (str, "all", "all | flying | stationary"),
        "detrend": (bool, False, "remove a linear trend from the baro error"),
        "first_order": (bool, False, "fit the first-order Gauss-Markov model (omega = 0)"),
    },
    "check": {
        "max_rms_m": (float, None, "batch: fail a log whose fused RMS vs reference exceeds this"),
        "max_rejected_share": (float, None, "batch: fail above this share of rejected updates"),
        "nis_band": (bool, False, "batch: fail when mean NIS is outside its 95 % band"),
    },
    "csv": {
        "columns": (dict, {}, "mapping canonical name -> column name in the file"),
        "time_scale": (float, 1.0, "multiply the time column by this to get seconds"),
    },
}

MODELS = MODEL_NAMES            # the model table's names (core/models.py)

#: section.key -> valid closed interval (lo, hi) of a number key (every float and int key is
#: here), or the tuple of allowed strings of an enum key.  A value outside is refused in one
#: line naming the nearest valid value.  The bounds are physical or numerical limits, wide
#: enough for any real setup: beyond them the filter overflows, divides by zero or
#: allocates without bound (output_rate_hz).
RANGES: dict[str, tuple] = {
    "baro_error.sigma2_m2": (1e-6, 1e6),
    "baro_error.beta_per_s": (1e-6, 1e3),
    "baro_error.omega_rad_per_s": (0.0, 1e3),
    "baro_error.white_noise_std_m": (1e-4, 1e3),
    "baro_error.scale": (0.5, 2.0),
    "accelerometer.psd_m2_per_s3": (1e-12, 1e3),
    "accelerometer.bias_psd_m2_per_s5": (0.0, 1e2),
    "accelerometer.bias_init_std_mps2": (0.0, 50.0),
    "filter.model": MODELS,
    "filter.calibrate": ("auto", "off"),
    "filter.gate_probability": (0.0, 1.0),
    "filter.baro_delay_s": (0.0, 10.0),
    "filter.ground_effect_band_m": (0.0, 1000.0),
    "filter.ground_effect_mode": ("deweight", "skip"),
    "filter.ground_effect_scale": (1.0, 1e6),
    "filter.loop3_tau_s": (0.1, 1e4),
    "filter.init_alt_std_m": (0.0, 1e4),
    "filter.init_vz_std_mps": (0.0, 1e3),
    "filter.max_gap_s": (1e-3, 3600.0),
    "filter.output_rate_hz": (0.0, 1000.0),
    "input.baro_instance": (0, 15),
    "input.imu_instance": (0, 15),
    "input.ref_source": ("auto", "gps", "truth", "csv"),
    "input.sysid": (0, 255),
    "input.compid": (0, 255),
    "input.lat_deg": (-90.0, 90.0),
    "fit.method": ("acf", "mle"),
    "fit.max_lag_s": (0.1, 86400.0),
    "fit.segment": ("all", "flying", "stationary"),
    "check.max_rms_m": (0.0, 1e5),
    "check.max_rejected_share": (0.0, 1.0),
    "csv.time_scale": (1e-12, 3600.0),
}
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


def validate(cfg: dict) -> dict:
    """Check each key's range (RANGES; already checked as merged) and what spans keys;
    return cfg."""
    for sec, body in cfg.items():
        for key, value in body.items():
            if value is not None and not isinstance(value, (bool, dict)):
                _check_range(f"{sec}.{key}", value)
    if isinstance(cfg, Config):
        cfg.validated = True
    return cfg


class Config(dict):
    """A full config (section -> key -> value) that remembers which keys a file, a dict or the
    command line set (``user_set``: {(section, key)}), as opposed to the defaults: the
    self-calibration identifies exactly the noise parameters nobody set."""

    user_set: frozenset = frozenset()
    #: validate() has passed it (and nothing was merged in since: merge returns a new Config)
    validated: bool = False


def user_set(cfg: dict) -> frozenset:
    """The (section, key) pairs of cfg that were given, not defaulted."""
    return getattr(cfg, "user_set", frozenset())


def merge(base: dict, overrides: dict, origin: str = "config") -> dict:
    """Merge a nested dict of overrides into base, checking every key against the schema."""
    out = Config(copy.deepcopy(dict(base)))
    given = set(user_set(base))
    for sec, body in overrides.items():
        if sec not in SCHEMA:
            raise ConfigError(f"unknown config section [{str(sec)[:ECHO_CHARS]}] in {origin}; "
                              f"did you mean [{_nearest(str(sec)[:ECHO_CHARS], SCHEMA)}]?")
        if not isinstance(body, dict):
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
    out.user_set = frozenset(given)
    return out


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> dict:
    """Defaults, then the TOML file (if any), then command-line overrides; validated.  The
    result remembers which keys the file and the overrides set (``user_set``)."""
    cfg = Config(defaults())
    if path is not None:
        p = Path(path)
        try:
            raw = p.read_bytes()
        except FileNotFoundError:
            raise ConfigError(f"config file {p} does not exist; give an existing TOML file to -c "
                              f"(see configs/)") from None
        except OSError as e:
            raise ConfigError(f"cannot read config file {p}: {e.strerror}") from None
        if len(raw) > MAX_CONFIG_BYTES:
            raise ConfigError(f"config file {p} is {len(raw)} bytes; a baroins config is a few "
                              f"kB (at most {MAX_CONFIG_BYTES >> 20} MiB): check it is the right "
                              f"file")
        try:
            data = tomllib.loads(raw.decode("utf-8-sig"))     # a BOM (Windows editors) is fine
        except RecursionError:
            raise ConfigError(f"config file {p} nests tables or arrays too deeply; a baroins "
                              f"config has one level of [sections] (see configs/)") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ConfigError(f"config file {p} is not valid TOML "
                              f"({str(e)[:ECHO_CHARS]}); fix the line it names") from None
        cfg = merge(cfg, data, origin=str(p))
    if overrides:
        cfg = merge(cfg, overrides, origin="command line")
    return validate(cfg)


def resolve_config(config=None, overrides: dict | None = None) -> dict:
    """A full, validated config from a TOML path, a (partial or full) nested dict, or None
    (the defaults); ``overrides`` (command-line options) are applied last."""
    if config is None or isinstance(config, (str, Path)):
        return load_config(config, overrides)
    if isinstance(config, Config):        # already resolved: keep what it says was given
        if not overrides and config.validated:
            return config                 # validated once, where it was loaded
        cfg = merge(config, overrides, origin="overrides") if overrides else config
        return validate(cfg)
    if isinstance(config, dict):
        cfg = merge(defaults(), config, origin="config dict")
        if overrides:
            cfg = merge(cfg, overrides, origin="overrides")
        return validate(cfg)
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


def effective_config(cfg: dict, calib) -> dict:
    """cfg with the identified (or defaulted) noise parameters in place: what the filter used."""
    from .core.calibrate import CONFIG_KEY

    out = Config({k: dict(v) for k, v in cfg.items()})
    out.user_set = getattr(cfg, "user_set", frozenset())
    if calib is not None:
        for name, e in calib.estimates.items():
            if name in CONFIG_KEY and e.source != "config":
                sec, key = CONFIG_KEY[name]
                out[sec][key] = float(e.value)
    return out
