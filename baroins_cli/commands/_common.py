"""Options and helpers every command shares: -q/--quiet, -v/--verbose, --json,
--input-format, and progress on stderr for anything that takes more than about 2 s."""
from __future__ import annotations

import os
import re
import sys
import threading
import time
from pathlib import Path

import click

from ..io import formats as _formats

INPUT_FORMATS = ("auto",) + _formats.NAMES


def with_formats(f):
    """Fill ``{extensions}`` (".bin .tlog .ulg .csv") in a command's docstring from the format
    table, before click reads it as the help text (apply below ``@click.command``)."""
    f.__doc__ = f.__doc__.replace("{extensions}", _formats.extension_list(" "))
    return f


def quiet_option(f):
    return click.option("-q", "--quiet", is_flag=True,
                        help="Print nothing but errors (and the --json document).")(f)


def verbose_option(f):
    return click.option("-v", "--verbose", is_flag=True,
                        help="Also print the reader's and alignment's notes.")(f)


def json_option(f):
    return click.option("--json", "as_json", is_flag=True,
                        help="Machine-readable JSON on stdout (strict: no NaN).")(f)


def input_format_option(f):
    return click.option("--input-format", "input_format", type=click.Choice(INPUT_FORMATS),
                        default="auto", show_default=True,
                        help="Force the log reader instead of detecting the format from "
                             "the content.")(f)


def reader_format(value: str | None) -> str | None:
    """--input-format's value for read_log(fmt=...): None means detect."""
    return None if value in (None, "auto") else value


def echo_json(doc) -> None:
    import json

    from ..jsonable import jsonable

    click.echo(json.dumps(jsonable(doc), indent=2, allow_nan=False))


#: the source files whose numba kernels every fuse of the paper models compiles on its first
#: run (the filter, smoother and INS increments); relative to the package
KERNEL_SOURCES = ("estimate/engine.py",)


def _numba_cache_dirs(src: Path) -> list[Path]:
    """Where numba keeps the cache of functions in ``src`` (numba's caching module's
    locators, in its order): NUMBA_CACHE_DIR when set, else the source's __pycache__ and
    the user-wide cache."""
    import hashlib

    d = str(src.parent)
    sub = f"{os.path.basename(d)}_{hashlib.sha1(d.encode()).hexdigest()}"
    if os.environ.get("NUMBA_CACHE_DIR"):
        base = Path(os.environ["NUMBA_CACHE_DIR"])
        return [base / sub, base / d.lstrip("/")]          # (numba < 0.57: the full path)
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return [src.parent / "__pycache__", Path(xdg) / "numba" / sub]


def kernels_compiled(sources=KERNEL_SOURCES) -> bool:
    """True when numba's on-disk cache holds the kernels of ``sources`` for their current
    text (no compile on this run).

    numba keeps one index file per compiled function, ``<module>.<function>-<line>.py311.nbi``
    (:func:`_numba_cache_dirs`), and uses it only when the numba version and the source
    stamp it records match the running ones (the source's sha256 since numba 0.57, its
    (mtime, size) before); that is checked here without importing numba.  (It looked for
    ``_kf_unrolled.*.nbi``, the kernels of loop3, which fuse's paper models never compile:
    the "compiling" message printed on every run.)"""
    import hashlib
    import pickle

    pkg = Path(__file__).resolve().parents[1]
    try:
        from importlib.metadata import version
        numba_version = version("numba")
    except Exception:  # noqa: BLE001 - no numba: nothing is compiled, nothing to say
        return True
    for rel in sources:
        src = pkg / rel
        try:
            st = os.stat(src)
            text = src.read_bytes()
            digest = hashlib.sha256(text).digest()
        except OSError:
            continue                      # moved: no claim about it
        stamps = (digest, (st.st_mtime, st.st_size))
        found = []
        for place in _numba_cache_dirs(src):
            if place.is_dir():
                found = sorted(place.glob(f"{src.stem}.*.nbi"))
                if found:
                    break
        if not found:
            return False
        # one function's index files by name: an edit that moves a function leaves its old
        # index (another line number) behind, stale for ever; one valid index per name will
        # do.  An index of a function the source no longer defines is left over from an older
        # version (never used again): it says nothing about this one
        defined = set(re.findall(rb"^[ \t]*def[ \t]+(\w+)", text, re.M))
        valid = {}
        for idx in found:
            name = idx.name.rsplit("-", 1)[0]
            if name[len(src.stem) + 1:].rsplit(".", 1)[-1].encode() not in defined:
                continue
            ok = False
            try:
                with open(idx, "rb") as f:
                    ver = pickle.load(f)
                    got, _ = pickle.loads(f.read())
                ok = ver == numba_version and (tuple(got) if isinstance(got, list) else got) \
                    in stamps
            except Exception:  # noqa: BLE001 - unreadable: numba recompiles it
                pass
            valid[name] = valid.get(name, False) or ok
        if not all(valid.values()):
            return False
    return True


