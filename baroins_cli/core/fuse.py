"""One log's fuse computation: AlignedInputs + Config -> FusionResult (no files, no text).

:func:`fuse_inputs` runs the model the config names (core/models.py's table): the
fixed-gain loop on the feedback kernels (core/fusion.py), or the paper's filter and its
bias variant on the linear vertical channel with the self-calibration (core/runs.py), then
resamples to filter.output_rate_hz and puts the reference, truth and onboard altitudes on
the output rows.  The orchestration (reading, aligning, the summary, writing) is
pipeline/fuse.py's; the summary report/fuse_summary.py's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ..config import Config, resolve_config
from ..errors import InputError
from .interp import gap_threshold, interp_no_bridge

if TYPE_CHECKING:
    from ..align import AlignedInputs


@dataclass(frozen=True)
class FusionResult:
    """Per-output-row fused altitude and the filter's diagnostics (m rows, n states).

    Rows are the filter epochs (one per baro sample, time = baro time - baro_delay_s) unless
    filter.output_rate_hz resamples them.  ``alt_fused_m`` is the best estimate (smoothed when
    smoothing is on); ``alt_filtered_m`` the causal filter's.
    """

    model: str
    smoothed: bool
    state_names: tuple
    t_s: np.ndarray
    alt_fused_m: np.ndarray
    alt_fused_std_m: np.ndarray
    alt_filtered_m: np.ndarray
    alt_filtered_std_m: np.ndarray
    vz_fused_mps: np.ndarray
    alt_baro_m: np.ndarray
    alt_ins_free_m: np.ndarray
    innovation_m: np.ndarray
    nis: np.ndarray
    status: np.ndarray             # per row: core.vertical.Status codes
    P_diag: np.ndarray             # (m, n) filtered covariance diagonal
    K: np.ndarray                  # (m, n) gains (NaN where no update)
    cov_columns: tuple = ()
    gain_columns: tuple = ()
    alt_ref_m: np.ndarray | None = None
    alt_truth_m: np.ndarray | None = None
    alt_onboard_m: np.ndarray | None = None
    bias_mps2: np.ndarray | None = None   # total accelerometer-bias estimate (bias models)
    epoch: dict = field(default_factory=dict, repr=False)  # epoch-rate arrays when resampled
    track: object = field(default=None, repr=False)          # core FilterTrack / FuseOutcome
    calibration: object = field(default=None, repr=False)    # core.calibrate.Calibration

    def status_names(self) -> np.ndarray:
        """fused.csv's status column: ok / rejected / reanchored / gap per row."""
        from .vertical import Status
        return np.asarray(Status.names(), dtype=object)[np.asarray(self.status, np.int64)]

    def columns(self, coded_status: bool = False) -> dict:
        """fused.csv columns in docs/design.md order; ``coded_status``: the status column as the
        CSV writer's codes and labels (report/csvfast.Coded), not one string per row."""
        cols = {"time_s": self.t_s, "alt_fused_m": self.alt_fused_m,
                "alt_fused_std_m": self.alt_fused_std_m, "alt_filtered_m": self.alt_filtered_m,
                "alt_filtered_std_m": self.alt_filtered_std_m, "vz_fused_mps": self.vz_fused_mps,
                "alt_baro_m": self.alt_baro_m, "alt_ins_free_m": self.alt_ins_free_m,
                "innovation_m": self.innovation_m, "nis": self.nis}
        if self.alt_ref_m is not None:
            cols["alt_ref_m"] = self.alt_ref_m
        if self.alt_truth_m is not None:
            cols["alt_truth_m"] = self.alt_truth_m
        if coded_status:
            from ..report.csvfast import Coded
            from .vertical import Status
            cols["status"] = Coded(np.asarray(self.status, np.int64), Status.names())
        else:
            cols["status"] = self.status_names()
        return cols


