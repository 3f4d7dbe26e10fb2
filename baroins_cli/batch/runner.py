"""Running a batch: per-log work in worker processes, crash isolation, clean interruption.

The per-log unit is :func:`execute_task`, run in a worker process (a local
``ProcessPoolExecutor`` with the forkserver/spawn context, or a Dask worker).  It builds the
log's outputs in a temporary sibling folder, renames it into place, then writes the
manifest (see :mod:`.cache`).  It never raises for a bad log: the outcome dict says
``done`` or ``error`` with the reason and the exit-code class.

The pipeline it calls is a parameter (default :func:`default_pipeline`: ``run_fuse``, and
``run_fit`` with ``--fit``), so the runner can be exercised with any picklable module-level
function ``pipeline(log_path, cfg, outdir, *, fit, plots) -> {"fuse": summary, "fit": ...}``.

A log that cannot be used (a :class:`~baroins_cli.errors.BaroinsError`: unreadable, missing
sensors) gets a folder holding only its manifest with the reason, so re-runs do not retry it;
internal errors and crashes are not recorded and are retried.

Worker crashes: a segfault or kill breaks a ``ProcessPoolExecutor`` and every unfinished
log with it.  The runner then tells the logs that had started (their temporary folder
exists) from those still queued: queued ones go back into a fresh pool; started ones are
re-run one at a time in their own process, so the log that kills its worker is identified
for certain and reported as that log's error while every other log completes.

Interruption: SIGINT (Ctrl-C) and SIGTERM are handled alike in the parent; workers ignore
SIGINT (a terminal sends it to the whole process group) and are terminated by the parent,
their temporary folders removed; finished logs keep their complete outputs and manifests,
so the next run resumes.  The caller writes the partial summary and exits 130 / 143.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..background import single_threaded_blas
from .progress import Progress
from .cache import OutdirLock, file_sha256, remove_tree, stale_tmp_dirs
# the worker side lives in .task (shared with .dask_backend); re-exported for callers
from .task import (ENV_ERRNOS, LogTask, _error, death_message,  # noqa: F401
                   default_pipeline, die_with, env_error_message, execute_task, worker_init)


class BatchInterrupted(BaseException):
    """SIGINT/SIGTERM during a batch; ``exit_code`` is 128 + the signal number."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.exit_code = 128 + signum


#: imported once by the forkserver, so forked workers start with them loaded (a fresh
#: interpreter importing pandas/scipy costs seconds per worker on a small machine)
PRELOAD = ["baroins_cli.batch._preload"]


def mp_context():
    """forkserver where available (POSIX), else spawn: never plain fork (threads, numba).

    The forkserver preloads :mod:`._preload` (numpy, pandas, scipy, the pipelines).
    """
    # inherited by the forkserver before it imports numpy: one thread per worker, the pool is
    # the parallelism
    single_threaded_blas()
    methods = mp.get_all_start_methods()
    if "forkserver" in methods:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        _start_forkserver()
        return ctx
    return mp.get_context("spawn")


def _start_forkserver() -> None:
    """Start multiprocessing's forkserver (and its resource tracker) with SIGINT ignored.

    A terminal's Ctrl-C goes to the whole process group.  The forkserver ignores SIGINT only
    once its preload imports are done (seconds: numpy, pandas, scipy), and the workers it
    forks only once they have unpickled their set-up; a Ctrl-C before that printed a
    KeyboardInterrupt traceback from inside an import (3 of 16 interrupted batches).  An
    ignored signal stays ignored across fork and exec (multiprocessing does not reset it),
    and Python then installs no KeyboardInterrupt handler: the helpers and every worker
    start deaf to Ctrl-C, which only this process handles.  (A Ctrl-C in the few
    milliseconds of the start itself is lost.)"""
    from multiprocessing import forkserver

    if threading.current_thread() is not threading.main_thread():
        forkserver.ensure_running()          # (signal handlers belong to the main thread)
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, old)


def _isolated_entry(task, pipeline, conn, batch_pid=None):
    worker_init(batch_pid)
    try:
        conn.send(execute_task(task, pipeline))
    finally:
        conn.close()


