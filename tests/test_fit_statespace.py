"""fit --method mle (docs/method.md): the state-space likelihood, the reference a measurement.

Known answers are the simulator's own truth (seeded flights).  The benchmark itself
(benchmarks/fit_coverage.py, 40 seeds of four 30-min / 2-h cases, results in
benchmarks/results/fit_coverage.txt) is summarised here on four seeds of a 10-min copter.
"""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from baroins_cli.config import load_config
from baroins_cli.estimate.statespace import gate_reference

REPO = Path(__file__).resolve().parents[1]


def test_gate_reference_drops_exactly_the_spikes_and_counts_them():
    rng = np.random.default_rng(0)
    t = np.arange(3000) * 0.2
    z = 30 * np.sin(t / 40.0) + 2.0 * t / 60.0 + 0.3 * rng.standard_normal(len(t))
    g = gate_reference(t, z)
    assert g.n_dropped == 0 and len(g.t_s) == len(t)         # a clean reference keeps all
    spikes = np.array([17, 500, 503, 1999, 2500])            # lone glitches, as GPS has
    zz = z.copy()
    zz[spikes] += np.array([25.0, -40.0, -30.0, 15.0, 60.0])
    tt = t.copy()
    zz[900] = np.nan
    g = gate_reference(tt, zz)
    assert g.n_dropped_invalid == 1
    assert g.n_dropped_jump == len(spikes)
    kept = set(np.round(g.t_s, 6))
    assert all(round(t[i], 6) not in kept for i in spikes)


def test_benchmark_summary_on_four_short_copter_flights():
    """The benchmark's copter10 case (baro 10 Hz, reference 5 Hz with 0.3 m white) cut to
    10 min, seeds 0-3.  Interpolating the reference made the white noise 9-14 % low with
    intervals that held the truth 0-1 times in 8; here the baro's own white noise is within
    2 % and the reference's 0.3 m comes out apart.  Bounds: white +-2 % (its sd per seed is
    0.5 %), omega +-5 % (sd ~4 %), sigma2 and beta +-25 % (sd ~20 % per 10-min seed, so
    ~10 % for the mean of four); each interval holds the truth in at least 3 of 4."""
    import sys
    sys.path.insert(0, str(REPO))
    from benchmarks.fit_coverage import GOAL, one

    rows = [one("copter10", s, "mle", duration_s=600.0) for s in range(4)]
    tol = {"white_noise_std_m": 0.02, "omega_rad_per_s": 0.05, "sigma2_m2": 0.25,
           "beta_per_s": 0.25}
    for k in GOAL:
        v = [r["params"][k] for r in rows]
        rel = np.mean([(x["value"] - x["true"]) / x["true"] for x in v])
        assert abs(rel) <= tol[k], (k, rel)
        assert sum(x["hit"] for x in v) >= 3, (k, v)
    ref = [r["params"]["ref_white_std_m"]["value"] for r in rows]
    assert np.allclose(ref, 0.3, rtol=0.05)


def test_paper_short_intervals_hold_the_simulator_truth():
    res = CliRunner().invoke(cli, ["fit", str(REPO / "sample_logs" / "paper_short.bin"),
                                   "--method", "mle", "--json", "-q"])
    assert res.exit_code == 0, res.output
    p = json.loads(res.output)["parameters"]
    # sample_logs/README.md: paper profile, sigma 10 m, beta 0.04, omega 0.17, white 10 m
    for k, tv in (("sigma2_m2", 100.0), ("beta_per_s", 0.04), ("omega_rad_per_s", 0.17),
                  ("white_noise_std_m", 10.0), ("ref_white_std_m", 5.0)):
        assert p[k]["determined"], k
        assert p[k]["ci95"][0] <= tv <= p[k]["ci95"][1], (k, p[k])