def filter_model(cfg: Config, model: str | None = None):
    """FilterModel from a full config (validated: filter.loop3_tau_s > 0 and the rest)."""
    from .gauss_markov import GaussMarkov2
    from .kalman import FilterModel

    be, acc, fl = cfg.baro_error, cfg.accelerometer, cfg.filter
    return FilterModel(name=model or fl.model,
                       baro=GaussMarkov2(be.sigma2_m2, be.beta_per_s, be.omega_rad_per_s),
                       white_noise_std_m=be.white_noise_std_m,
                       accel_psd_m2_per_s3=acc.psd_m2_per_s3,
                       bias_psd_m2_per_s5=acc.bias_psd_m2_per_s5,
                       bias_init_std_mps2=acc.bias_init_std_mps2,
                       init_alt_std_m=fl.init_alt_std_m, init_vz_std_mps=fl.init_vz_std_mps,
                       loop3_tau_s=fl.loop3_tau_s)


def gate_threshold(p: float) -> float:
    """Chi-square (1 dof) NIS threshold for gate probability p; 0 or >= 1: no gate."""
    if not (0.0 < p < 1.0):
        return math.inf
    return chi2_ppf(p, 1)


def chi2_ppf(p: float, dof: float) -> float:
    """Chi-square quantile.  One degree of freedom: the square of the normal quantile (exact,
    stdlib); 10 000 or more (the NIS band of a long log): Wilson-Hilferty, relative error
    below 1e-7 for 0.01 <= p <= 0.99 (2e-6 in the far tails); otherwise scipy.special
    (importing it costs 0.1-0.3 s, scipy.stats ~1 s)."""
    from statistics import NormalDist

    if dof == 1:
        return NormalDist().inv_cdf(0.5 + 0.5 * p) ** 2
    if dof >= 10000:
        c = 2.0 / (9.0 * dof)
        return dof * (1.0 - c + NormalDist().inv_cdf(p) * math.sqrt(c)) ** 3
    from scipy.special import gammaincinv
    return float(2.0 * gammaincinv(0.5 * dof, p))


# --------------------------------------------------------------------------- compute
def _gap_process_noise(tau, gaps, sigma_a):
    """Extra INS process noise for epochs whose interval overlaps IMU gaps.

    Across an IMU gap of length L the specific force is interpolated, and the acceleration
    really flown is unknown: model it as extra white acceleration noise of PSD
    q = sigma_a^2 L during the gap, so that over the whole gap the velocity variance grows by
    sigma_a^2 L^2 (that of an unknown constant acceleration of std sigma_a).  For an overlap T
    of an epoch interval with the gap: q [[T^3/3, T^2/2], [T^2/2, T]].  Returns (m, 3)
    [q_hh m^2, q_hv m^2/s, q_vv m^2/s^2]."""
    from .runs import gap_noise

    return gap_noise(tau, [(g.start_s, g.end_s) for g in gaps if g.sensor == "imu"], sigma_a)


def initial_vz_from_baro(tau, zb, mdl, t_imu=None, f_down=None, lat_deg=45.0,
                         window_s: float = 2.0) -> tuple[float, float]:
    """Initial vertical speed for the INS from the first window_s seconds of baro, when it is
    significant (> 3 std: a log starting in motion, e.g. --start mid-flight), else 0 (a start
    at rest).  Returns (v0 m/s, its error variance m^2/s^2).

    The baro minus the INS integrated from rest (the IMU's own accelerations) is fitted with
    a line in time; its slope is v0.  Its error variance is the white part R / sum (t - tbar)^2
    plus the correlated baro error's, ~2 (sigma2 - phi(T)) / T^2 over the window T."""
    win = baro_start_window(tau, zb, t_imu, f_down, lat_deg, window_s)
    if win is None:
        return 0.0, 0.0
    return start_slope(*win, mdl)


