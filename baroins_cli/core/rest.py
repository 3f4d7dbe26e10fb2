"""Rest detection: the stretches of a log in which the vehicle does not move.

At rest the inertial channel is known exactly (no motion), whatever the IMU reads, so the filter
holds the INS there and adds a zero-velocity update (estimate/engine.py): the baro's own drift on
the ground before and after a flight becomes observable, and a board on a bench holds still.

An IMU cannot tell rest from uniform motion (a steady climb reads like rest), nor, in a
simulator without vibration, a hover from the ground; so the IMU's stillness is only a
candidate, confirmed by ground contact (the log's landed / disarmed state, or, where the log
records no state, a level near the log's first or last baro level) and by a baro that does not
move beyond its own noise.  Two rests in the same pose on either side of a short logging gap
are one: the vehicle has not moved across it (a baro step there is the baro's, re-zeroed).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: a window of the IMU is still when every accelerometer axis varies less than this (m/s^2) ...
STILL_ACC_STD_MPS2 = 0.15
#: ... and every gyro axis less than this (rad/s; where the log has a gyro)
STILL_GYRO_STD_RADPS = 0.02
#: over windows of this length (s), centred on each sample
STILL_WINDOW_S = 2.0
#: rest lasts at least this long (s): shorter quiet stretches are left to the INS
MIN_REST_S = 3.0
#: the baro's speed over a rest stretch must stay below this (m/s)
MAX_REST_BARO_SPEED_MPS = 0.1
#: a logging gap at most this long between two rests in the same pose is bridged (s) ...
MAX_REST_GAP_S = 10.0
#: ... and as much IMU motion between them (a nudge, a touch) as this (s)
MAX_REST_BUMP_S = 5.0
#: same pose: the mean body specific force on either side agrees to this on every axis (m/s^2)
POSE_TOL_MPS2 = 0.05
#: the pose is the mean specific force over this long at a stretch's ends (s)
POSE_WINDOW_S = 2.0


@dataclass(frozen=True)
class QuietStretch:
    """A stretch of still IMU data: its times and the mean body specific force (FRD, m/s^2)
    over its first and last POSE_WINDOW_S."""

    t0_s: float
    t1_s: float
    acc_first_mps2: tuple
    acc_last_mps2: tuple


def _moving_std(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Std of x over the samples within +-window_s/2 of each sample (irregular times)."""
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    lo = np.searchsorted(t, t - 0.5 * window_s, side="left")
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    n = np.maximum(hi - lo, 1)
    m = (c1[hi] - c1[lo]) / n
    v = (c2[hi] - c2[lo]) / n - m * m
    out = np.sqrt(np.maximum(v, 0.0))
    out[hi - lo < 3] = np.inf
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges of the True runs of mask."""
    if not len(mask):
        return []
    d = np.diff(np.r_[0, np.asarray(mask, np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def quiet_stretches(t_s, acc_mps2, gyro_radps=None, max_gap_s: float = 1.0,
                    window_s: float = STILL_WINDOW_S) -> list[QuietStretch]:
    """The stretches of at least MIN_REST_S in which the IMU is still (every axis' moving std
    under the thresholds), split at sampling gaps longer than max_gap_s.  acc_mps2,
    gyro_radps: (n, 3) body axes on t_s."""
    t = np.asarray(t_s, float)
    if len(t) < 3:
        return []
    q = np.ones(len(t), bool)
    acc = np.asarray(acc_mps2, float)
    for x, thr in ((acc, STILL_ACC_STD_MPS2), (gyro_radps, STILL_GYRO_STD_RADPS)):
        if x is None:
            continue
        x = np.asarray(x, float)
        for i in range(x.shape[1]):
            xi = x[:, i]
            ok = np.isfinite(xi)
            if not ok.all():
                xi = np.interp(t, t[ok], xi[ok]) if ok.sum() >= 2 else np.zeros(len(t))
            q &= _moving_std(t, xi - np.mean(xi), window_s) < thr
    q[1:] &= np.diff(t) <= max_gap_s        # a sample after a gap starts a new stretch
    out = []
    for a, b in _runs(q):
        if t[b - 1] - t[a] < MIN_REST_S:
            continue
        first = (t >= t[a]) & (t <= t[a] + POSE_WINDOW_S)
        last = (t >= t[b - 1] - POSE_WINDOW_S) & (t <= t[b - 1])
        out.append(QuietStretch(float(t[a]), float(t[b - 1]),
                                tuple(np.nanmean(acc[first], axis=0).tolist()),
                                tuple(np.nanmean(acc[last], axis=0).tolist())))
    return out


@dataclass(frozen=True)
class RestPlan:
    """still: int8 per epoch, 1 where the interval ending at the epoch is at rest; bridged:
    the epochs k whose interval from k - 1 crosses a logging gap that the run continues
    across (rest in the same pose on both sides)."""

    still: np.ndarray
    bridged: tuple = ()

    @property
    def n_still(self) -> int:
        return int(np.count_nonzero(self.still))


def rest_plan(tau, z, stretches, white_std_m: float, ground=None) -> RestPlan:
    """Which epochs are at rest (see the module doc).

    tau, z : epoch times and baro altitudes; stretches : quiet_stretches of the IMU; ground :
    bool per epoch, True where the log's state says the vehicle is on the ground (landed, or
    disarmed in a log that records arming), or None.  The state is positive evidence only: a
    stretch counts when the state says ground over all of it, or else when its baro level is
    within 1 m + 5 white noise std of the log's first or last baro level (a board on a bench
    may report itself armed).  A stretch whose baro moves faster than
    MAX_REST_BARO_SPEED_MPS (least-squares slope) is not at rest."""
    tau = np.asarray(tau, float)
    z = np.asarray(z, float)
    m = len(tau)
    still = np.zeros(m, np.int8)
    if m < 3 or not stretches:
        return RestPlan(still)
    tol = 1.0 + 5.0 * white_std_m
    n0 = min(m, 20)
    levels = (float(np.median(z[:n0])), float(np.median(z[-n0:])))
    rests = []
    for s in stretches:
        a = int(np.searchsorted(tau, s.t0_s, side="left"))
        b = int(np.searchsorted(tau, s.t1_s, side="right"))
        if b - a < 3:
            continue
        sel = slice(a, b)
        on_ground = ground is not None and bool(np.asarray(ground, bool)[sel].all())
        tt = tau[sel] - tau[sel].mean()
        zz = z[sel]
        slope = float(tt @ (zz - zz.mean()) / max(float(tt @ tt), 1e-12))
        if abs(slope) > MAX_REST_BARO_SPEED_MPS:
            continue
        if not on_ground and min(abs(float(np.median(zz)) - lv) for lv in levels) > tol:
            continue
        still[a + 1:b] = 1          # the intervals inside the stretch
        rests.append((s, a, b))
    bridged = []
    for (s1, a1, b1), (s2, a2, b2) in zip(rests, rests[1:]):
        gap = s2.t0_s - s1.t1_s
        same = np.all(np.abs(np.subtract(s1.acc_last_mps2, s2.acc_first_mps2)) < POSE_TOL_MPS2)
        between = tau[b1 - 1:a2 + 1]      # from the end of one rest to the start of the next
        logging_gap = len(between) > 1 and float(np.max(np.diff(between))) > 1.0
        limit = MAX_REST_GAP_S if logging_gap else MAX_REST_BUMP_S
        if 0.0 < gap <= limit and same:
            still[b1:a2 + 1] = 1    # the vehicle has not moved in between
            if logging_gap:       # the epochs across it: the run continues from b1-1 .. a2
                k = b1 + int(np.argmax(np.diff(between)))
                bridged.append(k)
    return RestPlan(still, tuple(bridged))
