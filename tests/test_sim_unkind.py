"""The unkind simulator: vibration, instant/average IMU logging, clipping, impacts, turns,
plane/QuadPlane profiles, baro scale, attitude error, presets.

Expected numbers come from closed forms (alias frequency, boxcar gain, coordinated-turn bank
and load factor, quintic impact peak) or from a second path through the truth trajectory
(window means evaluated here), never from the simulator's own bookkeeping.
"""
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from baroins_cli.cli import cli
from conftest import assert_simulate_refuses
from baroins_cli.core.gravity import gravity_mps2
from baroins_cli.sim import presets, simulate, write_sim
from baroins_cli.sim.trajectory import euler_to_dcm

G0 = 9.80665
QUIET = dict(acc_bias_mps2=(0.0, 0.0, 0.0), acc_noise_density=0.0, att_noise_rad=0.0,
             gyro_noise_density=0.0)


def _acc(r):
    return r.series.get("imu").data[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()


def _f_body(traj, t_s):
    e = traj.evaluate(t_s)
    return np.einsum("nji,nj->ni", e["C_nb"], e["f_ned_mps2"]), e


# ------------------------------------------------------------------------------------------
# IMU logging
# ------------------------------------------------------------------------------------------
def test_averaged_imu_is_the_window_mean_of_the_true_specific_force():
    bias = (0.03, -0.02, 0.05)
    r = simulate("copter", duration_s=100.0, seed=1, imu_mode="average", imu_rate_hz=400.0,
                 imu_internal_rate_hz=2000.0, **{**QUIET, "acc_bias_mps2": bias})
    t = r.truth.t_imu_s
    N = 5                                                   # 2000 / 400
    # second path: the N internal instants of each window (t_k - 2.5 ms, t_k], here
    ti = (t[:, None] - (N - 1 - np.arange(N))[None, :] / 2000.0).ravel()
    fb, e = _f_body(r.trajectory, ti)
    mean = fb.reshape(len(t), N, 3).mean(axis=1)
    np.testing.assert_allclose(_acc(r), mean + np.asarray(bias), atol=1e-12, rtol=0)
    np.testing.assert_allclose(r.truth.f_down_true_mps2,
                               e["f_ned_mps2"][:, 2].reshape(len(t), N).mean(axis=1), atol=1e-12)
    # the window mean differs from the instantaneous value by ~ jerk T / 2: small, not zero
    inst, _ = _f_body(r.trajectory, t)
    d = np.abs(mean - inst).max()
    assert 0 < d < 1e-2


def test_average_mode_does_not_depend_on_the_chunking(monkeypatch):
    import baroins_cli.sim.imu as imu
    kw = dict(duration_s=90.0, seed=9, imu_mode="average", imu_rate_hz=200.0,
              vib_rms_mps2=2.0, acc_range_g=16.0, touchdown_g=20.0)
    a = simulate("copter", **kw)
    monkeypatch.setattr(imu, "CHUNK_SAMPLES", 777)
    b = simulate("copter", **kw)
    np.testing.assert_array_equal(_acc(a), _acc(b))
    np.testing.assert_array_equal(a.truth.imu_effects.clipped, b.truth.imu_effects.clipped)


def test_instant_25hz_sample_of_180hz_vibration_aliases_to_5hz():
    r = simulate("copter", duration_s=300.0, seed=2, imu_mode="instant", imu_rate_hz=25.0,
                 imu_internal_rate_hz=1000.0, vib_rms_mps2=3.0, vib_freq_hz=180.0,
                 vib_freq_exp=0.0, vib_harmonics=(1.0,), vib_xy_ratio=0.0, **QUIET)
    vib = _acc(r) - r.truth.f_body_true_mps2
    np.testing.assert_allclose(vib, r.truth.imu_effects.vib_body_mps2, atol=1e-12)
    assert np.all(vib[:, :2] == 0.0)
    t = r.truth.t_imu_s
    on = (t > r.params.t0_s + 30.0) & (t < r.params.t0_s + 280.0)     # motors running
    z = vib[on, 2]
    spec = np.abs(np.fft.rfft(z * np.hanning(len(z))))
    freq = np.fft.rfftfreq(len(z), 1.0 / 25.0)
    alias = abs(180.0 - 25.0 * round(180.0 / 25.0))                   # 180 - 7 * 25 = 5 Hz
    assert alias == 5.0
    assert freq[np.argmax(spec)] == pytest.approx(alias, abs=2 * (freq[1] - freq[0]))
    # throttle ~ 1 in hover: RMS about 3 m/s^2
    assert np.sqrt(np.mean(z ** 2)) == pytest.approx(3.0, rel=0.15)
    # motors off on the ground before arming: no vibration
    assert np.all(vib[t < r.params.t0_s + 20.0] == 0.0)


def test_averaging_attenuates_vibration_by_the_boxcar_gain():
    kw = dict(duration_s=100.0, seed=4, vib_rms_mps2=3.0, vib_freq_hz=180.0, vib_freq_exp=0.0,
              vib_harmonics=(1.0,), imu_rate_hz=400.0, imu_internal_rate_hz=2000.0, **QUIET)
    inst = simulate("copter", imu_mode="instant", **kw)
    avg = simulate("copter", imu_mode="average", **kw)
    t = inst.truth.t_imu_s
    on = (t > inst.params.t0_s + 30.0) & (t < inst.params.t0_s + 70.0)
    ratio = (np.sqrt(np.mean(avg.truth.imu_effects.vib_body_mps2[on] ** 2, axis=0))
             / np.sqrt(np.mean(inst.truth.imu_effects.vib_body_mps2[on] ** 2, axis=0)))
    N, fs, f = 5, 400.0, 180.0
    gain = abs(np.sin(np.pi * f / fs) / (N * np.sin(np.pi * f / (N * fs))))
    np.testing.assert_allclose(ratio, gain, rtol=2e-3)
    assert gain == pytest.approx(presets.boxcar_gain(f, fs, N), rel=1e-12)


def test_logged_white_noise_psd_per_mode():
    for mode, expect_std in (("instant", 0.02 * np.sqrt(1000.0)), ("average", 0.02 * np.sqrt(50.0)),
                             ("direct", 0.02 * np.sqrt(50.0))):
        r = simulate("copter", duration_s=200.0, seed=6, imu_mode=mode, imu_rate_hz=50.0,
                     imu_internal_rate_hz=1000.0,
                     **{**QUIET, "acc_noise_density": 0.02})
        n = _acc(r) - r.truth.f_body_true_mps2
        tol = 5 / np.sqrt(2 * n.size)
        assert n.std() == pytest.approx(expect_std, rel=tol), mode
        tn = presets.true_noise(r.params)
        assert tn["acc_white_psd_m2ps3"] == pytest.approx(expect_std ** 2 / 50.0, rel=1e-12)


# ------------------------------------------------------------------------------------------
# impacts and clipping
# ------------------------------------------------------------------------------------------
def test_touchdown_impact_peak_and_contact_speed():
    r = simulate("copter", duration_s=120.0, seed=0, touchdown_g=8.0, touchdown_s=0.05, **QUIET)
    (name, a, b), = [e for e in r.trajectory.events if e[0] == "touchdown"]
    t = r.params.t0_s + np.linspace(a - 0.2, b + 0.2, 20001)
    e = r.trajectory.evaluate(t)
    ad = e["acc_ned_mps2"][:, 2]
    assert -ad.min() == pytest.approx(8.0 * G0, rel=1e-6)              # deceleration peak
    assert t[np.argmin(ad)] == pytest.approx(r.params.t0_s + 0.5 * (a + b), abs=1e-4)
    # contact speed v = a_peak tau / 1.5 (a(s) = -6 s (1 - s) dv / tau)
    vz_contact = r.trajectory.evaluate(np.array([r.params.t0_s + a]))["vz_mps"][0]
    assert vz_contact == pytest.approx(-8.0 * G0 * 0.05 / 1.5, rel=1e-9)
    h = e["alt_m"] - r.params.home_alt_m
    assert h.min() >= -1e-12 and abs(h[-1]) < 1e-12
    # soft landing unchanged when off
    r0 = simulate("copter", duration_s=120.0, seed=0, **QUIET)
    assert r0.trajectory.events == ()


@pytest.mark.parametrize("mode,rate,bound", [("instant", 25.0, None), ("average", 25.0, 0.01),
                                             ("average", 400.0, 0.01)])
def test_touchdown_through_the_ins(mode, rate, bound):
    """What real logs do: integrating instantaneous 25 Hz samples across a 50 ms, 8 g impact
    misses the impulse (the INS vertical speed jumps); interval means carry it whole."""
    from baroins_cli.core.ins import free_inertial
    r = simulate("copter", duration_s=120.0, seed=0, imu_mode=mode, imu_rate_hz=rate,
                 touchdown_g=8.0, **QUIET)
    tr = r.truth
    (_, a, b), = r.trajectory.events
    t = tr.t_imu_s
    sel = (t > r.params.t0_s + a - 2.0) & (t < r.params.t0_s + b + 2.0)
    C = euler_to_dcm(tr.roll_rad, tr.pitch_rad, tr.yaw_rad)
    fd = np.einsum("nj,nj->n", C[:, 2, :], _acc(r))
    i0 = np.argmax(sel)
    _, v = free_inertial(t[sel], fd[sel], tr.alt_imu_m[i0], tr.vz_imu_mps[i0],
                         lat_deg=r.params.lat_deg)
    err = v[-1] - tr.vz_imu_mps[sel][-1]
    if bound is None:
        # the samples see the pulse where they happen to fall: sum a(t_k) dt != v_contact
        ti = t[sel]
        a_up = -r.trajectory.evaluate(ti)["acc_ned_mps2"][:, 2]
        predicted = np.sum(a_up[:-1] * np.diff(ti)) - (tr.vz_imu_mps[sel][-1] - tr.vz_imu_mps[i0])
        assert abs(err) > 0.3
        assert err == pytest.approx(predicted, abs=0.02)
    else:
        assert abs(err) < bound


def test_clipping_is_exact_and_survives_every_format(tmp_path):
    r = simulate("copter", duration_s=85.0, seed=3, imu_mode="instant", imu_rate_hz=200.0,
                 imu_internal_rate_hz=1000.0, touchdown_g=25.0, touchdown_s=0.05,
                 acc_range_g=16.0, **QUIET)
    acc = _acc(r)
    lim = 16.0 * G0
    assert acc.min() == -lim and np.abs(acc).max() == lim
    raw = r.truth.f_body_true_mps2                       # no noise/vibration: the unclipped value
    np.testing.assert_array_equal(r.truth.imu_effects.clipped, np.abs(raw) >= lim)
    assert r.truth.imu_effects.clipped[:, 2].sum() >= 5
    np.testing.assert_array_equal(acc, np.clip(raw, -lim, lim))
    tf = r.truth_frame()
    assert tf["acc_clipped_n"].sum() == r.truth.imu_effects.clipped.any(axis=1).sum()
    from baroins_cli.io import read_log
    for ext in ("bin", "tlog", "ulg", "csv"):
        path = tmp_path / f"c.{ext}"
        write_sim(r, path)
        got = read_log(path).get("imu").data["acc_z_mps2"].to_numpy()
        assert got.min() == pytest.approx(-lim, abs=2e-5), ext            # float32 fields
        assert (got <= -lim + 2e-5).sum() == r.truth.imu_effects.clipped[:, 2].sum(), ext
    t = pd.read_csv(tmp_path / "c.truth.csv")
    assert t["acc_clipped_n"].sum() == r.truth.imu_effects.clipped.any(axis=1).sum()


def test_averaged_clipping_saturates_the_internal_samples():
    r = simulate("copter", duration_s=90.0, seed=3, imu_mode="average", imu_rate_hz=100.0,
                 imu_internal_rate_hz=1000.0, touchdown_g=25.0, touchdown_s=0.05,
                 acc_range_g=16.0, **QUIET)
    lim = 16.0 * G0
    t = r.truth.t_imu_s
    ti = (t[:, None] - (9 - np.arange(10))[None, :] / 1000.0).ravel()
    fb, _ = _f_body(r.trajectory, ti)
    expect = np.clip(fb, -lim, lim).reshape(len(t), 10, 3).mean(axis=1)
    np.testing.assert_allclose(_acc(r), expect, atol=1e-12)
    assert fb[:, 2].min() < -lim                       # the impact exceeds the range
    assert _acc(r)[:, 2].min() == pytest.approx(-lim, abs=1e-9)
    # windows partly saturated: flagged, and their mean lies inside the range
    part = r.truth.imu_effects.clipped[:, 2] & (_acc(r)[:, 2] > -lim + 1.0)
    assert part.sum() >= 1 and r.truth.imu_effects.clipped[:, 2].sum() >= 2


# ------------------------------------------------------------------------------------------
# fixed-wing and QuadPlane
# ------------------------------------------------------------------------------------------
def test_plane_sustained_turns_bank_and_load_factor():
    r = simulate("plane", duration_s=900.0, seed=0, imu_rate_hz=50.0, **QUIET)
    tr, p = r.truth, r.params
    turns = [e for e in r.trajectory.events if e[0] == "turn"]
    assert len(turns) >= 8
    banks = []
    for _, a, b, bank_cmd in turns:
        sel = (tr.t_imu_s > p.t0_s + a + 0.5) & (tr.t_imu_s < p.t0_s + b - 0.5)
        if sel.sum() < 50:
            continue
        t = tr.t_imu_s[sel]
        e = r.trajectory.evaluate(t)
        v = e["vel_ned_mps"]
        # second path: speed, turn rate and vertical acceleration from the truth kinematics
        V = np.hypot(v[:, 0], v[:, 1])
        rate = np.gradient(np.unwrap(np.arctan2(v[:, 1], v[:, 0])), t)
        ad = np.gradient(v[:, 2], t)
        g = gravity_mps2(p.lat_deg, e["alt_m"])
        theta = tr.pitch_rad[sel]
        roll_cf = np.arctan(V * rate / (np.cos(theta) * (g - ad)))
        inner = slice(3, -3)                                   # np.gradient's end points
        np.testing.assert_allclose(tr.roll_rad[sel][inner], roll_cf[inner], atol=2e-5)
        fz_cf = -np.cos(theta) * (g - ad) / np.cos(roll_cf)    # load factor along body z
        np.testing.assert_allclose(_acc(r)[sel, 2][inner], fz_cf[inner], atol=2e-4)
        np.testing.assert_allclose(_acc(r)[sel, 1], 0.0, atol=1e-9)    # coordinated
        # steady: constant bank in a level turn, equal to the commanded one within the AoA
        # correction tan(roll) = tan(bank) / cos(theta)
        level = np.abs(v[:, 2]) < 1e-6
        if level.sum() > 20:
            assert np.ptp(tr.roll_rad[sel][level]) < 1e-6
        banks.append(np.degrees(np.abs(tr.roll_rad[sel]).mean()))
    assert min(banks) > 19.0 and max(banks) < 42.0


def test_plane_catapult_launch_peak():
    r = simulate("plane", duration_s=300.0, seed=0, catapult_g=10.0, **QUIET)
    (_, a, b), = [e for e in r.trajectory.events if e[0] == "catapult"]
    t = r.params.t0_s + np.linspace(a, b, 4001)
    fb, e = _f_body(r.trajectory, t)
    assert fb[:, 0].max() == pytest.approx(10.0 * G0, rel=1e-6)        # forward 10 g
    assert np.hypot(*e["vel_ned_mps"][-1, :2].T) == pytest.approx(18.0, abs=1e-9)
    ev0 = r.trajectory.evaluate(np.array([r.params.t0_s]))
    assert ev0["alt_m"][0] == r.params.home_alt_m                      # starts on the ground


def test_plane_air_start_begins_mid_flight():
    r = simulate("plane", duration_s=600.0, seed=0, air_start=True, **QUIET)
    tr = r.truth
    assert tr.alt_imu_m[0] - r.params.home_alt_m == pytest.approx(150.0, abs=1e-6)
    assert tr.vz_imu_mps[0] == pytest.approx(1.5, abs=1e-6)
    assert abs(tr.alt_imu_m[-1] - r.params.home_alt_m) < 1e-9          # lands
    assert r.series.meta["vehicle"] == "plane"


def test_quadplane_takes_off_vertically_transitions_and_lands():
    r = simulate("quadplane", duration_s=600.0, seed=0, touchdown_g=10.0, **QUIET)
    tr, p = r.truth, r.params
    e = r.trajectory.evaluate(tr.t_imu_s)
    vh = np.hypot(e["vel_ned_mps"][:, 0], e["vel_ned_mps"][:, 1])
    h = tr.alt_imu_m - p.home_alt_m
    first_up = np.argmax(h > 1.0)
    assert vh[first_up] < 1e-9                                           # vertical take-off
    assert vh.max() == pytest.approx(22.0, abs=1e-6)                     # transitioned
    assert len([x for x in r.trajectory.events if x[0] == "turn"]) >= 4
    assert abs(h[-1]) < 1e-9 and vh[-1] < 1e-9
    # level nose in hover: pitch only from the forward blend
    hover = (h > 5.0) & (vh < 1e-6)
    assert np.abs(tr.pitch_rad[hover]).max() < 1e-9
    assert r.series.meta["vehicle"] == "quadplane"


@pytest.mark.parametrize("ext", ["bin", "tlog", "ulg"])
def test_new_profiles_read_back(tmp_path, ext):
    from baroins_cli.io import read_log
    r = simulate("quadplane", duration_s=250.0, seed=1, imu_rate_hz=25.0, imu_mode="instant",
                 vib_rms_mps2=2.0, att_rate_hz=10.0)
    path = tmp_path / f"q.{ext}"
    write_sim(r, path)
    got = read_log(path)
    np.testing.assert_allclose(got.get("imu").data["acc_z_mps2"], _acc(r)[:, 2], atol=1e-5)
    assert got.get("attitude").rate_hz == pytest.approx(10.0)


# ------------------------------------------------------------------------------------------
# baro scale, attitude error, GPS
# ------------------------------------------------------------------------------------------
def test_baro_scale_error():
    r = simulate("copter", duration_s=120.0, seed=5, baro_scale=1.05)
    tr, p = r.truth, r.params
    baro = r.series.get("baro").data["alt_m"].to_numpy()
    np.testing.assert_allclose(baro - p.home_alt_m,
                               1.05 * (tr.alt_baro_true_m - p.home_alt_m) + tr.baro_gm_m
                               + tr.baro_white_m, atol=1e-9)
    tf = r.truth_frame()
    np.testing.assert_allclose(tf["baro_error_m"], baro - tr.alt_baro_true_m, atol=1e-9)
    np.testing.assert_allclose(tf["baro_scale_error_m"],
                               0.05 * (tr.alt_baro_true_m - p.home_alt_m), atol=1e-12)
    # same seed without the scale: identical except for the scale term
    r1 = simulate("copter", duration_s=120.0, seed=5)
    np.testing.assert_allclose(baro - r1.series.get("baro").data["alt_m"].to_numpy(),
                               0.05 * (tr.alt_baro_true_m - p.home_alt_m), atol=1e-9)


def test_attitude_error_and_rate():
    r = simulate("copter", duration_s=1200.0, seed=7, att_rate_hz=10.0, att_noise_rad=0.002,
                 att_gm_rad=0.01, att_gm_tau_s=20.0)
    err = r.truth.att_error.error_rad
    assert r.series.get("attitude").rate_hz == pytest.approx(10.0)
    # GM std 0.01 over 1200 s / 20 s = 60 correlation times: std within ~ 25 %
    assert err[:, :2].std(axis=0) == pytest.approx(np.full(2, np.hypot(0.01, 0.002)), rel=0.3)
    # lag-1 correlation exp(-dt/tau) of the GM part, diluted by the white part
    x = err[:, 0] - err[:, 0].mean()
    rho1 = np.dot(x[1:], x[:-1]) / np.dot(x, x)
    assert rho1 == pytest.approx(np.exp(-0.1 / 20.0) * 1e-4 / (1e-4 + 4e-6), abs=0.02)
    att = r.series.get("attitude").data
    tr = r.trajectory.evaluate(att["t_s"].to_numpy())
    np.testing.assert_allclose(att["roll_rad"] - tr["roll_rad"], err[:, 0], atol=1e-12)


def test_gps_is_5hz_with_noise():
    r = simulate("copter", duration_s=300.0, seed=8, gps_hnoise_m=1.5)
    ref = r.series.get("ref")
    assert ref.rate_hz == pytest.approx(5.0)
    tr = r.trajectory.evaluate(ref.data["t_s"].to_numpy())
    dn = np.radians(ref.data["lat_deg"].to_numpy() - tr["lat_deg"]) * 6.37e6
    assert dn.std() == pytest.approx(1.5, rel=0.15)
    assert np.abs(r.truth.ref_error_m).std() > 0.5


# ------------------------------------------------------------------------------------------
# presets and CLI
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(presets.PRESETS))
def test_presets_in_one_line(name):
    profile = presets.PRESETS[name][0]
    r = presets.flight(name, seed=3, duration_s=300.0)
    p = r.params
    assert p.profile == profile and p.seed == 3 and p.duration_s == 300.0
    assert p.gps_rate_hz == 5.0 and p.att_rate_hz == 10.0 and p.vib_rms_mps2 > 0
    assert r.series.get("imu").rate_hz == pytest.approx(p.imu_rate_hz)
    tn = presets.true_noise(p)
    assert tn["baro_sigma2_m2"] == p.baro_sigma_m ** 2
    # the logged white noise has the documented per-sample std
    n = r.truth.acc_noise_body_mps2
    assert n.std() == pytest.approx(tn["acc_white_std_mps2"], rel=5 / np.sqrt(2 * n.size))
    # the same thing simulate() returns (checked on the cheapest)
    if name == "plane_air":
        again = simulate(params=presets.params(name, seed=3, duration_s=300.0))
        np.testing.assert_array_equal(_acc(again), _acc(r))


