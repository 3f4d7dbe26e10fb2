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
        "model": (str, "paper+bias", "paper | paper+bias | loop3 (small-UAV default: paper+bias)"),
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
        "method": (str, "acf", "acf | mle"),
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

MODELS = ("paper", "paper+bias", "loop3")


def defaults() -> dict[str, dict[str, Any]]:
    """A fresh nested dict of every key's default."""
    return {sec: {k: copy.deepcopy(v[1]) for k, v in keys.items()} for sec, keys in SCHEMA.items()}


def _nearest(name: str, options) -> str:
    m = difflib.get_close_matches(name, list(options), n=1, cutoff=0.0)
    return m[0] if m else ""


def _coerce(section: str, key: str, value: Any) -> Any:
    typ, _, _ = SCHEMA[section][key]
    where = f"{section}.{key}"
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key {where} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"config key {where} must be finite, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key {where} must be a whole number, got {value!r}")
        return value
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key {where} must be true or false, got {value!r}")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key {where} must be a string, got {value!r}")
        return value
    if typ is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"config key {where} must be a table, got {value!r}")
        return dict(value)
    return value  # pragma: no cover


def validate(cfg: dict) -> dict:
    """Check value ranges that span keys; return cfg."""
    be = cfg["baro_error"]
    for k in ("sigma2_m2", "beta_per_s"):
        if be[k] <= 0:
            raise ConfigError(f"config key baro_error.{k} must be > 0, got {be[k]}")
    if be["omega_rad_per_s"] < 0 or be["white_noise_std_m"] <= 0:
        raise ConfigError("config keys baro_error.omega_rad_per_s must be >= 0 and "
                          "baro_error.white_noise_std_m > 0")
    if cfg["accelerometer"]["psd_m2_per_s3"] <= 0:
        raise ConfigError("config key accelerometer.psd_m2_per_s3 must be > 0")
    model = cfg["filter"]["model"]
    if model not in MODELS:
        raise ConfigError(f"config key filter.model is {model!r}; use one of {', '.join(MODELS)}")
    if cfg["filter"]["ground_effect_mode"] not in ("deweight", "skip"):
        raise ConfigError("config key filter.ground_effect_mode must be 'deweight' or 'skip'")
    if cfg["fit"]["method"] not in ("acf", "mle"):
        raise ConfigError("config key fit.method must be 'acf' or 'mle'")
    return cfg


class Config(dict):
    """A full config (section -> key -> value) that remembers which keys a file, a dict or the
    command line set (``user_set``: {(section, key)}), as opposed to the defaults: the
    self-calibration identifies exactly the noise parameters nobody set."""

    user_set: frozenset = frozenset()


def user_set(cfg: dict) -> frozenset:
    """The (section, key) pairs of cfg that were given, not defaulted."""
    return getattr(cfg, "user_set", frozenset())


def merge(base: dict, overrides: dict, origin: str = "config") -> dict:
    """Merge a nested dict of overrides into base, checking every key against the schema."""
    out = Config(copy.deepcopy(dict(base)))
    given = set(user_set(base))
    for sec, body in overrides.items():
        if sec not in SCHEMA:
            raise ConfigError(f"unknown config section [{sec}] in {origin}; did you mean "
                              f"[{_nearest(sec, SCHEMA)}]?")
        if not isinstance(body, dict):
            raise ConfigError(f"[{sec}] in {origin} must be a table of keys")
        for key, value in body.items():
            if key not in SCHEMA[sec]:
                raise ConfigError(f"unknown config key {sec}.{key} in {origin}; did you mean "
                                  f"{sec}.{_nearest(key, SCHEMA[sec])}?")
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
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ConfigError(f"config file {p} is not valid TOML ({e}); fix the line it names") from None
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
