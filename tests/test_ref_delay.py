"""The reference's latency (a GPS fix is ~0.1-0.3 s old when logged) is identified by fuse's
self-calibration (``reference.ref_delay_s``), and a latency the log cannot tell from none is
not applied.  Simulated truth: ``SimParams.gps_delay_s``."""
from __future__ import annotations

import numpy as np
import pytest

from baroins_cli.pipeline.fuse import fuse
from baroins_cli.report.fuse_summary import repeat_share
from baroins_cli.sim.simulator import simulate


def _delay(dly, seed=0):
    res = simulate("copter", 300.0, seed=seed, gps_noise_m=0.1, gps_delay_s=dly)
    run = fuse(res.series)
    return run.summary["calibration"]["parameters"]["reference.ref_delay_s"], run


def test_latency_identified_and_interval_holds_it():
    e, run = _delay(0.2)
    assert e["source"] == "identified"
    lo, hi = e["ci95"]
    assert lo <= 0.2 <= hi and hi - lo < 0.1
    assert abs(e["value"] - 0.2) < 0.03
    sc = run.summary["scores"]["rms_m"]
    assert sc["fused"] < 0.5 * sc["baro"]


def test_no_latency_is_not_applied():
    e, _ = _delay(0.0)
    lo, hi = e["ci95"]
    assert lo <= 0.0 <= hi
    assert e["value"] == 0.0 and e["source"] == "default"


def test_the_latency_does_not_cost_accuracy():
    _, r0 = _delay(0.0, seed=1)
    _, r2 = _delay(0.2, seed=1)
    f0, f2 = r0.summary["scores"]["rms_m"]["fused"], r2.summary["scores"]["rms_m"]["fused"]
    assert f2 < 1.05 * f0


def test_repeat_share():
    assert repeat_share([1.0, 1.0, 2.0, 2.0, 2.0]) == pytest.approx(0.75)
    assert repeat_share([1.0, np.nan, 1.0, 3.0]) == pytest.approx(0.5)
    assert repeat_share([5.0]) == 0.0


def test_quantized_baro_named_and_scale_not_taken_for_inertial_fault(real_logs):
    """A 259 m SITL climb: baro quantized (79 % of samples repeat), 5 % scale error.  The NIS
    warning names the quantization; the 13 m the scale takes out of the baro is no 'fused
    leaves the baro' warning."""
    p = real_logs / "truth" / "sitl_copter408_longclimb259m_219s.bin"
    if not p.exists():
        pytest.skip("truth/ logs not present")
    run = fuse(p)
    w = run.summary["warnings"]
    assert not any("leaves the baro" in x for x in w), w
    nis = [x for x in w if x.startswith("mean NIS")]
    assert all("repeats its previous value on 79 %" in x for x in nis), nis
    assert run.summary["calibration"]["parameters"]["baro_error.scale"]["value"] == pytest.approx(1.05, abs=0.002)