def test_presets_override_and_unknown():
    r = presets.params("plane_catapult", baro_scale=1.05, seed=1)
    assert r.baro_scale == 1.05 and r.profile == "plane"
    assert (r.baro_sigma_m, r.baro_white_m) == (2.0, 0.5)
    q = presets.params("plane_catapult", baro="sitl", baro_white_m=0.2)
    assert (q.baro_sigma_m, q.baro_white_m) == (0.3, 0.2)
    from baroins_cli.errors import UsageError
    with pytest.raises(UsageError, match="unknown preset"):
        presets.params("nope")
    with pytest.raises(UsageError, match="unknown preset baro"):
        presets.params("quadplane", baro="nope")


def test_cli_preset_and_new_options(tmp_path):
    out = tmp_path / "v.bin"
    res = CliRunner().invoke(cli, ["simulate", "-o", str(out), "--preset", "copter_vibe25",
                                   "--duration", "100", "--seed", "2"])
    assert res.exit_code == 0, res.output
    api = presets.flight("copter_vibe25", seed=2, duration_s=100.0)
    from baroins_cli.io import read_log
    np.testing.assert_allclose(read_log(out).get("imu").data["acc_z_mps2"], _acc(api)[:, 2],
                               atol=1e-5)
    out = tmp_path / "p.ulg"
    res = CliRunner().invoke(cli, ["simulate", "-o", str(out), "--profile", "aircraft",
                                   "--duration", "300", "--imu-mode", "average",
                                   "--imu-rate", "100", "--vib-rms", "2", "--vib-harmonics",
                                   "1,0.3", "--baro-scale", "1.05", "--acc-range", "16",
                                   "--touchdown-g", "6", "--air-start"])
    assert res.exit_code == 0, res.output
    t = pd.read_csv(tmp_path / "p.truth.csv")
    assert "baro_scale_error_m" in t and "acc_clipped_n" in t
    out = tmp_path / "q.csv"
    res = CliRunner().invoke(cli, ["simulate", "-o", str(out), "--preset", "plane_air",
                                   "--preset-baro", "sitl", "--duration", "300"])
    assert res.exit_code == 0, res.output
    t = pd.read_csv(tmp_path / "q.truth.csv")
    assert 0.05 < t["baro_white_error_m"].std() < 0.15           # white 0.1 m


