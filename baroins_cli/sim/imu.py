"""The unkind IMU: motor vibration, a fast internal rate, how the samples are logged, clipping.

Signal (body FRD, per axis j) at any time t inside the flight::

    a_j(t) = f_body_j(t) + b_j + (C_nb^T [0, 0, dA])_j + vib_j(t) + n_j

- ``f_body`` the true specific force (``trajectory``), ``b`` the constant bias, ``dA`` the
  constant down error, ``n`` white noise of density ``acc_noise_density`` at the sampling
  rate of the sensor (std = density sqrt(rate)).
- ``vib_j(t) = env(t) thr(t) rms_j sqrt(2) / |r| sum_h r_h sin(2 pi h phi(t) + theta_jh)``:
  harmonics h = 1, 2, ... of a motor frequency ``vib_freq_hz thr^vib_freq_exp`` (phi its
  integral, cycles), amplitude proportional to the throttle ``thr`` (1 = hover/cruise; see
  :func:`throttle`), so at thr = 1 the RMS on body z is ``vib_rms_mps2`` and on x, y
  ``vib_xy_ratio`` times that.  Random phases theta per axis and harmonic (seeded).  ``env``
  is 0 with the motors off, 1 with them on (1 s spin-up).

Logging (``imu_mode``):

- ``direct`` (the historical model): a(t_k) at the log times, noise at the log rate, so the
  logged white noise has PSD density^2.
- ``instant``: the sensor runs at ``imu_internal_rate_hz`` and the log keeps every m-th
  sample (a(t_k), noise std density sqrt(internal rate)): vibration above the log Nyquist
  aliases, and the logged white noise has PSD density^2 internal/log.
- ``average``: the log sample at t_k is the mean of the N = ceil(internal / log) internal
  samples in (t_k - 1/log, t_k] (a delta-velocity / dt, as ArduPilot and PX4 log): white PSD
  density^2, vibration attenuated by the boxcar (a sinusoid of f by
  |sin(pi f / fs)| / (N |sin(pi f / (N fs))|)) and aliased.

Clipping (``acc_range_g`` > 0): each body-axis sample of the sensor saturates at
+-range g (g = 9.80665) before averaging; ``clipped`` marks the logged samples whose window
held a saturated sample on that axis.
"""
from __future__ import annotations

import numpy as np

from .trajectory import G_STD, _smoothstep, body_rates_radps

CONTROL_RATE_HZ = 100.0
CHUNK_SAMPLES = 24_000            # internal samples per pass (cache-sized: faster than big)
IDLE_THROTTLE = 0.3


def throttle(traj, t_s, ev) -> np.ndarray:
    """Throttle (thrust / weight for multirotors; 1 at hover or cruise) at log times ``t_s``,
    times the motor envelope (0 off, 1 on, a 1 s spin-up; 0.5 s spin-down)."""
    tp = np.asarray(t_s, dtype=float) - traj.t0_s
    env = (_smoothstep(tp, traj.motors_on_s, traj.motors_on_s + 1.0)
           * (1.0 - _smoothstep(tp, traj.motors_off_s - 0.5, traj.motors_off_s)))
    f = ev.get("thrust_ned_mps2", ev["f_ned_mps2"])      # the rotors' part, with drag
    h_rel = ev["alt_m"] - traj.home_alt_m
    air = _smoothstep(h_rel, 0.0, 0.3)
    lift = IDLE_THROTTLE + (np.clip(np.linalg.norm(f, axis=1) / G_STD, 0.2, 1.6)
                            - IDLE_THROTTLE) * air
    if traj.attitude_model == "copter":
        thr = lift
    else:
        vel, acc = ev["vel_ned_mps"], ev["acc_ned_mps2"]
        vh = np.hypot(vel[:, 0], vel[:, 1])
        vdot = (vel[:, 0] * acc[:, 0] + vel[:, 1] * acc[:, 1]) / np.maximum(vh, 1e-6)
        sin_gamma = -vel[:, 2] / np.maximum(np.linalg.norm(vel, axis=1), 1e-6)
        # thrust = drag + m V' + m g sin(gamma); drag/weight ~ 0.1 at cruise -> thr 1; the
        # drag the same at every speed unless the profile says its cruise speed
        drag = 0.75
        if getattr(traj, "cruise_mps", 0.0) > 0:
            va = vel - traj.wind_ned(t_s)
            drag = 0.75 * (np.linalg.norm(va, axis=1) / traj.cruise_mps) ** 2
        push = np.clip(drag + 2.5 * (vdot / G_STD + sin_gamma), 0.2, 1.3)
        moving = _smoothstep(vh, 0.5, 3.0)
        push = IDLE_THROTTLE + (push - IDLE_THROTTLE) * np.maximum(moving, air)
        if traj.attitude_model == "quadplane":
            w = _smoothstep(vh, *traj.hover_blend_mps)
            thr = (1 - w) * lift + w * push
        else:
            thr = push
    return env * thr


