"""CSV reader/writer: canonical wide form round trip, column mapping, errors, PX4-ECL long form,
and a seeded fuzz test (every mutated file reads or raises InputError, nothing else)."""
import io

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

from baroins_cli.errors import ConfigError, InputError
from baroins_cli.io import detect_format, read_log
from baroins_cli.io.common import ReadOptions, pressure_to_alt_m
from baroins_cli.io.csv import read_csv, write_csv
from baroins_cli.series import FlightSeries, Stream
from fuzzing import mutated_reads


def _series(rng, n_imu=50, n_baro=12, n_ref=5, dup=False):
    t_imu = np.cumsum(rng.uniform(0.001, 0.05, n_imu)) + 3.0
    if dup:
        t_imu[5] = t_imu[4]                      # a repeated time within one stream
    t_baro = np.sort(rng.choice(t_imu, n_baro, replace=False))   # shares rows with imu
    t_ref = np.sort(rng.uniform(t_imu[0], t_imu[-1], n_ref))
    fs = FlightSeries(format="csv", meta={"lat_deg": float(rng.uniform(-80, 80))})
    acc = rng.normal(0, 1, (n_imu, 3)) + [0, 0, -9.80665]
    fs.add(Stream("imu", 0, "x", pd.DataFrame({"t_s": t_imu, "acc_x_mps2": acc[:, 0],
                                               "acc_y_mps2": acc[:, 1], "acc_z_mps2": acc[:, 2]})))
    att = rng.uniform(-3, 3, (n_imu, 3))
    fs.add(Stream("attitude", 0, "x", pd.DataFrame({"t_s": t_imu, "roll_rad": att[:, 0],
                                                    "pitch_rad": att[:, 1], "yaw_rad": att[:, 2]})))
    p = rng.uniform(9e4, 1.01e5, n_baro)
    alt = rng.normal(100, 30, n_baro)
    alt[2] = np.nan                               # a sample with pressure but no altitude
    fs.add(Stream("baro", 0, "x", pd.DataFrame({"t_s": t_baro, "alt_m": alt, "pressure_pa": p,
                                                "temperature_c": rng.uniform(-20, 40, n_baro)})))
    fs.add(Stream("ref", 0, "x", pd.DataFrame({"t_s": t_ref, "alt_m": rng.normal(500, 50, n_ref),
                                               "vz_mps": rng.normal(0, 2, n_ref)})))
    tr = rng.normal(500, 50, n_ref)
    tr[1] = np.nan                                # an all-NaN truth sample survives as "nan"
    fs.add(Stream("truth", 0, "x", pd.DataFrame({"t_s": t_ref, "alt_m": tr})))
    fs.add(Stream("onboard", 0, "x", pd.DataFrame({"t_s": t_baro, "alt_m": alt + 1.0,
                                                   "vz_mps": rng.normal(0, 1, n_baro)})))
    return fs


def _assert_same(a: FlightSeries, b: FlightSeries):
    assert sorted(s.kind for s in a.streams) == sorted(s.kind for s in b.streams)
    for sa in a.streams:
        sb = b.get(sa.kind)
        assert list(sb.data.columns) == list(sa.data.columns), sa.kind
        # exact: floats are written as shortest round-trip text
        np.testing.assert_array_equal(sb.data.to_numpy(float), sa.data.to_numpy(float),
                                      err_msg=sa.kind)
    assert b.meta["lat_deg"] == a.meta["lat_deg"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_round_trip_exact(tmp_path, seed):
    fs = _series(np.random.default_rng(seed), dup=(seed == 1))
    path = tmp_path / "f.csv"
    write_csv(fs, path)
    assert detect_format(path) == "csv"
    back = read_log(path)
    _assert_same(fs, back)
    # rows: union of times (imu and baro share rows), one header
    text = path.read_text().splitlines()
    assert text[0].split(",")[0] == "time_s"
    n_rows = len(np.unique(np.concatenate([s.t_s for s in fs.streams]))) + (1 if seed == 1 else 0)
    assert len(text) - 1 == n_rows


def test_write_to_file_objects():
    fs = _series(np.random.default_rng(3))
    sio, bio = io.StringIO(), io.BytesIO()
    write_csv(fs, sio)
    write_csv(fs, bio)
    assert bio.getvalue().decode() == sio.getvalue()
    _assert_same(fs, read_csv(io.BytesIO(bio.getvalue())))


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1e6, allow_nan=False), finite, finite), min_size=1,
                max_size=30),
       st.lists(st.tuples(st.floats(0, 1e6, allow_nan=False), finite), min_size=0, max_size=10))
