"""fit pipeline and CLI on synthetic logs with known truth (AlignedInputs and canonical CSV)."""
import json

import numpy as np
import pytest
from click.testing import CliRunner

from baroins_cli.align import AlignedInputs
from baroins_cli.cli import cli
from baroins_cli.config import load_config
from baroins_cli.core.gauss_markov import GaussMarkov2, simulate
from baroins_cli.errors import InputError
from baroins_cli.pipeline.fit import fit, run_fit

G = 9.80665
MODEL = GaussMarkov2(4.0, 0.1, 0.3)
WHITE_STD = 0.5
A_PSD = 1e-3          # m^2/s^3
T_STILL = 60.0        # on the ground first


def synthetic(duration_s=1800.0, seed=0, ref_gap=(900.0, 920.0), with_ref=True, t0=100.0):
    """IMU at 20 Hz, baro at 10 Hz, reference at 5 Hz; baro = truth + GM2 + white + datum."""
    rng = np.random.default_rng(seed)
    dt_i = 0.05
    t_i = t0 + np.arange(int(duration_s / dt_i)) * dt_i
    tt = t_i - t0
    # altitude: ground, smooth climb to 40 m, hover with slow waves, back down 120 s before the end
    up = np.clip((tt - T_STILL) / 40.0, 0, 1)
    down = np.clip((duration_s - 120.0 - tt) / 40.0, 0, 1)
    h = 40.0 * (3 * up ** 2 - 2 * up ** 3) * (3 * down ** 2 - 2 * down ** 3)
    h += np.where((tt > T_STILL + 40) & (tt < duration_s - 160), 3.0 * np.sin(2 * np.pi * tt / 60.0), 0)
    acc = np.gradient(np.gradient(h, dt_i), dt_i)
    flying = h > 0.05
    f_down = (-G - acc + np.sqrt(A_PSD / dt_i) * rng.standard_normal(len(t_i))
              + np.where(flying, 1.0 * rng.standard_normal(len(t_i)), 0.0))
    t_b = t_i[::2]
    h_b = h[::2]
    e = simulate(MODEL, len(t_b), 0.1, rng)[:, 0] + WHITE_STD * rng.standard_normal(len(t_b))
    alt_b = h_b + e + 312.0
    t_r, alt_r = t_i[::4], h[::4] + 0.0
    if ref_gap is not None:
        keep = ~((t_r - t0 > ref_gap[0]) & (t_r - t0 < ref_gap[1]))
        t_r, alt_r = t_r[keep], alt_r[keep]
    ai = AlignedInputs(t_s=t_i, f_down_mps2=f_down, t_baro_s=t_b, alt_baro_m=alt_b,
                       t_ref_s=t_r if with_ref else None, alt_ref_m=alt_r if with_ref else None,
                       sources={"baro": "sim baro", "ref": "sim ref", "imu": "sim imu"})
    return ai, dict(t_i=t_i, f_down=f_down, t_b=t_b, alt_b=alt_b, t_r=t_r, alt_r=alt_r)


@pytest.fixture(scope="module")
def run():
    ai, _ = synthetic()
    return fit(ai, None, method="acf", both=True)


def test_fit_recovers_model_and_accelerometer(run):
    f = run.fit
    for name, truth in (("sigma2_m2", 4.0), ("beta_per_s", 0.1), ("omega_rad_per_s", 0.3),
                        ("white_noise_std_m", WHITE_STD)):
        est = getattr(f, name)
        assert abs(est - truth) < 4 * f.se[name], (name, est, f.se[name])
    assert f.method == "acf" and f.order == 2
    assert run.other is not None and run.other.method == "mle"
    assert run.errors.datum_offset_m == pytest.approx(312.0, abs=1.0)
    # Allan deviation over the automatically found pre-take-off stationary segment
    a = run.accel
    assert a.segment_source == "auto"
    assert 100.0 <= a.segment_s[0] and a.segment_s[1] <= 100.0 + T_STILL
    assert a.segment_s[1] - a.segment_s[0] > 40.0
    assert a.psd_m2_per_s3 == pytest.approx(A_PSD, rel=0.2)


def test_reference_gap_is_never_bridged(run):
    t = run.errors.t_s - 100.0
    assert not np.any((t > 900.0) & (t < 920.0))
    assert len(run.errors.segments()) == 2


