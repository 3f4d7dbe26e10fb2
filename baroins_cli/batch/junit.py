"""JUnit XML for CI: one ``<testcase>`` per log.

classname: the folder of the log (relative to the batch argument it was found through),
dots for separators (``logs.sitl``; ``batch`` for logs given directly); name: the file
name.  ``<failure>`` for a failed check (message: the failed checks), ``<error>`` for a log
that could not be processed (message: the reason), ``<skipped>`` for logs an interrupted
batch never ran.  ``<system-out>`` carries the key numbers.  Accepted by junitparser and by
the common CI reporters (GitHub Actions junit reporters, GitLab, Jenkins).
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import PurePath

from .cache import write_bytes
from .summary import status_counts

KEY_NUMBERS = ("status", "format", "scored_against", "rms_fused_m", "rms_filtered_m", "rms_baro_m",
               "mean_nis", "nis_95_lo", "nis_95_hi", "nis_in_band", "rejected_share", "updates",
               "rejected_outliers", "fit_sigma2_m2", "fit_beta_per_s", "fit_omega_rad_per_s",
               "fit_white_noise_std_m", "fit_psd_m2_per_s3", "duration_s", "cached", "output")


_XML_BAD = re.compile("[^\u0009\u000a\u000d\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _clean(s):
    """Text safe for XML 1.0 (control characters from damaged logs replaced)."""
    if s is None:
        return None
    from ..io.names import display_text

    s = display_text(str(s))           # a name's bytes and control characters as escapes
    return _XML_BAD.sub("\ufffd", s)


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def testcase_names(rel: str) -> tuple[str, str]:
    """(classname, name) for a log's path relative to its batch argument."""
    p = PurePath(rel.replace("\\", "/"))
    parent = ".".join(x for x in p.parent.parts if x not in ("", ".", "/"))
    return (parent or "batch"), p.name


def junit_xml(rows: list[dict], rels: list[str], suite_name: str = "baroins batch") -> bytes:
    """JUnit XML document for the rows (rels[i]: relative path of rows[i]'s log)."""
    counts = status_counts(rows)
    total_time = sum((r.get("duration_s") or 0.0) for r in rows)
    root = ET.Element("testsuites", name=suite_name, tests=str(len(rows)),
                      failures=str(counts["failed-check"]), errors=str(counts["error"]),
                      skipped=str(counts["not-run"] + counts["skipped"]), time=f"{total_time:.3f}")
    suite = ET.SubElement(root, "testsuite", name=suite_name, tests=str(len(rows)),
                          failures=str(counts["failed-check"]), errors=str(counts["error"]),
                          skipped=str(counts["not-run"] + counts["skipped"]), time=f"{total_time:.3f}")
    for r, rel in zip(rows, rels):
        cls, name = testcase_names(rel)
        tc = ET.SubElement(suite, "testcase", classname=_clean(cls), name=_clean(name),
                           time=f"{(r.get('duration_s') or 0.0):.3f}", file=_clean(r["path"]))
        if r["status"] == "failed-check":
            f = ET.SubElement(tc, "failure", message=_clean(r["failed_checks"]) or "check failed",
                              type="CheckFailed")
            f.text = _clean(r["failed_checks"])
        elif r["status"] == "error":
            e = ET.SubElement(tc, "error", message=_clean(r["error"]) or "error",
                              type=f"exit{r.get('exit_code')}")
            e.text = _clean(r["error"])
        elif r["status"] in ("not-run", "skipped"):
            ET.SubElement(tc, "skipped", message=_clean(r["error"]) or "not run")
        out = ET.SubElement(tc, "system-out")
        out.text = "\n".join(f"{k} = {_clean(_fmt(r.get(k)))}" for k in KEY_NUMBERS
                             if r.get(k) is not None) + "\n"
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def write_junit(path, rows: list[dict], rels: list[str]) -> None:
    """Write the JUnit XML file atomically."""
    write_bytes(path, junit_xml(rows, rels))
