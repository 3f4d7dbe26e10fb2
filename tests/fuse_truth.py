"""A minimal, independent truth generator for the fuse tests (not the project's simulator):
an analytic vertical trajectory, the specific force it implies (WGS-84 gravity at the true
altitude) plus accelerometer bias and white noise of PSD A, and a baro = truth + a
second-order Gauss-Markov error (core.gauss_markov.simulate) + white noise."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baroins_cli.align import AlignedInputs, TruthSeries
from baroins_cli.core.gauss_markov import GaussMarkov2, simulate
from baroins_cli.core.gravity import gravity_mps2

PROFILES = {
    # small UAV, MEMS IMU: the uav.toml / built-in defaults
    "copter": dict(h0=120.0, amps=(15.0, 3.0), periods=(300.0, 23.0), sigma2=4.0, beta=0.04,
                   omega=0.17, white=0.5, A=2.5e-3, imu_hz=100.0, baro_hz=20.0),
    # the paper's aircraft: paper.toml
    "paper": dict(h0=1000.0, amps=(400.0, 30.0), periods=(900.0, 120.0), sigma2=100.0,
                  beta=0.04, omega=0.17, white=10.0, A=2.5e-7, imu_hz=50.0, baro_hz=10.0),
}


@dataclass
class Flight:
    inputs: AlignedInputs
    t_s: np.ndarray
    alt_true_m: np.ndarray
    vz_true_mps: np.ndarray
    params: dict


def make_flight(profile="copter", duration_s=600.0, seed=0, acc_bias_mps2=0.0, lat_deg=45.0,
                **over) -> Flight:
    p = dict(PROFILES[profile])
    p.update(over)
    rng = np.random.default_rng(seed)
    dt = 1.0 / p["imu_hz"]
    t = np.arange(0.0, duration_s + 0.5 * dt, dt)
    h = np.full_like(t, p["h0"])
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    for amp, per in zip(p["amps"], p["periods"]):
        w = 2 * np.pi / per
        h += amp * (1 - np.cos(w * t))
        v += amp * w * np.sin(w * t)
        a += amp * w * w * np.cos(w * t)
    # v' = -f - g(h)  =>  f = -(a + g(h)); measured f carries bias and white noise (PSD A)
    f = -(a + gravity_mps2(lat_deg, h)) - acc_bias_mps2
    f = f + rng.standard_normal(len(t)) * np.sqrt(p["A"] / dt)
    step = int(round(p["imu_hz"] / p["baro_hz"]))
    ib = np.arange(0, len(t), step)
    gm = GaussMarkov2(p["sigma2"], p["beta"], p["omega"])
    err = simulate(gm, len(ib), step * dt, rng)[:, 0] + p["white"] * rng.standard_normal(len(ib))
    inputs = AlignedInputs(t_s=t, f_down_mps2=f, t_baro_s=t[ib], alt_baro_m=h[ib] + err,
                           lat_deg=lat_deg, truth=TruthSeries(t, h, v),
                           sources={"imu": "test", "baro": "test", "truth": "test"})
    return Flight(inputs, t, h, v, p)


def config_for(profile="copter", params=None, **filter_over) -> dict:
    """A full config matching the profile's (or a Flight's params') true error model."""
    from baroins_cli.config import load_config

    p = params or PROFILES[profile]
    filter_over.setdefault("model", "paper")   # these tests are about the paper's model
    over = {"baro_error": {"sigma2_m2": p["sigma2"], "beta_per_s": p["beta"],
                           "omega_rad_per_s": p["omega"], "white_noise_std_m": p["white"]},
            "accelerometer": {"psd_m2_per_s3": p["A"]},
            "filter": {"init_alt_std_m": 0.0, "init_vz_std_mps": 0.01, **filter_over}}
    return load_config(None, over)
