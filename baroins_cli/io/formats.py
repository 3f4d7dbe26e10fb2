"""The log formats baroins reads, in one table: what ``read_log``, format detection,
``--input-format``, batch discovery, the simulator's writers and the help texts all read.

Adding a format is one entry in ``FORMATS`` (plus its reader module, and its simulator
writer if ``simulate`` should write it); see docs/EXTENDING.md.

Importing this module is cheap (no numpy, no pandas): readers and writers are named as
``"module:function"`` and imported only when a log is read or written, so ``--help`` and
click's choices can be built from the table.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from . import sniff


@dataclass(frozen=True)
class LogFormat:
    """One log format.

    Parameters
    ----------
    name : str
        The format's name: ``--input-format`` value, ``read_log(fmt=...)``, FlightSeries.format.
    title : str
        Its short name in messages ("DataFlash": "... its content is not DataFlash").
    listed : str
        How lists of what baroins reads name it ("ArduPilot .bin").
    extensions : tuple of str
        File name endings, lower case with the dot; the first is the one ``simulate`` writes.
        Batch discovery picks files by these (case-insensitively).
    aliases : tuple of str
        Other names ``read_log(fmt=...)`` accepts (``bin``, ``px4``...).
    sniff : callable
        ``sniff(head) -> bool`` on the file's first 64 KiB: True when the content is this
        format.  Formats are tried in table order; the first True wins.
    reader : str
        ``"module:function"``; ``function(source, options) -> FlightSeries``.
    sim_bytes : str or None
        ``"module:function"``; ``function(SimResult) -> bytes``, the simulator's log in this
        format (None: see ``sim_write``, or ``simulate`` cannot write it).
    sim_write : str or None
        ``"module:function"``; ``function(SimResult, path) -> None`` for a writer that writes
        the file itself (the CSV).
    damaged_sniff : callable or None
        Looser test for binary files no format claimed (a damaged header): True reads the
        file with this format's reader, which resynchronises.
    binary : bool
        A binary format: a file with its extension but unreadable content gets a message
        naming the format.
    """

    name: str
    title: str
    listed: str
    extensions: tuple[str, ...]
    aliases: tuple[str, ...]
    sniff: Callable[[bytes], bool]
    reader: str
    sim_bytes: str | None = None
    sim_write: str | None = None
    damaged_sniff: Callable[[bytes], bool] | None = None
    binary: bool = True

    @property
    def extension(self) -> str:
        """The usual file name ending (".bin")."""
        return self.extensions[0]

    def load_reader(self) -> Callable:
        return load(self.reader)


#: every format, in detection order (the text format, CSV, last: it is what is left)
FORMATS: tuple[LogFormat, ...] = (
    LogFormat("ulog", "ULog", "PX4 .ulg", (".ulg",), ("ulg", "px4"), sniff.looks_ulog,
              "baroins_cli.io.ulog:read_ulog",
              sim_bytes="baroins_cli.sim.writers.ulog:ulog_bytes"),
    LogFormat("dataflash", "DataFlash", "ArduPilot .bin", (".bin",), ("bin", "df"), sniff.looks_dataflash,
              "baroins_cli.io.dataflash:read_dataflash",
              sim_bytes="baroins_cli.sim.writers.dataflash:dataflash_bytes",
              damaged_sniff=sniff.looks_dataflash_damaged),
    LogFormat("tlog", "MAVLink tlog", "MAVLink .tlog", (".tlog",), ("mavlink",), sniff.looks_tlog,
              "baroins_cli.io.mavlink:read_tlog",
              sim_bytes="baroins_cli.sim.writers.tlog:tlog_bytes"),
    LogFormat("csv", "CSV", "CSV", (".csv",), (), sniff.looks_csv,
              "baroins_cli.io.csv:read_csv",
              sim_write="baroins_cli.sim.writers:write_csv_log", binary=False),
)

#: the order ``read_log``'s documentation, ``--input-format`` and messages list them in
NAMES: tuple[str, ...] = ("dataflash", "tlog", "ulog", "csv")


def load(ref: str):
    """The object ``"package.module:attr"`` names (imported now)."""
    mod, _, attr = ref.partition(":")
    return getattr(importlib.import_module(mod), attr)


def by_name(name: str) -> LogFormat:
    """The format called ``name`` (a FORMATS name, not an alias); KeyError if none."""
    for f in FORMATS:
        if f.name == name:
            return f
    raise KeyError(name)


def ordered() -> tuple[LogFormat, ...]:
    """The formats in NAMES order (for lists shown to users)."""
    return tuple(by_name(n) for n in NAMES)


def by_extension(ext: str) -> LogFormat | None:
    """The format whose files end in ``ext`` (".bin", "bin", ".BIN"); None if none."""
    ext = "." + ext.lower().lstrip(".")
    return next((f for f in FORMATS if ext in f.extensions), None)


def aliases() -> dict[str, str]:
    """Every name ``read_log(fmt=...)`` accepts -> the format's name."""
    out = {}
    for f in ordered():
        out[f.name] = f.name
        for a in f.aliases:
            out[a] = f.name
    return out


def extensions() -> tuple[str, ...]:
    """Every log file name ending (".bin", ".tlog", ".ulg", ".csv")."""
    return tuple(e for f in ordered() for e in f.extensions)


def extension_list(sep: str = ", ") -> str:
    """".bin, .tlog, .ulg, .csv" (for messages and help texts)."""
    return sep.join(extensions())


def _join(parts: list[str], last: str) -> str:
    return ", ".join(parts[:-1]) + last + parts[-1] if len(parts) > 1 else parts[0]


def extension_choice() -> str:
    """".bin, .tlog, .ulg or .csv" (for messages)."""
    return _join(list(extensions()), " or ")


def reads_sentence() -> str:
    """"baroins reads ArduPilot .bin, MAVLink .tlog, PX4 .ulg and CSV logs"."""
    return "baroins reads " + _join([f.listed for f in ordered()], " and ") + " logs"


def described() -> str:
    """".bin (DataFlash), .tlog (MAVLink tlog), .ulg (ULog) or .csv (CSV)" (help texts)."""
    return _join([f"{f.extension} ({f.title})" for f in ordered()], " or ")
