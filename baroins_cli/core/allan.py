"""Allan deviation of the vertical specific force: accelerometer white noise A and bias instability.

Overlapping Allan variance of a rate signal y_k (m/s^2) sampled every dt (IEEE Std 952-1997,
annex C; IEEE Std 1554-2005):

    theta_k = dt * sum_{i<k} y_i
    AVAR(tau = m dt) = 1 / (2 tau^2 (N - 2m)) * sum_k (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2

For white noise of (two-sided) PSD A, m^2/s^3 -- the continuous-time intensity the Kalman
filter's Q uses (the paper's A in Q(1,1) = A dt^3/3) -- AVAR(tau) = A / tau: the -1/2 slope of
ADEV, and A = N^2 with N = ADEV(1 s) on that slope (the "velocity random walk" coefficient).
A bias random walk of PSD K^2 adds K^2 tau / 3 (the +1/2 slope); bias instability B (flicker)
gives the flat floor ADEV ~ 0.664 B, so B ~ min ADEV / 0.664.

N is read off the -1/2 slope by a weighted non-negative least-squares fit of
AVAR(tau) = N^2/tau + B_f^2 + K^2 tau/3 over the well-estimated taus (tau <= T/8), so a bias
drift or floor at long tau does not bias N; A = N^2 (i.e. the white-noise line at tau = 1 s).

References: IEEE Std 952-1997 annex C; N. El-Sheimy, H. Hou, X. Niu, "Analysis and modeling
of inertial sensors using Allan variance", IEEE TIM 57(1), 2008.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLICKER_FACTOR = 0.664   # ADEV floor = 0.664 * B for flicker (bias instability) noise


def overlapping_adev(y, dt_s: float, m_values=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Overlapping Allan deviation.

    Parameters
    ----------
    y : (N,) array, the rate signal (here specific force, m/s^2), regularly sampled
    dt_s : float, sample spacing, s
    m_values : int array, optional
        Cluster sizes; default about 10 per decade from 1 to N // 4.

    Returns
    -------
    tau_s : (K,) array, seconds
    adev : (K,) array, same unit as y
    n_terms : (K,) int array, number of overlapping differences at each tau
    """
    y = np.asarray(y, dtype=float)
    N = len(y)
    if N < 8:
        raise ValueError(f"only {N} samples for an Allan deviation (need >= 8)")
    if m_values is None:
        m_values = np.unique(np.round(np.logspace(0, np.log10(max(N // 4, 1)), 60)).astype(int))
    m_values = np.asarray([m for m in m_values if 1 <= m <= (N - 1) // 2], dtype=int)
    theta = np.concatenate([[0.0], np.cumsum(y - y.mean())]) * dt_s
    tau = m_values * dt_s
    avar = np.empty(len(m_values))
    nt = np.empty(len(m_values), dtype=int)
    L = len(theta)
    for i, m in enumerate(m_values):
        d = theta[2 * m:] - 2 * theta[m:L - m] + theta[:L - 2 * m]
        nt[i] = len(d)
        avar[i] = np.mean(d * d) / (2.0 * tau[i] ** 2)
    return tau, np.sqrt(avar), nt


@dataclass(frozen=True)
class AllanResult:
    """Accelerometer noise from a stationary segment.

    psd_m2_per_s3 : A = N^2, white specific-force noise PSD (config accelerometer.psd_m2_per_s3)
    n_mps2_per_rthz : N, the white-noise coefficient, m/s^2/sqrt(Hz) (= ADEV of the white part at 1 s)
    psd_ci : (lo, hi) approximate 95 % interval of A from the ADEV confidence at the taus used
    adev_at_1s_mps2 : the measured ADEV at the tau closest to 1 s
    bias_instability_mps2 : min ADEV / 0.664
    bias_instability_tau_s : tau of the ADEV minimum
    bias_rw_psd_m2_per_s5 : K^2 of the fitted +1/2 slope (bias random walk), m^2/s^5
    min_at_end : the ADEV minimum is at the longest tau (segment too short to see the floor)
    tau_s, adev_mps2 : the curve
    duration_s, dt_s, n_samples
    """

    psd_m2_per_s3: float
    n_mps2_per_rthz: float
    psd_ci: tuple
    adev_at_1s_mps2: float
    bias_instability_mps2: float
    bias_instability_tau_s: float
    bias_rw_psd_m2_per_s5: float
    min_at_end: bool
    tau_s: np.ndarray
    adev_mps2: np.ndarray
    duration_s: float
    dt_s: float
    n_samples: int


def allan_noise(y, dt_s: float) -> AllanResult:
    """White-noise PSD A and bias instability of a stationary specific-force record.

    Parameters
    ----------
    y : (N,) array, vertical specific force at rest, m/s^2 (the constant gravity is harmless)
    dt_s : float, sample spacing, s

    Returns
    -------
    AllanResult
    """
    from scipy.optimize import nnls

    y = np.asarray(y, dtype=float)
    T = len(y) * dt_s
    tau, adev, nt = overlapping_adev(y, dt_s)
    avar = adev ** 2
    use = tau <= max(T / 8.0, 2 * dt_s)
    # relative std of an AVAR estimate with n_terms overlapping differences, cluster m:
    # about sqrt(2 / (N/m)) (equivalent number of independent clusters; IEEE 952 C.2)
    m = np.round(tau / dt_s)
    rel = np.sqrt(2.0 * np.maximum(m, 1) / np.maximum(nt, 1) + 1e-6)
    w = 1.0 / (avar[use] * rel[use])
    Amat = np.column_stack([1.0 / tau[use], np.ones(use.sum()), tau[use] / 3.0]) * w[:, None]
    coef, _ = nnls(Amat, avar[use] * w)
    N2, floor2, K2 = coef
    if N2 <= 0:     # no white part resolved: fall back to the shortest tau
        N2 = float(avar[0] * tau[0])
    # approximate CI of A: from the taus dominated by white noise (N2/tau >= other terms)
    white_dom = use & (N2 / tau >= floor2 + K2 * tau / 3.0)
    if white_dom.sum() >= 1:
        # independent-cluster count pooled over the white-dominated octaves ~ N/m at the
        # shortest tau; a chi-square interval with that many degrees of freedom
        dof = float(np.max(nt[white_dom] / np.maximum(m[white_dom], 1)))
        from scipy.stats import chi2

        dof = max(dof, 1.0)
        lo = N2 * dof / chi2.ppf(0.975, dof)
        hi = N2 * dof / chi2.ppf(0.025, dof)
    else:
        lo, hi = float("nan"), float("nan")
    i1 = int(np.argmin(np.abs(np.log(tau / 1.0))))
    imin = int(np.argmin(adev))
    return AllanResult(
        psd_m2_per_s3=float(N2), n_mps2_per_rthz=float(np.sqrt(N2)), psd_ci=(float(lo), float(hi)),
        adev_at_1s_mps2=float(adev[i1]), bias_instability_mps2=float(adev[imin] / FLICKER_FACTOR),
        bias_instability_tau_s=float(tau[imin]), bias_rw_psd_m2_per_s5=float(K2),
        min_at_end=bool(imin == len(adev) - 1), tau_s=tau, adev_mps2=adev, duration_s=float(T),
        dt_s=float(dt_s), n_samples=int(len(y)))


# --------------------------------------------------------------------------- fit's use of it
#: shortest stationary IMU record fit takes the Allan deviation of, s
MIN_ALLAN_S = 8.0


@dataclass(frozen=True)
class AccelFit:
    """Accelerometer noise result.

    allan : AllanResult or None (not estimated: see ``reason``)
    segment_s : (start, end) on the log's clock of the stationary segment used, or None
    segment_source : "auto" (detected before take-off) | "given" (--stationary)
    reason : why it was not estimated ("" when it was)
    """

    allan: object | None
    segment_s: tuple | None
    segment_source: str
    reason: str = ""

    @property
    def psd_m2_per_s3(self) -> float | None:
        return None if self.allan is None else self.allan.psd_m2_per_s3


def accel_noise(ai, have_imu: bool, stationary_s) -> AccelFit:
    """The Allan deviation of the vertical specific force over a stationary segment (given, or
    detected before take-off); ``ai``: AlignedInputs."""
    from ..errors import UsageError
    from .gm_fit import initial_stationary

    accel = AccelFit(None, None, "auto", "no specific force in the log")
    if have_imu:
        if stationary_s is not None:
            s0, s1 = float(stationary_s[0]), float(stationary_s[1])
            if not s1 > s0:
                raise UsageError(f"--stationary {s0}:{s1}: the end must be after the start")
            src = "given"
            seg = (s0, s1)
        else:
            src = "auto"
            seg = initial_stationary(ai.t_s, ai.f_down_mps2, ai.t_baro_s, ai.alt_baro_m,
                                     t_alt_s=ai.t_ref_s, alt_m=ai.alt_ref_m)
        if seg is None:
            accel = AccelFit(None, None, src, "no stationary period before take-off found; give "
                                              "one with --stationary START:END")
        else:
            m = (ai.t_s >= seg[0]) & (ai.t_s <= seg[1]) & np.isfinite(ai.f_down_mps2)
            y, t = ai.f_down_mps2[m], ai.t_s[m]
            dur = float(t[-1] - t[0]) if len(t) > 1 else 0.0
            if dur < MIN_ALLAN_S or len(y) < 16:
                accel = AccelFit(None, seg, src, f"stationary segment {seg[0]:.1f}-{seg[1]:.1f} s "
                                 f"holds {dur:.1f} s of IMU data, need >= {MIN_ALLAN_S:.0f} s; "
                                 f"give a longer one with --stationary START:END")
            else:
                dt = float(np.median(np.diff(t)))
                accel = AccelFit(allan_noise(y, dt), (float(t[0]), float(t[-1])), src)
    return accel
