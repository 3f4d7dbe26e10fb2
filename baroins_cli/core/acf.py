"""Empirical autocovariance over gap-free segments and its Gauss-Markov fit (paper sec. 2.1).

The baro error e_k (metres) is given as a list of gap-free, regularly sampled segments with a
common spacing ``dt_s``.  Lag products are accumulated per segment (FFT, zero padded, so no
product spans a gap or wraps around) and divided by the pair counts (unbiased estimator) or by
the total sample count (biased estimator).

The model fitted for lags tau > 0 is

    phi(tau) = sigma2 exp(-beta tau) cos(omega tau)          (second-order Gauss-Markov)

(omega = 0: first order).  At lag 0 the sample variance exceeds phi(0) = sigma2 by the
white-noise variance r, which is read off as gamma_hat(0) - sigma2_hat.

Confidence intervals account for the strong correlation between ACF lags: the fit is a
weighted least-squares (weights from Bartlett's variances), and its covariance is the sandwich
(J'WJ)^-1 J'W Sigma W J (J'WJ)^-1 where Sigma is Bartlett's covariance of the sample
autocovariances evaluated at the fitted model (plus the white noise),

    Cov(g(h), g(k)) ~ (1/n) sum_j [gamma(j) gamma(j+k-h) + gamma(j+k) gamma(j-h)]
                    = (R(k-h) + R(k+h)) / n,    R(m) = sum_j gamma(j) gamma(j+m),

computed for all lag pairs at once from one FFT of the model autocovariance.

References: M. S. Bartlett, "On the theoretical specification and sampling properties of
autocorrelated time-series", JRSS B 8 (1946); Brockwell & Davis, Time Series: Theory and
Methods, 2nd ed., Thm 7.2.1 (Bartlett's formula for autocovariances, eq. 7.2.6 without the
fourth-cumulant term for a Gaussian process); Brown & Hwang (3rd ed.) sec. 2.9 and 3.9.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .stats import Z95
GLS_MIN_SPAN = 20.0     # record length in correlation times (n dt beta) for the GLS stage


@dataclass(frozen=True)
class Autocovariance:
    """Empirical autocovariance of a segmented series.

    lag_s : (L+1,) array, seconds (k * dt_s)
    acov_m2 : (L+1,) array, m^2, the chosen estimator
    pairs : (L+1,) int array, number of lag products summed at each lag
    n_samples : int, total samples in all segments
    dt_s : float, sample spacing, s
    estimator : "unbiased" | "biased"
    mean_m : float, the mean removed, m
    """

    lag_s: np.ndarray
    acov_m2: np.ndarray
    pairs: np.ndarray
    n_samples: int
    dt_s: float
    estimator: str
    mean_m: float

    @property
    def acorr(self) -> np.ndarray:
        """Normalised autocorrelation (acov / acov[0])."""
        return self.acov_m2 / self.acov_m2[0]


def autocovariance(segments, dt_s: float, max_lag: int, *, estimator: str = "unbiased",
                   demean: bool = True) -> Autocovariance:
    """Autocovariance of a series made of gap-free segments, FFT-based.

    Parameters
    ----------
    segments : list of 1-D arrays
        Gap-free, regularly spaced pieces of the series (m).  No lag product spans two pieces.
    dt_s : float
        Sample spacing within the segments, s.
    max_lag : int
        Largest lag computed, in samples (clipped to the longest segment - 1).
    estimator : {"unbiased", "biased"}
        unbiased: sum of products / number of products at that lag; biased: / total samples.
    demean : bool
        Remove the common mean of all segments first (the datum offset).

    Returns
    -------
    Autocovariance
    """
    segs = [np.asarray(s, dtype=float) for s in segments if len(s) > 0]
    if not segs:
        raise ValueError("no samples")
    if estimator not in ("unbiased", "biased"):
        raise ValueError(f"estimator must be 'unbiased' or 'biased', got {estimator!r}")
    n_tot = int(sum(len(s) for s in segs))
    mean = float(np.sum([s.sum() for s in segs]) / n_tot) if demean else 0.0
    longest = max(len(s) for s in segs)
    L = int(min(max_lag, longest - 1))
    sums = np.zeros(L + 1)
    pairs = np.zeros(L + 1, dtype=np.int64)
    for s in segs:
        x = s - mean
        n = len(x)
        m = min(L, n - 1)
        nfft = 1 << int(np.ceil(np.log2(n + m + 1)))
        X = np.fft.rfft(x, nfft)
        r = np.fft.irfft(X * np.conj(X), nfft)[: m + 1]
        sums[: m + 1] += r
        pairs[: m + 1] += n - np.arange(m + 1)
    if estimator == "unbiased":
        acov = np.where(pairs > 0, sums / np.maximum(pairs, 1), np.nan)
    else:
        acov = sums / n_tot
    return Autocovariance(lag_s=np.arange(L + 1) * dt_s, acov_m2=acov, pairs=pairs,
                          n_samples=n_tot, dt_s=float(dt_s), estimator=estimator, mean_m=mean)


def gm_acf(tau_s, sigma2_m2: float, beta_per_s: float, omega_rad_per_s: float) -> np.ndarray:
    """phi(tau) = sigma2 exp(-beta |tau|) cos(omega tau)."""
    tau = np.abs(np.asarray(tau_s, dtype=float))
    return sigma2_m2 * np.exp(-beta_per_s * tau) * np.cos(omega_rad_per_s * tau)


def _jac(tau, s2, b, w):
    e = np.exp(-b * tau)
    c = np.cos(w * tau)
    s = np.sin(w * tau)
    return np.column_stack([e * c, -tau * s2 * e * c, -tau * s2 * e * s])


def bartlett_cov(sigma2_m2: float, beta_per_s: float, omega_rad_per_s: float,
                 white_var_m2: float, dt_s: float, lags: np.ndarray, pairs: np.ndarray,
                 n_samples: int, estimator: str = "unbiased") -> np.ndarray:
    """Bartlett covariance of the sample autocovariances at ``lags`` (samples), Gaussian model.

    The model autocovariance is phi(j dt) + r delta_j.  For the biased estimator over n samples
    Cov = (R(k-h) + R(k+h)) / n; the unbiased one is the biased times n/pairs at each lag, so
    Cov = n (R(k-h) + R(k+h)) / (pairs_h pairs_k).  Segments are treated as one record of
    n samples (good when they are long compared with the correlation time).

    Returns
    -------
    (len(lags), len(lags)) array, m^4
    """
    lags = np.asarray(lags, dtype=int)
    kmax = int(lags.max()) if len(lags) else 0
    # model autocovariance out to where it has decayed (e^-30), capped
    J = int(min(max(np.ceil(30.0 / max(beta_per_s, 1e-9) / dt_s), 4 * kmax + 16), 2 ** 21))
    j = np.arange(-J, J + 1)
    g = gm_acf(j * dt_s, sigma2_m2, beta_per_s, omega_rad_per_s)
    g[J] += white_var_m2
    nfft = 1 << int(np.ceil(np.log2(2 * len(g))))
    G = np.fft.rfft(g, nfft)
    R = np.fft.irfft(G * np.conj(G), nfft)     # R(m) at index m (m >= 0), symmetric
    need = 2 * kmax + 1
    Rm = R[:need]
    H, K = np.meshgrid(lags, lags, indexing="ij")
    C = (Rm[np.abs(K - H)] + Rm[K + H]) / n_samples
    if estimator == "unbiased":
        p = np.asarray(pairs, dtype=float)[lags]
        C = C * (n_samples ** 2) / np.outer(p, p)
    return C


@dataclass(frozen=True)
class AcfFit:
    """Least-squares fit of phi(tau) to an empirical autocovariance.

    Parameters are in SI units; ``cov`` is the 3x3 sandwich covariance of
    (sigma2_m2, beta_per_s, omega_rad_per_s) (omega row/column zero for the first order);
    ``white_var_m2``/``white_var_se_m2`` the zero-lag excess and its standard error.
    ``quality``: estimator ("gls" or "wls"), r2 (of the fitted lags), rms_resid_m2, rms_z
    (RMS of the whitened residuals, C^-1/2 (y - phi): about 1 when the model and Bartlett's
    covariance describe the data), aic (chi2 + log det C + 2k, the Gaussian approximate
    likelihood of the sample ACF; compare the two model orders on the same record only).
    """

    sigma2_m2: float
    beta_per_s: float
    omega_rad_per_s: float
    white_var_m2: float
    cov: np.ndarray
    white_var_se_m2: float
    first_order: bool
    lag_fit_s: np.ndarray
    quality: dict = field(default_factory=dict)
    model_band_m2: np.ndarray | None = None     # (2, L+1) 95 % band of the fitted phi on acv lags


def _grid_start(tau, y, w, first_order: bool):
    """Coarse grid over (beta, omega) with sigma2 solved linearly; the best cell."""
    span = tau[-1]
    betas = np.geomspace(0.2 / span, 5.0 / max(tau[0], 1e-9), 40)
    if first_order:
        omegas = np.array([0.0])
    else:
        omegas = np.concatenate([[0.0], np.linspace(np.pi / span / 4, min(np.pi / (4 * tau[0]), 60 * np.pi / span), 80)])
    best = (np.inf, None)
    E = np.exp(-np.outer(betas, tau))          # (nb, L)
    for om in omegas:
        basis = E * np.cos(om * tau)[None, :]  # (nb, L)
        num = (basis * (w * y)[None, :]).sum(1)
        den = (basis * basis * w[None, :]).sum(1)
        s2 = np.where(den > 0, num / np.maximum(den, 1e-300), 0.0)
        s2 = np.maximum(s2, 0.0)
        rss = ((w[None, :] * (y[None, :] - s2[:, None] * basis) ** 2)).sum(1)
        i = int(np.argmin(rss))
        if rss[i] < best[0]:
            best = (rss[i], (max(s2[i], 1e-12), betas[i], om))
    return best[1]


def gls_chi2(acv: Autocovariance, lag_fit_s, ref: tuple, params: tuple) -> float:
    """chi2 of the curve ``params`` = (sigma2, beta, omega) against the empirical ACF at the lags
    ``lag_fit_s``, whitened by Bartlett's covariance at ``ref`` = (sigma2, beta, omega, r).

    One common covariance for two fitted curves makes their chi2 comparable (an AIC-style
    comparison of the model orders, chi2 + 2k): each fit's own Bartlett covariance differs.
    """
    lags = np.round(np.asarray(lag_fit_s) / acv.dt_s).astype(int)
    C = bartlett_cov(ref[0], ref[1], ref[2], max(ref[3], 0.0), acv.dt_s, lags, acv.pairs,
                     acv.n_samples, acv.estimator)
    Lc = _chol(C)
    r = solve_triangular(Lc, gm_acf(lags * acv.dt_s, *params) - acv.acov_m2[lags], lower=True)
    return float(r @ r)


def _chol(C):
    """Lower Cholesky factor of a Bartlett covariance, with a tiny ridge for conditioning.

    Raises numpy.linalg.LinAlgError when C is not positive definite."""
    from ._nb import cholesky_lower

    ridge = 1e-10 * np.trace(C) / len(C)
    try:
        return cholesky_lower(np.ascontiguousarray(C + ridge * np.eye(len(C))))
    except ValueError:
        raise np.linalg.LinAlgError("Bartlett covariance is not positive definite") from None


def solve_triangular(L, b, lower=True):
    """L x = b (lower=True) or L' x = b (lower=False) for the lower factor L (numba kernels)."""
    from ._nb import solve_lower, solve_upper_t

    b = np.asarray(b, dtype=float)
    B = b.reshape(len(b), -1)
    X = solve_lower(L, np.ascontiguousarray(B)) if lower else solve_upper_t(L, np.ascontiguousarray(B))
    return X.reshape(b.shape)


