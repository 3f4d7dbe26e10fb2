"""fit --params: firmware parameters that compensate the identified baro physics.

The closed form: a pressure error simulated with our coefficients (the config's [baro_error]
terms: p_raw = p_true + thrust_pa * thrust_norm + sum_dir wcf_dir * 0.5 rho V_dir^2, V_dir the
positive part of the body-frame FRD air velocity along the direction) is corrected by a
re-implementation of each firmware's own formula, fed with the parameters read back from the
written file by a re-implementation of each ground station's loader; what is left must be
zero (float formatting aside).  The firmware code re-implemented, with the files and commits
read, is cited in docs/firmware_params.md:

- ArduPilot AP_Baro::update: corrected = p + p_correction - wind_pressure_correction(i)
  - thrust_pressure_correction(i); wind: per body axis of ahrs.airspeed_vector_TAS (FRD,
  the vehicle relative to the air), xp/xn, yp/yn, zp/zn by the sign of the component, times
  0.5 * rho * v^2; thrust: BARO1's mot_scale * max(0, throttle_out).
- PX4 EKF2 compensateBaroForDynamicPressure: K = (xp|xn, yp|yn, z) by sign, pstatic_err =
  0.5 rho K . min(v^2, vmax^2), height += pstatic_err / (rho g).  PX4 main (VehicleAirData):
  the same with SENS_BARO_K_*, plus height += SENS_BARO_K_T * |thrust_z|.
- Mission Planner ParamFile.loadParamFile and QGroundControl readParametersFromStream.
"""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from baroins_cli.align import AlignedInputs
from baroins_cli.cli import cli
from baroins_cli.errors import InputError, UsageError
from baroins_cli.io.common import ISA_EXP, ISA_LAPSE_K_PER_M, ISA_P0_PA, ISA_T0_K
from baroins_cli.report.firmware_params import (BaroInfo, FirmwareInfo, build_firmware_params,
                                                firmware_params, parse_firmware, physics_rows,
                                                physics_json)

G = 9.80665
RHO = 1.16
KEYS6 = ("wcf_fwd", "wcf_bck", "wcf_rgt", "wcf_lft", "wcf_up", "wcf_dn")


# ---------------------------------------------------------------------------------------------
# oracles: our convention, the firmware formulas, the ground stations' loaders

def our_pressure_error(c: dict, thrust_norm, v_body, rho=RHO):
    """The [baro_error] convention, written out again: Pa added to the true static pressure."""
    vx, vy, vz = np.asarray(v_body, float).T
    q = lambda v: 0.5 * rho * np.maximum(v, 0.0) ** 2  # noqa: E731
    return (c.get("thrust_pa", 0.0) * np.asarray(thrust_norm, float)
            + c.get("wcf_fwd", 0.0) * q(vx) + c.get("wcf_bck", 0.0) * q(-vx)
            + c.get("wcf_rgt", 0.0) * q(vy) + c.get("wcf_lft", 0.0) * q(-vy)
            + c.get("wcf_dn", 0.0) * q(vz) + c.get("wcf_up", 0.0) * q(-vz))


def ap_corrected(p_raw, params: dict, instance, throttle_out, v_body, rho=RHO):
    """AP_Baro::update's corrected_pressure for baro ``instance`` (0 = BARO1)."""
    n = instance + 1
    vx, vy, vz = np.asarray(v_body, float).T
    err = np.zeros_like(np.asarray(p_raw, float))
    if params.get(f"BARO{n}_WCF_ENABLE", 0) == 1:
        kp = 0.5 * rho                       # 0.5 * SSL_AIR_DENSITY * get_air_density_ratio()
        for v, pos, neg in ((vx, "FWD", "BCK"), (vy, "RGT", "LFT"), (vz, "UP", "DN")):
            k = np.where(v >= np.finfo(np.float32).eps,     # is_positive()
                         params.get(f"BARO{n}_WCF_{pos}", 0.0), params.get(f"BARO{n}_WCF_{neg}", 0.0))
            err = err + k * v ** 2 * kp
    mot_scale = params.get("BARO1_THST_SCALE", 0.0) if instance == 0 else 0.0
    return p_raw - err - mot_scale * np.maximum(0.0, throttle_out)


