"""Nothing in the repository cites a file that is not in it.

Read: the comments and docstrings of every tracked ``.py`` file, the comments of the
Makefile, the workflows and ``.ci/run``, and every tracked Markdown page.  Cited are

- Markdown links ``[text](target)`` (not URLs, not ``#anchors``): the target must exist
  relative to the page, as GitHub resolves it;
- names ending in ``.md``, ``.py`` or ``.toml`` (``docs/design.md``, ``core/kalman.py``,
  ``pyproject.toml``) and relative paths (``../x``, ``./x``): a path resolves from the
  citing file's folder, from the repository root, from the package (``core/fusion.py`` is
  ``baroins_cli/core/fusion.py``) or as the tail of a tracked path; a bare name as any
  tracked file's name;
- paths under a top-level folder (``benchmarks/results/fit_coverage.txt``, ``docs/``), any
  extension; a dotted module path (``benchmarks/fit_coverage.oracle``) is its ``.py``;
- issue numbers used as references ("issue 13"): the issues are not in the repository,
  so a comment says the fact itself or names the page that holds it.

Allowed: the dev set of real logs, ``../shared/real_logs`` (tests read it and skip
without it; conftest.py), the files the tool itself writes (``calibrated.toml``...) and
placeholder names in examples (``mine.toml``, ``OUT.toml``), listed below.  A new
placeholder goes into ``PLACEHOLDERS``; a new output name into ``OUTPUT_NAMES``.  Globs
(``**/*.py``) and templates (``test_<model>.py``) are not file names.  Not read: the
generated kernels and this file (whose examples of broken citations are on purpose; the
checker's own tests at the end run it on them).
"""
from __future__ import annotations

import ast
import io
import re
import subprocess
import tokenize
from functools import lru_cache
from pathlib import Path, PurePosixPath

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "baroins_cli"

#: files baroins writes (fit -o, fuse's output folder, batch): named, not in the repository
OUTPUT_NAMES = {"calibrated.toml", "fit.toml"}
#: example names in usage lines and docstrings (a user's own files)
PLACEHOLDERS = {
    "mine.toml", "m.toml", "my.toml", "OUT.toml", "FILE.toml", "CONFIG.toml", "config.toml",
    "cfg.toml", "x.toml", "a.toml", "b.toml", "c.toml", "fit_out.toml", "other.toml",
    "test_replay.py", "replay.py", "test_<model>.py",   # docs/EXTENDING.md's walk-throughs
    "tcsv.py",                                          # tests/test_extending.py's toy format
}
#: the dev set of real logs, outside the repository (read when present, skipped without), and
#: its own pages (MANIFEST.md describes each log): may be named
OUTSIDE_OK = ("../shared/real_logs", "/work/shared/real_logs", "shared/real_logs", "real_logs")
DEV_SET_PAGES = {"MANIFEST.md"}

EXT = r"(?:md|py|toml)"
#: a file name or path ending in one of EXT (not inside a longer word: ``x.py`` in ``x.pyc``)
NAME_RE = re.compile(r"(?<![\w./<>-])((?:\.{1,2}/)?[\w<>*.-]*(?:/[\w<>*.-]+)*\." + EXT
                     + r")(?![\w-])")
#: a relative path starting with ./ or ../ (a folder may end with /)
REL_RE = re.compile(r"(?<![\w./])(\.{1,2}/[\w./-]*)")
#: a path under a top-level folder of the repository (``benchmarks/results/x.txt``, ``docs/``)
TOP_RE = re.compile(r"(?<![\w./-])((?:baroins_cli|benchmarks|configs|docs|sample_logs|tests|tools|"
                    r"\.github|\.ci)/[\w./-]*)")
