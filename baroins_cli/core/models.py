"""The filter models, in one table: what config validation, ``--model``'s choices, the
kernel layout, smoothing and ``--compare`` read.

Adding a model is one entry in ``MODELS`` (plus whatever new numerics it needs); see
docs/EXTENDING.md.  This module imports nothing heavy: the command line builds its choices
from it.
"""
from __future__ import annotations

from dataclasses import dataclass

#: error states [altitude, speed, baro error (2)] and with the accelerometer bias
PAPER_STATES = ("dh_ins", "dv_ins", "dh_baro", "dhdot_baro")
BIAS_STATES = ("dh_ins", "dv_ins", "b_acc", "dh_baro", "dhdot_baro")


@dataclass(frozen=True)
class ModelSpec:
    """One filter model.

    Parameters
    ----------
    name : str
        ``filter.model`` / ``--model`` value; fused results carry it as ``model``.
    summary : str
        One line for help texts.
    with_bias : bool
        An accelerometer-bias state follows the INS altitude and speed (5 states, 3 INS:
        the kernels ``kf5``/``rts5``/``pp5``); else 4 states, 2 INS (``kf4``...).
    fixed_gains : bool
        Constant gains (the third-order loop, core/loop3.py) instead of the Kalman gain:
        no noise identification.
    smoothable : bool
        RTS smoothing applies (``filter.smooth`` is honoured); False: always causal (a
        fixed-gain loop has no covariances to smooth with).
    """

    name: str
    summary: str
    with_bias: bool
    fixed_gains: bool = False
    smoothable: bool = True

    @property
    def states(self) -> tuple[str, ...]:
        return BIAS_STATES if self.with_bias else PAPER_STATES

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_ins(self) -> int:
        """Number of INS-group states (reset into the nominal INS after each update)."""
        return 3 if self.with_bias else 2


#: every model, in the order help texts, ``--compare`` and its table list them
MODELS: tuple[ModelSpec, ...] = (
    ModelSpec("paper", "the paper's 4 states (INS altitude, speed, 2 baro error states)",
              with_bias=False),
    ModelSpec("paper+bias", "the paper's states and the accelerometer bias (5 states)",
              with_bias=True),
    ModelSpec("loop3", "the conventional third-order loop: fixed gains on the 5-state model",
              with_bias=True, fixed_gains=True, smoothable=False),
)

NAMES: tuple[str, ...] = tuple(m.name for m in MODELS)

_BY_NAME = {m.name: m for m in MODELS}


def model_spec(name: str) -> ModelSpec:
    """The model called ``name``; KeyError (naming the valid ones) when there is none."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown filter model {name!r}; one of {', '.join(NAMES)}") from None
