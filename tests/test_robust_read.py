"""Screening keeps every valid sample (docs/robustness.md): angles of any size, yaw optional,
quaternion-only attitude, one bad timestamp costs one sample in every format, the ULog and
tlog readers resynchronise after junk, a duplicated tlog block is dropped (not a reboot), an
attitude stream that stops early leaves the rest of the log to the baro (with a warning).
Every reproducer is built from a seeded simulation (tests/hostile_logs.py)."""
from __future__ import annotations

import numpy as np
import pytest

import hostile_logs as H
from baroins_cli.align import align


@pytest.fixture(scope="module")
def sim():
    return H.short_sim()


_read = H.read_bytes


def _lengths(fs) -> dict:
    return {f"{s.kind}{s.instance}": len(s) for s in fs.streams}


@pytest.fixture(scope="module")
def clean(sim):
    return {ext: _read(H.log_bytes(sim, ext), ext) for ext in ("bin", "tlog", "ulg", "csv")}


# ------------------------------------------------------------------ angles of any size
def _quaternion_only(r):
    import copy

    r = copy.deepcopy(r)
    s = r.series.get("attitude")
    df = s.data
    ro, pi, ya = (df[c].to_numpy() / 2 for c in ("roll_rad", "pitch_rad", "yaw_rad"))
    cr, sr, cp, sp, cy, sy = np.cos(ro), np.sin(ro), np.cos(pi), np.sin(pi), np.cos(ya), np.sin(ya)
    q = {"q_w": cr * cp * cy + sr * sp * sy, "q_x": sr * cp * cy - cr * sp * sy,
         "q_y": cr * sp * cy + sr * cp * sy, "q_z": cr * cp * sy - sr * sp * cy}
    # the other hemisphere (-q is the same rotation): valid, and unusual
    s.data = {"t_s": df["t_s"].to_numpy(), **{k: -v for k, v in q.items()}}
    return r


ENCODINGS = {
    "yaw unwrapped (+20 turns)": lambda r: H.with_column(r, "attitude", "yaw_rad", lambda y: y + 40 * np.pi),
    "yaw in degrees": lambda r: H.with_column(r, "attitude", "yaw_rad", lambda y: np.degrees(y) % 360),
    "yaw 0..2pi": lambda r: H.with_column(r, "attitude", "yaw_rad", lambda y: y % (2 * np.pi)),
    "no yaw column": lambda r: H.with_column(r, "attitude", "yaw_rad", lambda y: None),
    "roll and pitch +-2pi k": lambda r: H.with_column(
        H.with_column(r, "attitude", "roll_rad", lambda a: a + 2 * np.pi * (np.arange(len(a)) % 7)),
        "attitude", "pitch_rad", lambda a: a - 6 * np.pi),
    "quaternions only": _quaternion_only,
}


@pytest.mark.parametrize("how", list(ENCODINGS))
def test_csv_attitude_of_any_valid_encoding_is_used(sim, clean, how):
    fs = _read(H.log_bytes(ENCODINGS[how](sim), "csv"), "csv")
    assert _lengths(fs) == _lengths(clean["csv"])
    assert fs.damage.records_rejected == 0, fs.damage.summary()
    a, b = align(fs), align(clean["csv"])
    assert "attitude" in a.sources and "gyro" not in a.sources["attitude"]
    np.testing.assert_array_equal(a.t_s, b.t_s)
    np.testing.assert_allclose(a.f_down_mps2, b.f_down_mps2, rtol=0, atol=1e-9)


@pytest.mark.parametrize("ext", ["bin", "tlog"])
def test_unwrapped_yaw_kept_in_binary_logs(sim, clean, ext):
    r = H.with_column(sim, "attitude", "yaw_rad", lambda y: y + 40 * np.pi)   # 3600 deg more
    fs = _read(H.log_bytes(r, ext), ext)
    assert _lengths(fs) == _lengths(clean[ext])
    assert fs.damage.records_rejected == 0, fs.damage.summary()
    np.testing.assert_allclose(align(fs).f_down_mps2, align(clean[ext]).f_down_mps2, atol=1e-6)


