"""Maximum likelihood of the Gauss-Markov baro-error model from the error series itself.

Model (per gap-free segment, sample spacing dt):
    x_k = Phi x_{k-1} + w_k,   w_k ~ N(0, Q)          (GaussMarkov2.discretize: exact)
    y_k = x_k[0] + v_k,        v_k ~ N(0, r)          (white baro noise, r = white_noise_std^2)
with x_0 ~ N(0, P_inf) (stationary covariance) at the start of every segment.  The exact
Gaussian log-likelihood is the prediction-error decomposition of a Kalman filter:

    log L = -1/2 sum_k [ log(2 pi S_k) + nu_k^2 / S_k ],   nu_k = y_k - x_pred[0],  S_k = P_pred[0,0] + r

It is maximised over log(sigma2, beta, omega, r) (omega dropped for the first order) with
scipy.optimize; the confidence intervals come from the observed information, the numerical
Hessian of -log L in the log-parameters (so the intervals are asymmetric in the parameters).

The filter loop is compiled with numba (72 000 samples take well under a millisecond).

References: Harvey, Forecasting, Structural Time Series Models and the Kalman Filter (1989),
sec. 3.4; Durbin & Koopman, Time Series Analysis by State Space Methods, 2nd ed., sec. 7.2.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._jit import njit
from ._nb import gm2_discretize
from .gauss_markov import GaussMarkov2
from .stats import Z95


@njit(cache=True)
def _kf_loglik(y, starts, ends, phi, q, p0, r):
    """Sum of the innovations log-likelihood over segments y[starts[i]:ends[i]].

    Once the predicted covariance stops changing (relative change < 1e-12: the Riccati
    recursion has converged to rounding), the gain and innovation variance are frozen; the
    remaining steps are the same filter without the covariance arithmetic.
    """
    ll = 0.0
    p00_, p01_, p10_, p11_ = phi[0, 0], phi[0, 1], phi[1, 0], phi[1, 1]
    q00, q01, q11 = q[0, 0], q[0, 1], q[1, 1]
    log2pi = np.log(2.0 * np.pi)
    for s in range(starts.shape[0]):
        x0 = 0.0
        x1 = 0.0
        P00 = p0[0, 0]
        P01 = p0[0, 1]
        P11 = p0[1, 1]
        steady = False
        S = 1.0
        k0 = 0.0
        k1 = 0.0
        logS = 0.0
        for k in range(starts[s], ends[s]):
            if k > starts[s]:
                nx0 = p00_ * x0 + p01_ * x1
                nx1 = p10_ * x0 + p11_ * x1
                x0 = nx0
                x1 = nx1
                if not steady:
                    # P = Phi P Phi' + Q
                    a00 = p00_ * P00 + p01_ * P01
                    a01 = p00_ * P01 + p01_ * P11
                    a10 = p10_ * P00 + p11_ * P01
                    a11 = p10_ * P01 + p11_ * P11
                    n00 = a00 * p00_ + a01 * p01_ + q00
                    n01 = a00 * p10_ + a01 * p11_ + q01
                    n11 = a10 * p10_ + a11 * p11_ + q11
                    if (abs(n00 - P00) <= 1e-12 * abs(n00) and abs(n01 - P01) <= 1e-12 * (abs(n01) + abs(n00))
                            and abs(n11 - P11) <= 1e-12 * (abs(n11) + abs(n00))):
                        steady = True
                    P00 = n00
                    P01 = n01
                    P11 = n11
            if not steady:
                S = P00 + r
                logS = np.log(S)
                k0 = P00 / S
                k1 = P01 / S
            nu = y[k] - x0
            ll -= 0.5 * (log2pi + logS + nu * nu / S)
            x0 = x0 + k0 * nu
            x1 = x1 + k1 * nu
            if not steady:
                # P = P - K S K'  (symmetric form)
                n00 = P00 - k0 * P00
                n01 = P01 - k0 * P01
                n11 = P11 - k1 * P01
                P00 = n00
                P01 = n01
                P11 = n11
    return ll


def loglik(segments_y, starts, ends, sigma2_m2: float, beta_per_s: float,
           omega_rad_per_s: float, white_var_m2: float, dt_s: float) -> float:
    """Exact Gaussian log-likelihood of the model for the concatenated segments.

    Parameters
    ----------
    segments_y : (n,) float array, the concatenated (demeaned) baro error, m
    starts, ends : int arrays, segment k is segments_y[starts[k]:ends[k]]
    sigma2_m2, beta_per_s, omega_rad_per_s : model parameters
    white_var_m2 : float, white-noise variance r, m^2
    dt_s : float, sample spacing inside segments, s
    """
    m = GaussMarkov2(sigma2_m2, beta_per_s, omega_rad_per_s)
    # the exact Van Loan discretisation of GaussMarkov2.discretize, in numba (no BLAS)
    phi, q = gm2_discretize(m.beta_per_s, m.alpha_per_s, m.q_psd, float(dt_s))
    p0 = _stationary_cov(m)
    return float(_kf_loglik(segments_y, starts, ends, phi, q, p0, float(white_var_m2)))


def _stationary_cov(m: GaussMarkov2) -> np.ndarray:
    """Closed-form P_inf of the shaping filter (P00 = sigma2; avoids a Lyapunov solve)."""
    # For x1' = x2 + w, x2' = -a^2 x1 - 2b x2 + (a - 2b) w with PSD q = 2 b s2 the stationary
    # covariance is P00 = s2, P01 = s2 (a - 2b)/2 ... solved generally to stay exact:
    a = m.alpha_per_s
    b = m.beta_per_s
    q = m.q_psd
    g1, g2 = 1.0, a - 2.0 * b
    # Lyapunov F P + P F' + G G' q = 0 for 2x2: unknowns P00, P01, P11
    # row (0,0): 2 P01 + g1^2 q = 0
    # row (0,1): P11 - a^2 P00 - 2b P01 + g1 g2 q = 0
    # row (1,1): -2 a^2 P01 - 4 b P11 + g2^2 q = 0
    P01 = -0.5 * g1 * g1 * q
    P11 = (g2 * g2 * q - 2.0 * a * a * P01) / (4.0 * b)
    P00 = (P11 - 2.0 * b * P01 + g1 * g2 * q) / (a * a)
    return np.array([[P00, P01], [P01, P11]])


@dataclass(frozen=True)
class MleFit:
    """Maximum-likelihood fit.

    ``cov_log`` is the inverse observed information in the log-parameters (log sigma2,
    log beta, [log omega], log r); ``ci`` maps parameter name -> (lo, hi) 95 %.
    """

    sigma2_m2: float
    beta_per_s: float
    omega_rad_per_s: float
    white_var_m2: float
    loglik: float
    aic: float
    first_order: bool
    cov_log: np.ndarray
    ci: dict
    se: dict
    n_samples: int
    n_evals: int
    converged: bool
    message: str = ""
    notes: list = field(default_factory=list)
    at_bound: tuple = ()


def _hessian(f, x, h):
    """Central-difference Hessian of f at x with steps h (array)."""
    n = len(x)
    H = np.zeros((n, n))
    f0 = f(x)
    for i in range(n):
        ei = np.zeros(n)
        ei[i] = h[i]
        H[i, i] = (f(x + ei) - 2 * f0 + f(x - ei)) / h[i] ** 2
        for j in range(i + 1, n):
            ej = np.zeros(n)
            ej[j] = h[j]
            H[i, j] = H[j, i] = (f(x + ei + ej) - f(x + ei - ej) - f(x - ei + ej)
                                 + f(x - ei - ej)) / (4 * h[i] * h[j])
    return H


def _stacked(segments, demean: bool):
    """(the segments end to end, their starts, their ends), the common mean removed."""
    segs = [np.asarray(s, dtype=float) for s in segments if len(s) > 0]
    y = np.concatenate(segs)
    if demean:
        y = y - y.mean()
    lens = np.array([len(s) for s in segs], dtype=np.int64)
    ends = np.cumsum(lens)
    return y, ends - lens, ends


def _start_and_bounds(y, dt_s: float, start, first_order: bool):
    """(x0, bounds) in log-parameters: the start with non-positive entries replaced by sane
    values, bounds that keep the optimiser inside physically meaningful values."""
    n = int(len(y))
    var_y = float(np.var(y)) if n > 1 else 1.0
    s2, b, om, r = start
    s2 = s2 if s2 > 0 else 0.5 * var_y
    b = b if b > 0 else 0.1
    r = r if r > 0 else max(0.05 * var_y, 1e-12)
    om = om if om > 0 else 0.5 * b
    span = max(n * dt_s, dt_s)
    if first_order:
        x0 = np.log([s2, b, r])
    else:
        x0 = np.log([s2, b, om, r])
    lo_b, hi_b = np.log(1e-3 / span), np.log(10.0 / dt_s)
    bounds = [(np.log(var_y * 1e-8 + 1e-300), np.log(var_y * 1e3 + 1e-300)), (lo_b, hi_b)]
    if not first_order:
        bounds.append((np.log(1e-4 / span), np.log(np.pi / dt_s)))
    bounds.append((np.log(var_y * 1e-10 + 1e-300), np.log(var_y * 1e3 + 1e-300)))
    x0 = np.clip(x0, [bd[0] for bd in bounds], [bd[1] for bd in bounds])
    return x0, bounds


def _unpack(x, first_order: bool):
    """(sigma2, beta, omega, white variance) of log-parameters x."""
    e = np.exp(x)
    if first_order:
        return e[0], e[1], 0.0, e[2]
    return e[0], e[1], e[2], e[3]


def _minimise(nll, x0, bounds):
    """L-BFGS-B, polished with Nelder-Mead when it stopped on a flat patch: (result, x)."""
    from scipy.optimize import minimize

    sol = minimize(nll, x0, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": 400, "ftol": 1e-13, "gtol": 1e-7, "eps": 1e-6})
    x = sol.x
    if not sol.success:
        sol2 = minimize(nll, x, method="Nelder-Mead",
                        options={"xatol": 1e-7, "fatol": 1e-7, "maxiter": 2000})
        if sol2.fun <= sol.fun:
            sol, x = sol2, sol2.x
    return sol, x


def _covariance(H, notes):
    """The log-parameters' covariance (pinv where the information is singular, noted)."""
    try:
        cov_log = np.linalg.inv(H)
        if not np.all(np.isfinite(cov_log)) or np.any(np.diag(cov_log) <= 0):
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        cov_log = np.linalg.pinv(H)
        notes.append("observed information is singular: some parameter is not identified; "
                     "intervals are unreliable")
    return cov_log


