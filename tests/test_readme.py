"""README.md is for users: the two fresh-clone commands first, then at most about 200 lines
(the rest lives in docs/, which it links), and every docs/ page it links exists."""
from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MAX_LINES = 200


def test_readme_is_short():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines; move detail into docs/ (at most {MAX_LINES})"


def test_readme_starts_with_the_two_commands():
    lines = README.read_text(encoding="utf-8").splitlines()
    block = lines[lines.index("```sh") + 1:lines.index("```")]
    assert [ln.split()[:2] for ln in block] == [["make", "demo"], ["make", "test"]]
    assert lines.index("```sh") < 5


def test_readme_links_docs_pages_that_exist():
    text = README.read_text(encoding="utf-8")
    links = set(re.findall(r"\]\((docs/[^)#]+)\)", text))
    assert len(links) >= 8, links            # the method, formats, outputs, config, cli ...
    missing = sorted(p for p in links if not (REPO / p).is_file())
    assert not missing, missing
