"""The conventional third-order baro-inertial damping loop (the baseline of ``--model loop3``).

The loop corrects the INS with the baro error e = h_baro - h_ins through three fixed gains:

    h' = v + k1 e,     v' = a_ins - b + k2 e,     b' = -k3 e

With the INS errors (dh, dv, db) and no baro error, the closed loop's characteristic
polynomial is s^3 + k1 s^2 + k2 s + k3.  The critically damped choice puts a triple pole at
-1/tau:  (s + 1/tau)^3  =>  k1 = 3/tau,  k2 = 3/tau^2,  k3 = 1/tau^3.

In the filter it is applied at each baro sample as a fixed gain on z = h_ins - h_baro,
K = [k1 dt, k2 dt, -k3 dt, 0, 0] (Euler over the interval dt since the previous sample;
the sign on the bias state follows kalman.py: b_acc = bias estimate - true bias).  Its error
covariance is propagated with the 5-state model and the Joseph form, which is exact for any
gain, so its alt std and NIS are honest (not optimal).  No gating, no ground-effect handling
and no smoothing: it is the conventional causal loop.

References: W. S. Widnall and P. K. Sinha, "Optimizing the gains of the baro-inertial
vertical channel", AIAA J. Guidance and Control 3(2), 1980 (the paper's ref. 5; the
third-order loop and its gain choices); the same critically damped time-constant
parameterisation is ArduPilot's AP_InertialNav third-order complementary filter
(``_k1_z = 3/tc, _k2_z = 3/tc^2, _k3_z = 1/tc^3``).
"""
from __future__ import annotations


def loop3_gains(tau_s: float) -> tuple[float, float, float]:
    """Critically damped gains (k1 1/s, k2 1/s^2, k3 1/s^3) for the time constant tau_s (s)."""
    if not tau_s > 0:
        raise ValueError("loop3 time constant must be > 0 s")
    return 3.0 / tau_s, 3.0 / tau_s ** 2, 1.0 / tau_s ** 3
