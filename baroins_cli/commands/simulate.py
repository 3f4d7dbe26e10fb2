"""``baroins simulate -o FILE`` -- a flight with known truth, in any supported format."""
from __future__ import annotations

import click

from ..io import formats as _formats
from ..io.names import display_path
from ._common import echo_json, json_option, quiet_option


def _floats3(ctx, param, value):
    if value is None:
        return None
    try:
        parts = [float(x) for x in value.split(",")]
    except ValueError:
        parts = []
    if len(parts) != 3:
        raise click.BadParameter(f"{value!r}: give three numbers X,Y,Z in m/s^2, "
                                 f"e.g. --acc-bias 0.02,-0.01,0.05")
    return tuple(parts)


def _floats(ctx, param, value):
    if value is None:
        return None
    try:
        parts = tuple(float(x) for x in value.split(","))
    except ValueError:
        parts = ()
    if not parts:
        raise click.BadParameter(f"{value!r}: give relative amplitudes A1,A2,..., e.g. 1,0.5")
    return parts


def _preset_names():
    from ..sim.presets import PRESETS
    return list(PRESETS)


@click.command("simulate")
@click.option("-o", "--output", "output", required=True, type=click.Path(dir_okay=False),
              help=f"Log to write: {_formats.described()}; "
                   "the truth goes to <name>.truth.csv beside it.")
@click.option("--profile", type=click.Choice(["copter", "paper", "plane", "aircraft", "quadplane"]),
              default=None, help="copter: small UAV, ~5 min; paper: aircraft, an hour, the "
                                 "paper's baro error; plane (= aircraft): small fixed-wing, "
                                 "catapult or air start, sustained turns, 30 min; quadplane: "
                                 "vertical take-off, transition, turns, 15 min [copter, or the "
                                 "preset's].")
@click.option("--preset", type=click.Choice(_preset_names()), default=None,
              help="A named unkind flight (vibration, IMU logging, 10 Hz attitude, impacts, "
                   "clipping, 5 Hz GPS); the other options override it.")
@click.option("--preset-baro", type=click.Choice(["uav", "sitl"]), default=None,
              help="Baro of the preset: uav (sigma 2 m, white 0.5 m) or sitl (a quiet baro: "
                   "sigma 0.3 m, white 0.1 m) [uav].")
@click.option("--duration", "duration_s", type=float, default=None,
              help="Flight length, s [copter 300, paper 3600].")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@click.option("--imu-rate", "imu_rate_hz", type=float, default=None, help="IMU rate, Hz [copter 200, paper 100].")
@click.option("--att-rate", "att_rate_hz", type=float, default=None, help="Attitude rate, Hz [copter 50, paper 25].")
@click.option("--baro-rate", "baro_rate_hz", type=float, default=None, help="Baro rate, Hz [copter 20, paper 10].")
@click.option("--gps-rate", "gps_rate_hz", type=float, default=None, help="Reference (GPS) rate, Hz [copter 5, paper 1].")
@click.option("--truth-rate", "truth_rate_hz", type=float, default=None, help="Truth (SIM) rate, Hz [copter 50, paper 10].")
@click.option("--lat", "lat_deg", type=float, default=None, help="Latitude, deg (gravity model) [copter 45, paper 13].")
@click.option("--home-alt", "home_alt_m", type=float, default=None, help="Take-off altitude AMSL, m [copter 488, paper 300].")
@click.option("--acc-bias", "acc_bias_mps2", callback=_floats3, default=None,
              help="Accelerometer bias X,Y,Z (body FRD), m/s^2 [copter 0.02,-0.015,0.04].")
@click.option("--acc-noise-density", type=float, default=None,
              help="Accelerometer white noise, m/s^2/sqrt(Hz) per axis [copter 0.05, paper 5e-4].")
@click.option("--gyro-noise-density", type=float, default=None, help="Gyro white noise, rad/s/sqrt(Hz).")
@click.option("--const-acc-error", "const_acc_error_mps2", type=float, default=None,
              help="Constant specific-force error along NED down, m/s^2 (the paper's Delta-A) [0].")
