"""report.html's interactive figures and index.html in a real headless Chromium, driven over
the DevTools protocol (tools/chromium_cdp.py: a pipe, no driver, no download): the figures
render (canvases exist), nothing but Bokeh's own info line reaches the console, the page
asks for nothing over a network, a scripted box zoom changes the x range, a log with a
logging gap gets one tab per segment, index.html's per-column filter hides rows.  Skips only
when no Chromium exists (.ci/run installs Debian's)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from tools.chromium_cdp import Browser, find_chromium

pytestmark = pytest.mark.skipif(find_chromium() is None,
                                reason="no chromium (apt-get install chromium)")

#: every canvas of the page, through Bokeh's shadow roots
CANVASES = """(function(){
  function all(root, out){ root.querySelectorAll('canvas').forEach(function(c){ out.push(c); });
    root.querySelectorAll('*').forEach(function(e){ if (e.shadowRoot) all(e.shadowRoot, out); });
    return out; }
  return all(document, []).map(function(c){ var r = c.getBoundingClientRect();
    return [r.left, r.top, r.width, r.height]; });
})()"""
IDLE = "window.baroins && baroins.ready && baroins.idle()"


def _problems(console):
    """Console lines other than Bokeh's info ("[bokeh 3.x] document idle at ...")."""
    return [c for c in console if not re.match(r"console\.(info|log): \[bokeh [\d.]+\]", c)]


@pytest.fixture(scope="module")
def gap_report(tmp_path_factory):
    """A 200-s simulated copter (CSV) with 30 s of every sensor cut out at 80-110 s, camera
    triggers every 10 s: fused with --report --events."""
    from baroins_cli.sim.camera import add_camera_triggers
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    d = tmp_path_factory.mktemp("gaplog")
    r = simulate("copter", duration_s=200, seed=4)
    add_camera_triggers(r, 10.0)
    log = write_sim(r, d / "gap.csv")[0]
    df = pd.read_csv(log)
    cut = df.time_s.between(80, 110)
    sensors = [c for c in df.columns if c not in ("time_s", "camera_image", "lat_deg")]
    df.loc[cut, sensors] = np.nan                 # every sensor silent, the camera logs on
    df = df[~cut | df.camera_image.notna()]
    df.to_csv(log, index=False)
    out = d / "out"
    res = CliRunner().invoke(cli, ["fuse", str(log), "-o", str(out), "--report", "--events", "-q"])
    assert res.exit_code == 0, res.output
    return out


def test_report_renders_offline_and_zooms(gap_report):
    page_path = gap_report / "report.html"
    html = page_path.read_text()
    assert html.count("<script src=") == 0          # Bokeh inlined: a self-contained page
    with Browser() as b:
        page = b.open(page_path.as_uri(), 1400, 1000)
        page.wait_for(IDLE, 60)
        canv = page.eval(CANVASES)
        big = [c for c in canv if c[2] > 500 and c[3] >= 300]
        assert len(canv) >= 6 and big, canv           # overview + 5 panels of the shown tab
        # nothing over a network: only the page itself (and data: URLs) was asked for
        assert all(u.startswith(("file:", "data:")) for u in page.requests), page.requests
        # two segments (the 30-s gap): a tab each, the first one shown
        n_tabs = page.eval("document.querySelectorAll('.seg-tabs button').length")
        assert n_tabs == 2 and page.eval("Bokeh.documents.length") == 2   # overview + tab 1
        x0 = page.eval("(function(){var r = baroins.model('x_seg1');"
                       " return [r.start, r.end];})()")
        assert x0[0] == pytest.approx(1.0, abs=0.2) and 75 < x0[1] < 80
        # a box zoom dragged across the middle third of the altitude panel
        left, top, w, h = big[0]
        page.eval(f"window.scrollTo(0, {top - 100})")
        left, top, w, h = [c for c in page.eval(CANVASES) if c[2] > 500 and c[3] >= 300][0]
        y = top + h / 2
        page.mouse("mouseMoved", left + 0.35 * w, y)
        page.mouse("mousePressed", left + 0.35 * w, y, button="left", clickCount=1)
        for f in (0.4, 0.5, 0.6):
            page.mouse("mouseMoved", left + f * w, y + 20, button="left", buttons=1)
        page.mouse("mouseReleased", left + 0.6 * w, y + 20, button="left", clickCount=1)
        page.wait_for("baroins.model('x_seg1').end < " + str(x0[1] - 10), 10)
        x1 = page.eval("(function(){var r = baroins.model('x_seg1');"
                       " return [r.start, r.end];})()")
        assert x0[0] < x1[0] < x1[1] < x0[1] and x1[1] - x1[0] < 0.4 * (x0[1] - x0[0])
        # the second tab: its own time axis, after the gap
        page.eval("document.querySelectorAll('.seg-tabs button')[1].click()")
        page.wait_for("Bokeh.documents.length === 3 && baroins.idle()", 30)
        x2 = page.eval("(function(){ var r = baroins.model('x_seg2');"
                       " return [r.start, r.end]; })()")
        assert x2 is not None and 110 < x2[0] < 112 and x2[1] > 195
        assert _problems(page.console) == [], page.console
        page.screenshot(gap_report / "shot.png", full_page=True)
    assert (gap_report / "shot.png").stat().st_size > 50_000