def stderr_is_terminal() -> bool:
    """Progress goes to a person: stderr is a terminal, or BAROINS_PROGRESS=1 asks for it
    (CI logs); a script reading stderr (2>&1 | jq, CliRunner) does not get it."""
    if os.environ.get("BAROINS_PROGRESS", "").strip() in ("1", "true", "yes"):
        return True
    if os.environ.get("BAROINS_PROGRESS", "").strip() in ("0", "false", "no"):
        return False
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class Progress:
    """Progress on stderr for work that takes more than ``after_s`` seconds: nothing for a
    quick run; after 2 s one line saying what is going on, then one every ``every_s``.

    ``with Progress("fuse", "flight.bin", quiet=q):``.  Says "compiling filter kernels,
    once" first when numba's cache is empty (the first run after install).  Shown when
    stderr is a terminal or BAROINS_PROGRESS=1 (``tty``: None detects, True/False force);
    never with ``quiet``.
    """

    def __init__(self, command: str, what: str, *, quiet: bool = False, compile_note=True,
                 after_s: float = 2.0, every_s: float = 10.0, stream=None, tty=None):
        if tty is None:
            tty = stderr_is_terminal()
        quiet = quiet or not tty
        self.command, self.what, self.quiet = command, what, quiet
        self.after_s, self.every_s = after_s, every_s
        self.stream = stream
        self.compile_note = compile_note
        self._stop = threading.Event()
        self._thread = None
        self.printed = False

    def _echo(self, msg: str) -> None:
        click.echo(f"{self.command}: {msg}", err=True)
        self.printed = True

    def _run(self) -> None:
        t0 = time.perf_counter()
        if self._stop.wait(self.after_s):
            return
        self._echo(f"working on {self.what} ...")
        while not self._stop.wait(self.every_s):
            self._echo(f"still working on {self.what} ({time.perf_counter() - t0:.0f} s)")

    def __enter__(self):
        self.t0 = time.perf_counter()
        if self.quiet:
            return self
        if self.compile_note and not kernels_compiled():
            self._echo("compiling filter kernels, once (about 10-40 s; later runs start at once)")
        self._thread = threading.Thread(target=self._run, daemon=True)
        # it only waits (and prints after 2 s): a fork meanwhile is safe (pipeline/readahead)
        self._thread.fork_safe = True
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.printed and exc[0] is None:
            self._echo(f"done in {time.perf_counter() - self.t0:.1f} s")
        return False


def print_notes(notes, *, verbose: bool, quiet: bool, command: str) -> None:
    """The reader's and alignment's notes (details a newcomer cannot act on): with -v only."""
    if quiet or not verbose:
        return
    for n in notes or []:
        if n:
            click.echo(f"note: {n}", err=True)


def is_stdin(path) -> bool:
    return str(path) == "-"


