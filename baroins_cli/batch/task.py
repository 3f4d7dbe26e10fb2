"""One log's work in a worker process: :class:`LogTask` in, an outcome dict out.

:func:`execute_task` runs in a local pool worker (:mod:`.runner`) or on a Dask worker
(:mod:`.dask_backend`); both import it from here, so neither backend imports the other.
It builds the log's outputs in a temporary sibling folder, renames it into place, then
writes the manifest (see :mod:`.cache`), and never raises for a bad log.
"""
from __future__ import annotations

import errno
import os
import signal
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..background import single_threaded_blas
from ..io.digest import remember
from .cache import MANIFEST_SCHEMA, install, list_files, remove_tree, tmp_dir_for, write_manifest


@dataclass(frozen=True)
class LogTask:
    """Everything a worker needs to process one log (picklable).

    Parameters
    ----------
    path : str
        The log as the user named it (for messages).
    abs_path : str
        Absolute path the worker opens.
    final_dir : str
        The log's output folder (OUTDIR/NAME).
    cfg : dict
        The full effective config (config.load_config output).
    config_sha256 : str
        Cache key of cfg and the output-changing options (cache.config_key).
    input_sha256 : str
        sha256 of the log's content, computed by the parent.
    sidecar_sha256 : str or None
        sha256 of its ``.truth.csv`` side file (None: none).
    version : str
        baroins version recorded in the manifest.
    fit : bool
        Also run ``fit`` (``--fit``).
    plots : bool
        Let ``fuse`` draw its PNGs.
    report : bool
        Write report.html with the interactive figures (their JavaScript in the batch's
        shared ``OUTDIR/bokeh-VERSION.min.js``, beside index.html).
    """

    path: str
    abs_path: str
    final_dir: str
    cfg: dict
    config_sha256: str
    input_sha256: str
    version: str
    fit: bool = False
    sidecar_sha256: str | None = None
    plots: bool = False
    report: bool = True


def default_pipeline(log_path: str, cfg: dict, outdir: Path, *, fit: bool = False,
                     plots: bool = False, input_format: str | None = None,
                     report: bool = True) -> dict:
    """``run_fuse`` (and ``run_fit``) into outdir; returns ``{"fuse": summary, "fit": dict|None}``.
    ``report``: report.html with its figures, Bokeh from the batch's shared asset file
    (report/interactive.write_shared_js, beside index.html)."""
    import json

    from ..pipeline.fuse import run_fuse
    from ..io.atomic import write_text
    from ..report.interactive import shared_js_name

    summary = run_fuse(log_path, cfg, outdir, plots=plots, fmt="csv", report=report,
                       input_format=input_format, report_js="../" + shared_js_name())
    fit_out = None
    if fit:
        from ..pipeline.fit import run_fit

        from ..errors import BaroinsError

        try:
            fit_out = run_fit(log_path, cfg, Path(outdir) / "fit.toml",
                              plot=(Path(outdir) / "fit_acf.png") if plots else None,
                              input_format=input_format)
        except BaroinsError as e:
            # fuse's results stay; the failed fit is its own failed check (batch/summary.py)
            fit_err = {"message": f"fit: {e.message}", "exit_code": e.exit_code}
            write_text(Path(outdir) / "fit.json",
                       json.dumps({"error": fit_err}, indent=2) + "\n")
            return {"fuse": summary, "fit": None, "fit_error": fit_err}
        if isinstance(fit_out.get("outputs"), dict):   # paths inside the (temporary) folder:
            fit_out["outputs"] = {k: Path(v).name for k, v in fit_out["outputs"].items()}
        write_text(Path(outdir) / "fit.json", json.dumps(fit_out, indent=2, default=str) + "\n")
    return {"fuse": summary, "fit": fit_out}


def _takes(fn, name: str) -> bool:
    """True when the pipeline function accepts keyword ``name`` (custom pipelines may not)."""
    import inspect

    try:
        ps = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return name in ps or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in ps.values())


