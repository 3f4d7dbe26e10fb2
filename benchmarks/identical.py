#!/usr/bin/env python3
"""Are fuse's outputs byte-identical to a recorded baseline?  (A refactoring's check.)

    python benchmarks/identical.py record /tmp/base13     # run fuse on every log, keep outputs
    python benchmarks/identical.py check /tmp/base13      # run again into a temp folder, compare

The logs: every file in sample_logs/ that is not a truth table, and three dev-set logs from
../shared/real_logs (one DataFlash, one tlog, one ULog), when that folder exists.  Each is
fused with `python -m baroins_cli fuse LOG -o DIR --no-plots` in a child process, and the
short sample log also with the other models and --compare (EXTRA) (the code
under test is whatever PYTHONPATH / the venv resolves).  Compared byte for byte: fused.csv,
covariance.csv, gains.csv, calibrated.toml and summary.json; in summary.json only keys that
carry wall-clock time or the version (see VOLATILE) are dropped before comparing.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REAL = Path(os.environ.get("BAROINS_REAL_LOGS", ROOT.parent / "shared" / "real_logs"))
DEV_LOGS = (
    "bin/ap_copter344rc1_pixhawk_nkf1_log0036.bin",
    "tlog/sitl_quadplane310dev_vtol.tlog",
    "ulg/px4_sitl_groundtruth_sample_logging_tagged.ulg",
)
FILES = ("fused.csv", "covariance.csv", "gains.csv", "calibrated.toml", "summary.json",
         "compare.csv")
VOLATILE = {"elapsed_s", "version", "created", "created_utc", "timestamp", "runtime_s",
            "wall_s", "elapsed", "baroins_version", "timing_s"}
# extra runs on the short sample log: the other models, no smoothing, and --compare
EXTRA = {
    "copter_short.bin--compare": ("copter_short.bin", ["--compare"]),
    "copter_short.bin--loop3": ("copter_short.bin", ["--model", "loop3", "--no-smooth"]),
    "paper_short.bin--paper+bias": ("paper_short.bin", ["--model", "paper+bias", "-c",
                                                        str(ROOT / "configs" / "paper.toml")]),
}


def logs() -> list[Path]:
    out = sorted(p for p in (ROOT / "sample_logs").iterdir()
                 if p.suffix in {".bin", ".tlog", ".ulg", ".csv"} and ".truth." not in p.name)
    out += [REAL / rel for rel in DEV_LOGS if (REAL / rel).exists()]
    return out


def _fuse(name: str, log: Path, extra: list[str], outdir: Path) -> tuple[str, int, str]:
    proc = subprocess.run([sys.executable, "-m", "baroins_cli", "fuse", str(log), "-o", str(outdir),
                           "--no-plots", "-q", *extra], capture_output=True, text=True)
    return name, proc.returncode, proc.stderr[-400:]


def _scrub(obj):
    if isinstance(obj, dict):
        return {k: _scrub(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_scrub(v) for v in obj]
    return obj


def _run_all(dest: Path, jobs: int) -> dict[str, int]:
    dest.mkdir(parents=True, exist_ok=True)
    todo = [(log.name, log, [], dest / log.name) for log in logs()]
    todo += [(name, ROOT / "sample_logs" / log, extra, dest / name)
             for name, (log, extra) in EXTRA.items()]
    with ThreadPoolExecutor(jobs) as pool:
        res = list(pool.map(lambda a: _fuse(*a), todo))
    codes = {}
    for name, rc, err in res:
        codes[name] = rc
        (dest / name).mkdir(exist_ok=True)
        (dest / name / "exit_code.txt").write_text(f"{rc}\n")
        if rc:
            print(f"{name}: exit {rc}: {err.strip()}", file=sys.stderr)
    return codes


def compare(base: Path, new: Path) -> list[str]:
    diffs = []
    for d in sorted(p for p in base.iterdir() if p.is_dir()):
        for name in FILES + ("exit_code.txt",):
            a, b = d / name, new / d.name / name
            if not a.exists() and not b.exists():
                continue
            if a.exists() != b.exists():
                diffs.append(f"{d.name}/{name}: present in only one")
                continue
            if name == "summary.json":
                same = _scrub(json.loads(a.read_text())) == _scrub(json.loads(b.read_text()))
            else:
                same = a.read_bytes() == b.read_bytes()
            if not same:
                diffs.append(f"{d.name}/{name}: differs")
    return diffs


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] not in {"record", "check"}:
        print(__doc__)
        return 2
    base = Path(argv[1])
    jobs = int(argv[2]) if len(argv) > 2 else 2
    if argv[0] == "record":
        _run_all(base, jobs)
        print(f"recorded {len(list(base.iterdir()))} runs in {base}")
        return 0
    with tempfile.TemporaryDirectory(prefix="identical-") as tmp:
        _run_all(Path(tmp), jobs)
        diffs = compare(base, Path(tmp))
    n = len([p for p in base.iterdir() if p.is_dir()])
    if diffs:
        print("\n".join(diffs))
        print(f"DIFFERENT: {len(diffs)} file(s) over {n} logs")
        return 1
    print(f"identical: {n} logs x {len(FILES)} files")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
