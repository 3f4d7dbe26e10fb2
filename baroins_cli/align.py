"""Alignment: a FlightSeries -> the arrays the filter and the fit consume.

Specific force along NED down is computed from body specific force and attitude on the IMU
clock (attitude interpolated as a rotation, so the yaw/roll wrap is handled).  Logging gaps
and clock jumps are detected and reported, never bridged by interpolating across them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Gap:
    """An interval with no samples of a sensor (a logging pause or clock jump)."""

    sensor: str
    start_s: float
    end_s: float

    @property
    def length_s(self) -> float:
        return self.end_s - self.start_s


@dataclass
class AlignedInputs:
    """What fuse and fit consume.  All times on the log's clock, seconds; altitudes up, metres.

    t_s, f_down_mps2
        The filter's propagation clock (the IMU samples, strictly increasing) and the specific
        force along NED down at those times (about -9.8 at rest).  None when the log gives an
        external INS instead (then ins_alt_m/ins_vz_mps are set on t_s).
    ins_alt_m, ins_vz_mps
        External free-inertial INS altitude and vertical speed (up) on t_s, or None.
    t_baro_s, alt_baro_m
        Baro samples of the chosen instance (strictly increasing times, finite values).
    t_ref_s, alt_ref_m
        Reference altitude (GPS/RTK/CSV ref), or None.
    ref_std_m
        The reference's own reported vertical accuracy on t_ref_s (GPS VAcc / v_acc / epv,
        CSV ref_alt_std_m; NaN where a sample has none), or None when the log reports none.
    t_truth_s, alt_truth_m, vz_truth_mps
        Simulator truth, or None (vz may be None alone).
    t_onboard_s, alt_onboard_m
        The vehicle's own estimate (EKF), or None.
    acc_saturated
        Boolean mask on t_s (or None when no sample is saturated): True where some
        accelerometer axis sat at its range limit (io.screen: the axis's repeated extreme
        beyond 2 g, e.g. a raw int16 stuck at 32767).  Treat these as clipping.  Their
        f_down_mps2 is already replaced by linear interpolation between the nearest
        unsaturated samples, so a filter that ignores the mask is not thrown by them.
    lat_deg
        Latitude for the gravity model.
    gaps
        Gaps found in the IMU and baro streams (longer than max_gap_s).
    sources
        kind -> origin string of the stream used, e.g. {"baro": "BARO[0]"}.
    t_event_s, event_label
        Camera triggers and other log events (kind ``event``: ArduPilot CAM/TRIG, PX4
        camera_capture/camera_trigger, MAVLink CAMERA_FEEDBACK/CAMERA_TRIGGER), sorted by
        time, with their labels ("CAM 12"), or None.  The camera's confirmed captures when
        the log has them, else the trigger commands.
    t_pos_s, pos_lat_deg, pos_lon_deg
        The GPS's horizontal position (WGS-84 degrees) at its fixes, or None (the track of
        ``fuse --track``).
    """

    t_s: np.ndarray
    f_down_mps2: np.ndarray | None
    t_baro_s: np.ndarray
    alt_baro_m: np.ndarray
    lat_deg: float = 45.0
    ins_alt_m: np.ndarray | None = None
    ins_vz_mps: np.ndarray | None = None
    t_ref_s: np.ndarray | None = None
    alt_ref_m: np.ndarray | None = None
    ref_std_m: np.ndarray | None = None
    t_truth_s: np.ndarray | None = None
    alt_truth_m: np.ndarray | None = None
    vz_truth_mps: np.ndarray | None = None
    t_onboard_s: np.ndarray | None = None
    alt_onboard_m: np.ndarray | None = None
    gaps: list[Gap] = field(default_factory=list)
    sources: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    baro_to_amsl_m: float = 0.0
    baro_to_amsl_source: str = "none"
    acc_saturated: np.ndarray | None = None
    t_event_s: np.ndarray | None = None
    event_label: np.ndarray | None = None
    t_pos_s: np.ndarray | None = None
    pos_lat_deg: np.ndarray | None = None
    pos_lon_deg: np.ndarray | None = None
    #: one line per thing a user must know of the inputs (a stream that ends early: the
    #: output falls back on the baro there); fuse prints them and summary.json lists them
    warnings: list[str] = field(default_factory=list)

    # baro_to_amsl_m: add it to a baro altitude to get altitude above mean sea level, for the
    # gravity model only (ArduPilot's BARO.Alt is relative to home; gravity falls by about
    # 3.1e-6 m/s^2 per metre, so a 300 m error is a 9e-4 m/s^2 specific-force error).
    # Estimated from the reference (GPS, AMSL) or truth, else from the absolute pressure by
    # the ISA, else 0; baro_to_amsl_source says which.


# --------------------------------------------------------------------------------------------
# implementation

from .config import Config, Input  # noqa: E402
from .core.interp import gap_threshold, interp_no_bridge, median_dt  # noqa: E402,F401
from .errors import InputError, UsageError  # noqa: E402
from .series import FlightSeries, Stream  # noqa: E402
from .io.common import down_vector_body, home_relative  # noqa: E402,F401

_MISSING = {
    "imu": ("inertial data", "an IMU with attitude, acc_down_mps2, or an external INS altitude "
            "(ins_alt_m); check the log was recorded with IMU logging on"),
    "baro": ("barometer", "a baro altitude or pressure: use a log recorded with a barometer, or a "
             "CSV with baro_alt_m or pressure_pa"),
    "ref": ("reference altitude", "a reference altitude (GPS with a 3D fix, RTK, or simulator "
            "truth; ref_alt_m in a CSV)"),
}


def _clean_times(t: np.ndarray, *cols: np.ndarray):
    """Keep finite rows with strictly increasing time (drops duplicates and back-steps)."""
    ok = np.isfinite(t)
    for c in cols:
        ok &= np.isfinite(c) if c.ndim == 1 else np.isfinite(c).all(axis=1)
    if not ok.all():          # (copies only when something is dropped: hour logs are big)
        t = t[ok]
        cols = [c[ok] for c in cols]
    if len(t) > 1:
        keep = np.ones(len(t), bool)
        keep[1:] = np.diff(t) > 0
        if not keep.all():
            # a back-step drops every sample until time exceeds the running maximum
            runmax = np.maximum.accumulate(t)
            keep = np.ones(len(t), bool)
            keep[1:] = t[1:] > runmax[:-1]
            t = t[keep]
            cols = [c[keep] for c in cols]
    return (t, *cols)


def find_gaps(sensor: str, t: np.ndarray, max_gap_s: float) -> list[Gap]:
    """Intervals between consecutive samples longer than max_gap_s."""
    if len(t) < 2:
        return []
    dt = np.diff(t)
    idx = np.nonzero(dt > max_gap_s)[0]
    return [Gap(sensor, float(t[i]), float(t[i + 1])) for i in idx]


def _in_gap(t: np.ndarray, gaps: list[Gap]) -> np.ndarray:
    mask = np.zeros(len(t), bool)
    for g in gaps:
        mask |= (t > g.start_s) & (t < g.end_s)
    return mask


def _stack(s: Stream, names) -> np.ndarray:
    """(n, k) float array of the stream's columns ``names``."""
    return np.column_stack([s.column(c) for c in names])


