"""``fit --params ardupilot|px4``: the firmware parameters that compensate the baro physics.

fit identifies the terms of the raw static pressure (the config's ``[baro_error]`` keys)::

    p_raw = p_true + thrust_pa * thrust_norm + sum_dir wcf_dir * 0.5 * rho * V_dir**2

``V_dir`` the positive part of the body-frame (FRD) air-relative velocity of the vehicle
along the direction (fwd = +x, bck = -x, rgt = +y, lft = -y, dn = +z, up = -z).  This
module turns the adopted ones into the firmware's own compensation parameters, named as
the firmware version recorded in the log names them, in the ground station's file format:
Mission Planner ``.param`` for ArduPilot, QGroundControl ``.params`` for PX4.  The mapping,
the firmware code it follows (file and commit) and the version history are in
docs/firmware_params.md; tests/test_firmware_params.py checks it in closed form (the
firmware's own correction, re-implemented, cancels a simulated error).

    ArduPilot (AP_Baro.cpp: corrected = p - wind_pressure_correction - thrust_pressure_correction)
      BARO1_THST_SCALE  = thrust_pa                 Pa per unit throttle out (4.7+, BARO1 only,
                                                    a build option)
      BARO{n}_WCF_FWD/BCK/RGT/LFT = wcf_fwd/bck/rgt/lft   (4.1+)
      BARO{n}_WCF_UP = wcf_dn, BARO{n}_WCF_DN = wcf_up    (4.4+: the firmware applies _UP while
                                                    the body-z air velocity is positive, i.e.
                                                    moving down, whatever its name says)
    PX4 (EKF2 compensateBaroForDynamicPressure; VehicleAirData in PX4 main)
      EKF2_PCOEF_XP/XN/YP/YN = wcf_fwd/bck/rgt/lft  (XP/XN from v1.7, Y/Z exact from v1.9.2)
      EKF2_PCOEF_Z = one coefficient for climb and descent: wcf_up and wcf_dn combined
                     when their intervals agree
      SENS_BARO_K_XP/XN/YP/YN/Z (PX4 main after v1.18, the same mapping), and
      SENS_BARO_K_T = thrust_pa / (rho g)           m per unit |thrust_z|

:func:`firmware_params` is the pure function (coefficients -> file text);
:func:`build_firmware_params` returns the typed result (what was written, what could not be,
warnings); :func:`firmware_info` gathers what the log says about its firmware (version,
recorded parameters, the baro instance used, the vehicle's MAVLink id, the air density).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Mapping

from .._version import __version__
from ..errors import InputError, UsageError
from ..jsonable import jsonable
from ..io.common import ISA_EXP, ISA_LAPSE_K_PER_M, ISA_P0_PA, ISA_T0_K

if TYPE_CHECKING:
    from ..align import AlignedInputs
    from ..series import FlightSeries

#: the config keys of ``[baro_error]`` fit may identify, in the order shown
COEFF_KEYS = ("thrust_pa", "wcf_fwd", "wcf_bck", "wcf_rgt", "wcf_lft", "wcf_up", "wcf_dn",
              "ground_offset_m", "ground_height_m", "temp_coef_m_per_c")
UNITS = {"thrust_pa": "Pa at full thrust", "ground_offset_m": "m", "ground_height_m": "m",
         "temp_coef_m_per_c": "m/degC", **{f"wcf_{d}": "x dynamic pressure"
                                            for d in ("fwd", "bck", "rgt", "lft", "up", "dn")}}
TARGETS = ("ardupilot", "px4")
#: the ground station file each target gets
FILE_KIND = {"ardupilot": "Mission Planner .param", "px4": "QGroundControl .params"}

R_AIR_J_PER_KG_K = 287.05          # specific gas constant of dry air
PX4_ONE_G_MPS2 = 9.80665           # PX4's CONSTANTS_ONE_G, in its altitude corrections
ISA_RHO0_KGPM3 = 1.225             # ISA sea-level density (ArduPilot's SSL_AIR_DENSITY)
Z_95 = 1.959964                    # two-sided 95 % normal quantile

# MAV_PARAM_TYPE (QGroundControl's last column): ArduPilot's AP_Int8 and every float
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_REAL32 = 9

# ArduPilot: (our key, parameter suffix, first version with it).  _UP/_DN: AP_Baro_Wind.cpp
# applies zp ("UP") when the body-z component of ahrs.airspeed_vector_TAS (FRD, the vehicle
# relative to the air) is positive, i.e. when the vehicle moves down through the air.
_AP_WCF = (("wcf_fwd", "FWD", (4, 1)), ("wcf_bck", "BCK", (4, 1)), ("wcf_rgt", "RGT", (4, 1)),
           ("wcf_lft", "LFT", (4, 1)), ("wcf_dn", "UP", (4, 4)), ("wcf_up", "DN", (4, 4)))
_AP_WCF_SINCE = (4, 1)
_AP_THST_SINCE = (4, 7)
_AP_WCF_RANGE = 1.0
_AP_THST_RANGE_PA = 300.0
#: ArduPilot vehicles whose build applies BARO1_THST_SCALE (thrust_pressure_correction:
#: APM_BUILD_TYPE(ArduPlane) || APM_BUILD_COPTER_OR_HELI)
_AP_THST_VEHICLES = ("copter", "heli", "plane")

# PX4: our key -> the axis suffix of EKF2_PCOEF_* / SENS_BARO_K_*
_PX4_XY = (("wcf_fwd", "XP"), ("wcf_bck", "XN"), ("wcf_rgt", "YP"), ("wcf_lft", "YN"))
_PX4_PCOEF_SINCE = (1, 7, 0)        # PX4-Autopilot#7264 (2017-05): XP, XN, Y, Z
_PX4_PCOEF_EXACT_SINCE = (1, 9, 2)  # #12332 fixed #11235's missing brace (Y, Z without 1/2 rho)
_PX4_SENS_SINCE = (1, 19, 0)        # PX4 main after v1.18 (#27885): SENS_BARO_K_*
_PX4_PCOEF_RANGE = 0.5
_PX4_KT_RANGE_M = 30.0

_AP_PREFIXES = (("ArduCopter", "copter"), ("APM:Copter", "copter"), ("ArduHeli", "heli"),
                ("ArduPlane", "plane"), ("APM:Plane", "plane"), ("ArduRover", "rover"),
                ("APMrover2", "rover"), ("Rover", "rover"), ("ArduSub", "sub"),
                ("AntennaTracker", "tracker"), ("Blimp", "blimp"), ("ArduPilot", None))
_VERSION_RE = re.compile(r"[vV]?(\d+)\.(\d+)(?:\.(\d+))?")
_GIT_RE = re.compile(r"\(([0-9a-fA-F]{6,40})\)")


# ---------------------------------------------------------------------------------------------
# what the log says about its firmware

@dataclass(frozen=True)
class BaroInfo:
    """The baro stream a fit used, as the firmware knows it (all optional).

    origin : its stream ("BARO[0]", "vehicle_air_data[0]")
    instance : the firmware's index of it (0 = BARO1); None: unknown
    altitude_from_firmware : its altitude is the firmware's own (DataFlash BARO.Alt, ULog
        vehicle_air_data), computed after any compensation the firmware applies there
    rho_kgpm3 : median air density at it, kg/m^3 (its pressure and temperature, ISA where
        unknown); rho_source says how it was found
    """

    origin: str | None = None
    instance: int | None = None
    altitude_from_firmware: bool = False
    rho_kgpm3: float | None = None
    rho_source: str | None = None


@dataclass(frozen=True)
class FirmwareInfo:
    """What a log records about the firmware that flew it (all optional).

    firmware : FlightSeries.meta["firmware"] ("ArduCopter V4.3.7 (abcd1234)", "PX4 v1.13.2")
    autopilot : meta["autopilot"] of a tlog ("ardupilotmega", "px4"), for a bare version
    vehicle : meta["vehicle"]
    params : the parameters the log records (DataFlash PARM), name -> value; None: not recorded
    sysid : the vehicle's MAVLink system id (QGroundControl refuses a file of another id)
    thrust_source : the stream thrust_norm came from, when the log has one
    log_path, log_format : the log
    baro : the baro stream the fit used (:class:`BaroInfo`)
    """

    firmware: str | None = None
    autopilot: str | None = None
    vehicle: str | None = None
    params: Mapping | None = None
    sysid: int | None = None
    thrust_source: str | None = None
    log_path: str | None = None
    log_format: str | None = None
    baro: BaroInfo = BaroInfo()


def _isa_density(alt_amsl_m: float) -> float:
    t = ISA_T0_K - ISA_LAPSE_K_PER_M * alt_amsl_m
    p = ISA_P0_PA * (t / ISA_T0_K) ** (1.0 / ISA_EXP)
    return p / (R_AIR_J_PER_KG_K * t)


def air_density_kgpm3(pressure_pa, temperature_c=None) -> float | None:
    """Median density of the samples, p / (R T): T the baro's own temperature where it is
    plausible (-60..+90 degC), else the ISA temperature at that pressure; None without a
    plausible pressure."""
    import numpy as np

    p = np.asarray(pressure_pa, dtype=float)
    ok = np.isfinite(p) & (p > 1.0e3) & (p < 1.2e5)
    if not ok.any():
        return None
    t_isa = ISA_T0_K * (p / ISA_P0_PA) ** ISA_EXP
    t = t_isa
    if temperature_c is not None:
        tc = np.asarray(temperature_c, dtype=float)
        if tc.shape == p.shape:
            good = np.isfinite(tc) & (tc > -60.0) & (tc < 90.0)
            t = np.where(good, tc + 273.15, t_isa)
    return float(np.median(p[ok] / (R_AIR_J_PER_KG_K * t[ok])))


def firmware_info(fs: "FlightSeries | None", ai: "AlignedInputs | None") -> FirmwareInfo:
    """Gather :class:`FirmwareInfo` from the log read (``fs``) and the inputs aligned from it
    (``ai``: which baro stream was used).  Either may be None (AlignedInputs given directly)."""
    meta = dict(fs.meta) if fs is not None else {}
    params = meta.get("params")
    params = dict(params) if isinstance(params, Mapping) and params else None
    sources = dict(ai.sources) if ai is not None else {}
    origin = sources.get("baro")
    stream = None
    if fs is not None and origin is not None:
        stream = next((s for s in fs.all("baro") if s.origin == origin), None)
    fmt = fs.format if fs is not None else None
    from_fw = False
    if stream is not None and fmt == "dataflash":
        # BARO.Alt is computed from the corrected pressure (AP_Baro::update); a log without
        # Alt gets it from BARO.Press, the raw pressure (the reader says so in its notes)
        from_fw = not any("from pressure" in n for n in stream.notes)
    elif stream is not None and fmt == "ulog":
        from_fw = origin.startswith("vehicle_air_data")
    sysid = meta.get("sysid")
    for k in ("SYSID_THISMAV", "MAV_SYS_ID"):
        if sysid is None and params and k in params:
            sysid = params[k]
    rho, rho_src = None, None
    p_arr = getattr(ai, "baro_pressure_pa", None) if ai is not None else None
    t_arr = getattr(ai, "baro_temp_c", None) if ai is not None else None
    if p_arr is None and stream is not None and stream.has("pressure_pa"):
        p_arr = stream.column("pressure_pa")
        t_arr = stream.column("temperature_c") if stream.has("temperature_c") else None
    if p_arr is not None:
        rho = air_density_kgpm3(p_arr, t_arr)
        rho_src = "the baro's pressure and temperature" if rho is not None else None
    if rho is None and ai is not None and getattr(ai, "baro_to_amsl_source", "none") != "none" \
            and len(ai.alt_baro_m):
        import numpy as np

        alt = float(np.nanmedian(ai.alt_baro_m)) + float(ai.baro_to_amsl_m)
        if math.isfinite(alt) and -500.0 < alt < 11000.0:
            rho = _isa_density(alt)
            rho_src = f"ISA at the baro's median altitude ({alt:.0f} m AMSL)"
    good_id = isinstance(sysid, (int, float)) and sysid == sysid and 0 < sysid < 256
    return FirmwareInfo(
        firmware=meta.get("firmware"), autopilot=meta.get("autopilot"),
        vehicle=meta.get("vehicle"), params=params,
        sysid=int(sysid) if good_id else None, thrust_source=sources.get("thrust"),
        log_path=fs.path if fs is not None else None, log_format=fmt,
        baro=BaroInfo(origin=origin, instance=stream.instance if stream is not None else None,
                      altitude_from_firmware=from_fw, rho_kgpm3=rho, rho_source=rho_src))


@dataclass(frozen=True)
class Firmware:
    """A firmware string parsed: family ("ardupilot" / "px4" / None), version tuple (None
    when the string has none), ArduPilot vehicle kind, git hash."""

    text: str | None
    family: str | None
    version: tuple | None
    vehicle: str | None = None
    git: str | None = None

    def label(self) -> str:
        return self.text or "an unrecorded firmware"


def parse_firmware(firmware: str | None, autopilot: str | None = None) -> Firmware:
    """Family and version of a firmware string (FlightSeries.meta["firmware"]).

    >>> parse_firmware("ArduCopter V4.3.7 (abcd1234)").version
    (4, 3, 7)
    >>> parse_firmware("PX4 v1.13.2 (2e8918da)").family
    'px4'
    """
    text = firmware.strip() if isinstance(firmware, str) and firmware.strip() else None
    family, vehicle = None, None
    if text:
        for prefix, veh in _AP_PREFIXES:
            if text.startswith(prefix):
                family, vehicle = "ardupilot", veh
                break
        if family is None and text.upper().startswith("PX4"):
            family = "px4"
    if family is None and autopilot:
        a = str(autopilot).lower()
        family = "ardupilot" if "ardupilot" in a else ("px4" if a.startswith("px4") else None)
    version = None
    m = _VERSION_RE.search(text) if (text and family) else None
    if m:
        version = (int(m.group(1)), int(m.group(2)), int(m.group(3) or 0))
    g = _GIT_RE.search(text) if text else None
    return Firmware(text, family, version, vehicle, g.group(1) if g else None)


# ---------------------------------------------------------------------------------------------
# the coefficients

@dataclass(frozen=True)
class Coefficient:
    """One identified coefficient: value and 95 % interval in our convention (UNITS)."""

    key: str
    value: float
    ci95: tuple
    adopted: bool

    def se(self) -> float:
        """Standard error from the interval's half-width (inf when unbounded)."""
        lo, hi = self.ci95
        if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
            return math.inf
        return max(hi - lo, 0.0) / (2 * Z_95)