def run_isolated(task: LogTask, pipeline=None, ctx=None) -> dict:
    """Run one log in its own process; a crash of that process becomes the log's error."""
    ctx = ctx or mp_context()
    t0 = time.perf_counter()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_isolated_entry, args=(task, pipeline, send, os.getpid()),
                       daemon=True)
    proc.start()
    send.close()
    try:
        try:
            out = recv.recv()
        except EOFError:
            out = None
        proc.join()
    except BaseException:
        proc.terminate()
        proc.join()
        for d in stale_tmp_dirs(Path(task.final_dir)):
            remove_tree(d)
        raise
    finally:
        recv.close()
    if out is None:
        for d in stale_tmp_dirs(Path(task.final_dir)):
            remove_tree(d)
        return _error(task, 3, death_message(proc.exitcode), t0)
    return out


def _terminate_pool(ex: ProcessPoolExecutor) -> None:
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for p in procs:
        if p.is_alive():
            p.terminate()
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.join(timeout=5)
        if p.is_alive():
            p.kill()
            p.join(timeout=5)


def run_local(tasks: list[LogTask], jobs: int, on_outcome: Callable[[LogTask, dict], None],
              pipeline=None) -> None:
    """Run tasks in a local process pool; ``on_outcome(task, outcome)`` as each finishes.

    Raises whatever interrupts the parent (KeyboardInterrupt, BatchInterrupted) after
    terminating the workers and removing their temporary folders.
    """
    ctx = mp_context()
    queue = list(tasks)
    while queue:
        ex = ProcessPoolExecutor(max_workers=max(1, min(jobs, len(queue))), mp_context=ctx,
                                 initializer=worker_init, initargs=(os.getpid(),))
        futs = {ex.submit(execute_task, t, pipeline): t for t in queue}
        rank = {f: i for i, f in enumerate(futs)}
        queue = []
        unfinished: list[LogTask] = []
        n_done = 0
        try:
            pending = set(futs)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                # logs that finished together are reported in the order they were given (a
                # set's order is not: a loaded machine listed b.csv before a.csv)
                for f in sorted(done, key=rank.__getitem__):
                    t = futs[f]
                    try:
                        out = f.result()
                    except BrokenProcessPool:
                        unfinished.append(t)
                        continue
                    except (Exception, SystemExit) as e:   # escaped execute_task: this log only
                        out = {"status": "error", "exit_code": 3, "duration_s": None,
                               "input_sha256": t.input_sha256,
                               "error": f"internal error {type(e).__name__}: {e}; please "
                                        f"report it with this log"}
                    n_done += 1
                    on_outcome(t, out)
        except BaseException:
            _terminate_pool(ex)
            for t in futs.values():
                for d in stale_tmp_dirs(Path(t.final_dir)):
                    remove_tree(d)
            raise
        ex.shutdown(wait=True)
        if not unfinished:
            break
        # A worker died.  Started logs are suspects: re-run each alone; queued ones go on.
        suspects = []
        for t in unfinished:
            final = Path(t.final_dir)
            started = bool(stale_tmp_dirs(final))
            for d in stale_tmp_dirs(final):
                remove_tree(d)
            (suspects if started else queue).append(t)
        if not suspects and not n_done and queue:
            # the pool broke before any log started (a worker dying at start-up): run one
            # log alone so the batch always progresses and the cause gets reported
            suspects.append(queue.pop(0))
        try:
            for t in suspects:
                on_outcome(t, run_isolated(t, pipeline, ctx))
        except BaseException:
            for t in queue:
                for d in stale_tmp_dirs(Path(t.final_dir)):
                    remove_tree(d)
            raise


@dataclass
class BatchResult:
    """What a batch did: rows in log order, the exit code, and whether it was interrupted."""

    rows: list[dict]
    exit_code: int
    interrupted: str | None
    outdir: Path


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _raise_interrupted(signum, frame):
    raise BatchInterrupted(signum)


