#!/usr/bin/env python3
"""baroins benchmarks: one command, peers measured side by side in one run, ratios printed.

    python benchmarks/run.py            # the hour-long 400 Hz log (generated once, ~85 MB)
    python benchmarks/run.py --quick    # a 10-minute log, fewer repeats (a smoke run)

Measured (whole process unless said otherwise).  Side by side: each round runs every peer
next to the runs of ours it is compared with (pymavlink's type filter beside three reads of
ours, pymavlink reading everything beside two fuse runs, one with plots, and two --help), so
a load swing on this shared 2-core machine hits both; a ratio is the median over the rounds
(--rounds, default 5) of the per-round ratios of medians.  CPU-time ratios are printed too.
  read      our DataFlash reader (needed types) vs pymavlink reading the same types
  filter    our filter + RTS smoother over the whole log (in process) vs FilterPy's
            predict/update + rts_smoother (on a subset, extrapolated) and statsmodels'
            KalmanSmoother on the same data
  fuse      `baroins fuse --no-plots` end to end vs pymavlink merely reading every message;
            peak memory (max RSS of the child); with plots too
  help      `baroins --help` vs pymavlink reading every message
Results go to benchmarks/results/latest.json (times, CPU times, every run, per-round
ratios).  This machine is shared and noisy: read ratios, not absolute times.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "benchmarks" / "data"
RESULTS = REPO / "benchmarks" / "results"
PY = sys.executable
if str(REPO) not in sys.path:       # run as a script: make `benchmarks` and the package importable
    sys.path.insert(0, str(REPO))
NEEDED = ["IMU", "BARO", "ATT", "GPS"]

TARGETS = {  # docs/benchmarks.md's goals, as ratios (peer time / our time)
    "read_vs_pymavlink_types": 20.0,
    "filter_vs_filterpy": 100.0,          # ours incl. the 400 Hz INS mechanisation
    "filter_only_vs_filterpy": 100.0,     # like for like: the INS given, KF + RTS only
    "fuse_vs_pymavlink_all": 4.0,
    "fuse_plots_vs_pymavlink_all": 2.0,
    "help_vs_pymavlink_all": 10.0,
}


def sh(code: str) -> dict:
    """Run python code in a fresh process; see :func:`cmd`."""
    return cmd([PY, "-c", code])


def cmd(args: list[str]) -> dict:
    """Run a command in a fresh process: wall seconds, CPU seconds (user + sys) and max RSS
    (kB) of that child, via /usr/bin/time."""
    t0 = time.perf_counter()
    r = subprocess.run(["/usr/bin/time", "-f", "%U %S %M", *args], cwd=REPO, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    u, s_, m = r.stderr.strip().splitlines()[-1].split()
    return {"wall": dt, "cpu": float(u) + float(s_), "rss_kb": int(m)}


def ensure_log(duration_s: int) -> Path:
    DATA.mkdir(parents=True, exist_ok=True)
    p = DATA / f"copter_{duration_s}s_400hz.bin"
    if not p.exists():
        print(f"generating {p.name} (once) ...", flush=True)
        subprocess.run([PY, "-m", "baroins_cli", "simulate", "-o", str(p), "--profile", "copter",
                        "--duration", str(duration_s), "--imu-rate", "400", "--baro-rate", "50",
                        "--seed", "7"], cwd=REPO, check=True)
    return p


PYMAVLINK_ALL = """
from pymavlink import DFReader
r = DFReader.DFReader_binary({p!r}, zero_time_base=False)
n = 0
while r.recv_msg() is not None:
    n += 1
"""

PYMAVLINK_TYPES = """
from pymavlink import DFReader
r = DFReader.DFReader_binary({p!r}, zero_time_base=False)
n = 0
while r.recv_match(type={types!r}) is not None:
    n += 1