def _gls_solve(Lc, tau, y, theta, first_order, dt):
    """One GLS solve: minimise |Lc^-1 (phi(theta) - y)|^2 from theta; None on failure."""
    from scipy.optimize import least_squares

    k = 2 if first_order else 3
    sc = np.array([max(abs(theta[0]), 1e-30), 1.0, 1.0])[:k]

    def full(p):
        q = p * sc
        return (q[0], q[1], 0.0 if first_order else q[2])

    def res(p):
        return solve_triangular(Lc, gm_acf(tau, *full(p)) - y, lower=True)

    def jac(p):
        J = _jac(tau, *full(p))[:, :k] * sc[None, :]
        return solve_triangular(Lc, J, lower=True)

    lb = np.array([0.0, 1e-9, 0.0])[:k]
    ub = np.array([np.inf, np.inf, np.pi / dt])[:k]
    x0 = np.clip(np.asarray(theta[:k], dtype=float) / sc, lb + 1e-12, ub)
    try:
        sol = least_squares(res, x0, jac=jac, bounds=(lb, ub), method="trf", x_scale="jac",
                            xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=200)
    except (ValueError, np.linalg.LinAlgError):
        return None
    if not np.all(np.isfinite(sol.x)):
        return None
    q = full(sol.x)
    return np.array(q, dtype=float)


