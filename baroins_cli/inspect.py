"""What is in a log, and what fit and fuse can use from it (library side of ``baroins inspect``)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from .align import MIN_BARO_SAMPLES, find_gaps
from .errors import InputError
from .series import REQUIRED_COLUMNS, FlightSeries

KIND_WORDS = {
    "imu": "IMU (body specific force)",
    "attitude": "attitude",
    "acc_down": "specific force along down",
    "ins": "external INS altitude",
    "baro": "barometer",
    "ref": "reference altitude (GPS)",
    "truth": "simulator truth",
    "onboard": "onboard estimate (EKF)",
    "mocap": "motion capture / external vision",
    "range": "rangefinder",
    "thrust": "thrust / throttle",
    "airspeed": "airspeed",
    "velocity": "ground velocity (NED)",
    "wind": "wind estimate",
    "state": "armed / landed state",
    "event": "camera triggers and events",
}


#: column shown in the "main range" of the text table (the one a flight-test engineer checks:
#: the vertical specific force, about -9.8 m/s^2 at rest, rather than acc_x)
MAIN_COLUMN = {"imu": "acc_z_mps2", "attitude": "pitch_rad", "acc_down": "acc_down_mps2",
               "ins": "ins_alt_m", "baro": "alt_m", "ref": "alt_m", "truth": "alt_m",
               "onboard": "alt_m", "mocap": "alt_m", "range": "dist_m", "thrust": "thrust_norm",
               "airspeed": "airspeed_mps", "velocity": "vd_mps", "wind": "wn_mps",
               "state": "armed"}
#: below this IMU rate the inertial channel is too coarse for fusion (a warning, not an error)
LOW_IMU_RATE_HZ = 10.0
#: fewest baro-error samples fit accepts (core.gm_fit.MIN_SAMPLES)
MIN_FIT_SAMPLES = 100


def _overlap_count(t: np.ndarray, lo: float, hi: float) -> int:
    return int(np.count_nonzero((t >= lo) & (t <= hi)))


def _range(v: np.ndarray):
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return None
    return [float(v.min()), float(v.max())]


def describe(fs: FlightSeries, max_gap_s: float = 1.0) -> dict:
    """A JSON-able description of a FlightSeries: sources, counts, rates, gaps, ranges, usability."""
    sources, t0, t1 = _sources(fs, max_gap_s)
    has = {k: bool(fs.all(k)) for k in KIND_WORDS}
    has["truth"] = has["truth"] or has["mocap"]        # motion capture / vision: truth-grade
    u = _needs(has)
    _overlaps(fs, u)
    aligned = _align_verdicts(fs, u)
    refs = _references_section(aligned)
    if u.can_fit and refs is not None and refs["verdict"]:
        u.can_fit = False
        u.fit_problems.append(f"the reference {refs['source']} cannot be used: {refs['verdict']}")
    for s in fs.streams:
        if s.kind == "imu" and len(s) and all(
                np.nanmax(np.abs(s.column(c)), initial=0.0) == 0.0
                for c in ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2") if s.has(c)):
            u.warnings.append(f"imu[{s.instance}] {s.origin} reads all zeros (not logged or not "
                              f"fitted); it is not used")
    uses = {
        "fuse": {"usable": bool(u.can_fuse), "missing": u.fuse_missing,
                 "problems": u.fuse_problems,
                 "scored_against": "truth" if has["truth"] else (
                     "reference" if has["ref"] and not (refs and refs["verdict"]) else None)},
        "fit": {"usable": bool(u.can_fit), "missing": u.fit_missing, "problems": u.fit_problems,
                "accelerometer_noise": bool(has["imu"] or has["acc_down"])},
    }
    dmg = fs.damage
    return {
        "path": fs.path, "format": fs.format,
        "vehicle": fs.meta.get("vehicle"), "firmware": fs.meta.get("firmware"),
        "duration_s": (t1 - t0) if np.isfinite(t0) and t1 >= t0 else 0.0,
        "t_start_s": t0 if np.isfinite(t0) else None, "t_end_s": t1 if np.isfinite(t1) else None,
        "meta": {k: v for k, v in fs.meta.items() if isinstance(v, (str, int, float, bool, type(None)))},
        "sources": sources,
        "damage": {"bytes_skipped": dmg.bytes_skipped, "records_bad": dmg.records_bad,
                   "records_rejected": dmg.records_rejected, "tail_bytes": dmg.tail_bytes,
                   "notes": list(dmg.notes), "summary": dmg.summary()},
        "uses": uses,
        "warnings": u.warnings,
        "references": refs,
        "physics_inputs": _physics_section(aligned),
    }


def _sources(fs: FlightSeries, max_gap_s: float) -> tuple[list, float, float]:
    """(each stream's kind, counts, rate, gaps, column ranges; the log's first and last time
    (inf, -inf: none))."""
    sources = []
    t0, t1 = np.inf, -np.inf
    for s in fs.streams:
        t = s.t_s
        if len(t) and s.kind != "state":     # (a state holds from its changes on: no data)
            t0, t1 = min(t0, float(np.nanmin(t))), max(t1, float(np.nanmax(t)))
        rate = s.rate_hz
        gap_thr = max(max_gap_s, 5.0 / rate) if np.isfinite(rate) and rate > 0 else max_gap_s
        gaps = find_gaps(s.kind, t, gap_thr)
        ranges = {c: _range(s.column(c)) for c in s.columns if c != "t_s" and s.is_numeric(c)}
        primary = fs.get(s.kind)
        sources.append({
            "kind": s.kind, "instance": s.instance, "origin": s.origin, "samples": len(s),
            "rate_hz": None if not np.isfinite(rate) else round(rate, 3),
            "t_start_s": float(t[0]) if len(t) else None, "t_end_s": float(t[-1]) if len(t) else None,
            "gaps": [{"start_s": g.start_s, "end_s": g.end_s, "length_s": round(g.length_s, 3)} for g in gaps],
            "ranges": ranges, "primary": primary is s, "notes": list(s.notes),
        })
    return sources, t0, t1


def _needs(has: dict) -> SimpleNamespace:
    """What fuse and fit miss among the kinds the log has; the verdicts so far (can_fuse,
    can_fit), with empty problem and warning lists for the checks that follow."""
    inertial = (has["imu"] and has["attitude"]) or has["acc_down"] or has["ins"]
    u = SimpleNamespace(fuse_missing=[], fit_missing=[], fuse_problems=[], fit_problems=[],
                        warnings=[], inertial=inertial)
    if not inertial:
        u.fuse_missing.append("IMU specific force with attitude (or acc_down_mps2 / ins_alt_m in a CSV)"
                              if not has["imu"] else "attitude (without it specific force is taken as level)")
    if not has["baro"]:
        u.fuse_missing.append("a barometer (baro altitude or pressure)")
        u.fit_missing.append("a barometer (baro altitude or pressure)")
    if not (has["ref"] or has["truth"]):
        u.fit_missing.append("a reference altitude (GPS 3D fix, RTK or truth)")
    u.can_fuse = has["baro"] and (inertial or has["imu"])
    u.can_fit = has["baro"] and (has["ref"] or has["truth"])
    return u


def _overlaps(fs: FlightSeries, u: SimpleNamespace) -> None:
    """Enough baro samples over the inertial data (fuse) and over the reference (fit); the
    inertial rate."""
    baro = fs.get("baro")
    inert = next((fs.get(k) for k in ("imu", "acc_down", "ins") if fs.get(k) is not None
                  and len(fs.get(k))), None)
    if u.can_fuse and baro is not None and inert is not None:
        ti = inert.t_s
        n_ov = _overlap_count(baro.t_s, float(ti[0]), float(ti[-1])) if len(ti) else 0
        if n_ov < MIN_BARO_SAMPLES:
            u.can_fuse = False
            u.fuse_problems.append(f"too short: only {n_ov} baro samples overlap the inertial "
                                   f"data, need >= {MIN_BARO_SAMPLES} (is the file cut short?)")
        rate = inert.rate_hz
        if np.isfinite(rate) and rate < LOW_IMU_RATE_HZ:
            u.warnings.append(f"the {KIND_WORDS[inert.kind]} runs at {rate:.1f} Hz: too slow for "
                              f"inertial fusion (>= {LOW_IMU_RATE_HZ:g} Hz wanted); expect the fused "
                              f"altitude to follow the baro")
    refs = fs.get("truth") if fs.get("truth") is not None else fs.get("ref")
    if u.can_fit and baro is not None and refs is not None and len(refs):
        tr = refs.t_s
        n_ov = _overlap_count(baro.t_s, float(tr[0]), float(tr[-1]))
        if n_ov < MIN_FIT_SAMPLES:
            u.can_fit = False
            u.fit_problems.append(f"too short: only {n_ov} baro samples overlap the reference, "
                                  f"need >= {MIN_FIT_SAMPLES} (fit wants minutes of flight)")


def _align_verdicts(fs: FlightSeries, u: SimpleNamespace):
    """The verdict from the checks fuse and fit apply themselves (align), so inspect can never
    call a log usable that they then refuse; the aligned inputs (None: none)."""
    from .align import align
    from .errors import BaroinsError

    aligned = None
    for cmd, need, ok, problems in (("fuse", ("imu", "baro"), u.can_fuse, u.fuse_problems),
                                    ("fit", ("baro",), u.can_fit, u.fit_problems)):
        if not ok:
            continue
        try:
            got = align(fs, None, need=need)
            aligned = aligned or got
        except BaroinsError as e:
            problems.append(e.message)
            if cmd == "fuse":
                u.can_fuse = False
            else:
                u.can_fit = False
    if aligned is None:
        try:
            aligned = align(fs, None, need=())
        except BaroinsError:
            aligned = None
    return aligned


def _references_section(ai) -> dict | None:
    """Every reference candidate with its quality, the one used and why (from the alignment:
    references.py), the declared latency and the onboard estimate's independence."""
    if ai is None or not getattr(ai, "ref_candidates", None):
        return None
    return {"used": ai.sources.get("ref"), "kind": ai.ref_kind, "choice": ai.ref_choice,
            "verdict": ai.ref_verdict, "truth": ai.sources.get("truth"),
            "latency_declared_s": ai.ref_latency_declared_s,
            "onboard_independent": ai.onboard_independent, "onboard_note": ai.onboard_note,
            "candidates": ai.ref_candidates}


