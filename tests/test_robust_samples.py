"""Robust to single samples, the readers' part (docs/robustness.md): a lone accelerometer sample of
-200 m/s^2 in range, or a lone roll of 3 rad, is found by the Hampel test of io/screen.py,
replaced from its neighbours and counted; a real impact, launch or landing, which several
samples show, is kept (no dev-set log loses a sample to it: docs/robustness.md)."""
from __future__ import annotations

import numpy as np
import pytest

import hostile_logs as H
from baroins_cli.io.screen import HAMPEL_ACC_MPS2, lone_glitches


def test_lone_glitch_found_events_of_several_samples_kept():
    rng = np.random.default_rng(5)
    n = 200_000
    x = -9.8 + rng.normal(0, 3.0, n)           # a vibrating IMU: 3 m/s^2 of noise
    assert not lone_glitches(x, HAMPEL_ACC_MPS2).any()
    y = x.copy()
    y[1000] = -200.0                            # one glitch in range
    y[5000:5004] = -9.8 + np.array([60.0, 110.0, 90.0, 40.0])     # an impact, 4 samples
    y[9000:9002] = [80.0, 75.0]                 # two samples: not a lone glitch either
    y[20000] = 150.0                            # a glitch next to an event ...
    y[20003] = 60.0                             # ... is not lone: its window is not quiet
    np.testing.assert_array_equal(np.flatnonzero(lone_glitches(y, HAMPEL_ACC_MPS2)), [1000])
    z = x.copy()
    z[[0, n - 1]] = [300.0, -300.0]             # at the ends too
    np.testing.assert_array_equal(np.flatnonzero(lone_glitches(z, HAMPEL_ACC_MPS2)), [0, n - 1])
    assert not lone_glitches(np.full(50, np.nan), 1.0).any()


def test_fast_floor_keeps_a_sample_among_lively_neighbours():
    """At 100 Hz and above the floor is 0.5 g, but the sample must stand 4x further out than
    its furthest neighbour: a SITL quadplane's transition (a sample 3 g off among neighbours
    1 g apart) is kept; the same sample in a quiet hover is a glitch."""
    from baroins_cli.io.screen import HAMPEL_ACC_FAST_MPS2, HAMPEL_FAST_STANDOUT

    lively = np.array([12.37, 12.45, 12.85, 13.3, 5.06, -17.12, 19.57, 19.81, 14.62, 10.04,
                       2.59, 8.0, 9.0])
    assert not lone_glitches(lively, HAMPEL_ACC_FAST_MPS2, quiet_floor=HAMPEL_ACC_FAST_MPS2,
                             standout=HAMPEL_FAST_STANDOUT).any()
    quiet = np.full(13, -9.8) + np.random.default_rng(2).normal(0, 0.05, 13)
    quiet[6] = 0.0
    np.testing.assert_array_equal(np.flatnonzero(lone_glitches(
        quiet, HAMPEL_ACC_FAST_MPS2, quiet_floor=HAMPEL_ACC_FAST_MPS2,
        standout=HAMPEL_FAST_STANDOUT)), [6])
    # the 5 g floor of a slow log leaves it
    assert not lone_glitches(quiet, HAMPEL_ACC_MPS2).any()


def test_step_and_ramp_are_no_glitches():
    t = np.arange(2000) * 0.01
    step = np.where(t < 10, -9.8, -60.0)        # a sustained change (a climb-out, a launch)
    ramp = np.where(t < 10, 0.0, (t - 10) * 400.0)
    assert not lone_glitches(step, HAMPEL_ACC_MPS2).any()
    assert not lone_glitches(ramp, HAMPEL_ACC_MPS2).any()


@pytest.fixture(scope="module")
def sim():
    return H.short_sim()


_read = H.read_bytes