@pytest.mark.parametrize("args,msg", [
    (["--imu-mode", "average", "--imu-rate", "400", "--imu-internal-rate", "100"],
     "must be between the IMU log rate"),
    (["--baro-scale", "3"], "must be between 0.5 and 1.5"),
    (["--acc-range", "1"], "below 2 g"),
    (["--air-start"], "for the plane profile"),
    (["--preset", "quadplane", "--profile", "copter"], "is a quadplane flight"),
    (["--vib-rms", "-1"], "must be a finite number >= 0"),
    (["--preset-baro", "sitl"], "--preset-baro needs --preset"),
])
def test_cli_bad_new_options(tmp_path, args, msg):
    assert_simulate_refuses(tmp_path, args, msg)


def test_true_config_holds_the_simulated_truth():
    """presets.true_config: the parameter set's baro model and effective A, as fuse config keys
    that resolve_config accepts."""
    from baroins_cli.config import resolve_config
    from baroins_cli.sim import presets

    p = presets.params("quadplane", seed=1, duration_s=300.0, baro="sitl")
    cfg = presets.true_config(p)
    tn = presets.true_noise(p)
    assert cfg["baro_error"]["sigma2_m2"] == pytest.approx(0.3 ** 2)
    assert cfg["baro_error"]["white_noise_std_m"] == 0.1
    assert cfg["accelerometer"]["psd_m2_per_s3"] == tn["acc_effective_psd_m2ps3"]
    full = resolve_config(cfg)
    assert full["baro_error"]["omega_rad_per_s"] == 0.17 and full["baro_error"]["scale"] == 1.0
