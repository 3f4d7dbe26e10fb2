#!/usr/bin/env python3
"""Are fuse's and fit's outputs byte-identical to a recorded baseline?  (A refactoring's check.)

    python benchmarks/identical.py record /tmp/base13     # run every case, keep outputs
    python benchmarks/identical.py check /tmp/base13      # run again into a temp folder, compare
    python benchmarks/identical.py record DIR --code /work/wt/base   # another checkout's code
    python benchmarks/identical.py check /tmp/base13 --only copter_short   # the cases named so

The cases (``cases()``):

* fuse with the config's defaults (paper+bias, smoothed) on every file in sample_logs/ that is
  not a truth table, and on three dev-set logs from ../shared/real_logs (one DataFlash, one
  tlog, one ULog; tests/conftest.py's places) when that folder exists;
* fuse with every model on every format's sample log (``MODEL_RUNS``: paper and paper+bias,
  each smoothed and causal, and loop3), ``--compare`` on the short log, paper+bias on the
  paper flight with the paper's config;
* fit (``--method mle``, its TOML and ``--json``) on every sample log with the default model
  (the bias state) and with ``filter.model = "paper"`` (none), and ``--method both`` once.

Each runs as ``python -m baroins_cli ...`` in a child process whose working folder is the
case's own output folder (``fit -o fit.toml`` is written there, so the paths it prints are the
same in every run); the code under test is ``--code DIR``'s package when given (put first on
PYTHONPATH), else whatever the venv resolves.  The logs are always this checkout's (their
paths appear in the outputs).  Compared byte for byte: fused.csv, covariance.csv, gains.csv,
calibrated.toml, compare.csv, fit.toml; summary.json and fit.json as JSON with the keys that
carry wall-clock time or the version (``VOLATILE``) dropped; and each case's exit code.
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
SAMPLES = ROOT / "sample_logs"


def _real_logs() -> Path:
    """$BAROINS_REAL_LOGS, <repo>/../shared/real_logs, or the developers' /work/shared/real_logs
    (tests/conftest.py's order)."""
    if os.environ.get("BAROINS_REAL_LOGS"):
        return Path(os.environ["BAROINS_REAL_LOGS"])
    for d in (ROOT.parent / "shared" / "real_logs", Path("/work/shared/real_logs")):
        if d.is_dir():
            return d
    return ROOT.parent / "shared" / "real_logs"


REAL = _real_logs()
DEV_LOGS = (
    "bin/ap_copter344rc1_pixhawk_nkf1_log0036.bin",
    "tlog/sitl_quadplane310dev_vtol.tlog",
    "ulg/px4_sitl_groundtruth_sample_logging_tagged.ulg",
    # the paths real hardware takes: rest (ZUPT, bridging), the safe side against a mocap
    # reference, and the baro-physics coefficients adopted (thrust and temperature; the
    # static-port terms)
    "realtruth/ap_bench_stationary_51.BIN",
    "realtruth/px4_mocap_min_snap_01.ulg",
    "bin/ap_copter33dev_2014_pxf_gpsflight_218.BIN",
    "bin/ap_copter367_chibios_dualbaro_log0041.bin",
)
#: one sample log per format: every model runs on each
FORMAT_LOGS = ("copter_short.bin", "copter_mavlink.tlog", "copter_px4.ulg",
               "copter_canonical.csv")
#: fuse's runs beyond the default (paper+bias smoothed) on each of FORMAT_LOGS
MODEL_RUNS = {
    "paper": ["--model", "paper"],
    "paper-causal": ["--model", "paper", "--no-smooth"],
    "paper+bias-causal": ["--model", "paper+bias", "--no-smooth"],
    "loop3": ["--model", "loop3"],
}
FILES = ("fused.csv", "covariance.csv", "gains.csv", "calibrated.toml", "summary.json",
         "compare.csv", "fit.toml", "fit.json")
JSON_FILES = ("summary.json", "fit.json")
VOLATILE = {"elapsed_s", "version", "created", "created_utc", "timestamp", "runtime_s",
            "wall_s", "elapsed", "baroins_version", "timing_s"}
# extra fuse runs: --compare, loop3 causal (the flag is ignored), the paper flight's model
EXTRA = {
    "copter_short.bin--compare": ("copter_short.bin", ["--compare"]),
    "copter_short.bin--loop3--no-smooth": ("copter_short.bin", ["--model", "loop3",
                                                                "--no-smooth"]),
    "paper_short.bin--paper+bias": ("paper_short.bin", ["--model", "paper+bias", "-c",
                                                        str(ROOT / "configs" / "paper.toml")]),
}
PAPER_MODEL_TOML = '[filter]\nmodel = "paper"\n'


def logs() -> list[Path]:
    out = sorted(p for p in SAMPLES.iterdir()
                 if p.suffix in {".bin", ".tlog", ".ulg", ".csv"} and ".truth." not in p.name)
    out += [REAL / rel for rel in DEV_LOGS if (REAL / rel).exists()]
    return out


def cases() -> list[tuple[str, list[str]]]:
    """(case name, the command line after ``python -m baroins_cli``) of every case; ``{out}``
    in a command line stands for the case's output folder."""
    out = [(log.name, ["fuse", str(log), "-o", "{out}", "--no-plots", "-q"]) for log in logs()]
    for name in FORMAT_LOGS:
        for tag, extra in MODEL_RUNS.items():
            out.append((f"{name}--{tag}", ["fuse", str(SAMPLES / name), "-o", "{out}",
                                           "--no-plots", "-q", *extra]))
    for name, (log, extra) in EXTRA.items():
        out.append((name, ["fuse", str(SAMPLES / log), "-o", "{out}", "--no-plots", "-q",
                           *extra]))
    for log in logs():
        if log.parent != SAMPLES:
            continue
        fit = ["fit", str(log), "-o", "fit.toml", "--json"]
        out.append((f"fit-{log.name}", fit))
        out.append((f"fit-{log.name}--paper", fit + ["-c", "paper_model.toml"]))
    out.append(("fit-copter_short.bin--both", ["fit", str(SAMPLES / "copter_short.bin"), "-o",
                                               "fit.toml", "--json", "--method", "both"]))
    names = [name for name, _ in out]
    assert len(set(names)) == len(names), "two cases write one folder"
    return out


def _env(code: Path | None) -> dict:
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(code)] + [p for p in [env.get("PYTHONPATH")]
                                                           if p])
    return env