def _intervals(p, x, bounds, se_log, first_order: bool, notes):
    """(ci, se, at_bound) of each parameter: 95 % intervals in log coordinates, none for one
    at the edge of the search range or with an unbounded sd."""
    names = ["sigma2_m2", "beta_per_s"] + ([] if first_order else ["omega_rad_per_s"]) + ["white_var_m2"]
    at_bound = [nm for i, nm in enumerate(names)
                if min(x[i] - bounds[i][0], bounds[i][1] - x[i]) < 1e-3]
    if at_bound:
        notes.append(f"{', '.join(at_bound)} at the edge of the search range (not identified "
                     f"by this record): no interval for it")
    vals = {"sigma2_m2": p[0], "beta_per_s": p[1], "omega_rad_per_s": p[2], "white_var_m2": p[3]}
    ci, se = {}, {}
    for i, nm in enumerate(names):
        v = vals[nm]
        if nm in at_bound or not np.isfinite(se_log[i]) or se_log[i] > 50:
            ci[nm] = (0.0, float("nan")) if nm != "beta_per_s" else (float("nan"), float("nan"))
            se[nm] = float("nan")
            continue
        ci[nm] = (float(v * np.exp(-Z95 * se_log[i])), float(v * np.exp(Z95 * se_log[i])))
        se[nm] = float(v * se_log[i])
    if first_order:
        ci["omega_rad_per_s"] = (0.0, 0.0)
        se["omega_rad_per_s"] = 0.0
    return ci, se, at_bound