def _att_columns(att: Stream) -> dict:
    """The attitude columns down_vector_body reads (quaternion and/or Euler angles)."""
    return {c: att.column(c) for c in ("q_w", "q_x", "q_y", "q_z", "roll_rad", "pitch_rad")
            if att.has(c)}


def _pick(fs: FlightSeries, kind: str, instance) -> Stream | None:
    s = fs.get(kind, instance)
    if instance is not None and s is None:
        have = sorted(x.instance for x in fs.all(kind))
        if have:
            raise InputError(f"{kind} instance {instance} is not in the log (instances: "
                             f"{', '.join(map(str, have))}); choose one of those")
    return s


def _series(s: Stream | None, col: str):
    if s is None or not s.has(col):
        return None, None
    t = s.t_s
    v = s.column(col)
    t, v = _clean_times(t, v)
    if len(t) == 0:
        return None, None
    return t, v


#: fewest baro samples overlapping the inertial data that fuse accepts (a few seconds of a log)
MIN_BARO_SAMPLES = 10


def _clock_span(*series) -> str:
    ts = [t for t in series if t is not None and len(t)]
    if not ts:
        return "over no samples"
    return f"from {min(float(t[0]) for t in ts):.1f} to {max(float(t[-1]) for t in ts):.1f} s"


def _describe_found(fs: FlightSeries) -> str:
    k = fs.kinds()
    return ", ".join(k) if k else "no sensor data"


