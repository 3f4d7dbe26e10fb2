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


def _write_table(cols: dict, path: Path, fmt: str) -> None:
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        def arrow(v):
            v = np.asarray(v)
            if v.dtype.kind == "M":                  # time_utc: a UTC timestamp
                return pa.array(v.astype("datetime64[ms]"), type=pa.timestamp("ms", tz="UTC"))
            return pa.array(v.astype(str) if _is_text(v) else v.astype(float))

        pq.write_table(pa.table({n: arrow(cols[n]) for n in cols}), path)
        return
    from .csvfast import write_csv_table

    write_csv_table(cols, path)


def _is_text(v) -> bool:
    return np.asarray(v).dtype.kind in "USO"


from ..jsonable import jsonable as _jsonable  # noqa: E402


def summary_text(summary: dict) -> str:
    return json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n"


#: every file name fuse may write into its output folder
OUTPUT_NAMES = tuple(f"{b}.{e}" for b in ("fused", "covariance", "gains") for e in ("csv", "parquet")) + (
    "altitude.png", "covariance.png", "gains.png", "compare.png", "report.html", "thumbnail.svg",
    "summary.json")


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
    stage = Path(tempfile.mkdtemp(prefix=".fuse-tmp-", dir=out))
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


def write_data_files(run, stage: Path, fmt: str = "csv", plots: bool = True) -> list[str]:
    """fused, covariance, gains tables and the PNG plots into the staging folder."""
    res = run.result
    ext = "csv" if fmt == "csv" else "parquet"
    written = []
    cov = {"time_s": res.t_s}
    gains = {"time_s": res.t_s}
    for i, (pc, kc) in enumerate(zip(res.cov_columns, res.gain_columns)):
        cov[pc] = res.P_diag[:, i]
        gains[kc] = res.K[:, i]
    from .datum import extra_columns

    fused = {**res.columns(), **extra_columns(res, run.summary)}
    jobs = [(fused, stage / f"fused.{ext}"), (cov, stage / f"covariance.{ext}"),
            (gains, stage / f"gains.{ext}")]
    # the CSV formatter (and pyarrow) run without the GIL: the three tables in parallel
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(max_workers=3) as ex:
        for fut in [ex.submit(_write_table, cols, path, fmt) for cols, path in jobs]:
            fut.result()
    written += [f"fused.{ext}", f"covariance.{ext}", f"gains.{ext}"]
    if plots:
        from . import plots_fuse
        written += plots_fuse.draw_all(run, stage)
    return written


def write_outputs(run, outdir, *, fmt="csv", plots=True, summary_hook=None,
                  report=False) -> list[str]:
    """Write all outputs atomically; ``summary_hook(summary)`` may update the summary (timing)
    just before summary.json is written; ``report``: also report.html (report/html.py)."""
    with staging(outdir) as stage:
        names = write_data_files(run, stage, fmt, plots)
        summ = run.summary
        if summary_hook is not None:
            summary_hook(summ)
        (stage / "summary.json").write_text(summary_text(summ), encoding="utf-8")
        names.append("summary.json")
        if report:
            from .html import status_counts, thumbnail_svg, write_report
            names += write_report(stage, _jsonable(summ), thumbnail_svg(run), status_counts(run))
    return names
