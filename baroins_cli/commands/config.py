"""``baroins config show [-c FILE]``: the effective config, every key, with its default."""
from __future__ import annotations

import click

from ._common import echo_json, json_option


@click.group("config")
def command():
    """Show the configuration fuse, fit and batch use.

    \b
    Examples:
      baroins config show                      # every key with its default
      baroins config show -c configs/mine.toml # what that file changes, and the rest
      baroins config show --json | jq .filter
    """


def render(cfg, path=None) -> str:
    """TOML of the effective config: every key of the schema, its help as a comment, and
    whether it comes from the file or is the default; unset keys commented out, and so are
    the noise keys fuse identifies from the log (config.IDENTIFIED_KEYS) unless the file
    sets them: saved and passed back with -c, the text means what the defaults mean (set,
    they would be held as given and nothing identified)."""
    from ..config import IDENTIFIED_KEYS, SCHEMA, _toml_value, user_set

    given = user_set(cfg)
    ident = set(IDENTIFIED_KEYS)
    lines = [f"# effective baroins config: {'defaults overridden by ' + str(path) if path else 'built-in defaults'}",
             "# (TOML: save it, edit it, and pass it with -c; the keys commented out with",
             "# 'identified' are found from each log by fuse: uncomment one to hold it)", ""]
    for sec, keys in SCHEMA.items():
        lines.append(f"[{sec}]")
        for k, (_, _, help_) in keys.items():
            v = getattr(getattr(cfg, sec), k)
            origin = f"from {path}" if (sec, k) in given else "default"
            if v is None:
                lines.append(f"# {k} =   # unset: {help_}")
            elif (sec, k) in ident and (sec, k) not in given:
                lines.append(f"# {k} = {_toml_value(v)}  # {help_} (identified from the log "
                             f"by fuse; {_toml_value(v)} is its default)")
            else:
                lines.append(f"{k} = {_toml_value(v)}  # {help_} ({origin})")
        lines.append("")
    return "\n".join(lines)


@command.command("show")
@click.option("-c", "--config", "config", type=click.Path(dir_okay=False), default=None,
              help="Config TOML to apply over the defaults.")
@json_option
def show(config, as_json):
    """Print the effective config (the defaults, then -c FILE) with every key."""
    from ..config import load_config

    cfg = load_config(config)
    if as_json:
        echo_json(cfg.to_dict())
    else:
        click.echo(render(cfg, config))
