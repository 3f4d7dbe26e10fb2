"""``baroins batch PATHS... -o OUTDIR``: fuse (and fit) over many logs, for CI and fleets."""
from __future__ import annotations

import click

from ._common import echo_json, input_format_option, json_option, reader_format, with_formats


@click.command("batch")
@click.argument("paths", nargs=-1, required=True)
@click.option("-o", "--output", "outdir", required=True, type=click.Path(file_okay=False),
              help="Output folder: one sub-folder per log, summary.csv, summary.json.")
@click.option("-c", "--config", "config", type=click.Path(dir_okay=False),
              help="Config TOML (from `baroins fit`, or configs/); default: built-in defaults.")
@click.option("-j", "--jobs", type=int, default=None,
              help="Worker processes (default: the number of cores).")
@click.option("--junit", "junit", type=click.Path(dir_okay=False),
              help="Write JUnit XML (one testcase per log) to this file.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run on a Dask cluster (tcp://host:8786); needs baroins_cli[dask].")
@click.option("--force", is_flag=True, help="Redo logs whose outputs are already current.")
@click.option("--fit", "do_fit", is_flag=True, help="Also run `fit` on each log (fit.toml, fit.json).")
@click.option("--max-rms", type=float, default=None, metavar="M",
              help="Check: fail a log whose fused RMS vs truth/reference exceeds M metres.")
@click.option("--max-rejected-share", type=float, default=None, metavar="F",
              help="Check: fail a log rejecting more than this share of baro updates.")
@click.option("--nis-band/--no-nis-band", default=None,
              help="Check: fail a log whose mean NIS is outside its 95 % band.")
@click.option("--plots/--no-plots", default=False, show_default=True,
              help="Let fuse draw its PNG plots for every log.")
@click.option("--report/--no-report", default=True, show_default=True,
              help="Write each log's report.html with interactive figures (their JavaScript "
                   "once, OUTDIR/bokeh-VERSION.min.js).")
@click.option("-q", "--quiet", is_flag=True, help="No progress output.")
@json_option
@input_format_option
@with_formats
def command(*, paths, outdir, config, jobs, junit, scheduler, force, do_fit, max_rms,
               max_rejected_share, nis_band, plots, report, quiet, as_json, input_format):
    """Run fuse (and fit with --fit) on every log in PATHS, in parallel.

    PATHS are log files, folders (searched recursively for {extensions}, skipping
    *.truth.csv and baroins outputs) and glob patterns.  Each log gets its own folder in
    OUTDIR (with its report.html); OUTDIR/summary.csv and summary.json hold one row per log
    and OUTDIR/index.html shows them (sortable, with a thumbnail and a link per log).  Logs whose outputs
    are current (same content, config and version) are skipped; --force redoes them.

    Exit code: 0 all passed; 1 a check failed; 3 some log could not be processed (takes
    precedence over 1); 130/143 interrupted (SIGINT/SIGTERM; rerun to resume).

    \b
    Examples:
      baroins batch logs/ -o results/ --junit results/junit.xml --max-rms 2
      baroins batch 'logs/**/*.bin' -o results/ -c configs/mine.toml --jobs 4
      baroins batch logs/ -o results/ --scheduler tcp://10.0.0.5:8786
    """
    import sys

    from ..batch.runner import run_batch
    from ..config import load_config
    from ..errors import UsageError
    from ..io.names import display_path

    if max_rms is not None and max_rms <= 0:
        raise UsageError(f"--max-rms must be > 0 metres, got {max_rms}")
    if max_rejected_share is not None and not 0 <= max_rejected_share <= 1:
        raise UsageError(f"--max-rejected-share must be between 0 and 1, got {max_rejected_share}")
    overrides = {"check": {"max_rms_m": max_rms, "max_rejected_share": max_rejected_share,
                           "nis_band": nis_band}}
    cfg = load_config(config, overrides)
    pipeline = None
    if reader_format(input_format):       # every log read with that reader (use --force
        from functools import partial     # when changing it: the cache does not know it)

        from ..batch.runner import default_pipeline
        pipeline = partial(default_pipeline, input_format=reader_format(input_format))
    res = run_batch(list(paths), outdir, cfg, jobs=jobs, fit=do_fit, force=force, plots=plots,
                    report=report,
                    junit=junit, scheduler=scheduler, progress=not quiet, pipeline=pipeline)
    counts = {}
    for r in res.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    if as_json:
        import json
        echo_json(json.loads((res.outdir / "summary.json").read_text(encoding="utf-8")))
    cached = sum(1 for r in res.rows if r.get("cached"))
    parts = ", ".join(f"{n} {s}" for s, n in counts.items())
    head = f"interrupted ({res.interrupted}); rerun to resume. " if res.interrupted else ""
    if not quiet:
        click.echo(f"batch: {head}{len(res.rows)} logs: {parts} ({cached} current, not redone); "
                   f"summary in {display_path(res.outdir / 'summary.csv')}, report "
                   f"{display_path(res.outdir / 'index.html')}",
                   err=True)
    sys.exit(res.exit_code)
