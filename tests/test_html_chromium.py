"""report.html and index.html rendered by a real browser (headless Chromium, Debian's
``chromium``; .ci/run installs it): a screenshot that is not blank, no console message at
all (our pages log nothing, so any message is an error), and the tables as the browser built
them (--dump-dom) against summary.json / summary.csv.  Skips only when no Chromium exists."""
from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = next((p for p in (shutil.which("chromium"), shutil.which("chromium-browser"),
                             shutil.which("google-chrome")) if p), None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium (apt-get install chromium)")


def render(url: str, tmp: Path, name: str, size=(1300, 1800)) -> tuple[Path, str, list[str]]:
    """(screenshot, DOM after the scripts ran, console messages) of url."""
    shot = tmp / f"{name}.png"
    base = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--no-first-run", "--disable-dev-shm-usage", f"--user-data-dir={tmp / ('ud-' + name)}",
            "--enable-logging=stderr", "--v=0", f"--window-size={size[0]},{size[1]}"]
    p = subprocess.run(base + [f"--screenshot={shot}", url], capture_output=True, text=True,
                       timeout=120)
    console = [ln for ln in p.stderr.splitlines() if ":CONSOLE" in ln]
    d = subprocess.run(base + ["--dump-dom", url], capture_output=True, text=True, timeout=120)
    console += [ln for ln in d.stderr.splitlines() if ":CONSOLE" in ln]
    assert shot.is_file(), p.stderr[-2000:]
    return shot, d.stdout, console


def not_blank(png: Path) -> float:
    """Share of pixels that are not the page's white background."""
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    return float(np.mean(np.any(img < 0.9, axis=-1)))


class Tables(HTMLParser):
    """Every table's rows: lists of (data-value or text) per cell; <svg> content skipped."""

    def __init__(self):
        super().__init__()
        self.tables, self.ids, self._row, self._cell, self._svg = [], [], None, None, 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "svg":
            self._svg += 1
        if self._svg:
            return
        if tag == "table":
            self.tables.append([])
            self.ids.append(a.get("id"))
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = {"value": a.get("data-value"), "text": ""}

    def handle_endtag(self, tag):
        if tag == "svg":
            self._svg -= 1
            return
        if self._svg:
            return
        if tag in ("td", "th") and self._cell is not None:
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1].append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._cell is not None and not self._svg:
            self._cell["text"] += data


def tables(dom: str) -> Tables:
    t = Tables()
    t.feed(dom)
    return t


def test_report_html_in_chromium(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["fuse", str(REPO / "sample_logs" / "copter_short.bin"),
                                   "-o", str(out), "--report", "-q"])
    assert res.exit_code == 0, res.output
    shot, dom, console = render((out / "report.html").as_uri(), tmp_path, "report")
    # Bokeh's own info line ("document idle at ... ms") is the only console message
    assert [c for c in console if '"[bokeh ' not in c] == [], console
    assert not_blank(shot) > 0.03
    s = json.loads((out / "summary.json").read_text())
    t = tables(dom)
    summ = next(tb for tb in t.tables if tb and tb[0][0]["text"] == "model")   # the summary table
    kv = {r[0]["text"]: r[1]["text"] for r in summ}
    assert kv["model"] == "paper+bias (smoothed)"
    assert kv["scored against"] == "truth"
    assert kv["RMS fused, m"] == f"{s['scores']['rms_m']['fused']:.3f}"
    assert kv["RMS baro only, m"] == f"{s['scores']['rms_m']['baro']:.3f}"
    assert kv["mean NIS"] == f"{s['consistency']['mean_nis']:.3f}"
    assert dom.count('id="bk-seg-1"') == 1 and "<img class=\"fig\"" not in dom   # figures, not PNGs
    assert re.search(r"baro to AMSL offset, m</th><td[^>]*>" + f"{s['datum']['baro_to_amsl_m']:.3f}", dom)


def test_index_html_in_chromium(tmp_path):
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    logs = tmp_path / "logs"
    for seed in (1, 2):
        write_sim(simulate("copter", duration_s=80, seed=seed), logs / f"f{seed}.csv")
    (logs / "broken.bin").write_bytes(b"\xa3\x95\x80 not really a log" * 4)
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["batch", str(logs), "-o", str(out), "--jobs", "2", "-q"])
    assert res.exit_code == 3, res.output            # the broken log
    with open(out / "summary.csv", newline="") as f:
        want = {r["path"]: r for r in csv.DictReader(f)}
    shot, dom, console = render((out / "index.html").as_uri(), tmp_path, "index", (1300, 700))
    assert console == [], console
    assert not_blank(shot) > 0.02
    t = tables(dom)
    rows = t.tables[t.ids.index("logs")]
    head = [c["text"] for c in rows[0]]
    assert head[:3] == ["status", "log", "altitude"]
    col = {h: i for i, h in enumerate(head)}
    body = rows[2:]                                    # row 1: the per-column filters
    assert len(body) == len(want) == 3
    for r in body:
        w = want[r[col["log"]]["value"]]
        assert r[col["status"]]["value"] == w["status"]
        for h, key in (("RMS fused, m", "rms_fused_m"), ("RMS baro, m", "rms_baro_m"),
                       ("mean NIS", "mean_nis")):
            c = r[col[h]]
            if w[key] == "":
                assert c["value"] in ("", None)
            else:
                assert float(c["value"]) == float(w[key])
                assert c["text"] == f"{float(w[key]):.3f}"
        assert r[col["updates"]]["text"] == w["updates"]
        assert r[col["log"]]["text"] == Path(w["path"]).name      # relative to the common folder
        if w["status"] == "error":
            assert r[col["failed checks / error"]]["text"] == w["error"]
    assert dom.count("<svg") >= 2                      # a thumbnail per processed log
    assert dom.count('href="') == 2 and "report.html" in dom
    # #sort=-N opens it sorted by column N, descending (the script runs in the browser)
    _, dom2, console2 = render((out / "index.html").as_uri() + f"#sort=-{col['RMS fused, m']}",
                               tmp_path, "sorted", (1300, 700))
    assert console2 == []
    got = [r[col["RMS fused, m"]]["value"] for r in tables(dom2).tables[0][2:]]
    vals = [float(v) for v in got if v]
    assert vals == sorted(vals, reverse=True) and len(vals) == 2
