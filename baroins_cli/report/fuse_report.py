"""Writing fuse's outputs: fused.csv|parquet, covariance, gains, summary.json, plots.

Everything is written into a hidden staging folder inside OUTDIR and renamed into place only
when all files are complete (summary.json last), so a failed run never leaves half files nor
a summary that points at missing ones.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import UsageError

FORMATS = ("csv", "parquet")


def check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise UsageError(f"--format {fmt!r} is not supported; use csv or parquet")
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
            import pyarrow.parquet  # noqa: F401
        except ImportError:
            raise UsageError("--format parquet needs pyarrow, which is not installed; "
                             "pip install 'baroins_cli[parquet]' or use --format csv") from None


def _write_parquet(cols: dict, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    def arrow(v):
        v = np.asarray(v)
        if v.dtype.kind == "M":                  # time_utc: a UTC timestamp
            return pa.array(v.astype("datetime64[ms]"), type=pa.timestamp("ms", tz="UTC"))
        return pa.array(v.astype(str) if _is_text(v) else v.astype(float))

    pq.write_table(pa.table({n: arrow(cols[n]) for n in cols}), path)


def _is_text(v) -> bool:
    return np.asarray(v).dtype.kind in "USO"


from ..jsonable import jsonable as _jsonable  # noqa: E402


def summary_text(summary: dict) -> str:
    return json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n"


#: every file name fuse may write into its output folder
OUTPUT_NAMES = tuple(f"{b}.{e}" for b in ("fused", "covariance", "gains") for e in ("csv", "parquet")) + (
    "altitude.png", "covariance.png", "gains.png", "compare.png", "calibrated.toml", "report.html",
    "thumbnail.svg", "events.csv", "track.kml", "track.gpx", "summary.json")


def calibrated_toml(run) -> str:
    """calibrated.toml: the config the run used, identified parameters marked; ``-c`` reads it
    back unchanged (every noise key set: nothing is identified again)."""
    from ..config import dump_config, effective_config

    cfg = effective_config(run.config, run.result.calibration)
    cal = (run.summary.get("calibration") or {}).get("parameters", {})
    comments = {}
    for k, e in cal.items():
        if e["source"] == "config":
            continue
        ci = e.get("ci95")
        txt = e["source"] + (f", 95 % [{ci[0]:.4g}, {ci[1]:.4g}]" if ci else "")
        if e.get("note"):
            txt += f"; {e['note']}"
        comments[k] = txt
    cfg = replace(cfg, filter=replace(cfg.filter, model=run.result.model))
    body = {s: getattr(cfg, s).as_dict() for s in ("baro_error", "accelerometer", "filter", "input", "csv")}
    return dump_config(body, comments, header="written by baroins fuse: the parameters it used "
                                              "(identified ones marked). Freeze them with -c this file.")


STAGE_PREFIX = ".fuse-tmp-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def remove_stale_stages(out: Path) -> list[Path]:
    """Remove staging folders a killed fuse left in ``out``: ``.fuse-tmp-PID-*`` whose
    process is gone, and (older name form, no PID) those older than this process.  A
    staging folder of a fuse still running is kept.  Returns the folders removed."""
    import time

    gone = []
    try:
        cands = [p for p in out.iterdir() if p.name.startswith(STAGE_PREFIX) and p.is_dir()]
    except OSError:
        return gone
    try:                                             # when this process started
        t_start = os.stat(f"/proc/{os.getpid()}").st_ctime
    except OSError:
        t_start = time.time() - time.process_time()
    for p in cands:
        rest = p.name[len(STAGE_PREFIX):]
        pid = rest.split("-", 1)[0]
        if pid.isdigit() and "-" in rest:
            stale = int(pid) != os.getpid() and not _pid_alive(int(pid))
        else:
            try:
                stale = p.stat().st_mtime < t_start
            except OSError:
                continue
        if stale:
            shutil.rmtree(p, ignore_errors=True)
            gone.append(p)
    return gone


@contextlib.contextmanager
def staging(outdir):
    """A staging folder in outdir; on success its files are renamed into outdir."""
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create output folder {out}: {e.strerror}; choose a writable -o") from None
    if not out.is_dir():
        raise UsageError(f"output path {out} exists and is not a folder; choose another -o")
    remove_stale_stages(out)
    stage = Path(tempfile.mkdtemp(prefix=f"{STAGE_PREFIX}{os.getpid()}-", dir=out))
    try:
        yield stage
        names = sorted(p.name for p in stage.iterdir())
        if "summary.json" in names:   # last: its presence means the run is complete
            names.remove("summary.json")
            names.append("summary.json")
        # outputs of an earlier run that this run does not write (other format, no plots,
        # no --compare) would sit beside the new ones as if they belonged to them: remove
        # them, the old summary.json first (an interrupted replace then looks incomplete)
        stale = [n for n in OUTPUT_NAMES if n not in names and (out / n).is_file()]
        for n in (["summary.json"] if (out / "summary.json").is_file() else []) + stale:
            with contextlib.suppress(OSError):
                os.unlink(out / n)
        for n in names:
            os.replace(stage / n, out / n)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def write_data_files(run, stage: Path, fmt: str = "csv", plots: bool = True,
                     units: str = "m") -> list[str]:
    """fused, covariance, gains tables and the PNG plots into the staging folder; ``units``
    "ft": fused's altitudes also in feet (report/exports.py)."""
    res = run.result
    ext = "csv" if fmt == "csv" else "parquet"
    written = []
    cov = {"time_s": res.t_s}
    gains = {"time_s": res.t_s}
    for i, (pc, kc) in enumerate(zip(res.cov_columns, res.gain_columns)):
        cov[pc] = res.P_diag[:, i]
        gains[kc] = res.K[:, i]
    from .datum import extra_columns

    if fmt == "csv":      # the status as codes and labels: no string made per row
        from ..core.status import Status
        from .csvfast import Coded

        status = Coded(np.asarray(res.status, np.int64), Status.names())
    else:
        status = res.status_names()
    fused = {**res.columns(with_status=False), "status": status,
             **extra_columns(res, run.summary)}
    if units == "ft":
        from .exports import feet_columns
        fused.update(feet_columns(fused))
    jobs = [(fused, stage / f"fused.{ext}"), (cov, stage / f"covariance.{ext}"),
            (gains, stage / f"gains.{ext}")]
    # the CSV formatter (and pyarrow) run without the GIL: the three tables in parallel
    if fmt == "csv":
        from .csvfast import write_csv_tables
        write_csv_tables(jobs)
    else:
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=3) as ex:
            for fut in [ex.submit(_write_parquet, cols, path) for cols, path in jobs]:
                fut.result()
    written += [f"fused.{ext}", f"covariance.{ext}", f"gains.{ext}"]
    (stage / "calibrated.toml").write_text(calibrated_toml(run), encoding="utf-8")
    written.append("calibrated.toml")
    if plots:
        from . import plots_fuse
        written += plots_fuse.draw_all(run, stage)
    return written


def write_outputs(run, outdir, *, fmt="csv", plots=True, summary_hook=None,
                  report=False, report_js="inline", events=False, track=None,
                  units="m") -> list[str]:
    """Write all outputs atomically; ``summary_hook(summary) -> summary`` may give the summary
    more (timing) just before summary.json is written (``run.summary`` becomes it);
    ``report``: also report.html (report/html.py), its JavaScript inlined or, ``report_js``
    a relative path, from that shared file; ``events``: events.csv, ``track`` "kml" or
    "gpx": track.kml / track.gpx, ``units`` "ft": the text exports in feet too
    (report/exports.py)."""
    with staging(outdir) as stage:
        names = write_data_files(run, stage, fmt, plots, units)
        if summary_hook is not None:
            run.summary = summary_hook(run.summary)
        summ = run.summary
        (stage / "summary.json").write_text(summary_text(summ), encoding="utf-8")
        names.append("summary.json")
        if report:
            from .html import status_counts, thumbnail_svg, write_report
            names += write_report(stage, _jsonable(summ), thumbnail_svg(run), status_counts(run),
                                  run=run, js=report_js)
        if events or track:
            from .exports import write_exports
            names += write_exports(run, stage, events=events, track=track, units=units)
    return names
