"""``baroins fuse LOG -o OUTDIR``: the baro-inertial Kalman filter over a log (click only)."""
from pathlib import Path

import click

from ..core.models import NAMES as MODEL_NAMES
from ..io.names import display_path
from ._common import (Progress, echo_json, input_format_option, json_option, print_notes,
                      quiet_option, reader_format, verbose_option)


@click.command("fuse")
@click.argument("log", type=click.Path(dir_okay=True))
@click.option("-c", "--config", "config", type=click.Path(dir_okay=False), default=None,
              help="TOML config (see configs/; `baroins config show` prints every key); "
                   "default: built-in small-UAV values.")
@click.option("-o", "--output", "--out", "outdir", required=True, type=click.Path(file_okay=False),
              help="Output folder (created): fused.csv, covariance.csv, gains.csv, summary.json, "
                   "PNGs (--out is the old spelling).")
@click.option("--model", type=click.Choice(MODEL_NAMES), default=None,
              help="Filter model (overrides filter.model).")
@click.option("--no-smooth", is_flag=True, default=False,
              help="Causal filter only (no RTS smoothing; overrides filter.smooth).")
@click.option("--no-plots", is_flag=True, default=False, help="Skip the PNG plots.")
@click.option("--report", is_flag=True, default=False,
              help="Also write report.html: figures, summary, calibration, warnings, damage "
                   "(one self-contained file).")
@click.option("--events", is_flag=True, default=False,
              help="Also write events.csv: the fused altitude, its std and AMSL value, with UTC "
                   "and position, at each camera trigger (CAM/TRIG, camera_capture, "
                   "CAMERA_FEEDBACK) and arming/landing event.")
@click.option("--track", type=click.Choice(["kml", "gpx"]), default=None,
              help="Also write the 3-D track (GPS lat/lon, fused altitude AMSL) as track.kml "
                   "or track.gpx.")
@click.option("--units", type=click.Choice(["m", "ft"]), default="m", show_default=True,
              help="ft: fused.csv and events.csv also carry the altitudes in feet (*_ft, "
                   "vertical speed *_fpm) after the metre columns; the result line in feet.")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet"]), default="csv",
              help="Table format (parquet needs pyarrow).")
@click.option("--start", "start_s", type=float, default=None, help="Window start, s (log clock).")
@click.option("--end", "end_s", type=float, default=None, help="Window end, s (log clock).")
@click.option("--compare", is_flag=True, default=False,
              help=f"Also run {', '.join(MODEL_NAMES[:-1])} and {MODEL_NAMES[-1]}; scores in "
                   f"summary.json and compare.png.")
@input_format_option
@json_option
@quiet_option
@verbose_option
def command(*, log, config, outdir, model, no_smooth, no_plots, report, events, track, units, fmt,
               start_s, end_s, compare, input_format, as_json, quiet, verbose):
    """Run the baro-inertial Kalman filter over LOG and write the fused altitude and reports.

    Options given here override the config file.  LOG may be gzip/xz/bzip2 compressed, or -
    for standard input.  --json prints summary.json on stdout.

    \b
    Examples:
      baroins fuse flight.bin -o out/
      baroins fuse flight.bin -o out/ --report        # then open out/report.html
      baroins fuse flight.bin -c configs/paper.toml -o out/ --model paper+bias --no-smooth
      baroins fuse flight.ulg -o out/ --compare --start 60 --end 600
      baroins fuse survey.bin -o out/ --events --track kml --units ft
    """
    process_env()
    from pathlib import Path

    from ..config import load_config
    from ..pipeline.fuse import run_fuse

    overrides = {"filter": {}}
    if model is not None:
        overrides["filter"]["model"] = model
    if no_smooth:
        overrides["filter"]["smooth"] = False
    cfg = load_config(config, overrides)
    if log != "-":                 # "-": standard input
        from ..io.source import check_regular_file

        check_regular_file(log)
    if config is not None and not quiet:
        _say_if_nothing_identified(cfg, config)
    from ..io.lock import OutputLock

    with OutputLock(outdir, "fuse"), Progress("fuse", log, quiet=quiet):
        s = run_fuse(log, cfg, outdir, plots=not no_plots, fmt=fmt, start_s=start_s, end_s=end_s,
                     compare=compare, report=report, input_format=reader_format(input_format),
                     read_ahead=True, events=events, track=track, units=units)
    if as_json:
        echo_json(s)
    print_notes(s["input"].get("notes"), verbose=verbose, quiet=quiet, command="fuse")
    if not quiet:
        dmg = s["input"].get("damage")
        if dmg and dmg != "no damage":
            click.echo(f"warning: log damage: {dmg}", err=True)
        cal = s.get("calibration") or {}
        if cal.get("identified"):
            click.echo(f"calibrated from the log: "
                       f"{', '.join(k.split('.')[-1] for k in cal['identified'])} (see summary.json; "
                       f"freeze with -c {display_path(Path(outdir) / 'calibrated.toml')})",
                       err=True)
        for w in s.get("warnings") or []:
            click.echo(f"warning: {w if isinstance(w, str) else w.get('message', w)}", err=True)
        ref = s.get("reference") or {}
        if ref.get("onboard_independent") is False:
            click.echo(f"note: {ref.get('onboard_note')}", err=True)
    if quiet or as_json:
        return
    for ln in result_lines(s, units):
        click.echo(ln)
    click.echo(f"wrote {display_path(outdir)}"
               + (f" (open {display_path(Path(outdir) / 'report.html')})" if report else ""))