def coefficients(coeffs: Mapping) -> dict:
    """``{key: (value, (lo95, hi95), adopted)}`` -> ``{key: Coefficient}`` (keys of
    COEFF_KEYS, in that order; others are an error: a typo would silently lose a term)."""
    out = {}
    for k, v in (coeffs or {}).items():
        if k not in COEFF_KEYS:
            raise ValueError(f"unknown baro physics coefficient {k!r}; expected one of "
                             f"{', '.join(COEFF_KEYS)}")
        value, ci, adopted = v
        lo, hi = (None, None) if ci is None else ci
        out[k] = Coefficient(k, float(value), (_float(lo), _float(hi)), bool(adopted))
    return {k: out[k] for k in COEFF_KEYS if k in out}


def _float(x):
    return None if x is None else float(x)


def physics_json(coeffs: Mapping) -> dict:
    """The coefficients for ``fit --json``: key -> value, ci95, adopted, unit."""
    return jsonable({k: {"value": c.value, "ci95": list(c.ci95), "adopted": c.adopted,
                         "unit": UNITS[k]} for k, c in coefficients(coeffs).items()})


def physics_rows(doc: Mapping) -> list[str]:
    """The ``physics`` section of fit's document (:func:`physics_json`) as fit's table shows
    it (empty when there is none)."""
    if not doc:
        return []
    rows = ["baro physics (innovation likelihood; adopted where the likelihood-ratio test "
            "says so):", f"  {'coefficient':<22}{'value':>12}{'95 % CI':>28}  adopted"]
    for k, c in doc.items():
        lo, hi = (list(c.get("ci95") or []) + [None, None])[:2]
        ci = f"[{_g(lo)}, {_g(hi)}]"
        rows.append(f"  {k:<22}{_g(c.get('value')):>12}{ci:>28}  "
                    f"{'yes' if c.get('adopted') else 'no ':<5}{c.get('unit') or UNITS.get(k, '')}")
    return rows


