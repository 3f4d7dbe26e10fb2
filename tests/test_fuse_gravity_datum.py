"""Gravity is evaluated above sea level even when the baro altitude is above home.

ArduPilot's BARO.Alt is relative to home; normal gravity falls ~3.1e-6 m/s^2 per metre, so
evaluating it at the home-relative altitude is a specific-force error of 6e-3 m/s^2 for a
2000 m home -- the INS then drifts by ~0.5 * 6e-3 * t^2 and the filter's consistency breaks.
align() estimates the datum (GPS - baro) and fuse evaluates g at h + offset: the same flight
flown from a sea-level home and from a 2000 m home must fuse identically well."""
import pytest

from baroins_cli.config import load_config
from baroins_cli.core.gravity import gravity_coeffs
from baroins_cli.core.gravity import gravity_mps2
from baroins_cli.pipeline.fuse import fuse
from baroins_cli.sim.simulator import simulate
from baroins_cli.sim.writers import write_sim


def test_gravity_coeffs_with_datum_offset_is_gravity_at_amsl():
    for off in (0.0, 488.0, 4000.0):
        g0, c1, c2 = gravity_coeffs(30.0, off)
        for h in (-50.0, 0.0, 123.0, 3000.0):
            assert g0 * (1 - c1 * h + c2 * h * h) == pytest.approx(gravity_mps2(30.0, h + off), abs=1e-12)


def test_same_flight_from_high_home_fuses_as_well(tmp_path):
    cfg = load_config("configs/paper.toml")
    out = {}
    for home in (0.0, 2000.0):
        r = simulate("paper", duration_s=600, seed=4, acc_bias_mps2=(0, 0, 0), acc_noise_density=0.0,
                     home_alt_m=home)
        p = tmp_path / f"home{int(home)}.bin"
        write_sim(r, p)
        run = fuse(p, cfg)
        assert run.inputs.baro_to_amsl_m == pytest.approx(home, abs=5.0)
        out[home] = run.summary
    a, b = out[0.0], out[2000.0]
    assert b["scores"]["rms_m"]["fused"] == pytest.approx(a["scores"]["rms_m"]["fused"], rel=0.05)
    assert b["consistency"]["mean_nis"] == pytest.approx(a["consistency"]["mean_nis"], abs=0.02)