def test_round_trip_property(imu_rows, baro_rows):
    imu = np.array(sorted(imu_rows))
    fs = FlightSeries(format="csv", meta={"lat_deg": 12.5})
    fs.add(Stream("imu", 0, "h", pd.DataFrame({"t_s": imu[:, 0], "acc_x_mps2": imu[:, 1],
                                               "acc_y_mps2": imu[:, 2], "acc_z_mps2": imu[:, 1]})))
    if baro_rows:
        b = np.array(sorted(baro_rows))
        fs.add(Stream("baro", 0, "h", pd.DataFrame({"t_s": b[:, 0], "alt_m": b[:, 1]})))
    buf = io.BytesIO()
    write_csv(fs, buf)
    _assert_same(fs, read_csv(io.BytesIO(buf.getvalue())))


def test_column_mapping_time_scale_and_unknown_columns():
    text = ("t_us,az,hb,alt_gps,junk\n"
            "1000000,-9.8,10.0,,x\n"
            "1500000,-9.7,,500.0,y\n"
            "2000000,-9.9,11.0,501.0,z\n")
    opts = ReadOptions(csv_columns={"time_s": "t_us", "acc_down_mps2": "az",
                                    "baro_alt_m": "hb", "ref_alt_m": "alt_gps"},
                       csv_time_scale=1e-6)
    fs = read_csv(io.BytesIO(text.encode()), opts)
    np.testing.assert_allclose(fs.get("acc_down").t_s, [1.0, 1.5, 2.0])
    np.testing.assert_allclose(fs.get("baro").data["alt_m"], [10.0, 11.0])
    np.testing.assert_allclose(fs.get("baro").t_s, [1.0, 2.0])
    np.testing.assert_allclose(fs.get("ref").t_s, [1.5, 2.0])
    assert any("junk" in n for n in fs.meta["notes"])


def test_pressure_only_baro_gets_isa_altitude():
    p = np.array([101325.0, 101000.0, 100000.0, 95000.0])
    text = "time_s,pressure_pa\n" + "".join(f"{i},{float(v)!r}\n" for i, v in enumerate(p))
    fs = read_csv(io.BytesIO(text.encode()))
    b = fs.get("baro")
    np.testing.assert_allclose(b.data["alt_m"], pressure_to_alt_m(p), rtol=0, atol=1e-9)
    # closed form: ground pressure = median of the first samples = 100500 Pa; the height is the
    # ISA difference h(95000) - h(100500), h(p) = 288.15/0.0065 (1 - (p/101325)^0.190263)
    # = 471.44 m (hand-computed; 472.17 m if T0 were taken at the ground level: 1 % too much)
    assert b.data["alt_m"].iloc[-1] == pytest.approx(471.44, abs=0.01)


@pytest.mark.parametrize("text, words", [
    ("a,b\n1,2\n", "no time_s column"),
    ("time_s,baro_alt_m\n0,1\n2,3\n1,4\n", "line 4"),
    ("time_s,baro_alt_m\n0,1\n,3\n", "line 3"),
    ("time_s,baro_alt_m\n0,1\n1,abc\n", "non-numeric"),
    ("time_s,foo\n0,1\n", "no usable sensor columns"),
    ("", "empty"),
])
def test_errors(text, words):
    with pytest.raises(InputError, match=words):
        read_csv(io.BytesIO(text.encode()))


def test_bad_mapping_names_the_column():
    with pytest.raises(InputError, match="'tt'"):
        read_csv(io.BytesIO(b"time_s,baro_alt_m\n0,1\n"),
                 ReadOptions(csv_columns={"time_s": "tt"}))
    with pytest.raises(ConfigError, match="unknown canonical name 'baro_m'; did you mean 'baro_alt_m'"):
        read_csv(io.BytesIO(b"time_s,baro_alt_m\n0,1\n"),
                 ReadOptions(csv_columns={"baro_m": "baro_alt_m"}))


def _count_ecl_rows(path, kind):
    """Second implementation: count the rows of one type with the csv module."""
    import csv
    with open(path, newline="") as f:
        return sum(1 for row in csv.reader(f) if len(row) > 1 and row[1] == kind)