#: a Markdown link's target
LINK_RE = re.compile(r"\[[^\]\n]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
#: an issue number used as a reference
ISSUE_RE = re.compile(r"\bissues?\s*#?\d+\b|(?<![\w&])#\d{1,4}\b(?=[\s).,;:]|$)", re.I)


@lru_cache(maxsize=None)
def tracked() -> tuple[str, ...]:
    """The repository's files (git ls-files; the test is skipped outside a checkout)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others",
                              "--exclude-standard"], cwd=REPO, capture_output=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return tuple(sorted(p for p in out.decode().split("\0") if p and (REPO / p).exists()))


@lru_cache(maxsize=None)
def _index():
    files = set(tracked())
    dirs = {str(PurePosixPath(p).parent) for p in files}
    dirs |= {str(PurePosixPath(*PurePosixPath(d).parts[:i])) for d in dirs
             for i in range(1, len(PurePosixPath(d).parts))}
    names = {PurePosixPath(p).name for p in files}
    return files, dirs, names


def _norm(p: str) -> str | None:
    parts = []
    for part in PurePosixPath(p).parts:
        if part == "..":
            if not parts:
                return None                       # above the repository root
            parts.pop()
        elif part not in (".", ""):
            parts.append(part)
    return "/".join(parts)


def resolves(name: str, citing: str, *, link: bool = False) -> bool:
    """True when name (as cited in the file citing) is a file or folder of the repository."""
    files, dirs, names = _index()
    name = name.strip().rstrip(".,;:")
    if any(name == ok or name.startswith(ok + "/") for ok in OUTSIDE_OK):
        return True
    here = str(PurePosixPath(citing).parent)
    bare = name.rstrip("/")
    cands = [f"{here}/{bare}"]
    if not link:
        cands += [bare, f"{PACKAGE}/{bare}"]
        if "/" in bare and not bare.endswith((".md", ".py", ".toml")):   # a module, dotted
            cands += [bare + ".py", bare.rsplit(".", 1)[0] + ".py"]      # or not: x/y.attr
    for c in cands:
        n = _norm(c)
        if n is not None and (n in files or n in dirs or n == ""):
            return True
    if link or bare.startswith("."):
        return False
    base = PurePosixPath(bare).name
    if base in OUTPUT_NAMES or base in PLACEHOLDERS:
        return True                               # out/calibrated.toml, configs/mine.toml
    if "/" not in bare:
        return bare in names or bare in DEV_SET_PAGES
    return any(f.endswith("/" + bare) for f in files) or any(d.endswith("/" + bare) for d in dirs)


def python_texts(path: Path):
    """(line, text) of every comment and docstring-like string statement of a .py file."""
    src = path.read_text(encoding="utf-8")
    try:
        for tok in tokenize.generate_tokens(io.StringIO(src).readline):
            if tok.type == tokenize.COMMENT:
                yield tok.start[0], tok.string
    except (tokenize.TokenError, SyntaxError):                   # pragma: no cover
        pass
    for node in ast.walk(ast.parse(src)):
        if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            for i, line in enumerate(node.value.value.splitlines()):
                yield node.lineno + i, line


def hash_comments(path: Path):
    """(line, text) of the # comments of a shell, make or YAML file."""
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        m = re.search(r"(?:^|\s)#(?![!{]).*", line)
        if m:
            yield i, m.group(0)


def markdown_texts(path: Path):
    """(line, text) of a Markdown page, line by line."""
    yield from enumerate(path.read_text(encoding="utf-8").splitlines(), 1)


@lru_cache(maxsize=None)
def sources() -> tuple:
    """(relative path, [(line, text)]) of everything the test reads."""
    return tuple(_sources())


def _sources():
    for rel in tracked():
        p = REPO / rel
        if rel.endswith(".py"):
            if rel.endswith("core/_kf_unrolled.py") or rel == "tests/test_docs_links.py":
                continue                     # generated; this file's examples are on purpose
            yield rel, list(python_texts(p))
        elif rel.endswith(".md"):
            yield rel, list(markdown_texts(p))
        elif rel in ("Makefile", ".ci/run") or rel.startswith(".github/workflows/"):
            yield rel, list(hash_comments(p))


def _cited(text: str):
    """(name, is a Markdown link) of every file citation in text."""
    for m in LINK_RE.finditer(text):
        target = m.group(1).split("#", 1)[0]
        if target and not re.match(r"[a-z][a-z0-9+.-]*:", target, re.I):
            yield target, True
    text = LINK_RE.sub(lambda m: m.group(0).replace(m.group(1), ""), text)
    text = re.sub(r"https?://\S+", "", text)
    for m in NAME_RE.finditer(text):
        yield m.group(1), False
    for m in REL_RE.finditer(text):
        if not NAME_RE.fullmatch(m.group(1)) and len(m.group(1)) > 3:
            yield m.group(1), False
    for m in TOP_RE.finditer(text):
        if not NAME_RE.search(m.group(1)) and text[m.end():m.end() + 1] not in ("<", "*", "{"):
            yield m.group(1), False


def _pattern(name: str) -> bool:
    """A glob (``**/*.py``) or a template (``test_<model>.py``), not a file name."""
    return ("*" in name or "<" in name) and name not in PLACEHOLDERS


def broken_citations():
    out = []
    for rel, texts in sources():
        for line, text in texts:
            for name, link in _cited(text):
                if not _pattern(name) and not resolves(name, rel, link=link):
                    out.append(f"{rel}:{line}: {name}")
    return sorted(set(out))


def issue_references():
    out = []
    for rel, texts in sources():
        for line, text in texts:
            for m in ISSUE_RE.finditer(text):
                out.append(f"{rel}:{line}: {m.group(0)!r}")
    return out


def test_every_cited_file_is_in_the_repository():
    bad = broken_citations()
    assert not bad, ("these name files that are not in the repository (cite a file of the "
                     "repository, or say the thing itself):\n  " + "\n  ".join(bad))


def test_no_issue_numbers_as_references():
    bad = issue_references()
    assert not bad, ("issue numbers are not in the repository: say the fact, or name the docs/ "
                     "page that holds it:\n  " + "\n  ".join(bad))


# ---- the checker itself, on known answers -------------------------------------------------

@pytest.mark.parametrize("text, citing, expect", [
    ("see docs/design.md", "baroins_cli/x.py", []),
    ("see DESIGN.md", "baroins_cli/x.py", ["DESIGN.md"]),
    ("the contract of pipeline_contract.md", "baroins_cli/x.py", ["pipeline_contract.md"]),
    ("numerics in core/fusion.py and io/screen.py", "baroins_cli/pipeline/fuse.py", []),
    ("the generator tools/gen_kf_kernels.py", "tests/x.py", []),
    ("see ../shared/tools/truth_scoreboard.py", "README.md", ["../shared/tools/truth_scoreboard.py"]),
    ("logs in ../shared/real_logs/truth", "benchmarks/x.py", []),
    ("the paper in ../shared/paper/", "README.md", ["../shared/paper/"]),
    ("[the report](docs/report.png)", "README.md", []),
    ("[the report](report.png)", "README.md", ["report.png"]),
    ("[design](design.md#exit-codes)", "docs/cli.md", []),
    ("[code](https://github.com/x/y.py)", "docs/cli.md", []),
    ("fit -o mine.toml, then fuse -c out/calibrated.toml", "README.md", []),
    ("numpy.py and x.pyc and a.tomlish", "README.md", ["numpy.py"]),
    ("glob '**/*.py'", "README.md", []),
    ("results in benchmarks/results/fit_coverage.txt", "README.md", []),
    ("results in benchmarks/results/nothere.txt", "README.md", ["benchmarks/results/nothere.txt"]),
    ("the oracle, benchmarks/fit_coverage.oracle", "benchmarks/x.py", []),
    ("templates tests/test_<model>.py, globs tests/*.py", "docs/EXTENDING.md", []),
    ("the copy in /work/shared/DESIGN.md", "README.md", ["/work/shared/DESIGN.md"]),
])
def test_the_checker_finds_what_it_should(text, citing, expect):
    found = [n for n, link in _cited(text) if not _pattern(n) and not resolves(n, citing, link=link)]
    assert found == expect


@pytest.mark.parametrize("text, n", [
    ("(issue 12)", 1), ("Issue 15: outputs", 1), ("issues #3", 1), ("see #24.", 1),
    ("the 95 % point", 0), ("a sha256 #0f", 0), ("[#anchor](#x)", 0), ("tissue 3", 0),
])
def test_issue_pattern(text, n):
    assert len(ISSUE_RE.findall(text)) == n