def _span(t, v):
    if t is None or v is None or len(t) == 0:
        return None
    v = np.asarray(v, float)
    return {"samples": int(len(t)), "range": _range(v.reshape(len(t), -1)[:, 0])}


def _physics_section(ai) -> dict | None:
    """The inputs of the baro's physics terms the log has (physics_inputs.py): thrust, the
    air-relative velocity, the baro's temperature and pressure, the armed/landed state, the
    height above ground; each with its source, samples and range."""
    if ai is None:
        return None
    src = ai.sources
    out = {}
    for key, t, v, name in (("thrust", ai.t_thrust_s, ai.thrust_norm, "thrust"),
                            ("air_velocity", ai.t_air_s, ai.air_body_mps, "air"),
                            ("baro_temperature", ai.t_baro_s if ai.baro_temp_c is not None
                             else None, ai.baro_temp_c, "baro"),
                            ("baro_pressure", ai.t_baro_s if ai.baro_pressure_pa is not None
                             else None, ai.baro_pressure_pa, "baro"),
                            ("height_above_ground", ai.t_hag_s, ai.hag_m, "range")):
        d = _span(t, v)
        if d is not None:
            d["source"] = src.get(name)
            out[key] = d
    if ai.state is not None:
        st = {"samples": int(len(ai.state.t_s))}
        for col in ("armed", "landed"):
            v = getattr(ai.state, col)
            if v is not None:
                st[col] = {"source": src.get(f"state_{col}"), "changes": int(np.count_nonzero(
                    np.diff(v.astype(int)))), "share_true": float(np.mean(v))}
        out["state"] = st
    return out