def baro_start_window(tau, zb, t_imu=None, f_down=None, lat_deg=45.0, window_s: float = 2.0):
    """(times, baro minus the INS integrated from rest) over the first window_s seconds of
    baro, or None when it holds fewer than 3 samples (initial_vz_from_baro's data)."""
    # tau and t_imu are increasing: the windows are index ranges
    nsel = int(np.count_nonzero(tau - tau[0] <= window_s))     # a prefix of tau
    if nsel < 3:
        return None
    tb = tau[:nsel]
    y = zb[:nsel].astype(float)
    if t_imu is not None and f_down is not None:
        from .ins import free_inertial

        lo = int(np.searchsorted(t_imu, tb[0] - 1.0, side="left"))
        hi = int(np.searchsorted(t_imu, tb[-1] + 1.0, side="right"))
        if hi - lo >= 2:
            tk = t_imu[lo:hi]
            ti = np.r_[tb[0], tk[tk > tb[0]]]
            fi = np.interp(ti, t_imu, f_down)
            h_rest, _ = free_inertial(ti, fi, 0.0, 0.0, lat_deg)
            y = y - np.interp(tb, ti, h_rest)
    return tb, y


def start_slope(tb, y, mdl) -> tuple[float, float]:
    """The line fitted to (tb, y): (its slope, the slope's error variance) when the slope is
    significant (> 3 std), else (0, 0) (initial_vz_from_baro)."""
    t = tb - tb.mean()
    T = float(t[-1] - t[0])
    if T <= 0:
        return 0.0, 0.0
    slope = float(np.sum(t * (y - y.mean())) / np.sum(t * t))
    gm = mdl.baro
    var = mdl.R_m2 / float(np.sum(t * t)) + 2.0 * (gm.sigma2_m2 - float(gm.acf(T))) / T ** 2
    if abs(slope) <= 3.0 * math.sqrt(var):
        return 0.0, 0.0
    return slope, var


def _fuse_loop3(inp, cfg, mdl, fl, t_imu, tau, zb, f, allow_update):
    """The classic third-order loop (fixed gains) on the feedback kernels of core/fusion.py."""
    from .fusion import FilterOptions, run_filter

    qgap = None   # no IMU gap: no extra process noise (and no std of the whole IMU record)
    if any(g.sensor == "imu" for g in inp.gaps):
        sigma_a = max(0.5, float(np.std(f))) if f is not None else 1.0
        qgap = _gap_process_noise(tau, inp.gaps, sigma_a)
    v0 = 0.0
    if f is not None:
        v0, v0_var = initial_vz_from_baro(tau, zb, mdl, t_imu, f, float(inp.lat_deg))
        if v0 != 0.0:
            mdl = replace(mdl, init_vz_std_mps=math.sqrt(mdl.init_vz_std_mps ** 2 + v0_var))
    opts = FilterOptions(gate_threshold=gate_threshold(fl.gate_probability), v0_mps=v0,
                         ground_band_m=fl.ground_effect_band_m, ground_alt_m=float(zb[0]),
                         ground_skip=fl.ground_effect_mode == "skip",
                         ground_scale=fl.ground_effect_scale, lat_deg=float(inp.lat_deg),
                         gravity_alt_offset_m=float(inp.baro_to_amsl_m))
    def run(sl):
        ti = slice(max(int(np.searchsorted(t_imu, tau[sl.start], "left")) - 1, 0),
                   int(np.searchsorted(t_imu, tau[sl.stop - 1], "right")) + 1)
        ff = None if f is None else f[ti]
        ia = None if inp.ins_alt_m is None else np.asarray(inp.ins_alt_m, float)[ti]
        iv = None if inp.ins_vz_mps is None else np.asarray(inp.ins_vz_mps, float)[ti]
        o = opts if sl.start == 0 else replace(opts, v0_mps=0.0)
        return run_filter(mdl, t_imu[ti], tau[sl], zb[sl], f_down_mps2=ff, ins_alt_m=ia,
                          ins_vz_mps=iv, options=o,
                          allow_update=None if allow_update is None else allow_update[sl],
                          q_extra=None if qgap is None else qgap[sl])

    tr = _loop3_runs(inp, cfg, fl, t_imu, tau, zb, run)
    n = mdl.n_states
    pu = tr.upper()     # P^+ packed: the diagonal is columns 0, n, n + (n - 1), ...
    pdiag = np.empty((len(tau), n))
    for i, c in enumerate(np.cumsum(np.r_[0, np.arange(n, 1, -1)])):
        pdiag[:, i] = pu[:, c]      # column copies: much cheaper than a fancy-index gather
    st = tr.status.astype(np.int16)     # the kernels write Status codes (core/status.py)
    ep = dict(t_s=tau, alt_fused_m=tr.Xf[:, 0], alt_fused_std_m=np.sqrt(pu[:, 0]),
              alt_filtered_m=tr.Xf[:, 0], alt_filtered_std_m=np.sqrt(pu[:, 0]),
              vz_fused_mps=tr.Xf[:, 1], alt_baro_m=zb, alt_ins_free_m=tr.alt_ins_free_m,
              innovation_m=tr.innovation_m, nis=tr.nis, status=st,
              P_diag=pdiag, K=tr.K, bias_mps2=tr.Xf[:, 2] if mdl.with_bias else None)
    return ep, tr


