"""The analyst's side of a :class:`~baroins_cli.pipeline.fuse.FuseRun`: ``to_dataframe()``,
``write(outdir)`` and ``plot()`` (the methods delegate here)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def to_dataframe(run):
    """fused.csv's columns (docs/design.md's, then the AMSL altitudes and time_utc when the log has
    them) as a pandas DataFrame; ``time_utc`` as timezone-aware UTC datetimes."""
    import pandas as pd

    from .datum import UTC_COLUMN, extra_columns

    res = run.result
    cols = {**res.columns(), **extra_columns(res, run.summary)}
    df = pd.DataFrame({k: np.asarray(v) for k, v in cols.items()})
    if UTC_COLUMN in df:
        df[UTC_COLUMN] = df[UTC_COLUMN].dt.tz_localize("UTC")
    return df


def write(run, outdir, *, fmt: str = "csv", plots: bool = True, report: bool = False,
          events: bool = False, track: str | None = None, units: str = "m") -> list[str]:
    """Write what ``baroins fuse -o OUTDIR`` writes (atomically); returns the file names.
    ``events``, ``track`` ("kml" | "gpx"), ``units`` ("m" | "ft"): as fuse's --events,
    --track, --units."""
    from .fuse_report import check_format, write_outputs

    check_format(fmt)
    return write_outputs(run, Path(outdir), fmt=fmt, plots=plots, report=report, events=events,
                         track=track, units=units)


def plot(run, path=None):
    """The altitude figure (baro, free INS, fused, error panel); saved to ``path`` if given.
    Returns the matplotlib Figure."""
    from .plots_fuse import altitude_figure

    fig = altitude_figure(run.result, run)
    if path is not None:
        fig.savefig(path, dpi=100)
    return fig