@click.option("--att-noise", "att_noise_rad", type=float, default=None,
              help="White noise on the logged roll/pitch/yaw, rad [copter 0.002, paper 2e-4].")
@click.option("--baro-sigma", "baro_sigma_m", type=float, default=None,
              help="Std of the correlated baro error, m (sigma2 = sigma^2) [copter 2, paper 10].")
@click.option("--baro-beta", "baro_beta_per_s", type=float, default=None, help="Baro error beta, 1/s [0.04].")
@click.option("--baro-omega", "baro_omega_rad_per_s", type=float, default=None, help="Baro error omega, rad/s [0.17].")
@click.option("--baro-white", "baro_white_m", type=float, default=None,
              help="White baro noise std, m [copter 0.5, paper 10].")
@click.option("--gps-noise", "gps_noise_m", type=float, default=None,
              help="White noise of the reference altitude, m [copter 0.8, paper 5].")
@click.option("--gps-rw", "gps_rw_m_per_sqrt_s", type=float, default=None,
              help="Random walk of the reference altitude, m/sqrt(s) [copter 0.02, paper 0.05].")
@click.option("--gps-vel-noise", "gps_vel_noise_mps", type=float, default=None,
              help="White noise of the GPS velocity, m/s per axis [0.1].")
@click.option("--imu-mode", "imu_mode", type=click.Choice(["direct", "instant", "average"]),
              default=None, help="How the IMU is logged: direct (samples at the log rate), "
                                 "instant (every m-th sample of a sensor at --imu-internal-rate: "
                                 "vibration aliases) or average (means over each log interval, "
                                 "like delta-velocity) [direct].")
@click.option("--imu-internal-rate", "imu_internal_rate_hz", type=float, default=None,
              help="Sensor rate behind instant/average logging, Hz [1000].")
@click.option("--vib-rms", "vib_rms_mps2", type=float, default=None,
              help="Motor vibration RMS on body z at hover/cruise throttle, m/s^2 [0: none].")
@click.option("--vib-xy-ratio", "vib_xy_ratio", type=float, default=None,
              help="Vibration RMS on body x and y relative to z [0.5].")
@click.option("--vib-freq", "vib_freq_hz", type=float, default=None,
              help="Motor (first harmonic) frequency at throttle 1, Hz [110].")
@click.option("--vib-freq-exp", "vib_freq_exp", type=float, default=None,
              help="Frequency ~ throttle^exp (0: constant) [0.5].")
@click.option("--vib-harmonics", "vib_harmonics", callback=_floats, default=None,
              help="Relative amplitudes of harmonics 1, 2, ... [1,0.5].")
@click.option("--acc-range", "acc_range_g", type=float, default=None,
              help="Accelerometer range, g: samples clip at +-range [0: no clipping].")
@click.option("--touchdown-g", "touchdown_g", type=float, default=None,
              help="Landing impact: peak vertical deceleration, g [0: soft landing].")
@click.option("--touchdown-s", "touchdown_s", type=float, default=None,
              help="Landing impact duration, s [0.05].")
@click.option("--catapult-g", "catapult_g", type=float, default=None,
              help="Plane: catapult peak forward acceleration, g [10].")
@click.option("--air-start", "air_start", is_flag=True, default=None,
              help="Plane: the log begins mid-flight (150 m, climbing).")
@click.option("--att-gm", "att_gm_rad", type=float, default=None,
              help="Logged attitude: first-order Gauss-Markov error std, rad per axis [0].")
@click.option("--att-gm-tau", "att_gm_tau_s", type=float, default=None,
              help="Time constant of that attitude error, s [30].")
@click.option("--att-delay", "att_delay_s", type=float, default=None,
              help="Logged attitude delay, s [0].")
@click.option("--baro-scale", "baro_scale", type=float, default=None,
              help="Baro scale error: indicated - home = scale (true - home) + errors, e.g. "
                   "1.05 in air warmer than ISA [1].")
@click.option("--gps-hnoise", "gps_hnoise_m", type=float, default=None,
              help="GPS horizontal white noise, m [0].")
@click.option("--true-lat-gravity", "true_lat_gravity", is_flag=True, default=None,
              help="Gravity at each sample's true latitude (default: at the home latitude, "
                   "the vertical mechanisation's model).")
