"""``baroins simulate -o FILE`` -- a flight with known truth, in any supported format."""
from __future__ import annotations

import click

from ..io import formats as _formats
from ..io.names import display_path
from ..sim.parameters import PARAMETERS, Parameter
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


#: the options of the parameters that are not one number, a flag or a choice
_CALLBACKS = {"triple": _floats3, "list": _floats}


def _option_type(p: Parameter) -> dict:
    if p.kind == "flag":
        return {"is_flag": True}
    if p.kind == "choice":
        return {"type": click.Choice(list(p.choices))}
    if p.kind in _CALLBACKS:
        return {"callback": _CALLBACKS[p.kind]}
    return {"type": {"float": float, "int": int}[p.kind]}


def _table_options(first: str, last: str):
    """The options of the simulator's parameters ``first`` .. ``last`` (sim/parameters.toml, in
    its order; one without a flag has none): each sets its flat keyword, and is None unless
    given (the profile's, preset's or physics level's value)."""
    keys = list(PARAMETERS)
    chosen = [PARAMETERS[k] for k in keys[keys.index(first):keys.index(last) + 1]
              if PARAMETERS[k].flag]

    def add(f):
        for p in reversed(chosen):
            f = click.option(p.flag, p.keyword, default=None, help=p.option_help(),
                             **_option_type(p))(f)
        return f

    return add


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
@_table_options("duration_s", "true_lat_gravity")
@click.option("--physics", "physics", type=click.Choice(["none", "typical", "full"]),
              default=None, help="The baro's own physics at a realistic size (copter and "
                                 "plane): typical = propwash, static-port error, the "
                                 "hover-and-cruise legs, wind; full = also ground effect, "
                                 "temperature drift, gusts, a minute at rest before and after. "
                                 "The options below override it [none].")
@_table_options("pattern", "log_physics")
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
