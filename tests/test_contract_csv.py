"""Contract tests: canonical CSV variants of docs/design.md through ``baroins fuse`` (subprocess).

An independent flight generator (not baroins_cli.sim: the point is a second implementation):

* vertical trajectory, up-positive: 15 s on the ground, a raised-cosine climb of 40 m in 35 s,
  25 s hover, a raised-cosine descent to the ground in 35 s, 10 s on the ground (120 s);
* attitude ZYX Euler body -> NED with a few degrees of roll/pitch and a slow yaw;
* body FRD specific force f_b = R^T (a_ned - g_ned), g = WGS-84 normal gravity at the true
  altitude (baroins_cli.core.gravity), plus white noise and a small bias;
* baro = truth + datum offset + second-order Gauss-Markov error
  (baroins_cli.core.gauss_markov.simulate, seeded) + white noise;
* GPS-like reference at 5 Hz = truth + white noise.

Scores: RMS of (alt - truth) after removing the mean offset (a constant datum), truth computed
here in closed form at the output ``time_s`` -- which therefore also checks that ``time_s`` is
the CSV's own clock.  The numbers measured are printed (``pytest -s``) and in the report.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from baroins_cli.core.gauss_markov import GaussMarkov2, simulate as gm_simulate
from baroins_cli.core.gravity import gravity_mps2

REPO = Path(__file__).resolve().parents[1]

FUSED_COLUMNS = ("time_s", "alt_fused_m", "alt_fused_std_m", "alt_filtered_m",
                 "alt_filtered_std_m", "vz_fused_mps", "alt_baro_m", "alt_ins_free_m",
                 "innovation_m", "nis")

LAT_DEG = 47.0
HOME_AMSL_M = 420.0
IMU_HZ, BARO_HZ, REF_HZ = 100.0, 20.0, 5.0
DURATION_S = 120.0
# sensor errors (the tuned config below matches them)
ACC_WHITE_MPS2 = 0.02            # per axis, at IMU_HZ -> PSD = sigma^2 / rate
ACC_BIAS_MPS2 = (0.004, -0.003, 0.003)
BARO_GM = GaussMarkov2(sigma2_m2=0.25, beta_per_s=0.05, omega_rad_per_s=0.15)
BARO_WHITE_M = 1.0
BARO_DATUM_M = 3.7               # baro reads this much above the truth
REF_WHITE_M = 0.3

SEGMENTS = [  # (t0, t1, h0, h1) raised-cosine moves, up-positive height above home
    (15.0, 50.0, 0.0, 40.0),
    (75.0, 110.0, 40.0, 0.0),
]


def truth(t_rel_s):
    """Height above home (m), vertical speed up (m/s), vertical acceleration up (m/s^2)."""
    t = np.asarray(t_rel_s, dtype=float)
    h = np.zeros_like(t)
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    for t0, t1, h0, h1 in SEGMENTS:
        T = t1 - t0
        dh = h1 - h0
        s = np.clip((t - t0) / T, 0.0, 1.0)
        inside = (t > t0) & (t < t1)
        h += dh * (1 - np.cos(np.pi * s)) / 2          # segments are successive increments
        v += np.where(inside, dh * np.pi / (2 * T) * np.sin(np.pi * s), 0.0)
        a += np.where(inside, dh * np.pi ** 2 / (2 * T ** 2) * np.cos(np.pi * s), 0.0)
    return h, v, a


def attitude(t_rel_s):
    t = np.asarray(t_rel_s, dtype=float)
    roll = 0.06 * np.sin(0.31 * t)
    pitch = 0.05 * np.sin(0.23 * t + 1.0)
    yaw = 0.4 + 0.01 * t
    return roll, pitch, yaw


def dcm_body_to_ned(roll, pitch, yaw):
    """(n, 3, 3) R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    R = np.empty((len(roll), 3, 3))
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = cy * sp * sr - sy * cr
    R[:, 0, 2] = cy * sp * cr + sy * sr
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = sy * sp * sr + cy * cr
    R[:, 1, 2] = sy * sp * cr - cy * sr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    return R


