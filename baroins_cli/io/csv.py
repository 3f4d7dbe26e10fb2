"""CSV reader and writer: the canonical wide form (docs/design.md), the PX4-ECL replay long form.

Canonical wide form
-------------------
One header row, one ``time_s`` column (seconds, any origin, non-decreasing), then the sensor
columns; a sensor's cells are empty on rows where it has no sample.  Columns (docs/design.md, then
the extensions this module also reads and writes):

================================= ============ =============================================
columns                           stream kind  notes
================================= ============ =============================================
acc_x_mps2, acc_y_mps2, acc_z_mps2 imu         body FRD specific force (z about -9.8 at rest)
gyr_x_radps, gyr_y_radps,          imu         extension: body rates, rad/s
gyr_z_radps
roll_rad, pitch_rad, yaw_rad       attitude    ZYX Euler, body to NED; yaw optional, angles of
                                               any size (io/screen.py wraps them)
q_w, q_x, q_y, q_z                 attitude    quaternion body to NED; alone, it gives the
                                               Euler angles
acc_down_mps2                      acc_down    specific force along NED down
ins_alt_m, ins_vz_mps              ins         external free-inertial INS (up)
baro_alt_m, pressure_pa,           baro        ``baro_alt_m`` or ``pressure_pa`` (then the
temperature_c                                  altitude is the ISA altitude above the first
                                               samples' pressure)
ref_alt_m, ref_vz_mps              ref         reference altitude; ``ref_vz_mps`` extension
truth_alt_m, truth_vz_mps          truth       extension: simulator truth (up)
onboard_alt_m, onboard_vz_mps      onboard     extension: the vehicle's own estimate (up)
camera_image                       event       extension: a camera trigger (its image number)
lat_deg                            meta        first finite value -> ``meta["lat_deg"]``
thrust_norm                        thrust      normalised thrust or throttle, 0..1
airspeed_mps, air_vy_mps,          airspeed    air-relative velocity along body x (y, z)
air_vz_mps
mocap_alt_m, mocap_alt_std_m       mocap       extension: motion-capture height (up), its std
range_m                            range       extension: a downward rangefinder's distance
armed, landed                      state       extension: 1 / 0 from that row on
================================= ============ =============================================

An empty cell is "no sample"; the text ``nan`` is a sample whose value is not a number (the
writer uses it only when every column of a sample is NaN, so that the sample survives a round
trip).  Other columns are ignored with a note in ``meta["notes"]``.
``ReadOptions.csv_columns`` maps canonical names to the file's names (``{"time_s": "t"}``);
``ReadOptions.csv_time_scale`` multiplies the time column (``1e-6`` for microseconds).

PX4-ECL replay long form
------------------------
No header; rows ``timestamp_us,type,values...`` of different lengths (PX4-ECL
``test/sensor_simulator``): ``imu`` ax,ay,az [m/s^2, FRD specific force], gx,gy,gz [rad/s];
``baro`` height [m]; ``gps`` alt [mm], lat, lon [1e-7 deg], vN, vE, vD [m/s]; ``mag``,
``airspeed``, ``landed`` (ignored).  Detected from the content.

The writer, :func:`write_csv`, writes one stream per kind (the primary) in the wide form with
shortest round-trip float text, so ``read_csv(write_csv(fs))`` gives the same numbers.
"""
from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..errors import ConfigError, InputError
from ..series import Damage, FlightSeries, Stream
from .common import ReadOptions, pressure_to_alt_m, quat_to_euler, read_all_bytes, source_name

