"""The state vector of a filter model, derived from its entry in the model table
(core/models.py), in one place: every index the engine, the identification and the outputs use.

The total state, altitude up, on the baro's datum at the first epoch:

=====  ==========  =======  =================================================================
index  name        unit     meaning
=====  ==========  =======  =================================================================
0      h           m        true altitude
1      v           m/s      true vertical speed (up)
2      b           m/s^2    accelerometer bias along up-acceleration (bias layout only):
                            the INS acceleration is -f_down - g, the truth that minus b
ni     x1          m        baro error, Gauss-Markov shaping state 1 (baro = truth + x1 + white)
ni+1   x2          m/s      its second shaping state
ni+2   (walks)              the model's random-walk states (core/models.py ``walks``), those
                            on the baro first: baro = truth + x1 + their sum + white
last   c           m        reference datum offset (with a reference only): reference =
                            h + c + white, c a slow random walk
=====  ==========  =======  =================================================================

``ni`` is the number of INS states (the model's ``n_ins``): the feedback formulation resets
them into the nominal INS after each update, and the error-state convention of the outputs
flips the sign of the others' gains.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..core.models import ModelSpec, model_spec


@dataclass(frozen=True)
class StateLayout:
    """Where each state sits (see the module doc).

    states : the model's state names (core/models.py), without the reference datum
    n_ins : INS states (h, v and the bias when there is one)
    walks : the model's random-walk states (core/models.Walk), after the baro pair
    reference : the reference datum state follows (identification with a reference)
    """

    states: tuple
    n_ins: int
    walks: tuple = ()
    reference: bool = False

    def __post_init__(self):
        on = [w.on_baro for w in self.walks]
        if on != sorted(on, reverse=True):
            raise ValueError("the walks on the baro come first")

    @classmethod
    def of(cls, spec: ModelSpec | str, reference: bool = False) -> "StateLayout":
        """The layout of a model (its ModelSpec or its name)."""
        spec = model_spec(spec) if isinstance(spec, str) else spec
        return cls(tuple(spec.states), spec.n_ins, tuple(spec.walks), reference)

    def with_reference(self, reference: bool = True) -> "StateLayout":
        return StateLayout(self.states, self.n_ins, self.walks, reference)

    def has(self, state: str) -> bool:
        """The model has this state."""
        return state in self.states

    @property
    def n_baro_walks(self) -> int:
        """Walks that add to the baro measurement (indices ni + 2 on)."""
        return sum(1 for w in self.walks if w.on_baro)

    @property
    def walk_psds(self) -> tuple[str, ...]:
        """The parameters (NoiseParams fields) of the model's walks' PSDs, in state order."""
        return tuple(w.psd for w in self.walks)

    @property
    def ni(self) -> int:
        return self.n_ins

    @property
    def nx(self) -> int:
        """Number of states (with the reference datum when there is one)."""
        return len(self.states) + (1 if self.reference else 0)

    @property
    def with_bias(self) -> bool:
        """The accelerometer bias is a state (index :attr:`b`)."""
        return self.n_ins == 3

    @property
    def b(self) -> int | None:
        return 2 if self.with_bias else None

    @property
    def x1(self) -> int:
        return self.n_ins

    @property
    def datum(self) -> int | None:
        """Index of the reference datum, or None."""
        return self.nx - 1 if self.reference else None

    @property
    def kernel_key(self) -> tuple[int, int, int]:
        """(ni, nx, walks on the baro): what the compiled passes are specialised on."""
        return self.n_ins, self.nx, self.n_baro_walks


def layout_for_bias(with_bias: bool, reference: bool = False) -> StateLayout:
    """The layout of the paper's model with (``paper+bias``) or without the bias state."""
    return StateLayout.of("paper+bias" if with_bias else "paper", reference)