def _inertial(fs: FlightSeries, inp: Input, max_gap_s: float, notes: list, sources: dict):
    """The inertial source on its own clock: IMU specific force rotated to down (by the
    attitude, else a tilt from the gyro, else the body z axis), or a logged down component,
    or an external INS.  Returns (t_imu, f_down, ins_alt, ins_vz, acc_saturated), None for
    what the log does not give; appends to notes and sources."""
    t_imu = f_down = ins_alt = ins_vz = acc_sat = None
    acc_down = fs.get("acc_down")
    ins = fs.get("ins")
    imu = _pick(fs, "imu", inp.imu_instance)
    if imu is not None and len(imu) >= 2:
        t = imu.t_s
        satc = imu.column("acc_saturated") if imu.has("acc_saturated") else np.zeros(len(t))
        # 1-D columns throughout: (n, 3) temporaries of an hour at 400 Hz cost more than the maths
        t, fx, fy, fz, satc = _clean_times(t, *(imu.column(c) for c in ("acc_x_mps2", "acc_y_mps2",
                                                                          "acc_z_mps2")), satc)
        att = fs.get("attitude")
        if att is not None and len(att) >= 2:
            ta = att.t_s
            d = down_vector_body(_att_columns(att))
            ta, dx, dy, dz = _clean_times(ta, d[:, 0], d[:, 1], d[:, 2])
            dx, dy, dz = (interp_no_bridge(t, ta, c, max_gap_s) for c in (dx, dy, dz))
            nrm = np.sqrt(dx * dx + dy * dy + dz * dz)
            f_down = (dx * fx + dy * fy + dz * fz) / nrm
            ok = nrm > 0.5                   # False for NaN too
            if not ok.all():
                notes.append(f"{int((~ok).sum())} IMU samples outside the attitude coverage or in "
                             f"attitude gaps were not used")
                t, f_down, satc = t[ok], f_down[ok], satc[ok]
            sources["attitude"] = att.origin
        elif all(imu.has(c) for c in ("gyr_x_radps", "gyr_y_radps", "gyr_z_radps")):
            from .core.tilt import down_from_gyro

            tg = imu.t_s
            fb = np.column_stack([fx, fy, fz])
            w = _stack(imu, ("gyr_x_radps", "gyr_y_radps", "gyr_z_radps"))
            w = np.column_stack([np.interp(t, tg[np.isfinite(w[:, i])], w[np.isfinite(w[:, i]), i])
                                 for i in range(3)])
            d = down_from_gyro(t, fb, w)
            f_down = np.einsum("ij,ij->i", d, fb)
            sources["attitude"] = f"{imu.origin} gyro (tilt estimated: the log has no attitude)"
            notes.append("the log has no attitude: tilt estimated from gyro and accelerometer "
                         "(complementary filter, 2 s)")
        else:
            f_down = fz.copy()
            notes.append("the log has no attitude and no gyro: specific force along down taken as "
                         "the body z axis (level assumption); expect errors in manoeuvres")
        t_imu = t
        sources["imu"] = imu.origin
        acc_sat = satc > 0.5
        if acc_sat.any():
            f_down = _bridge_saturated(t, f_down, acc_sat)
            notes.append(f"{int(acc_sat.sum())} IMU samples at the accelerometer's range limit "
                         f"(saturated): their specific force is interpolated from the "
                         f"neighbouring samples")
        else:
            acc_sat = None
    elif acc_down is not None and len(acc_down) >= 2:
        t_imu, f_down = _series(acc_down, "acc_down_mps2")
        sources["imu"] = acc_down.origin
    elif ins is not None and len(ins) >= 2:
        t0 = ins.t_s
        t, a = _clean_times(t0, ins.column("ins_alt_m"))
        v = np.interp(t, t0, ins.column("ins_vz_mps")) if ins.has("ins_vz_mps") else None
        t_imu, ins_alt, ins_vz = t, a, v
        sources["ins"] = ins.origin
    return t_imu, f_down, ins_alt, ins_vz, acc_sat


