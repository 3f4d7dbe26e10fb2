"""The fuzz run of docs/benchmarks.md and docs/robustness.md: seeded mutants of every format
through ``inspect`` and ``fuse --no-plots`` (in-process, in parallel workers).

    python benchmarks/fuzz.py                      # 1000 byte + 1000 poison mutants per format
    python benchmarks/fuzz.py -n 200 --seed 3 --jobs 2 --json fuzz.json
    python benchmarks/fuzz.py -n 50 --mode poison  # the poisoned samples only

Poisoned samples (``--mode poison``, docs/robustness.md): the sample logs' own simulations
(sim/samples.py) written again with one value of one column (every numeric column of the
IMU, attitude, baro and reference streams, their times included) replaced by a seeded
poison (0, negated, x10, +3/+10/-100 IQR, +-1e6, 1e30, NaN, +-inf; for a time +-0.5 s,
+-100 s, x1000, 1e12 s, 0, the next sample's), with the truth beside it.  Counted:
tracebacks, hangs, exit codes outside {0, 3}, and exit-0 fuses whose fused RMS against truth
moves more than 5 % from the clean log's (fuzzing.RMS_TOLERANCE); also reported: how many
the writer could not write (a NaN time in an integer clock) and how many fuse refused.

Mutants (tests/fuzzing.py): byte mutations (truncation, flipped bits, inserted, deleted or
junk bytes) of the sample logs; for ULog a third are structural (renamed fields, changed
types, dropped or cut definitions, dropped subscriptions, renamed topics, swapped fields).
Counted: tracebacks, exit codes outside {0, 3}, error output not one line, hangs (a run over
60 s of CPU time, or 600 s of wall clock), memory (the workers' peak RSS over 2 GB), exit-0 fuses with non-finite or impossible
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
HANG_S = 60            # CPU seconds of one mutant (its process's own time, not the machine's load)
HANG_WALL_S = 600      # and a wall-clock bound for a run blocked without using the CPU
MAX_RSS_MB = 2048

_DATA: dict = {}
_SIMS: dict = {}          # format -> (SimResult of its sample log, clean fused RMS)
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
    signal.signal(signal.SIGPROF, _alarm)


def _ensure_sim(fmt: str) -> None:
    """The format's sample simulation and its clean fused RMS, once per worker."""
    from fuzzing import clean_poison_rms, poison_sim

    if fmt not in _SIMS:
        sim = poison_sim(fmt)
        _SIMS[fmt] = (sim, clean_poison_rms(sim, fmt, _WORK))


def _poison(fmt: str, seed: int, index: int) -> dict:
    from fuzzing import poison_one

    sim, rms = _SIMS[fmt]
    return poison_one(sim, fmt, seed, index, _WORK, rms)


