"""Rauch-Tung-Striebel fixed-interval smoothing of the paper's feedback filter
(core/fusion.run_filter), and its predicted covariances.  No production path uses them (fuse
smooths on the engine, estimate/engine.py): the filter-peer benchmark does
(benchmarks/filter_peers.py), and the tests hold them to the dense reference
(tests/feedback_reference.rts_smooth_reference, whose docstring says why RTS is exact with the
feedback resets).  The kernels are generated: benchmarks/_kf_smoother.py, by
tools/gen_kf_kernels.py.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

if str(Path(__file__).resolve().parents[1]) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from baroins_cli.core._kf_prims import SM_A, SM_ALPHA2, SM_BETA, SM_HAS_QX, SM_N, SM_OMEGA, \
    SM_SB, SM_USE_PP, SmootherInputs  # noqa: E402
from baroins_cli.core.fusion import FilterTrack  # noqa: E402
from baroins_cli.core.kalman import baro_stationary_cov  # noqa: E402


def _inputs(track: FilterTrack, use_pp: bool):
    """(SmootherInputs, SM_* vector, P_inf) of a feedback track."""
    mdl = track.model
    gm = mdl.baro
    nx = track.Xf.shape[1]
    has_qx = track.q_extra is not None
    par = np.zeros(SM_N)
    for i, v in ((SM_A, mdl.accel_psd_m2_per_s3), (SM_SB, mdl.bias_psd_m2_per_s5),
                 (SM_BETA, gm.beta_per_s), (SM_OMEGA, gm.omega_rad_per_s),
                 (SM_ALPHA2, gm.alpha_per_s ** 2), (SM_USE_PP, 1.0 if use_pp else 0.0),
                 (SM_HAS_QX, 1.0 if has_qx else 0.0)):
        par[i] = v
    tr = SmootherInputs(track.t_s, track.Xf, track.Xp, track.upper(),
                        track.Pp if use_pp else np.zeros((1, nx, nx)),
                        track.q_extra if has_qx else np.zeros((1, 3)))
    return tr, par, baro_stationary_cov(gm)


def rts_smooth(track: FilterTrack, cov: str = "full") -> tuple[np.ndarray, np.ndarray]:
    """Smoothed total states Xs (m, n) and covariances Ps of a FilterTrack (fast).

    cov : "full" -- Ps (m, n, n); "packed" -- Ps (m, n (n + 1) / 2), the same full covariances
        as upper triangles row by row (fusion.pack_upper; unpack with fusion.unpack_upper);
        "diag" -- Ps (m, n), the variances only.  The numbers are the same in all three; only
        what is stored differs."""
    from benchmarks import _kf_smoother

    modes = {"full": 0, "diag": 1, "packed": 2}
    if cov not in modes:
        raise ValueError(f"cov must be 'full', 'packed' or 'diag', got {cov!r}")
    mode = modes[cov]
    m, nx = track.Xf.shape
    Xs = np.empty_like(track.Xf)
    Ps = np.empty((m, (nx, nx, nx * (nx + 1) // 2)[mode], nx if mode == 0 else 1))
    if m == 0:
        return Xs, (Ps if mode == 0 else Ps[:, :, 0])
    kern = _kf_smoother.rts5 if nx == 5 else _kf_smoother.rts4
    tr, par, pinf = _inputs(track, track.Pp_stored)
    kern(tr, par, pinf, Xs, Ps, mode)
    return Xs, (Ps if mode == 0 else Ps[:, :, 0])


def predicted_cov(track: FilterTrack) -> np.ndarray:
    """(m, n, n) predicted covariances P^- of a fast-path track, recomputed from its Pf exactly
    as the filter formed them."""
    from benchmarks import _kf_smoother

    m, nx = track.Xf.shape
    Pp = np.empty((m, nx, nx))
    if m == 0:
        return Pp
    kern = _kf_smoother.pp5 if nx == 5 else _kf_smoother.pp4
    tr, par, pinf = _inputs(track, False)
    kern(tr, par, pinf, Pp)
    return Pp
