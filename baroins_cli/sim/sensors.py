"""Sensor error models of the simulator (pure numpy/scipy; no I/O).

- Accelerometer: body-frame constant bias + white noise of a given density, plus an optional
  constant specific-force error along NED down (the paper's Delta-A).
- Barometer: the paper's second-order Gauss-Markov error from the exact discretisation of the
  shaping filter (``core.gauss_markov``), generated with ``scipy.signal.lfilter`` on the
  equivalent ARMA(2,1) form (bit-for-bit the same recurrence as ``gauss_markov.simulate``, up to
  rounding), plus white noise.  Pressure by ISA with the ground pressure.
- Reference (GPS-like) altitude: white noise plus a random walk.
"""
from __future__ import annotations

import functools

import numpy as np

from ..core.gauss_markov import GaussMarkov2, _psd_sqrt
from ..io.common import ISA_EXP, ISA_LAPSE_K_PER_M, ISA_P0_PA, ISA_T0_K


def gauss_markov2_fast(model: GaussMarkov2, n: int, dt_s: float,
                       rng: np.random.Generator) -> np.ndarray:
    """n samples of the stationary second-order Gauss-Markov process, shape (n, 2).

    The same random draws, in the same order, and the same recurrence as
    :func:`baroins_cli.core.gauss_markov.simulate` (x[k] = Phi x[k-1] + w[k], x[0] ~ P_inf), but
    vectorised.  Writing w[0] := x[0] and x[-1] := 0, each state is an ARMA filter of the
    driving noise: with a(z) = det(I - Phi z^-1) = 1 - tr(Phi) z^-1 + det(Phi) z^-2,

        x0 = [(1 - Phi11 z^-1) w0 + Phi01 z^-1 w1] / a(z)
        x1 = [Phi10 z^-1 w0 + (1 - Phi00 z^-1) w1] / a(z)

    (the adjugate of I - Phi z^-1), which ``scipy.signal.lfilter`` runs in C.
    """
    from scipy.signal import lfilter

    if n <= 0:
        return np.zeros((0, 2))
    Phi, Lq, Lp = _discretized(model, float(dt_s))
    w = rng.standard_normal((n, 2)) @ Lq.T
    w[0] = Lp @ rng.standard_normal(2)
    a = np.array([1.0, -np.trace(Phi), np.linalg.det(Phi)])
    p00, p01, p10, p11 = Phi.ravel()
    x = np.empty((n, 2))
    x[:, 0] = lfilter([1.0, -p11], a, w[:, 0]) + lfilter([0.0, p01], a, w[:, 1])
    x[:, 1] = lfilter([0.0, p10], a, w[:, 0]) + lfilter([1.0, -p00], a, w[:, 1])
    return x


@functools.lru_cache(maxsize=64)
def _discretized(model: GaussMarkov2, dt_s: float):
    """(Phi, chol(Q), chol(P_inf)) of the model over dt_s (cached: expm and Lyapunov solves)."""
    Phi, Q = model.discretize(dt_s)
    Lq = _psd_sqrt(Q)
    Lp = _psd_sqrt(model.stationary_cov())
    for a in (Phi, Lq, Lp):
        a.setflags(write=False)
    return Phi, Lq, Lp


def isa_pressure_pa(alt_rel_m, ground_pressure_pa: float) -> np.ndarray:
    """ISA pressure at ``alt_rel_m`` above the ground-pressure level: the exact inverse of
    :func:`baroins_cli.io.common.pressure_to_alt_m` with the same ground pressure, i.e.
    p = p_g (1 - L h / T_g)^(1/e) with T_g = T0 (p_g/p0)^e the ISA temperature there."""
    h = np.asarray(alt_rel_m, dtype=float)
    t_g = isa_ground_temp_k(ground_pressure_pa)
    return ground_pressure_pa * (1.0 - ISA_LAPSE_K_PER_M * h / t_g) ** (1.0 / ISA_EXP)


def isa_ground_temp_k(ground_pressure_pa: float) -> float:
    """ISA temperature at the level of the given pressure, K."""
    return ISA_T0_K * (ground_pressure_pa / ISA_P0_PA) ** ISA_EXP


def isa_standard_pressure_pa(alt_amsl_m) -> np.ndarray:
    """Standard-atmosphere pressure at an AMSL altitude (sea level 101325 Pa, 288.15 K)."""
    return isa_pressure_pa(alt_amsl_m, ISA_P0_PA)


def isa_temperature_c(alt_rel_m, ground_pressure_pa: float = ISA_P0_PA) -> np.ndarray:
    """ISA temperature (deg C) at ``alt_rel_m`` above the ground-pressure level."""
    t_g = isa_ground_temp_k(ground_pressure_pa)
    return t_g - ISA_LAPSE_K_PER_M * np.asarray(alt_rel_m, dtype=float) - 273.15


def random_walk(n: int, dt_s: float, std_per_sqrt_s: float, rng: np.random.Generator) -> np.ndarray:
    """A random walk starting at 0 with increments N(0, std^2 dt)."""
    if n == 0:
        return np.zeros(0)
    steps = rng.standard_normal(n) * std_per_sqrt_s * np.sqrt(dt_s)
    steps[0] = 0.0
    return np.cumsum(steps)
