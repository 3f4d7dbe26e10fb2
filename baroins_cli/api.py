"""Python API for notebooks and scripts; the CLI is a thin layer over these.

>>> import baroins_cli as bi
>>> run = bi.fuse("sample_logs/copter_short.bin")             # doctest: +SKIP
>>> df = run.to_dataframe()                                   # fused.csv's columns
>>> run.write("out/")                                         # every file `baroins fuse` writes
>>> fig = run.plot()                                          # the altitude figure
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported only when the functions run: `import baroins_cli` stays cheap
    import os

    from .report.fit_report import FitRun
    from .pipeline.fuse import FuseRun
    from .io.common import ReadOptions
    from .series import FlightSeries

__all__ = ["fuse", "fit", "read_log"]


def fuse(log: "str | os.PathLike | FlightSeries", config: "str | os.PathLike | dict | None" = None,
         *, overrides: dict | None = None, start_s: float | None = None,
         end_s: float | None = None, model: str | None = None, smooth: bool | None = None,
         compare: bool = False, input_format: str | None = None) -> "FuseRun":
    """Run the baro-inertial Kalman filter (and the RTS smoother) over one log.

    Pure compute: nothing is written until you call ``run.write(outdir)``.

    Parameters
    ----------
    log : str, os.PathLike or FlightSeries
        A flight log (.bin, .tlog, .ulg, .csv; format detected from the content) or a
        FlightSeries from :func:`read_log`.
    config : str, os.PathLike, dict or None
        A config TOML (``baroins fit -o``, ``configs/``), a (partial) config dict, or None for
        the built-in defaults (``baroins config show`` prints them).
    overrides : dict, optional
        Nested config overrides, e.g. ``{"filter": {"gate_probability": 0.999}}``.
    start_s, end_s : float, optional
        Window on the log's own clock, seconds.
    model : {"paper", "paper+bias", "loop3"}, optional
        Overrides ``filter.model``.
    smooth : bool, optional
        Overrides ``filter.smooth`` (False: the causal filter only).
    compare : bool
        Also run all three models (``run.compare``, ``run.summary["compare"]``).
    input_format : {"dataflash", "tlog", "ulog", "csv"}, optional
        Force the reader instead of detecting the format.

    Returns
    -------
    FuseRun
        ``result`` (FusionResult arrays), ``inputs`` (aligned inputs), ``config`` (the full
        config used, a frozen ``config.Config``: ``run.config.filter.model``), ``summary``
        (summary.json's sections, typed: ``report.fuse_summary.FuseSummary``, read by
        attribute or key; ``summary.to_dict()`` is the file's content); ``to_dataframe()``,
        ``write(outdir)``, ``plot()``.

    Raises
    ------
    baroins_cli.errors.InputError
        The log cannot be used (unreadable, no IMU or baro); exit code 3 on the CLI.
    baroins_cli.errors.ConfigError
        A bad config key or value; exit code 2 on the CLI.

    Examples
    --------
    >>> run = fuse("sample_logs/copter_short.bin", model="paper")     # doctest: +SKIP
    >>> run.summary.scores.rms_m["fused"]                              # doctest: +SKIP
    0.75...
    """
    from .pipeline.fuse import fuse as _fuse

    return _fuse(log, config, overrides=overrides, start_s=start_s, end_s=end_s, model=model,
                 smooth=smooth, compare=compare, input_format=input_format)


def fit(log: "str | os.PathLike | FlightSeries", config: "str | os.PathLike | dict | None" = None,
        *, method: str | None = None, start_s: float | None = None, end_s: float | None = None,
        segment: str | None = None, both: bool = False, first_order: bool | None = None,
        detrend: bool | None = None, max_lag_s: float | None = None,
        stationary_s: tuple[float, float] | None = None, overrides: dict | None = None,
        input_format: str | None = None) -> "FitRun":
    """Estimate the baro error model, the baro scale and the accelerometer noise A for fuse.

    Parameters
    ----------
    log : str, os.PathLike or FlightSeries
        A flight log, ideally carrying a reference altitude (GPS 3D fix, RTK, simulator
        truth); ``method="acf"`` needs one.
    config : str, os.PathLike, dict or None
        Config to start from (defaults otherwise).
    method : {"mle", "acf"}, optional
        Maximum likelihood of the vertical channel's innovations with the reference as a
        measurement with its own noise (``mle``, the default ``fit.method``), or the GLS fit
        of the autocorrelation of baro - reference (``acf``).
    start_s, end_s : float, optional
        Window on the log's clock, seconds.
    segment : {"all", "flying", "stationary"}, optional
        Which part of the log to fit (default ``fit.segment``).
    both : bool
        Also run the other method (``FitRun.other``).
    first_order, detrend : bool, optional
        Fit omega = 0; remove a linear trend from the error.
    max_lag_s : float, optional
        Longest autocorrelation lag fitted, seconds.
    stationary_s : (float, float), optional
        Stationary segment for the accelerometer's Allan deviation (default: detected
        before take-off).
    overrides : dict, optional
        Further nested config overrides.
    input_format : {"dataflash", "tlog", "ulog", "csv"}, optional
        Force the reader instead of detecting the format.

    Returns
    -------
    StateSpaceFitRun (mle) or FitRun (acf)
        ``to_toml()`` gives the config for :func:`fuse` (mle: the parameters the log
        determines); ``to_json()`` the dict of ``baroins fit --json``.

    Raises
    ------
    baroins_cli.errors.InputError
        No baro or no IMU (mle); no reference or a record too short (acf) (exit 3 on the CLI).

    Examples
    --------
    >>> fr = fit("sample_logs/copter_short.bin")                      # doctest: +SKIP
    >>> open("mine.toml", "w").write(fr.to_toml())                    # doctest: +SKIP
    """
    from .pipeline.fit import fit as _fit

    return _fit(log, config, method=method, start_s=start_s, end_s=end_s, segment=segment,
                both=both, first_order=first_order, detrend=detrend, max_lag_s=max_lag_s,
                stationary_s=stationary_s, overrides=overrides, input_format=input_format)


def read_log(source: "str | os.PathLike", options: "ReadOptions | None" = None,
             fmt: str | None = None) -> "FlightSeries":
    """Read a flight log into a FlightSeries: per-sensor tables in SI units on one clock.

    Parameters
    ----------
    source : str or os.PathLike
        A DataFlash .bin, MAVLink .tlog, PX4 .ulg or CSV log.
    options : ReadOptions, optional
        Which stream kinds to read, the MAVLink vehicle (sysid/compid), CSV column mapping.
    fmt : {"dataflash", "tlog", "ulog", "csv"}, optional
        Force the reader (default: detected from the content, not the extension).

    Returns
    -------
    FlightSeries
        ``streams`` (one per sensor source: ``kind``, ``instance``, ``origin``, ``data`` a
        DataFrame with ``t_s`` and SI columns), ``meta`` (vehicle, firmware, lat_deg,
        utc_offset_s when the log has GPS time), ``damage``.

    Raises
    ------
    baroins_cli.errors.InputError
        The file is not a log baroins can read.

    Examples
    --------
    >>> fs = read_log("sample_logs/copter_short.bin")                  # doctest: +SKIP
    >>> fs.get("baro").data.head()                                      # doctest: +SKIP
    """
    from .io import read_log as _read_log

    return _read_log(source, options, fmt=fmt)