#: the loop's output guard restarts it, looks again, at most this many times
LOOP3_GUARD_ROUNDS = 8


def _loop3_runs(inp, cfg, fl, t_imu, tau, zb, run):
    """The fixed-gain loop run by run: split where the INS or the baro has a gap longer than
    filter.max_gap_s (the loop restarts from the baro after it, as the self-calibrating
    filter does: integrating a gap's missing specific force took a loop 350 km away), and
    restarted from the baro wherever its output leaves the baro beyond the config's own
    baro-error bound (core/guard.py), ``track.guard`` saying where.  ``run(slice)`` runs
    core.fusion.run_filter on the epochs of one run."""
    from .guard import GUARD_MIN_S, departures
    from .runs import segment

    p = noise_params(cfg)
    gaps = [(g.start_s, g.end_s) for g in inp.gaps if g.sensor == "imu"]
    gap_s = gap_threshold(tau, fl.max_gap_s)
    rate = max(p.beta_per_s, p.omega_rad_per_s)
    restarts = []
    for attempt in range(LOOP3_GUARD_ROUNDS + 1):
        seg = segment(tau, gaps, t_imu[0], t_imu[-1], gap_s, restarts=restarts)
        if len(seg.runs) == 1 and seg.runs[0] == (0, len(tau)):
            tr = run(slice(0, len(tau)))
        else:
            tr = _joined([(a, b, run(slice(a, b))) for a, b in seg.runs], tau, zb,
                         p.white_noise_std_m, set(restarts))
        dep = departures(tau, tr.Xf[:, 0], np.sqrt(np.abs(tr.upper()[:, 0])), zb, p.sigma2_m2,
                         rate, p.white_noise_std_m)
        if attempt == LOOP3_GUARD_ROUNDS:
            break
        new = []
        for a, b in dep:
            if a not in restarts:
                new.append(a)
                continue
            # a departure from a restart (the INS stays wrong): restart every GUARD_MIN_S
            # through it
            k = a
            while True:
                k = int(np.searchsorted(tau, tau[k] + GUARD_MIN_S, "left"))
                if k >= b:
                    break
                if k not in restarts:
                    new.append(k)
        if not new:
            break
        restarts = sorted(restarts + new)
    # what still leaves the baro after the last round is the baro's: the loop cannot follow
    # the baro there (an IMU far noisier than its fixed gains assume)
    left = dep
    if left:
        from .status import Status

        pu = tr.upper()
        for a, b in left:
            tr.Xf[a:b, 0] = zb[a:b]
            pu[a:b, 0] = p.sigma2_m2 + p.white_noise_std_m ** 2
            tr.status[a:b] = int(Status.REANCHORED)
        restarts = sorted(set(restarts) | {a for a, _ in left})
    guard = []
    if left:
        guard.append(f"the loop could not follow the baro for "
                     f"{sum(float(tau[b - 1] - tau[a]) for a, b in left):.0f} s (from "
                     f"{tau[left[0][0]]:.1f} s): the baro is its output there (status "
                     f"reanchored); the IMU is far noisier than the loop's fixed gains assume "
                     f"(use the paper models, which identify its noise)")
    if restarts:
        guard.append(f"the fused altitude left the baro beyond the model's bound at "
                     f"{', '.join(f'{tau[a]:.1f} s' for a in restarts[:5])}"
                     f"{' ...' if len(restarts) > 5 else ''}: the loop restarts from the baro "
                     f"there (status reanchored); check the IMU and attitude (baroins inspect)")
    object.__setattr__(tr, "guard", tuple(guard))   # (frozen: set once, here)
    return tr


