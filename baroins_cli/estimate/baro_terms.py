"""The terms of the baro's physics coefficients (the parameter table's rows thrust_pa,
wcf_*, ground_offset_m, temp_coef_m_per_c; estimate/params.py): their regressors, built by
core/physics.py from the aligned inputs on the baro epochs, and the ground effect's offset.

Kept apart from estimate/physics.py (the likelihood-ratio test that adopts them) because the
parameter table imports this module to build its rows.
"""
from __future__ import annotations

import numpy as np

from ..core import physics as CP

#: the ground term's regressor: the height above ground on the epochs (m, >= 0)
HAG_REGRESSOR = "hag_m"
#: the order the baro's offset sums the terms in: core/physics.regressors' (its air velocity's
#: directions fwd, bck, rgt, lft, dn, up), the ground effect last
SUM_ORDER = ("thrust_pa", "wcf_fwd", "wcf_bck", "wcf_rgt", "wcf_lft", "wcf_dn", "wcf_up",
             "temp_coef_m_per_c", "ground_offset_m")
#: the ground effect's height scale is never below this (m)
MIN_GROUND_HEIGHT_M = 1e-3


def physics_inputs(inp) -> CP.PhysicsInputs:
    """core.physics.PhysicsInputs from the AlignedInputs' fields (None for what it lacks)."""
    g = lambda k: getattr(inp, k, None)          # noqa: E731
    return CP.PhysicsInputs(t_thrust_s=g("t_thrust_s"), thrust_norm=g("thrust_norm"),
                            t_air_s=g("t_air_s"), air_body_mps=g("air_body_mps"),
                            baro_temp_c=g("baro_temp_c"), baro_pressure_pa=g("baro_pressure_pa"),
                            t_hag_s=g("t_hag_s"), hag_m=g("hag_m"))


def _all(src) -> dict:
    """core/physics.regressors of a RegressorSource, computed once per source."""
    def make():
        return CP.regressors(src.tau_s, src.z_m, src.lat_deg, src.alt_offset_m,
                             physics_inputs(src.inputs), ground_height_m=src.params.ground_height_m,
                             max_gap_s=src.max_gap_s)
    return src.cached("physics", make)


def regressor(name: str):
    """The builder of one regressor (a Term's ``regressors`` entry): core/physics.py's of that
    coefficient, or the height above ground (HAG_REGRESSOR).  None where the log lacks the
    input, or where the source carries no noise values (fit: the physics terms are fuse's)."""
    key = CP.HAG if name == HAG_REGRESSOR else name

    def build(src):
        if src.params is None:
            return None
        return _all(src).get(key)
    return build


def ground_offset(regs: dict, p) -> np.ndarray:
    """The ground effect's baro altitude error: ground_offset_m exp(-hag / ground_height_m)."""
    return p.ground_offset_m * np.exp(-regs[HAG_REGRESSOR] / max(p.ground_height_m,
                                                               MIN_GROUND_HEIGHT_M))


def has_measured_height(inp) -> bool:
    """The log measures the height above ground (a rangefinder): only then is the ground
    effect determined (from the baro the height is as wrong as the baro's own error)."""
    return getattr(inp, "hag_m", None) is not None