def run_batch(paths, outdir, cfg: dict | None = None, *, jobs: int | None = None,
              fit: bool = False, force: bool = False, plots: bool = False, report: bool = True,
              junit=None,
              scheduler: str | None = None, checks=None, pipeline=None,
              progress: bool = True, stream=None, tty: bool | None = None) -> BatchResult:
    """Run fuse (and fit) over every log found in paths; write the summary (and JUnit).

    Parameters
    ----------
    paths : list of str or Path
        Files, folders (recursive) and glob patterns (see :func:`.discovery.discover_logs`).
    outdir : str or Path
        Batch output folder: one sub-folder per log, summary.csv, summary.json.
    cfg : dict, optional
        Full config (``config.load_config``); None: the defaults.
    jobs : int, optional
        Worker processes (default: the usable cores).  Ignored with ``scheduler``.
    fit, force, plots, report : bool
        Also run ``fit``; redo logs whose outputs are current; let fuse draw PNGs; write each
        log's report.html with its interactive figures (``--no-report``: none).
    junit : path, optional
        Write JUnit XML there.
    scheduler : str, optional
        Dask scheduler address: run on that cluster instead of local processes.
    checks : config.Check (summary.Checks), optional
        Thresholds (default: from cfg's [check] section).
    pipeline : callable, optional
        Per-log function (default :func:`default_pipeline`); must be picklable.
    progress, stream, tty
        Progress reporting on stream (default stderr); tty None: ask the stream.

    Returns
    -------
    BatchResult
        exit_code: 0 / 1 / 3 (see :mod:`.summary`), or 130 / 143 when interrupted.
    """
    from ..config import resolve_config
    from ..errors import UsageError
    from ..io.formats import extension_list
    from .discovery import discover_logs

    cfg = resolve_config(cfg)           # a Config as it is; a dict or None: built here, once
    checks = checks if checks is not None else cfg.check
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise UsageError(f"output {outdir} exists and is not a folder; give a folder to -o")
    entries = discover_logs(paths, outdir=outdir)
    if not entries:
        raise UsageError("no logs found in " + ", ".join(map(str, paths)) +
                         f" (looked for {extension_list()}); check the paths")
    if jobs is not None and jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {jobs}")
    jobs = jobs or default_jobs()
    if junit:
        # check the JUnit destination before doing the work, not after
        jp = Path(junit)
        if jp.is_dir():
            raise UsageError(f"--junit {jp} is a folder; give a file name, e.g. {jp / 'junit.xml'}")
        blocker = next((a for a in jp.parents if a.exists() and not a.is_dir()), None)
        if blocker is not None:
            raise UsageError(f"--junit {jp}: {blocker} is a file, not a folder; choose another path")
    outdir.mkdir(parents=True, exist_ok=True)
    with OutdirLock(outdir):
        return _run_locked(entries, outdir, cfg, checks, jobs=jobs, fit=fit, force=force,
                           plots=plots, report=report, junit=junit, scheduler=scheduler, pipeline=pipeline,
                           progress=progress, stream=stream, tty=tty)


def _run_locked(entries, outdir, cfg, checks, *, jobs, fit, force, plots, junit, scheduler,
                pipeline, progress, stream, tty, report=True) -> BatchResult:
    import threading

    from .cache import config_key
    from .summary import make_row

    opts = {"fit": bool(fit), "plots": bool(plots), "format": "csv"}
    if not report:                   # the key of a batch with reports is the one it always had
        opts["report"] = False
    cfg_sha = config_key(cfg, opts)
    if report:                       # the reports' Bokeh, once, beside index.html
        from ..report.interactive import write_shared_js
        write_shared_js(outdir)

    outcomes: dict[str, dict] = {}
    prog = Progress(len(entries), stream=stream, tty=tty, enabled=progress)
    index = {str(outdir / e.name): e for e in entries}

    def on_outcome(task_or_entry, outcome):
        e = index[task_or_entry.final_dir] if isinstance(task_or_entry, LogTask) else task_or_entry
        outcomes[e.abs_path] = outcome
        prog.update(make_row(e, outcome, checks))

    tasks, current = _plan(entries, outdir, cfg, cfg_sha, fit=fit, plots=plots, force=force,
                           report=report)

    client = None
    if scheduler and tasks:          # fail fast, before any work, when the cluster is unusable
        from .dask_backend import connect
        client = connect(scheduler)

    in_main = threading.current_thread() is threading.main_thread()
    old_int = signal.getsignal(signal.SIGINT) if in_main else None
    old_term = signal.signal(signal.SIGTERM, _raise_interrupted) if in_main else None
    interrupted = None
    prog.start(skipped=sum(1 for _, o in current if o.get("cached")))
    try:
        for e, o in current:
            on_outcome(e, o)
        if tasks:
            if scheduler:
                from .dask_backend import run_dask
                run_dask(tasks, client, on_outcome, pipeline)
            else:
                run_local(tasks, jobs, on_outcome, pipeline)
    except KeyboardInterrupt:
        interrupted = "SIGINT"
    except BatchInterrupted as bi:
        interrupted = signal.Signals(bi.signum).name
    finally:
        if in_main:   # no second interruption while the summary is written
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        prog.close()
    try:
        rows, code = _write_summaries(outdir, entries, outcomes, checks, junit, interrupted)
    finally:
        if in_main:
            signal.signal(signal.SIGINT, old_int if old_int is not None else signal.default_int_handler)
            signal.signal(signal.SIGTERM, old_term if old_term is not None else signal.SIG_DFL)
    return BatchResult(rows=rows, exit_code=code, interrupted=interrupted, outdir=outdir)