def _joined(parts, tau, zb, white_m: float, restarts=frozenset()):
    """One FilterTrack over every epoch from the runs' (start, stop, track): epochs in no run
    (no INS there) are the baro, status gap; a run's first epoch after another's is gap, or
    reanchored where the output guard restarted it."""
    from .fusion import FilterTrack
    from .status import Status

    m = len(tau)
    t0 = parts[0][2]
    n = t0.Xf.shape[1]
    nu = t0.upper().shape[1]
    Xp = np.full((m, n), np.nan)
    Xf = np.full((m, n), np.nan)
    Xp[:, 0] = Xf[:, 0] = zb
    K = np.full((m, n), np.nan)
    Pu = np.zeros((m, nu))
    Pu[:, 0] = white_m ** 2
    nuv = np.full(m, np.nan)
    S = np.full(m, np.nan)
    R = np.full(m, white_m ** 2)
    st = np.full(m, int(Status.GAP), np.int8)
    free = np.full(m, np.nan)
    for i, (a, b, t) in enumerate(parts):
        Xp[a:b], Xf[a:b], K[a:b], Pu[a:b] = t.Xp, t.Xf, t.K, t.upper()
        nuv[a:b], S[a:b], R[a:b], st[a:b] = t.innovation_m, t.S_m2, t.R_m2, t.status
        free[a:b] = t.alt_ins_free_m
        if a > 0:
            st[a] = int(Status.REANCHORED if a in restarts else Status.GAP)
    return FilterTrack(t_s=np.asarray(tau, float), alt_baro_m=np.asarray(zb, float), Xp=Xp,
                       Xf=Xf, Pp=None, Pf=None, K=K, innovation_m=nuv, S_m2=S, R_m2=R,
                       status=st, alt_ins_free_m=free, model=t0.model, Pf_upper=Pu)


def _baro_outside(ep: dict, tau, zb, ins, cfg) -> dict:
    """The loop's epoch arrays (on the epochs ``ins``, inside the inertial data) on every
    epoch: outside it the baro alone, its whole error as the std, status gap (as
    core/runs.py gives the paper models' epochs without INS)."""
    from .vertical import Status

    be = cfg.baro_error
    bstd = math.sqrt(be.sigma2_m2 + be.white_noise_std_m ** 2)
    out = {}
    for k, v in ep.items():
        if v is None or k == "t_s":
            continue
        v = np.asarray(v)
        full = np.full((len(tau),) + v.shape[1:], np.nan if v.dtype.kind == "f" else 0,
                       dtype=v.dtype if v.dtype.kind != "f" else float)
        full[ins] = v
        out[k] = full
    for k in ("alt_fused_m", "alt_filtered_m"):
        out[k][~ins] = zb[~ins]
    for k in ("alt_fused_std_m", "alt_filtered_std_m"):
        out[k][~ins] = bstd
    out["alt_baro_m"] = zb
    out["status"][~ins] = int(Status.GAP)
    out["t_s"] = tau
    out.update({k: None for k, v in ep.items() if v is None})
    return out


def noise_params(cfg: Config):
    """core.vertical.NoiseParams from a full config (or what config.resolve_config takes)."""
    from .vertical import NoiseParams

    cfg = resolve_config(cfg)
    be, acc = cfg.baro_error, cfg.accelerometer
    from .physics import KEYS as PHYS

    return NoiseParams(accel_psd_m2_per_s3=acc.psd_m2_per_s3,
                       bias_psd_m2_per_s5=acc.bias_psd_m2_per_s5, sigma2_m2=be.sigma2_m2,
                       beta_per_s=be.beta_per_s, omega_rad_per_s=be.omega_rad_per_s,
                       white_noise_std_m=be.white_noise_std_m, scale=be.scale,
                       ground_height_m=be.ground_height_m,
                       **{k: getattr(be, k) for k in PHYS})