class Vibration:
    """Motor vibration as a continuous function of time (see the module docstring)."""

    def __init__(self, p, traj, rng: np.random.Generator):
        self.rms = float(p.vib.rms_mps2) * np.array([p.vib.xy_ratio, p.vib.xy_ratio, 1.0])
        r = np.asarray(p.vib.harmonics, dtype=float)
        self.r = r * np.sqrt(2.0) / np.sqrt(np.sum(r * r))
        self.theta = rng.uniform(0.0, 2 * np.pi, (3, len(r)))
        self.h = np.arange(1, len(r) + 1, dtype=float)
        dt = 1.0 / CONTROL_RATE_HZ
        tg = traj.t0_s - 1.0 + np.arange(int(np.ceil((traj.duration_s + 3.0) / dt)) + 1) * dt
        thr = np.concatenate([throttle(traj, tg[i:i + CHUNK_SAMPLES],
                                       traj.evaluate(tg[i:i + CHUNK_SAMPLES]))
                              for i in range(0, len(tg), CHUNK_SAMPLES)])
        self.t, self.dt = tg, dt
        self.amp = thr
        self.freq = p.vib.freq_hz * np.maximum(thr, 0.0) ** p.vib.freq_exp
        self.phase = np.concatenate([[0.0], np.cumsum(0.5 * dt * (self.freq[1:] + self.freq[:-1]))])

    def __call__(self, t_s) -> np.ndarray:
        """(n, 3) vibration (m/s^2, body) at times ``t_s``; phi the exact integral of the
        piecewise-linear frequency."""
        t = np.asarray(t_s, dtype=float)
        i = np.clip(((t - self.t[0]) / self.dt).astype(np.int64), 0, len(self.t) - 2)
        d = np.clip(t - self.t[i], 0.0, self.dt)
        f0, f1 = self.freq[i], self.freq[i + 1]
        phi = self.phase[i] + f0 * d + 0.5 * (f1 - f0) / self.dt * d * d
        amp = self.amp[i] + (self.amp[i + 1] - self.amp[i]) * d / self.dt
        out = np.zeros((len(t), 3))
        ang = 2 * np.pi * phi[:, None] * self.h[None, :]
        for j in range(3):
            if self.rms[j] > 0:
                out[:, j] = amp * self.rms[j] * (np.sin(ang + self.theta[j]) @ self.r)
        return out


def logged_white_std_mps2(p) -> float:
    """Std of the white accelerometer noise on one logged sample, per axis: the density at
    the sensor's rate when every m-th sample is logged (``instant``), at the log rate otherwise
    (``average``: N samples' mean has the log rate's std)."""
    rate = p.log.imu_internal_rate_hz if p.log.imu_mode == "instant" else p.log.imu_rate_hz
    return p.imu.acc_noise_density * np.sqrt(rate)


def internal_factor(p) -> int:
    """N internal samples per logged sample (1 for ``direct``/``instant``)."""
    if p.log.imu_mode != "average":
        return 1
    return max(int(np.ceil(p.log.imu_internal_rate_hz / p.log.imu_rate_hz - 1e-9)), 1)