def firmware_params_rows(doc: Mapping) -> list[str]:
    """The ``firmware_params`` section of fit's document as fit's table shows it."""
    if not doc:
        return []
    if not doc.get("written"):
        return []
    rows = [f"firmware parameters ({doc.get('file_format')}, "
            f"{doc.get('firmware') or 'firmware not recorded'}):"]
    for name, p in (doc.get("parameters") or {}).items():
        ci = p.get("ci95")
        ci = "" if not ci else f"[{_g(ci[0])}, {_g(ci[1])}]"
        rows.append(f"  {name:<22}{_num(p['value']):>12}{ci:>28}  {p.get('unit') or ''}".rstrip())
    rows += [f"  not written: {x}" for x in doc.get("not_written") or []]
    return rows


def _g(v) -> str:
    if v is None:
        return "?"
    if not math.isfinite(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.4g}"


def _num(v: float) -> str:
    """A value as the ground stations read it: 6 significant digits, no exponent, no
    trailing zeros (float32 holds 7)."""
    x = float(f"{v:.6g}")
    if x == 0.0:
        return "0"
    s = f"{x:.12f}".rstrip("0").rstrip(".")
    return s if s not in ("-0", "") else "0"


# ---------------------------------------------------------------------------------------------
# the result

@dataclass(frozen=True)
class WrittenParam:
    """One parameter written: name, value in the firmware's units, its 95 % interval, the
    MAV_PARAM_TYPE, and how it was made from our coefficients (for the comment)."""

    name: str
    value: float
    ci95: tuple
    mav_type: int
    how: str
    unit: str = ""