def free_parameters(cfg: Config, with_bias: bool) -> list[str]:
    """The noise parameters that self-calibration identifies: those the config leaves out."""
    from .calibrate import CONFIG_KEY

    if cfg.filter.calibrate != "auto":
        return []
    given = cfg.user_set
    return [p for p, key in CONFIG_KEY.items() if key not in given
            and (with_bias or p != "bias_psd_m2_per_s5")]


def _fuse_selfcal(inp, cfg, mdl, fl, t_imu, tau, zb, f, smoothed):
    """The paper's filter (and +bias) on the linear vertical channel of core/vertical.py, the
    noise model identified from the log where the config leaves it out (core/calibrate.py)."""
    from .runs import RunInputs, fuse_runs
    from .vertical import Policy, Prior

    params = noise_params(cfg)
    free = free_parameters(cfg, mdl.with_bias)
    m = len(tau)
    rmul = np.ones(m)
    band = fl.ground_effect_band_m
    if band > 0:
        near = (zb - zb[0]) < band
        rmul[near] = -1.0 if fl.ground_effect_mode == "skip" else fl.ground_effect_scale
        rmul[0] = 1.0
    ri = RunInputs(tau=tau, z=zb, t_imu=t_imu, f_down=f, ins_alt=inp.ins_alt_m,
                   ins_vz=inp.ins_vz_mps, lat_deg=float(inp.lat_deg),
                   alt_offset_m=float(inp.baro_to_amsl_m),
                   imu_gaps=[(g.start_s, g.end_s) for g in inp.gaps if g.sensor == "imu"],
                   baro_gap_s=gap_threshold(tau, fl.max_gap_s),
                   r_mult=rmul, saturated=_saturation_mask(inp, t_imu),
                   quiet_stretches=getattr(inp, "quiet_stretches", None),
                   ground=ground_state(inp, tau),
                   physics=_physics_inputs(inp))
    prior = Prior(init_alt_std_m=fl.init_alt_std_m, init_vz_std_mps=fl.init_vz_std_mps,
                  bias_init_std_mps2=cfg.accelerometer.bias_init_std_mps2)
    policy = Policy(gate_nis=gate_threshold(fl.gate_probability), max_reject=2)
    ref = inp.reference() if hasattr(inp, "reference") else None   # the gate's kept samples
    out = fuse_runs(ri, params, prior, with_bias=mdl.with_bias, policy=policy, smooth=smoothed,
                    free=free, defaults=noise_params(Config()),
                    t_ref=None if ref is None else ref.t_s,
                    alt_ref=None if ref is None else ref.alt_m)
    ep = dict(t_s=tau, alt_fused_m=out.alt_fused_m, alt_fused_std_m=out.alt_fused_std_m,
              alt_filtered_m=out.alt_filtered_m, alt_filtered_std_m=out.alt_filtered_std_m,
              vz_fused_mps=out.vz_fused_mps, alt_baro_m=zb,
              alt_ins_free_m=_free_ins(inp, t_imu, f, tau, zb, out),
              innovation_m=out.innovation_m, nis=out.nis, status=out.status.astype(np.int16),
              P_diag=out.P_diag, K=out.K, bias_mps2=out.bias_mps2, _outcome=out)
    return ep, out.calibration


def ground_state(inp, tau):
    """bool per epoch: the log's state says the vehicle is on the ground (landed, or disarmed
    in a log that shows it armed at least once: a log that never sets the armed flag says
    nothing by its absence), the last state before each epoch holding; None without a state."""
    t = getattr(inp, "t_state_s", None)
    if t is None or len(t) == 0:
        return None
    t = np.asarray(t, float)
    k = np.searchsorted(t, tau, side="right") - 1
    seen = k >= 0
    k = np.clip(k, 0, len(t) - 1)
    out = np.zeros(len(tau), bool)
    landed = getattr(inp, "landed", None)
    if landed is not None and len(landed) == len(t):
        out |= np.asarray(landed, bool)[k]
    armed = getattr(inp, "armed", None)
    if armed is not None and len(armed) == len(t) and np.asarray(armed, bool).any():
        out |= ~np.asarray(armed, bool)[k]
    out &= seen
    return out if out.any() else None