@pytest.mark.parametrize("value", [-200.0, 0.0, 9.8])
@pytest.mark.parametrize("ext", ["bin", "tlog", "ulg", "csv"])
def test_lone_accelerometer_sample_repaired_in_every_format(sim, ext, value):
    """-200 m/s^2, and at 100 Hz and above a sample 1 g or 2 g off (acc_z 0 or +9.8 in a
    hover at -9.8: the poison fuzz's samples that moved the fused RMS by 6-14 %)."""
    imu0 = sim.series.get("imu")
    i = len(imu0) // 2
    assert 1.0 / np.median(np.diff(imu0.t_s)) >= 100.0
    fs0 = _read(H.log_bytes(sim, ext), ext)
    fs = _read(H.log_bytes(H.with_value(sim, "imu", "acc_z_mps2", i, value), ext), ext)
    assert fs.damage.samples_repaired == 1 and "Hampel" in fs.damage.summary()
    a, b = fs.get("imu"), fs0.get("imu")
    assert len(a) == len(b)
    z = a.column("acc_z_mps2")
    k = int(np.argmin(np.abs(a.t_s - imu0.t_s[i])))
    # replaced by the mean of its two neighbours (evenly spaced samples)
    assert z[k] == pytest.approx(0.5 * (z[k - 1] + z[k + 1]), abs=1e-6)
    mask = np.ones(len(z), bool)
    mask[k] = False
    np.testing.assert_array_equal(z[mask], b.column("acc_z_mps2")[mask])


@pytest.mark.parametrize("ext", ["bin", "tlog", "csv"])
def test_lone_roll_sample_repaired(sim, ext):
    att0 = sim.series.get("attitude")
    i = len(att0) // 2
    fs0 = _read(H.log_bytes(sim, ext), ext)
    fs = _read(H.log_bytes(H.with_value(sim, "attitude", "roll_rad", i, 3.0), ext), ext)
    assert fs.damage.samples_repaired == 1
    r, r0 = fs.get("attitude").column("roll_rad"), fs0.get("attitude").column("roll_rad")
    assert len(r) == len(r0)
    k = int(np.argmax(np.abs(r - r0)))
    assert abs(r[k] - r0[k]) < 0.05                  # 3 rad off before, now a neighbour's


def test_quaternion_glitch_repaired_as_a_rotation(sim):
    """A ULog's attitude is a quaternion: one sample rolled by 3 rad, repaired to a unit
    quaternion between its neighbours."""
    from baroins_cli.align import down_vector_body

    att = sim.series.get("attitude")
    i = len(att) // 2
    r = H.with_value(sim, "attitude", "roll_rad", i, 3.0)
    fs = _read(H.log_bytes(r, "ulg"), "ulg")
    assert fs.damage.samples_repaired == 1
    a = fs.get("attitude")
    q = np.column_stack([a.column(c) for c in ("q_w", "q_x", "q_y", "q_z")])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    d = down_vector_body({c: a.column(c) for c in ("q_w", "q_x", "q_y", "q_z")})
    assert np.max(np.abs(np.diff(d[:, 2]))) < 0.05       # no sample far from its neighbours


@pytest.mark.slow
@pytest.mark.parametrize("ext, kind, col, value", [
    ("tlog", "imu", "acc_z_mps2", -200.0),
    ("csv", "attitude", "roll_rad", 3.0),
])
def test_one_glitch_moves_no_fused_value(sim, ext, kind, col, value):
    """Before: one -200 m/s^2 sample moved the fused altitude by up to 1.7 m (RMS 0.75 ->
    0.92 m), one roll of 3 rad by 0.76 m.  Now no fused value moves by more than 3 sigma of
    its own std, and the RMS against truth by no more than 5 %."""
    from baroins_cli.pipeline.fuse import fuse

    i = len(sim.series.get(kind)) // 2
    runs = [fuse(_read(H.log_bytes(r, ext), ext))
            for r in (sim, H.with_value(sim, kind, col, i, value))]
    a, b = (r.result for r in runs)
    np.testing.assert_array_equal(a.t_s, b.t_s)
    assert np.max(np.abs(b.alt_fused_m - a.alt_fused_m) / a.alt_fused_std_m) < 3.0
    ra, rb = (r.summary["scores"]["rms_m"]["fused"] for r in runs)
    assert abs(rb / ra - 1.0) < 0.05
