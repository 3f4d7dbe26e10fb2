"""Named unkind flights in one line, and the true noise parameters they carry.

    from baroins_cli.sim import presets
    r = presets.flight("copter_vibe25", seed=3, duration_s=600)     # a SimResult
    presets.true_noise(r.params)                                    # dict of the true model

Every preset logs GPS at 5 Hz (0.8 m white + 0.02 m/sqrt(s) random walk on the altitude,
1 m horizontal white, 0.1 m/s velocity) and attitude at 10 Hz with its own error (2 mrad
white + a 5 mrad first-order Gauss-Markov error of 30 s per axis); the IMU has the copter's
constant bias (0.02, -0.015, 0.04) m/s^2 (no bias random walk).  The baro is chosen by
``baro=``: "uav" (default; the copter's: sigma 2 m, beta 0.04 1/s, omega 0.17 rad/s, white
0.5 m) or "sitl" (a quiet baro like ArduPilot SITL's, 0.3-0.36 m RMS: sigma 0.3 m, white
0.1 m), where an INS that is wrong shows at once.  Any flat SimParams keyword can be overridden
(``presets.flight("plane_catapult", baro="sitl", baro_scale=1.05)``).
"""
from __future__ import annotations

import numpy as np

from ..errors import UsageError

_COMMON = dict(gps_rate_hz=5.0, gps_noise_m=0.8, gps_rw_m_per_sqrt_s=0.02, gps_hnoise_m=1.0,
               gps_vel_noise_mps=0.1, att_rate_hz=10.0, att_noise_rad=0.002, att_gm_rad=0.005,
               att_gm_tau_s=30.0, baro_rate_hz=20.0, truth_rate_hz=10.0, acc_range_g=16.0)

#: baro models of the presets
BAROS = {"uav": dict(baro_sigma_m=2.0, baro_beta_per_s=0.04, baro_omega_rad_per_s=0.17,
                     baro_white_m=0.5),
         "sitl": dict(baro_sigma_m=0.3, baro_beta_per_s=0.04, baro_omega_rad_per_s=0.17,
                      baro_white_m=0.1)}

#: the unkind flights' vehicle: motor vibration, IMU noise, touchdown
_COPTER = dict(acc_noise_density=0.01, vib_rms_mps2=3.0, vib_freq_hz=110.0, touchdown_g=8.0,
               touchdown_s=0.05)
_PLANE = dict(duration_s=1800.0, acc_noise_density=0.01, vib_rms_mps2=2.0, vib_freq_hz=137.0,
              vib_harmonics=(1.0, 0.3), touchdown_g=5.0, touchdown_s=0.05)

#: name -> (profile, SimParams overrides (flat keywords), one-line description)
PRESETS: dict[str, tuple[str, dict, str]] = {
    "copter_vibe25": ("copter", dict(
        _COPTER, duration_s=600.0, imu_mode="instant", imu_rate_hz=25.0,
        imu_internal_rate_hz=1000.0),
        "copter, IMU logged as instantaneous 25 Hz samples of a 1 kHz sensor (vibration "
        "aliases), 3 m/s^2 RMS motor vibration, 8 g touchdown"),
    "copter_avg400": ("copter", dict(
        _COPTER, duration_s=600.0, imu_mode="average", imu_rate_hz=400.0,
        imu_internal_rate_hz=1200.0),
        "copter, IMU logged as 400 Hz averages of a 1.2 kHz sensor (delta-velocity), "
        "3 m/s^2 RMS vibration, 8 g touchdown"),
    "plane_catapult": ("plane", dict(
        _PLANE, imu_mode="instant", imu_rate_hz=50.0, imu_internal_rate_hz=1000.0,
        catapult_g=10.0),
        "fixed-wing: 10 g catapult launch, sustained turns (bank 20-40 deg), climbs and "
        "descents, 5 g touchdown; IMU instantaneous 50 Hz of 1 kHz; up to hours"),
    "plane_air": ("plane", dict(
        _PLANE, air_start=True, imu_mode="instant", imu_rate_hz=25.0,
        imu_internal_rate_hz=1000.0),
        "fixed-wing whose log begins mid-flight (150 m, climbing 1.5 m/s), turns, 5 g "
        "touchdown; IMU instantaneous 25 Hz of 1 kHz"),
    "quadplane": ("quadplane", dict(
        _COPTER, duration_s=900.0, imu_mode="average", imu_rate_hz=200.0,
        imu_internal_rate_hz=1000.0, vib_freq_hz=105.0, touchdown_g=18.0, touchdown_s=0.02),
        "QuadPlane: vertical take-off, transition, sustained turns, back-transition, a hard "
        "18 g touchdown that clips the +-16 g accelerometer; IMU 200 Hz averages of 1 kHz"),
}