def test_ecl_replay_long_form(real_logs):
    path = real_logs / "csv" / "px4_ecl_replay_iris_gps.csv"
    assert detect_format(path) == "csv"
    fs = read_log(path)
    assert fs.meta["csv_form"] == "px4_ecl_replay"
    imu, baro, ref = fs.get("imu"), fs.get("baro"), fs.get("ref")
    assert len(imu) == _count_ecl_rows(path, "imu") == 7062
    assert len(baro) == _count_ecl_rows(path, "baro") == 6883
    assert len(ref) == _count_ecl_rows(path, "gps") == 169
    assert imu.rate_hz == pytest.approx(250, rel=1e-6)
    assert ref.rate_hz == pytest.approx(5, rel=1e-6)
    # on the ground at the start: FRD specific force about (0, 0, -9.8)
    acc = imu.data[["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"]].to_numpy()[:100]
    assert np.median(np.linalg.norm(acc, axis=1)) == pytest.approx(9.81, abs=0.2)
    assert np.median(acc[:, 2]) < -9.5
    assert 487.0 < baro.data["alt_m"].min() and baro.data["alt_m"].max() < 492.0
    # gps alt in mm -> m: first row 488103 mm
    assert ref.data["alt_m"].iloc[0] == pytest.approx(488.103)
    assert 488.0 < ref.data["alt_m"].min() < ref.data["alt_m"].max() < 492.0
    assert imu.t_s[0] == pytest.approx(0.004) and imu.t_s[-1] == pytest.approx(34.512)
    assert fs.damage.clean


def _mutate(data: bytes, rng) -> bytes:
    b = bytearray(data)
    op = rng.integers(5)
    if op == 0:
        return bytes(b[: rng.integers(len(b) + 1)])
    for _ in range(rng.integers(1, 6)):
        if not b:
            break
        i = int(rng.integers(len(b)))
        if op == 1:
            b[i] = int(rng.integers(256))
        elif op == 2:
            b.insert(i, int(rng.choice(list(b",\n-.e0123456789 nax\"\r"))))
        elif op == 3:
            del b[i]
        else:
            b[i:i] = bytes(rng.integers(0, 256, int(rng.integers(1, 8)), dtype=np.uint8))
    return bytes(b)


@pytest.mark.parametrize("form", ["wide", "ecl"])
def test_fuzz_mutated_csv_reads_or_input_error(form):
    rng = np.random.default_rng(42 if form == "wide" else 43)
    if form == "wide":
        buf = io.BytesIO()
        write_csv(_series(np.random.default_rng(0)), buf)
        seed_file = buf.getvalue()
    else:
        lines = [b"4000,mag,0.199,-0.08,0.425", b"4000,imu,-0.19,0.22,-9.91,-0.004,-0.007,0.009",
                 b"4000,baro,487.76007", b"200000,gps,488103.0,85456073.0,473977508.0,-0.01,0,0",
                 b"8000,airspeed,1.63,1.59", b"600000,landed,1.0"]
        seed_file = b"\n".join(lines * 8) + b"\n"
    got = [r for _, r in mutated_reads(read_csv, seed_file, rng, 300, mutate=_mutate)]
    n_err = sum(isinstance(r, InputError) for r in got)
    assert 0 < n_err < len(got)


def test_round_trip_without_pyarrow(monkeypatch):
    import baroins_cli.io.csv as mod
    fs = _series(np.random.default_rng(5), dup=True)
    buf_arrow = io.BytesIO()
    write_csv(fs, buf_arrow)
    monkeypatch.setattr(mod, "_USE_ARROW", False)             # the pandas fallback
    buf = io.BytesIO()
    write_csv(fs, buf)
    _assert_same(fs, read_csv(io.BytesIO(buf.getvalue())))
    _assert_same(fs, read_csv(io.BytesIO(buf_arrow.getvalue())))


@pytest.mark.parametrize("cut_text", ["22", "22.6", "22.66,-9.", "22.66,-9.8,48"])
def test_file_cut_mid_last_line(cut_text):
    head = "time_s,acc_down_mps2,baro_alt_m\n22.5,-9.8,487.1\n22.66,-9.8,487.2\n"
    fs = read_csv(io.BytesIO((head + cut_text).encode()))
    b = fs.get("baro")
    if cut_text.count(",") < 2:             # fewer fields than the header: a partial record
        assert len(b) == 2 and fs.damage.tail_bytes == len(cut_text)
    else:                                   # all fields there, value possibly cut: kept
        assert len(b) == 3 and b.data["alt_m"].iloc[-1] == 48.0
    with pytest.raises(InputError, match="line 3"):   # with a newline it is not a cut line
        read_csv(io.BytesIO((head.replace("22.66", "22.0") + "23,1,1\n").encode()))


def test_cut_time_that_goes_back_on_last_line_dropped():
    text = "time_s,baro_alt_m\n22.5,487.1\n22.66,487.2\n2,487.3"    # cut from "22.7,487.3"?
    fs = read_csv(io.BytesIO(text.encode()))
    assert len(fs.get("baro")) == 2 and fs.damage.tail_bytes == len("2,487.3")