@dataclass(frozen=True)
class FirmwareParams:
    """What ``fit --params`` makes of the coefficients for one target.

    target : "ardupilot" | "px4";  firmware : the parsed firmware string
    params : the parameters written, in file order
    not_written : one line per adopted coefficient that this firmware cannot take, and why
    not_adopted : the identified coefficients the likelihood-ratio test did not adopt
    warnings : what the user must know before loading the file (also in its comments)
    text : the file (empty when nothing was adopted: then ``reason`` says so)
    """

    target: str
    firmware: Firmware
    params: tuple = ()
    not_written: tuple = ()
    not_adopted: tuple = ()
    warnings: tuple = ()
    notes: tuple = ()
    text: str = ""
    reason: str | None = None

    def to_dict(self) -> dict:
        """The ``firmware_params`` section of ``fit --json`` (strict JSON: no NaN/inf)."""
        return jsonable({"target": self.target, "file_format": FILE_KIND[self.target],
                "firmware": self.firmware.text, "written": bool(self.params),
                "parameters": {p.name: {"value": p.value,
                                        "ci95": None if p.ci95 is None else list(p.ci95),
                                        "unit": p.unit, "from": p.how}
                               for p in self.params},
                "not_written": list(self.not_written), "not_adopted": list(self.not_adopted),
                "warnings": list(self.warnings), "reason": self.reason})


def firmware_params(coeffs: Mapping, firmware, target: str, **kw) -> str:
    """The parameter file compensating the adopted coefficients (``""`` when none is
    adopted); see :func:`build_firmware_params` for the arguments and errors."""
    return build_firmware_params(coeffs, firmware, target, **kw).text


def build_firmware_params(coeffs: Mapping, firmware, target: str, *,
                          info: FirmwareInfo | None = None) -> FirmwareParams:
    """The firmware parameters that compensate the adopted physics coefficients.

    Parameters
    ----------
    coeffs : mapping key -> (value, (lo95, hi95), adopted), keys of COEFF_KEYS in our
        convention (module doc); only adopted ones are written
    firmware : the log's firmware string (meta["firmware"]), a FirmwareInfo, or None
        (unknown: the newest names baroins knows, with a warning)
    target : "ardupilot" (Mission Planner .param) or "px4" (QGroundControl .params)
    info : the rest of what the log says (firmware_info); a FirmwareInfo ``firmware`` is it

    Returns
    -------
    FirmwareParams (``text`` the file; empty with ``reason`` when nothing is adopted)

    Raises
    ------
    UsageError (exit 2): unknown target, or the log's firmware is the other family.
    InputError (exit 3): coefficients were adopted but this firmware version has none of
        the parameters that compensate them (the message names the versions that do).
    """
    if target not in TARGETS:
        raise UsageError(f"--params {target!r}: choose ardupilot or px4")
    if isinstance(firmware, FirmwareInfo):
        info = firmware
    info = info or FirmwareInfo(firmware=firmware if isinstance(firmware, str) else None)
    fw = parse_firmware(info.firmware, info.autopilot)
    if fw.family is not None and fw.family != target:
        other = "px4" if target == "ardupilot" else "ardupilot"
        raise UsageError(f"the log was flown with {fw.label()}, not {_family_name(target)}: "
                         f"use --params {other}")
    cs = coefficients(coeffs)
    adopted = {k: c for k, c in cs.items() if c.adopted}
    not_adopted = tuple(f"{k} {_g(c.value)} [{_g(c.ci95[0])}, {_g(c.ci95[1])}]"
                        for k, c in cs.items() if not c.adopted)
    if not adopted:
        return FirmwareParams(target, fw, not_adopted=not_adopted,
                              reason="the log determined no physics term to compensate"
                                     + (" (none adopted: " + "; ".join(not_adopted) + ")"
                                        if not_adopted else ""))
    ctx = _Ctx(target, fw, info, adopted, cs)
    (_ardupilot if target == "ardupilot" else _px4)(ctx)
    for k in ("ground_offset_m", "ground_height_m"):
        if k in adopted:
            ctx.skip(k, "no firmware parameter models a ground-effect offset (ArduPilot's "
                        "EK3_GND_EFF_DZ and PX4's EKF2_GND_EFF_DZ are innovation dead zones)")
    if "temp_coef_m_per_c" in adopted:
        ctx.skip("temp_coef_m_per_c", "no linear temperature coefficient in the firmware "
                 "(ArduPilot's TCAL_BARO_EXP and PX4's TC_B* thermal calibration are fitted by "
                 "their own procedures, on the bench)")
    if not ctx.params:
        raise InputError(ctx.nothing_writable())
    res = FirmwareParams(target, fw, tuple(ctx.params), tuple(ctx.not_written), not_adopted,
                         tuple(ctx.warnings), tuple(ctx.notes))
    text = _mission_planner(res, info) if target == "ardupilot" else _qgc(res, info)
    return FirmwareParams(res.target, fw, res.params, res.not_written, not_adopted,
                          res.warnings, res.notes, text)


