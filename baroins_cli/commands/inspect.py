"""``baroins inspect LOG`` -- placeholder until the readers land (issue 2)."""
import click


@click.command("inspect")
@click.argument("log", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def command(log, as_json):
    """What is in LOG and what fit/fuse can use from it.

    \b
    Example:
      baroins inspect flight.bin --json
    """
    raise click.ClickException("inspect is not built yet")
