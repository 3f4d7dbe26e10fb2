"""``baroins fit LOG``: estimate the baro error model and the accelerometer noise for ``fuse``."""
from __future__ import annotations

import click

from ._common import Progress, input_format_option, quiet_option, reader_format, verbose_option


def _parse_window(value):
    if value is None:
        return None
    try:
        a, b = value.split(":")
        return (float(a), float(b))
    except ValueError:
        raise click.BadParameter(f"{value!r} is not START:END in seconds, e.g. 0:30") from None


@click.command("fit")
@click.argument("log", type=click.Path())
@click.option("-c", "--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="Config TOML to start from (defaults otherwise).")
@click.option("-o", "--output", "out_toml", type=click.Path(dir_okay=False), default=None,
              help="Write the fitted config TOML here (fuse reads it with -c); with --params, "
                   "the firmware parameter file instead.")
@click.option("--params", "params", type=click.Choice(["ardupilot", "px4"]), default=None,
              help="Write to -o FILE the firmware parameters that compensate the baro physics "
                   "terms the fit adopted (propwash, static-port error), named as the log's "
                   "firmware version names them: a Mission Planner .param (ardupilot) or a "
                   "QGroundControl .params (px4) file, each value's 95 % interval in a comment.")
@click.option("--method", type=click.Choice(["acf", "mle", "both"]), default=None,
              help="mle (default): maximum likelihood of the vertical channel's innovations, "
                   "INS + baro + the reference as a measurement with its own noise; acf: GLS fit "
                   "of the autocorrelation of baro - reference; both: fit.method and the ACF "
                   "fit beside it.")
@click.option("--start", "start_s", type=float, default=None, help="Window start, s (log clock).")
@click.option("--end", "end_s", type=float, default=None, help="Window end, s (log clock).")
@click.option("--segment", type=click.Choice(["all", "flying", "stationary"]), default=None,
              help="Which part of the log to fit (fit.segment).")
@click.option("--first-order", "first_order", is_flag=True, default=None,
              help="Fit the first-order Gauss-Markov model (omega = 0).")
@click.option("--detrend", is_flag=True, default=None, help="Remove a linear trend from the error.")
@click.option("--max-lag", "max_lag_s", type=float, default=None,
              help="Longest ACF lag fitted, s (fit.max_lag_s, default 60).")
@click.option("--stationary", "stationary", default=None, metavar="START:END",
              help="Stationary segment for the accelerometer noise, s (default: detected before take-off).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable JSON on stdout.")
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None,
              help="Write a PNG: error series, autocorrelation with fit and band, Allan deviation.")
@input_format_option
@quiet_option
@verbose_option
def command(*, log, config_path, out_toml, params, method, start_s, end_s, segment, first_order,
               detrend, max_lag_s, stationary, as_json, plot, input_format, quiet, verbose):
    """Estimate the barometer error model (sigma2, beta, omega of the autocorrelation
    phi(tau) = sigma2 exp(-beta|tau|) cos(omega tau), plus white noise), the baro scale factor
    and the accelerometer noise PSD A the filter needs from LOG, ideally with a reference
    altitude (GPS, RTK, simulator truth; without one, the INS against the baro alone).

    Writes a config for `baroins fuse` with -o: the parameters the log determines; the others
    are marked undetermined and left out (exit 0 with a warning).  --method acf needs a
    reference and exits 3 without one or on a record too short.

    With --params ardupilot|px4 -o FILE it writes instead the firmware parameters that
    compensate the adopted baro physics terms (docs/firmware_params.md).  No term adopted:
    no file, one line saying so, exit 0.  Terms adopted but none settable in the log's
    firmware version: exit 3; the other firmware's --params: exit 2.

    \b
    Examples:
      baroins fit flight.bin -o configs/mine.toml --plot fit.png
      baroins fit flight.bin --method both --json
      baroins fit flight.bin --start 120 --end 900 --first-order
      baroins fit flight.bin --params ardupilot -o baro.param
    """
    import json

    from ..config import load_config
    from ..pipeline.fit import run_fit
    from ..report.firmware_params import firmware_params_rows, physics_rows
    from ..report.fit_report import render_table

    params_out = None
    if params is not None:
        if out_toml is None:
            raise click.UsageError("--params needs -o FILE, the parameter file to write "
                                   "(e.g. -o baro.param for Mission Planner, -o baro.params "
                                   "for QGroundControl)")
        params_out, out_toml = out_toml, None
    both = method == "both"
    cfg = load_config(config_path)
    kw = dict(segment=segment, first_order=first_order, detrend=detrend, max_lag_s=max_lag_s,
              stationary_s=_parse_window(stationary), input_format=reader_format(input_format))
    with Progress("fit", log, quiet=quiet):
        d = run_fit(log, cfg, out_toml, method=None if both else method, plot=plot,
                    start_s=start_s, end_s=end_s, both=both, params=params,
                    params_out=params_out, **kw)
    if as_json:
        click.echo(json.dumps(d, indent=2))
    elif not quiet:
        outputs = dict(d.get("outputs") or {})
        written = outputs.pop("params", None)
        rows = [render_table(dict(d, outputs=outputs), verbose=verbose)]
        rows += physics_rows(d.get("physics") or {})
        rows += firmware_params_rows(d.get("firmware_params") or {})
        if written:
            rows.append(f"wrote params: {written}")
        # a file name's control characters and odd bytes as escapes (io/names.py)
        from ..io.names import display_text

        click.echo("\n".join(display_text(ln) for ln in "\n".join(rows).split("\n")))
    fp = d.get("firmware_params")
    if fp is not None and not fp.get("written") and not quiet:
        click.echo(f"fit: no parameter file written: {fp.get('reason')}", err=True)
    if params is None and out_toml is None and not quiet:
        click.echo("fit: no config written (give -o FILE.toml to write one for `baroins fuse -c`)",
                   err=True)
