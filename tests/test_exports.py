"""fuse's analyst exports: camera triggers read in every format (simulate --camera-interval),
events.csv (the fused altitude at each trigger, against fused.csv and the simulator's truth),
track.kml / track.gpx validated by parsing them, --units ft, the header's log facts."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli

FT = 0.3048
INTERVAL_S = 7.0


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """One simulated 150-s copter flight with a camera trigger every 7 s in the air, written
    in all four formats (the same flight)."""
    from baroins_cli.sim.camera import add_camera_triggers
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    d = tmp_path_factory.mktemp("survey")
    r = simulate("copter", duration_s=150, seed=5)
    trig = add_camera_triggers(r, INTERVAL_S)
    paths = {ext: write_sim(r, d / f"s.{ext}")[0] for ext in ("bin", "ulg", "tlog", "csv")}
    return r, trig, paths


def test_simulate_camera_interval_option(tmp_path):
    res = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "a.bin"), "--duration", "100",
                                   "--camera-interval", "5", "-q"])
    assert res.exit_code == 0, res.output
    from baroins_cli.io import read_log

    ev = read_log(tmp_path / "a.bin").all("event")
    assert len(ev) == 1 and len(ev[0]) >= 8
    assert np.allclose(np.diff(ev[0].t_s), 5.0)
    bad = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "b.bin"), "--duration", "100",
                                   "--camera-interval", "0"])
    assert bad.exit_code == 2 and "--camera-interval must be > 0" in bad.output


@pytest.mark.parametrize("ext", ["bin", "ulg", "tlog", "csv"])
def test_camera_triggers_read_in_every_format(survey, ext):
    from baroins_cli.align import align
    from baroins_cli.io import read_log

    r, trig, paths = survey
    inp = align(read_log(paths[ext]), None, need=("imu", "baro"))
    assert len(trig) == int((trig[-1] - trig[0]) / INTERVAL_S) + 1 >= 10
    np.testing.assert_allclose(inp.events.t_s, trig, atol=1e-6)     # us clocks
    assert list(inp.events.label) == [f"CAM {k}" for k in range(1, len(trig) + 1)]
    if ext != "csv":                    # the CSV carries no horizontal track
        assert inp.track is not None and len(inp.track.t_s) > 100
        assert np.ptp(inp.track.lat_deg) > 0 and np.ptp(inp.track.lon_deg) > 0


def test_events_csv_is_the_fused_altitude_at_each_trigger(survey, tmp_path):
    r, trig, paths = survey
    out = tmp_path / "o"
    res = CliRunner().invoke(cli, ["fuse", str(paths["bin"]), "-o", str(out), "--events",
                                   "--no-plots", "-q"])
    assert res.exit_code == 0, res.output
    ev = pd.read_csv(out / "events.csv")
    fz = pd.read_csv(out / "fused.csv")
    assert list(ev.columns) == ["time_s", "time_utc", "label", "alt_fused_m", "alt_fused_std_m",
                                "alt_fused_amsl_m", "vz_fused_mps", "lat_deg", "lon_deg", "note"]
    np.testing.assert_allclose(ev.time_s, trig, atol=1e-6)
    # a second implementation: numpy's interpolation of fused.csv's columns
    for c in ("alt_fused_m", "alt_fused_std_m", "alt_fused_amsl_m", "vz_fused_mps"):
        np.testing.assert_allclose(ev[c], np.interp(ev.time_s, fz.time_s, fz[c]), rtol=0,
                                   atol=1e-9 * (1 + np.abs(ev[c]).max()))
    # against the simulator's truth: the fused AMSL altitude within 3 sigma at the triggers
    tr = pd.read_csv(paths["bin"].with_name("s.truth.csv"))
    truth = np.interp(ev.time_s, tr.time_s, tr.alt_m)
    z = (ev.alt_fused_amsl_m - truth) / ev.alt_fused_std_m
    assert np.abs(z).max() < 3.5 and np.abs(ev.alt_fused_amsl_m - truth).max() < 4.0
    assert ev.note.isna().all()
    assert ev.time_utc[0].startswith("2026-01-01T00:0") and ev.time_utc[0].endswith("Z")
    # the position: the GPS fix interpolated, near the truth's track
    ref = r.series.get("ref").data
    np.testing.assert_allclose(ev.lat_deg, np.interp(ev.time_s, ref.t_s, ref.lat_deg), atol=1e-7)


def test_units_ft(survey, tmp_path):
    r, trig, paths = survey
    out = tmp_path / "ft"
    res = CliRunner().invoke(cli, ["fuse", str(paths["csv"]), "-o", str(out), "--events",
                                   "--units", "ft", "--no-plots"])
    assert res.exit_code == 0, res.output
    fz = pd.read_csv(out / "fused.csv")
    # the metre columns stay as docs/design.md names them, first; the feet ones after them
    names = list(fz.columns)
    assert names[:2] == ["time_s", "alt_fused_m"] and names.index("alt_fused_ft") > names.index("status")
    for m, f in (("alt_fused_m", "alt_fused_ft"), ("alt_fused_std_m", "alt_fused_std_ft"),
                 ("alt_baro_m", "alt_baro_ft"), ("alt_fused_amsl_m", "alt_fused_amsl_ft")):
        np.testing.assert_allclose(fz[f] * FT, fz[m], rtol=1e-10)
    np.testing.assert_allclose(fz.vz_fused_fpm * FT / 60.0, fz.vz_fused_mps, rtol=1e-10, atol=1e-12)
    ev = pd.read_csv(out / "events.csv")
    np.testing.assert_allclose(ev.alt_fused_amsl_ft * FT, ev.alt_fused_amsl_m, rtol=1e-10)
    import json
    s = json.loads((out / "summary.json").read_text())
    rms = s["scores"]["rms_m"]
    line = [ln for ln in res.output.splitlines() if "RMS vs" in ln][0]
    assert f"fused {rms['fused'] / FT:.3f} ft, baro {rms['baro'] / FT:.3f} ft" in line


def _kml_coords(root):
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    lines = root.findall(".//k:LineString/k:coordinates", ns)
    pts = root.findall(".//k:Point/k:coordinates", ns)
    parse = lambda e: np.array([[float(x) for x in p.split(",")] for p in e.text.split()])  # noqa: E731
    return [parse(e) for e in lines], [parse(e)[0] for e in pts], ns


@pytest.mark.parametrize("fmt", ["kml", "gpx"])
def test_track_files_parse_and_hold_the_fused_track(survey, tmp_path, fmt):
    r, trig, paths = survey
    out = tmp_path / fmt
    res = CliRunner().invoke(cli, ["fuse", str(paths["ulg"]), "-o", str(out), "--track", fmt,
                                   "--events", "--no-plots", "-q"])
    assert res.exit_code == 0, res.output
    root = ET.parse(out / f"track.{fmt}").getroot()
    fz = pd.read_csv(out / "fused.csv")
    ref = r.series.get("ref").data
    t_gps = ref.t_s.to_numpy()
    t_gps = t_gps[(t_gps >= fz.time_s.iloc[0]) & (t_gps <= fz.time_s.iloc[-1])]
    want_alt = np.interp(t_gps, fz.time_s, fz.alt_fused_amsl_m)
    ev = pd.read_csv(out / "events.csv")
    if fmt == "kml":
        lines, pts, ns = _kml_coords(root)
        assert len(lines) == 1 and root.find(".//k:altitudeMode", ns).text == "absolute"
        c = lines[0]
        assert len(c) == len(t_gps)
        np.testing.assert_allclose(c[:, 2], want_alt, atol=0.006)           # cm in the file
        np.testing.assert_allclose(c[:, 1], np.interp(t_gps, ref.t_s, ref.lat_deg), atol=1e-7)
        assert len(pts) == len(trig)
        np.testing.assert_allclose([p[2] for p in pts], ev.alt_fused_amsl_m, atol=0.006)
    else:
        ns = {"g": "http://www.topografix.com/GPX/1/1"}
        assert root.tag == "{http://www.topografix.com/GPX/1/1}gpx" and root.get("version") == "1.1"
        segs = root.findall(".//g:trkseg", ns)
        assert len(segs) == 1
        pts = segs[0].findall("g:trkpt", ns)
        assert len(pts) == len(t_gps)
        ele = np.array([float(p.find("g:ele", ns).text) for p in pts])
        np.testing.assert_allclose(ele, want_alt, atol=0.006)
        t0 = pd.Timestamp(pts[0].find("g:time", ns).text)
        assert t0 == pd.Timestamp("2026-01-01", tz="UTC") + pd.to_timedelta(t_gps[0], "s").round("ms")
        wpt = root.findall("g:wpt", ns)
        assert [w.find("g:name", ns).text for w in wpt] == list(ev.label)


def test_track_without_position_is_refused(tmp_path):
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    log = write_sim(simulate("copter", duration_s=80, seed=1), tmp_path / "f.csv")[0]
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    res = CliRunner().invoke(cli, ["fuse", str(log), "-o", str(out), "--track", "gpx", "--no-plots"])
    assert res.exit_code == 3
    assert "--track needs the GPS's horizontal position" in res.output
    assert "Traceback" not in res.output
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]        # nothing half-written


def test_summary_log_section_and_header(survey):
    from baroins_cli.pipeline.fuse import fuse

    r, trig, paths = survey
    s = fuse(paths["bin"]).summary
    lg = s["log"]
    assert lg["vehicle"] == "copter" and lg["firmware"].startswith("baroins-sim")
    assert lg["duration_s"] == pytest.approx(149.95, abs=0.1)
    assert lg["place"] == {"lat_deg": round(r.series.get("ref").data.lat_deg.iloc[0], 3),
                           "lon_deg": round(r.series.get("ref").data.lon_deg.iloc[0], 3),
                           "source": "GPS"}
    assert s["log"]["parameters"] == {}              # the simulator logs none of KEY_PARAMS


@pytest.mark.slow
def test_hour_log_report_size_bounded(tmp_path):
    """report.html of an hour at 50 Hz (180 000 output epochs, as the benchmark's hour log)
    stays under 3 MB with Bokeh inlined: the figures are decimated per pixel column."""
    from baroins_cli.pipeline.fuse import run_fuse
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    log = write_sim(simulate("copter", duration_s=3600, seed=7, imu_rate_hz=50, baro_rate_hz=50),
                    tmp_path / "hour.bin", truth=False)[0]
    s = run_fuse(log, None, tmp_path / "o", plots=False, report=True)
    assert s["counts"]["epochs"] >= 179_000
    size = (tmp_path / "o" / "report.html").stat().st_size
    assert 1.3e6 < size <= 3e6, size          # bokeh.min.js is 1.27 MB of it
