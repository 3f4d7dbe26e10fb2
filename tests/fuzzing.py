"""Seeded byte-level mutations for the readers' fuzz tests (a helper, not a test file)."""
import io

import numpy as np

from baroins_cli.errors import InputError


def mutate_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """One mutated copy: a truncation, or 1-19 flipped bits, inserted, deleted or junk-run bytes."""
    b = bytearray(data)
    op = int(rng.integers(5))
    if op == 0:
        return bytes(b[: int(rng.integers(len(b) + 1))])
    for _ in range(int(rng.integers(1, 20))):
        i = int(rng.integers(len(b)))
        if op == 1:
            b[i] ^= 1 << int(rng.integers(8))
        elif op == 2:
            b.insert(i, int(rng.integers(256)))
        elif op == 3:
            del b[i]
        else:
            b[i:i] = bytes(rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8))
    return bytes(b)


def mutated_reads(read, data: bytes, rng: np.random.Generator, n: int, mutate=mutate_bytes):
    """Read n mutated copies of data (``read``: a reader taking a binary file): yields
    (mutated bytes, the FlightSeries read or the InputError raised).  Any other exception
    propagates (the test fails); every stream of a series read has increasing times."""
    for _ in range(n):
        mutated = mutate(data, rng)
        try:
            fs = read(io.BytesIO(mutated))
        except InputError as e:
            yield mutated, e
            continue
        for s in fs.streams:
            assert np.all(np.diff(s.t_s) >= 0)
        yield mutated, fs


# ---------------------------------------------------------------------------- ULog structure
def ulog_messages(data: bytes):
    """[(type byte, payload)] of a ULog after its 16-byte header (stops at damage), and the
    header."""
    out, i = [], 16
    while i + 3 <= len(data):
        size = data[i] | (data[i + 1] << 8)
        if i + 3 + size > len(data):
            break
        out.append((data[i + 2], data[i + 3:i + 3 + size]))
        i += 3 + size
    return data[:16], out


def ulog_join(header: bytes, msgs) -> bytes:
    parts = [header]
    for typ, payload in msgs:
        payload = payload[:65535]
        parts.append(len(payload).to_bytes(2, "little") + bytes([typ]) + payload)
    return b"".join(parts)


ULOG_TYPES = (b"int8_t", b"uint8_t", b"int16_t", b"uint16_t", b"int32_t", b"uint32_t",
              b"int64_t", b"uint64_t", b"float", b"double", b"bool", b"char")
ULOG_STRUCT_OPS = ("rename_field", "change_type", "drop_topic", "cut_definition",
                   "rename_topic", "drop_subscription", "swap_fields")


def mutate_ulog_structure(data: bytes, rng: np.random.Generator, op: str | None = None) -> bytes:
    """One structural ULog mutation: a field renamed (``timestamp`` -> ``timestamq``), a
    field's type changed, a topic's definition or subscription dropped, a definition cut
    short, a topic renamed, two fields swapped."""
    header, msgs = ulog_messages(data)
    fmts = [k for k, (t, _) in enumerate(msgs) if t == ord("F")]
    subs = [k for k, (t, _) in enumerate(msgs) if t == ord("A")]
    op = op or ULOG_STRUCT_OPS[int(rng.integers(len(ULOG_STRUCT_OPS)))]
    if not fmts:
        return mutate_bytes(data, rng)
    k = fmts[int(rng.integers(len(fmts)))]
    t, p = msgs[k]
    name, _, body = p.partition(b":")
    fields = [f for f in body.split(b";") if f]
    if op == "rename_field" and fields:
        j = int(rng.integers(len(fields)))
        typ, _, fname = fields[j].rpartition(b" ")
        fname = fname[:-1] + bytes([fname[-1] ^ 1]) if fname else b"x"
        fields[j] = typ + b" " + fname
    elif op == "change_type" and fields:
        j = int(rng.integers(len(fields)))
        typ, _, fname = fields[j].rpartition(b" ")
        arr = b""
        if b"[" in typ:
            typ, br, rest = typ.partition(b"[")
            arr = br + rest
        others = [x for x in ULOG_TYPES if x != typ]
        new = others[int(rng.integers(len(others)))]
        fields[j] = new + arr + b" " + fname
    elif op == "drop_topic":
        msgs.pop(k)
        return ulog_join(header, msgs)
    elif op == "cut_definition":
        msgs[k] = (t, p[: int(rng.integers(1, max(2, len(p))))])
        return ulog_join(header, msgs)
    elif op == "rename_topic":
        name = name[:-1] + bytes([name[-1] ^ 2]) if name else b"x"
    elif op == "drop_subscription" and subs:
        msgs.pop(subs[int(rng.integers(len(subs)))])
        return ulog_join(header, msgs)
    elif op == "swap_fields" and len(fields) > 1:
        a, b = rng.choice(len(fields), 2, replace=False)
        fields[a], fields[b] = fields[b], fields[a]
    msgs[k] = (t, name + b":" + b";".join(fields) + b";")
    return ulog_join(header, msgs)


