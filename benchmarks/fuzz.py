"""The fuzz run of docs/benchmarks.md: seeded mutants of every format through ``inspect``
and ``fuse --no-plots`` (in-process, in parallel workers).

    python benchmarks/fuzz.py                      # 1000 mutants per format, seed 14
    python benchmarks/fuzz.py -n 200 --seed 3 --jobs 2 --json fuzz.json

Mutants (tests/fuzzing.py): byte mutations (truncation, flipped bits, inserted, deleted or
junk bytes) of the sample logs; for ULog a third are structural (renamed fields, changed
types, dropped or cut definitions, dropped subscriptions, renamed topics, swapped fields).
Counted: tracebacks, exit codes outside {0, 3}, error output not one line, hangs (a run over
60 s), memory (the workers' peak RSS over 2 GB), exit-0 fuses with non-finite or impossible
alt_fused_m (outside -500 .. 12000 m, or more than 5 sigma of the baro from the baro for more
than 10 s), and logs inspect calls usable that fuse then refuses.  Exit 1 when any must-show
count is not 0.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_logs"
LOGS = {"dataflash": "copter_short.bin", "tlog": "copter_mavlink.tlog", "ulog": "copter_px4.ulg",
        "csv": "copter_canonical.csv"}
HANG_S = 60
MAX_RSS_MB = 2048

_DATA: dict = {}
_WORK = None


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang()


def _init():
    global _WORK
    sys.path.insert(0, str(REPO / "tests"))
    sys.path.insert(0, str(REPO))
    os.environ.setdefault("MPLBACKEND", "Agg")
    for fmt, name in LOGS.items():
        _DATA[fmt] = (SAMPLES / name).read_bytes()
    _WORK = tempfile.mkdtemp(prefix="baroins-fuzz-")
    signal.signal(signal.SIGALRM, _alarm)


def _task(fmt: str, seed: int, index: int) -> dict:
    import resource

    from fuzzing import fuzz_one

    t0 = time.perf_counter()
    signal.alarm(HANG_S)
    try:
        res = fuzz_one(_DATA[fmt], fmt, seed, index, _WORK)
    except Hang:
        res = {"fmt": fmt, "index": index, "problems": [f"hang: over {HANG_S} s"], "hang": True}
    except Exception as e:  # noqa: BLE001 - the harness itself must report, not die
        res = {"fmt": fmt, "index": index, "problems": [f"harness: {type(e).__name__}: {e}"]}
    finally:
        signal.alarm(0)
    res["wall_s"] = time.perf_counter() - t0
    res["maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", "--per-format", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=14)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--formats", default=",".join(LOGS))
    ap.add_argument("--json", default=None, help="write every result here")
    a = ap.parse_args(argv)
    fmts = [f.strip() for f in a.formats.split(",") if f.strip()]
    tasks = [(f, a.seed, i) for i in range(a.per_format) for f in fmts]
    t0 = time.perf_counter()
    results = []
    import multiprocessing as mp

    with ProcessPoolExecutor(a.jobs, mp_context=mp.get_context("spawn"), initializer=_init) as ex:
        futs = [ex.submit(_task, *t) for t in tasks]
        for k, fu in enumerate(as_completed(futs), 1):
            r = fu.result()
            results.append(r)
            if r["problems"]:
                print(f"  {r['fmt']}#{r['index']}: " + "; ".join(r["problems"])[:300], flush=True)
            if k % 200 == 0:
                print(f"{k}/{len(tasks)} runs, {time.perf_counter() - t0:.0f} s", flush=True)
    wall = time.perf_counter() - t0
    by = Counter()
    for r in results:
        for p in r["problems"]:
            kind = ("traceback" if "traceback" in p else "hang" if p.startswith("hang") else
                    "exit" if ": exit " in p else "lines" if "Error: lines" in p else
                    "alt" if p.startswith("fuse: ") else "other")
            by[(r["fmt"], kind)] += 1
    rss = max(r.get("maxrss_mb", 0.0) for r in results)
    slowest = max(results, key=lambda r: r.get("wall_s", 0.0))
    print(f"\n{len(results)} mutants ({a.per_format} per format: {', '.join(fmts)}), seed "
          f"{a.seed}, {wall:.0f} s on {a.jobs} workers")
    print(f"{'format':<10}{'mutants':>8}{'fuse ok':>9}{'exit 3':>8}{'traceb.':>9}{'hangs':>7}"
          f"{'bad alt':>9}{'other':>7}{'disagree':>10}")
    for f in fmts:
        rs = [r for r in results if r["fmt"] == f]
        print(f"{f:<10}{len(rs):>8}{sum(r.get('fuse_exit') == 0 for r in rs):>9}"
              f"{sum(r.get('fuse_exit') == 3 for r in rs):>8}{by[(f, 'traceback')]:>9}"
              f"{by[(f, 'hang')]:>7}{by[(f, 'alt')]:>9}"
              f"{by[(f, 'exit')] + by[(f, 'lines')] + by[(f, 'other')]:>7}"
              f"{sum(bool(r.get('disagree')) for r in rs):>10}")
    gaps = Counter(r["fmt"] for r in results if r.get("reader_gaps"))
    if gaps:
        print("exit 3 through the readers' catch-all (a damaged case to handle in the reader; "
              "not a traceback): " + ", ".join(f"{f} {n}" for f, n in gaps.items()))
    print(f"peak worker RSS {rss:.0f} MB (limit {MAX_RSS_MB}); slowest mutant "
          f"{slowest.get('wall_s', 0):.1f} s ({slowest['fmt']}#{slowest['index']}; limit {HANG_S} s)")
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1))
    bad = sum(by.values()) + (rss > MAX_RSS_MB)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