def _fmt_range(r):
    if r is None:
        return "-"
    return f"{r[0]:.4g} .. {r[1]:.4g}"


def render_text(d: dict) -> str:
    """The human table of ``baroins inspect``."""
    out = []
    out.append(f"{d['path'] or '<stream>'}: {d['format']}"
               + (f", {d['vehicle']}" if d.get("vehicle") else "")
               + (f", firmware {d['firmware']}" if d.get("firmware") else ""))
    if d["t_start_s"] is not None:
        out.append(f"duration {d['duration_s']:.1f} s (clock {d['t_start_s']:.2f} .. {d['t_end_s']:.2f} s)")
    out.append("")
    rows = []
    for s in d["sources"]:
        name = f"{s['kind']}[{s['instance']}] {s['origin']}" + (" *" if s["primary"] else "")
        main_col = MAIN_COLUMN.get(s["kind"]) or REQUIRED_COLUMNS.get(s["kind"], ("",))[0]
        if main_col not in s["ranges"]:
            main_col = REQUIRED_COLUMNS.get(s["kind"], ("",))[0]
        rng = s["ranges"].get(main_col)
        gaps = s["gaps"]
        gtxt = "-" if not gaps else f"{len(gaps)} ({max(g['length_s'] for g in gaps):.1f} s max)"
        rate = "-" if s["rate_hz"] is None else f"{s['rate_hz']:.1f}"
        rows.append((name, str(s["samples"]), rate, gtxt, f"{main_col} {_fmt_range(rng)}", s["notes"]))
    wn = max([len("source")] + [len(r[0]) for r in rows]) + 2
    wg = max([len("gaps")] + [len(r[3]) for r in rows]) + 2
    out.append(f"{'source':<{wn}}{'samples':>9}{'rate Hz':>10}  {'gaps':<{wg}}main range")
    for name, n, rate, gtxt, rng, notes in rows:
        out.append(f"{name:<{wn}}{n:>9}{rate:>10}  {gtxt:<{wg}}{rng}")
        for note in notes:
            out.append(f"    note: {note}")
    out.append("(* = primary instance)")
    out.append("")
    out.extend(_render_references(d.get("references")))
    out.extend(_render_physics(d.get("physics_inputs")))
    out.append(f"damage: {d['damage']['summary']}")
    for w in d.get("warnings", []):
        out.append(f"warning: {w}")
    for cmd in ("fuse", "fit"):
        u = d["uses"][cmd]
        if u["usable"]:
            extra = ""
            if cmd == "fuse":
                extra = (f" (scored against {u['scored_against']})" if u["scored_against"]
                         else " (no reference altitude: not scored)")
            if cmd == "fuse" and u["missing"]:
                extra += f"; degraded: no {u['missing'][0]}"
            out.append(f"{cmd}: usable{extra}")
        else:
            out.append(f"{cmd}: NOT usable, {_why_not(u)}")
    return "\n".join(out)


