"""The compiled CSV formatter against Python's own formatting (a second implementation)."""
import io

import numpy as np
import pandas as pd

from baroins_cli.report.csvfast import SIG_DIGITS, format_csv, format_value, write_csv_table

SPECIAL = [0.0, -0.0, 1.0, -1.0, 1.02, 0.1, 1e-4, 9.99999e-5, 1e-5, 123456789012.0,
           1234567890123.0, 999999999999.5, 9.9999999999995, 0.000123456789012345,
           5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 1e22, 1e23, 1.5, 2.5,
           np.nan, np.inf, -np.inf]
TIMES = [0.0, -0.0, 1.0, 1.02, 0.02 * 37, 3600.000001, 1.7e9 + 0.123456, -1e-12, 12.5,
         0.9999999999, 4e-10, 2.0 ** 60, 1e17, np.nan]


def _lines(cols):
    return format_csv(cols).decode().splitlines()


def test_header_and_special_values_equal_python_formatting():
    n = max(len(SPECIAL), len(TIMES))
    t = np.resize(np.array(TIMES), n)
    v = np.resize(np.array(SPECIAL), n)
    lines = _lines({"time_s": t, "alt_m": v})
    assert lines[0] == "time_s,alt_m" and len(lines) == n + 1
    for i, line in enumerate(lines[1:]):
        assert line == f"{format_value(t[i], True)},{format_value(v[i])}", (t[i], v[i])
    assert lines[TIMES.index(np.nan) + 1].startswith(",")     # NaN: an empty cell
    assert format_value(np.inf) == "inf" and format_value(-np.inf) == "-inf"


def test_random_values_over_all_magnitudes():
    rng = np.random.default_rng(5)
    v = rng.normal(size=40000) * 10.0 ** rng.integers(-320, 300, 40000)
    t = np.sort(rng.uniform(0, 1e6, 40000))
    lines = _lines({"t_s": t, "x": v})[1:]
    got_t, got_v = zip(*(ln.split(",") for ln in lines))
    ref_v = [format_value(x) for x in v]
    ref_t = [format_value(x, True) for x in t]
    # correctly rounded, except when x*10^k lands within an ulp of a rounding tie (the
    # product is rounded before the mantissa is): then the 12th digit is one off, rarely
    diff = [i for i in range(len(v)) if got_v[i] != ref_v[i]]
    assert len(diff) <= 20                      # 5 here; about 3e-5 of random values
    for i in diff:
        assert abs(float(got_v[i]) - v[i]) <= 1e-11 * abs(v[i]) or abs(v[i]) < 1e-300
    dt = [i for i in range(len(t)) if got_t[i] != ref_t[i]]
    assert len(dt) <= 5
    for i in dt:
        assert abs(float(got_t[i]) - t[i]) <= 2e-9


def test_round_trip_precision_and_exact_log_clock():
    rng = np.random.default_rng(6)
    n = 5000
    t = np.cumsum(rng.integers(19000, 21000, n)) / 1e6        # TimeUS / 1e6, as the readers give
    cols = {"time_s": t, "alt_m": 400 + rng.normal(size=n) * 30,
            "P_m2": np.abs(rng.normal(size=n)) * 1e-9, "status": rng.integers(0, 7, n) * 1.0}
    back = pd.read_csv(io.BytesIO(format_csv(cols)))
    assert list(back.columns) == list(cols)
    np.testing.assert_array_equal(back.time_s.to_numpy(), t)          # the log's clock, exact
    for c in ("alt_m", "P_m2", "status"):
        np.testing.assert_allclose(back[c].to_numpy(), cols[c], rtol=0.5 * 10.0 ** (1 - SIG_DIGITS))


def test_write_csv_table_and_empty_table(tmp_path):
    p = tmp_path / "x.csv"
    write_csv_table({"time_s": np.array([1.0, 2.0]), "a": np.array([np.nan, 3.25])}, p)
    assert p.read_text() == "time_s,a\n1,\n2,3.25\n"
    write_csv_table({"time_s": np.zeros(0), "a": np.zeros(0)}, p)
    assert p.read_text() == "time_s,a\n"


def test_write_csv_tables_in_row_blocks_equals_one_piece(tmp_path, monkeypatch):
    # fuse writes its tables formatted in parallel row blocks: the same bytes as one piece,
    # text and UTC columns anywhere, NaN cells, a table too short to split, an empty one
    from baroins_cli.report import csvfast

    monkeypatch.setattr(csvfast, "SPLIT_ROWS", 10)
    rng = np.random.default_rng(3)
    n = 1001
    status = np.asarray(["ok", "rejected", "reanchored", "gap"], dtype=object)[rng.integers(0, 4, n)]
    v = rng.normal(size=n) * 10.0 ** rng.integers(-6, 9, n)
    v[::17] = np.nan
    wide = {"time_s": np.arange(n) * 0.02, "a": v, "status": status, "b": -v,
            "time_utc": np.datetime64("2026-01-01T00:00:00", "ms") + np.arange(n) * 20}
    narrow = {"time_s": np.arange(n) * 0.02, "k": v[::-1].copy()}
    short = {"time_s": np.arange(5.0), "s": status[:5]}
    empty = {"time_s": np.zeros(0), "s": np.array([], dtype=object)}
    tables = [(t, tmp_path / f"{i}.csv") for i, t in enumerate((wide, narrow, short, empty))]
    csvfast.write_csv_tables(tables)
    for cols, path in tables:
        assert path.read_bytes() == format_csv(cols)