def fit_mle(segments, dt_s: float, start: tuple[float, float, float, float], *,
            first_order: bool = False, demean: bool = True) -> MleFit:
    """Maximise the innovations likelihood over log-parameters.

    Parameters
    ----------
    segments : list of 1-D arrays
        Gap-free, regularly sampled pieces of the baro error, m.
    dt_s : float
        Sample spacing inside the segments, s.
    start : (sigma2_m2, beta_per_s, omega_rad_per_s, white_var_m2)
        Starting point (e.g. the ACF fit).  Non-positive entries are replaced by sane values.
    first_order : bool
        omega fixed at 0.
    demean : bool
        Remove the common mean first (the datum offset).

    Returns
    -------
    MleFit
    """
    y, starts, ends = _stacked(segments, demean)
    x0, bounds = _start_and_bounds(y, dt_s, start, first_order)
    evals = [0]

    def nll(x):
        evals[0] += 1
        p = _unpack(x, first_order)
        try:
            v = -loglik(y, starts, ends, p[0], p[1], p[2], p[3], dt_s)
        except (ValueError, np.linalg.LinAlgError, ZeroDivisionError):
            return 1e300
        return v if np.isfinite(v) else 1e300

    sol, x = _minimise(nll, x0, bounds)
    f_opt = float(nll(x))
    H = _hessian(nll, x, np.full(len(x), 2e-3))
    notes = []
    cov_log = _covariance(H, notes)
    se_log = np.sqrt(np.clip(np.diag(cov_log), 0.0, None))
    p = _unpack(x, first_order)
    ci, se, at_bound = _intervals(p, x, bounds, se_log, first_order, notes)
    k = len(x)
    return MleFit(sigma2_m2=float(p[0]), beta_per_s=float(p[1]), omega_rad_per_s=float(p[2]),
                  white_var_m2=float(p[3]), loglik=-f_opt, aic=2 * f_opt + 2 * k,
                  first_order=first_order, cov_log=cov_log, ci=ci, se=se, n_samples=int(len(y)),
                  n_evals=evals[0], converged=bool(sol.success), message=str(sol.message),
                  notes=notes, at_bound=tuple(at_bound))
