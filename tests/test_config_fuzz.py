"""Config validation: every key has a type and a valid interval or set (config.RANGES); a
fuzz over every key with types, ranges and extremes gives either a valid config or one
line with exit 2, never a traceback; accepted extremes give a finite fused altitude."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.config import ECHO_CHARS, RANGES, SCHEMA, ConfigError, load_config

SHORT_BIN = Path(__file__).resolve().parents[1] / "sample_logs" / "copter_short.bin"
KEYS = [(s, k) for s, keys in SCHEMA.items() for k in keys]

#: TOML texts of hostile values (any key)
HOSTILE = ["0", "-1", "1", "1.5", "-0.0", "5e-324", "1e-300", "1e200", "1e300", "1" + "0" * 400,
           "-1" + "0" * 400, "inf", "-inf", "nan", "true", '"bogus"', '"' + "x" * 5000 + '"',
           "[]", "[1, 2]", "{}", "{a = 1}", "{a = {b = {c = 1}}}", "1979-05-27", '""']


def test_every_number_key_has_a_range_and_every_enum_its_values():
    for sec, key in KEYS:
        typ = SCHEMA[sec][key][0]
        if typ in (int, float):
            lo, hi = RANGES[f"{sec}.{key}"]
            assert lo <= hi
        default = SCHEMA[sec][key][1]
        if default is not None and typ is not dict:
            load_config(None, {sec: {key: default}})        # defaults are valid


def test_config_fuzz_every_key(tmp_path):
    p = tmp_path / "c.toml"
    n_ok = n_refused = 0
    for sec, key in KEYS:
        for v in HOSTILE:
            p.write_text(f"[{sec}]\n{key} = {v}\n")
            try:
                cfg = load_config(p)
            except ConfigError as e:
                n_refused += 1
                msg = e.message
                assert "\n" not in msg and len(msg) < 600, (sec, key, v, msg[:200])
                assert f"{sec}.{key}" in msg, (sec, key, v, msg)
                continue
            n_ok += 1
            val = cfg[sec][key]
            rng = RANGES.get(f"{sec}.{key}")
            if isinstance(val, float):
                assert math.isfinite(val) and rng[0] <= val <= rng[1]
            elif isinstance(rng, tuple) and isinstance(rng[0], str):
                assert val in rng
    assert n_refused > 10 * len(KEYS) and n_ok > 0


def test_refusal_is_one_line_exit_2_with_the_nearest_value(tmp_path):
    cases = {
        "[accelerometer]\nbias_psd_m2_per_s5 = -1\n": "nearest valid value is 0",
        "[baro_error]\nsigma2_m2 = 5e-324\n": "nearest valid value is 1e-06",
        "[filter]\nloop3_tau_s = 1e-9\n": "nearest valid value is 0.1",
        "[filter]\noutput_rate_hz = 1e7\n": "nearest valid value is 1000",
        "[input]\nref_source = \"bogus\"\n": "use one of auto, gps, rtk, mocap, vision, rangefinder, truth, csv",
        "[fit]\nsegment = \"bogus\"\n": "use one of all, flying, stationary",
        "[input]\nlat_deg = 1000\n": "nearest valid value is 90",
        "[csv]\ntime_scale = 1e-300\n": "nearest valid value is 1e-12",
        "[baro_error]\nbeta_per_s = " + "9" * 400 + "\n": "nearest valid value is 1000",
        "[filter]\nmax_gap_s = " + "[" * 3000 + "]" * 3000 + "\n": "too deeply",
        "[fit]\nmethod = \"" + "m" * 50_000 + "\"\n": "at most 200",
    }
    for text, words in cases.items():
        p = tmp_path / "c.toml"
        p.write_text(text)
        r = CliRunner().invoke(cli, ["fuse", str(SHORT_BIN), "-c", str(p), "-o",
                                     str(tmp_path / "o"), "--no-plots"])
        assert r.exit_code == 2, (text[:60], r.output[-300:])
        errs = [ln for ln in r.output.splitlines() if ln.startswith("Error:")]
        assert len(errs) == 1 and "Traceback" not in r.output
        assert words in errs[0], errs[0]
        assert len(errs[0]) < 400                              # echoes are cut
        assert not (tmp_path / "o").exists()


def test_echo_cut_to_80():
    with pytest.raises(ConfigError) as e:
        load_config(None, {"filter": {"model": "y" * 10_000}})
    assert "y" * (ECHO_CHARS + 1) not in e.value.message and len(e.value.message) < 400


def test_bom_accepted(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf[filter]\nmodel = \"paper\"\n")
    assert load_config(p)["filter"]["model"] == "paper"


@pytest.fixture(scope="module")
def fs():
    from baroins_cli.io import read_log

    return read_log(SHORT_BIN)


FUSE_SECTIONS = ("baro_error", "accelerometer", "filter")


@pytest.mark.parametrize("sec, key", [(s, k) for s, k in KEYS if s in FUSE_SECTIONS
                                      and SCHEMA[s][k][0] is float])
def test_accepted_extremes_fuse_to_finite_altitudes(fs, sec, key):
    from baroins_cli.errors import BaroinsError
    from baroins_cli.pipeline.fuse import fuse

    lo, hi = RANGES[f"{sec}.{key}"]
    for v in (lo, hi):
        try:
            run = fuse(fs, {sec: {key: v}, "filter": {"output_rate_hz": 0.0}
                            if key != "output_rate_hz" else {}} if sec != "filter" else
                       {sec: {key: v}})
        except BaroinsError as e:            # refused with a reason (exit 2/3): acceptable
            assert "\n" not in e.message
            continue
        a = run.result.alt_fused_m
        assert np.isfinite(a).all(), (sec, key, v)
        assert np.all(np.abs(a) < 1e5), (sec, key, v, np.nanmax(np.abs(a)))


@pytest.mark.parametrize("model", ["paper", "paper+bias", "loop3"])
@pytest.mark.parametrize("smooth", [True, False])
def test_omega_zero_first_order_everywhere(fs, model, smooth):
    """omega = 0 (what fit writes with first_order) used to raise ZeroDivisionError in the
    smoother: the first-order model's P^- is singular."""
    from baroins_cli.pipeline.fuse import fuse

    run = fuse(fs, {"baro_error": {"omega_rad_per_s": 0.0}}, model=model, smooth=smooth)
    a = run.result.alt_fused_m
    assert np.isfinite(a).all() and np.isfinite(run.result.alt_fused_std_m).all()
    base = run.result.alt_baro_m
    ok = np.isfinite(base)
    assert np.sqrt(np.mean((a[ok] - base[ok]) ** 2)) < 5.0         # follows the baro
