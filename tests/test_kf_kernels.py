"""The generated scalar kernels of the feedback formulation (core/_kf_unrolled.py, and the
benchmark's smoother, benchmarks/_kf_smoother.py) and loop3's start helpers: the committed
modules are the generator's output; every branch against the plain reference
(tests/feedback_reference.py) or a second implementation: dt changing mid-log (more distinct
dt than the (Phi, Q) table holds), IMU-gap process noise, both layouts, loop3, P^- not stored
(recomputed), the diagonal-only smoother, the external-INS path."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from baroins_cli.core.fusion import FilterOptions, run_filter
from baroins_cli.estimate.feedback import baro_start_window, initial_vz_from_baro, start_slope
from benchmarks.feedback_smoother import predicted_cov, rts_smooth
from feedback_reference import reference_filter, rts_smooth_reference

from test_kalman import _flight, model

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("which,path", [("filter", "baroins_cli/core/_kf_unrolled.py"),
                                        ("smoother", "benchmarks/_kf_smoother.py")])
def test_committed_kernels_are_the_generator_output(which, path):
    spec = importlib.util.spec_from_file_location("gen_kf_kernels", REPO / "tools" / "gen_kf_kernels.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    committed = (REPO / path).read_text()
    assert gen.generate(which) == committed, f"rerun: python tools/gen_kf_kernels.py {which} > {path}"


def _gap_noise(tb, t0, t1, q=0.3):
    """An (m, 3) extra INS process noise over [t0, t1] (what fuse adds across IMU gaps)."""
    qx = np.zeros((len(tb), 3))
    lo = np.maximum(tb[:-1], t0)
    hi = np.minimum(tb[1:], t1)
    T = np.clip(hi - lo, 0.0, None)
    qx[1:] = np.c_[q * T ** 3 / 3, q * T ** 2 / 2, q * T]
    return qx


@pytest.mark.parametrize("name", ["paper", "paper+bias", "loop3"])
def test_gap_noise_and_many_distinct_dt_match_the_reference(name):
    t, f, tb, hb = _flight(n_imu=12001, seed=11)
    d = np.diff(tb)
    assert len(np.unique(d)) > 16          # more distinct dt than the (Phi, Q) table holds
    qx = _gap_noise(tb, 20.0, 23.0)
    m = model(name)
    opts = FilterOptions()
    fast = run_filter(m, t, tb, hb, f_down_mps2=f, options=opts, q_extra=qx)
    ref = reference_filter(m, t, tb, hb, f_down_mps2=f, options=opts, q_extra=qx)
    np.testing.assert_array_equal(fast.status, ref.status)
    np.testing.assert_allclose(fast.Xf, ref.Xf, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.Pf, ref.Pf, rtol=1e-9, atol=1e-13)
    pp = predicted_cov(fast)
    np.testing.assert_allclose(pp, ref.Pp, rtol=1e-9, atol=1e-13)   # recomputed P^-
    in_gap = (tb > 20.5) & (tb < 23.0)
    plain = run_filter(m, t, tb, hb, f_down_mps2=f, options=opts)
    assert (pp[in_gap, 1, 1] > predicted_cov(plain)[in_gap, 1, 1] + 0.01).all()
    if name != "loop3":
        Xs, Ps = rts_smooth(fast)
        Xr, Pr = rts_smooth_reference(ref)
        np.testing.assert_allclose(Xs, Xr, rtol=0, atol=1e-9)
        np.testing.assert_allclose(Ps, Pr, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("name", ["paper", "paper+bias"])
def test_smoother_with_stored_pp_equals_recomputed_and_diag_equals_full(name):
    """rts_smooth on the reference's track (P^- given) against the fast track (P^- recomputed
    in the smoother), and cov='diag' against the full covariances' diagonal."""
    t, f, tb, hb = _flight(n_imu=8001, seed=4)
    m = model(name)
    allow = (hb - hb[0]) >= 5.0
    allow[0] = True
    fast = run_filter(m, t, tb, hb, f_down_mps2=f, allow_update=allow)
    ref = reference_filter(m, t, tb, hb, f_down_mps2=f, allow_update=allow)
    assert not fast.Pp_stored and ref.Pp_stored
    Xs, Ps = rts_smooth(fast)
    Xr, Pr = rts_smooth(ref)
    np.testing.assert_allclose(Xs, Xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(Ps, Pr, rtol=1e-8, atol=1e-12)
    Xd, Pd = rts_smooth(fast, cov="diag")
    np.testing.assert_array_equal(Xd, Xs)
    n = m.n_states
    np.testing.assert_array_equal(Pd, Ps[:, np.arange(n), np.arange(n)])
    from baroins_cli.core.fusion import unpack_upper

    Xq, Pq = rts_smooth(fast, cov="packed")
    np.testing.assert_array_equal(Xq, Xs)
    np.testing.assert_array_equal(unpack_upper(Pq, n), Ps)
    with pytest.raises(ValueError, match="cov"):
        rts_smooth(fast, cov="upper")


@pytest.mark.parametrize("name", ["paper", "paper+bias"])
def test_external_ins_path_equals_the_internal_ins_with_constant_gravity(name):
    """The external-INS branch, fed the free INS the internal branch integrates (epochs on
    IMU samples, constant gravity: the corrections are then exactly linear), gives the same
    filtered and smoothed altitude."""
    from baroins_cli.core.ins import free_inertial

    g = 9.80665
    t, f, tb, hb = _flight(n_imu=12001, jitter=False, baro_hz=20.0, seed=6, bias=0.05)
    hb[len(hb) // 3] -= 40.0
    m = model(name)
    opts = FilterOptions(g_const_mps2=g)
    tr = run_filter(m, t, tb, hb, f_down_mps2=f, options=opts)
    h_ins, v_ins = free_inertial(t, f, hb[0], 0.0, 45.0, g_const=g)
    te = run_filter(m, t, tb, hb, ins_alt_m=h_ins, ins_vz_mps=v_ins, options=opts)
    np.testing.assert_allclose(te.alt_ins_free_m, tr.alt_ins_free_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(te.Xf[:, 0], tr.Xf[:, 0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(te.Pf, tr.Pf, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(rts_smooth(te)[0][:, 0], rts_smooth(tr)[0][:, 0], rtol=0, atol=1e-6)


def _start_window_masks(tau, zb, t_imu, f_down, lat_deg=45.0, window_s=2.0):
    """baro_start_window as it was, with boolean masks over the whole clocks."""
    from baroins_cli.core.ins import free_inertial

    sel = tau - tau[0] <= window_s
    if sel.sum() < 3:
        return None
    tb = tau[sel]
    y = zb[sel].astype(float)
    k = (t_imu >= tb[0] - 1.0) & (t_imu <= tb[-1] + 1.0)
    if k.sum() >= 2:
        ti = np.r_[tb[0], t_imu[k & (t_imu > tb[0])]]
        fi = np.interp(ti, t_imu, f_down)
        h_rest, _ = free_inertial(ti, fi, 0.0, 0.0, lat_deg)
        y = y - np.interp(tb, ti, h_rest)
    return tb, y


@pytest.mark.parametrize("start", [0.0, 0.1, 7.3])
def test_initial_vz_window_search_equals_the_masks(start):
    t, f, tb, hb = _flight(n_imu=4001, seed=2)
    sel = tb >= start
    tau, zb = tb[sel], hb[sel] + 3.0 * (tb[sel] - tb[sel][0])     # a start in motion
    tau = np.r_[tau[:5], tau[0] + 2.0, tau[6:]] if start == 0.1 else tau   # an epoch on the edge
    tau = np.unique(tau)
    zb = zb[: len(tau)]
    tw, yw = baro_start_window(tau, zb, t, f, 45.0)
    tm, ym = _start_window_masks(tau, zb, t, f, 45.0)
    np.testing.assert_array_equal(tw, tm)
    np.testing.assert_array_equal(yw, ym)
    got = initial_vz_from_baro(tau, zb, model("paper"), t, f, 45.0)
    assert got == start_slope(tm, ym, model("paper"))
    assert got[0] != 0.0
    assert baro_start_window(tau[:2], zb[:2], t, f) is None
    assert initial_vz_from_baro(tau[:2], zb[:2], model("paper"), t, f) == (0.0, 0.0)