#: kind -> [(csv column, stream column)], first entries are the required ones.
WIDE_COLUMNS: dict[str, list[tuple[str, str]]] = {
    "imu": [("acc_x_mps2", "acc_x_mps2"), ("acc_y_mps2", "acc_y_mps2"),
            ("acc_z_mps2", "acc_z_mps2"), ("gyr_x_radps", "gyr_x_radps"),
            ("gyr_y_radps", "gyr_y_radps"), ("gyr_z_radps", "gyr_z_radps")],
    "attitude": [("roll_rad", "roll_rad"), ("pitch_rad", "pitch_rad"), ("yaw_rad", "yaw_rad"),
                 ("q_w", "q_w"), ("q_x", "q_x"), ("q_y", "q_y"), ("q_z", "q_z")],
    "acc_down": [("acc_down_mps2", "acc_down_mps2")],
    "ins": [("ins_alt_m", "ins_alt_m"), ("ins_vz_mps", "ins_vz_mps")],
    "baro": [("baro_alt_m", "alt_m"), ("pressure_pa", "pressure_pa"),
             ("temperature_c", "temperature_c")],
    "ref": [("ref_alt_m", "alt_m"), ("ref_vz_mps", "vz_mps"),
            ("ref_alt_std_m", "alt_std_m")],     # optional: reported vertical accuracy, m
    "truth": [("truth_alt_m", "alt_m"), ("truth_vz_mps", "vz_mps")],
    "onboard": [("onboard_alt_m", "alt_m"), ("onboard_vz_mps", "vz_mps")],
    "thrust": [("thrust_norm", "thrust_norm")],
    "airspeed": [("airspeed_mps", "airspeed_mps"), ("air_vy_mps", "air_vy_mps"),
                 ("air_vz_mps", "air_vz_mps")],
    "mocap": [("mocap_alt_m", "alt_m"), ("mocap_alt_std_m", "alt_std_m")],
    "range": [("range_m", "dist_m")],
    "state": [("armed", "armed"), ("landed", "landed")],
    "event": [("camera_image", "image")],  # extension: a camera trigger, its image number
}
#: columns without which a group is not a usable stream of its kind
_GROUP_NEEDS = {
    "imu": ("acc_x_mps2", "acc_y_mps2", "acc_z_mps2"),
    "attitude": (),        # roll_rad and pitch_rad, or q_w..q_z; checked below
    "acc_down": ("acc_down_mps2",),
    "ins": ("ins_alt_m",),
    "baro": (),            # baro_alt_m or pressure_pa, checked below
    "ref": ("ref_alt_m",),
    "truth": ("truth_alt_m",),
    "onboard": ("onboard_alt_m",),
    "thrust": ("thrust_norm",),
    "airspeed": ("airspeed_mps",),
    "mocap": ("mocap_alt_m",),
    "range": ("range_m",),
    "state": (),            # armed or landed, either alone
    "event": ("camera_image",),
}
QUAT_COLUMNS = ("q_w", "q_x", "q_y", "q_z")
CANONICAL = ("time_s", "lat_deg") + tuple(c for cols in WIDE_COLUMNS.values() for c, _ in cols)
_USE_ARROW = True      # write with pyarrow's CSV writer when importable (tests switch it off)
ECL_TYPES = ("imu", "baro", "gps", "mag", "airspeed", "landed", "range", "flow", "vio")


# --------------------------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------------------------

