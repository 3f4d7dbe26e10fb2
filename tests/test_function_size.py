"""No function of the package (or of tools/ and benchmarks/) is over MAX_LINES lines or takes over MAX_POSITIONAL
positional arguments, outside generated code: measured on the source with ``ast``
(a function's lines run from its ``def`` to its last statement, its docstring included, its
decorators not: a click command's options are declarations; ``self`` / ``cls`` of a method not counted; keyword-only and ``*args`` /
``**kwargs`` are not positional).

``PENDING`` lists the functions allowed over a limit for now (none: the estimation code, moved
into estimate/, is split too).  The list can only shrink: a function that is fixed, or gone,
must leave it (the test says so), and any other function over a limit fails.
"""
from __future__ import annotations

import ast
from pathlib import Path

import baroins_cli

ROOT = Path(baroins_cli.__file__).resolve().parents[1]
MAX_LINES = 80
MAX_POSITIONAL = 10
#: generated modules (their generator is measured instead)
GENERATED = {"baroins_cli/core/_kf_unrolled.py", "benchmarks/_kf_smoother.py"}
#: (path, function) -> why it is allowed for now
PENDING: dict = {}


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
    for base in ("baroins_cli", "tools", "benchmarks"):
        for p in sorted((ROOT / base).rglob("*.py")):
            rel = p.relative_to(ROOT).as_posix()
            if rel not in GENERATED:
                yield rel, p.read_text(encoding="utf-8")


def over_limits(sources=None) -> dict[tuple[str, str], str]:
    """(path, function) -> what is over, for every function over a limit in ``sources``
    ((path, text) pairs; default: the package, tools/ and benchmarks/)."""
    out = {}
    for rel, src in (_sources() if sources is None else sources):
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


def test_over_limits_flags_a_long_function_and_many_positional_arguments():
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_LINES - 1))     # def + 79 lines = 80
    ok = "def fine(a, b, c, d, e, f, g, h, i, j, *, k, l):\n" + body
    long = "def long():\n" + body + "    return x0\n"                      # 81 lines
    wide = "def wide(a, b, c, d, e, f, g, h, i, j, k):\n    return a\n"         # 11 positional
    method = "class C:\n    def m(self, a, b, c, d, e, f, g, h, i, j):\n        return a\n"
    found = over_limits([("toy.py", ok + "\n" + long + "\n" + wide + "\n" + method)])
    assert sorted(found) == [("toy.py", "long"), ("toy.py", "wide")]
    assert found[("toy.py", "long")].endswith("long: 81 lines, 0 positional")
    assert found[("toy.py", "wide")].endswith("wide: 2 lines, 11 positional")


def test_no_function_over_the_limits():
    found = over_limits()
    new = {k: v for k, v in found.items() if k not in PENDING}
    assert not new, ("functions over 80 lines or 10 positional arguments:\n  "
                     + "\n  ".join(sorted(new.values())))
    fixed = sorted(f"{p} {f}" for p, f in PENDING if (p, f) not in found)
    assert not fixed, "within the limits now, take them out of PENDING: " + ", ".join(fixed)