def _references(fs: FlightSeries, inp: Input, max_gap_s: float, sources: dict):
    """Reference (input.ref_source: the GPS, or the truth), truth and onboard altitude series.
    Returns (t_r, alt_r, t_t, alt_t, vz_t, t_o, alt_o), None for what the log lacks."""
    ref_src = inp.ref_source
    ref = fs.get("ref")
    truth = fs.get("truth")
    # prefer an absolute (AMSL) truth source: the lowest instance is by convention the AMSL one
    if truth is not None:
        truth = sorted(fs.all("truth"), key=lambda s: s.instance)[0]
    t_r, alt_r = _series(ref, "alt_m")
    if ref_src == "truth" or (ref_src == "auto" and t_r is None and truth is not None):
        t_r, alt_r = _series(truth, "alt_m")
        if t_r is not None:
            sources["ref"] = truth.origin + " (truth)"
    elif t_r is not None:
        sources["ref"] = ref.origin
    t_t, alt_t = _series(truth, "alt_m")
    vz_t = None
    if t_t is not None:
        sources["truth"] = truth.origin
        if truth.has("vz_mps"):
            vz_t = interp_no_bridge(t_t, truth.t_s, truth.column("vz_mps"), max_gap_s)
    ob = fs.get("onboard")
    t_o, alt_o = _series(ob, "alt_m")
    if t_o is not None:
        sources["onboard"] = ob.origin
    return t_r, alt_r, t_t, alt_t, vz_t, t_o, alt_o


def _ref_std(ref: Stream | None, t_r: np.ndarray) -> np.ndarray | None:
    """The reference stream's reported accuracy (alt_std_m) at the kept reference times t_r
    (the same samples: matched by time), NaN where none; None when the stream has none."""
    if ref is None or not ref.has("alt_std_m") or len(t_r) == 0:
        return None
    t = np.asarray(ref.t_s, float)
    v = np.asarray(ref.column("alt_std_m"), float)
    o = np.argsort(t, kind="stable")
    t, v = t[o], v[o]
    i = np.clip(np.searchsorted(t, t_r), 0, len(t) - 1)
    out = np.where(np.abs(t[i] - t_r) <= 1e-9 * np.maximum(1.0, np.abs(t_r)), v[i], np.nan)
    out[~(out > 0)] = np.nan
    return out if np.isfinite(out).any() else None


def _check_overlap(t_imu, t_b, name: str) -> None:
    """InputError unless the baro overlaps the inertial data with enough samples to fuse."""
    ov = min(t_imu[-1], t_b[-1]) - max(t_imu[0], t_b[0])
    if ov <= 0:
        raise InputError(f"baro series has 0 samples overlapping the inertial data in {name} "
                         f"(overlap {max(ov, 0):.1f} s); check the log's time base")
    n_ov = int(np.count_nonzero((t_b >= t_imu[0]) & (t_b <= t_imu[-1])))
    if n_ov < MIN_BARO_SAMPLES:
        raise InputError(f"{name} is too short to fuse: only {n_ov} baro samples overlap the "
                         f"inertial data (need >= {MIN_BARO_SAMPLES}); check it is the complete "
                         f"log, not a file cut short (or widen --start/--end)")