def px4_pstatic_err(params: dict, prefix: str, v_body, rho=RHO, vmax=20.0):
    """EKF2 compensateBaroForDynamicPressure's pstatic_err (Pa); PX4 main: the same sum."""
    vx, vy, vz = np.asarray(v_body, float).T
    kx = np.where(vx >= 0, params.get(prefix + "XP", 0.0), params.get(prefix + "XN", 0.0))
    ky = np.where(vy >= 0, params.get(prefix + "YP", 0.0), params.get(prefix + "YN", 0.0))
    kz = params.get(prefix + "Z", 0.0)
    cap = vmax ** 2
    return 0.5 * rho * (kx * np.minimum(vx ** 2, cap) + ky * np.minimum(vy ** 2, cap)
                        + kz * np.minimum(vz ** 2, cap))


def isa_alt_m(p):
    return ISA_T0_K / ISA_LAPSE_K_PER_M * (1.0 - (np.asarray(p, float) / ISA_P0_PA) ** ISA_EXP)


def load_mission_planner(text: str) -> dict:
    """ParamFile.loadParamFile(Filename, DoubleParser, CheckForMultiSeparator=true)."""
    out = {}
    for line in text.splitlines():
        if line.startswith("#"):
            continue
        seps = [i for i, ch in enumerate(line) if ch in " ,\t"]
        if not seps or seps[0] <= 0:
            continue
        if len(seps) + 1 > 2:       # line.Split(Separators).Length > 2: skipped
            continue
        out[line[:seps[0]]] = float(line[seps[0] + 1:])
    return out


def load_qgc(text: str, vehicle_id: int = 1) -> dict:
    """ParameterManager::readParametersFromStream: name -> (value, component, MAV type)."""
    out = {}
    for line in text.splitlines():
        if line.startswith("#"):
            continue
        f = line.split("\t")
        if len(f) == 5:
            assert int(f[0]) == vehicle_id, "QGC refuses a file saved from another system id"
            out[f[2]] = (float(f[3]), int(f[1]), int(f[4]))
    return out


def data_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln and not ln.startswith("#")]


def coeffs(values: dict, adopted=None, rel_ci=0.1) -> dict:
    """key -> (value, (lo, hi), adopted) with a +-rel_ci interval."""
    adopted = set(values) if adopted is None else set(adopted)
    return {k: (v, (v - abs(v) * rel_ci - 1e-3, v + abs(v) * rel_ci + 1e-3), k in adopted)
            for k, v in values.items()}