def _family_name(target: str) -> str:
    return "ArduPilot" if target == "ardupilot" else "PX4"


@dataclass
class _Ctx:
    target: str
    fw: Firmware
    info: FirmwareInfo
    adopted: dict
    every: dict           # every coefficient identified, adopted or not
    params: list = field(default_factory=list)
    not_written: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def skip(self, key: str, why: str) -> None:
        self.skipped.append((key, why))
        c = self.adopted[key]
        self.not_written.append(f"{key} {_g(c.value)} ({UNITS[key]}): {why}")

    def nothing_writable(self) -> str:
        """One line: the adopted keys grouped by why this firmware cannot take them."""
        why = {}
        for k, w in self.skipped:
            why.setdefault(w, []).append(k)
        parts = "; ".join(f"{', '.join(ks)}: {w}" for w, ks in why.items())
        return (f"{self.fw.label()} has no parameter that compensates the adopted baro terms "
                f"({parts}); nothing written -- update the firmware, or let baroins fuse apply "
                f"the terms (fit -o FILE.toml, then fuse -c FILE.toml)")

    def older(self, since: tuple) -> bool:
        """The log's firmware is known to be older than ``since``."""
        v = self.fw.version
        return v is not None and v[:len(since)] < since

    def known(self, name: str) -> bool | None:
        """Whether the log's recorded parameters hold ``name`` (None: not recorded)."""
        p = self.info.params
        return None if not p else name in p

    def add(self, name, value, ci, mav_type, how, unit="", limit=None):
        if limit is not None and abs(value) > limit:
            self.warnings.append(f"{name} {_num(value)} is outside the firmware's documented "
                                 f"range [-{_num(limit)}, {_num(limit)}]: check the fit before "
                                 f"loading it")
        self.params.append(WrittenParam(name, value, ci, mav_type, how, unit))


def _shifted(c: Coefficient, scale: float = 1.0, existing: float = 0.0):
    lo, hi = c.ci95
    f = lambda x: None if x is None else existing + scale * x  # noqa: E731
    return existing + scale * c.value, (f(lo), f(hi))


def _version_text(v: tuple) -> str:
    return ".".join(str(x) for x in v)


def _ardupilot(ctx: _Ctx) -> None:
    info, fw = ctx.info, ctx.fw
    inst = info.baro.instance if info.baro.instance is not None else 0
    if info.baro.instance is None:
        ctx.notes.append("the log does not say which baro instance was fitted: BARO1 assumed")
    if fw.version is None:
        ctx.warnings.append(f"{fw.label()} records no ArduPilot version: parameter names of "
                            f"ArduPilot 4.7 written; check them against your firmware")
    if "thrust_pa" in ctx.adopted:
        _ap_thrust(ctx, inst)
    _ap_wind(ctx, inst + 1)


def _ap_thrust(ctx: _Ctx, inst: int) -> None:
    """Propwash: BARO1_THST_SCALE (AP_Baro.cpp thrust_pressure_correction)."""
    info, fw = ctx.info, ctx.fw
    c = ctx.adopted["thrust_pa"]
    if fw.vehicle is not None and fw.vehicle not in _AP_THST_VEHICLES:
        ctx.skip("thrust_pa", f"{fw.label()} is not a Copter, Heli or Plane build: "
                              f"BARO1_THST_SCALE is applied only in those")
        return
    if ctx.older(_AP_THST_SINCE):
        ctx.skip("thrust_pa", f"BARO1_THST_SCALE exists from ArduPilot "
                              f"{_version_text(_AP_THST_SINCE)} (a build option)")
        return
    if inst != 0:
        ctx.skip("thrust_pa", f"ArduPilot has BARO1_THST_SCALE for the first baro only and "
                              f"this fit used BARO{inst + 1}; fit the first baro "
                              f"(input.baro_instance = 0) for it")
        return
    if ctx.known("BARO1_THST_SCALE") is False:
        ctx.skip("thrust_pa", f"this {fw.label()} build has no BARO1_THST_SCALE "
                              f"(AP_BARO_THST_COMP_ENABLED is a build option: "
                              f"custom.ardupilot.org)")
        return
    params = info.params or {}
    old = float(params.get("BARO1_THST_SCALE", 0.0)) if info.baro.altitude_from_firmware else 0.0
    v, ci = _shifted(c, 1.0, old)
    how = f"thrust_pa {_g(c.value)} Pa" + (_plus_existing(old) if old else "")
    ctx.add("BARO1_THST_SCALE", v, ci, MAV_PARAM_TYPE_REAL32, how, "Pa", _AP_THST_RANGE_PA)
    if old:
        ctx.warnings.append(f"BARO1_THST_SCALE was {_num(old)} Pa in this log: the value "
                            f"written is the log's plus the residual this fit found")
    if ctx.known("BARO1_THST_SCALE") is None:
        ctx.notes.append("BARO1_THST_SCALE is in builds with AP_BARO_THST_COMP_ENABLED "
                         "only (not the standard ones: custom.ardupilot.org)")
    src = info.thrust_source
    ctx.notes.append("BARO1_THST_SCALE multiplies motors->get_throttle_out() (logged "
                     "as MOTB.ThrOut)" + (f"; this fit's thrust came from {src}"
                                          if src else ""))
    if fw.vehicle == "plane":
        ctx.notes.append("ArduPlane applies BARO1_THST_SCALE to the QuadPlane lift "
                         "motors' throttle only (AP::motors())")


