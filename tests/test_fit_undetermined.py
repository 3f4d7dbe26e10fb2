"""A parameter the record cannot determine is never written as if it were an estimate.

sigma2/beta/omega whose 95 % interval is unbounded or spans more than 4 decades are artefacts
of the optimiser's bounds.  beta/omega then keep the input config's values (with a warning and
a TOML comment); an undetermined sigma2 (no usable variation at all) is exit 3, nothing written."""
from dataclasses import replace

from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.config import load_config
from baroins_cli.core.gm_fit import GaussMarkovFit
from baroins_cli.core.gm_fit import undetermined_parameters


def _fit(**ci):
    base = {"sigma2_m2": (1.0, 4.0), "beta_per_s": (0.01, 0.1), "omega_rad_per_s": (0.1, 0.2),
            "white_noise_std_m": (0.1, 0.3)}
    base.update(ci)
    return GaussMarkovFit("acf", 2, 2.0, 0.04, 0.17, 0.04, 0.2, base, {}, {"aic": 0.0}, 1000, 100.0, 0.1)


def test_undetermined_parameters_rules():
    assert undetermined_parameters(_fit()) == []
    assert undetermined_parameters(_fit(beta_per_s=(0.0, None))) == ["beta_per_s"]
    assert undetermined_parameters(_fit(sigma2_m2=(2e-98, 7e91))) == ["sigma2_m2"]
    assert undetermined_parameters(_fit(beta_per_s=(1e-5, 0.2))) == ["beta_per_s"]      # 4.3 decades
    assert undetermined_parameters(_fit(beta_per_s=(1e-4, 0.5))) == []                  # 3.7 decades
    # omega reaching 0 is the first-order model: a legitimate answer
    assert undetermined_parameters(_fit(omega_rad_per_s=(0.0, 0.18))) == []
    f1 = replace(_fit(omega_rad_per_s=(0.0, float("inf"))), order=1)
    assert undetermined_parameters(f1) == []


def test_flat_record_is_exit_3_and_writes_nothing(real_logs, tmp_path):
    out = tmp_path / "x.toml"
    out.write_text("# mine\n")
    log = real_logs / "bin/damaged_sitl_copter463_junkblocks_00000001.BIN"   # 25 s on the ground
    r = CliRunner().invoke(cli, ["fit", str(log), "--method", "acf", "-o", str(out)])
    assert r.exit_code == 3 and "too short or too flat" in r.output and "sigma2_m2" in r.output
    assert out.read_text() == "# mine\n"


def test_undetermined_beta_keeps_the_input_value(real_logs, tmp_path):
    cfg = tmp_path / "in.toml"
    cfg.write_text("[baro_error]\nbeta_per_s = 0.0333\n")
    out = tmp_path / "fit.toml"
    log = real_logs / "bin/ap_copter367_chibios_dualbaro_log0041.bin"        # 59 s of error
    r = CliRunner().invoke(cli, ["fit", str(log), "--method", "acf", "-c", str(cfg), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "beta_per_s not determined" in r.output
    assert load_config(out)["baro_error"]["beta_per_s"] == 0.0333
    assert "not determined by the fit" in out.read_text()


def test_flat_record_with_mle_is_a_partial_model_exit_0(real_logs, tmp_path):
    """The state-space fit on the same 25 s on the ground: the baro's white noise and A are
    determined and written, the correlated part (sigma2, beta, omega together) is marked
    undetermined and left out; exit 0 with a warning."""
    import json

    out = tmp_path / "x.toml"
    log = real_logs / "bin/damaged_sitl_copter463_junkblocks_00000001.BIN"
    r = CliRunner().invoke(cli, ["fit", str(log), "-o", str(out), "--json", "-q"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s"):
        assert k in d["undetermined"] and not d["parameters"][k]["determined"]
    w = d["parameters"]["white_noise_std_m"]
    assert w["determined"] and w["ci95"][0] <= w["value"] <= w["ci95"][1]
    assert any(x.startswith("partial model: ") for x in d["warnings"])
    cfg = out.read_text()
    assert "white_noise_std_m =" in cfg and "sigma2_m2 =" not in cfg
    assert load_config(out)["baro_error"]["white_noise_std_m"] == w["value"]