def align(fs: FlightSeries, cfg: Config | None = None, *, need=("imu", "baro"),
          start_s: float | None = None, end_s: float | None = None) -> AlignedInputs:
    """Turn a FlightSeries into AlignedInputs (see its docstring).

    Parameters
    ----------
    fs : FlightSeries from a reader
    cfg : full config (config.Config; a nested dict or None is resolved by
        config.resolve_config); uses [input] and filter.max_gap_s
    need : which of "imu", "baro", "ref" must be present; InputError (exit 3) otherwise
    start_s, end_s : optional window on the log's clock, seconds
    """
    from .config import resolve_config
    from .io.screen import screen_series

    cfg = resolve_config(cfg)
    screen_series(fs)
    inp = cfg.input
    max_gap_s = float(cfg.filter.max_gap_s)
    name = fs.path or "the log"
    notes: list[str] = []
    sources: dict = {}

    def missing(what):
        noun, fix = _MISSING[what]
        raise InputError(f"no {noun} found in {name} (found: {_describe_found(fs)}); this needs {fix}")

    # ---- inertial source
    t_imu, f_down, ins_alt, ins_vz, acc_sat = _inertial(fs, inp, max_gap_s, notes, sources)
    if t_imu is None or len(t_imu) < 2:
        if "imu" in need:
            missing("imu")
        t_imu = np.zeros(0)

    # ---- baro
    baro = _pick(fs, "baro", inp.baro_instance)
    t_b, alt_b = _series(baro, "alt_m")
    if t_b is None or len(t_b) < 2:
        if "baro" in need:
            missing("baro")
        t_b, alt_b = np.zeros(0), np.zeros(0)
    else:
        sources["baro"] = baro.origin

    # ---- reference, truth, onboard
    t_r, alt_r, t_t, alt_t, vz_t, t_o, alt_o = _references(fs, inp, max_gap_s, sources)
    if (t_r is None or len(t_r) < 2) and "ref" in need:
        missing("ref")

    # ---- window
    def win(t, *vals):
        if t is None:
            return (None,) * (1 + len(vals))
        m = np.ones(len(t), bool)
        if start_s is not None:
            m &= t >= start_s
        if end_s is not None:
            m &= t <= end_s
        return (t[m], *[None if v is None else v[m] for v in vals])

    if start_s is not None or end_s is not None:
        if start_s is not None and end_s is not None and end_s <= start_s:
            raise UsageError(f"--end {end_s:g} is not after --start {start_s:g}; "
                             f"give a window with end > start")
        span = _clock_span(t_imu, t_b)
        t_imu, f_down, ins_alt, ins_vz, acc_sat = win(t_imu, f_down, ins_alt, ins_vz, acc_sat)
        t_b, alt_b = win(t_b, alt_b)
        t_r, alt_r = win(t_r, alt_r)
        t_t, alt_t, vz_t = win(t_t, alt_t, vz_t)
        t_o, alt_o = win(t_o, alt_o)
        if "imu" in need and len(t_imu) < 2 or "baro" in need and len(t_b) < 2:
            window = " ".join(f"--{n} {v:g}" for n, v in (("start", start_s), ("end", end_s))
                              if v is not None)
            raise InputError(f"the window {window} holds no data of {name}; the log's clock runs "
                             f"{span}: give --start/--end inside it (see baroins inspect)")

    gaps = find_gaps("imu", t_imu, max_gap_s) + find_gaps("baro", t_b, gap_threshold(t_b, max_gap_s))
    if "imu" in need and len(t_imu) and len(t_b):
        _check_overlap(t_imu, t_b, name)
    warnings = _coverage_warnings(t_imu, t_b, fs, sources, max_gap_s)

    off, off_src = _baro_to_amsl(t_b, alt_b, t_r, alt_r, sources.get("ref", ""), t_t, alt_t,
                                 sources.get("truth", ""), baro, max_gap_s)
    if off_src == "none" and len(t_b):
        notes.append("no absolute altitude (GPS, truth or pressure) to place the baro above sea level: "
                     "gravity computed with the baro altitude as if it were AMSL")

    if t_imu is not None and len(t_imu) > 2 and f_down is not None:
        rate = 1.0 / max(median_dt(t_imu), 1e-9)
        if rate < 10.0:
            notes.append(f"IMU at {rate:.1f} Hz: too slow for inertial fusion (want >= 10 Hz, "
                         f"ideally >= 50); manoeuvres between samples are missed and the fused "
                         f"altitude may be no better than the baro")

    ref_std = None
    if t_r is not None and not sources.get("ref", "").endswith("(truth)"):
        ref_std = _ref_std(fs.get("ref"), t_r)

    lat = fs.meta.get("lat_deg")
    if inp.lat_deg is not None:
        lat = inp.lat_deg
    if lat is None or not np.isfinite(lat):
        lat = 45.0
        notes.append("no latitude in the log: gravity computed at 45 deg (set input.lat_deg)")

    return AlignedInputs(
        t_s=t_imu, f_down_mps2=f_down, t_baro_s=t_b, alt_baro_m=alt_b, lat_deg=float(lat),
        ins_alt_m=ins_alt, ins_vz_mps=ins_vz, t_ref_s=t_r, alt_ref_m=alt_r, ref_std_m=ref_std,
        t_truth_s=t_t, alt_truth_m=alt_t, vz_truth_mps=vz_t, t_onboard_s=t_o, alt_onboard_m=alt_o,
        gaps=gaps, sources=sources, notes=notes, baro_to_amsl_m=off, baro_to_amsl_source=off_src,
        acc_saturated=acc_sat, warnings=warnings, **_events_and_track(fs, start_s, end_s),
    )