def _say_if_nothing_identified(cfg, path) -> None:
    """One line when the config sets every noise key the self-calibration would identify
    (a saved ``config show`` of an old version, a calibrated.toml): nothing is identified
    from this log, which a user may not mean."""
    from ..config import NOISE_KEYS, PHYSICS_KEYS
    from ..core.models import model_spec

    spec = model_spec(cfg.filter.model)
    if cfg.filter.calibrate != "auto" or spec.fixed_gains:      # loop3 identifies nothing
        return
    bias = spec.with_bias
    keys = [k for k in NOISE_KEYS if bias or k[1] != "bias_psd_m2_per_s5"]
    if all(k in cfg.user_set for k in keys):
        phys = [k for _, k in PHYSICS_KEYS if ("baro_error", k) not in cfg.user_set]
        click.echo(f"nothing identified: {path} sets every noise key ("
                   f"{', '.join(k for _, k in keys)}); leave out those to identify from this "
                   f"log" + (" (the baro physics coefficients it leaves out are still tested)"
                             if phys else ""), err=True)


def process_env() -> None:
    """In a fresh process (numpy not loaded yet): BLAS runs in the calling thread, and numpy
    asks for no transparent huge pages.  fuse's matrices are tiny (10 x 10 at most), and
    OpenBLAS's pool keeps a thread spinning per core after each call, which took a core from
    the two likelihood threads (on 2 cores the hour log's L-BFGS-B steps cost 0.74 s instead
    of 3 ms, the passes beside them twice their time); batch's workers do the same
    (batch/task.py).  Huge pages (numpy madvises them for arrays from 4 MB, the kernel then
    compacts memory at the first touch) made the hour log's first touches of fresh memory
    cost ~1 s of system time instead of ~0.6 s.  Values the user set are kept."""
    import os
    import sys

    if "numpy" in sys.modules:       # too late to matter (the tests' CliRunner, the API)
        return
    from ..background import single_threaded_blas

    single_threaded_blas()
    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")


def _line(name, smooth, updates, rejected, mean_nis, sc_rms, against, units="m") -> str:
    nis = "n/a" if mean_nis is None else f"{mean_nis:.3f}"
    line = (f"{name}{' (smoothed)' if smooth else ''}: {updates} updates, {rejected} rejected, "
            f"mean NIS {nis}")
    if sc_rms:
        k = 1.0 / 0.3048 if units == "ft" else 1.0
        line += (f"; RMS vs {against}: fused {sc_rms['fused'] * k:.3f} {units}, "
                 f"baro {sc_rms['baro'] * k:.3f} {units}")
    return line


def result_lines(s: dict, units: str = "m") -> list[str]:
    """The result lines: the chosen model's, then (--compare) every other model's."""
    sc = s.get("scores")
    lines = [_line(s["model"], s["smooth"], s["counts"]["updates"], s["counts"]["rejected_outliers"],
                   s["consistency"]["mean_nis"], sc["rms_m"] if sc else None,
                   sc["against"] if sc else None, units)]
    for m, r in (s.get("compare") or {}).items():
        if m == s["model"]:
            continue
        lines.append("  compare " + _line(m, r["smooth"], r["updates"], r["rejected_outliers"],
                                          r["mean_nis"], r.get("rms_m"), r.get("against"), units))
    return lines