def _physics_inputs(inp):
    """core.physics.PhysicsInputs from the AlignedInputs' fields (None for what it lacks)."""
    from .physics import PhysicsInputs

    g = lambda k: getattr(inp, k, None)          # noqa: E731
    return PhysicsInputs(t_thrust_s=g("t_thrust_s"), thrust_norm=g("thrust_norm"),
                         t_air_s=g("t_air_s"), air_body_mps=g("air_body_mps"),
                         baro_temp_c=g("baro_temp_c"), baro_pressure_pa=g("baro_pressure_pa"),
                         t_hag_s=g("t_hag_s"), hag_m=g("hag_m"))


def _saturation_mask(inp, t_imu):
    """The reader's saturated-sample flags on the IMU clock, if it gives any."""
    sat = getattr(inp, "acc_saturated", None)
    if sat is None:
        return None
    sat = np.asarray(sat, bool)
    return sat if len(sat) == len(t_imu) else None


def _free_ins(inp, t_imu, f, tau, zb, out):
    """The uncorrected inertial altitude from the first epoch (the one that diverges), at the
    epochs; NaN once it has left any physical range (|h| > 1e7 m)."""
    if f is None:
        h = np.interp(tau, t_imu, inp.ins_alt_m)
        h = h - h[0] + zb[0]
    else:
        from .vertical import free_ins_at
        v0 = float(out.vz_fused_mps[0]) if np.isfinite(out.vz_fused_mps[0]) else 0.0
        h = free_ins_at(t_imu, f, tau, float(zb[0]), v0, float(inp.lat_deg),
                        float(inp.baro_to_amsl_m))
        h[~(np.abs(h) < 1e7)] = np.nan
    h[(tau < t_imu[0]) | (tau > t_imu[-1])] = np.nan      # no inertial data there
    return h