# ---------------------------------------------------------------------------- one fuzz run
#: the fuzz run's bounds for an exit-0 fuse (docs/benchmarks.md)
ALT_MIN_M, ALT_MAX_M = -500.0, 12000.0
BARO_SIGMAS, BARO_SECONDS = 5.0, 10.0


def mutant(data: bytes, fmt: str, seed, index: int) -> bytes:
    """The index-th seeded mutant of a log (a third of ULog mutants are structural)."""
    rng = np.random.default_rng([int(seed), index, {"dataflash": 1, "tlog": 2, "ulog": 3,
                                                     "csv": 4}[fmt]])
    if fmt == "ulog" and index % 3 == 1:
        return mutate_ulog_structure(data, rng)
    return mutate_bytes(data, rng)


def judge_fused(outdir) -> list[str]:
    """What is wrong with an exit-0 fuse's fused.csv: non-finite or impossible alt_fused_m
    (outside -500 .. 12000 m, or more than 5 sigma of the baro from the baro for > 10 s)."""
    import json
    from pathlib import Path

    import pandas as pd

    out = Path(outdir)
    bad = []
    df = pd.read_csv(out / "fused.csv")
    a = df["alt_fused_m"].to_numpy(float)
    b = df["alt_baro_m"].to_numpy(float)
    t = df["time_s"].to_numpy(float)
    if len(a) == 0:
        return ["fused.csv has no rows"]
    if not np.isfinite(a).all():
        bad.append(f"{int((~np.isfinite(a)).sum())} non-finite alt_fused_m")
    fa = a[np.isfinite(a)]
    if len(fa) and (fa.min() < ALT_MIN_M or fa.max() > ALT_MAX_M):
        bad.append(f"alt_fused_m {fa.min():.6g} .. {fa.max():.6g} outside "
                   f"{ALT_MIN_M:g} .. {ALT_MAX_M:g}")
    try:
        par = json.loads((out / "summary.json").read_text())["parameters"]["baro_error"]
        sig = float(np.sqrt(par["sigma2_m2"] + par["white_noise_std_m"] ** 2))
    except (OSError, KeyError, ValueError, TypeError):
        sig = float(np.sqrt(4.0 + 0.25))
    far = ~(np.abs(a - b) <= BARO_SIGMAS * sig)          # NaN baro rows are not "near"
    far &= np.isfinite(b)
    if far.any():
        # longest run of consecutive far rows, in seconds
        idx = np.flatnonzero(far)
        breaks = np.flatnonzero(np.diff(idx) > 1)
        starts = np.concatenate([[idx[0]], idx[breaks + 1]])
        ends = np.concatenate([idx[breaks], [idx[-1]]])
        longest = float(np.max(t[ends] - t[starts]))
        if longest > BARO_SECONDS:
            bad.append(f"alt_fused_m more than {BARO_SIGMAS:g} sigma ({BARO_SIGMAS * sig:.1f} m) "
                       f"from the baro for {longest:.1f} s")
    return bad


def run_cli(args) -> dict:
    """One in-process CLI run: exit code, output, and whether an exception escaped."""
    from click.testing import CliRunner

    from baroins_cli.cli import cli

    r = CliRunner().invoke(cli, [str(a) for a in args])
    tb = r.exception is not None and not isinstance(r.exception, SystemExit)
    text = r.output
    return {"exit": r.exit_code, "traceback": tb or "Traceback" in text,
            "exception": repr(r.exception)[:300] if tb else None,
            "errors": [ln for ln in text.splitlines() if ln.startswith("Error:")],
            "usable": "fuse: usable" in text}