def fit_acf(acv: Autocovariance, *, max_lag_s: float = 60.0, first_order: bool = False,
            min_lag_s: float | None = None, max_points: int = 300,
            start: tuple | None = None, gls="auto") -> AcfFit:
    """Fit phi(tau) = sigma2 exp(-beta tau) cos(omega tau) for 0 < tau <= max_lag_s.

    A coarse grid and an unweighted fit give the start; weighted least squares (weights
    1/var from Bartlett's formula) refines it; then generalised least squares with Bartlett's
    full lag covariance evaluated at the current fit, iterated to a fixed point.  The
    parameter covariance is (J' C^-1 J)^-1 with C Bartlett's covariance at the final fit, so
    the intervals account for the correlation between lags.  Should the Cholesky factor of C
    fail, the WLS fit is kept with the sandwich covariance (J'WJ)^-1 J'W C W J (J'WJ)^-1.

    Parameters
    ----------
    acv : Autocovariance
    max_lag_s : float
        Longest lag used, s (clipped to what acv has).
    first_order : bool
        Fit omega = 0 (first-order Gauss-Markov, phi = sigma2 exp(-beta tau)).
    min_lag_s : float, optional
        Shortest lag used (default: one sample).
    start : (sigma2_m2, beta_per_s, omega_rad_per_s), optional
        Starting point instead of the coarse grid (e.g. to try a second start).
    gls : "auto" | bool
        Use the GLS stage: auto when the record spans >= 20 correlation times (n dt beta),
        where Bartlett's covariance is trustworthy; otherwise the WLS fit with the sandwich
        covariance is returned.  GLS is also dropped when its curve fits the ACF visibly worse
        (R^2 lower by 0.05) than the WLS curve.
    max_points : int
        Most lags fitted; a longer range is fitted on every s-th lag (s the smallest stride
        that fits).  Bartlett's covariance accounts for the lags used, so the intervals stay
        honest; the loss of efficiency is negligible when dt is well below 1/beta.

    Returns
    -------
    AcfFit
    """
    lag_set = _fit_lags(acv, max_lag_s, min_lag_s, max_points)
    wls = _wls_fit(acv, lag_set, first_order, start)
    fit = _gls_refine(acv, lag_set, wls.theta, first_order, gls)
    return _acf_result(acv, lag_set, fit, wls.w, first_order)