def test_90_s_flight_gives_a_partial_model_exit_0(tmp_path):
    """White noise and A with intervals holding the truth; the correlated part (90 s is about
    two correlation times) and the scale undetermined and left out of the TOML."""
    from baroins_cli.sim.presets import true_noise
    from baroins_cli.sim.simulator import simulate
    from baroins_cli.sim.writers import write_sim

    r = simulate("copter", duration_s=90, seed=21)
    log = tmp_path / "s90.bin"
    write_sim(r, log)
    out = tmp_path / "m.toml"
    res = CliRunner().invoke(cli, ["fit", str(log), "-o", str(out), "--json", "-q"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    p = d["parameters"]
    tn = true_noise(r.params)
    for k, tv in (("white_noise_std_m", tn["baro_white_m"]),
                  ("accel_psd_m2_per_s3", tn["acc_white_psd_m2ps3"])):
        assert p[k]["determined"] and p[k]["ci95"][0] <= tv <= p[k]["ci95"][1], (k, p[k], tv)
    for k in ("sigma2_m2", "beta_per_s", "omega_rad_per_s", "scale"):
        assert not p[k]["determined"] and k in d["undetermined"], k
    assert any(w.startswith("partial model: ") for w in d["warnings"])
    text = out.read_text()
    assert "white_noise_std_m" in text and "psd_m2_per_s3" in text
    assert "sigma2_m2 =" not in text and "beta_per_s =" not in text and "scale =" not in text
    cfg = load_config(out)                                   # a valid config for fuse
    assert cfg["baro_error"]["white_noise_std_m"] == p["white_noise_std_m"]["value"]


def test_scale_against_the_reference_with_its_interval():
    """An aircraft climbing to ~1 km with a baro 3 % over-reading height changes."""
    from baroins_cli.pipeline.fit import fit
    from baroins_cli.sim.simulator import simulate

    r = simulate("paper", 600.0, seed=3, baro_scale=1.03, gps_rate_hz=5.0, gps_noise_m=3.0,
                 imu_rate_hz=50.0, att_rate_hz=10.0)
    run = fit(r.series, method="mle")
    e = run.ss.estimates["scale"]
    assert e.determined and e.ci95[0] <= 1.03 <= e.ci95[1]
    assert e.value == pytest.approx(1.03, abs=0.005)
    assert run.config_dict()["baro_error"]["scale"] == e.value


def test_no_reference_is_exit_3_but_the_likelihood_runs_without_it():
    """docs/design.md: fit needs a reference (exit 3, one line); the library function runs the same
    likelihood without one (the INS against the baro, as fuse's self-calibration does)."""
    from baroins_cli.align import align
    from baroins_cli.config import defaults
    from baroins_cli.errors import InputError
    from baroins_cli.pipeline.fit import fit
    from baroins_cli.estimate.statespace import fit_state_space
    from baroins_cli.pipeline.settings import fit_settings
    from baroins_cli.sim.simulator import simulate

    r = simulate("copter", 300.0, seed=4, baro_rate_hz=10.0)
    ai = dataclasses.replace(align(r.series, defaults(), need=("baro",)), t_ref_s=None,
                             alt_ref_m=None)
    with pytest.raises(InputError, match=r"has no reference altitude \(GPS, RTK, truth\): fit needs one"):
        fit(ai, None, method="mle")
    ss = fit_state_space(ai, fit_settings(defaults()))
    assert ss.gate is None and "scale" not in ss.estimates
    assert "ref_white_std_m" not in ss.estimates
    w = ss.estimates["white_noise_std_m"]
    assert w.determined and w.ci95[0] <= 0.5 <= w.ci95[1]
    assert any("no reference altitude" in x for x in ss.warnings)


def test_perfect_reference_gives_the_accelerometer_psd_within_10_percent():
    """The benchmark's truthref case (the reference is the truth, at the baro rate) on two
    10-min seeds.  With the reference's white noise held at fuse's 5 mm floor A came out 25 %
    low (the phantom 5 mm took the INS's own short-term error); fit's 0.1 mm floor gives -4.6 %
    and -2.6 % (truth 0.0025 m^2/s^3) and the reference's white noise at that floor."""
    import sys
    sys.path.insert(0, str(REPO))
    from benchmarks.fit_coverage import one

    for s, want in ((0, -0.046), (2, -0.026)):
        p = one("truthref", s, "mle", duration_s=600.0)["params"]
        a = p["accel_psd_m2_per_s3"]
        rel = (a["value"] - a["true"]) / a["true"]
        assert rel == pytest.approx(want, abs=0.01), (s, rel)
        assert p["ref_white_std_m"]["value"] <= 2e-4
        w = p["white_noise_std_m"]
        assert w["hit"] and abs(w["value"] / 0.5 - 1) < 0.02


def test_profile_intervals_follow_the_skewed_likelihood_of_a_short_record():
    """10 min of the copter10 case, seed 0: sigma2 3.56 with beta 0.0476 (corr -0.95); the
    curvature's interval for sigma2 in log coordinates is symmetric about the estimate
    ([2.44, 5.20]), the profile's reaches further up than down ([2.57, 5.67]); both hold the
    truth 4."""
    from baroins_cli.pipeline.fit import fit
    from baroins_cli.sim.simulator import simulate
    import sys
    sys.path.insert(0, str(REPO))
    from benchmarks.fit_coverage import CASES

    kw = dict(CASES["copter10"])
    prof = kw.pop("profile")
    kw.pop("duration_s")
    r = simulate(prof, 600.0, seed=0, **kw)
    e = fit(r.series, method="mle").ss.estimates
    s2 = e["sigma2_m2"]
    assert s2.note == "profile-likelihood interval"
    assert s2.value == pytest.approx(3.559, rel=0.01)
    assert s2.ci95[0] == pytest.approx(2.567, rel=0.02) and s2.ci95[1] == pytest.approx(5.667, rel=0.02)
    up, down = np.log(s2.ci95[1] / s2.value), np.log(s2.value / s2.ci95[0])
    assert up > 1.15 * down
    for k in ("beta_per_s", "omega_rad_per_s", "white_noise_std_m"):
        assert e[k].note == "profile-likelihood interval", k
    assert e["accel_psd_m2_per_s3"].note == ""            # the curvature's (not profiled)
