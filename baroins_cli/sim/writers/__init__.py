"""Serialise a SimResult: the log chosen by extension, plus ``<name>.truth.csv`` beside it.

The format of an extension, and its writer, come from the format table
(:data:`baroins_cli.io.formats.FORMATS`, fields ``sim_bytes`` / ``sim_write``):

=========== ============================================================================
extension   format
=========== ============================================================================
``.bin``    ArduPilot DataFlash (``dataflash.py``, vectorised)
``.tlog``   MAVLink 2 telemetry log (``tlog.py``, per-message pymavlink packing)
``.ulg``    PX4 ULog (``ulog.py``, vectorised)
``.csv``    canonical wide CSV (docs/design.md), by ``baroins_cli.io.csv.write_csv``
=========== ============================================================================
"""
from __future__ import annotations

from pathlib import Path

from ...errors import UsageError
from ...io import formats as _formats
from ...io.atomic import atomic_open, write_bytes

def sim_extensions() -> tuple[str, ...]:
    """The extensions simulate can write: every format of the table with a simulator writer."""
    return tuple(f.extension for f in _formats.ordered() if f.sim_bytes or f.sim_write)


#: sim_extensions() when this module was imported
EXTENSIONS = sim_extensions()


def truth_path(path) -> Path:
    """``flight.bin`` -> ``flight.truth.csv`` (same folder)."""
    path = Path(path)
    return path.with_name(path.stem + ".truth.csv")


def write_truth_csv(result, path) -> Path:
    """Write the truth table (``SimResult.truth_frame``) atomically; returns the path."""
    path = Path(path)
    # 7 decimals (0.1 um, 1e-7 m/s^2); rounding first is much faster than a float_format
    df = result.truth_frame().round(7) + 0.0          # + 0.0: no "-0.0" cells
    with atomic_open(path, "w", encoding="utf-8", newline="") as f:
        df.to_csv(f, index=False, lineterminator="\n")
    return path


def log_bytes(result, fmt: str) -> bytes:
    """The log of ``result`` in ``fmt`` (``bin``, ``tlog``, ``ulg``) as bytes."""
    f = _formats.by_extension(fmt)
    if f is None or f.sim_bytes is None:
        raise UsageError(f"unknown binary format {fmt!r}")
    return _formats.load(f.sim_bytes)(result)


#: the canonical CSV columns of the baro physics' inputs (docs/design.md): kind -> [(CSV column,
#: stream column)]; the baro's own temperature is the baro stream's ``temperature_c``
PHYSICS_CSV_COLUMNS = {
    "thrust": [("thrust_norm", "thrust_norm")],
    "airspeed": [("airspeed_mps", "airspeed_mps"), ("air_vy_mps", "air_vy_mps"),
                 ("air_vz_mps", "air_vz_mps")],
}


def write_csv_log(result, path) -> None:
    """The canonical CSV log of ``result`` at ``path`` (the CSV entry's ``sim_write``).

    A flight with the baro's physics also has ``thrust_norm``, ``airspeed_mps``,
    ``air_vy_mps`` and ``air_vz_mps``: written by ``io.csv`` once its table has those kinds,
    added here until then."""
    try:
        from ...io import csv as csvio
    except ImportError:  # pragma: no cover - until the readers branch lands
        raise UsageError("the canonical CSV writer (baroins_cli.io.csv) is not available "
                         "in this build; write .bin, .tlog or .ulg instead") from None
    fs = result.series
    missing = [k for k in PHYSICS_CSV_COLUMNS if k not in csvio.WIDE_COLUMNS and fs.get(k)]
    if not missing:
        csvio.write_csv(fs, path)
        return
    _write_wide_with(fs, path, csvio, missing)


def _write_wide_with(fs, path, csvio, kinds) -> None:
    """The canonical wide CSV of ``fs`` plus the columns of ``kinds``
    (:data:`PHYSICS_CSV_COLUMNS`), merged on time (every simulated sample has a value; each
    stream's times are distinct)."""
    import pandas as pd

    df = csvio.wide_frame(fs)
    for kind in kinds:
        s = fs.get(kind)
        extra = pd.DataFrame({"time_s": s.t_s,
                              **{c: s.column(sc) for c, sc in PHYSICS_CSV_COLUMNS[kind]}})
        df = df.merge(extra, on="time_s", how="outer", sort=True)
    text = df.to_csv(index=False, na_rep="", lineterminator="\n")
    write_bytes(path, text.encode())


def write_sim(result, path, truth: bool = True) -> list[Path]:
    """Write ``result`` to ``path`` in the format of its extension, and its truth CSV.

    Returns the paths written (the log first).  Raises UsageError for an unknown extension.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in sim_extensions():
        raise UsageError(f"cannot tell the format from {path.name!r}: give -o a name ending in "
                         f"{', '.join(sim_extensions())}")
    if path.name.endswith(".truth.csv"):
        raise UsageError(f"{path.name!r} ends in .truth.csv, the name of the truth file; "
                         f"choose another output name")
    fmt = _formats.by_extension(ext)
    if fmt.sim_write:
        _formats.load(fmt.sim_write)(result, path)
    else:
        write_bytes(path, _formats.load(fmt.sim_bytes)(result))
    written = [path]
    if truth:
        written.append(write_truth_csv(result, truth_path(path)))
    return written
