"""FlightSeries: what every reader returns and everything after the readers consumes.

A FlightSeries is a list of :class:`Stream` objects, each one sensor source (one instance of
one message/topic) as a pandas DataFrame in SI units on the log's own clock in seconds
(``t_s``: seconds since boot for DataFlash/tlog/ULog, the CSV's own ``time_s`` for CSV),
sorted by time.  Raw log field names never leave ``io/``.

Stream kinds and their columns (``t_s`` always first; optional columns may be absent):

=========== =========================================================================
kind        columns (units in names)
=========== =========================================================================
imu         acc_x_mps2, acc_y_mps2, acc_z_mps2 -- body FRD specific force (about
            -9.8 on z at rest); optional gyr_x_radps, gyr_y_radps, gyr_z_radps;
            acc_saturated (bool, set by io/screen.py: some axis at its range limit)
attitude    roll_rad, pitch_rad -- ZYX Euler, body to NED (any size: io/screen.py wraps
            them); optional yaw_rad (NaN where unknown: the vertical channel needs roll
            and pitch only), q_w, q_x, q_y, q_z (body to NED) when the log gives a
            quaternion
acc_down    acc_down_mps2 -- specific force along NED down (about -9.8 at rest)
ins         ins_alt_m (up), optional ins_vz_mps (up) -- external free-inertial INS
baro        alt_m (up; NaN where only pressure is known and no conversion possible),
            optional pressure_pa, temperature_c
ref         alt_m (up, AMSL or as logged) -- GPS/RTK reference; optional vz_mps (up),
            fix (int), n_sats
truth       alt_m (up), optional vz_mps (up) -- simulator truth (SIM/SIM2, PX4
            groundtruth, sim truth CSV)
onboard     alt_m (up), optional vz_mps (up) -- the vehicle's own estimate (EKF)
mocap       alt_m (up) -- motion capture or external vision height in its own frame (NED
            z negated); optional alt_std_m (its reported accuracy, m)
range       dist_m -- a downward rangefinder's distance along its axis; optional min_m,
            max_m (the sensor's valid range), quality (0..100, NaN unknown), orient
            (MAV_SENSOR_ORIENTATION, 25 = down)
thrust      thrust_norm -- normalised collective thrust or throttle, 0..1
airspeed    airspeed_mps -- air-relative speed along body x (an airspeed sensor);
            optional air_vy_mps, air_vz_mps (body y, z)
velocity    vn_mps, ve_mps, vd_mps -- ground velocity, NED (the vehicle's estimate or GPS)
wind        wn_mps, we_mps, optional wd_mps -- the wind estimate (air moving towards), NED
state       armed, landed -- 1.0 / 0.0 from that time on (NaN: not recorded by this source)
event       label (text) -- camera triggers and other log events, e.g. "CAM 12"
=========== =========================================================================

The ``ref`` stream of a GPS also carries ``lat_deg``, ``lon_deg`` (WGS-84 degrees) where the
log has them: the horizontal track of ``fuse --track``.

Vertical speed is always up-positive; readers convert NED ``VD``/``vz`` by negation.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

if TYPE_CHECKING:  # pandas is imported only when a DataFrame is first asked for
    import pandas as pd

KINDS = ("imu", "attitude", "acc_down", "ins", "baro", "ref", "truth", "onboard", "mocap",
         "range", "thrust", "airspeed", "velocity", "wind", "state", "event")

REQUIRED_COLUMNS = {
    "imu": ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2"),
    "attitude": ("roll_rad", "pitch_rad"),
    "acc_down": ("acc_down_mps2",),
    "ins": ("ins_alt_m",),
    "baro": ("alt_m",),
    "ref": ("alt_m",),
    "truth": ("alt_m",),
    "onboard": ("alt_m",),
    "mocap": ("alt_m",),
    "range": ("dist_m",),
    "thrust": ("thrust_norm",),
    "airspeed": ("airspeed_mps",),
    "velocity": ("vn_mps", "ve_mps", "vd_mps"),
    "wind": ("wn_mps", "we_mps"),
    "state": (),              # a state held for the whole log is a valid state
    "event": ("label",),
}


class Stream:
    """One sensor source.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    instance : int
        Instance number of this source in the log (0 for the first; BAR2 is baro 1).
    origin : str
        Where it came from in the log, for people: ``"BARO[0]"``, ``"SCALED_PRESSURE2"``,
        ``"vehicle_air_data[0]"``, ``"GPS.Alt"``.
    data : pandas.DataFrame or mapping of str to 1-D numpy array
        ``t_s`` (float64 seconds, non-decreasing) then the SI columns of the kind.  A mapping
        of equal-length numpy columns (in column order) is kept as is and turned into the
        DataFrame only when :attr:`data` is first read, so a reader need not import pandas;
        :attr:`t_s`, ``len()``, :attr:`rate_hz`, :meth:`column` and :meth:`has` work on the
        columns without building it.
    notes : list of str
        What the reader noticed about this source (stuck values, time jumps dropped...).
    """

    __slots__ = ("kind", "instance", "origin", "notes", "_frame", "_cols")

    def __init__(self, kind: str, instance: int, origin: str,
                 data: "pd.DataFrame | Mapping[str, np.ndarray]",
                 notes: list[str] | None = None) -> None:
        self.kind = kind
        self.instance = instance
        self.origin = origin
        self.notes = [] if notes is None else notes
        self.data = data

    @property
    def data(self) -> "pd.DataFrame":
        """The samples as a DataFrame (built from the columns on first access)."""
        if self._frame is None:
            import pandas as pd

            self._frame = pd.DataFrame(self._cols, copy=False)
            self._cols = None
        return self._frame

    @data.setter
    def data(self, value) -> None:
        if isinstance(value, Mapping):
            self._frame, self._cols = None, dict(value)
        else:
            self._frame, self._cols = value, None

    @property
    def columns(self) -> list[str]:
        """Column names in order (``t_s`` first), without building the DataFrame."""
        return list(self._cols) if self._frame is None else list(self._frame.columns)

    def is_numeric(self, name: str) -> bool:
        """True when column ``name`` holds numbers (float, int, unsigned)."""
        if self._frame is None:
            return np.asarray(self._cols[name]).dtype.kind in "fiu"
        return self._frame[name].dtype.kind in "fiu"

    def has(self, name: str) -> bool:
        """True when the stream has column ``name``."""
        return name in self._cols if self._frame is None else name in self._frame

    def text(self, name: str) -> np.ndarray:
        """Column ``name`` as a numpy array of str (an event's ``label``)."""
        if self._frame is None:
            return np.asarray(self._cols[name]).astype(str)
        return self._frame[name].to_numpy().astype(str)

    def column(self, name: str) -> np.ndarray:
        """Column ``name`` as a float numpy array (KeyError when absent)."""
        if self._frame is None:
            return np.asarray(self._cols[name], dtype=float)
        return self._frame[name].to_numpy(dtype=float)

    @property
    def t_s(self) -> np.ndarray:
        return self.column("t_s")

    def __len__(self) -> int:
        if self._frame is None:
            return len(next(iter(self._cols.values()))) if self._cols else 0
        return len(self._frame)

    def __repr__(self) -> str:
        return (f"Stream(kind={self.kind!r}, instance={self.instance!r}, origin={self.origin!r}, "
                f"n={len(self)}, notes={self.notes!r})")

    @property
    def rate_hz(self) -> float:
        """1 / median sample interval (NaN with fewer than 2 samples)."""
        t = self.t_s
        if len(t) < 2:
            return float("nan")
        dt = np.diff(t)
        dt = dt[dt > 0]
        return float(1.0 / np.median(dt)) if len(dt) else float("nan")


@dataclass
class Damage:
    """What a reader had to skip or reject.  All zeros and no notes: a clean read."""

    bytes_skipped: int = 0          # junk bytes between valid records
    records_bad: int = 0            # records failing CRC / framing (tlog BAD_DATA)
    records_rejected: int = 0       # records decoded but rejected (impossible values, time jumps)
    tail_bytes: int = 0             # a partial record at the end of the file
    notes: list[str] = field(default_factory=list)
    samples_repaired: int = 0       # kept, their values replaced from their neighbours
    data_end_s: float | None = None  # where the data stop, on the log clock (a file cut short)

    @property
    def clean(self) -> bool:
        return not (self.bytes_skipped or self.records_bad or self.records_rejected
                    or self.samples_repaired or self.notes)

    def summary(self) -> str:
        if self.clean and not self.tail_bytes:
            return "no damage"
        parts = [f"{n} {what}" for n, what in (
            (self.bytes_skipped, "junk bytes skipped"),
            (self.records_bad, "corrupt records skipped"),
            (self.records_rejected, "records rejected"),
            (self.samples_repaired, "samples repaired")) if n]
        if self.tail_bytes:
            stop = (f": the file is cut short, its data stop at {self.data_end_s:.1f} s"
                    if self.data_end_s is not None else "")
            parts.append(f"{self.tail_bytes}-byte partial record at end{stop}")
        parts.extend(self.notes)
        return "; ".join(parts)


@dataclass
class FlightSeries:
    """Everything a reader found in one log.

    ``meta`` keys (all optional): ``vehicle``, ``firmware``, ``lat_deg``, ``lon_deg``,
    ``sysid``, ``compid``, ``header_duration_s`` and anything else worth showing.
    ``primary`` maps kind -> instance chosen as primary (by the reader or by options).
    """

    format: str
    streams: list[Stream] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    damage: Damage = field(default_factory=Damage)
    primary: dict = field(default_factory=dict)
    path: str | None = None
    #: set once io.screen.screen_series has run over the streams (read_log and align call it)
    screened: bool = False

    def all(self, kind: str) -> list[Stream]:
        return [s for s in self.streams if s.kind == kind]

    def get(self, kind: str, instance: int | None = None) -> Stream | None:
        """The stream of ``kind``: the given instance, else the primary, else the first usable."""
        cands = self.all(kind)
        if not cands:
            return None
        if instance is None:
            instance = self.primary.get(kind)
        if instance is not None:
            for s in cands:
                if s.instance == instance:
                    return s
            return None
        return choose_primary(cands)

    def add(self, stream: Stream) -> None:
        self.streams.append(stream)

    def kinds(self) -> list[str]:
        return [k for k in KINDS if self.all(k)]


def _usable(s: Stream) -> bool:
    cols = REQUIRED_COLUMNS.get(s.kind, ())
    if len(s) < 2:
        return False
    for c in cols:
        if not s.has(c):
            return False
        v = s.column(c)
        fin = np.isfinite(v)
        if fin.sum() < 2:
            return False
        if np.nanmax(v) == np.nanmin(v) and len(v) > 10:   # stuck
            return False
    return True


def choose_primary(cands: Iterable[Stream]) -> Stream | None:
    """Pick a sensible primary: present, not stuck, plausible; lowest instance among equals.

    Preference: usable streams first, then most samples, then the lowest instance.
    """
    cands = list(cands)
    if len(cands) <= 1:
        return cands[0] if cands else None     # usable or not, the only one
    usable = [s for s in cands if _usable(s)]
    pool = usable or cands
    return sorted(pool, key=lambda s: (-len(s), s.instance))[0] if not usable else \
        sorted(pool, key=lambda s: (s.instance, -len(s)))[0]