"""

OURS_READ = """
from baroins_cli.io import read_log
from baroins_cli.io.common import ReadOptions
fs = read_log({p!r}, ReadOptions(kinds=("imu", "attitude", "baro", "ref")))  # IMU ATT BARO GPS
"""


def bench_filter(log: Path, quick: bool) -> dict:
    """In-process: our filter+smoother vs FilterPy (subset, extrapolated) and statsmodels."""
    from benchmarks.filter_peers import compare_filters  # noqa: WPS433

    return compare_filters(log, quick=quick)


#: side by side: the ratios (peer, ours) and the order each round runs the jobs in
PAIRS = {"read_vs_pymavlink_types": ("pymavlink_types", "ours_read"),
         "fuse_vs_pymavlink_all": ("pymavlink_all", "fuse_no_plots"),
         "fuse_plots_vs_pymavlink_all": ("pymavlink_all", "fuse_plots"),
         "help_vs_pymavlink_all": ("pymavlink_all", "help")}
ROUND_ORDER = ["pymavlink_types", "ours_read", "ours_read", "pymavlink_all", "fuse_no_plots",
               "fuse_plots", "help", "help", "fuse_no_plots", "ours_read"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10-minute log, fewer repeats")
    ap.add_argument("--out", default=str(RESULTS / "latest.json"))
    ap.add_argument("--rounds", type=int, default=None,
                    help="side-by-side rounds (default 5; 1 with --quick)")
    a = ap.parse_args(argv)
    dur = 600 if a.quick else 3600
    reps = a.rounds or (1 if a.quick else 5)
    log = ensure_log(dur)
    # byte-compile the package as an install does (pymavlink's .pyc came with its install;
    # with PYTHONDONTWRITEBYTECODE set, as on this VM, ours would be recompiled every process)
    subprocess.run([PY, "-m", "compileall", "-q", str(REPO / "baroins_cli")], check=True)
    size_mb = log.stat().st_size / 1e6
    res: dict = {"log": log.name, "log_mb": round(size_mb, 1), "duration_s": dur,
                 "machine": {"cpus": os.cpu_count(), "python": platform.python_version()}, "times_s": {}}
    res["loadavg_before"] = list(os.getloadavg())
    res["when_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    print(f"log {log.name}: {size_mb:.1f} MB; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores", flush=True)
    per_round = _side_by_side(log, reps, res)
    f = bench_filter(log, a.quick)
    res["filter"] = f
    print(f"  filter+smoother: ours {f['ours_s']:.3f} s with the INS at 400 Hz, "
          f"{f['ours_filter_only_s']:.3f} s KF + RTS only (first call {f['ours_first_call_s']:.2f} s); "
          f"FilterPy {f['filterpy_s']:.1f} s (extrapolated from {f['filterpy_subset_steps']} steps); "
          f"statsmodels {f['statsmodels_s']:.2f} s; same smoothed altitude to "
          f"{max(f['check_max_abs_diff_m'].values()):.1e} m", flush=True)
    ratios = _ratios(per_round, f, res["cpu_s"])
    res["ratios_per_round"] = {k: [round(x, 2) for x in v] for k, v in per_round.items()}
    res["ratios"] = {k: round(v, 2) for k, v in ratios.items()}
    res["loadavg_after"] = list(os.getloadavg())
    res["targets"] = TARGETS
    print("\nratio (peer / baroins)            measured   goal")
    for k, v in ratios.items():
        goal = TARGETS.get(k)
        flag = "" if goal is None else ("  ok" if v >= goal else "  BELOW GOAL")
        print(f"  {k:<32}{v:9.1f}x {'' if goal is None else f'{goal:5.0f}x'}{flag}")
    rss_fuse = res["peak_rss_mb"]["fuse_no_plots"]
    mem_ok = rss_fuse < 1500
    print(f"  peak memory of fuse --no-plots  {rss_fuse:7.0f} MB  (goal < 1500 MB){'  ok' if mem_ok else '  ABOVE GOAL'}")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2))
    print(f"  load average now {os.getloadavg()[0]:.1f}\nwritten {a.out}")
    return 0


def _side_by_side(log: Path, reps: int, res: dict) -> dict:
    """The peers and our commands, ``reps`` rounds of ROUND_ORDER: every round runs each peer
    next to the runs of ours it is compared with, so a load swing on this shared machine hits
    both; the ratios are per round (returned: name -> one per round), then the median over
    the rounds.  Into res: times_s, cpu_s, runs_s, peak_rss_mb."""
    bin_ = str(Path(PY).with_name("baroins")) if Path(PY).with_name("baroins").exists() else None
    base = [bin_] if bin_ else [PY, "-m", "baroins_cli"]
    out = DATA / "fuse_out"
    jobs = {
        "pymavlink_all": lambda: sh(PYMAVLINK_ALL.format(p=str(log))),
        "pymavlink_types": lambda: sh(PYMAVLINK_TYPES.format(p=str(log), types=NEEDED)),
        "ours_read": lambda: sh(OURS_READ.format(p=str(log))),
        "fuse_no_plots": lambda: cmd(base + ["fuse", str(log), "-o", str(out), "--no-plots"]),
        "fuse_plots": lambda: cmd(base + ["fuse", str(log), "-o", str(out)]),
        "help": lambda: cmd(base + ["--help"]),
    }
    runs: dict = {k: [] for k in jobs}
    per_round: dict = {k: [] for k in PAIRS}
    for rnd in range(reps):
        got: dict = {k: [] for k in jobs}
        for k in ROUND_ORDER:
            got[k].append(jobs[k]())
        for k, v in got.items():
            runs[k] += v
        for name, (peer, ours) in PAIRS.items():
            per_round[name].append(statistics.median(r["wall"] for r in got[peer]) /
                                   statistics.median(r["wall"] for r in got[ours]))
        print(f"  round {rnd + 1}/{reps}: " + ", ".join(
            f"{k} {statistics.median(r['wall'] for r in v):.2f} s" for k, v in got.items()) +
            f"; load {os.getloadavg()[0]:.1f}", flush=True)
    T = res["times_s"]
    for k, v in runs.items():
        T[k] = statistics.median(r["wall"] for r in v)
        res.setdefault("cpu_s", {})[k] = statistics.median(r["cpu"] for r in v)
        res.setdefault("runs_s", {})[k] = [round(r["wall"], 3) for r in v]
    rss_read = max(r["rss_kb"] for r in runs["ours_read"])
    rss_fuse = max(r["rss_kb"] for r in runs["fuse_no_plots"])
    rss_plots = max(r["rss_kb"] for r in runs["fuse_plots"])
    print(f"  pymavlink, every message        {T['pymavlink_all']:8.2f} s", flush=True)
    print(f"  pymavlink, {'/'.join(NEEDED)}        {T['pymavlink_types']:8.2f} s", flush=True)
    print(f"  baroins read, needed types      {T['ours_read']:8.2f} s", flush=True)
    print(f"  baroins fuse --no-plots         {T['fuse_no_plots']:8.2f} s  (peak {rss_fuse/1e3:.0f} MB)", flush=True)
    print(f"  baroins fuse (with plots)       {T['fuse_plots']:8.2f} s  (peak {rss_plots/1e3:.0f} MB)", flush=True)
    print(f"  baroins --help                  {T['help']:8.2f} s", flush=True)
    res["peak_rss_mb"] = {"read": rss_read / 1e3, "fuse_no_plots": rss_fuse / 1e3, "fuse_plots": rss_plots / 1e3}
    return per_round


def _ratios(per_round: dict, f: dict, cpu: dict) -> dict:
    """Peer / baroins: the side-by-side ones (median over the rounds), the filter's (wall,
    best of, CPU) and the CPU ones."""
    return {
        "read_vs_pymavlink_types": statistics.median(per_round["read_vs_pymavlink_types"]),
        "filter_vs_filterpy": f["filterpy_s"] / f["ours_s"],
        "filter_only_vs_filterpy": f["filterpy_s"] / f["ours_filter_only_s"],
        "filter_vs_filterpy_best_of": f["filterpy_best_s"] / f["ours_best_s"],
        "filter_only_vs_filterpy_best_of": f["filterpy_best_s"] / f["ours_filter_only_best_s"],
        "filter_vs_filterpy_cpu": f["cpu_s"]["filterpy"] / f["cpu_s"]["ours"],
        "filter_only_vs_filterpy_cpu": f["cpu_s"]["filterpy"] / f["cpu_s"]["ours_filter_only"],
        "filter_vs_statsmodels": f["statsmodels_s"] / f["ours_s"],
        "fuse_vs_pymavlink_all": statistics.median(per_round["fuse_vs_pymavlink_all"]),
        "fuse_plots_vs_pymavlink_all": statistics.median(per_round["fuse_plots_vs_pymavlink_all"]),
        "help_vs_pymavlink_all": statistics.median(per_round["help_vs_pymavlink_all"]),
        "read_vs_pymavlink_types_cpu": cpu["pymavlink_types"] / cpu["ours_read"],
        "fuse_vs_pymavlink_all_cpu": cpu["pymavlink_all"] / cpu["fuse_no_plots"],
    }


if __name__ == "__main__":
    sys.exit(main())
