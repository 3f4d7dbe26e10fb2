"""The batch summary: one row per log, checks, summary.csv / summary.json, the exit code.

Statuses: ``ok`` (processed, every check passed), ``failed-check`` (processed, a threshold
was exceeded), ``error`` (the log could not be processed: unreadable, missing sensors, a
worker crash), ``not-run`` (only in the partial summary of an interrupted batch).

Exit code of the batch (docs/design.md classes): 3 when any log is an error, else 1 when any log
failed a check, else 0.  3 takes precedence over 1: a log that could not be used at all is
the more serious finding for CI (its numbers were never checked), and a run with both
must not look like a mere regression.  An interrupted batch exits 130 (SIGINT) or 143
(SIGTERM) whatever the rows say.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from ..report.fit_summary import fit_summary_from_json
from ..report.fuse_summary import Consistency, Counts, FuseSummary, InputInfo, Scores
from ..config import Check
from .cache import write_text

STATUSES = ("ok", "failed-check", "error", "not-run", "skipped")

ROW_FIELDS = (
    "path", "output", "format", "status", "exit_code", "error", "failed_checks", "cached",
    "duration_s",
    "scored_against", "rms_fused_m", "rms_filtered_m", "rms_baro_m", "datum_offset_m",
    "mean_nis", "nis_95_lo", "nis_95_hi", "nis_in_band", "share_nis_inside_95",
    "updates", "rejected_outliers", "rejected_share",
    "fit_sigma2_m2", "fit_beta_per_s", "fit_omega_rad_per_s", "fit_white_noise_std_m",
    "fit_psd_m2_per_s3",
    "time_read_s", "time_filter_s", "time_write_s", "time_total_s",
    "input_sha256",
)
#: fields that depend on the machine's speed, not on the results (ignored in comparisons)
TIMING_FIELDS = ("duration_s", "time_read_s", "time_filter_s", "time_write_s", "time_total_s",
                 "cached")


#: the batch thresholds are the config's [check] section (config.Check, frozen, each value
#: range-checked): a Config's ``cfg.check``, or ``Checks(max_rms_m=...)`` built directly
Checks = Check


def _num(x):
    if x is None or isinstance(x, bool):
        return x
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _rejected_share(cnt) -> float | None:
    upd, rej = cnt.updates, cnt.rejected_outliers
    if isinstance(upd, int) and isinstance(rej, int) and upd + rej > 0:
        return rej / (upd + rej)
    return None


def numbers_from_result(result: dict) -> dict:
    """Row fields from a pipeline result ``{"fuse": summary.json dict, "fit": dict | None}``:
    read by attribute from the typed summaries (report/fuse_summary.py, report/fit_summary.py),
    rebuilt from the JSON a worker or a manifest gives; a key the summary lacks gives None."""
    s = FuseSummary.from_json(result.get("fuse"))
    inp, sc, cons, cnt = (v if v is not None else c.from_json(None) for v, c in (
        (s.input, InputInfo), (s.scores, Scores), (s.consistency, Consistency), (s.counts, Counts)))
    rms = sc.rms_m if isinstance(sc.rms_m, dict) else {}
    band = cons.nis_95_band or [None, None]
    timing = s.timing_s if isinstance(s.timing_s, dict) else {}
    row: dict = {"format": inp.format, "scored_against": sc.against,
                 "rms_fused_m": _num(rms.get("fused")), "rms_filtered_m": _num(rms.get("filtered")),
                 "rms_baro_m": _num(rms.get("baro")), "datum_offset_m": _num(sc.datum_offset_m),
                 "mean_nis": _num(cons.mean_nis),
                 "nis_95_lo": _num(band[0]), "nis_95_hi": _num(band[1]),
                 "nis_in_band": cons.mean_nis_in_band,
                 "share_nis_inside_95": _num(cons.share_nis_inside_95), "updates": cnt.updates,
                 "rejected_outliers": cnt.rejected_outliers, "rejected_share": _rejected_share(cnt)}
    for k in ("read", "filter", "write", "total"):
        row[f"time_{k}_s"] = _num(timing.get(k))
    fit = result.get("fit")
    if fit:
        n = fit_summary_from_json(fit).written_noise
        row["fit_sigma2_m2"] = _num(n.sigma2_m2)
        row["fit_beta_per_s"] = _num(n.beta_per_s)
        row["fit_omega_rad_per_s"] = _num(n.omega_rad_per_s)
        row["fit_white_noise_std_m"] = _num(n.white_noise_std_m)
        row["fit_psd_m2_per_s3"] = _num(n.psd_m2_per_s3)
    return row


def evaluate_checks(row: dict, checks: Checks) -> list[str]:
    """Failure messages of the checks for a processed log (empty: all passed)."""
    fails = []
    if checks.max_rms_m is not None and row.get("rms_fused_m") is not None:
        if row["rms_fused_m"] > checks.max_rms_m:
            fails.append(f"fused RMS {row['rms_fused_m']:.3f} m vs {row.get('scored_against')} "
                         f"exceeds max_rms_m {checks.max_rms_m:g} m")
    if checks.max_rejected_share is not None and row.get("rejected_share") is not None:
        if row["rejected_share"] > checks.max_rejected_share:
            fails.append(f"rejected-update share {row['rejected_share']:.4f} exceeds "
                         f"max_rejected_share {checks.max_rejected_share:g}")
    if checks.nis_band and row.get("nis_in_band") is False:
        fails.append(f"mean NIS {row['mean_nis']:.3f} outside its 95 % band "
                     f"[{row['nis_95_lo']:.3f}, {row['nis_95_hi']:.3f}]")
    return fails


def make_row(entry, outcome: dict | None, checks: Checks) -> dict:
    """A summary row for one log from its worker outcome (None: not run)."""
    row = {k: None for k in ROW_FIELDS}
    row["path"] = entry.path
    row["output"] = entry.name
    if outcome is None:
        row.update(status="not-run", exit_code=None, error="batch interrupted before this log ran",
                   cached=False)
        return row
    row["cached"] = bool(outcome.get("cached", False))
    row["duration_s"] = _num(outcome.get("duration_s"))
    row["input_sha256"] = outcome.get("input_sha256")
    if outcome["status"] == "skipped":        # not a regular file (see discovery.LogEntry)
        row.update(status="skipped", exit_code=None, error=outcome.get("error"))
        return row
    if outcome["status"] == "error":
        row.update(status="error", exit_code=int(outcome.get("exit_code", 3)),
                   error=outcome.get("error"))
        row["format"] = outcome.get("format")
        return row
    row.update(numbers_from_result(outcome["result"]))
    fails = evaluate_checks(row, checks)
    fit_err = (outcome["result"] or {}).get("fit_error")
    if fit_err:       # fuse's numbers stand; the fit that could not be done is a failed check
        fails.append(fit_err.get("message") or "fit failed")
    row["failed_checks"] = "; ".join(fails) if fails else None
    row["status"] = "failed-check" if fails else "ok"
    row["exit_code"] = 1 if fails else 0
    return row


def batch_exit_code(rows) -> int:
    """3 if any error, else 1 if any failed check, else 0 (see module doc)."""
    st = {r["status"] for r in rows}
    if "error" in st:
        return 3
    if "failed-check" in st:
        return 1
    return 0


def status_counts(rows) -> dict:
    return {s: sum(1 for r in rows if r["status"] == s) for s in STATUSES}


def safe_text(s: str) -> str:
    """s as one printable line any UTF-8 writer accepts: a file name's bytes that are not
    UTF-8 as ``\\xNN``, control characters (a CR in a name) as ``\\r``... (io/names.py)."""
    from ..io.names import display_text

    return display_text(s)


def _csv_cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return safe_text(str(v))


def write_summary(outdir: Path, rows: list[dict], *, checks: Checks, version: str,
                  exit_code: int, interrupted: str | None = None) -> None:
    """Write OUTDIR/summary.csv and OUTDIR/summary.json (atomically)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(ROW_FIELDS)
    for r in rows:
        w.writerow([_csv_cell(r.get(k)) for k in ROW_FIELDS])
    write_text(Path(outdir) / "summary.csv", buf.getvalue())
    doc = {
        "baroins_version": version,
        "exit_code": exit_code,
        "interrupted": interrupted,
        "counts": {"logs": len(rows), **status_counts(rows),
                   "cached": sum(1 for r in rows if r.get("cached"))},
        "checks": checks.as_dict(),
        "logs": rows,
    }
    write_text(Path(outdir) / "summary.json", json.dumps(doc, indent=2) + "\n")
