"""CSV clocks that are not seconds: a unit error names [csv] time_scale; a jump splits the log
(the longest piece is kept, with a note)."""
from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

import hostile_logs as H
from baroins_cli.cli import cli
from baroins_cli.errors import InputError
from baroins_cli.io import read_log
from baroins_cli.io.common import ReadOptions


@pytest.fixture(scope="module")
def clean_csv(tmp_path_factory):
    d = tmp_path_factory.mktemp("clock")
    b = H.log_bytes(H.short_sim(seed=11), "csv")
    (d / "clean.csv").write_bytes(b)
    return d, b


_one_error = H.one_error


@pytest.mark.parametrize("factor, unit, fix", [(1e6, "microseconds", "time_scale = 1e-06"),
                                               (1e3, "milliseconds", "time_scale = 0.001")])
def test_time_unit_detected(clean_csv, tmp_path, factor, unit, fix):
    d, b = clean_csv
    p = tmp_path / "t.csv"
    p.write_bytes(H.csv_with_time(b, lambda t: t * factor))
    with pytest.raises(InputError, match=unit):
        read_log(p)
    r = CliRunner().invoke(cli, ["fuse", str(p), "-o", str(tmp_path / "o"), "--no-plots"])
    _one_error(r, 3, unit, "[csv] " + fix)
    # the advised setting reads it, with the same clock as the original
    fs = read_log(p, ReadOptions(csv_time_scale=1.0 / factor))
    np.testing.assert_allclose(fs.get("baro").t_s, read_log(d / "clean.csv").get("baro").t_s,
                               rtol=1e-12, atol=1e-9)


def test_time_scale_overflow_refused(clean_csv, tmp_path):
    d, _ = clean_csv
    cfg = tmp_path / "c.toml"
    cfg.write_text("[csv]\ntime_scale = 1e300\n")
    r = CliRunner().invoke(cli, ["fuse", str(d / "clean.csv"), "-c", str(cfg), "-o",
                                 str(tmp_path / "o"), "--no-plots"])
    assert r.exit_code in (2, 3) and "time_scale" in r.output and "Traceback" not in r.output


def test_jump_keeps_the_longest_piece(clean_csv, tmp_path):
    d, b = clean_csv
    p = tmp_path / "jump.csv"
    # a +1e6 s jump 20 s into an 80 s log: the 60 s after it are kept
    p.write_bytes(H.csv_with_time(b, lambda t: np.where(t > t[0] + 20.0, t + 1e6, t)))
    fs = read_log(p)
    t = fs.get("baro").t_s
    t0 = read_log(d / "clean.csv").get("baro").t_s
    assert t[0] > 1e6 and len(t) == np.count_nonzero(t0 > t0[0] + 20.0)
    assert "time jumps by more than 3600 s" in fs.damage.summary()
    from baroins_cli.pipeline.fuse import fuse

    run = fuse(p)
    a = run.result.alt_fused_m
    assert np.isfinite(a).all() and run.summary["consistency"]["mean_nis"] is not None
    base = np.interp(run.result.t_s, fs.get("baro").t_s, fs.get("baro").column("alt_m"))
    assert np.max(np.abs(a - base)) < 10.0


@pytest.mark.parametrize("scale, words", [(1e-3, "Hz"), (1e-6, "Hz")])
def test_time_scale_that_squeezes_the_flight_refused(clean_csv, tmp_path, scale, words):
    """Before: [csv] time_scale = 0.001 on a clock in seconds squeezed an 80-s flight into
    0.08 s (IMU at 100 kHz) and fused it (RMS 11.6 m where the baro had 2.09 m)."""
    d, _ = clean_csv
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[csv]\ntime_scale = {scale!r}\n")
    r = CliRunner().invoke(cli, ["fuse", str(d / "clean.csv"), "-c", str(cfg), "-o",
                                 str(tmp_path / "o"), "--no-plots"])
    _one_error(r, 3, words, "[csv] time_scale = 1 ", f"(now {scale:g})")
    assert not (tmp_path / "o").exists()


def test_impossible_vertical_speed_refused(clean_csv, tmp_path):
    """A baro-only CSV at 10 Hz with its clock in ms read as s x 1e-3 x 1e-3: 10 kHz rows
    (a rate some sensor could have) but the climb at thousands of m/s."""
    d, b = clean_csv
    fs = read_log(d / "clean.csv")
    baro = fs.get("baro")
    p = tmp_path / "baro.csv"
    rows = ["time_s,baro_alt_m"] + [f"{float(t) * 1e3!r},{float(h)!r}" for t, h in
                                    zip(baro.t_s[::2], baro.column("alt_m")[::2])]
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(InputError, match=r"m/s, more than 300 m/s.*time_scale = 0.001 \(now 1e-06\)"):
        read_log(p, ReadOptions(csv_time_scale=1e-6))
    fs2 = read_log(p, ReadOptions(csv_time_scale=1e-3))       # the advised one reads it
    assert len(fs2.get("baro")) == len(rows) - 1
