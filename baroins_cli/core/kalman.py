"""Error-state models of the baro-inertial vertical channel (the paper's feedback formulation,
core/fusion.py) and their exact discretisation; the dense reference filter the tests hold the
kernels to is tests/feedback_reference.py.

Symbol table (statsmodels ``Representation`` style; every array float64)
==========================================================================

=========  ==============  ================================================================
symbol     shape           meaning (units)
=========  ==============  ================================================================
n          --              number of states: 4 (``paper``), 5 (``paper+bias``, ``loop3``)
x          (n,)            error state, order below
F          (n, n)          continuous-time dynamics, x' = F x + L w
L          (n, p)          noise input scaled so that w has unit PSD (L L^T = G Qc G^T)
Phi        (n, n)          state transition over dt_s: expm(F dt_s), exact
Q          (n, n)          process-noise covariance over dt_s (Van Loan), exact
P          (n, n)          covariance of the error of the estimate of x
H          (1, n)          measurement matrix, z = H x + v (filterpy's ``H``, *not*
                           statsmodels' observation covariance)
R          scalar          measurement-noise variance, m^2 (= white_noise_std_m^2; times
                           ground_effect_scale inside the ground-effect band)
z          scalar          measurement h_ins - h_baro, m
nu         scalar          innovation z - H x^-, m
S          scalar          innovation variance H P^- H^T + R, m^2
K          (n,)            Kalman gain P^- H^T / S (units: state unit per metre)
NIS        scalar          normalised innovation squared nu^2 / S (chi-square, 1 dof)
=========  ==============  ================================================================

State order, altitude positive up (``h_ins = h_true + dh_ins``; errors are INS/baro minus truth):

=============  ==============  ========  ====================================================
index          name            unit      meaning
=============  ==============  ========  ====================================================
0              dh_ins          m         INS altitude error
1              dv_ins          m/s       INS vertical-speed error (up)
2 (+bias)      b_acc           m/s^2     accelerometer (vertical acceleration) bias error:
                                         INS bias estimate minus true bias, dv_ins' = -b_acc
next           dh_baro         m         baro altitude error, Gauss-Markov x1
next           dhdot_baro      m/s       its second shaping-filter state x2
=============  ==============  ========  ====================================================

Dynamics: dh_ins' = dv_ins; dv_ins' = [-b_acc] + w_acc (PSD A = accelerometer.psd_m2_per_s3);
b_acc' = w_b (random walk, PSD accelerometer.bias_psd_m2_per_s5); the baro states follow the
shaping filter of :mod:`baroins_cli.core.gauss_markov` (PSD 2 beta sigma2).  The INS block is
the paper's (sec. 3.1): it omits the 2g/R coupling of eq. 1, which is ~3e-6 1/s^2 and harmless
in the closed loop where dh_ins is reset to zero at every update (the *mechanisation* does use
gravity at the INS's own altitude, see :mod:`baroins_cli.core.ins`).

Measurement: z = h_ins - h_baro = dh_ins - dh_baro - v, H = [1, 0, (0,) -1, 0], R = std^2.

Timing (per baro sample k, time t_k = baro time - baro_delay_s):
  1. the INS is integrated from t_{k-1} to t_k at the IMU rate (trapezoid in f);
  2. predict:  x^- = Phi(dt) x^+_{k-1},  P^- = Phi P^+ Phi^T + Q(dt),  dt = t_k - t_{k-1};
  3. update with z_k (every update the caller allows), Joseph form;
  4. reset (paper Fig. 5 feedback): h_ins -= dh_ins^+, v_ins -= dv_ins^+, bias estimate
     -= b_acc^+; those states set to zero.  P is unchanged by the reset (the errors of the
     estimates are unchanged; only their mean moves into the nominal INS trajectory).
At k = 0 there is no update: the INS starts at the first baro altitude, and the prior is exact
for that choice: dh_ins = dh_baro + v (+ init_alt_std_m independent), so Var = sigma2 + R
(+ init^2) and Cov(dh_ins, baro states) = P_inf row of the baro.

References: Dadu et al., "Baro-INS Integration with Kalman Filter" (its errata: docs/method.md);
Brown & Hwang, Introduction to Random Signals and Applied Kalman Filtering, 3rd ed., sec. 5.3
(Joseph form), 6.1 (complementary feedback), 6.3 (RTS); Van Loan, IEEE TAC 23(3), 1978.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gauss_markov import GaussMarkov2, baro_pinf, van_loan
from .models import ModelSpec, column_names, model_spec


@dataclass(frozen=True)
class FilterModel:
    """Everything the filter needs to know about the sensors (SI units in the names).

    Parameters
    ----------
    name : str
        A model of :data:`baroins_cli.core.models.MODELS`: ``"paper"`` (4 states),
        ``"paper+bias"`` (5), ``"loop3"`` (5-state error model, fixed gains of the
        third-order loop; see :mod:`baroins_cli.core.loop3`).  Its layout and properties
        are that table's (``spec``).
    baro : GaussMarkov2
        Correlated baro error (sigma2_m2, beta_per_s, omega_rad_per_s).
    white_noise_std_m : float
        White baro noise std, m; R = its square.
    accel_psd_m2_per_s3 : float
        PSD A of the vertical specific-force noise.
    bias_psd_m2_per_s5, bias_init_std_mps2 : float
        Random-walk PSD and initial std of the accelerometer bias (bias models only).
    init_alt_std_m : float
        INS initial altitude std *beyond* the first baro sample it is set from, m.
    init_vz_std_mps : float
        INS initial vertical speed std, m/s (the INS starts at rest).
    loop3_tau_s : float
        Time constant of the third-order loop (``loop3`` only), s.
    """

    name: str
    baro: GaussMarkov2
    white_noise_std_m: float
    accel_psd_m2_per_s3: float
    bias_psd_m2_per_s5: float = 0.0
    bias_init_std_mps2: float = 0.0
    init_alt_std_m: float = 0.0
    init_vz_std_mps: float = 0.5
    loop3_tau_s: float = 10.0

    @property
    def spec(self) -> ModelSpec:
        """The model's entry in the model table (core/models.py)."""
        return model_spec(self.name)

    @property
    def with_bias(self) -> bool:
        return self.spec.with_bias

    @property
    def n_states(self) -> int:
        return self.spec.n_states

    @property
    def n_ins(self) -> int:
        """Number of INS-group states (reset into the nominal INS after each update)."""
        return self.spec.n_ins

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.spec.states

    @property
    def R_m2(self) -> float:
        return float(self.white_noise_std_m) ** 2

    def H(self) -> np.ndarray:
        h = np.zeros(self.n_states)
        h[0] = 1.0
        h[self.n_ins] = -1.0
        return h

    def F(self) -> np.ndarray:
        n, i = self.n_states, self.n_ins
        F = np.zeros((n, n))
        F[0, 1] = 1.0
        if self.with_bias:
            F[1, 2] = -1.0
        F[i:, i:] = self.baro.F()
        return F

    def L(self) -> np.ndarray:
        """Noise input, unit-PSD white noises: [w_acc, (w_bias,) w_baro]."""
        n, i = self.n_states, self.n_ins
        L = np.zeros((n, i))
        L[1, 0] = np.sqrt(self.accel_psd_m2_per_s3)
        if self.with_bias:
            L[2, 1] = np.sqrt(self.bias_psd_m2_per_s5)
        L[i:, i - 1:i] = self.baro.G() * np.sqrt(self.baro.q_psd)
        return L

    def discretize(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact (Phi, Q) over dt_s by Van Loan's method on the full matrices (reference)."""
        return van_loan(self.F(), self.L(), dt_s)

    def P0(self) -> np.ndarray:
        """Prior covariance at the first baro sample (see the module doc, timing)."""
        n, i = self.n_states, self.n_ins
        Pb = baro_stationary_cov(self.baro)
        P = np.zeros((n, n))
        P[i:, i:] = Pb
        P[0, 0] = Pb[0, 0] + self.R_m2 + self.init_alt_std_m ** 2
        P[0, i:] = Pb[0, :]
        P[i:, 0] = Pb[:, 0]
        P[1, 1] = self.init_vz_std_mps ** 2
        if self.with_bias:
            P[2, 2] = self.bias_init_std_mps2 ** 2
        return P

    def column_names(self) -> tuple[list[str], list[str]]:
        """(covariance.csv names, gains.csv names) of the states, e.g. P_dh_ins_m2, K_dv_ins_per_s."""
        return column_names(self.state_names)


def ins_phi_q(dt, nx, ni, A, Sb, Phi, Q):
    """Zero (nx, nx) Phi and Q, then fill the INS block of (Phi, Q) over dt in closed form
    (F nilpotent): altitude, speed and, with ni == 3, the accelerometer bias (random walk
    of PSD Sb); A is the specific-force noise PSD.  Plain scalar Python, compiled into the
    kernels by core/_kf_prims.py."""
    for r in range(nx):
        for c in range(nx):
            Phi[r, c] = 0.0
            Q[r, c] = 0.0
    Phi[0, 0] = 1.0
    Phi[1, 1] = 1.0
    Phi[0, 1] = dt
    dt2 = dt * dt
    dt3 = dt2 * dt
    Q[0, 0] = A * dt3 / 3.0
    Q[0, 1] = A * dt2 / 2.0
    Q[1, 1] = A * dt
    if ni == 3:
        Phi[2, 2] = 1.0
        Phi[0, 2] = -dt2 / 2.0
        Phi[1, 2] = -dt
        Q[0, 0] += Sb * dt3 * dt2 / 20.0
        Q[0, 1] += Sb * dt2 * dt2 / 8.0
        Q[1, 1] += Sb * dt3 / 3.0
        Q[0, 2] = -Sb * dt3 / 6.0
        Q[1, 2] = -Sb * dt2 / 2.0
        Q[2, 2] = Sb * dt
        Q[2, 0] = Q[0, 2]
        Q[2, 1] = Q[1, 2]
    Q[1, 0] = Q[0, 1]


def baro_stationary_cov(gm: GaussMarkov2) -> np.ndarray:
    """Closed-form P_inf of the shaping filter: sigma2 [[1, -beta], [-beta, (alpha^2 + c^2)/2]],
    c = alpha - 2 beta (from F P + P F^T + G q G^T = 0; checked against scipy in the tests)."""
    a = gm.alpha_per_s
    i00, i01, i11 = baro_pinf(gm.sigma2_m2, gm.beta_per_s, a, a * a)
    return np.array([[i00, i01], [i01, i11]])


def phi_q_closed(model: FilterModel, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (Phi, Q) in closed form (what the fast path computes per step).

    INS block: polynomial (F nilpotent).  Baro block: expm of the damped oscillator,
    e^{-beta t}[cos(omega t) I + sin(omega t)/omega (F + beta I)], and, the process being
    stationary, Q = P_inf - Phi P_inf Phi^T (exact).
    """
    n, i = model.n_states, model.n_ins
    dt = float(dt_s)
    A = model.accel_psd_m2_per_s3
    Phi = np.zeros((n, n))
    Q = np.zeros((n, n))
    Phi[0, 0] = Phi[1, 1] = 1.0
    Phi[0, 1] = dt
    Q[0, 0] = A * dt ** 3 / 3.0
    Q[0, 1] = Q[1, 0] = A * dt ** 2 / 2.0
    Q[1, 1] = A * dt
    if model.with_bias:
        Sb = model.bias_psd_m2_per_s5
        Phi[2, 2] = 1.0
        Phi[0, 2] = -dt * dt / 2.0
        Phi[1, 2] = -dt
        Q[0, 0] += Sb * dt ** 5 / 20.0
        Q[0, 1] += Sb * dt ** 4 / 8.0
        Q[1, 0] = Q[0, 1]
        Q[1, 1] += Sb * dt ** 3 / 3.0
        Q[0, 2] = Q[2, 0] = -Sb * dt ** 3 / 6.0
        Q[1, 2] = Q[2, 1] = -Sb * dt ** 2 / 2.0
        Q[2, 2] = Sb * dt
    gm = model.baro
    b, w = gm.beta_per_s, gm.omega_rad_per_s
    a2 = gm.alpha_per_s ** 2
    e = np.exp(-b * dt)
    c = np.cos(w * dt)
    s = np.sin(w * dt) / w if w > 0 else dt
    Pb = np.array([[e * (c + b * s), e * s], [-a2 * e * s, e * (c - b * s)]])
    Phi[i:, i:] = Pb
    Pinf = baro_stationary_cov(gm)
    Q[i:, i:] = Pinf - Pb @ Pinf @ Pb.T
    return Phi, Q


def joseph_update(x, P, H, R, nu, K=None):
    """Measurement update in Joseph form; returns (x+, P+, K, S).

    P+ = (I - K H) P (I - K H)^T + K R K^T is valid for *any* gain K (so it also gives the
    true error covariance of the fixed-gain third-order loop) and keeps P symmetric positive
    definite under rounding, where the short form P - K H P can lose both over 10^5+ steps.
    """
    S = float(H @ P @ H + R)
    if K is None:
        K = P @ H / S
    IKH = np.eye(len(x)) - np.outer(K, H)
    Pn = IKH @ P @ IKH.T + R * np.outer(K, K)
    return x + K * nu, 0.5 * (Pn + Pn.T), K, S