def _run(name: str, argv: list[str], outdir: Path, code: Path | None) -> tuple[str, int, str]:
    outdir.mkdir(parents=True, exist_ok=True)
    if argv[0] == "fit":
        (outdir / "paper_model.toml").write_text(PAPER_MODEL_TOML)
    argv = [a.replace("{out}", str(outdir)) for a in argv]
    proc = subprocess.run([sys.executable, "-m", "baroins_cli", *argv], capture_output=True,
                          text=True, cwd=outdir, env=_env(code))
    if argv[0] == "fit":
        (outdir / "fit.json").write_text(proc.stdout)
    return name, proc.returncode, proc.stderr[-400:]


def _scrub(obj):
    if isinstance(obj, dict):
        return {k: _scrub(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_scrub(v) for v in obj]
    return obj


def _which_code(code: Path | None) -> str:
    out = subprocess.run([sys.executable, "-c", "import baroins_cli; print(baroins_cli.__file__)"],
                         capture_output=True, text=True, cwd=tempfile.gettempdir(),
                         env=_env(code))
    return out.stdout.strip()


def _run_all(dest: Path, jobs: int, code: Path | None, only: str | None = None) -> dict[str, int]:
    dest.mkdir(parents=True, exist_ok=True)
    print(f"code under test: {_which_code(code)}", file=sys.stderr)
    todo = [(name, argv, dest / name, code) for name, argv in cases()
            if only is None or only in name]
    with ThreadPoolExecutor(jobs) as pool:
        res = list(pool.map(lambda a: _run(*a), todo))
    codes = {}
    for name, rc, err in res:
        codes[name] = rc
        (dest / name / "exit_code.txt").write_text(f"{rc}\n")
        if rc:
            print(f"{name}: exit {rc}: {err.strip()}", file=sys.stderr)
    return codes


def compare(base: Path, new: Path, only: str | None = None) -> list[str]:
    diffs = []
    for d in sorted(p for p in base.iterdir() if p.is_dir() and (only is None or only in p.name)):
        for name in FILES + ("exit_code.txt",):
            a, b = d / name, new / d.name / name
            if not a.exists() and not b.exists():
                continue
            if a.exists() != b.exists():
                diffs.append(f"{d.name}/{name}: present in only one")
                continue
            if name in JSON_FILES:
                try:
                    same = _scrub(json.loads(a.read_text())) == _scrub(json.loads(b.read_text()))
                except ValueError:
                    same = a.read_bytes() == b.read_bytes()
            else:
                same = a.read_bytes() == b.read_bytes()
            if not same:
                diffs.append(f"{d.name}/{name}: differs")
    return diffs


def main(argv: list[str]) -> int:
    code = only = None
    if "--code" in argv:
        i = argv.index("--code")
        code = Path(argv[i + 1]).resolve()
        argv = argv[:i] + argv[i + 2:]
    if "--only" in argv:
        i = argv.index("--only")
        only = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    if len(argv) < 2 or argv[0] not in {"record", "check"}:
        print(__doc__)
        return 2
    base = Path(argv[1]).resolve()
    jobs = int(argv[2]) if len(argv) > 2 else 2
    if argv[0] == "record":
        _run_all(base, jobs, code)
        print(f"recorded {len([p for p in base.iterdir() if p.is_dir()])} runs in {base}")
        return 0
    with tempfile.TemporaryDirectory(prefix="identical-") as tmp:
        _run_all(Path(tmp), jobs, code, only)
        diffs = compare(base, Path(tmp), only)
    n = len([p for p in base.iterdir() if p.is_dir() and (only is None or only in p.name)])
    if diffs:
        print("\n".join(diffs))
        print(f"DIFFERENT: {len(diffs)} file(s) over {n} runs")
        return 1
    print(f"identical: {n} runs (fuse and fit), every output file")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
