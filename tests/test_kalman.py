"""The paper's feedback formulation (core/fusion.py) against known answers: exact
discretisation, the plain reference (tests/feedback_reference.py), the DARE, positive
definiteness over 10^6 steps, the cosh law, and an independent open-loop textbook filter + RTS
smoother (dense matrices, written here).  The smoother and the P^- recomputation are the
filter-peer benchmark's (benchmarks/feedback_smoother.py)."""
import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_lyapunov, solve_discrete_are

from baroins_cli.core.fusion import FilterOptions, run_filter
from baroins_cli.core.gauss_markov import GaussMarkov2, van_loan
from baroins_cli.core.gravity import free_inertial_error_m, gravity_mps2
from baroins_cli.core.status import Status
from baroins_cli.core.kalman import FilterModel, baro_stationary_cov, phi_q_closed
from benchmarks.feedback_smoother import predicted_cov, rts_smooth
from feedback_reference import reference_filter, rts_smooth_reference

UAV = dict(baro=GaussMarkov2(4.0, 0.04, 0.17), white_noise_std_m=0.5, accel_psd_m2_per_s3=2.5e-3,
           bias_psd_m2_per_s5=1e-8, bias_init_std_mps2=0.2, init_alt_std_m=1.0,
           init_vz_std_mps=0.5, loop3_tau_s=10.0)
PAPER = dict(baro=GaussMarkov2(100.0, 0.04, 0.17), white_noise_std_m=10.0,
             accel_psd_m2_per_s3=2.5e-7, bias_psd_m2_per_s5=1e-12, bias_init_std_mps2=1e-3,
             init_alt_std_m=10.0, init_vz_std_mps=1.0)
MODELS = ("paper", "paper+bias", "loop3")


def model(name, **kw):
    p = dict(UAV)
    p.update(kw)
    return FilterModel(name=name, **p)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("dt", [1e-3, 0.0025, 0.05, 0.1, 1.0, 7.3])
@pytest.mark.parametrize("omega", [0.17, 0.0])
def test_closed_form_phi_q_equals_van_loan(name, dt, omega):
    m = model(name, baro=GaussMarkov2(4.0, 0.04, omega))
    Phi, Q = phi_q_closed(m, dt)
    Phi_r, Q_r = m.discretize(dt)
    np.testing.assert_allclose(Phi, expm(m.F() * dt), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Phi, Phi_r, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Q, Q_r, rtol=1e-8, atol=1e-15 + 1e-10 * np.abs(Q_r).max())


def test_baro_stationary_cov_closed_form():
    for gm in (GaussMarkov2(4.0, 0.04, 0.17), GaussMarkov2(100.0, 0.3, 0.0), GaussMarkov2(1.0, 0.01, 2.0)):
        G = gm.G()
        P = solve_continuous_lyapunov(gm.F(), -(G @ G.T) * gm.q_psd)
        np.testing.assert_allclose(baro_stationary_cov(gm), P, rtol=1e-10, atol=1e-12)
        assert baro_stationary_cov(gm)[0, 0] == pytest.approx(gm.sigma2_m2)


def test_state_layout_and_H():
    m4, m5 = model("paper"), model("paper+bias")
    assert m4.state_names == ("dh_ins", "dv_ins", "dh_baro", "dhdot_baro")
    np.testing.assert_array_equal(m4.H(), [1, 0, -1, 0])
    np.testing.assert_array_equal(m5.H(), [1, 0, 0, -1, 0])
    pc, kc = m5.column_names()
    assert pc == ["P_dh_ins_m2", "P_dv_ins_m2ps2", "P_b_acc_m2ps4", "P_dh_baro_m2", "P_dhdot_baro_m2ps2"]
    assert kc[0] == "K_dh_ins" and kc[1] == "K_dv_ins_per_s"
    # prior: dh_ins = dh_baro + v (+ independent init): exact structure, positive definite
    P0 = m4.P0()
    assert P0[0, 0] == pytest.approx(4.0 + 0.25 + 1.0)
    assert P0[0, 2] == pytest.approx(4.0)
    assert np.linalg.eigvalsh(P0).min() > 0