def fuzz_one(data: bytes, fmt: str, seed, index: int, workdir) -> dict:
    """Run inspect and fuse --no-plots over one mutant; the verdict per the must-show list."""
    import shutil
    import time
    from pathlib import Path

    ext = {"dataflash": ".bin", "tlog": ".tlog", "ulog": ".ulg", "csv": ".csv"}[fmt]
    wd = Path(workdir)
    log = wd / f"m{index}{ext}"
    log.write_bytes(mutant(data, fmt, seed, index))
    out = wd / f"o{index}"
    res = {"fmt": fmt, "index": index, "problems": []}
    t0 = time.perf_counter()
    ins = run_cli(["inspect", log])
    t1 = time.perf_counter()
    fu = run_cli(["fuse", log, "-o", out, "--no-plots"])
    t2 = time.perf_counter()
    res.update(inspect_exit=ins["exit"], fuse_exit=fu["exit"], inspect_s=t1 - t0, fuse_s=t2 - t1)
    for name, r, ok in (("inspect", ins, (0, 3)), ("fuse", fu, (0, 3))):
        if r["traceback"]:
            res["problems"].append(f"{name}: traceback {r['exception']}")
        elif r["exit"] not in ok:
            res["problems"].append(f"{name}: exit {r['exit']}")
        elif r["exit"] != 0 and len(r["errors"]) != 1:
            res["problems"].append(f"{name}: {len(r['errors'])} Error: lines")
        elif any("reader could not use this damaged file" in e for e in r["errors"]):
            res.setdefault("reader_gaps", []).append(r["errors"][0][:200])
    if fu["exit"] == 0:
        try:
            res["problems"] += [f"fuse: {p}" for p in judge_fused(out)]
        except Exception as e:  # noqa: BLE001 - an unreadable fused.csv is a finding
            res["problems"].append(f"fuse: fused.csv unreadable ({type(e).__name__}: {e})")
    res["disagree"] = ins["usable"] and fu["exit"] == 3
    if res["disagree"]:
        res["fuse_error"] = fu["errors"][:1]
    shutil.rmtree(out, ignore_errors=True)
    log.unlink()
    return res


# ---------------------------------------------------------------------------- poisoned samples
#: one poisoned sample in one column of one stream, in every format (docs/robustness.md)
POISON_KINDS = ("imu", "attitude", "baro", "ref")     # truth is what the RMS is scored on
#: the sample logs' simulations, by format (sim/samples.py): the same flights as sample_logs/
POISON_SAMPLES = {"dataflash": "copter_short.bin", "tlog": "copter_mavlink.tlog",
                  "ulog": "copter_px4.ulg", "csv": "copter_canonical.csv"}
#: the must-show bound: an exit-0 fuse whose RMS against truth moved more than this is a fail
RMS_TOLERANCE = 0.05


def poison_sim(fmt: str):
    """The SimResult of the format's sample log (deterministic)."""
    from baroins_cli.sim.samples import SAMPLES
    from baroins_cli.sim.simulator import simulate

    kw = dict(SAMPLES[POISON_SAMPLES[fmt]])
    return simulate(kw.pop("profile"), **kw)


def poison_plan(sim, fmt: str, seed, index: int) -> dict:
    """The index-th seeded poisoning of ``sim``: which stream, column, sample and value."""
    rng = np.random.default_rng([int(seed), index, 23, {"dataflash": 1, "tlog": 2, "ulog": 3,
                                                         "csv": 4}[fmt]])
    kinds = [k for k in POISON_KINDS if sim.series.get(k) is not None]
    kind = kinds[int(rng.integers(len(kinds)))]
    s = sim.series.get(kind)
    cols = [c for c in s.columns if s.is_numeric(c) and s.data[c].dtype.kind == "f"]
    col = cols[int(rng.integers(len(cols)))]
    v = s.data[col].to_numpy(dtype=float)
    i = int(rng.integers(len(v)))
    fin = v[np.isfinite(v)]
    spread = float(np.subtract(*np.percentile(fin, [75, 25]))) if len(fin) else 1.0
    spread = max(spread, 1.0)
    x = float(v[i])
    if col == "t_s":
        choices = [("+0.5 s", x + 0.5), ("-0.5 s", x - 0.5), ("+100 s", x + 100.0),
                   ("-100 s", x - 100.0), ("x1000", x * 1000.0), ("1e12 s", 1e12),
                   ("zero", 0.0), ("next", float(v[min(i + 1, len(v) - 1)]) + 1e-6)]
    else:
        choices = [("zero", 0.0), ("negated", -x), ("x10", 10.0 * x), ("+3 IQR", x + 3 * spread),
                   ("+10 IQR", x + 10 * spread), ("-100 IQR", x - 100 * spread),
                   ("1e6", 1e6), ("-1e6", -1e6), ("1e30", 1e30), ("nan", float("nan")),
                   ("inf", float("inf")), ("-inf", float("-inf"))]
    label, value = choices[int(rng.integers(len(choices)))]
    return {"kind": kind, "col": col, "i": i, "n": len(v), "label": label, "value": value}


