"""Speed-up of ``baroins batch --jobs 2`` over ``--jobs 1`` on a batch of equal logs.

Generates N equal-length simulated logs (the simulator when available, else canonical CSV
flights from tests/test_batch_helpers), warms the worker forkserver up once, then times
complete batches (``run_batch(..., force=True)``) with 1 and 2 workers, alternating, best
of R repeats each.  Prints the ratio and writes a JSON record.

    python benchmarks/batch_speedup.py [--logs 12] [--duration 300] [--repeats 3]
                                       [--format bin|tlog|ulg|csv] [--json FILE]

The pipeline is the real ``run_fuse`` (``--pipeline csv`` selects the small test pipeline,
which is too light to show a speed-up: its cost is process overhead).  A control, a pure-CPU
loop in 2 processes vs 1, is measured right after and recorded: on a shared machine it tells
whether a second core was available at all.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]


def make_logs(folder: Path, n: int, duration_s: float, fmt: str) -> list[Path]:
    out = []
    if fmt != "csv":
        from baroins_cli.sim.simulator import simulate
        from baroins_cli.sim.writers import write_sim
        for i in range(n):
            p = folder / f"flight{i:03d}.{fmt}"
            write_sim(simulate("copter", duration_s=duration_s, seed=i), p)
            out.append(p)
        return out
    from test_batch_helpers import make_csv_log
    for i in range(n):
        out.append(make_csv_log(folder / f"flight{i:03d}.csv", seed=i, duration_s=duration_s,
                                imu_hz=100.0, baro_hz=20.0))
    return out


def _burn(n: int) -> float:
    t = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i
    return time.perf_counter() - t


def control_ratio(n: int = 4_000_000) -> float:
    """Speed-up of 2 processes over 1 on a pure-CPU Python loop, measured now: what the
    machine can give at this moment (about 2.0 when idle; less when others use the cores)."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as p:
        p.map(_burn, [1000])
        t = time.perf_counter()
        p.map(_burn, [n] * 4)
        w1 = time.perf_counter() - t
    with ctx.Pool(2) as p:
        p.map(_burn, [1000, 1000])
        t = time.perf_counter()
        p.map(_burn, [n] * 4)
        w2 = time.perf_counter() - t
    return w1 / w2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=12)
    ap.add_argument("--duration", type=float, default=300.0, help="flight length, s")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--format", default="bin", choices=["csv", "bin", "tlog", "ulg"])
    ap.add_argument("--pipeline", default="fuse", choices=["fuse", "csv"])
    ap.add_argument("--json", default=str(REPO / "benchmarks" / "batch_speedup.json"))
    a = ap.parse_args(argv)

    from baroins_cli.batch.runner import run_batch

    load_before = os.getloadavg()      # other work on the machine skews the ratio: recorded

    pipeline = None
    if a.pipeline == "csv":
        from test_batch_helpers import csv_pipeline as pipeline
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        logs = make_logs(td / "logs", a.logs, a.duration, a.format)
        bytes_total = sum(p.stat().st_size for p in logs)
        # warm-up: starts the forkserver (imports numpy/pandas/scipy once), JIT caches
        warm = run_batch([logs[0]], td / "warm", jobs=2, pipeline=pipeline, progress=False)
        assert warm.rows[0]["status"] == "ok", warm.rows[0]
        times = {1: [], 2: []}
        for rep in range(a.repeats):
            for jobs in ((1, 2) if rep % 2 == 0 else (2, 1)):
                t0 = time.perf_counter()
                res = run_batch([td / "logs"], td / f"out{jobs}", jobs=jobs, pipeline=pipeline,
                                force=True, progress=False)
                times[jobs].append(time.perf_counter() - t0)
                bad = [r for r in res.rows if r["status"] != "ok"]
                assert not bad, bad[:1]
                print(f"repeat {rep}: --jobs {jobs}: {times[jobs][-1]:.2f} s", flush=True)
    load_after = os.getloadavg()
    control = control_ratio()
    t1, t2 = min(times[1]), min(times[2])
    ratio = t1 / t2
    rec = {
        "benchmark": "batch_speedup", "logs": a.logs, "duration_s": a.duration,
        "format": a.format, "pipeline": a.pipeline, "bytes_total": bytes_total,
        "wall_s_jobs1": times[1], "wall_s_jobs2": times[2], "best_s_jobs1": t1,
        "best_s_jobs2": t2, "speedup_jobs2_over_jobs1": ratio,
        "control_pure_cpu_speedup_2_over_1": control,
        "cpu_count": os.cpu_count(), "loadavg_before": load_before, "loadavg_after": load_after, "python": platform.python_version(),
        "machine": platform.machine(), "when_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    Path(a.json).write_text(json.dumps(rec, indent=2) + "\n")
    print(f"speed-up --jobs 2 / --jobs 1: {ratio:.2f}x  ({t1:.2f} s -> {t2:.2f} s, {a.logs} logs "
          f"of {a.duration:g} s, {a.format}; load average {load_before[0]:.1f} before, "
          f"{load_after[0]:.1f} after on {os.cpu_count()} cores); written {a.json}")
    print(f"control: a pure-CPU loop in 2 processes vs 1 ran {control:.2f}x faster just after "
          f"(about 2.0 on an idle 2-core machine)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