@dataclass(frozen=True)
class _LagSet:
    """The lags fitted: ``k`` in samples, ``tau_s`` in seconds, the sample autocovariance
    ``y_m2`` there, and ``g0_m2`` at lag 0 (the variance)."""

    k: np.ndarray
    tau_s: np.ndarray
    y_m2: np.ndarray
    g0_m2: float


def _fit_lags(acv: Autocovariance, max_lag_s: float, min_lag_s: float | None,
              max_points: int) -> _LagSet:
    """The lags fitted: min_lag_s (default one sample) to max_lag_s, at most max_points of
    them (every s-th lag when the range holds more); ValueError below 4."""
    dt = acv.dt_s
    kmin = 1 if min_lag_s is None else max(1, int(round(min_lag_s / dt)))
    kmax = int(min(np.floor(max_lag_s / dt + 1e-9), len(acv.acov_m2) - 1))
    if kmax - kmin + 1 < 4:
        raise ValueError(f"only {max(kmax - kmin + 1, 0)} lags to fit (need >= 4)")
    # at most max_points lags (a stride when the lag range holds more samples): neighbouring
    # lags of a fine-sampled record carry almost the same information, and the GLS cost grows
    # with the cube of the number of lags
    stride = max(1, int(np.ceil((kmax - kmin + 1) / max_points)))
    lags = np.arange(kmin, kmax + 1, stride)
    return _LagSet(lags, lags * dt, acv.acov_m2[lags], float(acv.acov_m2[0]))