def test_written_toml_round_trips_exactly(run, tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(run.to_toml())
    cfg = load_config(p)
    be = cfg["baro_error"]
    assert be["sigma2_m2"] == run.fit.sigma2_m2
    assert be["beta_per_s"] == run.fit.beta_per_s
    assert be["omega_rad_per_s"] == run.fit.omega_rad_per_s
    assert be["white_noise_std_m"] == run.fit.white_noise_std_m
    assert cfg["accelerometer"]["psd_m2_per_s3"] == run.accel.psd_m2_per_s3
    # the filter section is carried over from the input config (here the defaults)
    assert cfg["filter"]["model"] == "paper+bias" and cfg["filter"]["smooth"] is True
    text = p.read_text()
    assert text.startswith("# Written by baroins")
    assert "95 % CI" in text


def test_segment_choice_flying_and_window():
    ai, _ = synthetic(duration_s=900.0, ref_gap=None, seed=1)
    r = fit(ai, None, method="acf", segment="flying")
    t = r.errors.t_s - 100.0
    assert t.min() > T_STILL - 5 and t.max() < 900.0 - 120.0 + 5.0
    r2 = fit(ai, None, method="acf", start_s=400.0, end_s=800.0)
    assert r2.errors.t_s.min() >= 400.0 and r2.errors.t_s.max() <= 800.0
    assert r2.settings["start_s"] == 400.0


def test_first_order_option_and_detrend():
    ai, _ = synthetic(duration_s=900.0, ref_gap=None, seed=2)
    r = fit(ai, None, method="acf", first_order=True, detrend=True)
    assert r.fit.order == 1 and r.fit.omega_rad_per_s == 0.0
    assert r.config_dict()["baro_error"]["omega_rad_per_s"] == 0.0
    assert r.errors.trend_m_per_s != 0.0


def test_no_reference_and_too_short_are_input_errors():
    ai, _ = synthetic(duration_s=300.0, with_ref=False)
    with pytest.raises(InputError, match=r"has no reference altitude \(GPS, RTK, truth\): fit needs one"):
        fit(ai, None, method="acf")
    ai, _ = synthetic(duration_s=6.0, ref_gap=None)
    with pytest.raises(InputError, match="too short"):
        fit(ai, None, method="acf")


def _write_csv(path, d, with_ref=True):
    t_i, t_b, t_r = d["t_i"], d["t_b"], d["t_r"]
    b = dict(zip(np.round(t_b, 6), d["alt_b"]))
    r = dict(zip(np.round(t_r, 6), d["alt_r"]))
    lines = ["time_s,acc_down_mps2,baro_alt_m" + (",ref_alt_m" if with_ref else "") + ",lat_deg"]
    for i, (t, f) in enumerate(zip(t_i, d["f_down"])):
        k = round(t, 6)
        row = [f"{t:.3f}", f"{f:.6f}", f"{b[k]:.4f}" if k in b else ""]
        if with_ref:
            row.append(f"{r[k]:.4f}" if k in r else "")
        row.append("47.0" if i == 0 else "")
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n")


def test_cli_fit_csv_writes_toml_json_and_plot(tmp_path):
    _, d = synthetic(duration_s=600.0, ref_gap=None, seed=3)
    log = tmp_path / "flight.csv"
    _write_csv(log, d)
    out, png = tmp_path / "mine.toml", tmp_path / "fit.png"
    res = CliRunner().invoke(cli, ["fit", str(log), "-o", str(out), "--json", "--plot", str(png),
                                   "--method", "both"])
    assert res.exit_code == 0, res.output
    j = json.loads(res.output)
    # both: the default method (mle, the state-space likelihood) and the ACF fit beside it
    assert j["method"] == "mle" and j["other_method"]["method"] == "acf"
    cfg = load_config(out)
    assert cfg["baro_error"]["beta_per_s"] == j["config"]["baro_error"]["beta_per_s"]
    assert cfg["baro_error"]["sigma2_m2"] == j["baro_error"]["sigma2_m2"]
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert j["accelerometer"]["allan"]["estimated"] is True
    # the table for people
    res = CliRunner().invoke(cli, ["fit", str(log), "--method", "acf", "--first-order"])
    assert res.exit_code == 0, res.output
    assert "first order" in res.output and "omega_rad_per_s" in res.output


def test_cli_errors_exit_3_with_one_line(tmp_path):
    _, d = synthetic(duration_s=120.0, ref_gap=None, seed=4)
    log = tmp_path / "noref.csv"
    _write_csv(log, d, with_ref=False)
    res = CliRunner().invoke(cli, ["fit", str(log), "--method", "acf"])
    assert res.exit_code == 3
    assert res.output.startswith("Error: ") and "has no reference altitude (GPS, RTK, truth): fit needs one" in res.output
    assert len(res.output.strip().splitlines()) == 1
    res = CliRunner().invoke(cli, ["fit", str(tmp_path / "missing.bin")])
    assert res.exit_code == 3 and "does not exist" in res.output


def test_cli_help_has_an_example():
    res = CliRunner().invoke(cli, ["fit", "--help"])
    assert res.exit_code == 0
    assert "baroins fit flight.bin -o configs/mine.toml" in res.output


def test_run_fit_returns_the_json_dict(tmp_path):
    ai, _ = synthetic(duration_s=600.0, ref_gap=None, seed=5)
    d = run_fit(ai, None, tmp_path / "o.toml", method="mle")
    assert d["baro_error"]["method"] == "mle"
    assert d["outputs"]["toml"].endswith("o.toml")
    json.dumps(d)   # JSON-able


def test_given_stationary_segment_is_used_and_reported():
    ai, _ = synthetic(duration_s=600.0, ref_gap=None, seed=6)
    r = fit(ai, None, method="acf", stationary_s=(110.0, 140.0))
    a = r.accel
    assert a.segment_source == "given"
    assert 110.0 <= a.segment_s[0] < a.segment_s[1] <= 140.0
    assert a.psd_m2_per_s3 == pytest.approx(A_PSD, rel=0.25)
    assert r.to_json()["accelerometer"]["segment_s"] == list(a.segment_s)
    # too short a given segment: not estimated, the reason says what to do, config value kept
    r = fit(ai, None, method="acf", stationary_s=(110.0, 113.0))
    assert r.accel.allan is None and "--stationary" in r.accel.reason
    assert r.config_dict()["accelerometer"]["psd_m2_per_s3"] == load_config()["accelerometer"]["psd_m2_per_s3"]


def test_config_file_settings_apply_and_command_line_overrides(tmp_path):
    ai, _ = synthetic(duration_s=600.0, ref_gap=None, seed=7)
    c = tmp_path / "c.toml"
    c.write_text('[fit]\nfirst_order = true\nmax_lag_s = 30.0\n[filter]\nmodel = "paper+bias"\n')
    r = fit(ai, c, method="acf")
    assert r.fit.order == 1 and r.model.max_lag_s == 30.0
    cd = r.config_dict()
    assert cd["filter"]["model"] == "paper+bias"          # carried over from -c
    assert cd["fit"]["first_order"] is True
    r = fit(ai, c, first_order=False, method="acf")
    assert r.fit.order == 2 and r.fit.method == "acf"


def test_cli_too_short_exits_3(tmp_path):
    _, d = synthetic(duration_s=8.0, ref_gap=None, seed=8)
    log = tmp_path / "short.csv"
    _write_csv(log, d)
    res = CliRunner().invoke(cli, ["fit", str(log), "--method", "acf"])
    assert res.exit_code == 3, res.output
    assert res.output.startswith("Error: ") and "too short" in res.output
    res = CliRunner().invoke(cli, ["fit", str(log), "--stationary", "abc"])
    assert res.exit_code == 2 and "START:END" in res.output


def test_segment_stationary_uses_only_ground_samples():
    ai, _ = synthetic(duration_s=600.0, ref_gap=None, seed=9)
    r = fit(ai, None, method="acf", segment="stationary")
    t = r.errors.t_s - 100.0
    # on the ground before take-off (60 s) and after landing (last 120 s, margin 2 s)
    assert np.all((t < T_STILL + 1.0) | (t > 600.0 - 120.0 - 1.0))
    assert len(r.errors.segments()) == 2
    assert r.settings["segment"] == "stationary"
