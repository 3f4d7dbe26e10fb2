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
    t_truth_s, alt_truth_m, vz_truth_mps
        Simulator truth, or None (vz may be None alone).
    t_onboard_s, alt_onboard_m
        The vehicle's own estimate (EKF), or None.
    lat_deg
        Latitude for the gravity model.
    gaps
        Gaps found in the IMU and baro streams (longer than max_gap_s).
    sources
        kind -> origin string of the stream used, e.g. {"baro": "BARO[0]"}.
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
    t_truth_s: np.ndarray | None = None
    alt_truth_m: np.ndarray | None = None
    vz_truth_mps: np.ndarray | None = None
    t_onboard_s: np.ndarray | None = None
    alt_onboard_m: np.ndarray | None = None
    gaps: list[Gap] = field(default_factory=list)
    sources: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