def test_report_page_tells_its_segments_and_decimation(gap_report):
    html = (gap_report / "report.html").read_text()
    assert "2 segments (split at logging gaps longer than filter.max_gap_s" in html
    assert "Decimated for display" in html and "min" in html
    assert re.search(r"<td>segment 2</td><td class=\"num\">11\d\.\d</td>", html)
    ev = pd.read_csv(gap_report / "events.csv")
    inside = ev.note.isna()
    assert (~inside).sum() >= 2                 # the triggers inside the cut are flagged
    assert set(ev.note.dropna()) == {"in a logging gap"}
    assert ev.time_s[~inside].between(80, 110).all()


def test_batch_index_filter_and_shared_asset(tmp_path):
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    logs = tmp_path / "logs"
    for seed in (1, 2, 3):                # DataFlash: the vehicle and the date are logged
        write_sim(simulate("copter", duration_s=80, seed=seed), logs / f"f{seed}.bin")
    (logs / "broken.bin").write_bytes(b"\xa3\x95\x80 not a log" * 4)
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["batch", str(logs), "-o", str(out), "--jobs", "2", "-q"])
    assert res.exit_code == 3, res.output
    asset = next(out.glob("bokeh-*.min.js"))            # beside index.html
    reps = sorted(out.glob("*/report.html"))
    assert len(reps) == 3
    for rp in reps:
        h = rp.read_text()
        assert f'<script src="../{asset.name}"></script>' in h
        assert rp.stat().st_size < 600_000            # no Bokeh inside: the shared file has it
    with Browser() as b:
        page = b.open(reps[0].as_uri(), 1400, 900)
        page.wait_for(IDLE, 60)
        assert len(page.eval(CANVASES)) >= 5
        assert _problems(page.console) == []
        page = b.open((out / "index.html").as_uri(), 1400, 800)
        head = page.eval("Array.from(document.querySelectorAll('#logs thead tr')[0].cells)"
                         ".map(function(c){ return c.textContent; })")
        for col in ("status", "log", "altitude", "vehicle", "date (UTC)", "duration",
                    "failed checks / error"):
            assert col in head
        ci = head.index("log")
        page.eval(f"(function(){{ var i = document.querySelector('tr.filters input[data-col=\"{ci}\"]');"
                  " i.value = 'f2'; i.dispatchEvent(new Event('input')); })()")
        vis = page.eval("Array.from(document.querySelectorAll('#logs tbody tr'))"
                        ".filter(function(r){ return r.style.display !== 'none'; })"
                        ".map(function(r){ return r.cells[%d].textContent; })" % ci)
        assert vis == ["f2.bin"]
        ri = head.index("RMS fused, m")
        page.eval(f"(function(){{ var i = document.querySelector('tr.filters input[data-col=\"{ci}\"]');"
                  " i.value = ''; i.dispatchEvent(new Event('input'));"
                  f" var j = document.querySelector('tr.filters input[data-col=\"{ri}\"]');"
                  " j.value = '> 0'; j.dispatchEvent(new Event('input')); })()")
        n = page.eval("Array.from(document.querySelectorAll('#logs tbody tr'))"
                      ".filter(function(r){ return r.style.display !== 'none'; }).length")
        assert n == 3                                  # the broken log has no RMS
        dv = page.eval("Array.from(document.querySelectorAll('#logs tbody tr'))"
                       f".map(function(r){{ return r.cells[{head.index('vehicle')}].textContent; }})")
        assert sorted(dv) == ["", "copter", "copter", "copter"]
        # the error cell wraps inside the page: the table fits 1400 px
        w = page.eval("document.getElementById('logs').getBoundingClientRect().right")
        assert w <= 1400
        assert page.console == []
    rows = json.loads((out / "summary.json").read_text())["logs"]
    assert {r["status"] for r in rows} == {"ok", "error"}


def test_batch_no_report(tmp_path):
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    logs = tmp_path / "logs"
    write_sim(simulate("copter", duration_s=80, seed=1), logs / "f.csv")
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["batch", str(logs), "-o", str(out), "--jobs", "1", "-q",
                                   "--no-report"])
    assert res.exit_code == 0, res.output
    assert not list(out.glob("*/report.html")) and not list(out.glob("bokeh-*.min.js"))
    assert (out / "index.html").is_file()