def _render_references(r) -> list[str]:
    """The reference candidates, the one used marked *, each with what its gate found."""
    if not r:
        return []
    out = ["reference candidates (* = used):"]
    for c in r["candidates"]:
        kept = f"{c.get('kept', 0)} of {c.get('samples', 0)} kept"
        drop = ", ".join(f"{k} {v}" for k, v in (c.get("dropped") or {}).items())
        line = (f"  {'*' if c['used'] else ' '} {c['kind']:<11} {c['source']:<38} {kept}"
                + (f" (dropped: {drop})" if drop else ""))
        if c.get("verdict"):
            line += f"; NOT usable: {c['verdict']}"
        out.append(line)
        if c.get("latency_note"):
            out.append(f"      time: {c['latency_note']}")
    out.append(f"  chosen: {r['choice']}" + (f"; truth: {r['truth']}" if r.get("truth") else ""))
    if not r.get("onboard_independent", True):
        out.append(f"  onboard: {r['onboard_note']}")
    out.append("")
    return out


def _render_physics(p) -> list[str]:
    """The inputs of the baro's physics terms, one line each."""
    if not p:
        return []
    out = ["inputs of the baro's physics terms:"]
    for key, unit in (("thrust", ""), ("air_velocity", "m/s (body x)"),
                      ("baro_temperature", "degC"), ("baro_pressure", "Pa"),
                      ("height_above_ground", "m")):
        d = p.get(key)
        if d:
            out.append(f"  {key.replace('_', ' ')}: {d.get('source')}, {d['samples']} samples, "
                       f"{_fmt_range(d.get('range'))} {unit}".rstrip())
    st = p.get("state")
    if st:
        for col in ("armed", "landed"):
            if col in st:
                c = st[col]
                out.append(f"  {col}: {c['source']}, {c['changes']} changes, "
                           f"{100 * c['share_true']:.0f} % of the time")
    out.append("")
    return out


def _why_not(u: dict) -> str:
    parts = []
    if u["missing"]:
        parts.append(f"missing {' and '.join(u['missing'])}")
    parts += u.get("problems", [])
    return "; ".join(parts) or "no usable data"


def require_usable_for_something(d: dict) -> None:
    """InputError (exit 3) when neither fuse nor fit can use the log."""
    if not d["uses"]["fuse"]["usable"] and not d["uses"]["fit"]["usable"]:
        raise InputError(f"{d['path']}: neither fuse nor fit can use this log: "
                         f"{_why_not(d['uses']['fuse'])}; use a complete log with a barometer "
                         f"and an IMU (see the table above)")
