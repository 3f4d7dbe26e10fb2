"""The config, read once into what the computations below take: pipeline/ builds the
parameters before handing them down (estimate/ and core/ read no config).

:func:`fuse_settings` -> estimate/fuse.FuseSettings, :func:`fit_settings` ->
estimate/statespace.FitSettings; :func:`noise_params` and :func:`free_parameters` the noise
model's part of both.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from ..config import Config, resolve_config
from ..core.stats import gate_threshold
from ..estimate import params as T

if TYPE_CHECKING:
    from ..estimate.engine import Prior


def noise_params(cfg):
    """The NoiseParams of a full config (or what config.resolve_config takes): every row of
    the parameter table with a config key at the config's value, the others at the table's."""
    cfg = resolve_config(cfg)
    return T.NoiseParams(**{p.name: getattr(getattr(cfg, p.section), p.key)
                            for p in T.PARAMS if p.in_config})


def free_parameters(cfg: Config) -> tuple[str, ...]:
    """The parameters that self-calibration identifies: the config keys it leaves out, and the
    table's rows that are no config key (the reference's own are added where there is one,
    estimate/plans.py); none with filter.calibrate = "off"."""
    if cfg.filter.calibrate != "auto":
        return ()
    given = cfg.user_set
    return tuple(p.name for p in T.PARAMS
                 if p.identified and ((p.in_config and (p.section, p.key) not in given)
                                      or (not p.in_config and p.needs != T.REFERENCE)))


def prior(cfg: Config) -> Prior:
    """The initial stds of the filter ([filter] init_*, the accelerometer bias's)."""
    from ..estimate.engine import Prior   # numba: not at import (pipeline/readahead.py)

    fl = cfg.filter
    return Prior(init_alt_std_m=fl.init_alt_std_m, init_vz_std_mps=fl.init_vz_std_mps,
                 bias_init_std_mps2=cfg.accelerometer.bias_init_std_mps2)


def fuse_settings(cfg, model: str | None = None, smooth: bool | None = None):
    """estimate/fuse.FuseSettings of a config (``model``, ``smooth``: overrides)."""
    from ..estimate.fuse import FuseSettings

    cfg = resolve_config(cfg)       # a Config as it is: validated where it was built
    fl = cfg.filter
    return FuseSettings(
        model=model or fl.model, smooth=fl.smooth if smooth is None else bool(smooth),
        params=noise_params(cfg), defaults=T.NoiseParams(), free=free_parameters(cfg),
        prior=prior(cfg), gate_nis=gate_threshold(fl.gate_probability), max_reject=2,
        baro_delay_s=fl.baro_delay_s, max_gap_s=fl.max_gap_s, output_rate_hz=fl.output_rate_hz,
        ground_band_m=fl.ground_effect_band_m, ground_skip=fl.ground_effect_mode == "skip",
        ground_scale=fl.ground_effect_scale, loop3_tau_s=fl.loop3_tau_s)


def fit_settings(cfg):
    """estimate/statespace.FitSettings of a config: its model, prior, baro delay and gap rule;
    its noise values are the fallback of what the log does not determine."""
    from ..estimate.statespace import FitSettings

    cfg = resolve_config(cfg)
    fl = cfg.filter
    return FitSettings(model=fl.model, defaults=noise_params(cfg), prior=prior(cfg),
                       baro_delay_s=fl.baro_delay_s, max_gap_s=fl.max_gap_s)
