"""No function of the package (or of tools/) is over MAX_LINES lines or takes over MAX_POSITIONAL
positional arguments, outside generated code (docs/architecture.md): measured on the source with ``ast``
(a function's lines run from its ``def`` to its last statement, its docstring included, its
decorators not: a click command's options are declarations; ``self`` / ``cls`` of a method not counted; keyword-only and ``*args`` /
``**kwargs`` are not positional).

``PENDING`` lists the functions over a limit in modules that other branches were editing when
the limits were set (the readers' robustness, the report, the simulator, the references: align,
inspect, io, report, sim, batch): each is to be split once those branches are merged.  The list can only shrink: a function that is fixed, or
gone, must leave it (the test says so), and any other function over a limit fails.
"""
from __future__ import annotations

import ast
from pathlib import Path

import baroins_cli

ROOT = Path(baroins_cli.__file__).resolve().parents[1]
MAX_LINES = 80
MAX_POSITIONAL = 10
#: generated modules (their generator is measured instead)
GENERATED = {"baroins_cli/core/_kf_unrolled.py"}
#: (path, function) -> why it is allowed for now
PENDING = {
    ("baroins_cli/report/csvfast.py", "_format_table"): "the report: 135 lines, 13 args",
    ("baroins_cli/report/plots_fuse.py", "altitude_figure"): "the report",
    ("baroins_cli/report/html.py", "report_html"): "the report",
    ("baroins_cli/align.py", "align"): "the references, the readers",
    ("baroins_cli/inspect.py", "describe"): "the readers, the references",
    ("baroins_cli/io/dfscan.py", "_scan"): "the readers: a numba kernel",
    ("baroins_cli/batch/runner.py", "_run_locked"): "the readers' robustness: locks, scheduler",
    ("baroins_cli/sim/writers/tlog.py", "tlog_bytes"): "the simulator",
    ("baroins_cli/sim/trajectory.py", "copter_profile"): "the simulator",
    ("baroins_cli/sim/trajectory.py", "plane_profile"): "the simulator: 14 args",
    ("baroins_cli/sim/trajectory.py", "copter_legs_profile"): "the simulator: 12 args",
    ("baroins_cli/sim/trajectory.py", "quadplane_profile"): "the simulator: 11 args",
    ("baroins_cli/sim/writers/ulog.py", "ulog_bytes"): "the simulator",
    ("baroins_cli/report/firmware_params.py", "_ardupilot"): "the firmware parameter files",
    ("baroins_cli/report/firmware_params.py", "_px4"): "the firmware parameter files",
    # brought by main's merge (f087808): the helper "hygiene" splits them on its branch
    ("baroins_cli/commands/simulate.py", "command"): "hygiene: 11 positional",
    ("baroins_cli/io/screen.py", "screen_stream"): "hygiene: 85 lines",
    ("baroins_cli/report/interactive.py", "_line"): "hygiene: 12 positional",
    ("baroins_cli/report/interactive.py", "_segment_panels"): "hygiene: 141 lines",
    ("baroins_cli/sim/writers/dataflash.py", "dataflash_bytes"): "hygiene: 81 lines",
}


def measure(source: str) -> list[tuple[str, int, int, int]]:
    """(qualified name, first line, lines, positional arguments) of every function."""
    out = []

    def walk(node, prefix, in_class):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = child.args
                pos = len(a.posonlyargs) + len(a.args)
                if in_class and pos and (a.posonlyargs + a.args)[0].arg in ("self", "cls"):
                    pos -= 1
                n = child.end_lineno - child.lineno + 1
                out.append((prefix + child.name, child.lineno, n, pos))
                walk(child, prefix + child.name + ".", False)
            elif isinstance(child, ast.ClassDef):
                walk(child, prefix + child.name + ".", True)
            else:
                walk(child, prefix, in_class)

    walk(ast.parse(source), "", False)
    return out


def _sources():
    for base in ("baroins_cli", "tools"):
        for p in sorted((ROOT / base).rglob("*.py")):
            rel = p.relative_to(ROOT).as_posix()
            if rel not in GENERATED:
                yield rel, p.read_text(encoding="utf-8")


def over_limits() -> dict[tuple[str, str], str]:
    out = {}
    for rel, src in _sources():
        for name, line, n, pos in measure(src):
            if n > MAX_LINES or pos > MAX_POSITIONAL:
                out[(rel, name)] = f"{rel}:{line} {name}: {n} lines, {pos} positional"
    return out


def test_measure_counts_lines_and_positional_arguments():
    src = ("import x\n\n@dec\ndef f(a, b, /, c, *args, d, **kw):\n    '''doc'''\n    return 1\n\n"
           "class C:\n    def m(self, a):\n        def inner(q):\n            pass\n"
           "        return inner\n")
    got = {name: (line, n, pos) for name, line, n, pos in measure(src)}
    assert got["f"] == (4, 3, 3)          # def to return; a, b, c (not d, *args, **kw)
    assert got["C.m"] == (9, 4, 1)        # self not counted
    assert got["C.m.inner"] == (10, 2, 1)


def test_no_function_over_the_limits():
    found = over_limits()
    new = {k: v for k, v in found.items() if k not in PENDING}
    assert not new, ("functions over 80 lines or 10 positional arguments:\n  "
                     + "\n  ".join(sorted(new.values())))
    fixed = sorted(f"{p} {f}" for p, f in PENDING if (p, f) not in found)
    assert not fixed, "within the limits now, take them out of PENDING: " + ", ".join(fixed)