@click.option("--physics", "physics", type=click.Choice(["none", "typical", "full"]),
              default=None, help="The baro's own physics at a realistic size (copter and "
                                 "plane): typical = propwash, static-port error, the "
                                 "hover-and-cruise legs, wind; full = also ground effect, "
                                 "temperature drift, gusts, a minute at rest before and after. "
                                 "The options below override it [none].")
@click.option("--pattern", "pattern", type=click.Choice(["default", "legs"]), default=None,
              help="default: the profile's flight; legs: hover and cruise legs at several "
                   "speeds (copter 4-12 m/s nose first with hovers near the floor; plane "
                   "16-28 m/s) [default].")
@click.option("--thrust-pa", "thrust_pa", type=float, default=None,
              help="Propwash: static-pressure error at full normalised thrust, Pa, as "
                   "ArduPilot's BARO1_THST_SCALE (negative: the baro reads high with thrust; "
                   "users set -100..-150) [0].")
@click.option("--wcf-fwd", "wcf_fwd", type=float, default=None,
              help="Static-port error / dynamic pressure for forward air speed, as "
                   "BARO1_WCF_FWD (negative: the baro reads high with speed) [0].")
@click.option("--wcf-bck", "wcf_bck", type=float, default=None, help="The same, backward [0].")
@click.option("--wcf-rgt", "wcf_rgt", type=float, default=None, help="The same, to the right [0].")
@click.option("--wcf-lft", "wcf_lft", type=float, default=None, help="The same, to the left [0].")
@click.option("--wcf-up", "wcf_up", type=float, default=None, help="The same, climbing (air from above) [0].")
@click.option("--wcf-dn", "wcf_dn", type=float, default=None, help="The same, descending [0].")
@click.option("--ground-offset-m", "ground_offset_m", type=float, default=None,
              help="Ground effect: baro altitude offset at the ground, m, decaying as "
                   "exp(-height / --ground-height-m) [0].")
@click.option("--ground-height-m", "ground_height_m", type=float, default=None,
              help="Height over which the ground effect decays, m [1].")
@click.option("--temp-coef", "temp_coef_m_per_c", type=float, default=None,
              help="Temperature drift: baro altitude offset per deg C of the baro's own "
                   "temperature since the first sample, m/degC [0].")
@click.option("--temp-rise", "temp_rise_c", type=float, default=None,
              help="The baro's warming since power-on, deg C (first order) [0].")
@click.option("--temp-tau", "temp_tau_s", type=float, default=None,
              help="Time constant of that warming, s [300].")
@click.option("--wind", "wind_mps", type=float, default=None, help="Mean wind, m/s [0].")
@click.option("--wind-from", "wind_from_deg", type=float, default=None,
              help="Direction the wind blows from, deg clockwise from north [0].")
@click.option("--wind-gust", "wind_gust_mps", type=float, default=None,
              help="Gusts: std per horizontal axis, m/s [0].")
@click.option("--wind-gust-tau", "wind_gust_tau_s", type=float, default=None,
              help="Time scale of the gusts, s [20].")
@click.option("--drag", "drag_per_m", type=float, default=None,
              help="Copter: quadratic drag / mass, 1/m (it tilts into the air-relative "
                   "velocity; 0.015 gives ~9 deg at 10 m/s) [0].")
@click.option("--thrust-hover", "thrust_hover", type=float, default=None,
              help="Normalised thrust at hover (copter) or cruise (plane), 0..1 [0.4].")
@click.option("--ctrl-rate", "ctrl_rate_hz", type=float, default=None,
              help="Rate of the thrust, airspeed and wind records, Hz [10].")
@click.option("--rest-before", "rest_before_s", type=float, default=None,
              help="Time at rest (disarmed, landed, the IMU still) before the take-off, s "
                   "[copter 25, plane/quadplane 20].")
@click.option("--rest-after", "rest_after_s", type=float, default=None,
              help="Time at rest after the landing, s [copter 5, plane 10, quadplane 8].")
@click.option("--log-physics", "log_physics", is_flag=True, default=None,
              help="Log thrust, airspeed, wind and the armed/landed state even with no physics "
                   "term (they are logged whenever one is set).")
