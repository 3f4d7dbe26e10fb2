"""The barometer's own physics: error terms that are functions of what the log records.

The raw static pressure reads (docs/design.md, config ``[baro_error]``)

    p_raw = p_true + thrust_pa * thrust_norm + sum_dir wcf_dir * 0.5 * rho * V_dir^2

with V_dir the positive part of the body-frame (FRD) air-relative velocity along a direction
(fwd = +x, bck = -x, rgt = +y, lft = -y, dn = +z, up = -z) and rho the air density at the baro.
A pressure error dp is a baro altitude error of -dp / (rho g) (the hydrostatic law), so

    baro error (m) = -thrust_pa * thrust_norm / (rho g) - sum_dir wcf_dir * V_dir^2 / (2 g)
                     + ground_offset_m * exp(-hag / ground_height_m)
                     + temp_coef_m_per_c * (T_baro - T_baro at the first sample).

Each term is a coefficient times a known regressor on the baro epochs (metres per unit of the
coefficient): :func:`regressors` builds them; the identification (estimate/physics.py) treats the
coefficients as parameters of the innovation likelihood (the baro measurement corrected by
sum_j c_j u_j), and estimate/engine.py's filter then sees the corrected baro.  Signs as ArduPilot's
``BARO1_THST_SCALE`` / ``BARO1_WCF_*``: a negative coefficient when the baro height rises with
thrust / with speed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gravity import gravity_mps2

#: the linear coefficients, in the order they are identified (config [baro_error] keys)
WCF_DIRS = ("fwd", "bck", "rgt", "lft", "up", "dn")
KEYS = ("thrust_pa",) + tuple(f"wcf_{d}" for d in WCF_DIRS) + ("ground_offset_m",
                                                              "temp_coef_m_per_c")
#: dry air's gas constant, J/(kg K); ISA sea-level density, kg/m^3
R_AIR = 287.05
RHO_ISA = 1.225
#: regressors()'s entry holding the height above ground itself (the ground term is not linear
#: in its height scale: core/vertical.Epochs.baro makes it from this)
HAG = "_hag_m"
#: a regressor is worth identifying when it moves the baro by at least this much (m, its std
#: over the log at the coefficient's typical size, TYPICAL)
MIN_EXCITATION_M = 0.02
TYPICAL = {"thrust_pa": 100.0, "ground_offset_m": 0.3, "temp_coef_m_per_c": 0.05,
           **{f"wcf_{d}": 0.1 for d in WCF_DIRS}}


@dataclass(kw_only=True)
class PhysicsInputs:
    """What the physics terms are functions of, each on its own clock (None: not in the log).
    align.AlignedInputs is one (it adds the rest of the aligned log).

    thrust_norm: normalised thrust 0..1; air_body_mps: (n, 3) air-relative velocity in body FRD
    axes; baro_temp_c / baro_pressure_pa: on the baro epochs; hag_m: height above ground."""

    t_thrust_s: np.ndarray | None = None
    thrust_norm: np.ndarray | None = None
    t_air_s: np.ndarray | None = None
    air_body_mps: np.ndarray | None = None
    baro_temp_c: np.ndarray | None = None
    baro_pressure_pa: np.ndarray | None = None
    t_hag_s: np.ndarray | None = None
    hag_m: np.ndarray | None = None


def air_density(pressure_pa, temp_c, n: int) -> np.ndarray:
    """rho = p / (R T) where both are known and plausible, else the ISA sea-level value."""
    rho = np.full(n, RHO_ISA)
    if pressure_pa is None or temp_c is None:
        return rho
    p = np.asarray(pressure_pa, float)
    t = np.asarray(temp_c, float) + 273.15
    ok = np.isfinite(p) & np.isfinite(t) & (p > 1e4) & (p < 1.2e5) & (t > 200) & (t < 350)
    rho[ok] = p[ok] / (R_AIR * t[ok])
    return rho


def _at(t_epoch, t, x, max_gap_s):
    """x (on t) at the epochs, linear, 0 outside its span and across gaps longer than max_gap_s."""
    from .interp import interp_no_bridge

    if t is None or x is None or len(t) < 2:
        return None
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    ok = np.isfinite(t) & np.isfinite(x) if x.ndim == 1 else np.isfinite(t) & np.isfinite(x).all(1)
    if ok.sum() < 2:
        return None
    o = np.argsort(t[ok], kind="stable")
    v = interp_no_bridge(t_epoch, t[ok][o], x[ok][o], max_gap_s)
    return np.nan_to_num(v, nan=0.0)


def regressors(tau, z, lat_deg: float, alt_offset_m: float, inp: PhysicsInputs,
               ground_height_m: float = 1.0, max_gap_s: float = 1.0,
               ground_level_m: float | None = None) -> dict:
    """Per coefficient key, its regressor on the epochs tau (metres of baro altitude per unit of
    the coefficient), for the terms the log has inputs for.  z: the baro altitude on tau (for
    gravity, and for the height above ground where the log has no rangefinder: z above
    ``ground_level_m``, default the lowest tenth percentile of z)."""
    tau = np.asarray(tau, float)
    z = np.asarray(z, float)
    m = len(tau)
    g = gravity_mps2(lat_deg, z + alt_offset_m)
    rho = air_density(inp.baro_pressure_pa, inp.baro_temp_c, m) if (
        inp.baro_pressure_pa is not None and len(inp.baro_pressure_pa) == m) else np.full(m, RHO_ISA)
    out = {}
    th = _at(tau, inp.t_thrust_s, inp.thrust_norm, max_gap_s)
    if th is not None:
        out["thrust_pa"] = -np.clip(th, 0.0, 1.0) / (rho * g)
    air = _at(tau, inp.t_air_s, inp.air_body_mps, max_gap_s)
    if air is not None:
        air = np.atleast_2d(air)
        if air.shape[0] != m:
            air = air.T
        comps = {"fwd": np.maximum(air[:, 0], 0), "bck": np.maximum(-air[:, 0], 0),
                 "rgt": np.maximum(air[:, 1], 0), "lft": np.maximum(-air[:, 1], 0),
                 "dn": np.maximum(air[:, 2], 0), "up": np.maximum(-air[:, 2], 0)}
        for d, v in comps.items():
            out[f"wcf_{d}"] = -(v * v) / (2.0 * g)
    if inp.baro_temp_c is not None and len(inp.baro_temp_c) == m:
        tc = np.asarray(inp.baro_temp_c, float)
        ok = np.isfinite(tc)
        if ok.sum() >= 2:
            t0 = tc[np.flatnonzero(ok)[0]]
            out["temp_coef_m_per_c"] = np.where(ok, tc - t0, 0.0)
    hag = _at(tau, inp.t_hag_s, inp.hag_m, max_gap_s)
    if hag is None:
        lv = float(np.nanpercentile(z, 10)) if ground_level_m is None else ground_level_m
        hag = np.maximum(z - lv, 0.0)
    out["ground_offset_m"] = np.exp(-np.maximum(hag, 0.0) / max(ground_height_m, 1e-3))
    out[HAG] = np.maximum(hag, 0.0)
    return out


def excited(reg: dict) -> list:
    """The coefficient keys whose regressor moves the baro by MIN_EXCITATION_M or more at the
    coefficient's typical size (TYPICAL): worth identifying on this log."""
    return [k for k in KEYS if k in reg and float(np.std(reg[k])) * TYPICAL[k] >= MIN_EXCITATION_M]


