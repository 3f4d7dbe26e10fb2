"""The model table (core/models.py) is what config validation, --model, --compare, the
FilterModel's layout and the fixed-gain / smoothing choices read (docs/EXTENDING.md)."""
from __future__ import annotations

import pytest
from click.testing import CliRunner

from baroins_cli import config
from baroins_cli.cli import cli
from baroins_cli.core import models
from baroins_cli.core.gauss_markov import GaussMarkov2
from baroins_cli.core.kalman import FilterModel
from baroins_cli.errors import ConfigError


def test_the_table():
    assert models.NAMES == ("paper", "paper+bias", "loop3")
    paper, bias, loop3 = models.MODELS
    assert (paper.n_states, paper.n_ins, bias.n_states, bias.n_ins) == (4, 2, 5, 3)
    assert paper.smoothable and bias.smoothable and not loop3.smoothable
    assert loop3.fixed_gains and loop3.with_bias and not paper.with_bias
    with pytest.raises(KeyError, match="one of paper, paper"):
        models.model_spec("paper+scale")


@pytest.mark.parametrize("spec", models.MODELS, ids=lambda s: s.name)
def test_filter_model_takes_its_layout_from_the_table(spec):
    fm = FilterModel(spec.name, GaussMarkov2(1.0, 0.04, 0.17), 0.5, 1e-2)
    assert fm.spec is spec
    assert (fm.n_states, fm.n_ins, fm.state_names) == (spec.n_states, spec.n_ins, spec.states)
    assert fm.F().shape == (spec.n_states, spec.n_states)


def test_config_and_cli_choices_are_the_table():
    assert config.MODELS == models.NAMES
    with pytest.raises(ConfigError):
        config.load_config(overrides={"filter": {"model": "paper+scale"}})
    r = CliRunner().invoke(cli, ["fuse", "--help"])
    assert "[" + "|".join(models.NAMES) + "]" in r.output