def isa_pressure_pa(alt_m):
    return 101325.0 * (1.0 - 2.25577e-5 * np.asarray(alt_m)) ** 5.25588


def make_flight(seed=0, t0_s=0.0, jitter_s=0.0):
    """Sensor tables (dict of DataFrames with times on the log clock) and the truth function."""
    rng = np.random.default_rng(seed)
    n_imu = int(DURATION_S * IMU_HZ) + 1
    t_imu = np.arange(n_imu) / IMU_HZ
    if jitter_s:
        t_imu = t_imu + rng.uniform(-jitter_s, jitter_s, n_imu)
        t_imu[0] = 0.0
        t_imu = np.sort(t_imu)
    h, v, a_up = truth(t_imu)
    roll, pitch, yaw = attitude(t_imu)
    R = dcm_body_to_ned(roll, pitch, yaw)
    g = gravity_mps2(LAT_DEG, HOME_AMSL_M + h)
    a_ned = np.zeros((n_imu, 3))
    a_ned[:, 2] = -a_up
    g_ned = np.zeros((n_imu, 3))
    g_ned[:, 2] = g
    f_b = np.einsum("nji,nj->ni", R, a_ned - g_ned)          # R^T (a - g)
    f_b_meas = f_b + np.asarray(ACC_BIAS_MPS2) + ACC_WHITE_MPS2 * rng.standard_normal((n_imu, 3))
    imu = pd.DataFrame({"time_s": t0_s + t_imu,
                        "acc_x_mps2": f_b_meas[:, 0], "acc_y_mps2": f_b_meas[:, 1],
                        "acc_z_mps2": f_b_meas[:, 2],
                        "roll_rad": roll, "pitch_rad": pitch, "yaw_rad": yaw})
    # specific force along NED down, as measured (R f_b)
    f_down = np.einsum("nj,nj->n", R[:, 2, :], f_b_meas)
    acc_down = pd.DataFrame({"time_s": t0_s + t_imu, "acc_down_mps2": f_down})

    # external free-inertial INS: integrate the measured down specific force with its own
    # altitude in the gravity model (trapezoid), starting from the true state
    ins_h = np.empty(n_imu)
    ins_v = np.empty(n_imu)
    ins_h[0], ins_v[0] = HOME_AMSL_M, 0.0
    acc_prev = -f_down[0] - gravity_mps2(LAT_DEG, ins_h[0])
    for k in range(1, n_imu):
        dt = t_imu[k] - t_imu[k - 1]
        acc = -f_down[k] - gravity_mps2(LAT_DEG, ins_h[k - 1] + ins_v[k - 1] * dt)
        v_new = ins_v[k - 1] + 0.5 * (acc_prev + acc) * dt
        ins_h[k] = ins_h[k - 1] + 0.5 * (ins_v[k - 1] + v_new) * dt
        ins_v[k] = v_new
        acc_prev = acc
    ins = pd.DataFrame({"time_s": t0_s + t_imu, "ins_alt_m": ins_h, "ins_vz_mps": ins_v})

    # baro, on its own clock (offset from the IMU ticks so rows are not shared)
    n_b = int(DURATION_S * BARO_HZ)
    t_b = np.arange(n_b) / BARO_HZ + 0.0031
    hb, _, _ = truth(t_b)
    err = gm_simulate(BARO_GM, n_b, 1.0 / BARO_HZ, rng)[:, 0] + BARO_WHITE_M * rng.standard_normal(n_b)
    baro_alt = HOME_AMSL_M + hb + BARO_DATUM_M + err
    baro = pd.DataFrame({"time_s": t0_s + t_b, "baro_alt_m": baro_alt})
    pressure = pd.DataFrame({"time_s": t0_s + t_b, "pressure_pa": isa_pressure_pa(baro_alt),
                             "temperature_c": 15.0 - 0.0065 * baro_alt})
    n_r = int(DURATION_S * REF_HZ)
    t_r = np.arange(n_r) / REF_HZ + 0.0017
    hr, _, _ = truth(t_r)
    ref = pd.DataFrame({"time_s": t0_s + t_r,
                        "ref_alt_m": HOME_AMSL_M + hr + REF_WHITE_M * rng.standard_normal(n_r)})
    return {"imu": imu, "acc_down": acc_down, "ins": ins, "baro": baro, "pressure": pressure,
            "ref": ref, "t0_s": t0_s}