def _events_and_track(fs: FlightSeries, start_s, end_s) -> dict:
    """AlignedInputs' event (camera trigger) and horizontal-track fields, inside the window."""
    def inside(t):
        m = np.isfinite(t)
        if start_s is not None:
            m &= t >= start_s
        if end_s is not None:
            m &= t <= end_s
        return m

    out = {}
    ev = [s for s in fs.all("event") if len(s) and s.has("label")]
    if ev:
        s = min(ev, key=lambda s: s.instance)     # captures (0) before trigger commands (1)
        t = np.asarray(s.t_s, float)
        m = inside(t)
        if m.any():
            out["t_event_s"] = t[m]
            out["event_label"] = s.text("label")[m]
    ref = fs.get("ref")
    if ref is not None and ref.has("lat_deg") and ref.has("lon_deg"):
        t = np.asarray(ref.t_s, float)
        lat = np.asarray(ref.column("lat_deg"), float)
        lon = np.asarray(ref.column("lon_deg"), float)
        m = inside(t) & np.isfinite(lat) & np.isfinite(lon) & ((lat != 0) | (lon != 0)) \
            & (np.abs(lat) <= 90) & (np.abs(lon) <= 180)
        if m.sum() >= 2:
            out.update(t_pos_s=t[m], pos_lat_deg=lat[m], pos_lon_deg=lon[m])
    return out


def _coverage_warnings(t_imu, t_b, fs: FlightSeries, sources: dict, max_gap_s: float) -> list:
    """A line for each end where the inertial data stop before the baro does (a stream that
    ends early, or starts late): fuse uses the baro alone there (status gap), and says so."""
    if t_imu is None or len(t_imu) < 2 or t_b is None or len(t_b) < 2:
        return []
    # the stream that limits the inertial data: the attitude when it is shorter than the IMU
    att = fs.get("attitude")
    imu = fs.get("imu")
    who = "the inertial data"
    if "attitude" in sources and att is not None and imu is not None and len(att) and len(imu):
        ta, ti = att.t_s, imu.t_s
        if ta[-1] < ti[-1] - max_gap_s or ta[0] > ti[0] + max_gap_s:
            who = f"the attitude ({att.origin})"
    elif imu is not None:
        who = f"the IMU ({imu.origin})"
    slack = max(max_gap_s, 1.0)
    s_ = "" if who == "the inertial data" else "s"
    out = []
    if t_imu[-1] < t_b[-1] - slack:
        out.append(f"{who} stop{s_} at {t_imu[-1]:.1f} s but the baro runs to {t_b[-1]:.1f} s: the "
                   f"last {t_b[-1] - t_imu[-1]:.1f} s are the baro alone (status gap); check "
                   f"the log's logging settings (baroins inspect)")
    if t_imu[0] > t_b[0] + slack:
        out.append(f"{who} start{s_} at {t_imu[0]:.1f} s but the baro at {t_b[0]:.1f} s: the first "
                   f"{t_imu[0] - t_b[0]:.1f} s are the baro alone (status gap)")
    return out


def _bridge_saturated(t, f, sat):
    """f with the saturated samples replaced by linear interpolation between the nearest
    unsaturated ones (held at the ends)."""
    good = ~sat
    if not good.any():
        return f
    f = f.copy()
    f[sat] = np.interp(t[sat], t[good], f[good])
    return f


def _baro_to_amsl(t_b, alt_b, t_r, alt_r, ref_origin, t_t, alt_t, truth_origin, baro, max_gap_s):
    """(offset, source): baro altitude + offset = altitude above mean sea level (see AlignedInputs)."""
    if t_b is None or len(t_b) < 2:
        return 0.0, "none"
    for t, a, origin in ((t_r, alt_r, ref_origin), (t_t, alt_t, truth_origin)):
        if t is None or len(t) < 2 or home_relative(origin):   # not AMSL (SITL's SIM2)
            continue
        ai = interp_no_bridge(t_b, t, a, gap_threshold(t, max_gap_s))
        d = ai - alt_b
        d = d[np.isfinite(d)]
        if len(d) >= 3:
            return float(np.median(d)), origin.split(" ")[0]
    if baro is not None and baro.has("pressure_pa"):
        p = baro.column("pressure_pa")
        a = baro.column("alt_m")
        ok = np.isfinite(p) & np.isfinite(a) & (p > 1e4) & (p < 1.2e5)
        if ok.sum() >= 3:
            from .io.common import pressure_to_alt_m

            isa = pressure_to_alt_m(p[ok], 101325.0)
            return float(np.median(isa - a[ok])), "pressure (ISA, standard sea-level pressure)"
    return 0.0, "none"
