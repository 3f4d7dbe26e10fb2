"""Gravity direction in the body frame from gyro and accelerometer, for logs without attitude.

Only the down direction d (NED down expressed in body axes, the third row of the body-to-NED
rotation) matters for the vertical specific force f_down = d . f_body, so yaw is never needed.

Propagation: a vector fixed in the navigation frame moves in body axes as d' = -omega x d;
each step rotates d by the angle -|omega| dt about omega (exact for constant rate).
Correction (complementary, Mahony-style proportional term): the accelerometer's down
direction m = -f/|f| (right when the vehicle does not accelerate) pulls d towards it,
d' += k (m - (d.m) d), with k = 1/tau_s; samples whose |f| differs from g by more than
accel_gate_mps2 are not used for the correction.

Reference: R. Mahony, T. Hamel, J.-M. Pflimlin, "Nonlinear complementary filters on the
special orthogonal group", IEEE TAC 53(5), 2008 (the tilt-only reduction of eq. 13).
"""
from __future__ import annotations

import numpy as np

from ._jit import njit
from .gravity import G0_MPS2


@njit(cache=True)
def _tilt_loop(t, f, w, d0, k, g, gate):
    n = t.shape[0]
    out = np.empty((n, 3))
    d = d0.copy()
    out[0] = d
    for i in range(1, n):
        dt = t[i] - t[i - 1]
        # rotate d by -omega dt (mean rate over the step), Rodrigues' formula
        wx = 0.5 * (w[i, 0] + w[i - 1, 0])
        wy = 0.5 * (w[i, 1] + w[i - 1, 1])
        wz = 0.5 * (w[i, 2] + w[i - 1, 2])
        th = np.sqrt(wx * wx + wy * wy + wz * wz) * dt
        if th > 1e-12:
            ax, ay, az = -wx * dt / th, -wy * dt / th, -wz * dt / th
            c, s = np.cos(th), np.sin(th)
            dot = ax * d[0] + ay * d[1] + az * d[2]
            cx = ay * d[2] - az * d[1]
            cy = az * d[0] - ax * d[2]
            cz = ax * d[1] - ay * d[0]
            d0_ = d[0] * c + cx * s + ax * dot * (1 - c)
            d1_ = d[1] * c + cy * s + ay * dot * (1 - c)
            d2_ = d[2] * c + cz * s + az * dot * (1 - c)
            d[0], d[1], d[2] = d0_, d1_, d2_
        fn = np.sqrt(f[i, 0] ** 2 + f[i, 1] ** 2 + f[i, 2] ** 2)
        if fn > 0 and abs(fn - g) < gate:
            m0, m1, m2 = -f[i, 0] / fn, -f[i, 1] / fn, -f[i, 2] / fn
            dm = d[0] * m0 + d[1] * m1 + d[2] * m2
            a = min(k * dt, 1.0)
            d[0] += a * (m0 - dm * d[0])
            d[1] += a * (m1 - dm * d[1])
            d[2] += a * (m2 - dm * d[2])
        nd = np.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        d /= nd
        out[i] = d
    return out


def down_from_gyro(t_s, f_body_mps2, gyr_radps, tau_s: float = 2.0, g_mps2: float = G0_MPS2,
                   accel_gate_mps2: float = 2.0) -> np.ndarray:
    """(n, 3) down direction in body axes estimated from gyro + accelerometer.

    Parameters
    ----------
    t_s : (n,) seconds, strictly increasing
    f_body_mps2 : (n, 3) body FRD specific force
    gyr_radps : (n, 3) body angular rate, rad/s
    tau_s : correction time constant, seconds
    """
    t = np.ascontiguousarray(t_s, dtype=np.float64)
    f = np.ascontiguousarray(f_body_mps2, dtype=np.float64)
    w = np.ascontiguousarray(gyr_radps, dtype=np.float64)
    n0 = max(1, int(np.searchsorted(t, t[0] + 1.0)))
    m = -f[:n0].mean(axis=0)
    d0 = m / np.linalg.norm(m)
    return _tilt_loop(t, f, w, d0, 1.0 / tau_s, g_mps2, accel_gate_mps2)