def _ap_wind(ctx: _Ctx, n: int) -> None:
    """Static-port error: BARO{n}_WCF_* (AP_Baro_Wind.cpp wind_pressure_correction)."""
    wcf = [(k, s, since) for k, s, since in _AP_WCF if k in ctx.adopted]
    if not wcf:
        return
    enable = f"BARO{n}_WCF_ENABLE"
    if ctx.older(_AP_WCF_SINCE):
        for k, _, _ in wcf:
            ctx.skip(k, f"BARO{n}_WCF_* exist from ArduPilot {_version_text(_AP_WCF_SINCE)}")
        return
    if ctx.known(enable) is False:
        for k, _, _ in wcf:
            ctx.skip(k, f"this {ctx.fw.label()} build has no {enable} (no baro wind "
                        f"compensation: HAL_BARO_WIND_COMP_ENABLED is off in minimised builds)")
        return
    params = ctx.info.params or {}
    active = ctx.info.baro.altitude_from_firmware and float(params.get(enable, 0.0)) == 1.0
    rows = []
    for k, suffix, since in wcf:
        name = f"BARO{n}_WCF_{suffix}"
        if ctx.older(since) and ctx.known(name) is not True:
            ctx.skip(k, f"{name} exists from ArduPilot {_version_text(since)}")
            continue
        c = ctx.adopted[k]
        old = float(params.get(name, 0.0)) if active else 0.0
        v, ci = _shifted(c, 1.0, old)
        how = f"{k} {_g(c.value)}" + (_plus_existing(old) if old else "")
        if suffix in ("UP", "DN"):
            how += (f" (the firmware applies _{suffix} while the body-z air velocity is "
                    f"{'positive: moving down' if suffix == 'UP' else 'negative: moving up'})")
        rows.append((name, v, ci, how))
    if not rows:
        return
    ctx.add(enable, 1.0, None, MAV_PARAM_TYPE_INT8, "turns the wind compensation on")
    for name, v, ci, how in rows:
        ctx.add(name, v, ci, MAV_PARAM_TYPE_REAL32, how, "", _AP_WCF_RANGE)
    _ap_wind_notes(ctx, n, {name for name, *_ in rows}, float(params.get(enable, 0.0)) == 1.0,
                   active)


def _ap_wind_notes(ctx: _Ctx, n: int, written: set, enabled: bool, active: bool) -> None:
    """How to load BARO{n}_WCF_* (shown only once enabled), what stays, when they act."""
    enable = f"BARO{n}_WCF_ENABLE"
    if not enabled:
        ctx.notes.append(f"ArduPilot shows BARO{n}_WCF_* only once {enable} is 1: load this "
                         f"file, refresh the parameters (or reboot), load it again")
        unset = [s for _, s, since in _AP_WCF
                 if f"BARO{n}_WCF_{s}" not in written and not ctx.older(since)]
        if unset:
            ctx.notes.append(f"the directions not written ({', '.join(unset)}) keep the "
                             f"values the vehicle holds: check they are 0 once {enable} is 1")
    ctx.notes.append(f"BARO{n}_WCF_* act only while the EKF estimates the air velocity: "
                     f"multirotors need EKF3 drag fusion (EK3_DRAG_BCOEF_X/Y tuned)")
    if active:
        ctx.warnings.append(f"{enable} was 1 in this log: the values written are the log's "
                            f"plus the residual this fit found (if the compensation was not "
                            f"active in flight, use the residuals in the comments instead)")


def _plus_existing(old: float) -> str:
    return f" + {_num(old)}, the log's value (its baro already carries it)"


