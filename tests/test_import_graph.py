"""The package's modules import each other without a cycle (docs/EXTENDING.md), and the
numerical layers (core/, estimate/) import nothing above them: no config, align, io, report or
commands code (docs/architecture.md).

The graph is read from the source with ``ast``, not by importing: every ``import`` and
``from ... import`` of a ``baroins_cli`` module anywhere in a module counts, including those
inside functions.  A function-level import is still a dependency (it runs whenever the
function does) and is how cycles hide: it postpones the failure from import time to the
first call, and leaves two modules that can only be understood together.  Only imports
under ``if TYPE_CHECKING:`` are left out: they never run.

``from pkg import name`` counts as an import of ``pkg.name`` when that is a module, else of
``pkg`` (its ``__init__``); a package's ``__init__`` is not counted as imported by its own
submodules, since Python runs it before them either way.
"""
from __future__ import annotations

import ast
from pathlib import Path

import baroins_cli

PKG = Path(baroins_cli.__file__).resolve().parent


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = ("baroins_cli",) + p.relative_to(PKG).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                skip.update(id(n) for n in ast.walk(sub))
    return skip


def import_graph() -> dict[str, set[str]]:
    """module -> the baroins_cli modules it imports (anywhere in its body)."""
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        skip = _type_checking_nodes(tree)
        is_pkg = path.name == "__init__.py"
        deps = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name in mods)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                for a in node.names:
                    sub = f"{mod}.{a.name}"
                    target = sub if sub in mods else mod
                    if target in mods:
                        deps.add(target)
        deps.discard(name)
        deps -= {p for p in deps if name.startswith(p + ".")}   # own parent packages
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_graph_sees_the_package():
    g = import_graph()
    assert len(g) > 60
    # a function-level import is seen (estimate/feedback imports the fusion kernels lazily)
    assert "baroins_cli.core.fusion" in g["baroins_cli.estimate.feedback"]
    # relative imports resolve: runner imports the worker side
    assert "baroins_cli.batch.task" in g["baroins_cli.batch.runner"]


def test_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    g = import_graph()
    found = cycles(g)
    detail = [" <-> ".join(c) + "\n    " + "\n    ".join(
        f"{a} -> {b}" for a in c for b in sorted(g[a]) if b in c) for c in found]
    assert not found, "import cycles:\n" + "\n".join(detail)


#: the layers, top to bottom: a module imports only from its own layer and those below it
#: (core/ and estimate/ read no config, align nothing, touch no file and write no report:
#: pipeline/ builds their settings and hands them down)
NUMERICS = ("baroins_cli.core", "baroins_cli.estimate")
#: what the numerical layers may import besides themselves
BELOW_NUMERICS = ("baroins_cli.errors",)


def _in(mod: str, pkgs) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in pkgs)


def test_numerical_layers_import_nothing_above_them():
    g = import_graph()
    up = {m: sorted(d for d in deps if not _in(d, NUMERICS + BELOW_NUMERICS))
          for m, deps in g.items() if _in(m, NUMERICS)}
    up = {m: d for m, d in up.items() if d}
    assert not up, "imports up from core/ or estimate/:\n" + "\n".join(
        f"  {m} -> {', '.join(d)}" for m, d in sorted(up.items()))


def test_core_is_below_estimate():
    """estimate/ builds on core/ (gravity, the model table, the closed forms, the status
    codes); core/ never reaches up into estimate/."""
    g = import_graph()
    bad = {m: sorted(d for d in deps if _in(d, ("baroins_cli.estimate",)))
           for m, deps in g.items() if _in(m, ("baroins_cli.core",))}
    assert not {m: d for m, d in bad.items() if d}


def test_layer_check_sees_an_upward_import(tmp_path):
    """The rule's own check on a toy graph: an import from core up into config is found."""
    g = {"baroins_cli.core.x": {"baroins_cli.config", "baroins_cli.core.y"},
         "baroins_cli.core.y": {"baroins_cli.errors"}}
    up = {m: [d for d in deps if not _in(d, NUMERICS + BELOW_NUMERICS)] for m, deps in g.items()}
    assert up == {"baroins_cli.core.x": ["baroins_cli.config"], "baroins_cli.core.y": []}
