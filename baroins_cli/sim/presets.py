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

The baro's own physics at a realistic size, by level and profile (:data:`PHYSICS`)::

    p = presets.physics_params("copter", "typical", seed=3)         # a SimParams
    r = presets.physics_flight("plane", "full", seed=3, duration_s=900)
    presets.flight("copter_vibe25", physics="typical")              # with an unkind preset

``typical``: propwash and static-port error (ArduPilot users set ``BARO1_THST_SCALE`` to
-100..-150 Pa; the copter reads -120 Pa at full thrust and -0.12 x the forward dynamic
pressure, the plane -60 Pa and -0.06), the hover-and-cruise legs (the copter at 4-12 m/s, the
plane's cruise at 16-28 m/s), a 3-4 m/s wind and the copter's drag.  ``full``: that plus the
ground effect, the baro's warming (12 deg C over 300 s) with a temperature coefficient, gusts,
and a minute at rest (disarmed, landed) before and after the flight.  ``true_noise`` and
``true_config`` carry the true coefficients.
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


_COPTER_TYPICAL = dict(pattern="legs", thrust_pa=-120.0, wcf_fwd=-0.12, wind_mps=3.0,
                       wind_from_deg=240.0, drag_per_m=0.015)
_PLANE_TYPICAL = dict(pattern="legs", thrust_pa=-60.0, wcf_fwd=-0.06, wind_mps=4.0,
                      wind_from_deg=240.0)
_FULL = dict(temp_coef_m_per_c=0.06, temp_rise_c=12.0, temp_tau_s=300.0, rest_before_s=60.0,
             rest_after_s=60.0)
#: the baro's own physics, level -> profile -> flat SimParams keywords ("none": nothing)
PHYSICS: dict[str, dict[str, dict]] = {
    "none": {},
    "typical": {"copter": _COPTER_TYPICAL, "plane": _PLANE_TYPICAL},
    "full": {"copter": dict(_COPTER_TYPICAL, **_FULL, ground_offset_m=-0.6, ground_height_m=0.8,
                            wind_gust_mps=1.0),
             "plane": dict(_PLANE_TYPICAL, **_FULL, ground_offset_m=-0.3, ground_height_m=2.0,
                           wind_gust_mps=1.5)},
}


def physics_keywords(level: str | None, profile: str) -> dict:
    """The flat SimParams keywords of physics level ``level`` for ``profile`` ({} for None or
    "none"); UsageError for an unknown level or a profile the level has no flight for."""
    from .simulator import PROFILE_ALIASES

    if level is None or level == "none":
        if level is not None and level not in PHYSICS:      # pragma: no cover - "none" is
            raise UsageError("unknown physics level")
        return {}
    if level not in PHYSICS:
        raise UsageError(f"unknown physics level {level!r}; use one of {', '.join(PHYSICS)}")
    profile = PROFILE_ALIASES.get(profile, profile)
    if profile not in PHYSICS[level]:
        raise UsageError(f"--physics {level} has flights for the "
                         f"{' and '.join(PHYSICS[level])} profiles, not {profile!r}")
    return dict(PHYSICS[level][profile])


def physics_params(profile: str = "copter", level: str = "typical", seed: int = 0,
                   duration_s: float | None = None, **overrides):
    """The SimParams of ``profile`` with the baro physics of ``level`` (:data:`PHYSICS`);
    ``overrides``: any flat SimParams keyword (None values are ignored)."""
    from .simulator import default_params

    kw = {**physics_keywords(level, profile),
          **{k: v for k, v in overrides.items() if v is not None}}
    return default_params(profile, seed=seed, duration_s=duration_s, **kw)


def physics_flight(profile: str = "copter", level: str = "typical", seed: int = 0,
                   duration_s: float | None = None, **overrides):
    """Simulate ``physics_params(...)``: the SimResult."""
    from .simulator import simulate

    return simulate(params=physics_params(profile, level, seed=seed, duration_s=duration_s,
                                          **overrides))


def params(name: str, seed: int = 0, duration_s: float | None = None, baro: str = "uav",
           physics: str | None = None, **overrides):
    """The SimParams of preset ``name`` with baro model ``baro`` ("uav" or "sitl") and the
    baro physics of level ``physics`` (:data:`PHYSICS`; None: none); ``overrides``: any flat
    SimParams keyword."""
    from .simulator import default_params

    if name not in PRESETS:
        raise UsageError(f"unknown preset {name!r}; use one of {', '.join(PRESETS)}")
    if baro not in BAROS:
        raise UsageError(f"unknown preset baro {baro!r}; use one of {', '.join(BAROS)}")
    profile, kw, _ = PRESETS[name]
    kw = {**_COMMON, **BAROS[baro], **kw, **physics_keywords(physics, profile),
          **{k: v for k, v in overrides.items() if v is not None}}
    if duration_s is not None:
        kw["duration_s"] = duration_s
    return default_params(profile, seed=seed, **kw)


def flight(name: str, seed: int = 0, duration_s: float | None = None, baro: str = "uav",
           physics: str | None = None, **overrides):
    """Simulate preset ``name``: the same SimResult that ``simulate()`` returns."""
    from .simulator import simulate

    return simulate(params=params(name, seed=seed, duration_s=duration_s, baro=baro,
                                  physics=physics, **overrides))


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

    The baro's physics (``physics.py``; 0 when the flight has none), by the config's names with
    ``baro_`` in front: ``baro_thrust_pa``, ``baro_wcf_fwd`` .. ``baro_wcf_dn``,
    ``baro_ground_offset_m``, ``baro_ground_height_m``, ``baro_temp_coef_m_per_c``; and
    ``baro_physics`` (bool): the flight has any of them.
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
        **{"baro_" + k: float(v) for k, v in physics_config(p).items()},
        "baro_physics": has_physics(p),
    }