@click.option("--camera-interval", "camera_interval_s", type=float, default=None, metavar="S",
              help="Log a camera trigger every S seconds in the air (DataFlash CAM, ULog "
                   "camera_capture, tlog CAMERA_FEEDBACK, CSV camera_image) [none].")
@click.option("--no-truth", is_flag=True, help="Do not write <name>.truth.csv.")
@json_option
@quiet_option
def command(*, output, profile, preset, preset_baro, physics, duration_s, seed, no_truth, as_json,
               quiet, camera_interval_s, **opts):
    """Simulate a flight with known truth and write it as a log plus its truth CSV.

    The truth CSV (on the baro clock) has time_s, alt_m (true AMSL), vz_mps (up) and the true
    sensor errors: baro_error_m (indicated - true) and its correlated/white parts,
    acc_bias_down_mps2 and the body biases; with the baro's physics also each term
    (baro_thrust_err_m, baro_wcf_err_m, baro_ground_err_m, baro_temp_err_m) and its inputs.

    \b
    Examples:
      baroins simulate -o sim.bin --profile copter --seed 1
      baroins simulate -o paper.ulg --profile paper --duration 1800 --baro-sigma 20
      baroins simulate -o flight.tlog --duration 120 --acc-bias 0.05,0,0.1
      baroins simulate -o vibe.bin --preset copter_vibe25 --seed 3
      baroins simulate -o plane.bin --profile plane --imu-mode average --vib-rms 2
      baroins simulate -o phys.bin --profile copter --physics typical --seed 2
      baroins simulate -o wash.ulg --pattern legs --thrust-pa -120 --wcf-fwd -0.12 --wind 3
      baroins simulate -o survey.bin --camera-interval 2      # camera triggers (fuse --events)
    """
    import time

    from ..sim.simulator import simulate
    from ..sim.writers import write_sim

    t0 = time.perf_counter()
    if preset is not None:
        from ..sim.presets import PRESETS, params
        if profile is not None and profile not in (PRESETS[preset][0], "aircraft"):
            from ..errors import UsageError
            raise UsageError(f"--preset {preset} is a {PRESETS[preset][0]} flight; drop "
                             f"--profile {profile} or choose another preset")
        result = simulate(params=params(preset, seed=seed, duration_s=duration_s,
                                        baro=preset_baro or "uav", physics=physics, **opts))
    else:
        if preset_baro is not None:
            from ..errors import UsageError
            raise UsageError("--preset-baro needs --preset; without one give --baro-sigma and "
                             "--baro-white")
        from ..sim.presets import physics_keywords
        given = {k: v for k, v in opts.items() if v is not None}
        result = simulate(profile or "copter", duration_s=duration_s, seed=seed,
                          **{**physics_keywords(physics, profile or "copter"), **given})
    if camera_interval_s is not None:
        from ..sim.camera import add_camera_triggers
        add_camera_triggers(result, camera_interval_s)
    paths = write_sim(result, output, truth=not no_truth)
    p = result.params
    if as_json:
        info = {"profile": p.profile, "duration_s": p.duration_s, "seed": p.seed,
                "imu_rate_hz": p.log.imu_rate_hz, "baro_rate_hz": p.log.baro_rate_hz,
                "wrote": [str(x) for x in paths]}
        if p.logs_physics:
            from ..sim.presets import physics_config
            info["baro_physics"] = physics_config(p)
        echo_json(info)
        return
    if quiet:
        return
    click.echo(f"simulated {p.profile} flight: {p.duration_s:g} s, seed {p.seed}, "
               f"IMU {p.log.imu_rate_hz:g} Hz, baro {p.log.baro_rate_hz:g} Hz "
               f"({time.perf_counter() - t0:.1f} s)")
    if p.logs_physics:
        from ..sim.presets import physics_config
        terms = ", ".join(f"{k} {v:g}" for k, v in physics_config(p).items()
                          if v and k != "ground_height_m")
        click.echo(f"baro physics: {terms or 'none'} (thrust, airspeed, wind and the "
                   f"armed/landed state logged)")
    for path in paths:
        click.echo(f"wrote {display_path(path)}")
