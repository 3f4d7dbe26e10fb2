"""The generated documentation is current, and the CI workflow runs the suite.

docs/config.md is generated from the config schema and the reference part of docs/cli.md from
the click commands by tools/gen_docs.py; a new key or option that is not in the docs fails
here, with the command that fixes it.
"""
from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("gen_docs", REPO / "tools" / "gen_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_pages_are_the_generator_output(gen):
    for path, text in gen.pages().items():
        committed = path.read_text(encoding="utf-8")
        assert committed == text, f"{path.name} is stale: rerun python tools/gen_docs.py"


def test_config_page_lists_every_key_with_its_default_and_range(gen):
    from baroins_cli.config import RANGES, SCHEMA, _toml_value

    page = gen.config_page()
    n = 0
    for sec, keys in SCHEMA.items():
        body = page.split(f"\n## [{sec}]\n", 1)[1].split("\n## ", 1)[0]
        rows = {}
        for ln in body.splitlines():
            if ln.startswith("| `"):
                cells = [c.strip() for c in re.split(r"(?<!\\)\|", ln)[1:-1]]
                rows[cells[0].strip("`")] = cells
        assert list(rows) == list(keys)                       # every key, in schema order
        for key, (_, default, help_) in keys.items():
            cells = rows[key]
            if default is None:
                assert cells[2] == "unset"
            else:                                             # an empty table: not "{  }"
                assert cells[2] == ("`{}`" if default == {} else f"`{_toml_value(default)}`")
            assert cells[4] == help_.replace("|", "\\|")
            rng = RANGES.get(f"{sec}.{key}")
            if rng is not None and not isinstance(rng[0], str):
                assert cells[3] == f"{rng[0]:g} .. {rng[1]:g}"
            elif rng is not None:
                assert cells[3] == " \\| ".join(f"`{v}`" for v in rng)
            n += 1
    assert n == sum(len(k) for k in SCHEMA.values()) and n >= 30


def test_cli_reference_has_every_option_of_every_command(gen):
    import click

    from baroins_cli.cli import cli

    ref = gen.cli_reference()
    top = click.Context(cli, info_name="baroins")
    seen = 0
    for name in cli.list_commands(top):
        cmd = cli.get_command(top, name)
        assert f"### `baroins {name}`" in ref
        section = ref.split(f"### `baroins {name}`", 1)[1]
        for p in cmd.params:
            if isinstance(p, click.Option) and "--help" not in p.opts:
                assert f"`{p.opts[-1]}`" in section.split("\n### ")[0], (name, p.opts)
                seen += 1
    assert seen >= 60


def test_the_ci_workflow_runs_ci_run_on_ubuntu_python_311():
    yaml = pytest.importorskip("yaml")
    wf = yaml.safe_load((REPO / ".github" / "workflows" / "ci.yml").read_text())
    triggers = wf.get("on", wf.get(True))          # YAML 1.1 reads a bare `on` as True
    assert "push" in triggers and "pull_request" in triggers
    (job,) = wf["jobs"].values()
    assert job["runs-on"].startswith("ubuntu")
    pys = [s["with"]["python-version"] for s in job["steps"]
           if str(s.get("uses", "")).startswith("actions/setup-python")]
    assert pys == ["3.11"]
    assert any(s.get("run", "").strip() == ".ci/run" for s in job["steps"])
    assert (REPO / ".ci" / "run").stat().st_mode & 0o111          # executable