def poisoned(sim, plan):
    """A deep copy of sim with the plan's one sample changed."""
    import copy

    r = copy.deepcopy(sim)
    s = r.series.get(plan["kind"])
    df = s.data.copy()
    v = df[plan["col"]].to_numpy(dtype=float).copy()
    v[plan["i"]] = plan["value"]
    df[plan["col"]] = v
    s.data = df
    return r


def fused_rms(outdir) -> float | None:
    """summary.json's fused RMS against truth (None when there is none)."""
    import json
    from pathlib import Path

    sc = json.loads((Path(outdir) / "summary.json").read_text()).get("scores") or {}
    rms = (sc.get("rms_m") or {}).get("fused")
    return None if rms is None or sc.get("against") != "truth" else float(rms)


def write_sim_log(sim, fmt: str, path) -> bool:
    """Write sim as a log (and its truth CSV) at path; False when the writer cannot write
    the poisoned value (a NaN time in an integer clock, ...)."""
    import warnings

    from baroins_cli.sim.writers import write_sim

    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            write_sim(sim, path)
        return True
    except Exception:  # noqa: BLE001 - the writer's limits, not the reader's
        return False


def poison_one(sim, fmt: str, seed, index: int, workdir, clean_rms: float) -> dict:
    """inspect and fuse --no-plots over one poisoned log; the verdict (docs/robustness.md):
    no traceback, exit 0 or 3 with one Error: line, and an exit-0 fuse's RMS against truth
    within RMS_TOLERANCE of the clean log's (and judge_fused's bounds on alt_fused_m)."""
    import shutil
    import time
    from pathlib import Path

    ext = {"dataflash": ".bin", "tlog": ".tlog", "ulog": ".ulg", "csv": ".csv"}[fmt]
    wd = Path(workdir)
    plan = poison_plan(sim, fmt, seed, index)
    res = {"fmt": fmt, "index": index, "mode": "poison", "problems": [],
           "plan": {k: (v if not isinstance(v, float) or np.isfinite(v) else str(v))
                    for k, v in plan.items()}}
    log = wd / f"p{index}{ext}"
    if not write_sim_log(poisoned(sim, plan), fmt, log):
        res["unwritable"] = True
        return res
    out = wd / f"po{index}"
    t0 = time.perf_counter()
    ins = run_cli(["inspect", log])
    fu = run_cli(["fuse", log, "-o", out, "--no-plots"])
    res.update(inspect_exit=ins["exit"], fuse_exit=fu["exit"], fuse_s=time.perf_counter() - t0)
    for name, r in (("inspect", ins), ("fuse", fu)):
        if r["traceback"]:
            res["problems"].append(f"{name}: traceback {r['exception']}")
        elif r["exit"] not in (0, 3):
            res["problems"].append(f"{name}: exit {r['exit']}")
        elif r["exit"] != 0 and len(r["errors"]) != 1:
            res["problems"].append(f"{name}: {len(r['errors'])} Error: lines")
    if fu["exit"] == 3:
        res["refused"] = fu["errors"][:1]
    if fu["exit"] == 0:
        try:
            res["problems"] += [f"fuse: {p}" for p in judge_fused(out)]
            rms = fused_rms(out)
            res["rms_ratio"] = None if rms is None else rms / clean_rms
            if rms is None:
                res["problems"].append("fuse: no RMS against truth")
            elif abs(rms / clean_rms - 1.0) > RMS_TOLERANCE:
                res["problems"].append(f"fuse: RMS vs truth {rms:.4f} m, clean {clean_rms:.4f} m "
                                       f"({100 * (rms / clean_rms - 1):+.1f} %)")
        except Exception as e:  # noqa: BLE001 - an unreadable output is a finding
            res["problems"].append(f"fuse: outputs unreadable ({type(e).__name__}: {e})")
    shutil.rmtree(out, ignore_errors=True)
    for p in wd.glob(f"p{index}.*"):
        p.unlink()
    return res


def clean_poison_rms(sim, fmt: str, workdir) -> float:
    """The fused RMS against truth of the unpoisoned log, through the same path."""
    import shutil
    from pathlib import Path

    ext = {"dataflash": ".bin", "tlog": ".tlog", "ulog": ".ulg", "csv": ".csv"}[fmt]
    wd = Path(workdir)
    log = wd / f"clean{ext}"
    write_sim_log(sim, fmt, log)
    out = wd / f"clean-{fmt}"
    r = run_cli(["fuse", log, "-o", out, "--no-plots"])
    if r["exit"] != 0:
        raise RuntimeError(f"the clean {fmt} log does not fuse: {r['errors']}")
    rms = fused_rms(out)
    shutil.rmtree(out, ignore_errors=True)
    return rms