def _proc_state(pid: int) -> tuple[str, str] | None:
    """(state letter, start time) of a process from /proc, None when it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
    except OSError:
        return None
    return fields[0].decode(), fields[19].decode()


def die_with(pid: int, interval_s: float = 0.25) -> None:
    """Exit this process (os._exit) soon after process ``pid`` -- the batch -- is gone.

    A pool worker is a child of the forkserver, not of the batch process, and it holds the
    forkserver's "alive" pipe open, so after a kill -9 of the batch nothing would ever stop
    it: it would finish logs nobody collects and hold the caller's stdout open.  A daemon
    thread polls the batch process (gone, a zombie, or its pid reused: exit).  The
    forkserver and the resource tracker then see their pipes close and exit too.
    """
    import threading

    first = _proc_state(pid)
    if first is None and not os.path.isdir("/proc"):      # no /proc: poll with signal 0
        first = ("R", "")

    def alive() -> bool:
        if os.path.isdir("/proc"):
            st = _proc_state(pid)
            return st is not None and st[0] not in "ZX" and st[1] == first[1]
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    def watch():
        while True:
            time.sleep(interval_s)
            if not alive():
                os._exit(1)

    if first is None:
        os._exit(1)
    threading.Thread(target=watch, name="baroins-batch-watch", daemon=True).start()


def worker_init(batch_pid: int | None = None) -> None:
    """Worker process set-up: die with the batch process ``batch_pid``, ignore SIGINT (the
    parent decides), one BLAS thread, Agg."""
    if batch_pid is not None:
        die_with(batch_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    single_threaded_blas()
    os.environ.setdefault("MPLBACKEND", "Agg")


#: errno values that are the environment's fault (disk full, quota, permission, read-only,
#: a folder removed under the run, too many open files)
ENV_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOENT,
              errno.ENOTDIR, errno.EMFILE, errno.ENFILE, errno.EIO}


def env_error_message(e: OSError, where=None) -> str:
    """One line for an environment failure, naming the path."""
    path = e.filename or where or "a file"
    hint = {errno.ENOSPC: "free some disk space (or choose another -o) and run again",
            errno.EDQUOT: "free some of your disk quota (or choose another -o) and run again",
            errno.EROFS: "the file system is read-only: choose another -o",
            errno.EACCES: "check the permissions of the file and its folder",
            errno.EPERM: "check the permissions of the file and its folder"}.get(
        e.errno, "check the path and run again")
    return f"cannot write or read {path}: {e.strerror or e}; {hint}"


def _error(task: LogTask, exit_code: int, message: str, t0: float) -> dict:
    return {"status": "error", "exit_code": exit_code, "error": message,
            "duration_s": time.perf_counter() - t0, "input_sha256": task.input_sha256}


def execute_task(task: LogTask, pipeline: Callable | None = None) -> dict:
    """Process one log in this (worker) process; never raises for a bad log.

    Returns
    -------
    dict
        ``{"status": "done", "result": ..., "duration_s": s, "input_sha256": hex}`` or
        ``{"status": "error", "exit_code": 2|3, "error": one line, ...}``.
    """
    from ..errors import BaroinsError

    t0 = time.perf_counter()
    pipeline = pipeline or default_pipeline
    final = Path(task.final_dir)
    tmp = tmp_dir_for(final)
    remove_tree(tmp)
    tmp.mkdir(parents=True)            # first thing: marks this log as started
    remember(task.abs_path, task.input_sha256)   # the parent hashed it: fuse need not again
    try:
        kw = {"report": task.report} if _takes(pipeline, "report") else {}
        result = pipeline(task.abs_path, task.cfg, tmp, fit=task.fit, plots=task.plots, **kw)
        files = list_files(tmp)
        duration = time.perf_counter() - t0
        # the manifest goes in before the rename: the folder appears complete with it, and a
        # worker killed at any moment never leaves a folder without one
        write_manifest(tmp, {
            "schema": MANIFEST_SCHEMA,
            "baroins_version": task.version,
            "input_path": task.path,
            "input_sha256": task.input_sha256,
            "sidecar_sha256": task.sidecar_sha256,
            "config_sha256": task.config_sha256,
            "fit": task.fit,
            "duration_s": duration,
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "files": files,
            "result": result,
        })
        install(tmp, final)
        return {"status": "done", "result": result, "duration_s": duration,
                "input_sha256": task.input_sha256}
    except BaroinsError as e:
        # The log cannot be used (unreadable, missing sensors...): deterministic for this
        # content, config and version, so it is recorded like a result -- a folder holding
        # only a manifest with the reason -- and not retried by a re-run (--force does).
        remove_tree(tmp)
        out = _error(task, e.exit_code, e.message, t0)
        tmp.mkdir(parents=True)
        write_manifest(tmp, {
            "schema": MANIFEST_SCHEMA, "baroins_version": task.version, "input_path": task.path,
            "input_sha256": task.input_sha256, "sidecar_sha256": task.sidecar_sha256,
            "config_sha256": task.config_sha256, "fit": task.fit,
            "duration_s": out["duration_s"],
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "files": {}, "error": {"exit_code": e.exit_code, "message": e.message},
        })
        install(tmp, final)
        return out
    except OSError as e:
        # the environment, not the log: a full disk, no permission, a read-only or vanished
        # folder.  Not recorded (a re-run retries), no "please report".
        remove_tree(tmp)
        if e.errno in ENV_ERRNOS:
            return _error(task, 2, env_error_message(e, tmp), t0)
        where = traceback.extract_tb(e.__traceback__)[-1]
        return _error(task, 3, f"internal error {type(e).__name__}: {e} (at "
                               f"{Path(where.filename).name}:{where.lineno}); please report it "
                               f"with this log", t0)
    except MemoryError:
        remove_tree(tmp)
        return _error(task, 3, "out of memory while processing this log; run it alone or on a "
                               "machine with more memory", t0)
    except Exception as e:  # a bug or an unexpected reader failure: this log only
        remove_tree(tmp)
        where = traceback.extract_tb(e.__traceback__)[-1]
        return _error(task, 3, f"internal error {type(e).__name__}: {e} (at "
                               f"{Path(where.filename).name}:{where.lineno}); please report it "
                               f"with this log", t0)


def death_message(exitcode) -> str:
    """One line for a log whose worker process died with ``exitcode`` (None: unknown)."""
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        how = f"was killed by {name}"
    else:
        how = f"exited with code {exitcode}"
    return (f"the worker process {how} while processing this log (a crash in a reader or "
            f"the filter, or out of memory); the other logs were processed")
