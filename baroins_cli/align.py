"""Alignment: a FlightSeries -> the arrays the filter and the fit consume.

Specific force along NED down is computed from body specific force and attitude on the IMU
clock (attitude interpolated as a rotation, so the yaw/roll wrap is handled).  Logging gaps
and clock jumps are detected and reported, never bridged by interpolating across them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .core.physics import PhysicsInputs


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
class AlignedInputs(PhysicsInputs):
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
    truth
        The truth (simulator, else motion capture or external vision that passes the gate): a
        TruthSeries (t_s, alt_m, vz_mps: None alone where the log has no truth speed; amsl),
        or None.
    onboard
        The vehicle's own altitude estimate (EKF): an OnboardSeries (t_s, alt_m), or None.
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
    ref_kind
        What the reference in t_ref_s/alt_ref_m is: "gps", "rtk", "mocap", "vision",
        "rangefinder", "csv", "truth" (references.py), or None without one.
    ref_kept, ref_verdict
        The reference-quality gate (references.assess): a bool mask on t_ref_s of the samples
        it kept (not kept: not scored, not used by fit or the self-calibration), and None when
        the reference may be used at all, else one line saying why not (then ref_kept is all
        False and the reference is scored nowhere).  ref_quality: the gate's counts (dict).
    ref_candidates
        Every reference the log offers, with its quality and whether it is the one used
        (references.Candidate.describe); ref_choice says how it was chosen.
    ref_latency_declared_s, ref_latency_note
        The latency the log's own settings declare for the reference (EKF2_EV_DELAY,
        VISO_DELAY_MS, EKF2_GPS_DELAY, GPS_DELAY_MS), s, or None; never applied to t_ref_s
        (the readers stamp each sample with its own sample time where the log has one; the
        self-calibration identifies what latency is left: reference.ref_delay_s), and how the
        reference's times were stamped.
    onboard_independent, onboard_note
        False, with the reason, when the onboard EKF used the reference's source for its
        height (EKF2_HGT_MODE / EKF2_HGT_REF = vision, EK3_SRC1_POSZ = ExternalNav...).
    ref_amsl
        True when the reference (a usable one) is altitudes above mean sea level (it can place
        the fused altitude there: report/datum.py; the truth's own: truth.amsl); None: not
        known (inputs built without the alignment).
    t_thrust_s, thrust_norm; t_air_s, air_body_mps; baro_temp_c, baro_pressure_pa;
    state; t_hag_s, hag_m
        The inputs of the baro's physics terms (physics_inputs.py): thrust 0..1, the (n, 3)
        air-relative velocity in body FRD axes (m/s), the baro's own temperature (deg C) and
        pressure (Pa) on t_baro_s, the armed/landed state from each time on (a StateSeries:
        t_s, armed, landed), the height above ground from a downward rangefinder
        (tilt-corrected, in range).  None when the log lacks them.
    events
        Camera triggers and other log events (kind ``event``: ArduPilot CAM/TRIG, PX4
        camera_capture/camera_trigger, MAVLink CAMERA_FEEDBACK/CAMERA_TRIGGER): an EventSeries
        (t_s sorted by time, label: "CAM 12"), or None.  The camera's confirmed captures when
        the log has them, else the trigger commands.
    track
        The GPS's horizontal position at its fixes (PositionTrack: t_s, lat_deg, lon_deg,
        WGS-84 degrees), or None (the track of ``fuse --track``).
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
    truth: TruthSeries | None = None
    onboard: OnboardSeries | None = None
    state: StateSeries | None = None
    events: EventSeries | None = None
    track: PositionTrack | None = None
    gaps: list[Gap] = field(default_factory=list)
    sources: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    baro_to_amsl_m: float = 0.0
    baro_to_amsl_source: str = "none"
    acc_saturated: np.ndarray | None = None
    quiet_stretches: list | None = None      # core.rest.QuietStretch: the IMU still there
    ref_kind: str | None = None
    ref_kept: np.ndarray | None = None
    ref_verdict: str | None = None
    ref_quality: dict | None = None
    ref_candidates: list = field(default_factory=list)
    ref_choice: str = ""
    ref_latency_declared_s: float | None = None
    ref_latency_note: str = ""
    onboard_independent: bool = True
    onboard_note: str = ""
    ref_amsl: bool | None = None
    #: one line per thing a user must know of the inputs (a stream that ends early: the
    #: output falls back on the baro there); fuse prints them and summary.json lists them
    warnings: list[str] = field(default_factory=list)

    # baro_to_amsl_m: add it to a baro altitude to get altitude above mean sea level, for the
    # gravity model only (ArduPilot's BARO.Alt is relative to home; gravity falls by about
    # 3.1e-6 m/s^2 per metre, so a 300 m error is a 9e-4 m/s^2 specific-force error).
    # Estimated from the reference (GPS, AMSL) or truth, else from the absolute pressure by
    # the ISA, else 0; baro_to_amsl_source says which.

    def reference(self) -> "UsedReference | None":
        """The reference samples to use (the gate's kept ones), or None when there is no
        reference, it failed the gate (ref_verdict), or fewer than 2 samples are kept."""
        if self.t_ref_s is None or self.alt_ref_m is None or self.ref_verdict is not None:
            return None
        keep = (np.ones(len(self.t_ref_s), bool) if self.ref_kept is None
                else np.asarray(self.ref_kept, bool))
        if keep.sum() < 2:
            return None
        std = None if self.ref_std_m is None else np.asarray(self.ref_std_m, float)[keep]
        return UsedReference(np.asarray(self.t_ref_s, float)[keep],
                             np.asarray(self.alt_ref_m, float)[keep], std)

    def reference_scored(self) -> tuple:
        """(t, alt) of the reference with the samples the gate dropped set to NaN (they
        break the interpolation onto fused.csv's rows: nothing near them is scored), or
        (None, None) when the reference is not to be scored at all."""
        if self.t_ref_s is None or self.alt_ref_m is None or self.ref_verdict is not None:
            return None, None
        a = np.asarray(self.alt_ref_m, float)
        if self.ref_kept is not None:
            a = np.where(np.asarray(self.ref_kept, bool), a, np.nan)
        return np.asarray(self.t_ref_s, float), a


@dataclass(frozen=True)
class UsedReference:
    """The reference samples fit and the self-calibration use (AlignedInputs.reference())."""

    t_s: np.ndarray
    alt_m: np.ndarray
    std_m: np.ndarray | None = None


@dataclass(frozen=True)
class PositionTrack:
    """The GPS's horizontal position at its fixes (AlignedInputs.track): times (s, the log's
    clock) and WGS-84 latitude and longitude (degrees), at least two fixes."""

    t_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray


@dataclass(frozen=True)
class EventSeries:
    """The log's camera triggers / events (AlignedInputs.events): their times (s, the log's
    clock, sorted) and labels (str array, "CAM 12")."""

    t_s: np.ndarray
    label: np.ndarray


@dataclass(frozen=True)
class TruthSeries:
    """The truth (AlignedInputs.truth): times (s, the log's clock), altitude (m, up), vertical
    speed (m/s, up; None when the log has none), and whether the altitude is above mean sea
    level (None: not known, a truth built without the alignment)."""

    t_s: np.ndarray
    alt_m: np.ndarray
    vz_mps: np.ndarray | None = None
    amsl: bool | None = None


@dataclass(frozen=True)
class OnboardSeries:
    """The vehicle's own altitude estimate (AlignedInputs.onboard): times (s, the log's
    clock) and altitude (m, up, on the EKF's own datum)."""

    t_s: np.ndarray
    alt_m: np.ndarray


@dataclass(frozen=True)
class StateSeries:
    """The vehicle's state (AlignedInputs.state): from each time t_s (s, the log's clock) on,
    bool armed and landed; either None when the log never records it (not both)."""

    t_s: np.ndarray
    armed: np.ndarray | None
    landed: np.ndarray | None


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


def _ref_std(ref: Stream | None, t_r: np.ndarray) -> np.ndarray | None:
    """The reference stream's reported accuracy (alt_std_m) at the kept reference times t_r
    (the same samples: matched by time), NaN where none; None when the stream has none."""
    from .physics_inputs import at_times

    out = at_times(ref, "alt_std_m", np.asarray(t_r, float)) if ref is not None else None
    if out is None:
        return None
    out[~(out > 0)] = np.nan
    return out if np.isfinite(out).any() else None


def _truth_stream(fs: FlightSeries) -> Stream | None:
    """The simulator's truth: the lowest instance is by convention the AMSL one."""
    cands = fs.all("truth")
    return sorted(cands, key=lambda s: s.instance)[0] if cands else None


def _candidates(fs: FlightSeries, hag) -> list:
    """Every reference altitude the log offers (references.Candidate), in the log's order."""
    from .io.common import declared_latency, mocap_kind
    from .references import RTK_FIX, RTK_SHARE, Candidate

    params = fs.meta.get("params") if isinstance(fs.meta.get("params"), dict) else None
    out = []
    prim = fs.get("ref")
    for s in sorted(fs.all("ref"), key=lambda x: (x is not prim, x.instance)):
        t, a = _series(s, "alt_m")
        if t is None or len(t) < 2:
            continue
        kind = "csv" if fs.format == "csv" else "gps"
        fix = s.column("fix") if s.has("fix") else None
        if kind == "gps" and fix is not None and len(fix) and \
                np.mean(fix >= RTK_FIX) >= RTK_SHARE:
            kind = "rtk"
        lat, key = declared_latency(s.origin, params)
        out.append(Candidate(kind, s.origin, t, a, _ref_std(s, t), amsl=True,
                             latency_declared_s=lat,
                             latency_note=(f"{key} = {lat * 1e3:.0f} ms declared" if key
                                           else "")))
    for s in sorted(fs.all("mocap"), key=lambda x: x.instance):
        t, a = _series(s, "alt_m")
        if t is None or len(t) < 2:
            continue
        lat, key = declared_latency(s.origin, params)
        stamp = next((n for n in s.notes if n.startswith("time:")), "")
        note = "; ".join(x for x in (stamp[5:].strip(), f"{key} = {lat * 1e3:.0f} ms declared "
                                     f"(not applied)" if key else "") if x)
        out.append(Candidate(mocap_kind(s.origin), s.origin, t, a, _ref_std(s, t), amsl=False,
                             latency_declared_s=lat, latency_note=note,
                             drifts=any("drifts" in n for n in s.notes)))
    truth = _truth_stream(fs)
    t, a = _series(truth, "alt_m")
    if t is not None and len(t) >= 2:
        out.append(Candidate("truth", truth.origin, t, a, None,
                             amsl=not home_relative(truth.origin)))
    if hag is not None and hag.t_range_s is not None:
        from .references import assess

        c = Candidate("rangefinder", fs.get("range").origin if fs.get("range") else "range",
                      hag.t_range_s, hag.hag_all_m, None, amsl=False,
                      latency_note="height above the ground (tilt-corrected), not an altitude")
        c.quality = assess(c.t_s, c.alt_m, in_range=hag.in_range)
        out.append(c)
    return out


@dataclass
class _RefResult:
    """What _references found (align's working set): align's series groups ``ref`` (times,
    altitudes, std, kept), ``truth`` (times, altitudes, vz) and ``onboard`` (times,
    altitudes), None throughout where the log has no such series; the candidates used."""

    groups: dict = field(default_factory=lambda: {"ref": (None,) * 4, "truth": (None,) * 3,
                                                  "onboard": (None,) * 2})
    ref: object = None            # references.Candidate used
    truth: object = None          # the candidate used as truth
    choice: object = None


def _references(fs: FlightSeries, inp: Input, max_gap_s: float, sources: dict, t_b, alt_b,
                hag) -> _RefResult:
    """The reference (input.ref_source; auto: the best by quality, references.choose), the
    truth (the simulator's, else motion capture or external vision that passes the gate) and
    the onboard altitude."""
    from .references import TRUTH_GRADE, assess_all, choose

    out = _RefResult()
    cands = _candidates(fs, hag)
    assess_all(cands, t_b, alt_b)
    ch = choose(cands, inp.ref_source)
    out.choice = ch
    c = ch.used
    if c is not None:
        out.ref = c
        kept = (c.quality.kept.copy() if c.quality.verdict is None
                else np.zeros(len(c.t_s), bool))
        out.groups["ref"] = (c.t_s, c.alt_m, c.std_m, kept)
        sources["ref"] = c.origin + (" (truth)" if c.kind == "truth" else "")
    sim = next((x for x in cands if x.kind == "truth"), None)
    grade = [x for x in cands if x.kind in TRUTH_GRADE and x.quality.verdict is None
             and not x.drifts]
    tc = sim or (sorted(grade, key=lambda x: (x is not c, TRUTH_GRADE.index(x.kind)))[0]
                 if grade else None)
    if tc is not None:
        keep = tc.quality.kept if tc.kind != "truth" else np.ones(len(tc.t_s), bool)
        out.truth = tc
        t_t, vz_t = tc.t_s[keep], None
        sources["truth"] = tc.origin
        truth = _truth_stream(fs) if tc.kind == "truth" else None
        if truth is not None and truth.has("vz_mps"):
            vz_t = interp_no_bridge(t_t, truth.t_s, truth.column("vz_mps"), max_gap_s)
        out.groups["truth"] = (t_t, tc.alt_m[keep], vz_t)
    ob = fs.get("onboard")
    out.groups["onboard"] = _series(ob, "alt_m")
    if out.groups["onboard"][0] is not None:
        sources["onboard"] = ob.origin
    return out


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

    baro, t_b, alt_b = _baro(fs, inp, sources, "baro" in need, missing)

    # ---- the physics terms' inputs, the height above ground
    from . import physics_inputs as P

    params = fs.meta.get("params") if isinstance(fs.meta.get("params"), dict) else None
    hag = P.height_above_ground(fs, params, notes, sources)

    # ---- reference, truth, onboard
    rr = _references(fs, inp, max_gap_s, sources, t_b, alt_b, hag)
    t_r = rr.groups["ref"][0]
    if (t_r is None or len(t_r) < 2) and "ref" in need:
        missing("ref")
    t_th, thr = P.thrust(fs, notes, sources)
    t_air, air = P.air_velocity(fs, notes, sources)
    t_st, armed, landed = P.state(fs, sources)

    # ---- window
    g = {"imu": (t_imu, f_down, ins_alt, ins_vz, acc_sat), "baro": (t_b, alt_b),
         **rr.groups, "thrust": (t_th, thr), "air": (t_air, air),
         "hag": (hag.t_hag_s, hag.hag_m), "state": (t_st, armed, landed)}
    if start_s is not None or end_s is not None:
        g = _window(g, start_s, end_s, need, name)
    t_imu, f_down = g["imu"][:2]
    t_b = g["baro"][0]

    gaps = find_gaps("imu", t_imu, max_gap_s) + find_gaps("baro", t_b, gap_threshold(t_b, max_gap_s))
    if "imu" in need and len(t_imu) and len(t_b):
        _check_overlap(t_imu, t_b, name)
    warnings = _coverage_warnings(t_imu, t_b, fs, sources, max_gap_s)
    ref_amsl = rr.ref is not None and rr.ref.amsl and rr.ref.quality.verdict is None
    truth_amsl = rr.truth is not None and rr.truth.amsl
    off, off_src = _amsl_offset(g, ref_amsl, truth_amsl, sources, baro, max_gap_s)
    _placement_notes(off_src, t_b, t_imu, f_down, notes)
    lat = _latitude(fs, inp, notes)
    return AlignedInputs(
        **_group_fields(g, truth_amsl), lat_deg=float(lat),
        gaps=gaps, sources=sources, notes=notes, baro_to_amsl_m=off, baro_to_amsl_source=off_src,
        warnings=warnings, **_events_and_track(fs, start_s, end_s),
        quiet_stretches=_quiet(fs, inp, t_imu, max_gap_s),
        **_reference_fields(rr, params, notes),
        ref_amsl=bool(ref_amsl),
        baro_temp_c=P.at_times(baro, "temperature_c", t_b) if len(t_b) else None,
        baro_pressure_pa=P.at_times(baro, "pressure_pa", t_b) if len(t_b) else None,
    )


def _baro(fs: FlightSeries, inp: Input, sources: dict, needed: bool, missing):
    """(the baro stream used, its times and altitudes; empty arrays without one, or
    ``missing("baro")`` when it is needed)."""
    baro = _pick(fs, "baro", inp.baro_instance)
    t_b, alt_b = _series(baro, "alt_m")
    if t_b is None or len(t_b) < 2:
        if needed:
            missing("baro")
        t_b, alt_b = np.zeros(0), np.zeros(0)
    else:
        sources["baro"] = baro.origin
    return baro, t_b, alt_b


#: align's series groups (times, values...) -> their AlignedInputs fields (the others are
#: records: _group_fields)
_GROUP_FIELDS = {
    "imu": ("t_s", "f_down_mps2", "ins_alt_m", "ins_vz_mps", "acc_saturated"),
    "baro": ("t_baro_s", "alt_baro_m"),
    "ref": ("t_ref_s", "alt_ref_m", "ref_std_m", "ref_kept"),
    "thrust": ("t_thrust_s", "thrust_norm"),
    "air": ("t_air_s", "air_body_mps"),
    "hag": ("t_hag_s", "hag_m"),
}


def _group_fields(g: dict, truth_amsl: bool) -> dict:
    """AlignedInputs' fields of the series groups ``g``: the arrays of _GROUP_FIELDS and the
    records (state, truth, onboard: None where the log has no such series)."""
    out = {f: v for k, names in _GROUP_FIELDS.items() for f, v in zip(names, g[k])}
    out.update(state=_record(StateSeries, g["state"]),
               truth=_record(TruthSeries, g["truth"], amsl=bool(truth_amsl)),
               onboard=_record(OnboardSeries, g["onboard"]))
    return out


def _record(cls, cols: tuple, **kw):
    """``cls(*cols, **kw)``: a series group (times, values...) as its record, None when the
    log has no such series (its times are None)."""
    return None if cols[0] is None else cls(*cols, **kw)


def _placement_notes(off_src: str, t_b, t_imu, f_down, notes: list) -> None:
    """Notes on a baro with no AMSL placement and on an IMU too slow for fusion."""
    if off_src == "none" and len(t_b):
        notes.append("no absolute altitude (GPS, truth or pressure) to place the baro above sea level: "
                     "gravity computed with the baro altitude as if it were AMSL")
    if t_imu is not None and len(t_imu) > 2 and f_down is not None:
        rate = 1.0 / max(median_dt(t_imu), 1e-9)
        if rate < 10.0:
            notes.append(f"IMU at {rate:.1f} Hz: too slow for inertial fusion (want >= 10 Hz, "
                         f"ideally >= 50); manoeuvres between samples are missed and the fused "
                         f"altitude may be no better than the baro")


def _window(g: dict, start_s, end_s, need, name: str) -> dict:
    """The series groups of ``g`` (name -> (times, values...)) inside [start_s, end_s] (either
    may be None); UsageError for an empty window, InputError when it holds no data needed."""
    if start_s is not None and end_s is not None and end_s <= start_s:
        raise UsageError(f"--end {end_s:g} is not after --start {start_s:g}; "
                         f"give a window with end > start")
    span = _clock_span(g["imu"][0], g["baro"][0])

    def win(t, *vals):
        if t is None:
            return (None,) * (1 + len(vals))
        m = np.ones(len(t), bool)
        if start_s is not None:
            m &= t >= start_s
        if end_s is not None:
            m &= t <= end_s
        return (t[m], *[None if v is None else v[m] for v in vals])

    out = {k: (win(*v) if k != "state" else v) for k, v in g.items()}
    if out["state"][0] is not None:
        out["state"] = _state_window(*g["state"], start_s, end_s)
    if "imu" in need and len(out["imu"][0]) < 2 or "baro" in need and len(out["baro"][0]) < 2:
        window = " ".join(f"--{n} {v:g}" for n, v in (("start", start_s), ("end", end_s))
                          if v is not None)
        raise InputError(f"the window {window} holds no data of {name}; the log's clock runs "
                         f"{span}: give --start/--end inside it (see baroins inspect)")
    return out


def _amsl_offset(g: dict, ref_amsl: bool, truth_amsl: bool, sources: dict, baro,
                 max_gap_s: float):
    """(baro to AMSL offset, its source) from the reference's kept samples when it is AMSL,
    or the AMSL truth (_baro_to_amsl)."""
    t_b, alt_b = g["baro"]
    t_r, alt_r, _, kept = g["ref"]
    t_t, alt_t, _ = g["truth"]
    use = kept if kept is not None else None
    return _baro_to_amsl(
        t_b, alt_b, t_r[use] if ref_amsl and use is not None else (t_r if ref_amsl else None),
        alt_r[use] if ref_amsl and use is not None else (alt_r if ref_amsl else None),
        sources.get("ref", ""), t_t if truth_amsl else None, alt_t if truth_amsl else None,
        sources.get("truth", ""), baro, max_gap_s)


def _latitude(fs: FlightSeries, inp: Input, notes: list) -> float:
    """input.lat_deg, else the log's, else 45 deg (said in notes)."""
    lat = fs.meta.get("lat_deg")
    if inp.lat_deg is not None:
        lat = inp.lat_deg
    if lat is None or not np.isfinite(lat):
        lat = 45.0
        notes.append("no latitude in the log: gravity computed at 45 deg (set input.lat_deg)")
    return lat


def _reference_fields(rr: _RefResult, params, notes: list) -> dict:
    """AlignedInputs' ref_* and onboard_* fields: the reference used, its verdict (said in
    notes when it is refused), quality, candidates, latency; the onboard estimate's
    independence of the reference (or of the truth)."""
    from .references import onboard_independence

    c = rr.ref
    verdict = None if c is None else c.quality.verdict
    if verdict is not None:
        notes.append(f"the reference {c.origin} ({c.words}) is not used and not scored: {verdict}")
    indep, onote = onboard_independence(params, None if c is None else c.kind)
    if rr.truth is not None and rr.truth is not c and indep:
        indep, onote = onboard_independence(params, rr.truth.kind)
    return dict(
        ref_kind=None if c is None else c.kind, ref_verdict=verdict,
        ref_quality=None if c is None else c.quality.as_dict(),
        ref_candidates=rr.choice.describe() if rr.choice is not None else [],
        ref_choice=rr.choice.how if rr.choice is not None else "",
        ref_latency_declared_s=None if c is None else c.latency_declared_s,
        ref_latency_note="" if c is None else c.latency_note,
        onboard_independent=bool(indep), onboard_note=onote)


def _quiet(fs: FlightSeries, inp: Input, t_imu, max_gap_s: float):
    """The stretches where the IMU is still (core.rest.quiet_stretches), from the raw specific
    force and the gyro, None without an IMU.  A stretch is a time interval: the samples are
    taken at about 50 Hz (every k-th of a faster IMU: the std of a subsample estimates the
    same std, and an hour at 400 Hz took 0.9 s at the full rate)."""
    imu = _pick(fs, "imu", inp.imu_instance)
    acc = ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2")
    gyr = ("gyr_x_radps", "gyr_y_radps", "gyr_z_radps")
    if imu is None or t_imu is None or len(t_imu) < 2 or not all(imu.has(c) for c in acc):
        return None
    from .core.rest import quiet_stretches

    has_g = all(imu.has(c) for c in gyr)
    t, *cols = _clean_times(imu.t_s, *(imu.column(c) for c in acc + (gyr if has_g else ())))
    if len(t) < 3:
        return None
    dt = float(np.median(np.diff(t[: min(len(t), 20001)])))
    k = max(1, int(round(QUIET_SAMPLE_S / dt))) if dt > 0 else 1
    f = np.column_stack([c[::k] for c in cols[:3]])
    gyro = np.column_stack([c[::k] for c in cols[3:]]) if has_g else None
    return quiet_stretches(t[::k], f, gyro, max(max_gap_s, 1.5 * k * dt))


#: the sampling interval of the stillness test (core.rest.quiet_stretches), s
QUIET_SAMPLE_S = 0.02


def _state_window(t, armed, landed, start_s, end_s):
    """The state inside a window: the state at its start (the last change before it) holds
    from the start on."""
    k0 = 0 if start_s is None else max(int(np.searchsorted(t, start_s, "right")) - 1, 0)
    t = t[k0:].copy()
    armed = None if armed is None else armed[k0:]
    landed = None if landed is None else landed[k0:]
    if start_s is not None and len(t):
        t[0] = max(t[0], start_s)
    m = np.ones(len(t), bool) if end_s is None else t <= end_s
    return t[m], None if armed is None else armed[m], None if landed is None else landed[m]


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
            out["events"] = EventSeries(t[m], s.text("label")[m])
    ref = fs.get("ref")
    if ref is not None and ref.has("lat_deg") and ref.has("lon_deg"):
        t = np.asarray(ref.t_s, float)
        lat = np.asarray(ref.column("lat_deg"), float)
        lon = np.asarray(ref.column("lon_deg"), float)
        m = inside(t) & np.isfinite(lat) & np.isfinite(lon) & ((lat != 0) | (lon != 0)) \
            & (np.abs(lat) <= 90) & (np.abs(lon) <= 180)
        if m.sum() >= 2:
            out["track"] = PositionTrack(t[m], lat[m], lon[m])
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
