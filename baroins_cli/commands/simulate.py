"""``baroins simulate -o FILE`` -- a flight with known truth, in any supported format."""
from __future__ import annotations

import click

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


@click.command("simulate")
@click.option("-o", "--output", "output", required=True, type=click.Path(dir_okay=False),
              help="Log to write: .bin (DataFlash), .tlog (MAVLink), .ulg (ULog) or .csv; "
                   "the truth goes to <name>.truth.csv beside it.")
@click.option("--profile", type=click.Choice(["copter", "paper"]), default="copter",
              show_default=True, help="copter: small UAV, ~5 min; paper: aircraft, an hour, "
                                      "the paper's baro error.")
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
@click.option("--true-lat-gravity", "true_lat_gravity", is_flag=True, default=None,
              help="Gravity at each sample's true latitude (default: at the home latitude, "
                   "the vertical mechanisation's model).")
@click.option("--no-truth", is_flag=True, help="Do not write <name>.truth.csv.")
@json_option
@quiet_option
def command(output, profile, duration_s, seed, no_truth, as_json, quiet, **opts):
    """Simulate a flight with known truth and write it as a log plus its truth CSV.

    The truth CSV (on the baro clock) has time_s, alt_m (true AMSL), vz_mps (up) and the true
    sensor errors: baro_error_m (indicated - true) and its correlated/white parts,
    acc_bias_down_mps2 and the body biases.

    \b
    Examples:
      baroins simulate -o sim.bin --profile copter --seed 1
      baroins simulate -o paper.ulg --profile paper --duration 1800 --baro-sigma 20
      baroins simulate -o flight.tlog --duration 120 --acc-bias 0.05,0,0.1
    """
    import time

    from ..sim.simulator import simulate
    from ..sim.writers import write_sim

    t0 = time.perf_counter()
    result = simulate(profile, duration_s=duration_s, seed=seed, **opts)
    paths = write_sim(result, output, truth=not no_truth)
    p = result.params
    if as_json:
        echo_json({"profile": p.profile, "duration_s": p.duration_s, "seed": p.seed,
                   "imu_rate_hz": p.imu_rate_hz, "baro_rate_hz": p.baro_rate_hz,
                   "wrote": [str(x) for x in paths]})
        return
    if quiet:
        return
    click.echo(f"simulated {p.profile} flight: {p.duration_s:g} s, seed {p.seed}, "
               f"IMU {p.imu_rate_hz:g} Hz, baro {p.baro_rate_hz:g} Hz "
               f"({time.perf_counter() - t0:.1f} s)")
    for path in paths:
        click.echo(f"wrote {path}")