def flight(n=4000, seed=0, vmax=15.0):
    """Air velocities in every direction (climbs and descents too) and throttle 0..1."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(-vmax, vmax, (n, 3))
    v[:, 2] *= 0.4
    thr = rng.uniform(0.0, 1.0, n)
    return v, thr


TRUTH = {"thrust_pa": -118.0, "wcf_fwd": -0.12, "wcf_bck": -0.07, "wcf_rgt": 0.05,
         "wcf_lft": -0.03, "wcf_up": -0.21, "wcf_dn": 0.09}
AP47 = FirmwareInfo(firmware="ArduCopter V4.7.0 (a1b2c3d4)",
                    baro=BaroInfo(origin="BARO[0]", instance=0, altitude_from_firmware=True),
                    params={"BARO1_THST_SCALE": 0.0, "BARO1_WCF_ENABLE": 0,
                                                   "SYSID_THISMAV": 1},
                    sysid=1, log_format="dataflash")


# ---------------------------------------------------------------------------------------------
# ArduPilot: the closed form

def test_ardupilot_parameters_cancel_the_simulated_error():
    v, thr = flight()
    p_true = 97000.0 + np.zeros(len(thr))
    p_raw = p_true + our_pressure_error(TRUTH, thr, v)
    text = firmware_params(coeffs(TRUTH), AP47, "ardupilot")
    params = load_mission_planner(text)
    assert len(params) == len(data_lines(text)), "Mission Planner would skip a line"
    assert set(params) == {"BARO1_THST_SCALE", "BARO1_WCF_ENABLE"} | {
        f"BARO1_WCF_{s}" for s in ("FWD", "BCK", "RGT", "LFT", "UP", "DN")}
    resid = ap_corrected(p_raw, params, 0, thr, v) - p_true
    err = p_raw - p_true
    assert np.abs(err).max() > 100.0                       # a real error to cancel
    assert np.abs(resid).max() < 1e-6 * np.abs(err).max() + 1e-9
    # ArduPilot's _UP acts on positive body-z (moving down): it takes wcf_dn, _DN wcf_up
    assert params["BARO1_WCF_UP"] == pytest.approx(TRUTH["wcf_dn"])
    assert params["BARO1_WCF_DN"] == pytest.approx(TRUTH["wcf_up"])
    naive = dict(params, BARO1_WCF_UP=TRUTH["wcf_up"], BARO1_WCF_DN=TRUTH["wcf_dn"])
    assert np.abs(ap_corrected(p_raw, naive, 0, thr, v) - p_true).max() > 1.0


def test_ardupilot_second_baro_gets_its_own_instance_and_no_thrust_scale():
    v, thr = flight(seed=1)
    c = {k: TRUTH[k] for k in KEYS6}
    p_raw = 96000.0 + our_pressure_error(c, thr, v)
    info = FirmwareInfo(firmware="ArduPlane V4.6.2 (deadbeef)", baro=BaroInfo(instance=1))
    res = build_firmware_params(coeffs(dict(c, thrust_pa=-50.0)), info, "ardupilot")
    params = load_mission_planner(res.text)
    assert all(k.startswith("BARO2_WCF_") for k in params), params
    assert np.abs(ap_corrected(p_raw, params, 1, thr, v) - 96000.0).max() < 1e-6
    assert any("thrust_pa" in x and "4.7" in x for x in res.not_written)


def test_ardupilot_thrust_scale_only_for_the_first_baro_and_from_4_7():
    c = coeffs({"thrust_pa": -120.0, "wcf_fwd": -0.1})
    r46 = build_firmware_params(c, "ArduCopter V4.6.3 (00aa8206)", "ardupilot")
    assert "BARO1_THST_SCALE" not in load_mission_planner(r46.text)
    assert any("BARO1_THST_SCALE exists from ArduPilot 4.7" in x for x in r46.not_written)
    inst2 = FirmwareInfo(firmware="ArduCopter V4.7.0", baro=BaroInfo(instance=1))
    r = build_firmware_params(c, inst2, "ardupilot")
    assert "BARO2_WCF_FWD" in load_mission_planner(r.text)
    assert any("first baro only" in x for x in r.not_written)
    # a 4.7 build whose recorded parameters lack it: the build option is off
    no_opt = FirmwareInfo(firmware="ArduCopter V4.7.0", baro=BaroInfo(instance=0),
                          params={"BARO1_WCF_ENABLE": 0})
    r = build_firmware_params(c, no_opt, "ardupilot")
    assert any("AP_BARO_THST_COMP_ENABLED" in x for x in r.not_written)
    rover = build_firmware_params(c, "ArduRover V4.7.0", "ardupilot")
    assert any("Copter, Heli or Plane" in x for x in rover.not_written)


def test_ardupilot_versions_without_the_parameters():
    c = coeffs({"wcf_fwd": -0.1, "wcf_up": -0.2, "thrust_pa": -100.0})
    r43 = build_firmware_params(c, "ArduCopter V4.3.7 (abcdef12)", "ardupilot")
    p = load_mission_planner(r43.text)
    assert p == {"BARO1_WCF_ENABLE": 1.0, "BARO1_WCF_FWD": -0.1}
    assert any("BARO1_WCF_DN exists from ArduPilot 4.4" in x for x in r43.not_written)
    with pytest.raises(InputError) as e:
        build_firmware_params(c, "ArduCopter V4.0.8 (93f39549)", "ardupilot")
    msg = e.value.message
    assert "\n" not in msg and e.value.exit_code == 3
    assert "ArduCopter V4.0.8" in msg and "from ArduPilot 4.1" in msg and "nothing written" in msg
    # a build without wind compensation (the ENABLE is missing from its recorded parameters)
    mini = FirmwareInfo(firmware="ArduCopter V4.5.7", params={"SYSID_THISMAV": 1})
    with pytest.raises(InputError, match="HAL_BARO_WIND_COMP_ENABLED"):
        build_firmware_params(coeffs({"wcf_fwd": -0.1}), mini, "ardupilot")


def test_ardupilot_existing_compensation_is_added_to_the_residual():
    """WCF on during the flight: BARO.Alt carries it, the fit finds the residual."""
    v, thr = flight(seed=2)
    old = {"BARO1_WCF_ENABLE": 1, "BARO1_WCF_FWD": -0.08, "BARO1_WCF_UP": 0.02,
           "BARO1_THST_SCALE": -60.0}
    truth = {"thrust_pa": -110.0, "wcf_fwd": -0.13, "wcf_dn": 0.05}
    p_true = 95000.0
    p_raw = p_true + our_pressure_error(truth, thr, v)
    # what the log shows: the firmware's own correction with the old parameters applied
    p_log = ap_corrected(p_raw, old, 0, thr, v)
    resid_coeffs = {"thrust_pa": -110.0 - old["BARO1_THST_SCALE"],
                    "wcf_fwd": -0.13 - old["BARO1_WCF_FWD"], "wcf_dn": 0.05 - old["BARO1_WCF_UP"]}
    assert np.abs(ap_corrected(p_log, {"BARO1_WCF_ENABLE": 1, "BARO1_WCF_FWD": resid_coeffs["wcf_fwd"],
                                       "BARO1_WCF_UP": resid_coeffs["wcf_dn"],
                                       "BARO1_THST_SCALE": resid_coeffs["thrust_pa"]},
                                0, thr, v) - p_true).max() < 1e-6
    info = FirmwareInfo(firmware="ArduCopter V4.7.0", params=old,
                        baro=BaroInfo(instance=0, altitude_from_firmware=True))
    res = build_firmware_params(coeffs(resid_coeffs), info, "ardupilot")
    params = load_mission_planner(res.text)
    assert np.abs(ap_corrected(p_raw, params, 0, thr, v) - p_true).max() < 1e-6
    assert any("was 1 in this log" in w for w in res.warnings)
    assert any("BARO1_THST_SCALE was -60 Pa" in w for w in res.warnings)


def test_mission_planner_file_format():
    text = firmware_params(coeffs(TRUTH), AP47, "ardupilot")
    assert text.endswith("\n")
    for ln in text.splitlines():
        assert ln == ln.rstrip(), "no trailing blanks"
        if ln and not ln.startswith("#"):
            name, value = ln.split(",")
            assert name.isupper() and " " not in ln and "\t" not in ln
            float(value)
            assert "e" not in value.lower()
    assert "BARO1_WCF_ENABLE,1\n" in text


# ---------------------------------------------------------------------------------------------
# PX4

def px4_info(version, **kw):
    baro = BaroInfo(origin="vehicle_air_data[0]", altitude_from_firmware=True, rho_kgpm3=RHO)
    return FirmwareInfo(firmware=f"PX4 v{version} (2e8918da)", baro=baro, **kw)


def test_px4_ekf2_pcoef_cancel_the_simulated_error():
    v, _ = flight(seed=3)
    c = dict(TRUTH, wcf_dn=TRUTH["wcf_up"])       # PX4 has one Z: climb and descent alike
    c.pop("thrust_pa")
    err = our_pressure_error(c, 0.0, v)
    text = firmware_params(coeffs(c), px4_info("1.13.2", sysid=7), "px4")
    params = load_qgc(text, vehicle_id=7)
    assert set(params) == {f"EKF2_PCOEF_{a}" for a in ("XP", "XN", "YP", "YN", "Z")}
    assert all(comp == 1 and typ == 9 for _, comp, typ in params.values())
    vals = {k: val for k, (val, _, _) in params.items()}
    assert np.abs(px4_pstatic_err(vals, "EKF2_PCOEF_", v) - err).max() < 1e-6
    # the height correction PX4 applies cancels the ISA baro height error to first order
    p_true = 95000.0
    rho_isa = p_true / (287.05 * ISA_T0_K * (p_true / ISA_P0_PA) ** ISA_EXP)
    err_isa = our_pressure_error(c, 0.0, v, rho=rho_isa)
    h_raw = isa_alt_m(p_true + err_isa)
    h_cor = h_raw + px4_pstatic_err(vals, "EKF2_PCOEF_", v, rho=rho_isa) / (rho_isa * G)
    second_order = 1e-6 * np.max(err_isa ** 2)       # |h''| = 7.5e-7 m/Pa^2 at 95 kPa
    assert np.abs(h_raw - isa_alt_m(p_true)).max() > 1.0
    assert np.abs(h_cor - isa_alt_m(p_true)).max() < second_order


def test_px4_z_is_one_coefficient_for_climb_and_descent():
    up = (-0.08, (-0.12, -0.04), True)
    dn = (-0.06, (-0.10, -0.02), True)
    res = build_firmware_params({"wcf_up": up, "wcf_dn": dn}, px4_info("1.14.0"), "px4")
    (z,) = res.params
    # inverse-variance mean of two intervals of the same width: the midpoint, width / sqrt(2)
    se = 0.04 / 1.959964
    assert z.name == "EKF2_PCOEF_Z" and z.value == pytest.approx(-0.07)
    assert z.ci95[1] - z.ci95[0] == pytest.approx(2 * 1.959964 * se / math.sqrt(2))
    far = {"wcf_up": (-0.3, (-0.35, -0.25), True), "wcf_dn": (0.0, (-0.05, 0.05), False)}
    with pytest.raises(InputError, match="one Z coefficient"):
        build_firmware_params(far, px4_info("1.14.0"), "px4")
    one = build_firmware_params({"wcf_up": up}, px4_info("1.14.0"), "px4")
    assert one.params[0].value == pytest.approx(-0.08)
    # a descent coefficient identified but not adopted, wide: it barely moves the mean
    wide = build_firmware_params({"wcf_up": up, "wcf_dn": (0.0, (-0.4, 0.4), False)},
                                 px4_info("1.14.0"), "px4")
    w1, w2 = 1 / (0.04 / 1.959964) ** 2, 1 / (0.4 / 1.959964) ** 2
    assert wide.params[0].value == pytest.approx(-0.08 * w1 / (w1 + w2))


def test_px4_versions():
    c = coeffs({"wcf_fwd": -0.1, "wcf_rgt": -0.2, "wcf_up": -0.1, "thrust_pa": -100.0})
    old = build_firmware_params(c, px4_info("1.8.2"), "px4")
    assert [p.name for p in old.params] == ["EKF2_PCOEF_XP"]
    assert any("#11235" in x for x in old.not_written)
    with pytest.raises(InputError, match="from PX4 v1.7"):
        build_firmware_params(c, px4_info("1.6.5"), "px4")
    mid = build_firmware_params(c, px4_info("1.18.0"), "px4")
    assert {p.name for p in mid.params} == {"EKF2_PCOEF_XP", "EKF2_PCOEF_YP", "EKF2_PCOEF_Z"}
    assert any("SENS_BARO_K_T" in x and "thrust_pa" in x for x in mid.not_written)
    new = build_firmware_params(c, px4_info("1.19.0"), "px4")
    assert {p.name for p in new.params} == {"SENS_BARO_K_XP", "SENS_BARO_K_YP", "SENS_BARO_K_Z",
                                            "SENS_BARO_K_T"}
    # the recorded parameters decide where the version does not (a main build of v1.18)
    rec = FirmwareInfo(firmware="PX4 v1.18.0-dev", params={"SENS_BARO_K_XP": 0.0,
                                                          "SENS_BARO_K_T": 0.0})
    assert build_firmware_params(c, rec, "px4").params[0].name == "SENS_BARO_K_XP"


def test_px4_thrust_coefficient_in_metres():
    """SENS_BARO_K_T: altitude += K_T |thrust_z|; K_T rho g = thrust_pa exactly, and in the ISA
    the corrected altitude matches the truth to second order in the pressure error."""
    _, thr = flight(seed=4)
    c = coeffs({"thrust_pa": -118.0})
    res = build_firmware_params(c, px4_info("1.19.0", params={"SENS_BARO_K_T": 0.0}), "px4")
    params = load_qgc(res.text)
    k_t = params["SENS_BARO_K_T"][0]
    assert k_t * RHO * G == pytest.approx(-118.0, rel=1e-5)
    assert res.params[0].unit == "m"
    lo, hi = res.params[0].ci95
    assert lo * RHO * G == pytest.approx(c["thrust_pa"][1][0], rel=1e-6)
    p_true = ISA_P0_PA * (1 - ISA_LAPSE_K_PER_M * 300 / ISA_T0_K) ** (1 / ISA_EXP)  # 300 m
    rho = p_true / (287.05 * ISA_T0_K * (p_true / ISA_P0_PA) ** ISA_EXP)
    res = build_firmware_params(c, FirmwareInfo(firmware="PX4 v1.19.0", baro=BaroInfo(rho_kgpm3=rho)), "px4")
    k_t = load_qgc(res.text)["SENS_BARO_K_T"][0]
    err = -118.0 * thr
    h_cor = isa_alt_m(p_true + err) + k_t * np.abs(thr)
    assert np.abs(isa_alt_m(p_true + err) - isa_alt_m(p_true)).max() > 5.0
    assert np.abs(h_cor - isa_alt_m(p_true)).max() < 1e-6 * 118.0 ** 2


def test_qgc_file_format():
    text = firmware_params(coeffs(TRUTH), px4_info("1.13.2", vehicle="quadrotor"), "px4")
    lines = text.splitlines()
    assert lines[0] == "# Onboard parameters for Vehicle 1"
    assert "# Stack: PX4 Pro" in lines and "# Version: 1.13.2" in lines
    assert "# Git Revision: 2e8918da" in lines
    hdr = lines.index("# Vehicle-Id Component-Id Name Value Type")
    rows = data_lines(text)
    assert rows and all(lines.index(r) > hdr for r in rows)
    for r in rows:
        vid, comp, name, value, typ = r.split("\t")
        assert (vid, comp, typ) == ("1", "1", "9") and name.startswith("EKF2_PCOEF_")
        float(value)
    assert "vehicle id 1 assumed" in text


# ---------------------------------------------------------------------------------------------
# errors and the rest

def test_nothing_adopted_writes_nothing():
    res = build_firmware_params(coeffs({"wcf_fwd": -0.01}, adopted=()), AP47, "ardupilot")
    assert res.text == "" and not res.params
    assert "no physics term to compensate" in res.reason and "wcf_fwd" in res.reason
    assert firmware_params({}, AP47, "ardupilot") == ""


def test_wrong_family_and_target():
    with pytest.raises(UsageError, match="use --params ardupilot"):
        build_firmware_params(coeffs({"wcf_fwd": -0.1}), AP47, "px4")
    with pytest.raises(UsageError, match="use --params px4"):
        build_firmware_params({}, px4_info("1.13.2"), "ardupilot")
    with pytest.raises(UsageError):
        build_firmware_params({}, AP47, "inav")
    with pytest.raises(ValueError, match="unknown baro physics coefficient"):
        build_firmware_params({"wcf_forward": (0.1, (0, 0.2), True)}, AP47, "ardupilot")


def test_unknown_firmware_gets_the_newest_names_with_a_warning():
    res = build_firmware_params(coeffs({"wcf_fwd": -0.1}), "baroins-sim 1 copter", "ardupilot")
    assert "BARO1_WCF_FWD" in load_mission_planner(res.text)
    assert any("records no ArduPilot version" in w for w in res.warnings)
    res = build_firmware_params(coeffs({"wcf_fwd": -0.1}), None, "px4")
    assert "SENS_BARO_K_XP" in load_qgc(res.text)


def test_ground_effect_and_temperature_are_listed_not_written():
    c = coeffs({"wcf_fwd": -0.1, "ground_offset_m": -0.3, "ground_height_m": 0.4,
                "temp_coef_m_per_c": 0.02})
    res = build_firmware_params(c, AP47, "ardupilot")
    assert [p.name for p in res.params] == ["BARO1_WCF_ENABLE", "BARO1_WCF_FWD"]
    assert sum(("ground_" in x) or ("temp_coef" in x) for x in res.not_written) == 3


def test_out_of_range_values_warn():
    res = build_firmware_params(coeffs({"wcf_fwd": -0.7}), px4_info("1.14.0"), "px4")
    assert any("outside the firmware's documented range [-0.5, 0.5]" in w for w in res.warnings)


def test_parse_firmware():
    assert parse_firmware("APM:Copter V3.4.4-rc1 (65ffe9d7)").version == (3, 4, 4)
    assert parse_firmware("ArduCopter V3.3-dev (834f90e8)").version == (3, 3, 0)
    f = parse_firmware("ArduPlane V4.1.0beta3")
    assert (f.family, f.vehicle, f.version) == ("ardupilot", "plane", (4, 1, 0))
    assert parse_firmware("PX4 v1.11.2-dev (8583f1da)").git == "8583f1da"
    assert parse_firmware("4.1.0", autopilot="ardupilotmega").family == "ardupilot"
    assert parse_firmware("baroins-sim 1 copter").family is None


def test_physics_rows_and_json():
    doc = physics_json(coeffs({"thrust_pa": -118.0, "wcf_fwd": -0.05}, adopted=("thrust_pa",)))
    assert doc["thrust_pa"]["adopted"] and not doc["wcf_fwd"]["adopted"]
    assert doc["thrust_pa"]["ci95"] == pytest.approx([-129.801, -106.199])
    rows = physics_rows(json.loads(json.dumps(doc)))
    assert rows[0].startswith("baro physics") and "-118" in rows[2] and "yes" in rows[2]
    assert physics_rows({}) == []
    # an unbounded interval is null in the strict JSON fit --json writes, "inf" in the table
    wide = physics_json({"wcf_up": (0.1, (-math.inf, 0.4), False)})
    assert json.loads(json.dumps(wide, allow_nan=False))["wcf_up"]["ci95"] == [None, 0.4]
    assert "[?, 0.4]" in physics_rows(wide)[2]
    res = build_firmware_params({"wcf_up": (0.1, (0.05, math.inf), True)}, AP47, "ardupilot")
    json.dumps(res.to_dict(), allow_nan=False)


# ---------------------------------------------------------------------------------------------
# the CLI, with the fit's physics set by the test

def _synthetic_inputs(seed=0, duration_s=300.0):
    from baroins_cli.core.gauss_markov import GaussMarkov2, simulate

    rng = np.random.default_rng(seed)
    t = 100.0 + np.arange(0, duration_s, 0.05)
    h = 20.0 * np.clip((t - 160.0) / 30.0, 0, 1) + 2.0 * np.sin(2 * np.pi * t / 50.0)
    acc = np.gradient(np.gradient(h, 0.05), 0.05)
    f_down = -G - acc + 0.05 * rng.standard_normal(len(t))
    tb = t[::2]
    e = simulate(GaussMarkov2(1.0, 0.1, 0.3), len(tb), 0.1, rng)[:, 0]
    return AlignedInputs(t_s=t, f_down_mps2=f_down, t_baro_s=tb,
                         alt_baro_m=h[::2] + e + 0.3 * rng.standard_normal(len(tb)),
                         t_ref_s=t[::4], alt_ref_m=h[::4],
                         sources={"baro": "BARO[0]", "ref": "GPS", "imu": "IMU"})


@pytest.fixture(scope="module")
def base_run():
    from baroins_cli.pipeline.fit import fit

    return fit(_synthetic_inputs(), None, method="acf")


@pytest.fixture
def fake_fit(monkeypatch, base_run):
    """Patch pipeline.fit.fit to return the cached run with the given physics and firmware."""
    import baroins_cli.pipeline.fit as pf

    def setup(physics, firmware):
        run = copy.copy(base_run)
        run.warnings = list(base_run.warnings)
        run.physics = physics
        run.firmware = firmware
        monkeypatch.setattr(pf, "fit", lambda *a, **k: run)
    return setup


def _invoke(tmp_path, *args):
    log = tmp_path / "flight.bin"
    log.write_bytes(b"\0")
    return CliRunner().invoke(cli, ["fit", str(log), *args])


def test_cli_ardupilot_file_read_back(tmp_path, fake_fit):
    fake_fit(coeffs(TRUTH, adopted=set(TRUTH) - {"wcf_rgt"}), AP47)
    out = tmp_path / "baro.param"
    res = _invoke(tmp_path, "--method", "acf", "--params", "ardupilot", "-o", str(out))
    assert res.exit_code == 0, res.output
    params = load_mission_planner(out.read_text())
    assert params["BARO1_THST_SCALE"] == pytest.approx(-118.0)
    assert params["BARO1_WCF_UP"] == pytest.approx(0.09) and "BARO1_WCF_RGT" not in params
    assert "baro physics" in res.output and "firmware parameters" in res.output
    assert "wcf_rgt" in out.read_text()           # listed as not adopted
    assert not list(tmp_path.glob("*.toml"))      # -o is the parameter file, no config


def test_cli_px4_json(tmp_path, fake_fit):
    c = {k: TRUTH[k] for k in ("wcf_fwd", "wcf_bck")}
    fake_fit(coeffs(c), px4_info("1.12.3", sysid=3))
    out = tmp_path / "baro.params"
    res = _invoke(tmp_path, "--method", "acf", "--params", "px4", "-o", str(out), "--json")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["physics"]["wcf_fwd"]["value"] == pytest.approx(-0.12)
    fp = d["firmware_params"]
    assert fp["written"] and fp["file_format"] == "QGroundControl .params"
    assert fp["parameters"]["EKF2_PCOEF_XN"]["value"] == pytest.approx(-0.07)
    assert d["outputs"]["params"] == str(out)
    back = load_qgc(out.read_text(), vehicle_id=3)
    assert back["EKF2_PCOEF_XP"][0] == pytest.approx(-0.12)


def test_cli_no_physics_writes_no_file(tmp_path, fake_fit):
    fake_fit(None, AP47)
    out = tmp_path / "baro.param"
    out.write_text("mine\n")
    res = _invoke(tmp_path, "--method", "acf", "--params", "ardupilot", "-o", str(out))
    assert res.exit_code == 0
    assert "no parameter file written: the log determined no physics term" in res.stderr
    assert out.read_text() == "mine\n"
    assert "physics" not in json.loads(_invoke(tmp_path, "--method", "acf", "--json").stdout)


@pytest.mark.parametrize("firmware, target, code, text", [
    (AP47, "px4", 2, "use --params ardupilot"),
    (FirmwareInfo(firmware="ArduCopter V4.0.8 (93f39549)"), "ardupilot", 3, "from ArduPilot 4.1"),
])
def test_cli_errors_leave_the_file(tmp_path, fake_fit, firmware, target, code, text):
    fake_fit(coeffs({"wcf_fwd": -0.1}), firmware)
    out = tmp_path / "baro.param"
    out.write_text("mine\n")
    res = _invoke(tmp_path, "--method", "acf", "--params", target, "-o", str(out))
    assert res.exit_code == code, res.output
    err = [ln for ln in res.stderr.splitlines() if ln.startswith("Error:")]
    assert len(err) == 1 and text in err[0] and "Traceback" not in res.output
    assert out.read_text() == "mine\n"


def test_cli_params_needs_an_output(tmp_path):
    res = _invoke(tmp_path, "--params", "px4")
    assert res.exit_code == 2 and "--params needs -o FILE" in res.output


# ---------------------------------------------------------------------------------------------
# what the readers give on real logs (skips cleanly without the dev set)

def test_firmware_info_from_real_logs(real_logs):
    from baroins_cli.config import load_config
    from baroins_cli.pipeline.fit import _load

    cfg = load_config(None)
    path = real_logs / "bin" / "sitl_copter47dev_simtruth_climb9m_00000009.BIN"
    if not path.exists():
        pytest.skip(f"{path.name} not in this dev set")
    _, _, fw = _load(str(path), cfg, None, None)
    assert fw.firmware.startswith("ArduCopter V4.7.0-dev")
    assert fw.baro.instance == 0 and fw.baro.altitude_from_firmware and fw.sysid == 1
    assert "BARO1_WCF_ENABLE" in fw.params and "BARO1_THST_SCALE" not in fw.params
    assert 1.0 < fw.baro.rho_kgpm3 < 1.3
    # SITL's build has no thrust compensation: the one-line exit 3
    with pytest.raises(InputError, match="AP_BARO_THST_COMP_ENABLED"):
        build_firmware_params(coeffs({"thrust_pa": -100.0}), fw, "ardupilot")
    # a tlog: the vehicle's id and the autopilot from its heartbeat, the raw SCALED_PRESSURE
    path = real_logs / "tlog" / "damaged_ardusub410_crcbug_2023-04-18.tlog"
    if path.exists():
        _, _, fw = _load(str(path), cfg, None, None)
        assert (fw.firmware, fw.autopilot, fw.sysid) == ("ArduSub V4.1.0", "ardupilotmega", 1)
        assert fw.baro.origin == "SCALED_PRESSURE" and not fw.baro.altitude_from_firmware
        res = build_firmware_params(coeffs({"thrust_pa": -100.0, "wcf_fwd": -0.1}), fw,
                                    "ardupilot")
        assert [p.name for p in res.params] == ["BARO1_WCF_ENABLE", "BARO1_WCF_FWD"]
        assert any("not a Copter, Heli or Plane build" in x for x in res.not_written)
    # a ULog: PX4 v1.12.3 names, QGroundControl's header from the log
    path = real_logs / "realtruth" / "px4_mocap_square2.ulg"
    if path.exists():
        _, _, fw = _load(str(path), cfg, None, None)
        assert fw.firmware == "PX4 v1.12.3 (2e8918da)" and fw.vehicle == "quadrotor"
        text = firmware_params(coeffs({"wcf_fwd": -0.1}), fw, "px4")
        assert "# Version: 1.12.3" in text and "# Git Revision: 2e8918da" in text
        assert load_qgc(text)["EKF2_PCOEF_XP"][0] == pytest.approx(-0.1)
