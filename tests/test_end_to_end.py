"""End to end through the contracts only (docs/design.md): simulate -> inspect -> fit -> fuse,
in every format, checked against the simulator's truth file.  What an outside user (or an
outside checker) sees: CLI, exit codes, file names, column names, config keys."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[1]

FUSED_COLUMNS = ["time_s", "alt_fused_m", "alt_fused_std_m", "alt_filtered_m", "alt_filtered_std_m",
                 "vz_fused_mps", "alt_baro_m", "alt_ins_free_m", "innovation_m", "nis"]


def run(*args, check=True):
    r = subprocess.run([sys.executable, "-m", "baroins_cli", *map(str, args)], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
    if check and r.returncode != 0:
        raise AssertionError(f"baroins {' '.join(map(str, args))} exited {r.returncode}:\n{r.stderr}")
    return r


@pytest.fixture(scope="module")
def sims(tmp_path_factory):
    d = tmp_path_factory.mktemp("sims")
    out = {}
    for ext in ("bin", "csv", "ulg", "tlog"):
        p = d / f"copter.{ext}"
        run("simulate", "-o", p, "--profile", "copter", "--duration", "120", "--seed", "3")
        out[ext] = p
    return out


def _truth(p: Path) -> pd.DataFrame:
    t = p.with_name(p.stem + ".truth.csv")
    assert t.exists(), f"simulate did not write {t.name}"
    return pd.read_csv(t)


@pytest.mark.parametrize("ext", ["bin", "csv", "ulg", "tlog"])
def test_simulate_inspect_fuse_against_truth(sims, tmp_path, ext):
    log = sims[ext]
    r = run("inspect", log, "--json")
    info = json.loads(r.stdout)
    assert info["uses"]["fuse"]["usable"], info["uses"]
    out = tmp_path / "out"
    run("fuse", log, "-o", out, "--no-plots")
    for f in ("fused.csv", "covariance.csv", "gains.csv", "summary.json"):
        assert (out / f).exists(), f
    fused = pd.read_csv(out / "fused.csv")
    for c in FUSED_COLUMNS:
        assert c in fused.columns, c
    truth = _truth(log)
    tt = np.interp(fused.time_s, truth.time_s, truth.alt_m)
    sel = np.isfinite(fused.alt_fused_m)
    err_f = fused.alt_fused_m[sel] - tt[sel]
    err_b = fused.alt_baro_m[sel] - tt[sel]
    # datum offsets (baro relative to ground, truth AMSL) are constant: remove them
    rms_f = np.sqrt(np.mean((err_f - err_f.mean()) ** 2))
    rms_b = np.sqrt(np.mean((err_b - err_b.mean()) ** 2))
    assert rms_f < 0.8 * rms_b, (rms_f, rms_b)
    s = json.loads((out / "summary.json").read_text())
    assert s["model"] == "paper+bias" and s["smooth"] is True  # the small-UAV default
    assert s["counts"]["updates"] > 0


def test_fit_then_fuse_reads_the_written_config(sims, tmp_path):
    cfg = tmp_path / "mine.toml"
    run("fit", sims["bin"], "-o", cfg)
    text = cfg.read_text()
    for key in ("white_noise_std_m", "psd_m2_per_s3"):       # determined by any flight
        assert f"\n{key} = " in text
    # 120 s is about five correlation times of the baro error: written, or marked undetermined
    # (a partial model)
    und = [ln for ln in text.splitlines() if ln.startswith("# Undetermined by this log")]
    for key in ("sigma2_m2", "beta_per_s", "omega_rad_per_s"):
        assert (f"\n{key} = " in text) != bool(und and key in und[0]), key
    out = tmp_path / "o"
    run("fuse", sims["bin"], "-c", cfg, "-o", out, "--no-plots", "--model", "paper+bias")
    s = json.loads((out / "summary.json").read_text())
    assert s["model"] == "paper+bias"


def test_bad_inputs_exit_codes(tmp_path):
    empty = tmp_path / "e.bin"
    empty.write_bytes(b"")
    r = run("fuse", empty, "-o", tmp_path / "o", check=False)
    assert r.returncode == 3 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1
    bad = tmp_path / "bad.toml"
    bad.write_text("[filter]\nmodle = 'paper'\n")
    r = run("fuse", empty, "-c", bad, "-o", tmp_path / "o", check=False)
    assert r.returncode == 2 and "filter.model" in r.stderr
