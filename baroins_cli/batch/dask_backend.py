"""Running a batch on a Dask distributed cluster (``--scheduler ADDRESS``).

The same :func:`~.task.execute_task` runs on the Dask workers, so outputs and summary are
identical to a local run.  The workers must see the logs and OUTDIR under the same paths
(a shared filesystem, or one machine) and have baroins installed (``pip install
'baroins_cli[dask]'``).  Dask is imported only here, only when ``--scheduler`` is given.

A Dask worker that dies is restarted by its nanny and the scheduler retries the task a few
times (``distributed.scheduler.allowed-failures``); a log that keeps killing workers ends
as ``KilledWorker`` and is reported as that log's error, like a crash in the local pool.
"""
from __future__ import annotations

import uuid
from typing import Callable

from ..errors import UsageError


def _import_distributed():
    try:
        import distributed  # noqa: F401
        from distributed import Client, as_completed
    except ImportError:
        raise UsageError("--scheduler needs Dask distributed, which is not installed; install "
                         "it with: pip install 'baroins_cli[dask]'") from None
    return Client, as_completed


def connect(address: str, timeout_s: float = 5.0):
    """A distributed.Client for the scheduler at address; UsageError when unreachable."""
    Client, _ = _import_distributed()
    try:
        return Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UsageError(f"cannot reach the Dask scheduler at {address} ({msg}); start one "
                         f"with 'dask scheduler' and 'dask worker {address}', or check the "
                         f"address") from None


def run_dask(tasks, client, on_outcome: Callable, pipeline=None) -> None:
    """Run tasks on the cluster of ``client`` (from :func:`connect`, closed here);
    ``on_outcome(task, outcome)`` as each finishes."""
    from pathlib import Path

    from .cache import remove_tree, stale_tmp_dirs
    from .task import death_message, execute_task

    _, as_completed = _import_distributed()
    run_id = uuid.uuid4().hex[:8]
    futs = {}
    try:
        for i, t in enumerate(tasks):
            f = client.submit(execute_task, t, pipeline, key=f"baroins-batch-{run_id}-{i}",
                              pure=False)
            futs[f] = t
        for f in as_completed(list(futs), loop=client.loop):
            t = futs[f]
            try:
                out = f.result()
            except Exception as e:  # KilledWorker, lost worker, deserialisation...
                name = type(e).__name__
                if name == "KilledWorker":
                    msg = death_message(None).replace("exited with code None",
                                                       "died repeatedly (Dask KilledWorker)")
                else:
                    msg = f"Dask could not run this log ({name}: {str(e).splitlines()[0] if str(e) else ''})"
                for d in stale_tmp_dirs(Path(t.final_dir)):
                    remove_tree(d)
                out = {"status": "error", "exit_code": 3, "error": msg, "duration_s": None,
                       "input_sha256": t.input_sha256}
            on_outcome(t, out)
            # forget the result on the cluster: a later worker death must not recompute it
            f.release()
    except BaseException:
        client.cancel(list(futs), force=True)
        raise
    finally:
        client.close()
