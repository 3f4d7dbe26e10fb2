"""The paper's feedback formulation: INS mechanisation at the IMU rate + the feedback Kalman
filter at the baro rate.  ``loop3`` runs on it (its fixed gains); the tests hold it to the
engine's total-state filter (estimate/engine.py), where fuse's Kalman models run.

One numba loop walks the IMU samples and the filter epochs (baro times - baro delay) in
time order.  Between epochs it integrates the corrected INS (and, alongside, the free INS)
with the trapezoid rule of :mod:`baroins_cli.core.ins`, splitting IMU steps at the epochs
(specific force interpolated linearly).  At each epoch it predicts the error state over the
whole interval with the exact closed-form (Phi, Q) -- the error model is time invariant, so one
step over the interval equals the product of the IMU-rate steps -- then updates (Joseph form;
every update the caller allows: the fault policy is the engine's) and resets (feedback).  See
kalman.py for symbols and timing, and tests/feedback_reference.py for the plain
implementation this one matches to 1e-9 m.

The loop itself is generated code (core/_kf_unrolled.py, from tools/gen_kf_kernels.py): the
small matrix products written out in scalars per state layout, (Phi, Q) from a small table
keyed by dt, the inputs packed (core/_kf_prims.py); P^- is not stored, P^+ is stored packed.

Outputs are *total-state* estimates (what the benchmark's smoother works on,
benchmarks/feedback_smoother.py): X = [h_m, vz_mps, (bias_mps2,) dh_baro_m, dhdot_baro_mps]
where h, vz are the estimated true altitude and speed and bias is the total estimate of the
acceleration bias.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .gravity import gravity_coeffs
from .interp import float_arrays
from .kalman import FilterModel, baro_stationary_cov
from .loop3 import loop3_gains


@dataclass(frozen=True)
class FilterOptions:
    """Run options of the feedback filter (units in names).

    g_const_mps2 : hold gravity constant (tests of the open-loop equivalence); None: WGS-84
    lat_deg : latitude of the gravity model
    v0_mps : initial INS vertical speed (internal INS)
    gravity_alt_offset_m : the INS altitude (the baro's datum, e.g. ArduPilot's height above
        home) plus this is the altitude above sea level at which normal gravity is evaluated

    The feedback formulation has no fault policy of its own: it takes every update the caller
    allows (``run_filter``'s ``allow_update``).  The gate, the re-anchoring and the ground
    effect are the engine's (estimate/engine.py), where fuse's Kalman models run.
    """

    g_const_mps2: float | None = None
    lat_deg: float = 45.0
    v0_mps: float = 0.0
    gravity_alt_offset_m: float = 0.0


def pack_upper(P: np.ndarray) -> np.ndarray:
    """(m, n, n) symmetric -> (m, n (n + 1) / 2): the upper triangle, row by row."""
    n = P.shape[-1]
    r, c = np.triu_indices(n)
    return np.ascontiguousarray(P[:, r, c])


def unpack_upper(U: np.ndarray, n: int) -> np.ndarray:
    """Inverse of :func:`pack_upper`."""
    r, c = np.triu_indices(n)
    P = np.empty((U.shape[0], n, n))
    P[:, r, c] = U
    P[:, c, r] = U
    return P


class _LazyArray:
    """A FilterTrack field that is either given to the constructor (the reference filter gives
    all) or, when None, computed on first access by ``compute(track)`` and kept.  The fast
    path stores P^+ packed (Pf_upper): an hour at 50 Hz moves 2-3 x 23 MB less memory per
    run."""

    def __init__(self, compute):
        self.compute = compute

    def __set_name__(self, owner, name):
        self.key = "_" + name

    def __get__(self, obj, owner=None):
        if obj is None:
            return None                       # the dataclass default
        P = obj.__dict__.get(self.key)
        if P is None:
            P = self.compute(obj)
            obj.__dict__[self.key] = P
        return P

    def __set__(self, obj, value):
        obj.__dict__[self.key] = value


@dataclass(frozen=True, kw_only=True)
class FilterTrack:
    """Per-epoch filter output (m epochs, n states).  Total-state X (see module doc)."""

    t_s: np.ndarray          # (m,) epoch times, s
    alt_baro_m: np.ndarray   # (m,) the baro samples used
    Xp: np.ndarray           # (m, n) predicted total state (before the update)
    Xf: np.ndarray           # (m, n) filtered total state (after update and reset)
    Pf: np.ndarray = _LazyArray(lambda tr: unpack_upper(tr.Pf_upper, tr.Xf.shape[1]))
    # (m, n, n) filtered error covariance; None: unpacked from Pf_upper on first access
    K: np.ndarray            # (m, n) gain (NaN where no update)
    innovation_m: np.ndarray  # (m,) nu (NaN at the first epoch)
    S_m2: np.ndarray         # (m,) innovation variance
    R_m2: np.ndarray         # (m,) R used
    status: np.ndarray       # (m,) int8 Status codes (core/status.py)
    alt_ins_free_m: np.ndarray  # (m,) free INS altitude at the epochs
    model: FilterModel = field(repr=False, default=None)
    q_extra: np.ndarray | None = field(repr=False, default=None)  # (m, 3) or None, run_filter's
    Pp: np.ndarray | None = field(repr=False, default=None)   # (m, n, n) predicted error
    # covariance when the filter stored it (the reference filter does; the fast path does not:
    # benchmarks/feedback_smoother.predicted_cov recomputes it)
    Pf_upper: np.ndarray | None = field(repr=False, default=None)  # (m, n (n + 1) / 2) P^+
    # packed (pack_upper); None: packed from Pf on demand (see upper())
    guard: tuple = field(repr=False, default=())   # the output guard's warnings (estimate/feedback.py)

    def upper(self) -> np.ndarray:
        """P^+ packed, (m, n (n + 1) / 2) (pack_upper): what the kernels read."""
        if self.Pf_upper is not None:
            return self.Pf_upper
        return pack_upper(np.asarray(self.Pf, float))

    @property
    def Pp_stored(self) -> bool:
        """True when Pp is at hand (given by the filter that made the track)."""
        return self.Pp is not None

    @property
    def nis(self) -> np.ndarray:
        return self.innovation_m ** 2 / self.S_m2


def run_filter(model: FilterModel, t_imu_s, t_epoch_s, alt_baro_m, *, f_down_mps2=None,
               ins_alt_m=None, ins_vz_mps=None, options: FilterOptions = FilterOptions(),
               allow_update=None, q_extra=None) -> FilterTrack:
    """Run the feedback filter (fast path).

    Parameters
    ----------
    model : FilterModel
    t_imu_s : (n,) array, s, strictly increasing, n >= 2
        The IMU clock (or the external INS clock).
    t_epoch_s : (m,) array, s, strictly increasing, inside [t_imu_s[0], t_imu_s[-1]]
        Filter epochs: baro sample times minus the baro delay.
    alt_baro_m : (m,) array, m (up) -- the baro altitude at each epoch.
    f_down_mps2 : (n,) array, specific force along NED down (about -9.8 at rest), or None
    ins_alt_m, ins_vz_mps : (n,) arrays, external INS (used when f_down_mps2 is None);
        ins_vz_mps None: differentiated from ins_alt_m.
    options : FilterOptions
    allow_update : (m,) bool array or None -- False switches the update off at that epoch
        (status REJECTED).
    q_extra : (m, 3) array or None -- extra INS process noise [q_hh m^2, q_hv m^2/s,
        q_vv m^2/s^2] added to P^- at each epoch (IMU gaps).

    Returns
    -------
    FilterTrack
    """
    from . import _kf_unrolled
    from ._kf_prims import FeedbackInputs, FeedbackOutputs

    t_imu, tau, zb = float_arrays(t_imu_s, t_epoch_s, alt_baro_m, contiguous=True)
    m, nx = len(tau), model.n_states
    if f_down_mps2 is not None:
        ext, a1, a2 = 0, np.ascontiguousarray(f_down_mps2, dtype=float), np.zeros(1)
    else:
        ext = 1
        a1 = np.ascontiguousarray(ins_alt_m, dtype=float)
        a2 = (np.gradient(a1, t_imu) if ins_vz_mps is None
              else np.ascontiguousarray(ins_vz_mps, dtype=float))
    allow = (np.ones(m, dtype=np.bool_) if allow_update is None
             else np.ascontiguousarray(allow_update, dtype=np.bool_))
    has_qx = q_extra is not None
    qx = (np.zeros((1, 3)) if q_extra is None
          else np.ascontiguousarray(q_extra, dtype=float).reshape(m, 3))
    out = FeedbackOutputs(Xp=np.empty((m, nx)), Xf=np.empty((m, nx)),
                          Pf=np.empty((m, nx * (nx + 1) // 2)), K=np.empty((m, nx)),
                          nu=np.empty(m), S=np.empty(m), status=np.zeros(m, dtype=np.int8),
                          h_free=np.empty(m), R=np.empty(m))
    kern = _kf_unrolled.kf5 if nx == 5 else _kf_unrolled.kf4
    kern(FeedbackInputs(t_imu, a1, a2, tau, zb, allow, qx), _parameters(model, options, ext, has_qx),
         model.P0(), baro_stationary_cov(model.baro), out)
    return FilterTrack(t_s=tau, alt_baro_m=zb, Xp=out.Xp, Xf=out.Xf, Pf=None, Pf_upper=out.Pf,
                       q_extra=qx if has_qx else None, K=out.K, innovation_m=out.nu,
                       S_m2=out.S, R_m2=out.R, status=out.status, alt_ins_free_m=out.h_free,
                       model=model)


def _parameters(model: FilterModel, options: FilterOptions, ext: int, has_qx: bool):
    """The kernel's parameter vector (core/_kf_prims.py FB_* indices)."""
    from . import _kf_prims as K

    g0, c1, c2 = gravity_coeffs(options.lat_deg, options.gravity_alt_offset_m)
    gm = model.baro
    fixed = 1 if model.spec.fixed_gains else 0
    k1, k2, k3 = loop3_gains(model.loop3_tau_s) if fixed else (0.0, 0.0, 0.0)
    par = np.zeros(K.FB_N)
    for i, v in ((K.FB_EXT, ext), (K.FB_A, model.accel_psd_m2_per_s3),
                 (K.FB_SB, model.bias_psd_m2_per_s5), (K.FB_BETA, gm.beta_per_s),
                 (K.FB_OMEGA, gm.omega_rad_per_s), (K.FB_ALPHA2, gm.alpha_per_s ** 2),
                 (K.FB_R, model.R_m2), (K.FB_G0, g0), (K.FB_C1, c1), (K.FB_C2, c2),
                 (K.FB_GCONST, float(options.g_const_mps2 or 0.0)), (K.FB_FIXED, fixed),
                 (K.FB_K1, k1), (K.FB_K2, k2), (K.FB_K3, k3), (K.FB_V0, float(options.v0_mps)),
                 (K.FB_HAS_QX, 1.0 if has_qx else 0.0)):
        par[i] = v
    return par