def _wide_columns(fs: FlightSeries) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Canonical column name -> (float64 values, present mask) on the union of sample times.

    Rows are the union of every written stream's sample times, sorted; samples of different
    streams at the same time share a row; repeated times within one stream get rows of their
    own (the k-th repeat goes with the k-th repeat of the other streams).
    """
    picked = []
    for kind, table in WIDE_COLUMNS.items():
        s = fs.get(kind)
        if s is None or len(s) == 0:
            continue
        present = [(c, sc) for c, sc in table if sc in s.data]
        if present:
            picked.append((s, present))
    if not picked:
        return {"time_s": (np.zeros(0), np.zeros(0, dtype=bool))}
    ts, occs = [], []
    for s, _ in picked:
        t = s.data["t_s"].to_numpy(dtype=float)
        ts.append(t)
        # k-th repeat of a time within the stream (t is non-decreasing)
        occs.append(np.arange(len(t)) - np.searchsorted(t, t, side="left"))
    all_t = np.concatenate(ts)
    all_occ = np.concatenate(occs)
    order = np.lexsort((all_occ, all_t))
    st, so = all_t[order], all_occ[order]
    new_row = np.ones(len(st), dtype=bool)
    new_row[1:] = (st[1:] != st[:-1]) | (so[1:] != so[:-1])
    row_sorted = np.cumsum(new_row) - 1
    row = np.empty(len(st), dtype=np.int64)
    row[order] = row_sorted
    n_rows = int(row_sorted[-1]) + 1 if len(st) else 0
    out = {"time_s": (st[new_row], np.ones(n_rows, dtype=bool))}
    pos = 0
    for (s, present), t in zip(picked, ts):
        r = row[pos:pos + len(t)]
        pos += len(t)
        for c, sc in present:
            v = np.full(n_rows, np.nan)
            m = np.zeros(n_rows, dtype=bool)
            v[r] = s.data[sc].to_numpy(dtype=float)
            m[r] = True
            out[c] = (v, m)
        # a sample whose values are all NaN stays a sample ("nan" in its first column);
        # any other NaN of a sample is written as an empty cell
        vals = np.stack([out[c][0][r] for c, _ in present], axis=1)
        allnan = np.isnan(vals).all(axis=1)
        for j, (c, _) in enumerate(present):
            v, m = out[c]
            keep_nan = np.zeros(n_rows, dtype=bool)
            if j == 0:
                keep_nan[r[allnan]] = True
            m[r] = ~np.isnan(v[r]) | keep_nan[r]
    lat = fs.meta.get("lat_deg")
    if lat is not None and np.isfinite(float(lat)) and n_rows:
        v = np.full(n_rows, np.nan)
        m = np.zeros(n_rows, dtype=bool)
        v[0], m[0] = float(lat), True
        out["lat_deg"] = (v, m)
    return out


def wide_frame(fs: FlightSeries) -> pd.DataFrame:
    """The canonical wide table of a FlightSeries as a DataFrame (NaN where no sample).

    See :func:`write_csv` for which streams are written.
    """
    cols = _wide_columns(fs)
    return pd.DataFrame({c: np.where(m, v, np.nan) for c, (v, m) in cols.items()})


def _wide_text(cols: dict) -> bytes:
    names = list(cols)
    header = (",".join(names) + "\n").encode()
    pa = None
    if _USE_ARROW:
        try:
            import pyarrow as pa
            import pyarrow.csv as pacsv
        except ImportError:                                   # pragma: no cover
            pa = None
    if pa is not None:
        table = pa.table({c: pa.array(v, mask=~m) for c, (v, m) in cols.items()})
        sink = io.BytesIO()
        # arrow writes doubles as the shortest text that round-trips, nulls as ""
        # and NaN as "nan"; written without its (quoted) header
        pacsv.write_csv(table, sink, pacsv.WriteOptions(include_header=False,
                                                         quoting_style="none"))
        return header + sink.getvalue()
    data = {}
    for c, (v, m) in cols.items():
        col = pd.Series(np.where(m, v, np.nan))
        nan_kept = m & np.isnan(v)
        if nan_kept.any():
            col = col.astype(object)
            col[nan_kept] = "nan"
        data[c] = col
    return pd.DataFrame(data).to_csv(index=False, na_rep="", lineterminator="\n").encode()


def write_csv(fs: FlightSeries, dest) -> None:
    """Write ``fs`` as the canonical wide CSV (see the module docstring).

    Parameters
    ----------
    fs : FlightSeries
        What to write; for each kind the primary stream (``fs.get(kind)``) is written, other
        instances and columns outside :data:`WIDE_COLUMNS` are not.  ``meta["lat_deg"]``
        goes in the first row of ``lat_deg``.
    dest : str, os.PathLike or file object
        A path (written atomically: temporary name, then rename) or an open text or binary
        file object.

    Floats are written as the shortest text that reads back to the same double (pyarrow's
    CSV writer when available -- about 10x faster than pandas -- else pandas' repr).
    """
    data = _wide_text(_wide_columns(fs))
    if isinstance(dest, (str, os.PathLike)):
        from .atomic import write_bytes
        write_bytes(dest, data)
    elif isinstance(dest, (io.RawIOBase, io.BufferedIOBase)) or "b" in getattr(dest, "mode", ""):
        dest.write(data)
    else:
        dest.write(data.decode("utf-8"))


# --------------------------------------------------------------------------------------------
# reader
# --------------------------------------------------------------------------------------------

def _first_line(data: bytes) -> str:
    end = data.find(b"\n")
    line = data[: end if end >= 0 else min(len(data), 4096)]
    return line.decode("utf-8", errors="replace").strip().lstrip("\ufeff")


def _is_ecl_long(first: str) -> bool:
    parts = [p.strip() for p in first.split(",")]
    if len(parts) < 2 or parts[1] not in ECL_TYPES:
        return False
    return re.fullmatch(r"[0-9]+(\.[0-9]*)?", parts[0]) is not None


def read_csv(source, options: ReadOptions | None = None) -> FlightSeries:
    """Read a CSV log (canonical wide form, or the PX4-ECL replay long form) into a FlightSeries.

    Parameters
    ----------
    source : str, os.PathLike or binary file object
    options : ReadOptions, optional
        ``csv_columns`` (canonical name -> the file's column name), ``csv_time_scale``
        (multiplies the time column to give seconds), ``kinds`` (streams wanted).

    Raises
    ------
    InputError
        No header / no time column, a non-numeric cell, a time that is missing or goes
        backwards (the message gives the line), or nothing usable in the file.
    """
    options = options or ReadOptions()
    name = source_name(source)
    data = read_all_bytes(source)
    if not data.strip():
        raise InputError(f"{name} is empty; give a CSV with a header row and a time_s column")
    first = _first_line(data)
    if _is_ecl_long(first):
        return _read_ecl_long(data, name, options)
    return _read_wide(data, name, options)


def _numeric(col: pd.Series, colname: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(values float64, present bool) of one column read as text/float with '' -> NaN."""
    present = col.notna().to_numpy()
    if col.dtype.kind in "fiu":
        return col.to_numpy(dtype=float), present
    s = col.astype(str).str.strip()
    present = present & (s != "").to_numpy()
    vals = pd.to_numeric(s.where(present, None), errors="coerce").to_numpy(dtype=float)
    bad = present & ~np.isfinite(vals) & ~s.str.lower().isin(["nan", "inf", "-inf", "+inf"]).to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{name}: column {colname!r} has a non-numeric value {s.iloc[i]!r} on "
                         f"line {i + 2}; fix the cell or leave it empty")
    return vals, present


def _cut_partial_tail(data: bytes) -> tuple[bytes, int]:
    """Drop a last line that is cut short (no newline at the end and fewer fields than the
    header): a file truncated mid-record.  Returns (data, number of bytes dropped)."""
    stripped = data.rstrip(b" \t")
    if not stripped or stripped.endswith((b"\n", b"\r")):
        return data, 0
    cut = stripped.rfind(b"\n")
    if cut < 0:
        return data, 0
    header_end = data.find(b"\n")
    n_header = data[:header_end].count(b",")
    last = stripped[cut + 1:]
    if cut > header_end and last.count(b",") < n_header:
        return data[:cut + 1], len(data) - cut - 1
    return data, 0


#: a forward time step longer than this splits the log; the longest piece is kept
TIME_JUMP_S = 3600.0
#: a median time step beyond this (seconds) is not a sensor log's: the unit is wrong
MAX_MEDIAN_STEP_S = 2.0
#: more rows than this share with a bad stamp: the file is unsorted (an error), not damaged
MAX_BAD_STAMP_SHARE = 0.01
#: fewest rows for which the time unit is judged
MIN_ROWS_UNIT_CHECK = 50


def _check_clock(t: np.ndarray, scale: float, tcol: str, name: str) -> None:
    """InputError when the time column, times csv.time_scale, is not a clock in seconds: it
    overflows, or (MIN_ROWS_UNIT_CHECK rows or more) its median step exceeds
    MAX_MEDIAN_STEP_S (no sensor log steps that slowly; milliseconds and microseconds do)."""
    if not np.isfinite(t).all():
        raise InputError(f"{name}: time column {tcol!r} times [csv] time_scale = {scale:g} "
                         f"overflows; set [csv] time_scale so that time_s is in seconds "
                         f"(1e-6 for microseconds, 1e-3 for milliseconds)")
    if len(t) < MIN_ROWS_UNIT_CHECK:      # a few rows: no clock to judge (and no flight)
        return
    d = np.diff(t)
    pos = d[d > 0]
    if len(pos) == 0:
        return
    med = float(np.median(pos))
    if med > MAX_MEDIAN_STEP_S:
        unit, fix = ("microseconds", 1e-6) if med >= 1000.0 else ("milliseconds", 1e-3)
        now = f" (now {scale:g})" if scale != 1.0 else ""
        raise InputError(f"{name}: time column {tcol!r} steps by a median {med:.6g} per row: "
                         f"this looks like {unit}, not seconds; set [csv] time_scale = "
                         f"{fix:g}{now} so that time_s is in seconds")


#: a clock that implies a faster sample rate or vertical speed than this is not seconds
MAX_RATE_HZ = 100_000.0
MAX_VZ_MPS = 300.0


def _suggest_scale(scale: float, factor: float) -> str:
    """The time_scale that slows the clock by ``factor`` (> 1), as a power of 1000 times
    the current one: the units a clock is written in (s, ms, us, ns)."""
    k = max(1, int(np.ceil(np.log10(factor) / 3.0 - 1e-9)))
    return f"{scale * 1000.0 ** k:g}"


def _check_rates(t: np.ndarray, fs: FlightSeries, scale: float, tcol: str, name: str) -> None:
    """InputError (exit 3) when the clock in seconds implies an impossible sensor: rows more
    than MAX_RATE_HZ apart (median step), or a baro (else reference) altitude that changes
    faster than MAX_VZ_MPS between its lowest and highest point (5-sample medians, so that
    one bad sample cannot decide it).  A ``[csv] time_scale`` of 0.001 on a clock in seconds
    squeezes a 120 s flight into 0.12 s: 200 kHz, thousands of m/s."""
    if len(t) < MIN_ROWS_UNIT_CHECK:
        return
    d = np.diff(t)
    pos = d[d > 0]
    why = factor = None
    if len(pos):
        rate = 1.0 / float(np.median(pos))
        if rate > MAX_RATE_HZ:
            why, factor = f"samples at {rate:.3g} Hz (more than {MAX_RATE_HZ:g} Hz)", rate / 1e3
    if why is None:
        for kind in ("baro", "ref"):
            st = fs.get(kind)
            if st is None or len(st) < 10 or not st.has("alt_m"):
                continue
            ts, h = st.t_s, st.column("alt_m")
            ok = np.isfinite(ts) & np.isfinite(h)
            ts, h = ts[ok], h[ok]
            if len(h) < 10:
                continue
            hm = np.median(np.lib.stride_tricks.sliding_window_view(h, 5), axis=1)
            tm = ts[2:-2]
            i, j = int(np.argmin(hm)), int(np.argmax(hm))
            if tm[i] == tm[j]:
                continue
            v = abs(hm[j] - hm[i]) / abs(tm[j] - tm[i])
            if v > MAX_VZ_MPS:
                why = (f"a {kind} altitude change of {abs(hm[j] - hm[i]):.3g} m in "
                       f"{abs(tm[j] - tm[i]):.3g} s ({v:.3g} m/s, more than {MAX_VZ_MPS:g} m/s)")
                factor = v / 10.0
            break
    if why is None:
        return
    now = f" (now {scale:g})" if scale != 1.0 else ""
    raise InputError(f"{name}: time column {tcol!r} in seconds implies {why}: not a flight's "
                     f"clock; set [csv] time_scale = {_suggest_scale(scale, factor)}{now} so "
                     f"that time_s is in seconds")


def _longest_piece(t: np.ndarray) -> np.ndarray | None:
    """Mask of the longest run of rows without a forward jump > TIME_JUMP_S (None: no jump,
    or fewer than MIN_ROWS_UNIT_CHECK rows: no flight to split)."""
    if len(t) < MIN_ROWS_UNIT_CHECK:
        return None
    cut = np.flatnonzero(np.diff(t) > TIME_JUMP_S)
    if len(cut) == 0:
        return None
    bounds = np.concatenate([[0], cut + 1, [len(t)]])
    k = int(np.argmax(np.diff(bounds)))
    keep = np.zeros(len(t), bool)
    keep[bounds[k]:bounds[k + 1]] = True
    return keep


def _read_wide(data: bytes, name: str, options: ReadOptions) -> FlightSeries:
    """The canonical wide form (the module's docstring): parse, map the columns, read and
    check the clock, then one stream per kind whose columns are there."""
    damage = Damage()
    data, tail = _cut_partial_tail(data)
    if tail:
        damage.tail_bytes = tail
    no_final_newline = not data.rstrip(b" \t").endswith((b"\n", b"\r"))
    raw = _parse_wide(data, name)
    mapping = _column_mapping(raw.columns, name, options)
    notes = []
    unknown = [c for c in raw.columns if c not in set(mapping.values())]
    if unknown:
        notes.append(f"ignored {len(unknown)} unknown column(s): {', '.join(unknown[:10])}"
                     + (" ..." if len(unknown) > 10 else ""))
    tcol = mapping["time_s"]
    rows = _Rows(raw, _time_s(raw[tcol], tcol, name, float(options.csv_time_scale)))
    rows = _check_time_order(rows, tcol, data, no_final_newline, damage, name)
    rows = _keep_longest_piece(rows, damage)
    raw, t = rows.raw, rows.t_s
    cols = {canon: _numeric(raw[filecol], filecol, name)
            for canon, filecol in mapping.items() if canon != "time_s"}

    fs = FlightSeries(format="csv", damage=damage)
    if damage.tail_bytes:
        notes.append(f"last line cut short ({damage.tail_bytes} bytes, no newline): dropped")
    if "lat_deg" in cols:
        v, p = cols["lat_deg"]
        fin = v[p & np.isfinite(v)]
        if len(fin):
            fs.meta["lat_deg"] = float(fin[0])
    for kind, table in WIDE_COLUMNS.items():
        if options.wants(kind):
            stream = _wide_stream(kind, table, cols, t, notes)
            if stream is not None and kind == "event":      # labelled as a DataFlash CAM
                from .common import event_stream
                event_stream(fs, 0, "camera_image", stream.t_s, "CAM", stream.column("image"))
            elif stream is not None:
                fs.add(stream)
    _check_rates(t, fs, float(options.csv_time_scale), tcol, name)
    if not fs.streams:
        raise InputError(f"{name} has no usable sensor columns (columns: "
                         f"{', '.join(raw.columns[:20])}); give time_s with baro_alt_m or pressure_pa "
                         f"and acc_x_mps2, acc_y_mps2, acc_z_mps2 with roll_rad, pitch_rad "
                         f"(or q_w, q_x, q_y, q_z; or acc_down_mps2) -- the CSV section of the README -- or map "
                         f"yours with [csv] columns")
    fs.meta["notes"] = notes
    fs.meta["csv_form"] = "wide"
    return fs


def _parse_wide(data: bytes, name: str) -> pd.DataFrame:
    """The file's table, every cell as read (empty cells NaN), column names stripped;
    InputError when pandas cannot parse it."""
    try:
        raw = pd.read_csv(io.BytesIO(data), keep_default_na=False, na_values=[""],
                          skipinitialspace=True, encoding="utf-8-sig", engine="c",
                          low_memory=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"{name} is not a readable CSV ({msg}); give one header row and "
                         f"comma-separated numeric columns") from None
    raw.columns = [str(c).strip() for c in raw.columns]
    return raw


def _column_mapping(columns, name: str, options: ReadOptions) -> dict[str, str]:
    """Canonical name -> file column: ``options.csv_columns`` first (ConfigError for an unknown
    canonical name, InputError for a column the file lacks), then the file's columns that are
    canonical names themselves; InputError without a time column."""
    mapping = {}
    for canon, filecol in (options.csv_columns or {}).items():
        if canon not in CANONICAL:
            import difflib

            near = difflib.get_close_matches(str(canon), CANONICAL, n=1, cutoff=0.0)
            raise ConfigError(f"config key csv.columns maps unknown canonical name {canon!r}; did "
                              f"you mean {near[0]!r}? (valid names: {', '.join(CANONICAL)})")
        if filecol not in columns:
            raise InputError(f"csv.columns maps {canon!r} to column {filecol!r}, which {name} "
                             f"does not have (columns: {', '.join(columns[:20])})")
        mapping[canon] = filecol
    used_file_cols = set(mapping.values())
    for c in columns:
        if c in CANONICAL and c not in mapping and c not in used_file_cols:
            mapping[c] = c
    if "time_s" not in mapping:
        raise InputError(f"{name} has no time_s column (columns: {', '.join(columns[:20])}); "
                         f"name the time column time_s or map it with [csv] columns = "
                         f"{{time_s = \"...\"}} and set csv.time_scale for its unit")
    return mapping


def _time_s(col: pd.Series, tcol: str, name: str, scale: float) -> np.ndarray:
    """The time column in seconds (times ``scale``, csv.time_scale); InputError for a row
    without a finite time or a column that is not a clock in seconds."""
    t, tpresent = _numeric(col, tcol, name)
    if not tpresent.all() or not np.isfinite(t).all():
        i = int(np.flatnonzero(~(tpresent & np.isfinite(t)))[0])
        raise InputError(f"{name}: time column {tcol!r} is empty or not finite on line {i + 2}; "
                         f"every row needs a time")
    with np.errstate(over="ignore", invalid="ignore"):
        t = t * scale
    _check_clock(t, scale, tcol, name)
    return t


@dataclass(frozen=True)
class _Rows:
    """The rows kept so far: the file's table and its time column, s."""

    raw: pd.DataFrame
    t_s: np.ndarray


def _check_time_order(rows: _Rows, tcol: str, data: bytes, no_final_newline: bool,
                      damage: Damage, name: str) -> _Rows:
    """InputError where time goes backwards, except on a last line without a newline (a value
    cut short): that line is dropped and counted in ``damage`` (in place)."""
    raw, t = rows.raw, rows.t_s
    back = np.flatnonzero(np.diff(t) < 0)
    if no_final_newline and len(back) and back[-1] == len(t) - 2 and len(t) > 2:
        # the last line, without a newline, goes back in time: a value cut short
        damage.tail_bytes = len(data) - data.rstrip(b" \t").rfind(b"\n") - 1
        raw = raw.iloc[:-1]
        t = t[:-1]
        back = back[:-1]
    if len(back) and len(t) >= MIN_ROWS_UNIT_CHECK:
        # one bad stamp costs its row, not the file (io/clock.py: out of order with both
        # neighbours, or far from them); what is left must be in order, and a file whose
        # rows are out of order in many places is unsorted, not damaged (a few rows: no
        # neighbours to judge by)
        from .clock import time_spikes

        bad = time_spikes(t)
        if bad.any() and bad.sum() <= max(1, MAX_BAD_STAMP_SHARE * len(t)):
            lines = ", ".join(str(int(raw.index[i]) + 2) for i in np.flatnonzero(bad)[:5])
            damage.records_rejected += int(bad.sum())
            damage.notes.append(f"{int(bad.sum())} row(s) whose time_s is out of order with or "
                                f"far from its neighbours dropped (line {lines}"
                                f"{' ...' if bad.sum() > 5 else ''})")
            keep = np.flatnonzero(~bad)
            raw, t = raw.iloc[keep], t[keep]
            back = np.flatnonzero(np.diff(t) < 0)
    if len(back):
        i = int(back[0]) + 1
        raise InputError(f"{name}: time goes backwards on line {int(raw.index[i]) + 2} "
                         f"({t[i]:.6g} s after "
                         f"{t[i - 1]:.6g} s); time_s must be non-decreasing: sort the rows "
                         f"by time")
    return _Rows(raw, t)


def _keep_longest_piece(rows: _Rows, damage: Damage) -> _Rows:
    """The longest piece between forward time jumps > TIME_JUMP_S; the rows outside it are
    counted in ``damage`` (in place)."""
    t = rows.t_s
    keep = _longest_piece(t)
    if keep is None:
        return rows
    n_drop = int((~keep).sum())
    damage.records_rejected += n_drop
    damage.notes.append(f"time jumps by more than {TIME_JUMP_S:g} s: kept the longest "
                        f"piece ({t[keep][0]:.6g} .. {t[keep][-1]:.6g} s), {n_drop} rows "
                        f"outside it dropped")
    return _Rows(rows.raw.iloc[np.flatnonzero(keep)], t[keep])


def _wide_stream(kind: str, table: list, cols: dict, t: np.ndarray, notes: list) -> Stream | None:
    """The stream of ``kind`` from the file's columns of it (``table``: WIDE_COLUMNS[kind]) on
    the rows where any of them has a sample, or None (no columns, or not enough: a note is
    added to ``notes``, or no sample)."""
    have = [(c, sc) for c, sc in table if c in cols]
    if not have:
        return None
    needs = _GROUP_NEEDS[kind]
    names = {c for c, _ in have}
    quat_only = False
    if kind == "baro":
        if "baro_alt_m" not in names and "pressure_pa" not in names:
            notes.append("temperature_c without baro_alt_m or pressure_pa: no baro stream")
            return None
    elif kind == "attitude":
        # roll and pitch, or the quaternion (yaw optional: the vertical channel needs no yaw)
        quat_only = not {"roll_rad", "pitch_rad"} <= names
        if quat_only and not set(QUAT_COLUMNS) <= names:
            missing = [n for n in ("roll_rad", "pitch_rad") if n not in names]
            notes.append(f"attitude columns incomplete (missing {', '.join(missing)}, and no "
                         f"q_w, q_x, q_y, q_z): ignored")
            return None
    elif not all(n in names for n in needs):
        missing = [n for n in needs if n not in names]
        notes.append(f"{kind} columns incomplete (missing {', '.join(missing)}): ignored")
        return None
    present = np.zeros(len(t), dtype=bool)
    for c, _ in have:
        present |= cols[c][1]
    if not present.any():
        return None
    d = {"t_s": t[present]}
    for c, sc in have:
        d[sc] = cols[c][0][present]
    origin = "CSV " + ",".join(c for c, _ in have)
    snotes = []
    if kind == "baro" and "alt_m" not in d:
        d["alt_m"] = pressure_to_alt_m(d["pressure_pa"])
        snotes.append("alt_m is the ISA altitude of pressure_pa above the first samples")
    if quat_only:
        d["roll_rad"], d["pitch_rad"], d["yaw_rad"] = quat_to_euler(*(d[c] for c in QUAT_COLUMNS))
        snotes.append("roll_rad, pitch_rad, yaw_rad from the quaternion q_w, q_x, q_y, q_z")
    df = pd.DataFrame(d)
    first_cols = ["t_s"] + [sc for _, sc in table if sc in df]
    return Stream(kind=kind, instance=0, origin=origin, data=df[first_cols], notes=snotes)


def _read_ecl_long(data: bytes, name: str, options: ReadOptions) -> FlightSeries:
    """PX4-ECL sensor-replay CSV: ``timestamp_us,type,values...`` rows of varying length."""
    try:
        raw = pd.read_csv(io.BytesIO(data), header=None, names=range(10), engine="c",
                          skipinitialspace=True, on_bad_lines="skip", low_memory=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"{name} looks like a PX4-ECL replay CSV but cannot be parsed ({msg})") \
            from None
    fs = FlightSeries(format="csv", damage=Damage())
    notes = []
    ts = pd.to_numeric(raw[0], errors="coerce").to_numpy(dtype=float)
    typ = raw[1].astype(str).str.strip()
    good = np.isfinite(ts) & typ.isin(ECL_TYPES).to_numpy()
    nbad = int((~good).sum())
    if nbad:
        fs.damage.records_bad += nbad
        fs.damage.notes.append(f"{nbad} unreadable ECL replay row(s) skipped")
    vals = raw.loc[:, 2:].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    t_s = ts * 1e-6

    def rows(kind: str, nval: int):
        m = good & (typ == kind).to_numpy()
        v = vals[m, :nval]
        t = t_s[m]
        ok = np.isfinite(v).all(axis=1)
        bad = int((~ok).sum())
        if bad:
            fs.damage.records_rejected += bad
            fs.damage.notes.append(f"{bad} {kind} row(s) with missing values rejected")
        t, v = t[ok], v[ok]
        # out-of-order samples per stream are dropped (the file is sorted by time)
        keep = np.ones(len(t), dtype=bool)
        if len(t) > 1:
            runmax = np.maximum.accumulate(t)
            keep[1:] = t[1:] >= runmax[:-1]
        nb = int((~keep).sum())
        if nb:
            fs.damage.records_rejected += nb
            fs.damage.notes.append(f"{nb} {kind} row(s) out of time order rejected")
        return t[keep], v[keep]

    if options.wants("imu"):
        t, v = rows("imu", 6)
        if len(t):
            fs.add(Stream("imu", 0, "ECL imu", pd.DataFrame({
                "t_s": t, "acc_x_mps2": v[:, 0], "acc_y_mps2": v[:, 1], "acc_z_mps2": v[:, 2],
                "gyr_x_radps": v[:, 3], "gyr_y_radps": v[:, 4], "gyr_z_radps": v[:, 5]})))
    if options.wants("baro"):
        t, v = rows("baro", 1)
        if len(t):
            fs.add(Stream("baro", 0, "ECL baro", pd.DataFrame({"t_s": t, "alt_m": v[:, 0]})))
    t, v = rows("gps", 6)
    if len(t):
        if options.wants("ref"):
            fs.add(Stream("ref", 0, "ECL gps", pd.DataFrame({
                "t_s": t, "alt_m": v[:, 0] * 1e-3, "vz_mps": -v[:, 5]})))
        lat = v[:, 1] * 1e-7
        lon = v[:, 2] * 1e-7
        fs.meta["lat_deg"] = float(np.median(lat))
        fs.meta["lon_deg"] = float(np.median(lon))
        notes.append(f"gps lat/lon taken in the PX4-ECL loader's order (alt, lat, lon): "
                     f"lat {fs.meta['lat_deg']:.4f}, lon {fs.meta['lon_deg']:.4f}; if these look "
                     f"swapped (PX4 SITL's default origin is 47.3977 N 8.5456 E) the gravity "
                     f"model's latitude is wrong: give the latitude in the config")
    if not fs.streams:
        raise InputError(f"{name}: PX4-ECL replay CSV without imu, baro or gps rows")
    fs.meta["notes"] = notes
    fs.meta["csv_form"] = "px4_ecl_replay"
    return fs
