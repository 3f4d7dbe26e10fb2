"""fuse's orchestration: read the log, align it, run the filter, build the summary, write.

``fuse(...)`` is pure compute (no files); ``run_fuse(...)`` also writes the docs/design.md
outputs atomically.  Both are the contract of docs/pipeline.md (batch and the CLI call them).
The numerics are estimate/fuse.py's (``fuse_inputs``, on the settings pipeline/settings.py
builds from the config), the summary report/fuse_summary.py's, the files
report/fuse_report.py's.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..align import AlignedInputs
from ..background import InBackground
from ..config import Config, resolve_config
from ..core.models import NAMES as MODEL_NAMES
from ..errors import InputError
from ..io.digest import sha256_or_none
from ..report.fuse_summary import FuseSummary, build_summary, compare_table
from .settings import fuse_settings

if TYPE_CHECKING:
    from ..estimate.fuse import FusionResult


@dataclass
class FuseRun:
    """What :func:`fuse` returns: the result, its inputs, the config used and the summary."""

    result: FusionResult
    inputs: AlignedInputs
    config: Config
    summary: FuseSummary          # summary.json's sections (reads as its dict too)
    compare: dict | None = None   # model -> FusionResult when compare=True

    def to_dataframe(self):
        """fused.csv's columns as a pandas DataFrame (see report/run_api.py)."""
        from ..report.run_api import to_dataframe
        return to_dataframe(self)

    def write(self, outdir, *, fmt="csv", plots=True, report=False, **exports) -> list:
        """Write fuse's output files into outdir, as ``baroins fuse -o`` does (``events``,
        ``track``, ``units``: see report/run_api.write)."""
        from ..report.run_api import write
        return write(self, outdir, fmt=fmt, plots=plots, report=report, **exports)

    def plot(self, path=None):
        """The altitude figure (matplotlib Figure), saved to path if given."""
        from ..report.run_api import plot
        return plot(self, path)



def _read(log, cfg, input_format=None):
    from ..io import read_log
    from ..io.common import ReadOptions
    from ..series import FlightSeries

    if isinstance(log, FlightSeries):
        return log, log.path, log.format
    # (a path: fuse has checked it is a regular file, io/source.regular_file)
    fs = read_log(log, ReadOptions.from_config(cfg), fmt=input_format)
    return fs, str(Path(log)), fs.format


def _read_aligned(log, cfg, input_format, start_s, end_s):
    """(inputs, path, format, damage summary, log metadata) of a log (path or FlightSeries)."""
    from ..align import align

    fs, path, fmt = _read(log, cfg, input_format)
    damage = fs.damage.summary()
    inp = align(fs, cfg, need=("imu", "baro"), start_s=start_s, end_s=end_s)
    return inp, path, fmt, damage, fs.meta


def _inputs_of(log, cfg, input_format, start_s, end_s, read_ahead):
    """(aligned inputs, path, format, damage summary, log metadata, the hash in the
    background or None) of fuse's ``log``: a path (checked once to be a regular file, read
    in a forked child with ``read_ahead``), "-", a FlightSeries or AlignedInputs."""
    if isinstance(log, (str, os.PathLike)):
        from ..io import read_log
        from ..io.common import ReadOptions
        from ..io.source import regular_file

        if os.fspath(log) == "-":            # standard input: read (and screened) here
            log = read_log("-", ReadOptions.from_config(cfg))
        else:
            log = regular_file(log)   # the check, once: before the hash thread opens it
    if isinstance(log, AlignedInputs):
        return log, None, None, "", None, None
    is_path = isinstance(log, (str, os.PathLike))
    got = _read_ahead(log, cfg, input_format, start_s, end_s) if read_ahead and is_path else None
    # the hash (0.15 s of CPU for an hour's log, GIL released) beside the read; with the
    # read ahead, after it: both cores are busy until then, the filter's set-up is serial
    digest = InBackground(sha256_or_none, log) if is_path else None
    inp, path, fmt, damage, meta = got or _read_aligned(log, cfg, input_format, start_s, end_s)
    return inp, path, fmt, damage, meta, digest


def _read_ahead(log, cfg, input_format, start_s, end_s):
    """_read_aligned's result from a forked child while this process loads numba and scipy
    (pipeline/readahead.py), or None where it cannot run (then the read is in-process)."""
    from . import readahead

    if not readahead.usable(log):     # before any thread starts: fork copies only this one
        return None
    try:
        ahead = readahead.InChild(_read_aligned, log, cfg, input_format, start_s, end_s)
    except OSError:           # no fork or memory file here: read in-process
        return None
    try:
        readahead.warm_up(cfg)
    except Exception:             # noqa: BLE001 - met again (and raised) where needed
        pass
    except BaseException:
        ahead.cancel()
        raise
    return ahead.result()


