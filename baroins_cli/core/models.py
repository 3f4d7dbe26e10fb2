"""The filter models, in one table: what config validation, ``--model``'s choices, the
state layout (estimate/layout.py), smoothing and ``--compare`` read.

Adding a model is one entry in ``MODELS`` (plus whatever new numerics it needs); a model
with a new random-walk state names it in ``walks`` (its PSD a row of the parameter table,
estimate/params.py) and its unit here: see docs/EXTENDING.md.  This module imports nothing
heavy: the command line builds its choices from it.
"""
from __future__ import annotations

from dataclasses import dataclass

#: error states [altitude, speed, baro error (2)] and with the accelerometer bias
PAPER_STATES = ("dh_ins", "dv_ins", "dh_baro", "dhdot_baro")
BIAS_STATES = ("dh_ins", "dv_ins", "b_acc", "dh_baro", "dhdot_baro")

#: the unit of each state (covariance.csv's and gains.csv's column names follow from it)
STATE_UNITS = {"dh_ins": "m", "dv_ins": "mps", "b_acc": "mps2", "dh_baro": "m",
               "dhdot_baro": "mps"}
#: units of a P diagonal and of a gain, by the state's unit
VAR_UNITS = {"m": "m2", "mps": "m2ps2", "mps2": "m2ps4"}
GAIN_UNITS = {"m": "", "mps": "_per_s", "mps2": "_per_s2"}


@dataclass(frozen=True)
class Walk:
    """A random-walk state after the baro error pair (x' = w, PSD the parameter ``psd``):
    ``on_baro`` -- it adds to the baro measurement (a slow baro offset)."""

    name: str
    psd: str
    on_baro: bool = True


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
    walks : tuple of Walk
        Random-walk states after the baro error pair (the engine's models only).
    """

    name: str
    summary: str
    with_bias: bool
    fixed_gains: bool = False
    smoothable: bool = True
    walks: tuple = ()

    @property
    def states(self) -> tuple[str, ...]:
        return (BIAS_STATES if self.with_bias else PAPER_STATES) + tuple(w.name for w in self.walks)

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


def column_names(states) -> tuple[list[str], list[str]]:
    """(covariance.csv names, gains.csv names) of the states, e.g. P_dh_ins_m2, K_dv_ins_per_s."""
    pc, kc = [], []
    for s in states:
        u = STATE_UNITS[s]
        pc.append(f"P_{s}_{VAR_UNITS[u]}")
        kc.append(f"K_{s}{GAIN_UNITS[u]}")
    return pc, kc


def model_spec(name: str) -> ModelSpec:
    """The model called ``name``; KeyError (naming the valid ones) when there is none."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown filter model {name!r}; one of {', '.join(NAMES)}") from None
