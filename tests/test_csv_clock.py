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


def _one_error(r, code, *words):
    assert r.exit_code == code, r.output
    errs = [ln for ln in r.output.splitlines() if ln.startswith("Error:")]
    assert len(errs) == 1 and "Traceback" not in r.output, r.output
    for w in words:
        assert w in errs[0], errs[0]
    return errs[0]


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