def _plan(entries, outdir: Path, cfg, cfg_sha: str, *, fit, plots, force, report):
    """(the tasks to run, the (entry, outcome) of the logs not to run: skipped, unreadable,
    or current, from their manifest); the stale temporary folders of an interrupted run
    removed."""
    from .._version import __version__
    from .cache import is_current, sidecar_sha256

    tasks: list[LogTask] = []
    current: list = []
    for e in entries:
        final = outdir / e.name
        for d in stale_tmp_dirs(final):   # left by an interrupted or killed run
            remove_tree(d)
        if e.skip:                         # not a regular file: never opened (a FIFO hangs)
            current.append((e, {"status": "skipped", "duration_s": 0.0,
                                "error": f"skipped: {e.path} is {e.skip}; only regular log "
                                         f"files are read"}))
            continue
        try:
            sha = file_sha256(e.abs_path)
            side = sidecar_sha256(e.abs_path)
        except OSError as err:
            current.append((e, {"status": "error", "exit_code": 3, "duration_s": 0.0,
                                "error": f"cannot read {e.path}: {err.strerror}; check the file "
                                         f"and its permissions"}))
            continue
        m = None if force else is_current(final, input_sha256=sha, config_sha256=cfg_sha,
                                          version=__version__, sidecar=side)
        if m is not None and m.get("error"):
            current.append((e, {"status": "error", "exit_code": m["error"].get("exit_code", 3),
                                "error": m["error"].get("message"), "cached": True,
                                "duration_s": m.get("duration_s"), "input_sha256": sha}))
            continue
        if m is not None:
            current.append((e, {"status": "done", "result": m.get("result") or {},
                                "duration_s": m.get("duration_s"), "cached": True,
                                "input_sha256": sha}))
            continue
        tasks.append(LogTask(path=e.path, abs_path=e.abs_path, final_dir=str(final), cfg=cfg,
                             config_sha256=cfg_sha, input_sha256=sha, version=__version__,
                             fit=bool(fit), plots=bool(plots), sidecar_sha256=side,
                             report=bool(report)))
    return tasks, current


def _write_summaries(outdir: Path, entries, outcomes: dict, checks, junit, interrupted):
    """summary.csv/.json, index.html and the JUnit XML; (the rows, the batch's exit code)."""
    from .._version import __version__
    from .junit import write_junit
    from .summary import batch_exit_code, make_row, write_summary

    rows = [make_row(e, outcomes.get(e.abs_path), checks) for e in entries]
    code = batch_exit_code(rows)
    if interrupted:
        code = 128 + int(getattr(signal, interrupted))
    write_summary(outdir, rows, checks=checks, version=__version__, exit_code=code,
                  interrupted=interrupted)
    from ..report.html import write_index     # index.html beside summary.csv
    write_index(outdir, rows)
    if junit:
        write_junit(junit, rows, [e.rel for e in entries])
    return rows, code
