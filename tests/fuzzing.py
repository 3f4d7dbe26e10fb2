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
