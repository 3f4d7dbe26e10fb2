"""Regenerate the shipped ``sample_logs/`` deterministically (seeded).

    python -m baroins_cli.sim.samples [OUTDIR]        # default: <repo>/sample_logs

Each sample is also one ``baroins simulate`` command (:func:`command_line`), listed in
``sample_logs/README.md``; both paths give the same bytes.
"""
from __future__ import annotations

import sys
from pathlib import Path

#: name -> simulate() keyword arguments.  Sizes are kept under 2 MB per log.
SAMPLES: dict[str, dict] = {
    "copter_short.bin": dict(profile="copter", duration_s=100.0, seed=1, imu_rate_hz=200.0,
                             att_rate_hz=50.0, truth_rate_hz=25.0),
    "copter_mavlink.tlog": dict(profile="copter", duration_s=100.0, seed=2, imu_rate_hz=100.0,
                                att_rate_hz=25.0, truth_rate_hz=10.0),
    "copter_px4.ulg": dict(profile="copter", duration_s=100.0, seed=3, imu_rate_hz=100.0,
                           att_rate_hz=50.0, truth_rate_hz=10.0),
    "copter_canonical.csv": dict(profile="copter", duration_s=100.0, seed=4, imu_rate_hz=50.0,
                                 att_rate_hz=25.0, truth_rate_hz=10.0),
    "paper_short.bin": dict(profile="paper", duration_s=540.0, seed=5, imu_rate_hz=50.0,
                            att_rate_hz=5.0, truth_rate_hz=2.0),
}

_FLAGS = {"profile": "--profile", "duration_s": "--duration", "seed": "--seed",
          "imu_rate_hz": "--imu-rate", "att_rate_hz": "--att-rate", "baro_rate_hz": "--baro-rate",
          "gps_rate_hz": "--gps-rate", "truth_rate_hz": "--truth-rate"}


def command_line(name: str, outdir: str = "sample_logs") -> str:
    """The ``baroins simulate`` command that writes sample ``name`` (and its truth CSV)."""
    parts = ["baroins", "simulate", "-o", f"{outdir}/{name}"]
    for k, v in SAMPLES[name].items():
        parts += [_FLAGS[k], f"{v:g}" if isinstance(v, float) else str(v)]
    return " ".join(parts)


def generate(outdir=None, names=None) -> list[Path]:
    """Write the samples (and their truth CSVs) into ``outdir``; returns the paths."""
    from .simulator import simulate
    from .writers import write_sim

    outdir = Path(outdir) if outdir is not None else Path(__file__).resolve().parents[2] / "sample_logs"
    written = []
    for name in names or SAMPLES:
        kw = dict(SAMPLES[name])
        profile = kw.pop("profile")
        written += write_sim(simulate(profile, **kw), outdir / name)
    return written


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    paths = generate(argv[0] if argv else None)
    for p in paths:
        print(f"{p}  {p.stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
