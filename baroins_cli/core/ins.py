"""Free-inertial vertical channel: altitude and vertical speed from specific force along down.

Mechanisation (up-positive altitude h, vertical speed v):
    v' = -f_down - g(lat, h_ins)
    h' = v
f_down is the specific force along NED down (about -g at rest).  Gravity is WGS-84 normal
gravity at the INS's *own* altitude: an altitude error lowers the computed gravity, which
accelerates the error further -- the unstable vertical channel (paper sec. 1.1).

Integration: trapezoidal in f over each step, gravity at the mid-step predicted altitude.
This reference loop is plain Python/numpy; fast paths must agree with it to 1e-9 m.
"""
from __future__ import annotations

import numpy as np

from .gravity import gravity_mps2


def free_inertial(t_s, f_down_mps2, h0_m: float, v0_mps: float = 0.0, lat_deg: float = 45.0,
                  g_const: float | None = None):
    """Integrate the free (uncorrected) vertical channel.

    Parameters
    ----------
    t_s : (n,) array, seconds, strictly increasing
    f_down_mps2 : (n,) array, specific force along NED down, m/s^2
    h0_m, v0_mps : initial altitude (m, up) and vertical speed (m/s, up)
    lat_deg : latitude for normal gravity
    g_const : if given, hold gravity constant at this value (m/s^2) instead of g(h)

    Returns
    -------
    h_m, v_mps : (n,) arrays
    """
    t = np.asarray(t_s, dtype=float)
    f = np.asarray(f_down_mps2, dtype=float)
    n = len(t)
    h = np.empty(n)
    v = np.empty(n)
    h[0], v[0] = h0_m, v0_mps
    for k in range(n - 1):
        dt = t[k + 1] - t[k]
        hm = h[k] + 0.5 * v[k] * dt
        g = g_const if g_const is not None else gravity_mps2(lat_deg, hm)
        a = -0.5 * (f[k] + f[k + 1]) - g
        v[k + 1] = v[k] + a * dt
        h[k + 1] = h[k] + 0.5 * (v[k] + v[k + 1]) * dt
    return h, v