def _wls_solve(tau, y, w, start, first_order: bool, scale: float, dt: float) -> tuple:
    """One weighted least-squares fit of phi(tau) to y (weights w, sigma2 in units of
    ``scale``) from ``start``: (sigma2, beta, omega)."""
    from scipy.optimize import least_squares

    sw = np.sqrt(w / w.mean())
    if first_order:
        def res(p):
            return sw * (gm_acf(tau, p[0] * scale, p[1], 0.0) - y) / scale

        def jac(p):
            J = _jac(tau, p[0] * scale, p[1], 0.0)[:, :2]
            J[:, 0] *= scale
            return sw[:, None] * J / scale
        x0 = [start[0] / scale, start[1]]
        lb, ub = [0.0, 1e-9], [np.inf, np.inf]
    else:
        def res(p):
            return sw * (gm_acf(tau, p[0] * scale, p[1], p[2]) - y) / scale

        def jac(p):
            J = _jac(tau, p[0] * scale, p[1], p[2])
            J[:, 0] *= scale
            return sw[:, None] * J / scale
        x0 = [start[0] / scale, start[1], max(start[2], 1e-6)]
        lb, ub = [0.0, 1e-9, 0.0], [np.inf, np.inf, np.pi / dt]
    x0 = np.clip(x0, np.array(lb) + 1e-12, ub)
    sol = least_squares(res, x0, jac=jac, bounds=(lb, ub), method="trf", x_scale="jac",
                        xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)
    p = sol.x
    s2, b = p[0] * scale, p[1]
    om = 0.0 if first_order else p[2]
    return s2, b, om


@dataclass(frozen=True)
class _WlsFit:
    """The weighted least-squares stage: (sigma2, beta, omega) and the weights, 1/m^4."""

    theta: tuple
    w: np.ndarray


def _wls_fit(acv: Autocovariance, lag_set: _LagSet, first_order: bool, start) -> _WlsFit:
    """The unweighted fit from ``start`` (default: the coarse grid), reweighted twice with
    Bartlett's variances at the current fit: a robust start for the GLS."""
    dt = acv.dt_s
    lags, tau, y, g0 = lag_set.k, lag_set.tau_s, lag_set.y_m2, lag_set.g0_m2
    scale = max(abs(g0), 1e-30)
    w = np.ones_like(y)
    if start is None:
        start = _grid_start(tau, y, w, first_order)
    s2, b, om = _wls_solve(tau, y, w, start, first_order, scale, dt)
    # reweight with Bartlett variances at the unweighted fit (a robust start for the GLS)
    for _ in range(2):
        C = bartlett_cov(s2, b, om, max(g0 - s2, 0.0), dt, lags, acv.pairs, acv.n_samples,
                         acv.estimator)
        w = 1.0 / np.clip(np.diag(C), 1e-300, None)
        s2, b, om = _wls_solve(tau, y, w, (s2, b, om), first_order, scale, dt)
    return _WlsFit((s2, b, om), w)


@dataclass(frozen=True)
class _GlsFit:
    """The fit kept: ``method`` "gls" (with ``Lc`` the Cholesky factor of Bartlett's
    covariance at ``theta``) or "wls" (``Lc`` None), ``theta`` (sigma2, beta, omega)."""

    method: str
    theta: tuple
    Lc: np.ndarray | None


def _gls_refine(acv: Autocovariance, lag_set: _LagSet, wls_theta: tuple, first_order: bool,
                gls) -> _GlsFit:
    """Generalised least squares from the WLS fit with Bartlett's full lag covariance at the
    current fit, iterated; the WLS fit stands on a short record (``gls`` "auto"), when the
    covariance is not positive definite or a solve fails, or when the GLS curve fits
    visibly worse."""
    dt = acv.dt_s
    lags, tau, y, g0 = lag_set.k, lag_set.tau_s, lag_set.y_m2, lag_set.g0_m2
    # generalised least squares with Bartlett's full lag covariance at the current fit,
    # iterated: far more efficient than WLS because neighbouring lags are nearly collinear
    nparam = 2 if first_order else 3
    s2, b, om = wls_theta
    # GLS needs Bartlett's covariance to be right, i.e. a record many correlation times long;
    # on short records its near-singular covariance rewards curves with large smooth residuals
    # (an offset is "cheap" when all lags look perfectly correlated): keep WLS there
    span_betas = acv.n_samples * dt * b
    use_gls = gls is True or (gls == "auto" and span_betas >= GLS_MIN_SPAN)
    method = "gls" if use_gls else "wls"
    theta = np.array([s2, b, om])
    for _ in range(4 if use_gls else 0):
        C = bartlett_cov(theta[0], theta[1], theta[2], max(g0 - theta[0], 0.0), dt, lags,
                         acv.pairs, acv.n_samples, acv.estimator)
        try:
            Lc = _chol(C)
        except np.linalg.LinAlgError:
            method = "wls"
            break
        new = _gls_solve(Lc, tau, y, theta, first_order, dt)
        if new is None:
            method = "wls"
            break
        step = np.abs(new - theta) / np.maximum(np.abs(theta), 1e-12)
        theta = new
        if np.all(step[:nparam] < 1e-5):
            break
    if method != "gls":
        return _GlsFit("wls", wls_theta, None)
    tss0 = float(np.sum((y - y.mean()) ** 2)) or 1.0

    def r2(p):
        return 1.0 - float(np.sum((y - gm_acf(tau, *p)) ** 2)) / tss0
    if r2(theta) < r2(wls_theta) - 0.05:       # visibly worse than WLS: distrust it
        return _GlsFit("wls", wls_theta, None)
    s2, b, om = (float(v) for v in theta)
    C = bartlett_cov(s2, b, om, max(g0 - s2, 0.0), dt, lags, acv.pairs, acv.n_samples,
                     acv.estimator)
    return _GlsFit("gls", (s2, b, om), _chol(C))