def correction(reg: dict, coeffs: dict) -> np.ndarray | None:
    """sum_j c_j u_j over the coefficients that are set and non-zero (None when none is)."""
    tot = None
    for k, c in coeffs.items():
        if c and k in reg:
            tot = c * reg[k] if tot is None else tot + c * reg[k]
    return tot


def pressure_error_pa(thrust_pa: float, wcf: dict, thrust_norm, air_body_mps, rho) -> np.ndarray:
    """The static-pressure error of the model (Pa): thrust_pa * thrust + sum wcf_dir * q_dir.
    A second, pressure-domain statement of the model, for the tests and the firmware mapping."""
    air = np.atleast_2d(np.asarray(air_body_mps, float))
    comps = {"fwd": np.maximum(air[:, 0], 0), "bck": np.maximum(-air[:, 0], 0),
             "rgt": np.maximum(air[:, 1], 0), "lft": np.maximum(-air[:, 1], 0),
             "dn": np.maximum(air[:, 2], 0), "up": np.maximum(-air[:, 2], 0)}
    dp = thrust_pa * np.asarray(thrust_norm, float)
    for d, v in comps.items():
        dp = dp + wcf.get(d, 0.0) * 0.5 * np.asarray(rho, float) * v * v
    return dp


def baro_alt_error_m(dp_pa, rho, g=9.80665) -> np.ndarray:
    """The baro altitude error of a static-pressure error (hydrostatic, first order)."""
    return -np.asarray(dp_pa, float) / (np.asarray(rho, float) * g)


__all__ = ["KEYS", "PhysicsInputs", "regressors", "excited", "correction", "air_density",
           "pressure_error_pa", "baro_alt_error_m"]
