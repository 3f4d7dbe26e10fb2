"""Helpers for the batch tests (no tests here): a seeded CSV flight-log generator and a small,
real per-log pipeline for exercising the runner independently of ``run_fuse``.

``csv_pipeline`` is a scalar Kalman filter (random-walk altitude, baro measurements) over the
canonical CSV's ``baro_alt_m``; it writes ``fused.csv`` and returns a summary with the
contract's keys.  It is deterministic, so outputs must be byte-identical however the batch
is scheduled.  Test hooks (for the crash / interruption tests only): a log whose name
contains ``killme`` kills its own worker with SIGKILL; ``BAROINS_TEST_SLEEP_S`` makes each
log take at least that long.
"""
from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import numpy as np

G_MPS2 = 9.80665


def truth_profile(t_s: np.ndarray, climb_m: float, duration_s: float) -> np.ndarray:
    """Smooth take-off, hover, landing: alt = climb * s(t), s a raised-cosine ramp up/down."""
    ramp = 0.25 * duration_s
    up = np.clip(t_s / ramp, 0, 1)
    down = np.clip((duration_s - t_s) / ramp, 0, 1)
    return climb_m * 0.5 * (1 - np.cos(np.pi * np.minimum(up, down)))


def make_csv_log(path: Path, seed: int, duration_s: float = 30.0, climb_m: float = 10.0,
                 baro_noise_m: float = 0.3, with_ref: bool = True, imu_hz: float = 50.0,
                 baro_hz: float = 10.0, datum_m: float = 120.0) -> Path:
    """Write a canonical wide CSV flight (acc_down 50 Hz, baro 10 Hz, ref 5 Hz), seeded."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * imu_hz) + 1
    t = np.arange(n) / imu_hz
    alt = truth_profile(t, climb_m, duration_s)
    acc_up = np.gradient(np.gradient(alt, t), t)
    acc_down = -(G_MPS2 + acc_up) + rng.normal(0, 0.05, n)
    step_b = int(round(imu_hz / baro_hz))
    step_r = int(round(imu_hz / 5.0))
    lines = ["time_s,acc_down_mps2,baro_alt_m,ref_alt_m,lat_deg"]
    for i in range(n):
        baro = f"{datum_m + alt[i] + rng.normal(0, baro_noise_m):.4f}" if i % step_b == 0 else ""
        ref = f"{alt[i] + rng.normal(0, 0.05):.4f}" if (with_ref and i % step_r == 0) else ""
        lat = "47.0" if i == 0 else ""
        lines.append(f"{t[i]:.4f},{acc_down[i]:.5f},{baro},{ref},{lat}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def _column(rows, header, name):
    if name not in header:
        return None
    j = header.index(name)
    out = []
    for r in rows:
        v = r[j] if j < len(r) else ""
        out.append(float(v) if v.strip() else math.nan)
    return np.array(out)


def csv_pipeline(log_path, cfg, outdir, *, fit=False, plots=False):
    """A small real per-log function: scalar Kalman filter over baro_alt_m (see module doc)."""
    from baroins_cli.errors import InputError
    from baroins_cli.io import detect_format
    from baroins_cli.io.atomic import write_text

    t0 = time.perf_counter()
    name = Path(log_path).name
    if "killme" in name:
        os.kill(os.getpid(), signal.SIGKILL)
    fmt = detect_format(log_path)
    if fmt != "csv":
        raise InputError(f"{name}: the test pipeline reads only CSV (found {fmt})")
    text = Path(log_path).read_text(encoding="utf-8", errors="replace").splitlines()
    header = [h.strip() for h in text[0].split(",")]
    rows = [ln.split(",") for ln in text[1:] if ln.strip()]
    rows = [r for r in rows if len(r) == len(header)]      # a cut-off last line is dropped
    if "time_s" not in header:
        raise InputError(f"{name} has no time_s column; add one (seconds)")
    baro = _column(rows, header, "baro_alt_m")
    if baro is None or not np.isfinite(baro).any():
        raise InputError(f"no barometer in log {name}; fuse needs a baro altitude or pressure")
    t = _column(rows, header, "time_s")
    ref = _column(rows, header, "ref_alt_m")
    sleep_s = float(os.environ.get("BAROINS_TEST_SLEEP_S", "0"))
    t_read = time.perf_counter() - t0

    r_m2 = cfg["baro_error"]["white_noise_std_m"] ** 2
    q_m2_per_s = cfg["accelerometer"]["psd_m2_per_s3"] * 100.0
    m = np.isfinite(baro)
    tb, zb = t[m], baro[m]
    x, p = zb[0], r_m2
    xs, ps, innov, nis = [], [], [], []
    last = tb[0]
    for ti, z in zip(tb, zb):
        p += q_m2_per_s * (ti - last)
        last = ti
        s = p + r_m2
        nu = z - x
        k = p / s
        x += k * nu
        p *= (1 - k)
        xs.append(x); ps.append(p); innov.append(nu); nis.append(nu * nu / s)
    xs, ps, nis = np.array(xs), np.array(ps), np.array(nis)
    lines = ["time_s,alt_fused_m,alt_fused_std_m,alt_baro_m,innovation_m,nis"]
    for i in range(len(tb)):
        lines.append(f"{tb[i]!r},{xs[i]!r},{math.sqrt(ps[i])!r},{zb[i]!r},{innov[i]!r},{nis[i]!r}")
    write_text(Path(outdir) / "fused.csv", "\n".join(lines) + "\n")

    scores = None
    if ref is not None and np.isfinite(ref).any():
        mr = np.isfinite(ref)
        ref_i = np.interp(tb, t[mr], ref[mr])
        off = float(np.mean(xs - ref_i))
        rms_f = float(np.sqrt(np.mean((xs - off - ref_i) ** 2)))
        offb = float(np.mean(zb - ref_i))
        rms_b = float(np.sqrt(np.mean((zb - offb - ref_i) ** 2)))
        scores = {"against": "reference", "rms_m": {"fused": rms_f, "filtered": rms_f,
                  "baro": rms_b, "onboard": None, "ins_free": None}, "datum_offset_m": off}
    n = len(nis)
    mean_nis = float(np.mean(nis))
    half = 1.96 * math.sqrt(2.0 / n)
    band = [1 - half, 1 + half]
    rejected = int(np.sum(nis > 9.0))
    if sleep_s:
        time.sleep(sleep_s)
    summary = {
        "baroins_version": "test",
        "input": {"path": str(log_path), "format": fmt, "sha256": "", "sources": {"baro": "baro_alt_m"},
                  "damage": "no damage"},
        "model": "paper", "smooth": False, "parameters": {},
        "counts": {"imu_samples": 0, "baro_samples": n, "updates": n - rejected,
                   "rejected_outliers": rejected, "skipped_ground_effect": 0, "gaps": 0},
        "consistency": {"mean_nis": mean_nis, "nis_95_band": band,
                        "mean_nis_in_band": bool(band[0] <= mean_nis <= band[1]),
                        "share_nis_inside_95": float(np.mean(nis < 5.024))},
        "steady_state": {"gains": {}, "settling_time_s": 0.0},
        "scores": scores,
        "timing_s": {"read": t_read, "filter": 0.0, "write": 0.0,
                     "total": time.perf_counter() - t0},
    }
    write_text(Path(outdir) / "summary.json", __import__("json").dumps(summary, indent=2))
    fit_out = None
    if fit:
        if scores is None:
            raise InputError(f"{name} has no reference altitude; fit needs ref_alt_m")
        e = zb - offb - ref_i
        fit_out = {"config": {   # fit's JSON keeps the config it writes under "config"
            "baro_error": {"sigma2_m2": float(np.var(e)), "beta_per_s": 0.04,
                           "omega_rad_per_s": 0.0, "white_noise_std_m": float(np.std(e))},
            "accelerometer": {"psd_m2_per_s3": 2.5e-3}}}
    return {"fuse": summary, "fit": fit_out}