def write_wide(path: Path, tables, lat=True, rename=None, time_scale=1.0):
    """Union of the tables' rows, sorted by time, empty cells where a sensor has no sample."""
    df = pd.concat(tables, ignore_index=True, sort=False).sort_values("time_s", kind="stable")
    if lat:
        df.insert(len(df.columns), "lat_deg", np.nan)
        df.iloc[0, df.columns.get_loc("lat_deg")] = LAT_DEG
    df["time_s"] = df["time_s"] / time_scale
    if rename:
        df = df.rename(columns=rename)
    df.to_csv(path, index=False, na_rep="", float_format="%.17g")
    return path


# the baro keys are the generator's exactly; A is 4x the white-noise PSD sigma^2/rate (4e-6) to
# leave room for the unmodelled horizontal bias leaking through the attitude
TUNED_TOML = f"""\
[baro_error]
sigma2_m2 = {BARO_GM.sigma2_m2}
beta_per_s = {BARO_GM.beta_per_s}
omega_rad_per_s = {BARO_GM.omega_rad_per_s}
white_noise_std_m = {BARO_WHITE_M}

[accelerometer]
psd_m2_per_s3 = {ACC_WHITE_MPS2 ** 2 / IMU_HZ * 4:.3e}

[filter]
model = "paper+bias"
smooth = true
"""


def run_fuse(args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "baroins_cli", "fuse", *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=600)


def rms_detrended(x):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean((x - x.mean()) ** 2)))


VARIANTS = ["a_acc_att", "b_acc_down", "c_ext_ins", "d_pressure", "e_unix_jitter", "f_mapping"]
RESULTS = {}


def build_variant(name, tmp_path):
    """(csv path, extra fuse args, flight tables)."""
    extra_toml = ""
    if name == "e_unix_jitter":
        fl = make_flight(seed=5, t0_s=1.7e9, jitter_s=0.002)
    else:
        fl = make_flight(seed=1)
    csv = tmp_path / f"{name}.csv"
    if name in ("a_acc_att", "e_unix_jitter"):
        write_wide(csv, [fl["imu"], fl["baro"], fl["ref"]])
    elif name == "b_acc_down":
        write_wide(csv, [fl["acc_down"], fl["baro"], fl["ref"]])
    elif name == "c_ext_ins":
        write_wide(csv, [fl["ins"], fl["baro"], fl["ref"]])
    elif name == "d_pressure":
        write_wide(csv, [fl["imu"], fl["pressure"], fl["ref"]])
    elif name == "f_mapping":
        ren = {"time_s": "t_ms", "acc_x_mps2": "ax", "acc_y_mps2": "ay", "acc_z_mps2": "az",
               "roll_rad": "phi", "pitch_rad": "theta", "yaw_rad": "psi",
               "baro_alt_m": "Baro Alt", "ref_alt_m": "gps_alt", "lat_deg": "latitude"}
        write_wide(csv, [fl["imu"], fl["baro"], fl["ref"]], rename=ren, time_scale=1e-3)
        extra_toml = ("\n[csv]\ntime_scale = 0.001\ncolumns = { "
                      + ", ".join(f'{k} = "{v}"' for k, v in ren.items()) + " }\n")
    return csv, extra_toml, fl


