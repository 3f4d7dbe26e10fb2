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


#: the whole check of a scheduler address (connect, then its handshake) takes at most this
HANDSHAKE_TIMEOUT_S = 5.0
#: a Dask handshake is a few hundred bytes: a "message" longer than this is something else
_MAX_HANDSHAKE_BYTES = 1 << 16


def parse_address(address: str) -> tuple[str, str, int]:
    """(scheme, host, port) of a scheduler address (``tcp://HOST:PORT``, or ``HOST:PORT``,
    Dask's default tcp); ``inproc://...`` as (``"inproc"``, the address, 0).  UsageError in
    one line for anything else (``garbage``, ``tls://`` which needs the cluster's
    certificates, another scheme)."""
    from ..io.names import display_text

    a = str(address).strip()
    shown = display_text(a[:80])
    scheme, sep, rest = a.partition("://")
    if not sep:
        scheme, rest = "tcp", a
    scheme = scheme.lower()
    if scheme == "inproc":
        return "inproc", a, 0
    if scheme in ("tls", "wss"):
        raise UsageError(f"--scheduler {shown}: {scheme}:// needs the cluster's certificates, "
                         f"which baroins batch does not take; give the scheduler's tcp:// "
                         f"address, or call baroins_cli.batch.run_batch from Python with a "
                         f"Client you configured")
    if scheme != "tcp":
        raise UsageError(f"--scheduler {shown}: unknown address scheme {scheme}://; give the "
                         f"Dask scheduler's address as tcp://HOST:PORT (e.g. "
                         f"tcp://127.0.0.1:8786)")
    host, colon, port = rest.rpartition(":")
    host = host.strip("[]")
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536 or \
            any(c in host for c in "/ @?#"):
        raise UsageError(f"--scheduler {shown} is not a scheduler address; give it as "
                         f"tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786, what 'dask scheduler' "
                         f"prints)")
    return "tcp", host, int(port)


def check_handshake(host: str, port: int, timeout_s: float = HANDSHAKE_TIMEOUT_S) -> None:
    """UsageError unless a Dask scheduler answers at host:port within timeout_s.

    A Dask comm starts with the server's handshake (distributed's comm module): an 8-byte
    length, then frames (their count and sizes, 8 bytes each) holding a msgpack map with
    ``compression``, ``python`` and ``pickle-protocol``.  An HTTP server or a silent listener
    sends nothing (the timeout), an SSH server its banner: neither is waited for beyond
    timeout_s (distributed's Client hung for minutes on them)."""
    import socket
    import struct
    import time

    from ..io.names import display_text

    where = f"{host}:{port}"
    deadline = time.monotonic() + timeout_s
    fix = (f"start one with 'dask scheduler' (and 'dask worker tcp://{where}'), or check the "
           f"address")
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except socket.timeout:
        raise UsageError(f"cannot reach the Dask scheduler at tcp://{where} (no answer within "
                         f"{timeout_s:g} s); {fix}") from None
    except OSError as e:
        raise UsageError(f"cannot reach the Dask scheduler at tcp://{where} "
                         f"({e.strerror or type(e).__name__}); {fix}") from None

    def read(n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise socket.timeout
            sock.settimeout(left)
            chunk = sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("closed")
            buf += chunk
        return buf

    got = b""
    why = None
    with sock:
        try:
            got = read(8)
            (n,) = struct.unpack("<Q", got)
            if not 16 <= n <= _MAX_HANDSHAKE_BYTES:
                raise ValueError
            body = read(n)
            got += body
            (nframes,) = struct.unpack("<Q", body[:8])
            if not 1 <= nframes <= 16 or b"pickle-protocol" not in body:
                raise ValueError
        except socket.timeout:
            why = "timeout"
        except (ValueError, struct.error, ConnectionError, OSError):
            why = "other"
            if got and len(got) < 40:          # what it said, for the message (a banner)
                try:
                    sock.settimeout(0.2)
                    got += sock.recv(40 - len(got))
                except OSError:
                    pass
    if why == "timeout":
        said = f"; it sent {display_text(got[:40].decode('latin-1'))!r}" if got else ""
        raise UsageError(f"tcp://{where} is not a Dask scheduler: no Dask handshake within "
                         f"{timeout_s:g} s{said}; give the address 'dask scheduler' prints "
                         f"(default port 8786)")
    if why is not None:
        said = display_text(got[:40].decode("latin-1").strip()) if got else \
            "nothing, then closed"
        raise UsageError(f"tcp://{where} is not a Dask scheduler (it answered {said!r}); give "
                         f"the address 'dask scheduler' prints (default port 8786)")


def connect(address: str, timeout_s: float = HANDSHAKE_TIMEOUT_S):
    """A distributed.Client for the scheduler at address; UsageError, in one line and within
    about 2 x timeout_s, when the address is no scheduler's (:func:`parse_address`,
    :func:`check_handshake`) or the client cannot connect."""
    from ..io.names import display_text

    Client, _ = _import_distributed()
    scheme, host, port = parse_address(address)
    if scheme == "inproc":          # a scheduler in this very process (Python, a LocalCluster)
        try:
            from distributed.comm.inproc import global_manager
        except ImportError:
            global_manager = None
        try:
            here = global_manager is not None and \
                global_manager.get_listener_for(host.partition("://")[2]) is not None
        except (ValueError, TypeError):       # another process's (or a malformed) address
            here = False
        if not here:
            raise UsageError(f"--scheduler {display_text(address[:80])}: an inproc:// "
                             f"address names a scheduler inside one Python process, and there "
                             f"is none here; give the scheduler's tcp://HOST:PORT")
    else:
        check_handshake(host, port, timeout_s)
        address = f"tcp://{host}:{port}" if ":" not in host else f"tcp://[{host}]:{port}"
    try:
        return Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except Exception as e:  # noqa: BLE001 - distributed raises many kinds; one line for all
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UsageError(f"cannot connect to the Dask scheduler at {display_text(address)} "
                         f"({display_text(msg[:120])}); start one with 'dask scheduler' and "
                         f"'dask worker {display_text(address)}', or check the address") from None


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
