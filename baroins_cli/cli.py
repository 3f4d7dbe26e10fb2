"""Command-line interface: click only.  Parse, load config, call the library, report.

Each subcommand lives in ``baroins_cli/commands/<name>.py`` and is imported only when it is
run, so ``baroins --help`` stays fast (no numpy/scipy/matplotlib import).
A :class:`~baroins_cli.errors.BaroinsError` becomes one line ``Error: ...`` and its exit code.
"""
from __future__ import annotations

import importlib
import signal
import sys

import click

from . import interrupted_at_start

from ._version import __version__

COMMANDS = {
    "inspect": "What is in a log and what fit/fuse can use from it.",
    "fit": "Estimate the barometer error model (sigma2, beta, omega, white noise) and accelerometer noise.",
    "fuse": "Run the baro-inertial Kalman filter over a log and write fused altitude and reports.",
    "batch": "Run fuse (and fit) over many logs in parallel, with checks for CI.",
    "simulate": "Simulate a flight with known truth in any supported format.",
    "config": "Show the effective config (every key, its default, -c FILE applied).",
}


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        mod = importlib.import_module(f"baroins_cli.commands.{name}")
        return mod.command

    def invoke(self, ctx):
        from .errors import BaroinsError

        from .io.names import display_text

        if signal.getsignal(signal.SIGINT) is interrupted_at_start:
            # from here on Ctrl-C is a KeyboardInterrupt (batch writes its partial summary)
            signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            return super().invoke(ctx)
        except BaroinsError as e:
            # one line: a file name's control characters and odd bytes as escapes
            err = click.ClickException(display_text(e.message))
            err.exit_code = e.exit_code
            raise err from None
        except KeyboardInterrupt:
            # Ctrl-C: 130 (128 + SIGINT) and one line, never "Aborted!" with exit 1 (the
            # code of a failed check); every output is written whole or not at all
            click.echo("Error: interrupted (Ctrl-C); no output is half written: run the "
                       "command again", err=True)
            raise click.exceptions.Exit(130) from None
        except OSError as e:
            # a file the user named cannot be read or written (a path under a file, a full
            # disk, no permission): one line, not a traceback
            where = e.filename or "a file"
            if isinstance(e, (FileExistsError, NotADirectoryError)):
                why = "a file is in the way where a folder is needed"
            else:
                why = e.strerror or str(e)
            err = click.ClickException(display_text(
                f"cannot access {where}: {why}; check the path exists, is the right kind (file "
                f"or folder) and is writable"))
            err.exit_code = 2
            raise err from None

    def format_commands(self, ctx, formatter):
        rows = [(n, h) for n, h in COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="baroins")
def cli():
    """baroins: a better altitude from your barometer and your IMU, after the flight.

    \b
    Examples:
      baroins inspect flight.bin
      baroins fit flight.bin -o configs/mine.toml
      baroins fuse flight.bin -c configs/mine.toml -o out/
      baroins batch logs/ -o results/ --junit results/junit.xml
      baroins simulate -o sim.bin --profile copter --seed 1
      baroins config show -c configs/mine.toml

    \b
    Shell completion (bash; zsh and fish alike, see the README):
      eval "$(_BAROINS_COMPLETE=bash_source baroins)"
    """


def main(argv=None):
    """Console-script entry point (``baroins``).

    After a command that loaded numba, the interpreter's own shutdown (tearing down the
    compiled-code machinery module by module) took 0.3-1 s, longer than some whole runs.
    Such a run therefore ends with the atexit handlers, flushed streams and ``os._exit``
    (unless a non-daemon thread still runs): every output is already complete and renamed
    into place by then.
    """
    _escaping_streams()
    try:
        cli.main(args=argv, prog_name="baroins")
        code = 0
    except SystemExit as e:
        code = e.code
    import threading

    if threading.current_thread() is threading.main_thread():
        # the command is over (its outputs complete or refused): a Ctrl-C now must not
        # turn its exit code into a traceback
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    cal = sys.modules.get("baroins_cli.estimate.derivatives")
    if cal is not None:
        cal.release_pool()        # its idle workers are not daemons: they would count as busy
    busy = [t for t in threading.enumerate()
            if t is not threading.main_thread() and not t.daemon and t.is_alive()]
    # threads left: the normal shutdown joins them; a profiler, coverage or debugger: it
    # writes its data at shutdown
    if "numba" not in sys.modules or busy or sys.gettrace() or sys.getprofile():
        sys.exit(code)
    _fast_exit(code)


def _escaping_streams() -> None:
    """stdout and stderr write a file name's bytes that are not UTF-8 as ``\\xNN``
    (io/names.py) instead of raising UnicodeEncodeError in the middle of a report."""
    import sys

    from .io.names import ERRORS

    for f in (sys.stdout, sys.stderr):
        try:
            f.reconfigure(errors=ERRORS)
        except (AttributeError, ValueError, OSError):   # not a TextIOWrapper (a test's capture)
            pass


def _fast_exit(code) -> None:
    import atexit
    import os
    import sys

    if code is None:
        code = 0
    elif not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    try:
        atexit._run_exitfuncs()
    finally:
        for f in (sys.stdout, sys.stderr):
            try:
                f.flush()
            except Exception:  # a closed or broken pipe: nothing left to say
                pass
        os._exit(code)