def simulate_imu(p, traj, t_imu, ev, r_acc, r_gyr, r_vib) -> dict:
    """Logged accelerometer and gyro samples at ``t_imu`` for ``instant``/``average`` modes,
    or with vibration/clipping in ``direct`` mode.  ``ev`` is ``traj.evaluate(t_imu)``.

    Returns a dict: ``acc`` (n, 3) logged; ``gyr`` (n, 3); ``f_body_true`` / ``f_down_true``
    (the window means in ``average`` mode, else at t_k); ``noise`` (n, 3) the logged white
    noise; ``vib`` (n, 3) the logged vibration (before clipping); ``clipped`` (n, 3) bool or
    None; ``throttle`` (n,) at t_k.
    """
    bias = np.asarray(p.imu.acc_bias_mps2, dtype=float)
    vib = Vibration(p, traj, r_vib) if p.vib.rms_mps2 > 0 else None
    rng_range = p.imu.acc_range_g * G_STD if p.imu.acc_range_g > 0 else None
    n = len(t_imu)
    N = internal_factor(p)
    sensor_rate = p.log.imu_rate_hz * N if p.log.imu_mode == "average" else (
        p.log.imu_internal_rate_hz if p.log.imu_mode == "instant" else p.log.imu_rate_hz)
    sd = p.imu.acc_noise_density * np.sqrt(sensor_rate)
    if N == 1:
        C = ev["C_nb"]
        f_body = np.einsum("nji,nj->ni", C, ev["f_ned_mps2"])
        noise = r_acc.standard_normal((n, 3)) * sd
        acc = f_body + bias + C[:, 2, :] * p.imu.const_acc_error_mps2 + noise
        v = vib(t_imu) if vib is not None else np.zeros((n, 3))
        if vib is not None:
            acc = acc + v
        clipped = None
        if rng_range is not None:
            clipped = np.abs(acc) >= rng_range
            acc = np.clip(acc, -rng_range, rng_range)
        f_down = ev["f_ned_mps2"][:, 2]
    else:
        acc = np.empty((n, 3))
        f_body = np.empty((n, 3))
        f_down = np.empty(n)
        noise = np.empty((n, 3))
        v = np.zeros((n, 3))
        clipped = np.zeros((n, 3), dtype=bool) if rng_range is not None else None
        offs = (np.arange(N) - (N - 1)) / (N * p.log.imu_rate_hz)    # window (t_k - T, t_k]
        step = max(CHUNK_SAMPLES // N, 1)
        for a in range(0, n, step):
            b = min(a + step, n)
            ti = (t_imu[a:b, None] + offs[None, :]).ravel()
            e = traj.evaluate(ti)
            C = e["C_nb"]
            fb = np.einsum("nji,nj->ni", C, e["f_ned_mps2"])
            w = r_acc.standard_normal((len(ti), 3)) * sd
            x = fb + bias + C[:, 2, :] * p.imu.const_acc_error_mps2 + w
            if vib is not None:
                vi = vib(ti)
                x = x + vi
                v[a:b] = vi.reshape(b - a, N, 3).mean(axis=1)
            if rng_range is not None:
                clipped[a:b] = (np.abs(x) >= rng_range).reshape(b - a, N, 3).any(axis=1)
                x = np.clip(x, -rng_range, rng_range)
            acc[a:b] = x.reshape(b - a, N, 3).mean(axis=1)
            f_body[a:b] = fb.reshape(b - a, N, 3).mean(axis=1)
            f_down[a:b] = e["f_ned_mps2"][:, 2].reshape(b - a, N).mean(axis=1)
            noise[a:b] = w.reshape(b - a, N, 3).mean(axis=1)
    yaw_u = np.unwrap(ev["yaw_rad"])
    gyr = body_rates_radps(t_imu, ev["roll_rad"], ev["pitch_rad"], yaw_u)
    sd_gyr = p.imu.gyro_noise_density * np.sqrt(sensor_rate / N)
    gyr = gyr + r_gyr.standard_normal(gyr.shape) * sd_gyr
    thr = throttle(traj, t_imu, ev) if vib is not None else None
    return dict(acc=acc, gyr=gyr, f_body_true=f_body, f_down_true=f_down, noise=noise, vib=v,
                clipped=clipped, throttle=thr)