#: the [baro_error] config keys of the baro's physics (docs/design.md), in the simulator's names
PHYSICS_CONFIG_KEYS = ("thrust_pa", "wcf_fwd", "wcf_bck", "wcf_rgt", "wcf_lft", "wcf_up",
                       "wcf_dn", "ground_offset_m", "ground_height_m", "temp_coef_m_per_c")


def has_physics(p) -> bool:
    """The flight's baro has any physics error term (propwash, static port, ground effect,
    temperature)."""
    return any(getattr(p.physics, k) for k in p.physics.COEFFICIENTS)


def physics_config(p) -> dict:
    """The true baro-physics coefficients of a parameter set, by their ``[baro_error]``
    config keys."""
    return {k: getattr(p.physics, k) for k in PHYSICS_CONFIG_KEYS}


def compensated(result):
    """A copy of a simulated flight's FlightSeries whose baro has the true physics terms taken
    off (altitude minus ``truth.baro_physics.total_m`` and its pressure; the baro's
    temperature stays what it read): what a filter that knows every coefficient exactly sees.  Fused with
    ``true_config`` less the physics keys, it is the optimum a held-coefficient fuse is
    compared with.  The series itself when the flight has no physics."""
    import copy

    from ..series import Stream
    from .sensors import isa_pressure_pa

    bp = result.truth.baro_physics
    if bp is None:
        return result.series
    fs = copy.copy(result.series)
    fs.streams = list(fs.streams)
    i = next(k for k, s in enumerate(fs.streams) if s.kind == "baro")
    old = fs.streams[i]
    b = old.data.copy()
    home, pg = result.params.home_alt_m, result.ground_pressure_pa
    b["alt_m"] = b["alt_m"].to_numpy() - bp.total_m
    b["pressure_pa"] = isa_pressure_pa(b["alt_m"].to_numpy() - home, pg)
    fs.streams[i] = Stream(old.kind, old.instance, old.origin, b, list(old.notes))
    return fs


def true_config(p) -> dict:
    """A fuse config (load_config form, the noise keys only) holding the true baro model of a
    parameter set and its logged samples' effective accelerometer PSD (``true_noise``), with
    scale 1 and no bias walk: the reference filter a self-calibrated fuse is compared with.
    A flight with baro physics also holds every physics coefficient of ``[baro_error]`` at its
    truth (those it does not have at 0), so that none is identified."""
    tn = true_noise(p)
    baro = {"sigma2_m2": tn["baro_sigma2_m2"], "beta_per_s": tn["baro_beta_per_s"],
            "omega_rad_per_s": tn["baro_omega_rad_per_s"],
            "white_noise_std_m": tn["baro_white_m"], "scale": 1.0}
    if has_physics(p):
        baro.update(physics_config(p))
    return {"baro_error": baro,
            "accelerometer": {"psd_m2_per_s3": tn["acc_effective_psd_m2ps3"],
                              "bias_psd_m2_per_s5": 1e-12}}
