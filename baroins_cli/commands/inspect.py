"""``baroins inspect LOG``: what is in a log and what fit and fuse can use from it."""
from __future__ import annotations

import json

import click

from ._common import Progress, input_format_option, quiet_option, reader_format


def _finite(x):
    """NaN/inf -> None, so --json is strict JSON (jq, JavaScript)."""
    import math

    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        try:
            return _finite(x.item())
        except (TypeError, ValueError):
            return x
    return x


@click.command("inspect")
@click.argument("log", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Machine-readable JSON on stdout.")
@click.option("--sysid", type=int, default=None, help="MAVLink system id to select (tlog).")
@click.option("--compid", type=int, default=None, help="MAVLink component id to select (tlog).")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="Write the description (text, or JSON with --json) to this file instead of "
                   "stdout.")
@input_format_option
@quiet_option
def command(log, as_json, sysid, compid, input_format, quiet, output):
    """What is in LOG (format, vehicle, each sensor source with instance, samples, rate, gaps and
    value ranges) and what fit and fuse can use from it.  LOG may be gzip/xz/bzip2
    compressed, or - for standard input.

    Exits 0 when fuse or fit can use the log, 3 with the reason when neither can.
    -q: no progress on stderr (the description still goes to stdout).

    \b
    Examples:
      baroins inspect flight.bin
      baroins inspect telemetry.tlog --json | jq .uses
    """
    from ..inspect import describe, render_text, require_usable_for_something
    from ..io import read_log
    from ..io.common import ReadOptions

    with Progress("inspect", log, quiet=quiet, compile_note=False):
        fs = read_log(log, ReadOptions(sysid=sysid, compid=compid), fmt=reader_format(input_format))
    d = describe(fs)
    if as_json:
        text = json.dumps(_finite(d), indent=2, default=float, allow_nan=False)
    else:                  # a file name's control characters and odd bytes as escapes
        from ..io.names import display_text

        text = "\n".join(display_text(ln) for ln in render_text(d).split("\n"))
    if output is not None:
        from ..io.atomic import write_text

        write_text(output, text + "\n")
        if not quiet:
            from ..io.names import display_path

            click.echo(f"wrote {display_path(output)}", err=True)
    else:
        click.echo(text)
    require_usable_for_something(d)