def _task(fmt: str, seed: int, index: int, mode: str = "bytes") -> dict:
    import resource

    from fuzzing import fuzz_one

    t0, c0 = time.perf_counter(), time.process_time()
    if mode == "poison":
        _ensure_sim(fmt)                # the clean run, outside the mutant's time limit
    signal.setitimer(signal.ITIMER_PROF, HANG_S)     # CPU time: a loaded machine is no hang
    signal.alarm(HANG_WALL_S)
    try:
        res = (_poison(fmt, seed, index) if mode == "poison" else
               fuzz_one(_DATA[fmt], fmt, seed, index, _WORK))
        res.setdefault("mode", mode)
    except Hang:
        res = {"fmt": fmt, "index": index, "mode": mode, "hang": True,
               "problems": [f"hang: over {HANG_S} s of CPU or {HANG_WALL_S} s of wall clock"]}
    except Exception as e:  # noqa: BLE001 - the harness itself must report, not die
        res = {"fmt": fmt, "index": index, "mode": mode,
               "problems": [f"harness: {type(e).__name__}: {e}"]}
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.alarm(0)
    res["wall_s"] = time.perf_counter() - t0
    res["cpu_s"] = time.process_time() - c0
    res["maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", "--per-format", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=14)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--formats", default=",".join(LOGS))
    ap.add_argument("--json", default=None, help="write every result here (and, as they "
                    "come, one JSON line each into FILE.partial.jsonl)")
    ap.add_argument("--mode", default="bytes,poison",
                    help="bytes (byte mutations of the sample logs), poison (one sample "
                         "poisoned in a log) or both, comma-separated")
    a = ap.parse_args(argv)
    fmts = [f.strip() for f in a.formats.split(",") if f.strip()]
    modes = [m.strip() for m in a.mode.split(",") if m.strip()]
    tasks = [(f, a.seed, i, m) for m in modes for i in range(a.per_format) for f in fmts]
    t0 = time.perf_counter()
    results = []
    import multiprocessing as mp

    # every result as it comes, one JSON line each (a run stopped early keeps its counts)
    partial = open(a.json + ".partial.jsonl", "w") if a.json else None
    with ProcessPoolExecutor(a.jobs, mp_context=mp.get_context("spawn"), initializer=_init) as ex:
        futs = [ex.submit(_task, *t) for t in tasks]
        for k, fu in enumerate(as_completed(futs), 1):
            r = fu.result()
            results.append(r)
            if partial:
                partial.write(json.dumps(r, default=str) + "\n")
                partial.flush()
            if r["problems"]:
                plan = r.get("plan")
                what = (f" [{plan['kind']}.{plan['col']}[{plan['i']}] {plan['label']}]"
                        if plan else "")
                print(f"  {r['mode']} {r['fmt']}#{r['index']}{what}: "
                      + "; ".join(r["problems"])[:300], flush=True)
            if k % 200 == 0:
                print(f"{k}/{len(tasks)} runs, {time.perf_counter() - t0:.0f} s", flush=True)
    wall = time.perf_counter() - t0
    if partial:
        partial.close()
    bad = _report_poison([r for r in results if r.get("mode") == "poison"], fmts)
    results_b = [r for r in results if r.get("mode") != "poison"]
    if not results_b:
        if a.json:
            Path(a.json).write_text(json.dumps(results, indent=1, default=str))
        print(f"{len(results)} runs, {wall:.0f} s on {a.jobs} workers")
        return 1 if bad else 0
    results_all, results = results, results_b
    by = Counter()
    for r in results:
        for p in r["problems"]:
            kind = ("traceback" if "traceback" in p else "hang" if p.startswith("hang") else
                    "exit" if ": exit " in p else "lines" if "Error: lines" in p else
                    "alt" if p.startswith("fuse: ") else "other")
            by[(r["fmt"], kind)] += 1
    rss = max(r.get("maxrss_mb", 0.0) for r in results)
    slowest = max(results, key=lambda r: r.get("cpu_s", 0.0))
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
          f"{slowest.get('cpu_s', 0):.1f} s of CPU ({slowest['fmt']}#{slowest['index']}; limit "
          f"{HANG_S} s)")
    if a.json:
        Path(a.json).write_text(json.dumps(results_all, indent=1, default=str))
    bad += sum(by.values()) + (rss > MAX_RSS_MB)
    return 1 if bad else 0


def _report_poison(results: list, fmts: list) -> int:
    """The table of the poisoned-sample runs; the number of must-show failures."""
    if not results:
        return 0
    print(f"\npoisoned samples: {len(results)} mutants")
    print(f"{'format':<10}{'mutants':>8}{'written':>8}{'fuse ok':>8}{'exit 3':>7}{'traceb.':>8}"
          f"{'hangs':>6}{'rms>5%':>7}{'other':>6}{'worst rms':>10}")
    bad = 0
    for f in fmts:
        rs = [r for r in results if r["fmt"] == f]
        if not rs:
            continue
        tb = sum(any("traceback" in p or p.startswith("harness") for p in r["problems"])
                 for r in rs)
        hang = sum(bool(r.get("hang")) for r in rs)
        rms = sum(any("RMS vs truth" in p for p in r["problems"]) for r in rs)
        other = sum(bool(r["problems"]) for r in rs) - tb - hang - rms
        ratios = [r["rms_ratio"] for r in rs if r.get("rms_ratio") is not None]
        worst = max(ratios, key=lambda x: abs(x - 1.0)) if ratios else float("nan")
        print(f"{f:<10}{len(rs):>8}{sum(not r.get('unwritable') for r in rs):>8}"
              f"{sum(r.get('fuse_exit') == 0 for r in rs):>8}"
              f"{sum(r.get('fuse_exit') == 3 for r in rs):>7}{tb:>8}{hang:>6}{rms:>7}"
              f"{other:>6}{100 * (worst - 1):>+9.1f}%")
        bad += tb + hang + rms + other
    refused = Counter((r["fmt"], r["plan"]["kind"] + "." + r["plan"]["col"])
                      for r in results if r.get("refused"))
    if refused:
        print("refused (exit 3) by stream.column: "
              + ", ".join(f"{f} {c} {n}" for (f, c), n in sorted(refused.items())))
    return bad


if __name__ == "__main__":
    sys.exit(main())
