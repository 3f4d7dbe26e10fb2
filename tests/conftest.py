"""Shared fixtures.  ``real_logs``: the dev-set real logs, or a clean skip when absent.

Looked up in order: $BAROINS_REAL_LOGS, <repo>/../shared/real_logs (CI's layout),
/work/shared/real_logs (the developers' machine).
"""
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def real_logs_dir() -> Path | None:
    cands = []
    if os.environ.get("BAROINS_REAL_LOGS"):
        cands.append(Path(os.environ["BAROINS_REAL_LOGS"]))
    cands += [REPO.parent / "shared" / "real_logs", Path("/work/shared/real_logs")]
    for c in cands:
        if (c / "MANIFEST.md").exists():
            return c
    return None


@pytest.fixture(scope="session")
def real_logs() -> Path:
    d = real_logs_dir()
    if d is None:
        pytest.skip("real dev-set logs (../shared/real_logs) not present")
    return d


def assert_simulate_refuses(tmp_path: Path, args: list, msg: str) -> None:
    """``baroins simulate -o tmp_path/a.bin ARGS`` exits 2 with ``msg``, no traceback, and
    writes nothing."""
    from click.testing import CliRunner

    from baroins_cli.cli import cli

    res = CliRunner().invoke(cli, ["simulate", "-o", str(tmp_path / "a.bin")] + args)
    assert res.exit_code == 2, res.output
    assert msg in res.output and "Traceback" not in res.output
    assert not list(tmp_path.iterdir())
