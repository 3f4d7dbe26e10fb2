"""The property test of docs/robustness.md: screening keeps every valid sample.

200 seeded simulated flights, each written in the four formats with unusual but valid
encodings (yaw unwrapped, in 0..2pi or in degrees, no yaw column, quaternions only in the
other hemisphere; Unix-epoch clocks, duplicated timestamps, uneven steps), read back: every
reader plus io/screen.py must give back every sample written, stream by stream.  The reader
and the screen only (no fuse), short flights at low rates, so that 800 reads stay within
about a minute on the shared machine.

What each format can carry (its writer, the firmware's types): CSV every encoding; ATTITUDE
in a tlog takes any yaw (float rad) but its time_boot_ms (uint32 ms) no Unix clock; a
DataFlash ATT stores roll, pitch and yaw as centidegrees (int16/uint16, ArduPilot's yaw
0..360) and a ULog a quaternion, so there only the clocks vary.
"""
from __future__ import annotations

import copy
import io

import numpy as np
import pytest

import hostile_logs as H
from baroins_cli.io import read_log

N_FLIGHTS = 200
KINDS = ("imu", "attitude", "baro", "ref", "truth")
UNIX_S = 1_767_225_600.0          # 2026-01-01 in Unix seconds


def _flight(seed: int):
    """An 80 s copter at low rates, cut to a 15 s window (what the readers see varies with
    the seed: take-off, turns, climbs)."""
    from baroins_cli.sim.simulator import simulate

    r = simulate("copter", duration_s=80, seed=seed, imu_rate_hz=25, att_rate_hz=10,
                 baro_rate_hz=10, gps_rate_hz=2, truth_rate_hz=5)
    rng = np.random.default_rng(seed)
    t0 = float(rng.uniform(1.0, 55.0))
    for s in r.series.streams:
        d = s.data
        s.data = d[(d["t_s"] >= t0) & (d["t_s"] < t0 + 15.0)].reset_index(drop=True)
    return r


def _set(r, kind, **cols):
    s = r.series.get(kind)
    d = s.data.copy()
    for c, v in cols.items():
        if v is None:
            d = d.drop(columns=[c])
        else:
            d[c] = v
    s.data = d


def _angles(r, how: str):
    att = r.series.get("attitude").data
    ro, pi, ya = (att[c].to_numpy() for c in ("roll_rad", "pitch_rad", "yaw_rad"))
    if how == "unwrapped":
        _set(r, "attitude", yaw_rad=np.unwrap(ya) + 2 * np.pi * 30)
    elif how == "0..2pi":
        _set(r, "attitude", yaw_rad=ya % (2 * np.pi))
    elif how == "degrees":
        _set(r, "attitude", yaw_rad=np.degrees(ya) % 360.0)
    elif how == "no yaw":
        _set(r, "attitude", yaw_rad=None)
    elif how == "quaternion":
        cr, sr = np.cos(ro / 2), np.sin(ro / 2)
        cp, sp = np.cos(pi / 2), np.sin(pi / 2)
        cy, sy = np.cos(ya / 2), np.sin(ya / 2)
        q = {"q_w": -(cr * cp * cy + sr * sp * sy), "q_x": -(sr * cp * cy - cr * sp * sy),
             "q_y": -(cr * sp * cy + sr * cp * sy), "q_z": -(cr * cp * sy - sr * sp * cy)}
        _set(r, "attitude", roll_rad=None, pitch_rad=None, yaw_rad=None, **q)


def _clocks(r, how: str, rng, resolution_s: float):
    """Every stream's clock: shifted to Unix time, with duplicated stamps, or uneven."""
    for s in r.series.streams:
        t = s.data["t_s"].to_numpy().copy()
        if len(t) < 3:
            continue
        if how == "unix":
            t = t + UNIX_S
        elif how == "duplicated":
            i = rng.choice(np.arange(1, len(t)), size=max(1, len(t) // 20), replace=False)
            t[np.sort(i)] = t[np.sort(i) - 1]
            t = np.maximum.accumulate(t)
        elif how == "uneven":
            dt = np.diff(t)
            t[1:-1] += rng.uniform(-0.4, 0.4, len(t) - 2) * np.minimum(dt[:-1], dt[1:])
        t = np.round(t / resolution_s) * resolution_s          # what the format can hold
        d = s.data.copy()
        d["t_s"] = t
        s.data = d


# the clock encodings and the attitude encodings each format can carry (module docstring)
FORMATS = {
    "csv": (("unix", "duplicated", "uneven", "none"),
            ("unwrapped", "0..2pi", "degrees", "no yaw", "quaternion", "none"), 1e-9),
    "tlog": (("duplicated", "uneven", "none"), ("unwrapped", "0..2pi", "none"), 1e-3),
    "bin": (("unix", "duplicated", "uneven", "none"), ("none",), 1e-6),
    "ulg": (("unix", "duplicated", "uneven", "none"), ("unwrapped", "none"), 1e-6),
}


def _lengths(series) -> dict:
    return {k: len(series.get(k)) for k in KINDS if series.get(k) is not None}


def _check(r, ext: str) -> str | None:
    """None when read_log gives back every sample of every kind written; else what not."""
    want = _lengths(r.series)
    b = io.BytesIO(H.log_bytes(r, ext))
    b.name = f"x.{ext}"
    fs = read_log(b)
    got = _lengths(fs)
    if got != want or fs.damage.records_rejected or fs.damage.samples_repaired:
        return f"{ext}: wrote {want}, read {got}; damage: {fs.damage.summary()}"
    return None


@pytest.fixture(scope="module")
def flights():
    return [_flight(seed) for seed in range(N_FLIGHTS)]


@pytest.mark.slow
@pytest.mark.parametrize("ext", list(FORMATS))
def test_screening_drops_no_valid_sample(flights, ext):
    clocks, angles, resolution = FORMATS[ext]
    rng = np.random.default_rng({"csv": 1, "tlog": 2, "bin": 3, "ulg": 4}[ext])
    bad = []
    for k, base in enumerate(flights):
        r = copy.deepcopy(base)
        how_t = clocks[k % len(clocks)]
        how_a = angles[(k // len(clocks)) % len(angles)]
        _angles(r, how_a)
        _clocks(r, how_t, rng, resolution)
        why = _check(r, ext)
        if why:
            bad.append(f"flight {k} ({how_t} clock, {how_a} attitude): {why}")
    assert not bad, f"{len(bad)} of {len(flights)} flights lost samples:\n" + "\n".join(bad[:5])
