"""``baroins fuse LOG -o OUTDIR``: the baro-inertial Kalman filter over a log (click only)."""
from pathlib import Path

import click


@click.command("fuse")
@click.argument("log", type=click.Path(dir_okay=True))
@click.option("-c", "--config", "config", type=click.Path(dir_okay=False), default=None,
              help="TOML config (see configs/); default: built-in small-UAV values.")
@click.option("-o", "--out", "outdir", required=True, type=click.Path(file_okay=False),
              help="Output folder (created): fused.csv, covariance.csv, gains.csv, summary.json, PNGs.")
@click.option("--model", type=click.Choice(["paper", "paper+bias", "loop3"]), default=None,
              help="Filter model (overrides filter.model).")
@click.option("--no-smooth", is_flag=True, default=False,
              help="Causal filter only (no RTS smoothing; overrides filter.smooth).")
@click.option("--no-plots", is_flag=True, default=False, help="Skip the PNG plots.")
@click.option("--format", "fmt", type=click.Choice(["csv", "parquet"]), default="csv",
              help="Table format (parquet needs pyarrow).")
@click.option("--start", "start_s", type=float, default=None, help="Window start, s (log clock).")
@click.option("--end", "end_s", type=float, default=None, help="Window end, s (log clock).")
@click.option("--compare", is_flag=True, default=False,
              help="Also run paper, paper+bias and loop3; scores in summary.json and compare.png.")
def command(log, config, outdir, model, no_smooth, no_plots, fmt, start_s, end_s, compare):
    """Run the baro-inertial Kalman filter over LOG and write the fused altitude and reports.

    Options given here override the config file.  LOG may be gzip/xz/bzip2 compressed, or -
    for standard input.

    \b
    Examples:
      baroins fuse flight.bin -o out/
      baroins fuse flight.bin -c configs/paper.toml -o out/ --model paper+bias --no-smooth
      baroins fuse flight.ulg -o out/ --compare --start 60 --end 600
    """
    from ..config import load_config
    from ..fuse_pipeline import run_fuse

    overrides = {"filter": {}}
    if model is not None:
        overrides["filter"]["model"] = model
    if no_smooth:
        overrides["filter"]["smooth"] = False
    cfg = load_config(config, overrides)
    if log != "-":                 # "-": standard input
        from ..io.source import check_regular_file

        check_regular_file(log)
    s = run_fuse(log, cfg, outdir, plots=not no_plots, fmt=fmt, start_s=start_s, end_s=end_s,
                 compare=compare)
    sc = s.get("scores")
    line = (f"{s['model']}{' (smoothed)' if s['smooth'] else ''}: {s['counts']['updates']} updates, "
            f"{s['counts']['rejected_outliers']} rejected, mean NIS "
            f"{s['consistency']['mean_nis'] if s['consistency']['mean_nis'] is None else round(s['consistency']['mean_nis'], 3)}")
    if sc:
        r = sc["rms_m"]
        line += (f"; RMS vs {sc['against']}: fused {r['fused']:.3f} m, baro {r['baro']:.3f} m")
    for n in s["input"].get("notes") or []:
        click.echo(f"note: {n}", err=True)
    dmg = s["input"].get("damage")
    if dmg and dmg != "no damage":
        click.echo(f"note: log damage: {dmg}", err=True)
    cal = s.get("calibration") or {}
    if cal.get("identified"):
        click.echo(f"calibrated from the log: {', '.join(k.split('.')[-1] for k in cal['identified'])} "
                   f"(see summary.json; freeze with -c {Path(outdir) / 'calibrated.toml'})", err=True)
    for w in s.get("warnings") or []:
        click.echo(f"warning: {w}", err=True)
    click.echo(line)
    click.echo(f"wrote {outdir}")
