"""Reproducers of hostile logs (docs/formats.md) from a short seeded simulation (a helper, not a
test file): one impossible sample in each format, a RAW_IMU tlog whose zacc sticks at the
int16 limit, CSV clock faults."""
from __future__ import annotations

import copy
import struct

import numpy as np

MG = 9.80665e-3


def short_sim(seed: int = 7):
    """An 80 s copter flight (IMU 100 Hz, baro 20 Hz) with known truth."""
    from baroins_cli.sim.simulator import simulate

    return simulate("copter", duration_s=80, seed=seed, imu_rate_hz=100, att_rate_hz=25,
                    truth_rate_hz=10)


def with_value(result, kind: str, col: str, idx, value):
    """A deep copy of the SimResult with ``series[kind][col][idx] = value``."""
    r = copy.deepcopy(result)
    s = r.series.get(kind)
    df = s.data.copy()
    v = df[col].to_numpy(dtype=float).copy()
    v[idx] = value
    df[col] = v
    s.data = df
    return r


def log_bytes(result, fmt: str) -> bytes:
    """``bin`` / ``tlog`` / ``ulg`` / ``csv`` bytes of a SimResult."""
    if fmt == "csv":
        import io

        from baroins_cli.io.csv import write_csv

        buf = io.BytesIO()
        write_csv(result.series, buf)
        return buf.getvalue()
    from baroins_cli.sim.writers import log_bytes as lb

    return lb(result, fmt)


def tlog_records(data: bytes):
    """(timestamp bytes, packet bytes) of each record of a clean tlog."""
    i = 0
    while i + 10 <= len(data):
        stx = data[i + 8]
        ln = data[i + 9]
        if stx == 0xFD:
            size = 12 + ln + (13 if data[i + 10] & 1 else 0)
        else:
            size = 8 + ln
        yield data[i:i + 8], data[i + 8:i + 8 + size]
        i += 8 + size


def tlog_raw_imu(result, stuck_every: int | None = None, stuck_value: int = 32767) -> bytes:
    """The SimResult's tlog with each HIGHRES_IMU replaced by a RAW_IMU in mg / mrad/s;
    with ``stuck_every`` every n-th RAW_IMU has zacc = ``stuck_value`` (the int16 limit)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    src = log_bytes(result, "tlog")
    dec = mavlink.MAVLink(None)
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    k = 0
    for ts, pkt in tlog_records(src):
        msg = dec.decode(bytearray(pkt))
        if msg.get_type() == "HIGHRES_IMU":
            z = int(round(msg.zacc / MG))
            if stuck_every and k % stuck_every == stuck_every - 1:
                z = stuck_value
            m = mavlink.MAVLink_raw_imu_message(
                msg.time_usec, int(round(msg.xacc / MG)), int(round(msg.yacc / MG)), z,
                int(round(msg.xgyro * 1e3)), int(round(msg.ygyro * 1e3)),
                int(round(msg.zgyro * 1e3)), 0, 0, 0)
            k += 1
            pkt = m.pack(enc)
            enc.seq = (enc.seq + 1) % 256
        out.append(ts + pkt)
    return b"".join(out)


def tlog_ts(t_s: float) -> bytes:
    return struct.pack(">Q", int(t_s * 1e6))


def csv_with_time(data: bytes, fn) -> bytes:
    """A canonical CSV's bytes with its time_s column replaced by fn(time_s array)."""
    lines = data.decode().splitlines()
    head = lines[0].split(",")
    j = head.index("time_s")
    rows = [ln.split(",") for ln in lines[1:]]
    t = np.array([float(r[j]) for r in rows])
    t2 = fn(t)
    for r, v in zip(rows, t2):
        r[j] = repr(float(v))
    return ("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n").encode()


def with_column(result, kind: str, col: str, fn):
    """A deep copy of the SimResult with ``series[kind][col] = fn(that column)`` (``fn``
    returning None drops the column)."""
    r = copy.deepcopy(result)
    s = r.series.get(kind)
    df = s.data.copy()
    v = fn(df[col].to_numpy(dtype=float).copy())
    if v is None:
        df = df.drop(columns=[col])
    else:
        df[col] = v
    s.data = df
    return r


def tlog_map(data: bytes, fn) -> bytes:
    """A clean tlog's records through ``fn(index, message)``: the message (changed or not)
    to write again, re-packed with its own sequence number and a valid CRC, or None to
    write the record's bytes unchanged."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    dec = mavlink.MAVLink(None)
    out = []
    for k, (ts, pkt) in enumerate(tlog_records(data)):
        msg = dec.decode(bytearray(pkt))
        new = fn(k, msg)
        if new is not None:
            enc = mavlink.MAVLink(None, srcSystem=msg.get_srcSystem(),
                                  srcComponent=msg.get_srcComponent())
            enc.seq = msg.get_seq()
            pkt = new.pack(enc)
        out.append(ts + pkt)
    return b"".join(out)


def read_bytes(data: bytes, ext: str):
    """read_log of a log's bytes (named ``x.<ext>``)."""
    import io

    from baroins_cli.io import read_log

    b = io.BytesIO(data)
    b.name = f"x.{ext}"
    return read_log(b)


def one_error(r, code: int, *words) -> str:
    """The CliRunner result's one ``Error:`` line, after checking the exit code, that it is
    the only one, that there is no traceback and that it holds every one of ``words``."""
    assert r.exit_code == code, r.output
    errs = [ln for ln in r.output.splitlines() if ln.startswith("Error:")]
    assert len(errs) == 1 and "Traceback" not in r.output, r.output
    for w in words:
        assert w in errs[0], errs[0]
    return errs[0]
