#!/usr/bin/env python3
"""`baroins fuse --no-plots` of this checkout against another version's code, side by side.

    python benchmarks/versus.py --against /work/wt/old [--against DIR ...] [--rounds 5]
    git worktree add --detach /tmp/old c9fc6de     # a version to compare with, e.g.

"Speed not worse" is a claim about two versions, and make bench compares this checkout with
its peers only: on this shared machine a ratio moves by 20 % from one hour to the next
(docs/benchmarks.md).  Here each round runs every version once on the same log, in turn
(the order rotates each round), each in a fresh process with its code first on PYTHONPATH
(``python -m baroins_cli``: the venv's packages, the version's own package), after one
untimed run each (numba's cache of that checkout).  Printed: per version the wall-clock and
CPU (user + sys) medians and each round's times, and the ratio of the others' medians to
this checkout's (above 1: this checkout is faster).  The log is make bench's hour-long 400 Hz
log (benchmarks/run.py makes it once).  Results in benchmarks/results/versus.json.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.run import RESULTS, ensure_log  # noqa: E402


def fuse_once(code: Path, log: Path, out: Path) -> dict:
    """One `fuse --no-plots` of ``log`` with ``code``'s package: wall and CPU seconds, max RSS
    (kB) of the child (/usr/bin/time, as make bench measures)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(code), os.environ.get("PYTHONPATH", "")) if p)}
    t0 = time.perf_counter()
    r = subprocess.run(["/usr/bin/time", "-f", "%U %S %M", sys.executable, "-m", "baroins_cli",
                        "fuse", str(log), "-o", str(out), "--no-plots", "-q"], cwd=code,
                       env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       text=True)
    wall = time.perf_counter() - t0
    u, s_, m = r.stderr.strip().splitlines()[-1].split()
    return {"wall": wall, "cpu": float(u) + float(s_), "rss_kb": int(m)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", action="append", required=True, metavar="DIR",
                    help="another checkout (its baroins_cli/ is the code run)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--duration", type=int, default=3600, help="the log's length, s")
    a = ap.parse_args(argv)
    codes = [REPO] + [Path(d).resolve() for d in a.against]
    for c in codes:
        if not (c / "baroins_cli" / "__init__.py").is_file():
            ap.error(f"{c} holds no baroins_cli/ package; give a checkout of baroins")
    log = ensure_log(a.duration)
    runs = {str(c): [] for c in codes}
    with tempfile.TemporaryDirectory(prefix="baroins-versus-") as tmp:
        for i, c in enumerate(codes):                     # numba's cache of each checkout
            fuse_once(c, log, Path(tmp) / f"warm{i}")
        for r in range(a.rounds):
            order = codes[r % len(codes):] + codes[:r % len(codes)]
            for c in order:
                out = Path(tmp) / f"r{r}_{codes.index(c)}"
                runs[str(c)].append(fuse_once(c, log, out))
            print(f"round {r + 1}: " + "  ".join(
                f"{Path(k).name} {v[-1]['wall']:.2f} s" for k, v in runs.items()), flush=True)
    med = {k: {"wall_s": statistics.median(x["wall"] for x in v),
               "cpu_s": statistics.median(x["cpu"] for x in v),
               "rss_mb": max(x["rss_kb"] for x in v) / 1024} for k, v in runs.items()}
    here = med[str(REPO)]
    print(f"\nfuse --no-plots, {log.name}, {a.rounds} rounds (medians; ratio: its time / this "
          "checkout's)")
    for k, m in med.items():
        tag = "this checkout" if k == str(REPO) else k
        print(f"  {tag:40s} wall {m['wall_s']:.2f} s ({m['wall_s'] / here['wall_s']:.2f}x)  "
              f"CPU {m['cpu_s']:.2f} s ({m['cpu_s'] / here['cpu_s']:.2f}x)  "
              f"peak {m['rss_mb']:.0f} MB")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "versus.json").write_text(json.dumps(
        {"log": log.name, "rounds": a.rounds, "medians": med, "runs": runs,
         "loadavg": os.getloadavg()}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