def fuse(log, config=None, *, overrides=None, start_s=None, end_s=None, model=None,
         smooth=None, compare=False, input_format=None, read_ahead=False) -> FuseRun:
    """Fuse one log (pure compute, no files written).

    Parameters
    ----------
    log : path or FlightSeries
    config : path of a TOML, a (full or partial) config dict, or None (built-in defaults)
    overrides : nested dict of config overrides (the command line's)
    start_s, end_s : window on the log's clock, seconds
    model : "paper" | "paper+bias" | "loop3" (overrides filter.model)
    smooth : bool (overrides filter.smooth)
    compare : also run all three models (``FuseRun.compare``, summary["compare"])
    input_format : force the reader ("dataflash", "tlog", "ulog", "csv"); None: detect
    read_ahead : a big log is read in a forked child while this process loads numba and
        scipy (pipeline/readahead.py: a fresh process on Linux only; the command sets it)

    Returns
    -------
    FuseRun

    Examples
    --------
    >>> from baroins_cli import fuse
    >>> run = fuse("flight.bin", "configs/uav.toml")          # doctest: +SKIP
    >>> run.summary["scores"]["rms_m"]["fused"]               # doctest: +SKIP
    """
    t0 = time.perf_counter()
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    if model is not None:
        ov.setdefault("filter", {})["model"] = model
    if smooth is not None:
        ov.setdefault("filter", {})["smooth"] = bool(smooth)
    cfg = resolve_config(config, ov)     # built and validated once, here (or by the caller)
    inp, path, fmt, damage, meta, digest = _inputs_of(log, cfg, input_format, start_s, end_s,
                                                      read_ahead)
    t1 = time.perf_counter()
    from ..estimate.fuse import fuse_inputs   # numba: not before the read-ahead's fork
    settings = fuse_settings(cfg)
    res = fuse_inputs(inp, settings)
    t2 = time.perf_counter()
    from ..io.names import display_path           # a name's odd bytes as \xNN, one line
    sha = None if digest is None else digest.result()
    if sha is None and path is not None:
        sha = sha256_or_none(path)
    summ = build_summary(res, inp, cfg, path=None if path is None else display_path(path),
                         fmt=fmt, damage=damage,
                         timing={"read": t1 - t0, "filter": t2 - t1}, sha256=sha)
    from ..report.datum import summary_sections      # datum and clock (report/datum.py)
    summ = replace(summ, **summary_sections(inp, meta, res))
    cmp = None
    if compare:
        cmp = {}
        for m in MODEL_NAMES:
            cmp[m] = res if m == res.model else fuse_inputs(inp, settings.for_model(m))
        summ = replace(summ, compare=compare_table(cmp))
    return FuseRun(result=res, inputs=inp, config=cfg, summary=summ, compare=cmp)


def fuse_aligned(inp, config=None, *, model: str | None = None,
                 smooth: bool | None = None) -> FusionResult:
    """The fuse computation alone on aligned inputs (align.AlignedInputs) with a config (a
    Config, a path or a dict; None: the defaults), ``model`` and ``smooth`` overriding it."""
    from ..estimate.fuse import fuse_inputs

    return fuse_inputs(inp, fuse_settings(config, model, smooth))


def run_fuse(log_path, cfg, outdir, *, plots=True, fmt="csv", start_s=None, end_s=None,
             compare=False, report=False, input_format=None, read_ahead=False,
             report_js="inline", events=False, track=None, units="m") -> dict:
    """Fuse and write fused.csv (or .parquet), covariance, gains, summary.json and plots into
    outdir, atomically (all files staged, then renamed; summary.json last).  Returns the
    summary (identical to summary.json's content).  ``report_js``: report.html's Bokeh
    inlined, or the relative path of a shared copy (batch); ``events``, ``track``, ``units``:
    the exports of report/exports.py."""
    from ..report.fuse_report import _jsonable, check_format, write_outputs

    t0 = time.perf_counter()
    check_format(fmt)
    run = fuse(log_path, cfg, start_s=start_s, end_s=end_s, compare=compare,
               input_format=input_format, read_ahead=read_ahead)
    t1 = time.perf_counter()

    def hook(summ: FuseSummary) -> FuseSummary:
        t2 = time.perf_counter()
        return summ.with_timing(write=t2 - t1, total=t2 - t0)

    write_outputs(run, outdir, fmt=fmt, plots=plots, summary_hook=hook, report=report,
                  report_js=report_js, events=events, track=track, units=units)
    return _jsonable(run.summary.to_dict())