def params(name: str, seed: int = 0, duration_s: float | None = None, baro: str = "uav",
           **overrides):
    """The SimParams of preset ``name`` with baro model ``baro`` ("uav" or "sitl");
    ``overrides``: any flat SimParams keyword."""
    from .simulator import default_params

    if name not in PRESETS:
        raise UsageError(f"unknown preset {name!r}; use one of {', '.join(PRESETS)}")
    if baro not in BAROS:
        raise UsageError(f"unknown preset baro {baro!r}; use one of {', '.join(BAROS)}")
    profile, kw, _ = PRESETS[name]
    kw = {**_COMMON, **BAROS[baro], **kw,
          **{k: v for k, v in overrides.items() if v is not None}}
    if duration_s is not None:
        kw["duration_s"] = duration_s
    return default_params(profile, seed=seed, **kw)


def flight(name: str, seed: int = 0, duration_s: float | None = None, baro: str = "uav",
           **overrides):
    """Simulate preset ``name``: the same SimResult that ``simulate()`` returns."""
    from .simulator import simulate

    return simulate(params=params(name, seed=seed, duration_s=duration_s, baro=baro,
                                  **overrides))


def boxcar_gain(f_hz, rate_hz: float, n: int) -> np.ndarray:
    """Amplitude gain of the mean of n samples at n * rate_hz on a sinusoid of f_hz."""
    f = np.asarray(f_hz, dtype=float)
    x = np.pi * f / rate_hz
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.abs(np.sin(x) / (n * np.sin(x / n)))
    return np.where(np.abs(np.sin(x / n)) < 1e-15, 1.0, g)


def alias_hz(f_hz, rate_hz: float) -> np.ndarray:
    """Where a sinusoid of f_hz lands when sampled at rate_hz (0 .. rate/2)."""
    f = np.asarray(f_hz, dtype=float)
    return np.abs(f - rate_hz * np.round(f / rate_hz))


def true_noise(p) -> dict:
    """The true noise model of a parameter set, in the filter's terms (SI units).

    Baro: ``baro_sigma2_m2`` (= baro_sigma_m^2), ``baro_beta_per_s``,
    ``baro_omega_rad_per_s``, ``baro_white_m`` (std) and ``baro_white_var_m2``,
    ``baro_scale``.  Accelerometer, per logged sample and axis: ``acc_white_std_mps2`` and
    ``acc_white_psd_m2ps3`` (= std^2 / log rate: the white part the filter integrates; the
    PSD A), ``acc_vib_rms_z_mps2`` (logged vibration RMS on body z at throttle 1, after the
    averaging's boxcar; aliased, so not white), ``vib_alias_hz`` (where each harmonic lands at
    throttle 1), ``acc_effective_psd_m2ps3`` = (white var + vibration var) / log rate (a white
    stand-in for the vibration, defined only as such), ``acc_bias_body_mps2``.
    """
    from .imu import internal_factor, logged_white_std_mps2

    fs = p.log.imu_rate_hz
    std = logged_white_std_mps2(p)
    n = internal_factor(p)           # 1 unless averaged
    r = np.asarray(p.vib.harmonics, dtype=float)
    f_h = p.vib.freq_hz * np.arange(1, len(r) + 1)
    gain = boxcar_gain(f_h, fs, n) if p.log.imu_mode == "average" else np.ones(len(r))
    vib_rms = p.vib.rms_mps2 * np.sqrt(np.sum((r * gain) ** 2) / np.sum(r * r))
    return {
        "baro_sigma2_m2": p.baro.sigma_m ** 2, "baro_beta_per_s": p.baro.beta_per_s,
        "baro_omega_rad_per_s": p.baro.omega_rad_per_s, "baro_white_m": p.baro.white_m,
        "baro_white_var_m2": p.baro.white_m ** 2, "baro_scale": p.baro.scale,
        "imu_mode": p.log.imu_mode, "imu_rate_hz": fs,
        "acc_white_std_mps2": float(std), "acc_white_psd_m2ps3": float(std * std / fs),
        "acc_vib_rms_z_mps2": float(vib_rms),
        "vib_alias_hz": [float(x) for x in alias_hz(f_h, fs)] if p.vib.rms_mps2 > 0 else [],
        "acc_effective_psd_m2ps3": float((std * std + vib_rms * vib_rms) / fs),
        "acc_bias_body_mps2": tuple(p.imu.acc_bias_mps2),
        "att_white_rad": p.att.noise_rad, "att_gm_rad": p.att.gm_rad,
        "att_gm_tau_s": p.att.gm_tau_s,
        "gps_rate_hz": p.log.gps_rate_hz, "gps_white_m": p.gps.noise_m,
        "gps_rw_m_per_sqrt_s": p.gps.rw_m_per_sqrt_s,
    }


def true_config(p) -> dict:
    """A fuse config (load_config form, the noise keys only) holding the true baro model of a
    parameter set and its logged samples' effective accelerometer PSD (``true_noise``), with
    scale 1 and no bias walk: the reference filter a self-calibrated fuse is compared with."""
    tn = true_noise(p)
    return {"baro_error": {"sigma2_m2": tn["baro_sigma2_m2"], "beta_per_s": tn["baro_beta_per_s"],
                           "omega_rad_per_s": tn["baro_omega_rad_per_s"],
                           "white_noise_std_m": tn["baro_white_m"], "scale": 1.0},
            "accelerometer": {"psd_m2_per_s3": tn["acc_effective_psd_m2ps3"],
                              "bias_psd_m2_per_s5": 1e-12}}