# ------------------------------------------------------------------ one bad stamp, one sample
@pytest.mark.parametrize("ext", ["bin", "tlog", "ulg", "csv"])
@pytest.mark.parametrize("t_bad", [1e12, 1e9])
def test_one_bad_imu_stamp_costs_one_sample(sim, clean, ext, t_bad):
    """1e12 s is 1e18 us (before: the next 12 199 samples were dropped as backward).  (The
    DataFlash and CSV writers sort by time: there the stamp ends the file.)"""
    n = len(sim.series.get("imu"))
    r = H.with_value(sim, "imu", "t_s", n // 2, t_bad)
    fs = _read(H.log_bytes(r, ext), ext)
    imu, ref = fs.get("imu"), clean[ext].get("imu")
    assert len(imu) == len(ref) - 1, fs.damage.summary()
    assert imu.t_s[-1] == ref.t_s[-1]
    others = {k: v for k, v in _lengths(fs).items() if not k.startswith("imu")}
    assert all(others[k] == v for k, v in _lengths(clean[ext]).items()
               if k in others and not (ext == "tlog" and k == "baro3"))


def test_csv_row_with_a_stamp_out_of_order_costs_that_row(sim, clean):
    data = H.log_bytes(sim, "csv")
    n_rows = data.count(b"\n") - 1

    def poke(t):
        t = t.copy()
        t[n_rows // 2] = 1e9                   # far ahead, in the middle of the file
        t[n_rows // 3] = t[n_rows // 3] - 30   # 30 s back
        return t

    fs = _read(H.csv_with_time(data, poke), "csv")
    assert fs.damage.records_rejected == 2                 # two rows
    assert "out of order with or far from its neighbours" in fs.damage.summary()
    lost = {k: v - _lengths(fs)[k] for k, v in _lengths(clean["csv"]).items()}
    assert all(0 <= x <= 2 for x in lost.values()) and lost["imu0"] == 2   # both IMU rows


def test_csv_that_is_not_sorted_is_still_refused(sim):
    from baroins_cli.errors import InputError

    data = H.log_bytes(sim, "csv")

    def swap_pairs(t):             # every 20th pair of rows swapped: 5 % of the rows
        t = t.copy()
        i = np.arange(100, len(t) - 1, 20)
        t[i], t[i + 1] = t[i + 1].copy(), t[i].copy()
        return t

    with pytest.raises(InputError, match="time goes backwards"):
        _read(H.csv_with_time(data, swap_pairs), "csv")


def test_tlog_boot_clock_spike_is_no_reboot(sim, clean):
    data = H.log_bytes(sim, "tlog")
    n_att = [0]

    def poke(k, msg):
        if msg.get_type() == "ATTITUDE":
            n_att[0] += 1
            if n_att[0] == 800:           # one ATTITUDE stamped 2^32 - 1 ms (49.7 days)
                msg.time_boot_ms = 2 ** 32 - 1
                return msg
        return None

    fs = _read(H.tlog_map(data, poke), "tlog")
    assert "reboot" not in fs.damage.summary()
    want = _lengths(clean["tlog"])
    want["attitude0"] -= 1
    assert _lengths(fs) == want


# ------------------------------------------------------------------ junk and repeated blocks
@pytest.mark.parametrize("ext", ["ulg", "tlog"])
def test_reader_resynchronises_after_junk(sim, clean, ext):
    data = H.log_bytes(sim, ext)
    rng = np.random.default_rng(23)
    want = _lengths(clean[ext])
    for _ in range(3):
        pos = int(rng.integers(len(data) // 4, 3 * len(data) // 4))
        junk = rng.integers(0, 256, 100).astype(np.uint8).tobytes()
        fs = _read(data[:pos] + junk + data[pos:], ext)
        got = _lengths(fs)
        # the junk cuts one message (or two: the one it lands in and a neighbour)
        assert set(got) == set(want)
        assert sum(want.values()) - sum(got.values()) <= 2, (got, want)
        assert fs.damage.bytes_skipped >= 90
        for s in fs.streams:
            assert s.t_s[-1] == clean[ext].get(s.kind, s.instance).t_s[-1]
    if ext == "ulg":
        assert "resynchronised" in fs.damage.summary()


@pytest.mark.parametrize("span_s", [0.1, 15.0])
def test_tlog_duplicated_block_dropped_not_taken_for_a_reboot(sim, clean, span_s):
    """A block of the file written twice: 4 kB (0.1 s of this log) or 15 s of it (more than
    the 10 s drop that marks a reboot: it was read as one and a whole session dropped)."""
    data = H.log_bytes(sim, "tlog")
    size = 4096 if span_s < 1 else int(len(data) * span_s / 80.0)
    a = len(data) // 2
    fs = _read(data[:a + size] + data[a:a + size] + data[a + size:], "tlog")
    s = fs.damage.summary()
    assert "reboot" not in s
    assert "repeat earlier ones byte for byte" in s
    assert _lengths(fs) == _lengths(clean["tlog"]), s


# ------------------------------------------------------------------ a stream that ends early
@pytest.fixture(scope="module")
def att40(sim):
    r = H.with_column(sim, "attitude", "t_s", lambda t: t)
    s = r.series.get("attitude")
    s.data = s.data[s.data["t_s"] <= 40.0].reset_index(drop=True)
    return _read(H.log_bytes(r, "csv"), "csv")


@pytest.mark.parametrize("model", ["paper+bias", "loop3"])
def test_attitude_that_stops_early_leaves_the_rest_to_the_baro(att40, model):
    from baroins_cli.pipeline.fuse import fuse

    run = fuse(att40, model=model)
    res = run.result
    tb = run.inputs.t_baro_s
    assert res.t_s[0] == tb[0] and res.t_s[-1] == tb[-1]      # not cut at 40 s
    after = res.t_s > 40.5
    assert after.sum() > 700
    st = res.status_names()
    assert set(st[after]) == {"gap"}
    # beyond the last run's edge state (carried EDGE_S seconds at constant speed, weighed with
    # the baro) the baro itself
    from baroins_cli.estimate.fuse import EDGE_S

    far = res.t_s > 40.0 + EDGE_S + 0.5
    np.testing.assert_array_equal(res.alt_fused_m[far], res.alt_baro_m[far])
    assert np.isfinite(res.alt_fused_m[after]).all()
    assert np.isnan(res.alt_ins_free_m[after]).all()
    assert (st[res.t_s < 39.0] != "gap").all()
    w = [x for x in run.summary["warnings"] if "stops at 40.0 s" in x]
    assert w and "the attitude" in w[0] and "baro alone" in w[0]


def _cut(sim, t0, kinds):
    r = sim
    for kind in kinds:
        r = H.with_column(r, kind, "t_s", lambda t: t)
        s = r.series.get(kind)
        s.data = s.data[s.data["t_s"] >= t0].reset_index(drop=True)
    return _read(H.log_bytes(r, "csv"), "csv")


def test_baro_epochs_before_the_inertial_data_leave_the_fused_altitude_unchanged(sim):
    """The IMU and the attitude start 5 s after the baro (a logger that starts its sensors
    one after the other): the first 5 s are the baro alone, and everywhere else the fused
    altitude is the one of the same inputs without those baro samples (the scale pivots on
    the first baro sample with INS, not on the first baro sample: it moved the fused
    altitude by up to 19 mm on a real ULog whose baro starts 0.06 s before its IMU)."""
    import dataclasses

    from baroins_cli.pipeline.fuse import fuse_aligned as fuse_inputs

    t0 = 5.0
    inp = align(_cut(sim, t0, ("imu", "attitude")))
    k = inp.t_baro_s >= inp.t_s[0]
    cut = dataclasses.replace(inp, t_baro_s=inp.t_baro_s[k], alt_baro_m=inp.alt_baro_m[k], **{
        f: getattr(inp, f)[k] for f in ("baro_temp_c", "baro_pressure_pa")
        if getattr(inp, f) is not None})
    late = fuse_inputs(inp, None, model="paper+bias")
    both = fuse_inputs(cut, None, model="paper+bias")
    before = late.t_s < both.t_s[0]
    assert late.t_s[0] < 1.5 and both.t_s[0] >= t0
    assert before.sum() >= 0.95 * (t0 - late.t_s[0]) * 20      # 20 Hz baro: every epoch kept
    st = late.status_names()
    assert set(st[before]) == {"gap"}
    # within EDGE_S of the first INS epoch: the first run's state carried back, weighed with
    # the baro: closer to the truth than the baro alone there
    e_f = late.alt_fused_m[before] - late.alt_truth_m[before]
    e_b = late.alt_baro_m[before] - late.alt_truth_m[before]
    assert np.isfinite(e_f).all() and np.std(e_f) < np.std(e_b)
    assert (late.alt_fused_std_m[before] > 0).all()
    rest = ~before
    np.testing.assert_array_equal(late.t_s[rest], both.t_s)
    np.testing.assert_allclose(late.alt_fused_m[rest], both.alt_fused_m, rtol=0, atol=1e-9)