def _flight(n_imu=20001, imu_hz=200.0, baro_hz=None, jitter=True, seed=0, bias=0.0):
    """IMU at imu_hz with noise; baro at irregular times between IMU samples."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_imu) / imu_hz
    h_true = 50 + 10 * (1 - np.cos(2 * np.pi * t / 40.0))
    a_true = 10 * (2 * np.pi / 40) ** 2 * np.cos(2 * np.pi * t / 40)
    f = -(a_true + gravity_mps2(45.0, h_true)) - bias + 0.05 * np.sqrt(imu_hz) * rng.standard_normal(n_imu)
    if jitter:
        # irregular baro intervals on a 1 ms log clock (few distinct values), off the IMU grid
        tb = np.cumsum(rng.integers(30, 80, size=int(t[-1] / 0.03))) / 1000.0
        tb = tb[tb < t[-1]] + 0.0013
        tb = tb[tb < t[-1]]
    else:
        tb = t[:: int(imu_hz / baro_hz)]
    hb = np.interp(tb, t, h_true) + 0.7 * rng.standard_normal(len(tb))
    hb[len(hb) // 3] += 40.0  # an outlier for the gate
    return t, f, tb, hb


def _some_updates_off(tb, seed=0):
    """Updates switched off on about 5 % of the epochs, in short runs."""
    rng = np.random.default_rng(seed)
    allow = np.ones(len(tb), bool)
    for k in rng.integers(1, len(tb) - 10, size=max(1, len(tb) // 200)):
        allow[k:k + 10] = False
    return allow


@pytest.mark.parametrize("name", MODELS)
def test_fast_path_matches_plain_reference(name):
    t, f, tb, hb = _flight()
    m = model(name)
    allow = _some_updates_off(tb)
    fast = run_filter(m, t, tb, hb, f_down_mps2=f, allow_update=allow)
    ref = reference_filter(m, t, tb, hb, f_down_mps2=f, allow_update=allow)
    np.testing.assert_array_equal(fast.status, ref.status)
    assert (fast.status == Status.REJECTED).sum() == (~allow).sum() > 10
    np.testing.assert_allclose(fast.Xf, ref.Xf, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.Xp, ref.Xp, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.Pf, ref.Pf, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(predicted_cov(fast), ref.Pp, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(fast.K, ref.K, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(fast.alt_ins_free_m, ref.alt_ins_free_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.innovation_m, ref.innovation_m, rtol=0, atol=1e-9)
    if name != "loop3":
        Xs, Ps = rts_smooth(fast)
        Xr, Pr = rts_smooth_reference(ref)
        np.testing.assert_allclose(Xs, Xr, rtol=0, atol=1e-9)
        np.testing.assert_allclose(Ps, Pr, rtol=1e-8, atol=1e-12)


def test_updates_switched_off_near_the_ground_match_the_reference():
    """The updates switched off within 5 m of the first baro sample (as a caller's ground
    band would): no gain there, and P^+ = P^-."""
    t, f, tb, hb = _flight(seed=3)
    m = model("paper")
    allow = (hb - hb[0]) >= 5.0
    allow[0] = True
    fast = run_filter(m, t, tb, hb, f_down_mps2=f, allow_update=allow)
    ref = reference_filter(m, t, tb, hb, f_down_mps2=f, allow_update=allow)
    np.testing.assert_array_equal(fast.status, ref.status)
    off = fast.status == Status.REJECTED
    assert off.sum() > 10 and (fast.status == Status.OK).sum() > 10
    np.testing.assert_allclose(fast.Xf, ref.Xf, rtol=0, atol=1e-9)
    assert np.isnan(fast.K[off]).all()
    # no update: P^+ = P^-  (P^- is recomputed from Pf by another kernel: to rounding)
    np.testing.assert_allclose(fast.Pf[off], predicted_cov(fast)[off], rtol=1e-14, atol=0)


def test_epochs_on_imu_samples_free_ins_equals_core_ins():
    """Epochs on IMU samples: the kernel's free INS is the reference mechanisation exactly."""
    from baroins_cli.core.ins import free_inertial

    t, f, tb, hb = _flight(n_imu=4001, jitter=False, baro_hz=20.0)
    fast = run_filter(model("paper"), t, tb, hb, f_down_mps2=f)
    h, _ = free_inertial(t, f, hb[0], 0.0, 45.0)
    np.testing.assert_allclose(fast.alt_ins_free_m, h[::10], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["paper", "paper+bias"])
