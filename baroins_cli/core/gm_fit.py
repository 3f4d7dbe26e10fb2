"""Baro error series from a log's arrays, flight/ground segmentation, and the Gauss-Markov fit.

The pieces of ``baroins fit`` that are pure numerics (no files, no config parsing):

* :func:`baro_error` -- baro minus reference on the baro clock (reference interpolated, never
  across its gaps), the constant datum offset (or a linear trend) removed, split into
  gap-free, regularly sampled segments.
* :func:`motion_mask` / :func:`initial_stationary` -- flying/stationary from the specific-force
  variability and the altitude change; the pre-take-off stationary period for the Allan
  deviation.
* :func:`fit_error_model` -- the ACF fit (:mod:`.acf`) and/or the maximum-likelihood fit
  (:mod:`.mle`) of both model orders, with the warnings a user needs.

Sample spacing: lags are counted in samples inside a segment and converted with the median
spacing dt.  Segments are cut wherever a spacing is outside [0.5, 1.5] dt, so timing jitter of
a few per cent is tolerated, never resampled (interpolating between noisy samples would
average away part of the white noise and bias its estimate low).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .acf import Z95, AcfFit, Autocovariance, autocovariance, fit_acf
from .interp import float_arrays, gap_threshold, interp_no_bridge
from .mle import MleFit, fit_mle


class RecordTooShort(ValueError):
    """The usable error record is too short to fit the model."""


# ----------------------------------------------------------------------------- error series
@dataclass(frozen=True)
class ErrorSeries:
    """The baro error on the baro clock, split into gap-free segments.

    t_s : (n,) times of the usable baro samples, s
    err_m : (n,) baro - reference, datum offset (and trend, when asked) removed, m
    seg_id : (n,) int, segment of each sample (0, 1, ...), segments in time order
    dt_s : median sample spacing, s
    datum_offset_m : the mean baro - reference removed, m
    trend_m_per_s : slope removed by detrending (0.0 when not asked)
    notes : what was dropped and why
    """

    t_s: np.ndarray
    err_m: np.ndarray
    seg_id: np.ndarray
    dt_s: float
    datum_offset_m: float
    trend_m_per_s: float = 0.0
    notes: list = field(default_factory=list)

    def segments(self) -> list[np.ndarray]:
        if len(self.err_m) == 0:
            return []
        cuts = np.flatnonzero(np.diff(self.seg_id)) + 1
        return np.split(self.err_m, cuts)

    def segment_spans(self) -> list[tuple[float, float]]:
        if len(self.t_s) == 0:
            return []
        cuts = np.flatnonzero(np.diff(self.seg_id)) + 1
        return [(float(t[0]), float(t[-1])) for t in np.split(self.t_s, cuts)]

    @property
    def duration_s(self) -> float:
        """Total covered time: samples x dt."""
        return float(len(self.err_m) * self.dt_s)

    @property
    def longest_segment_s(self) -> float:
        return float(max((len(s) for s in self.segments()), default=0) * self.dt_s)


def interp_no_gaps(t_query, t_ref, v_ref, max_gap_s: float):
    """Linear interpolation of (t_ref, v_ref) at t_query, NaN inside the reference's gaps and
    outside it: core/interp's one rule (an interval longer than max(max_gap_s, 5 x the median
    spacing) is a gap), as align and fuse use it."""
    return interp_no_bridge(t_query, t_ref, v_ref, gap_threshold(t_ref, max_gap_s))


def baro_error(t_baro_s, alt_baro_m, t_ref_s, alt_ref_m, *, max_gap_s: float = 1.0,
               detrend: bool = False, start_s: float | None = None, end_s: float | None = None,
               keep=None, min_segment: int = 3) -> ErrorSeries:
    """Baro error = baro altitude - reference altitude, on the baro clock.

    Parameters
    ----------
    t_baro_s, alt_baro_m : (n,) arrays, baro samples (s, m up)
    t_ref_s, alt_ref_m : (m,) arrays, reference samples (s, m up)
    max_gap_s : float
        Reference intervals longer than max(max_gap_s, 5 x its median spacing) are gaps:
        no baro sample inside them is used.
    detrend : bool
        Remove a least-squares line (over all usable samples) instead of only the mean.
    start_s, end_s : float, optional
        Time window on the log's clock.
    keep : (n,) bool array, optional
        Baro samples allowed (the segment choice: flying / stationary).
    min_segment : int
        Segments with fewer samples are dropped.

    Returns
    -------
    ErrorSeries
    """
    tb, ab, tr, ar = float_arrays(t_baro_s, alt_baro_m, t_ref_s, alt_ref_m)
    notes = []
    fr = np.isfinite(tr) & np.isfinite(ar)
    tr, ar = tr[fr], ar[fr]
    order = np.argsort(tr, kind="stable")
    tr, ar = tr[order], ar[order]
    uniq = np.concatenate([[True], np.diff(tr) > 0]) if len(tr) else np.zeros(0, bool)
    tr, ar = tr[uniq], ar[uniq]
    ok = np.isfinite(tb) & np.isfinite(ab)
    if keep is not None:
        ok &= np.asarray(keep, dtype=bool)
    if start_s is not None:
        ok &= tb >= start_s
    if end_s is not None:
        ok &= tb <= end_s
    ref_on_baro = interp_no_gaps(tb, tr, ar, max_gap_s)
    in_ref = np.isfinite(ref_on_baro)
    n_gap = int(np.sum(ok & ~in_ref))
    if n_gap:
        notes.append(f"{n_gap} baro samples outside the reference or in its gaps were not used")
    ok &= in_ref
    e = ab - ref_on_baro
    idx, seg, dt = _segments(tb, ok, min_segment, notes)
    t = tb[idx]
    err = e[idx]
    offset = float(err.mean()) if len(err) else 0.0
    slope = 0.0
    if detrend and len(err) >= 2:
        slope, icpt = np.polyfit(t - t.mean(), err, 1)
        err = err - (icpt + slope * (t - t.mean()))
        offset = float(icpt)
        slope = float(slope)
    else:
        err = err - offset
    return ErrorSeries(t_s=t, err_m=err, seg_id=np.asarray(seg, dtype=int), dt_s=dt,
                       datum_offset_m=offset, trend_m_per_s=slope, notes=notes)


def _segments(tb, ok, min_segment: int, notes):
    """(the usable samples' indices, their segment ids 0..k-1, the baro spacing): a segment
    ends wherever the baro spacing is irregular or a sample is unusable; segments shorter
    than min_segment are dropped (noted)."""
    dtb = np.diff(tb)
    pos = dtb[dtb > 0]
    dt = float(np.median(pos)) if len(pos) else float("nan")
    brk = np.ones(len(tb), dtype=bool)            # True: a new segment starts at this sample
    if len(tb) > 1:
        brk[1:] = ~((dtb >= 0.5 * dt) & (dtb <= 1.5 * dt))
    # a new segment also starts after every unusable sample
    prev_bad = np.concatenate([[True], ~ok[:-1]]) if len(ok) else np.zeros(0, bool)
    start_here = ok & (brk | prev_bad)
    seg = np.cumsum(start_here) - 1
    idx = np.flatnonzero(ok)
    seg = seg[idx]
    if len(idx):
        counts = np.bincount(seg)
        good = counts[seg] >= min_segment
        short = int(np.sum(~good))
        if short:
            notes.append(f"{short} baro samples in segments shorter than {min_segment} samples dropped")
        idx, seg = idx[good], seg[good]
        # renumber 0..k-1
        _, seg = np.unique(seg, return_inverse=True)
    return idx, seg, dt


# ----------------------------------------------------------------------------- segmentation
def rolling_std(y, window: int) -> np.ndarray:
    """Centered rolling standard deviation over ``window`` samples (shrinking at the ends)."""
    y = np.asarray(y, dtype=float)
    n = len(y)
    window = max(int(window), 2)
    c1 = np.concatenate([[0.0], np.cumsum(y - y.mean())])
    c2 = np.concatenate([[0.0], np.cumsum((y - y.mean()) ** 2)])
    h = window // 2
    lo = np.clip(np.arange(n) - h, 0, n)
    hi = np.clip(np.arange(n) - h + window, 0, n)
    cnt = hi - lo
    m1 = (c1[hi] - c1[lo]) / cnt
    m2 = (c2[hi] - c2[lo]) / cnt
    return np.sqrt(np.clip(m2 - m1 * m1, 0.0, None))


@dataclass(frozen=True)
class MotionMask:
    """Flying/stationary classification on the baro clock.

    flying : (n_baro,) bool
    takeoff_s : first flying time (None when never flying)
    f_std_threshold_mps2 : specific-force rolling-std threshold used (None without IMU)
    alt_threshold_m : altitude-change threshold used
    """

    flying: np.ndarray
    takeoff_s: float | None
    f_std_threshold_mps2: float | None
    alt_threshold_m: float


def motion_mask(t_baro_s, alt_baro_m, t_imu_s=None, f_down_mps2=None, *, window_s: float = 1.0,
                margin_s: float = 2.0, alt_threshold_m: float = 3.0, t_alt_s=None,
                alt_m=None) -> MotionMask:
    """Flying where the specific force varies (vibration, manoeuvres) or the altitude has left
    the ground level; dilated by ``margin_s`` on both sides.  Evaluated on the baro clock.

    Specific force: rolling std over ``window_s`` above max(0.2 m/s^2, 3 x its 5th percentile).
    Altitude: ``alt_m`` on ``t_alt_s`` (e.g. the reference; default the baro itself),
    smoothed over 2 x ``window_s``, more than max(alt_threshold_m, 4 x its short-term noise)
    away from the ground level (its median over the first 5 s).
    """
    tb = np.asarray(t_baro_s, dtype=float)
    n = len(tb)
    if t_alt_s is not None and alt_m is not None and len(t_alt_s) > 4:
        ta = np.asarray(t_alt_s, dtype=float)
        ab = np.interp(tb, ta, np.asarray(alt_m, dtype=float))
    else:
        ab = np.asarray(alt_baro_m, dtype=float)
    flying = np.zeros(n, dtype=bool)
    thr_f = None
    if t_imu_s is not None and f_down_mps2 is not None and len(t_imu_s) > 4:
        ti = np.asarray(t_imu_s, dtype=float)
        f = np.asarray(f_down_mps2, dtype=float)
        fin = np.isfinite(f)
        ti, f = ti[fin], f[fin]
        dti = float(np.median(np.diff(ti))) if len(ti) > 1 else 1.0
        rs = rolling_std(f, max(int(round(window_s / dti)), 3))
        thr_f = float(max(0.2, 3.0 * np.percentile(rs, 5)))
        moving_i = rs > thr_f
        j = np.clip(np.searchsorted(ti, tb), 0, len(ti) - 1)
        flying |= moving_i[j] & (np.abs(ti[j] - tb) <= 1.0)
    thr_a = alt_threshold_m
    if n > 4:
        dtb = float(np.median(np.diff(tb)))
        w = max(int(round(2 * window_s / dtb)), 1)
        fin = np.isfinite(ab)
        a = np.where(fin, ab, np.nanmedian(ab) if fin.any() else 0.0)
        kern = np.ones(w) / w
        a_s = np.convolve(np.pad(a, (w // 2, w - 1 - w // 2), mode="edge"), kern, mode="valid")
        first = tb <= tb[0] + 5.0
        ground = float(np.median(a_s[first]))
        noise = float(np.std(a[first] - a_s[first])) if first.sum() > 2 else 0.0
        thr_a = max(alt_threshold_m, 4.0 * noise)
        flying |= np.abs(a_s - ground) > thr_a
    # dilate
    if flying.any() and margin_s > 0:
        fl_t = tb[flying]
        k = np.searchsorted(fl_t, tb)
        d_next = np.abs(fl_t[np.clip(k, 0, len(fl_t) - 1)] - tb)
        d_prev = np.abs(tb - fl_t[np.clip(k - 1, 0, len(fl_t) - 1)])
        flying = np.minimum(d_next, d_prev) <= margin_s
    takeoff = float(tb[np.argmax(flying)]) if flying.any() else None
    return MotionMask(flying=flying, takeoff_s=takeoff, f_std_threshold_mps2=thr_f,
                      alt_threshold_m=float(thr_a))


def initial_stationary(t_imu_s, f_down_mps2, t_baro_s=None, alt_baro_m=None, *,
                       window_s: float = 1.0, margin_s: float = 2.0, t_alt_s=None,
                       alt_m=None) -> tuple[float, float] | None:
    """The initial period before take-off where the specific force is steady (and the
    altitude flat): (start_s, end_s) on the IMU clock, or None when there is none.

    It ends ``margin_s`` before the first sample classified as moving (see :func:`motion_mask`;
    the altitude is ``alt_m`` on ``t_alt_s`` when given -- the reference -- else the baro;
    without either the specific force alone decides).
    """
    ti = np.asarray(t_imu_s, dtype=float)
    f = np.asarray(f_down_mps2, dtype=float)
    if len(ti) < 8:
        return None
    dti = float(np.median(np.diff(ti)))
    rs = rolling_std(f, max(int(round(window_s / dti)), 3))
    thr = max(0.2, 3.0 * float(np.percentile(rs, 5)))
    moving = (rs > thr) | ~np.isfinite(f)
    end = float(ti[np.argmax(moving)]) if moving.any() else float(ti[-1])
    if t_baro_s is not None and alt_baro_m is not None and len(t_baro_s) > 4:
        mm = motion_mask(t_baro_s, alt_baro_m, None, None, window_s=window_s, margin_s=0.0,
                         t_alt_s=t_alt_s, alt_m=alt_m)
        if mm.takeoff_s is not None:
            end = min(end, mm.takeoff_s)
    if moving.any() or end < ti[-1]:
        end -= margin_s
    start = float(ti[0])
    if end <= start:
        return None
    return (start, end)


# ----------------------------------------------------------------------------- the fit
@dataclass(frozen=True)
class GaussMarkovFit:
    """A fitted baro error model, whichever estimator produced it.

    phi(tau) = sigma2 exp(-beta |tau|) cos(omega tau), plus white noise of variance
    white_var_m2 (white_noise_std_m = sqrt).  ``ci`` maps each parameter name (including
    white_noise_std_m) to its 95 % interval (lo, hi); ``se`` to its standard error.
    ``quality``: estimator-specific fit-quality figures (aic always present).
    """

    method: str                    # "acf" | "mle"
    order: int                     # 2 (second order) | 1 (omega = 0)
    sigma2_m2: float
    beta_per_s: float
    omega_rad_per_s: float
    white_var_m2: float
    white_noise_std_m: float
    ci: dict
    se: dict
    quality: dict
    n_samples: int
    duration_s: float
    dt_s: float
    white_resolved: bool = True

    @property
    def correlation_time_s(self) -> float:
        return 1.0 / self.beta_per_s


def _white_std(var: float, lo: float, hi: float, floor: float):
    std = float(np.sqrt(max(var, floor)))
    return std, (float(np.sqrt(max(lo, 0.0))), float(np.sqrt(max(hi, floor))))


def from_acf(f: AcfFit, n: int, duration_s: float, dt_s: float, floor_var: float) -> GaussMarkovFit:
    """GaussMarkovFit from an AcfFit; intervals log-normal for sigma2 and beta (positive),
    normal (clipped at 0) for omega and the white variance."""
    se = np.sqrt(np.clip(np.diag(f.cov), 0.0, None))
    ci, ses = {}, {}
    for i, (nm, v) in enumerate((("sigma2_m2", f.sigma2_m2), ("beta_per_s", f.beta_per_s))):
        sl = se[i] / v if v > 0 else np.inf
        with np.errstate(over="ignore", invalid="ignore"):   # an unbounded interval is inf
            ci[nm] = (float(v * np.exp(-Z95 * sl)), float(v * np.exp(Z95 * sl)))
        ses[nm] = float(se[i])
    if f.first_order:
        ci["omega_rad_per_s"], ses["omega_rad_per_s"] = (0.0, 0.0), 0.0
    elif f.omega_rad_per_s < 1e-6 * f.beta_per_s:
        # omega collapsed onto its bound 0: d phi / d omega vanishes there, so no interval
        ci["omega_rad_per_s"], ses["omega_rad_per_s"] = (0.0, float("nan")), float("nan")
    else:
        ci["omega_rad_per_s"] = (float(max(f.omega_rad_per_s - Z95 * se[2], 0.0)),
                                 float(f.omega_rad_per_s + Z95 * se[2]))
        ses["omega_rad_per_s"] = float(se[2])
    r, rse = f.white_var_m2, f.white_var_se_m2
    ci["white_var_m2"] = (float(max(r - Z95 * rse, 0.0)), float(r + Z95 * rse))
    ses["white_var_m2"] = float(rse)
    std, ci["white_noise_std_m"] = _white_std(r, *ci["white_var_m2"], floor_var)
    ses["white_noise_std_m"] = float(rse / (2 * std)) if std > 0 else float("nan")
    return GaussMarkovFit(method="acf", order=1 if f.first_order else 2, sigma2_m2=f.sigma2_m2,
                          beta_per_s=f.beta_per_s, omega_rad_per_s=f.omega_rad_per_s,
                          white_var_m2=r, white_noise_std_m=std, ci=ci, se=ses,
                          quality=dict(f.quality), n_samples=n, duration_s=duration_s, dt_s=dt_s,
                          white_resolved=bool(r > 1e3 * floor_var))


def from_mle(g: MleFit, duration_s: float, dt_s: float, floor_var: float) -> GaussMarkovFit:
    ci = dict(g.ci)
    se = dict(g.se)
    std, ci["white_noise_std_m"] = _white_std(g.white_var_m2, *ci["white_var_m2"], floor_var)
    se["white_noise_std_m"] = float(se["white_var_m2"] / (2 * std)) if std > 0 else float("nan")
    quality = {"loglik": g.loglik, "aic": g.aic, "converged": g.converged,
               "n_evals": g.n_evals}
    return GaussMarkovFit(method="mle", order=1 if g.first_order else 2, sigma2_m2=g.sigma2_m2,
                          beta_per_s=g.beta_per_s, omega_rad_per_s=g.omega_rad_per_s,
                          white_var_m2=g.white_var_m2, white_noise_std_m=std, ci=ci, se=se,
                          quality=quality, n_samples=g.n_samples, duration_s=duration_s,
                          dt_s=dt_s, white_resolved=bool(g.white_var_m2 > 1e3 * floor_var
                                                         and "white_var_m2" not in g.at_bound))


@dataclass(frozen=True)
class ErrorModelFit:
    """Everything :func:`fit_error_model` found.

    chosen : the fit to use (method asked, order asked)
    second, first : fits of both orders with the chosen method (one of them is ``chosen``)
    other : the other method's fit of the chosen order (when ``both``), else None
    first_order_fits_as_well : AIC of the first order within 2 of the second order's (for the
        ACF fit also when the omega interval reaches 0)
    delta_aic : AIC(first) - AIC(second); NaN for a WLS ACF fit (no likelihood to compare)
    acv : the empirical autocovariance (up to the fitted lags)
    acf_band : (2, L+1) 95 % band of the chosen ACF curve (ACF method fit of the chosen order)
    max_lag_s : the lag range actually fitted
    warnings : list of str
    """

    chosen: GaussMarkovFit
    second: GaussMarkovFit
    first: GaussMarkovFit
    other: GaussMarkovFit | None
    first_order_fits_as_well: bool
    delta_aic: float
    acv: Autocovariance
    acf_band: np.ndarray | None
    max_lag_s: float
    warnings: list


def mle_band(g: MleFit, lag_s) -> np.ndarray:
    """(2, L) 95 % band of phi(lag) for an MLE fit (delta method in the log-parameters)."""
    from .acf import _jac, gm_acf

    lag_s = np.asarray(lag_s, dtype=float)
    J = _jac(lag_s, g.sigma2_m2, g.beta_per_s, g.omega_rad_per_s)
    if g.first_order:
        J = J[:, :2] * np.array([g.sigma2_m2, g.beta_per_s])[None, :]
    else:
        J = J * np.array([g.sigma2_m2, g.beta_per_s, g.omega_rad_per_s])[None, :]
    k = J.shape[1]
    C = g.cov_log[:k, :k]
    sd = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", J, C, J), 0.0, None))
    mid = gm_acf(lag_s, g.sigma2_m2, g.beta_per_s, g.omega_rad_per_s)
    return np.vstack([mid - Z95 * sd, mid + Z95 * sd])


MIN_SAMPLES = 100
MIN_LAGS = 10


@dataclass(frozen=True)
class _Record:
    """The usable error record and the lags fitted on it.

    segments : the non-empty segments, float arrays, m
    n_samples : samples in all of them
    duration_s : n_samples x dt, s
    lag_s : the longest lag fitted (the asked one, or half the longest segment), s
    kmax : lag_s in samples
    warnings : the lag range's reduction, if any
    """

    segments: list
    n_samples: int
    duration_s: float
    lag_s: float
    kmax: int
    warnings: list


def _usable_record(segments, dt_s: float, max_lag_s: float) -> _Record:
    """The record's non-empty segments and the lag range they allow (at most half the longest
    segment); RecordTooShort with fewer than MIN_SAMPLES samples or MIN_LAGS lags."""
    segs = [np.asarray(s, dtype=float) for s in segments if len(s) > 0]
    n = int(sum(len(s) for s in segs))
    warnings = []
    if n < MIN_SAMPLES:
        raise RecordTooShort(f"only {n} usable baro-error samples (need >= {MIN_SAMPLES})")
    longest = max(len(s) for s in segs)
    lag_cap_s = 0.5 * longest * dt_s
    use_lag_s = float(max_lag_s)
    if use_lag_s > lag_cap_s:
        use_lag_s = lag_cap_s
        warnings.append(f"fit.max_lag_s {max_lag_s:g} s reduced to {use_lag_s:.1f} s "
                        f"(half the longest gap-free segment, {longest * dt_s:.1f} s)")
    kmax = int(np.floor(use_lag_s / dt_s + 1e-9))
    if kmax < MIN_LAGS:
        raise RecordTooShort(f"the longest gap-free segment is {longest * dt_s:.1f} s: only "
                             f"{kmax} lags to fit (need >= {MIN_LAGS})")
    return _Record(segs, n, n * dt_s, use_lag_s, kmax, warnings)


@dataclass(frozen=True)
class _OrderPair:
    """One method's fits of both model orders: as reported (GaussMarkovFit) and as the
    method returned them (AcfFit or MleFit)."""

    second: GaussMarkovFit
    first: GaussMarkovFit
    raw_second: AcfFit | MleFit
    raw_first: AcfFit | MleFit

    def of_order(self, first_order: bool) -> GaussMarkovFit:
        return self.first if first_order else self.second

    def raw_of_order(self, first_order: bool) -> AcfFit | MleFit:
        return self.raw_first if first_order else self.raw_second


def _acf_fits(acv: Autocovariance, rec: _Record, dt_s: float, floor_var: float) -> _OrderPair:
    """The ACF fits of both orders; RecordTooShort when one fails."""
    def acf_fit(order1: bool):
        try:
            f = fit_acf(acv, max_lag_s=rec.lag_s, first_order=order1)
        except (ValueError, np.linalg.LinAlgError) as e:
            raise RecordTooShort(f"the autocorrelation fit failed ({e})") from None
        return f

    fa2 = acf_fit(False)
    fa1 = acf_fit(True)
    return _OrderPair(from_acf(fa2, rec.n_samples, rec.duration_s, dt_s, floor_var),
                      from_acf(fa1, rec.n_samples, rec.duration_s, dt_s, floor_var), fa2, fa1)


def _mle_fits(rec: _Record, dt_s: float, acf: _OrderPair, floor_var: float) -> _OrderPair:
    """The maximum-likelihood fits of both orders, each started from the ACF fit of its
    order."""
    def mle_fit(order1: bool, fa: AcfFit):
        start = (fa.sigma2_m2, fa.beta_per_s, fa.omega_rad_per_s, max(fa.white_var_m2, floor_var))
        return fit_mle(rec.segments, dt_s, start, first_order=order1)

    m2raw = mle_fit(False, acf.raw_second)
    m2 = from_mle(m2raw, rec.duration_s, dt_s, floor_var)
    m1raw = mle_fit(True, acf.raw_first)
    m1 = from_mle(m1raw, rec.duration_s, dt_s, floor_var)
    return _OrderPair(m2, m1, m2raw, m1raw)


def _mle_warnings(mle: _OrderPair, first_order: bool) -> list[str]:
    """The MLE's notes on the orders reported, and its optimiser's non-convergence."""
    warnings = []
    for tag, raw in (("second order", mle.raw_second), ("first order", mle.raw_first)):
        if tag == "first order" and not first_order:
            continue
        for note in raw.notes:
            warnings.append(f"mle ({tag}): {note}")
    if not mle.raw_second.converged:
        warnings.append(f"mle: the optimiser did not report convergence "
                        f"({mle.raw_second.message})")
    return warnings


def _compare_orders(method: str, acv: Autocovariance, acf: _OrderPair,
                    fits: _OrderPair) -> tuple[float, bool]:
    """(AIC(first) - AIC(second), whether the first order fits as well) for the chosen
    method's ``fits``.  The ACF fits are compared under one lag covariance, the second-order
    fit's (NaN for WLS fits: no likelihood), and the first order also fits as well when the
    omega interval reaches 0."""
    if method != "acf":
        d_aic = float(fits.first.quality["aic"] - fits.second.quality["aic"])
        return d_aic, bool(d_aic < 2.0)
    fa2, fa1 = acf.raw_second, acf.raw_first
    if fa2.quality["estimator"] == "gls":
        # compare the orders under one lag covariance (the second-order fit's)
        from .acf import gls_chi2

        ref = (fa2.sigma2_m2, fa2.beta_per_s, fa2.omega_rad_per_s, fa2.white_var_m2)
        try:
            c2 = gls_chi2(acv, fa2.lag_fit_s, ref, ref[:3])
            c1 = gls_chi2(acv, fa2.lag_fit_s, ref, (fa1.sigma2_m2, fa1.beta_per_s, 0.0))
            d_aic = float((c1 + 4.0) - (c2 + 6.0))
        except np.linalg.LinAlgError:
            d_aic = float("nan")
    else:
        d_aic = float("nan")     # WLS residuals are correlated: no likelihood to compare
    # the omega interval reaching 0 says the same without a likelihood
    lo_om = fits.second.ci["omega_rad_per_s"][0]
    return d_aic, bool((np.isfinite(d_aic) and d_aic < 2.0) or lo_om <= 0.0)


def _chosen_fit_warnings(chosen: GaussMarkovFit, method: str, rec: _Record, first_order: bool,
                         as_well: bool, d_aic: float) -> list[str]:
    """What a user needs to know about the chosen fit: unresolved white noise, a record or
    lag range short for the correlation time, the first-order model fitting as well, the ACF
    falling back to weighted least squares."""
    warnings = []
    duration, use_lag_s = rec.duration_s, rec.lag_s
    if not chosen.white_resolved:
        warnings.append(f"white noise not resolved (zero-lag excess {chosen.white_var_m2:.3g} m^2, "
                        f"95 % upper bound {chosen.ci['white_noise_std_m'][1]:.3g} m std): the "
                        f"reference is probably as noisy as the baro at short lags")
    b = chosen.beta_per_s
    if duration * b < 20.0:
        warnings.append(f"record too short for the correlation time: {duration:.0f} s is "
                        f"{duration * b:.1f} x 1/beta ({1 / b:.1f} s); expect beta and sigma2 off by "
                        f"tens of per cent -- a record of >= {50 / b:.0f} s is better")
    if use_lag_s * b < 1.0:
        warnings.append(f"the fitted lags (<= {use_lag_s:.0f} s) cover less than one correlation "
                        f"time (1/beta = {1 / b:.0f} s); raise fit.max_lag_s or use a longer record")
    if not first_order and chosen.omega_rad_per_s < 1e-6 * chosen.beta_per_s:
        warnings.append("omega collapsed to 0 (no oscillation in the autocorrelation): the "
                        "first-order model applies; use fit.first_order = true (--first-order)")
    elif not first_order and as_well:
        why = (f"AIC difference {d_aic:.1f} < 2" if np.isfinite(d_aic) and d_aic < 2.0
               else "the omega interval reaches 0")
        warnings.append(f"the first-order model (omega = 0) fits as well ({why}); consider "
                        f"fit.first_order = true")
    if method == "acf" and chosen.quality.get("estimator") == "wls" and duration * b < 20.0:
        warnings.append("acf: record shorter than 20 correlation times: weighted least squares "
                        "with sandwich intervals used instead of the Bartlett GLS")
    if (method == "acf" and chosen.quality.get("estimator") == "wls"
            and duration * chosen.beta_per_s >= 20.0):
        warnings.append("acf: generalised least squares failed or fitted worse; weighted least "
                        "squares used")
    return warnings


def fit_error_model(segments, dt_s: float, *, method: str = "acf", max_lag_s: float = 60.0,
                    first_order: bool = False, both: bool = False,
                    estimator: str = "unbiased") -> ErrorModelFit:
    """Fit the Gauss-Markov baro error model to a segmented error series.

    Parameters
    ----------
    segments : list of 1-D arrays, gap-free regularly sampled baro error pieces, m
    dt_s : float, sample spacing, s
    method : "acf" | "mle"
    max_lag_s : float, longest ACF lag fitted, s (clipped to half the longest segment)
    first_order : bool, use the first-order model (omega = 0) as the chosen fit
    both : bool, also run the other method (reported as ``other``)
    estimator : "unbiased" | "biased" ACF estimator

    Raises
    ------
    RecordTooShort
        Fewer than 100 samples, or fewer than 10 lags to fit.
    ValueError
        Bad method name.
    """
    if method not in ("acf", "mle"):
        raise ValueError(f"method must be 'acf' or 'mle', got {method!r}")
    rec = _usable_record(segments, dt_s, max_lag_s)
    warnings = list(rec.warnings)
    acv = autocovariance(rec.segments, dt_s, rec.kmax, estimator=estimator)
    floor_var = 1e-6 * max(float(acv.acov_m2[0]), 1e-12)
    acf = _acf_fits(acv, rec, dt_s, floor_var)
    mle = None
    if method == "mle" or both:
        mle = _mle_fits(rec, dt_s, acf, floor_var)
        warnings += _mle_warnings(mle, first_order)
    if method == "acf":
        fits, alt = acf, mle
        band = acf.raw_of_order(first_order).model_band_m2
    else:
        fits, alt = mle, acf
        band = mle_band(mle.raw_of_order(first_order), acv.lag_s)
    chosen = fits.of_order(first_order)
    other = alt.of_order(first_order) if both else None
    d_aic, as_well = _compare_orders(method, acv, acf, fits)
    warnings += _chosen_fit_warnings(chosen, method, rec, first_order, as_well, d_aic)
    return ErrorModelFit(chosen=chosen, second=fits.second, first=fits.first, other=other,
                         first_order_fits_as_well=as_well, delta_aic=d_aic, acv=acv,
                         acf_band=band, max_lag_s=rec.lag_s, warnings=warnings)


def undetermined_parameters(f) -> list[str]:
    """Names of sigma2/beta/omega whose 95 % interval is unbounded or spans > 4 decades.

    Such a value is an artefact of the optimiser's bounds, not an estimate: writing it into a
    config would make fuse trust a meaningless model.  (omega's interval may reach 0: that is
    the first-order model, a legitimate answer.)"""
    bad = []
    for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s"):
        if k == "omega_rad_per_s" and f.order == 1:
            continue
        lo, hi = f.ci.get(k, (math.nan, math.nan))
        lo = math.nan if lo is None else float(lo)
        hi = math.nan if hi is None else float(hi)
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= 0:
            bad.append(k)
        elif k != "omega_rad_per_s" and (lo <= 0 or hi / lo > 1e4):
            bad.append(k)
        elif k == "omega_rad_per_s" and lo > 0 and hi / lo > 1e4:
            bad.append(k)
    return bad