def _px4(ctx: _Ctx) -> None:
    info, fw = ctx.info, ctx.fw
    v = fw.version
    if v is None:
        ctx.warnings.append(f"{fw.label()} records no PX4 version: parameter names of PX4 main "
                            f"(after v1.18: SENS_BARO_K_*) written; for v1.18 and earlier "
                            f"they are EKF2_PCOEF_*")
    rec = info.params
    has_new = any(k.startswith("SENS_BARO_K_") for k in rec) if rec else None
    has_old = any(k.startswith("EKF2_PCOEF_") for k in rec) if rec else None
    if has_new or has_old:
        new = bool(has_new)          # the log's recorded parameters decide
    else:
        new = v is None or not ctx.older(_PX4_SENS_SINCE)
    prefix = "SENS_BARO_K_" if new else "EKF2_PCOEF_"
    wcf = [k for k in ctx.adopted if k.startswith("wcf_")]
    if not new and ctx.older(_PX4_PCOEF_SINCE):
        for k in wcf:
            ctx.skip(k, "EKF2_PCOEF_* exist from PX4 v1.7")
        prefix = None
    elif rec and not has_new and not has_old:
        flag = "CONFIG_SENSORS_BARO_COMPENSATION" if new else "CONFIG_EKF2_BARO_COMPENSATION"
        for k in wcf + (["thrust_pa"] if "thrust_pa" in ctx.adopted else []):
            ctx.skip(k, f"this {fw.label()} build has no {prefix}* (its baro compensation is "
                        f"compiled out: {flag})")
        return
    params = info.params or {}
    # vehicle_air_data.baro_alt_meter carries SENS_BARO_K_* (applied in the sensors module);
    # EKF2_PCOEF_* are applied inside EKF2, after vehicle_air_data is logged
    compensated = new and info.baro.altitude_from_firmware

    def existing(name):
        return float(params.get(name, 0.0)) if compensated else 0.0

    if prefix is not None:
        _px4_wind(ctx, prefix, new, existing)
    if "thrust_pa" in ctx.adopted:
        _px4_thrust(ctx, new, existing)
    if compensated and not info.params and ctx.params:
        ctx.warnings.append("this log does not record its SENS_BARO_K_* values and its baro "
                            "altitude already carries them: if they were not 0 in flight, add "
                            "them to the values written")


def _px4_wind(ctx: _Ctx, prefix: str, new: bool, existing) -> None:
    """Static-port error: ``prefix`` X/Y/Z (SENS_BARO_K_* or EKF2_PCOEF_*); ``existing(name)``
    is the log's value that its baro altitude already carries."""
    exact = new or not ctx.older(_PX4_PCOEF_EXACT_SINCE)
    for k, axis in _PX4_XY:
        if k not in ctx.adopted:
            continue
        if not exact and axis.startswith("Y"):
            ctx.skip(k, "PX4 before v1.9.2 applies EKF2_PCOEF_Y/Z without the 1/2 rho factor "
                        "(PX4-Autopilot#11235, fixed in v1.9.2)")
            continue
        c = ctx.adopted[k]
        name = prefix + axis
        old = existing(name)
        val, ci = _shifted(c, 1.0, old)
        ctx.add(name, val, ci, MAV_PARAM_TYPE_REAL32,
                f"{k} {_g(c.value)}" + (_plus_existing(old) if old else ""), "",
                _PX4_PCOEF_RANGE)
    z = [k for k in ("wcf_up", "wcf_dn") if k in ctx.adopted]
    if z and not exact:
        for k in z:
            ctx.skip(k, "PX4 before v1.9.2 applies EKF2_PCOEF_Y/Z without the 1/2 rho "
                        "factor (PX4-Autopilot#11235, fixed in v1.9.2)")
    elif z:
        _px4_z(ctx, prefix + "Z", existing(prefix + "Z"))
    if any(p.name.startswith(prefix) for p in ctx.params):
        vmax = "SENS_BARO_K_VMAX" if new else "EKF2_ASPD_MAX"
        ctx.notes.append(f"PX4 applies {prefix}* only while EKF2 estimates the wind "
                         f"(airspeed or drag fusion), to air velocities of up to {vmax} "
                         f"(20 m/s by default)")


def _px4_thrust(ctx: _Ctx, new: bool, existing) -> None:
    """Propwash: SENS_BARO_K_T (PX4 main after v1.18), in m: thrust_pa / (rho g)."""
    info, fw = ctx.info, ctx.fw
    c = ctx.adopted["thrust_pa"]
    if not new or ctx.known("SENS_BARO_K_T") is False:
        ctx.skip("thrust_pa", f"{fw.label()} has no thrust compensation parameter "
                              f"(SENS_BARO_K_T: PX4 main after v1.18)")
        return
    rho = info.baro.rho_kgpm3
    if rho is None:
        rho = ISA_RHO0_KGPM3
        ctx.warnings.append("the log gives no air density: SENS_BARO_K_T converted "
                            "with the ISA sea-level density 1.225 kg/m^3")
    scale = 1.0 / (rho * PX4_ONE_G_MPS2)
    old = existing("SENS_BARO_K_T")
    val, ci = _shifted(c, scale, old)
    how = (f"thrust_pa {_g(c.value)} Pa / (rho {rho:.4g} kg/m^3 x g)"
           + (_plus_existing(old) if old else ""))
    ctx.add("SENS_BARO_K_T", val, ci, MAV_PARAM_TYPE_REAL32, how, "m", _PX4_KT_RANGE_M)
    ctx.notes.append("SENS_BARO_K_T multiplies |thrust_z| of vehicle_thrust_setpoint"
                     + (f"; this fit's thrust came from {info.thrust_source}"
                        if info.thrust_source else ""))