def test_steady_state_gain_is_the_dare_solution(name):
    dt = 0.1
    m = model(name, accel_psd_m2_per_s3=1e-2, bias_psd_m2_per_s5=1e-5, init_alt_std_m=0.0)
    n = 20000
    t = np.arange(n) * dt
    f = np.full(n, -gravity_mps2(45.0, 0.0))
    tr = run_filter(m, t, t, np.zeros(n), f_down_mps2=f)
    Phi, Q = m.discretize(dt)
    H = m.H()[None, :]
    Pm = solve_discrete_are(Phi.T, H.T, Q, np.array([[m.R_m2]]))
    K = (Pm @ H.T / (H @ Pm @ H.T + m.R_m2)).ravel()
    np.testing.assert_allclose(tr.K[-1], K, rtol=0, atol=1e-6)
    np.testing.assert_allclose(predicted_cov(tr)[-1], Pm, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("params,name", [(PAPER, "paper"), (UAV, "paper+bias")],
                         ids=["paper-params", "uav-params-bias"])
def test_P_symmetric_positive_definite_over_a_million_steps(params, name):
    p = dict(params)
    p.setdefault("loop3_tau_s", 10.0)
    m = FilterModel(name=name, **p)
    dt = 0.01
    chunk = 200_000
    P0 = None
    last = None
    for c in range(5):
        t = np.arange(chunk + 1) * dt
        f = np.full(len(t), -gravity_mps2(45.0, 0.0))
        mm = m if P0 is None else _with_P0(m, P0)
        tr = run_filter(mm, t, t, np.zeros(len(t)), f_down_mps2=f)
        assert np.all(tr.Pf == np.transpose(tr.Pf, (0, 2, 1)))
        ev = np.linalg.eigvalsh(tr.Pf[1:])
        assert ev.min() > 0, (c, ev.min())
        # well conditioned enough to be useful: the Cholesky factor exists everywhere
        np.linalg.cholesky(tr.Pf[1:])
        P0 = tr.Pf[-1]
        last = tr
    # converged: the last million-step covariance is the DARE's filtered one
    Phi, Q = m.discretize(dt)
    H = m.H()[None, :]
    Pm = solve_discrete_are(Phi.T, H.T, Q, np.array([[m.R_m2]]))
    np.testing.assert_allclose(predicted_cov(last)[-1], Pm, rtol=1e-5, atol=1e-12)


def _with_P0(m, P0):
    class M(FilterModel):
        def P0(self):
            return P0
    return M(**{k: getattr(m, k) for k in m.__dataclass_fields__})


def test_updates_off_the_ins_error_follows_the_cosh_law():
    lat = 45.0
    dt = 0.5
    t = np.arange(0.0, 1500.0 + 1e-9, dt)
    g0 = gravity_mps2(lat, 0.0)
    dA = 1e-4 * 9.80665
    f = np.full_like(t, -g0 - dA)     # truth at rest at h = 0
    tb = t[::4]
    tr = run_filter(model("paper"), t, tb, np.zeros(len(tb)), f_down_mps2=f,
                    options=FilterOptions(lat_deg=lat), allow_update=np.zeros(len(tb), bool))
    assert (tr.status[1:] == Status.REJECTED).all()     # updates switched off
    expected = free_inertial_error_m(dA, tb, lat)
    sel = tb > 100
    np.testing.assert_allclose(tr.Xf[sel, 0], expected[sel], rtol=0.01)
    np.testing.assert_allclose(tr.alt_ins_free_m, tr.Xf[:, 0], rtol=0, atol=1e-9)
    # the growth is far beyond the plain 1/2 dA t^2 after ~1000 s (unstable channel)
    assert tr.Xf[-1, 0] > 1.5 * 0.5 * dA * tb[-1] ** 2
    # covariance grows without updates: A t^3 / 3 + P0
    assert tr.Pf[-1, 0, 0] > 2.5e-3 * tb[-1] ** 3 / 3


def _textbook_open_loop(m, t, f, tb, hb, g):
    """Independent textbook KF + RTS: dense, open loop (no resets), on the free INS error.

    With gravity constant the free INS is linear, the open-loop error state obeys the same
    model, and open loop and feedback are exactly equivalent."""
    n = m.n_states
    F = np.zeros((n, n))
    F[0, 1] = 1.0
    i = 2
    L = np.zeros((n, 3 if m.with_bias else 2))
    L[1, 0] = np.sqrt(m.accel_psd_m2_per_s3)
    if m.with_bias:
        F[1, 2] = -1.0
        L[2, 1] = np.sqrt(m.bias_psd_m2_per_s5)
        i = 3
    b, w = m.baro.beta_per_s, m.baro.omega_rad_per_s
    a = np.hypot(b, w)
    F[i:, i:] = [[0, 1], [-a * a, -2 * b]]
    L[i:, -1] = np.array([1.0, a - 2 * b]) * np.sqrt(2 * b * m.baro.sigma2_m2)
    H = np.zeros(n)
    H[0], H[i] = 1.0, -1.0

    cache = {}

    def disc(dt):  # Van Loan on this F, L (cached: the baro interval is constant here); the
        # kernels use closed forms, van_loan is checked against quadrature (test_foundation)
        key = round(dt * 1e9)
        if key not in cache:
            cache[key] = van_loan(F, L, dt)
        return cache[key]

    # free INS at the baro times (on IMU samples), constant gravity, trapezoid
    v = np.zeros(len(t))
    h = np.zeros(len(t))
    h[0] = hb[0]
    for k in range(len(t) - 1):
        d = t[k + 1] - t[k]
        v[k + 1] = v[k] + (-0.5 * (f[k] + f[k + 1]) - g) * d
        h[k + 1] = h[k] + 0.5 * (v[k] + v[k + 1]) * d
    idx = np.searchsorted(t, tb)
    hf, vf = h[idx], v[idx]
    x = np.zeros(n)
    P = m.P0()
    xs_f, Ps_f, xs_p, Ps_p, Phis = [x], [P], [x], [P], [np.eye(n)]
    for k in range(1, len(tb)):
        Phi, Q = disc(tb[k] - tb[k - 1])
        x = Phi @ x
        P = Phi @ P @ Phi.T + Q
        xs_p.append(x)
        Ps_p.append(P)
        Phis.append(Phi)
        z = hf[k] - hb[k]
        S = H @ P @ H + m.R_m2
        K = P @ H / S
        x = x + K * (z - H @ x)
        P = (np.eye(n) - np.outer(K, H)) @ P
        xs_f.append(x)
        Ps_f.append(P)
    xs = [xs_f[-1]]
    for k in range(len(tb) - 2, -1, -1):
        C = Ps_f[k] @ Phis[k + 1].T @ np.linalg.inv(Ps_p[k + 1])
        xs.insert(0, xs_f[k] + C @ (xs[0] - xs_p[k + 1]))
    xf = np.array(xs_f)
    xs = np.array(xs)
    return hf - xf[:, 0], vf - xf[:, 1], hf - xs[:, 0], vf - xs[:, 1]


@pytest.mark.parametrize("name", ["paper", "paper+bias"])
def test_feedback_equals_open_loop_textbook_with_constant_gravity(name):
    t, f, tb, hb = _flight(n_imu=12001, jitter=False, baro_hz=20.0, bias=0.08, seed=5)
    hb[len(hb) // 3] -= 40.0  # undo the outlier: no gate in the textbook filter
    g = 9.80665
    m = model(name)
    tr = run_filter(m, t, tb, hb, f_down_mps2=f, options=FilterOptions(g_const_mps2=g))
    Xs, _ = rts_smooth(tr)
    hf, vf, hs, vs = _textbook_open_loop(m, t, f, tb, hb, g)
    np.testing.assert_allclose(tr.Xf[:, 0], hf, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.Xf[:, 1], vf, rtol=0, atol=1e-9)
    np.testing.assert_allclose(Xs[:, 0], hs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(Xs[:, 1], vs, rtol=0, atol=1e-9)