def fuse_inputs(inp: AlignedInputs, cfg: Config, *, model: str | None = None,
                smooth: bool | None = None, allow_update=None) -> FusionResult:
    """Run the filter (and smoother) on AlignedInputs with a full config (a Config, or
    anything :func:`config.resolve_config` takes)."""
    cfg = resolve_config(cfg)       # a Config as it is: validated where it was built
    fl = cfg.filter
    mdl = filter_model(cfg, model)
    smooth = fl.smooth if smooth is None else bool(smooth)
    smoothed = smooth and mdl.spec.smoothable
    t_imu = np.asarray(inp.t_s, float)
    if len(t_imu) < 2:
        raise InputError("fewer than 2 inertial samples; fuse needs IMU specific force "
                         "(or an external INS altitude) over the flight")
    tb = np.asarray(inp.t_baro_s, float)
    zb = np.asarray(inp.alt_baro_m, float)
    ok = np.isfinite(tb) & np.isfinite(zb)
    tau = tb[ok] - fl.baro_delay_s
    zb = zb[ok]
    # epochs outside the inertial data are kept: the baro alone there (status gap), so that
    # an INS stream that ends early (attitude logging stopped) never truncates the output
    keep = np.ones(len(tau), bool)
    if len(tau):
        keep[1:] &= np.diff(tau) > 0
    tau, zb = tau[keep], zb[keep]
    inside = int(np.count_nonzero((tau >= t_imu[0]) & (tau <= t_imu[-1])))
    if inside < 2:
        raise InputError(f"only {inside} baro samples fall inside the inertial data "
                         f"({t_imu[0]:.1f}-{t_imu[-1]:.1f} s, baro delay {fl.baro_delay_s} s); "
                         f"check the log's time base or --start/--end")
    f = None if inp.f_down_mps2 is None else np.asarray(inp.f_down_mps2, float)
    if f is None and inp.ins_alt_m is None:
        raise InputError("no specific force and no external INS altitude; fuse needs one of them")
    calib = None
    if mdl.spec.fixed_gains:
        ins = (tau >= t_imu[0]) & (tau <= t_imu[-1])
        ep, tr = _fuse_loop3(inp, cfg, mdl, fl, t_imu, tau[ins], zb[ins], f, allow_update)
        if not ins.all():
            ep = _baro_outside(ep, tau, zb, ins, cfg)
    else:
        ep, calib = _fuse_selfcal(inp, cfg, mdl, fl, t_imu, tau, zb, f, smoothed)
        tr = ep.pop("_outcome")
    pc, kc = mdl.column_names()
    rows = dict(ep) if fl.output_rate_hz <= 0 else _resampled(
        ep, tau, fl.output_rate_hz, gap_threshold(tau, fl.max_gap_s))
    t_out = rows["t_s"]

    def side(t, y):
        if t is None or y is None or len(t) < 2:
            return None
        t = np.asarray(t, float)
        y = np.asarray(y, float)
        gap = gap_threshold(t, fl.max_gap_s)
        return interp_no_bridge(t_out, t, y, gap)

    return FusionResult(
        model=mdl.name, smoothed=smoothed, state_names=mdl.state_names, t_s=t_out,
        alt_fused_m=rows["alt_fused_m"], alt_fused_std_m=rows["alt_fused_std_m"],
        alt_filtered_m=rows["alt_filtered_m"], alt_filtered_std_m=rows["alt_filtered_std_m"],
        vz_fused_mps=rows["vz_fused_mps"], alt_baro_m=rows["alt_baro_m"],
        alt_ins_free_m=rows["alt_ins_free_m"], innovation_m=rows["innovation_m"],
        nis=rows["nis"], status=rows["status"], P_diag=rows["P_diag"], K=rows["K"],
        cov_columns=tuple(pc), gain_columns=tuple(kc),
        alt_ref_m=side(*(inp.reference_scored() if hasattr(inp, "reference_scored")
                         else (inp.t_ref_s, inp.alt_ref_m))),
        alt_truth_m=side(inp.t_truth_s, inp.alt_truth_m),
        alt_onboard_m=side(inp.t_onboard_s, inp.alt_onboard_m), bias_mps2=rows["bias_mps2"],
        epoch=ep, track=tr, calibration=calib)


def _resampled(ep: dict, tau, rate_hz: float, gap_s: float) -> dict:
    """The epoch-rate arrays ``ep`` (keyed by FusionResult field) on a regular clock of
    rate_hz over [tau[0], tau[-1]] (filter.output_rate_hz): states and variances interpolated
    (not across baro gaps longer than gap_s), the innovation, NIS and gain only on rows that
    coincide with an epoch, the status of the epoch at or before each row."""
    t_out = np.arange(tau[0], tau[-1] + 0.5 / rate_hz, 1.0 / rate_hz)
    t_out = t_out[t_out <= tau[-1]]
    rows = {"t_s": t_out}
    for k, v in ep.items():
        if k == "t_s":
            continue
        if v is None:
            rows[k] = v
        elif k in ("innovation_m", "nis", "K"):
            # defined at updates only: on the rows that coincide with an epoch
            idx = np.searchsorted(tau, t_out)
            idx = np.clip(idx, 0, len(tau) - 1)
            hit = np.abs(tau[idx] - t_out) < 1e-9
            out = np.full((len(t_out),) + v.shape[1:], np.nan)
            out[hit] = v[idx[hit]]
            rows[k] = out
        elif k == "status":       # the status of the epoch at or before the row
            idx = np.clip(np.searchsorted(tau, t_out + 1e-9, side="right") - 1, 0, len(tau) - 1)
            rows[k] = v[idx]
        else:                     # (m,) or (m, n): interp_no_bridge takes columns
            rows[k] = interp_no_bridge(t_out, tau, v, gap_s)
    return rows