def _px4_z(ctx: _Ctx, name: str, old: float) -> None:
    """PX4's one Z coefficient (K_z V_z^2 whatever the sign of V_z) from wcf_up and wcf_dn
    (at least one adopted; the other, identified but not adopted, still says what the log
    shows): their inverse-variance mean when their intervals overlap, else none."""
    ups = [ctx.every.get("wcf_up"), ctx.every.get("wcf_dn")]
    ups = [c for c in ups if c is not None]
    if len(ups) == 1:
        c = ups[0]
        other = "wcf_dn" if c.key == "wcf_up" else "wcf_up"
        val, ci = _shifted(c, 1.0, old)
        ctx.add(name, val, ci, MAV_PARAM_TYPE_REAL32,
                f"{c.key} {_g(c.value)} ({other} not identified; PX4's one Z coefficient acts "
                f"in climb and descent alike)" + (_plus_existing(old) if old else ""),
                "", _PX4_PCOEF_RANGE)
        return
    a, b = ups
    (alo, ahi), (blo, bhi) = a.ci95, b.ci95
    lo_max = max(x for x in (alo, blo) if x is not None) if None not in (alo, blo) else None
    hi_min = min(x for x in (ahi, bhi) if x is not None) if None not in (ahi, bhi) else None
    if lo_max is not None and hi_min is not None and lo_max > hi_min:
        for c in ups:
            if c.key not in ctx.adopted:
                continue
            ctx.skip(c.key, f"PX4 has one Z coefficient ({name}) for climb and descent, and "
                            f"this log gives wcf_up {_g(a.value)} [{_g(alo)}, {_g(ahi)}] and "
                            f"wcf_dn {_g(b.value)} [{_g(blo)}, {_g(bhi)}], which differ")
        return
    w = [1.0 / c.se() ** 2 if math.isfinite(c.se()) and c.se() > 0 else 0.0 for c in ups]
    if sum(w) == 0.0:
        m, half = 0.5 * (a.value + b.value), math.inf
    else:
        m = sum(wi * c.value for wi, c in zip(w, ups)) / sum(w)
        half = Z_95 / math.sqrt(sum(w))
    tag = lambda c: "" if c.adopted else " (not adopted)"  # noqa: E731
    ctx.add(name, old + m, (old + m - half, old + m + half), MAV_PARAM_TYPE_REAL32,
            f"wcf_up {_g(a.value)}{tag(a)} and wcf_dn {_g(b.value)}{tag(b)}, inverse-variance "
            f"mean (PX4's one Z coefficient acts in climb and descent alike)"
            + (_plus_existing(old) if old else ""), "", _PX4_PCOEF_RANGE)


# ---------------------------------------------------------------------------------------------
# the files

def _head(res: FirmwareParams, info: FirmwareInfo) -> list[str]:
    src = info.log_path or "a log"
    lines = [f"baroins {__version__} fit --params {res.target}: baro compensation for "
             f"{res.firmware.label()}",
             f"from {src}" + (f" ({info.log_format})" if info.log_format else "")
             + (f", baro {info.baro.origin}" if info.baro.origin else "")]
    lines += [f"note: {n}" for n in res.notes]
    lines += [f"warning: {w}" for w in res.warnings]
    return lines


def _tail(res: FirmwareParams) -> list[str]:
    out = []
    if res.not_written:
        out.append("adopted but not written (this firmware has no parameter for them):")
        out += [f"  {x}" for x in res.not_written]
    if res.not_adopted:
        out.append("not adopted (the likelihood-ratio test found no evidence; not written):")
        out += [f"  {x}" for x in res.not_adopted]
    return out


def _param_comment(p: WrittenParam) -> str:
    unit = f" {p.unit}" if p.unit else ""
    ci = "" if p.ci95 is None else f", 95 % CI [{_g(p.ci95[0])}, {_g(p.ci95[1])}]{unit}"
    return f"{p.name} = {_num(p.value)}{unit}{ci}: {p.how}"


def _mission_planner(res: FirmwareParams, info: FirmwareInfo) -> str:
    """Mission Planner's .param (ParamFile.cs): ``NAME,VALUE`` a line, comments on lines of
    their own starting with ``#`` (its loader skips a line with a second separator, so a
    comment after a value would drop that value)."""
    lines = [f"# {x}" for x in _head(res, info)]
    lines.append("# Mission Planner: Config > Full Parameter List > Load from file, then "
                 "Write Params")
    lines.append("#")
    for p in res.params:
        lines.append(f"# {_param_comment(p)}")
        lines.append(f"{p.name},{_num(p.value)}")
    tail = _tail(res)
    if tail:
        lines.append("#")
        lines += [f"# {x}" for x in tail]
    return "\n".join(lines) + "\n"


def _qgc(res: FirmwareParams, info: FirmwareInfo) -> str:
    """QGroundControl's .params (ParameterManager::writeParametersToStream): its header
    comments, then ``vehicle-id<TAB>component-id<TAB>name<TAB>value<TAB>MAV_PARAM_TYPE``;
    its reader skips lines starting with ``#`` and refuses a file of another system id."""
    fw = res.firmware
    vid = info.sysid or 1
    lines = [f"# Onboard parameters for Vehicle {vid}", "#", "# Stack: PX4 Pro"]
    if info.vehicle:
        lines.append(f"# Vehicle: {info.vehicle}")
    if fw.version:
        lines.append(f"# Version: {_version_text(fw.version)}")
    if fw.git:
        lines.append(f"# Git Revision: {fw.git}")
    lines.append("#")
    lines += [f"# {x}" for x in _head(res, info)]
    if info.sysid is None:
        lines.append("# note: vehicle id 1 assumed (the log records none): QGroundControl "
                     "loads a file only onto the vehicle of its id; edit the first column if "
                     "yours differs")
    lines.append("# QGroundControl: Vehicle Setup > Parameters > Tools > Load from file")
    tail = _tail(res)
    lines += [f"# {x}" for x in tail]
    lines.append("#")
    lines.append("# Vehicle-Id Component-Id Name Value Type")
    for p in res.params:
        lines.append(f"# {_param_comment(p)}")
        lines.append(f"{vid}\t1\t{p.name}\t{_num(p.value)}\t{p.mav_type}")
    return "\n".join(lines) + "\n"