def _acf_result(acv: Autocovariance, lag_set: _LagSet, fit: _GlsFit, w, first_order: bool) -> AcfFit:
    """The AcfFit of the fit kept: the parameter covariance ((J' C^-1 J)^-1 for GLS, the
    sandwich with the weights ``w`` for WLS), the white variance and its standard error,
    the fit's quality and the 95 % band of the fitted curve."""
    dt = acv.dt_s
    lags, tau, y, g0 = lag_set.k, lag_set.tau_s, lag_set.y_m2, lag_set.g0_m2
    method, Lc = fit.method, fit.Lc
    s2, b, om = fit.theta
    nparam = 2 if first_order else 3
    r_w = g0 - s2
    all_lags = np.concatenate([[0], lags])
    Call = bartlett_cov(s2, b, om, max(r_w, 0.0), dt, all_lags, acv.pairs, acv.n_samples,
                        acv.estimator)
    C = Call[1:, 1:]
    Jf = _jac(tau, s2, b, om)[:, :nparam]
    fitted = gm_acf(tau, s2, b, om)
    resid = y - fitted
    if method == "gls":
        Jw = solve_triangular(Lc, Jf, lower=True)
        rw = solve_triangular(Lc, resid, lower=True)
        Minv = np.linalg.pinv(Jw.T @ Jw)
        # theta = A y with A = (J' C^-1 J)^-1 J' C^-1
        A = Minv @ solve_triangular(Lc, Jw, lower=False).T
        cov_p = Minv
        chi2 = float(rw @ rw)
        logdet = float(2.0 * np.sum(np.log(np.diag(Lc))))
    else:
        JW = Jf.T * w[None, :]
        Minv = np.linalg.pinv(JW @ Jf)
        A = Minv @ JW
        cov_p = A @ C @ A.T
        chi2 = float(np.sum(w * resid ** 2))
        logdet = float(-np.sum(np.log(w)))
    cov = np.zeros((3, 3))
    k = nparam
    cov[:k, :k] = cov_p
    # white variance r = g(0) - sigma2: influence e0 - A[0]
    infl = np.concatenate([[1.0], -A[0]])
    r_se = float(np.sqrt(max(infl @ Call @ infl, 0.0)))

    n = len(y)
    tss = float(np.sum((y - y.mean()) ** 2))
    quality = {
        "estimator": method,
        "r2": 1.0 - float(np.sum(resid ** 2)) / tss if tss > 0 else float("nan"),
        "rms_resid_m2": float(np.sqrt(np.mean(resid ** 2))),
        "rms_z": float(np.sqrt(chi2 / n)),
        "aic": float(chi2 + logdet + 2 * nparam),
        "n_lags": int(n),
    }
    return AcfFit(sigma2_m2=float(s2), beta_per_s=float(b), omega_rad_per_s=float(om),
                  white_var_m2=float(r_w), cov=cov, white_var_se_m2=r_se,
                  first_order=first_order, lag_fit_s=tau, quality=quality,
                  model_band_m2=_model_band(acv.lag_s, (s2, b, om), cov_p, k))


def _model_band(lag_s, theta: tuple, cov_p, k: int) -> np.ndarray:
    """(2, L+1) 95 % band of the fitted curve at ``lag_s`` (delta method; cov_p the (k, k)
    covariance of the first k parameters)."""
    s2, b, om = theta
    Jall = _jac(lag_s, s2, b, om)[:, :k]
    sd = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", Jall, cov_p, Jall), 0.0, None))
    mid = gm_acf(lag_s, s2, b, om)
    return np.vstack([mid - Z95 * sd, mid + Z95 * sd])