def score(outdir: Path, fl, name):
    fused = pd.read_csv(outdir / "fused.csv")
    missing = [c for c in FUSED_COLUMNS + ("alt_ref_m",) if c not in fused.columns]
    assert not missing, f"{name}: fused.csv lacks {missing}"
    t_rel = fused["time_s"].to_numpy() - fl["t0_s"]
    h, _, _ = truth(t_rel)
    true_alt = HOME_AMSL_M + h
    return fused, {
        "fused": rms_detrended(fused["alt_fused_m"] - true_alt),
        "filtered": rms_detrended(fused["alt_filtered_m"] - true_alt),
        "baro": rms_detrended(fused["alt_baro_m"] - true_alt),
        "ref": rms_detrended(fused["alt_ref_m"] - true_alt),
    }


@pytest.mark.parametrize("cfg", ["tuned", "defaults"])
@pytest.mark.parametrize("name", VARIANTS)
def test_fuse_csv_variant(name, cfg, tmp_path):
    if cfg == "defaults" and name not in ("a_acc_att", "f_mapping"):
        pytest.skip("defaults measured on two variants only (keep the suite fast)")
    csv, extra_toml, fl = build_variant(name, tmp_path)
    out = tmp_path / "out"
    args = [csv, "-o", out, "--no-plots"]
    if cfg == "tuned" or extra_toml:
        toml = tmp_path / "cfg.toml"
        toml.write_text((TUNED_TOML if cfg == "tuned" else "") + extra_toml)
        args += ["-c", toml]
    p = run_fuse(args)
    assert p.returncode == 0, f"{name}/{cfg}: exit {p.returncode}\n{p.stderr[-2000:]}"
    assert "Traceback" not in p.stderr
    fused, rms = score(out, fl, name)
    RESULTS[(name, cfg)] = rms
    print(f"\n{name}/{cfg}: " + ", ".join(f"RMS {k} {v:.3f} m" for k, v in rms.items()))
    # time_s is the CSV's own clock: at the baro rate, the baro rows' times themselves
    t_baro = fl["baro"]["time_s"].to_numpy()
    t_out = fused["time_s"].to_numpy()
    assert len(t_out) >= 0.9 * len(t_baro)
    assert abs(t_out[0] - t_baro[0]) < 1.0, f"{name}: time_s starts at {t_out[0]}, log at {t_baro[0]}"
    idx = np.searchsorted(t_baro, t_out).clip(0, len(t_baro) - 1)
    near = np.minimum(np.abs(t_baro[idx] - t_out), np.abs(t_baro[(idx - 1).clip(0)] - t_out))
    assert np.max(near) < 1e-6, f"{name}: time_s is not the input baro times (off by {near.max():.3g} s)"
    # the fused altitude beats the baro clearly
    assert rms["fused"] < 0.8 * rms["baro"], f"{name}/{cfg}: {rms}"
    # and the baro column is the baro (a sanity check on the scoring itself)
    expect_baro = np.sqrt(BARO_GM.sigma2_m2 + BARO_WHITE_M ** 2)
    assert 0.6 * expect_baro < rms["baro"] < 1.5 * expect_baro, rms
    s = json.loads((out / "summary.json").read_text())
    assert s["scores"] is not None and s["scores"]["against"] in ("truth", "reference")


def test_pressure_altitude_is_the_isa_difference(tmp_path):
    """pressure_pa of the standard atmosphere at 420..460 m AMSL -> baro alt_m changes equal the
    true height changes (a constant datum apart) to 1 cm."""
    from baroins_cli.io import read_log

    alt = HOME_AMSL_M + np.linspace(0.0, 40.0, 401)
    t = np.arange(len(alt)) * 0.1
    p = tmp_path / "p.csv"
    pd.DataFrame({"time_s": t, "pressure_pa": isa_pressure_pa(alt)}).to_csv(p, index=False,
                                                                            float_format="%.17g")
    b = read_log(p).get("baro").data
    err = b["alt_m"].to_numpy() - (alt - alt[0])
    assert np.max(np.abs(err - err[0])) < 0.01, np.max(np.abs(err - err[0]))
