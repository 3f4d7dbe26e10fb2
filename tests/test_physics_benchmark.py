"""The baro physics benchmark (benchmarks/physics.py), summarised: its recorded run meets the
goals, and one of its flights run again here gives the numbers it recorded (the record is
this code's, not a number typed in)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
RESULT = REPO / "benchmarks" / "results" / "physics.json"


def _record():
    if not RESULT.exists():
        pytest.fail(f"{RESULT} is missing: run python benchmarks/physics.py")
    return json.loads(RESULT.read_text())


def test_recorded_run():
    """Copter and plane with propwash and static-port error, 10 seeds each, no config: the
    filter and smoother within 1.15x / 1.25x of the same given the true coefficients (on every
    seed), and fit's 95 % intervals for the simulator's coefficients: every interval holds the
    truth on >= 18 of these 20 seeds (the goal).  On seeds 11-20 it is 17 of 20: the
    likelihood is a little overconfident on thrust_pa (docs/benchmarks.md)."""
    rec = _record()
    s, rows = rec["summary"], rec["rows"]
    assert len(rows) >= 20 and {r["profile"] for r in rows} == {"copter", "plane"}
    assert all(r["filter_ratio"] <= 1.15 and r["smoother_ratio"] <= 1.25 for r in rows)
    held = sum(all(c["holds"] for c in r["fit"].values()) for r in rows)
    assert held == s["seeds_all_held"] and held >= 18
    assert s["coverage"] >= 0.9 and s["n_intervals"] == 2 * len(rows)
    # every interval scored is a real interval round the truth or counted as a miss
    for r in rows:
        for k, c in r["fit"].items():
            assert r["truth"][k] != 0.0
            if c["holds"]:
                lo, hi = c["ci95"]
                assert lo <= r["truth"][k] <= hi
    # never worse than the baro
    assert all(r["smoother_m"] < r["baro_m"] and r["filter_m"] < r["baro_m"] for r in rows)


@pytest.mark.slow
def test_one_flight_reproduces_its_record():
    rec = _record()
    row = next(r for r in rec["rows"] if r["profile"] == "plane" and r["seed"] == 1)
    sys.path.insert(0, str(REPO / "benchmarks"))
    import physics

    got = physics.run_case("plane", 1)
    for k in ("filter_m", "smoother_m", "true_filter_m", "true_smoother_m", "baro_m"):
        assert got[k] == pytest.approx(row[k], rel=1e-6), k
    for k, c in row["fit"].items():
        assert got["fit"][k]["holds"] == c["holds"]
        if c["ci95"]:
            assert got["fit"][k]["ci95"] == pytest.approx(c["ci95"], rel=1e-6)
