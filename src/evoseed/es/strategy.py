"""The strategy interface: what the generation step (:mod:`evoseed.generation`) asks of every strategy.

Four members, the same for OpenAI-ES, SSS, CMA-ES, xNES and sNES (docs/strategy_interface.md, which
also says how competitive coevolution will fit):

- :meth:`Strategy.keyed_candidates`: what to evaluate this generation, as :class:`Candidates` (pairs of
  candidates a rank rebuilds from the state and the keyed noise, and the centroid);
- :meth:`Strategy.tell`: take the fitnesses (and, through :class:`RankShare`, what this rank evaluated
  and a sum over the ranks, for a strategy whose update divides over them); returns what to test for
  generalisation, chosen before the update;
- ``state``: one :class:`StrategyState` per strategy (every array and scalar of a generation, saved and
  restored whole by :meth:`StrategyState.to_arrays` / :meth:`StrategyState.from_arrays`);
- :meth:`Strategy.update_best_generalisation` (and the state's ``best_*`` fields): the bests.

Nothing outside :mod:`evoseed.es.registry` tests which strategy it holds.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np

from .best_so_far import BestSoFar

__all__ = ["Candidates", "INITIAL_BEST", "RankShare", "Strategy", "StrategyState"]

#: evorobotpy's initial ``bestfit`` / ``bestgfit``.
INITIAL_BEST = -999999999.0


@dataclass
class StrategyState:
    """The part of a strategy's state that every strategy has; subclasses add their own arrays.

    ``centroid`` is what the evaluator evaluates as "the centroid" each generation and what
    ``centroidS<seed>.npy`` holds (the search distribution's mean; for SSS the best individual of
    the last generation). ``generation`` counts completed generations; ``steps`` environment steps
    (the caller adds to it). The best-so-far fields are evorobotpy's ``bestfit``/``bestsol`` and
    ``bestgfit``/``bestgsol``.
    """

    centroid: np.ndarray
    generation: int = 0
    steps: int = 0
    best_fitness: float = INITIAL_BEST
    best_gen_fitness: float = INITIAL_BEST
    best_params: np.ndarray | None = None
    best_gen_params: np.ndarray | None = None

    #: arrays and scalars of the strategy itself (subclasses extend them); all go into checkpoints
    STRATEGY_ARRAYS: ClassVar[tuple[str, ...]] = ()
    STRATEGY_SCALARS: ClassVar[dict[str, type]] = {}
    BEST_ARRAYS: ClassVar[tuple[str, ...]] = ("best_params", "best_gen_params")
    SCALARS: ClassVar[dict[str, type]] = {"generation": int, "steps": int, "best_fitness": float,
                                          "best_gen_fitness": float}

    @classmethod
    def required_arrays(cls) -> tuple[str, ...]:
        """The arrays a checkpoint of this state must hold."""
        return ("centroid", *cls.STRATEGY_ARRAYS)

    def copy(self) -> StrategyState:
        """A deep copy: no array is shared with ``self``."""
        arrays = {f.name: getattr(self, f.name).copy() for f in fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        return replace(self, **arrays)

    def to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(scalars, arrays) that :meth:`from_arrays` turns back into an equal state."""
        kinds = {**self.SCALARS, **self.STRATEGY_SCALARS}
        scalars = {name: kind(getattr(self, name)) for name, kind in kinds.items()}
        scalars["checkpoint_arrays"] = list(self.required_arrays())
        arrays = {name: getattr(self, name) for name in (*self.required_arrays(), *self.BEST_ARRAYS)
                  if getattr(self, name) is not None}
        return scalars, arrays

    @classmethod
    def from_arrays(cls, scalars: dict, arrays: dict[str, np.ndarray]) -> StrategyState:
        """The state :meth:`to_arrays` described (copies of the arrays)."""
        kinds = {**cls.SCALARS, **cls.STRATEGY_SCALARS}
        missing = [k for k in kinds if k not in scalars] + [k for k in cls.required_arrays() if k not in arrays]
        if missing:
            raise ValueError(f"a {cls.__name__} needs {', '.join(missing)}")
        values: dict[str, Any] = {name: kind(scalars[name]) for name, kind in kinds.items()}
        values.update({name: np.array(arrays[name], dtype=np.float64) for name in cls.required_arrays()})
        values.update({name: np.array(arrays[name], dtype=np.float64) if name in arrays else None
                       for name in cls.BEST_ARRAYS})
        return cls(**values)

    def fingerprint(self) -> str:
        """A bit-exact checksum of what every rank must agree on (generation and the strategy's arrays)."""
        h = hashlib.blake2b(digest_size=16)
        h.update(np.int64(self.generation).tobytes())
        for name in self.STRATEGY_SCALARS:
            h.update(np.asarray(getattr(self, name), dtype=np.float64).tobytes())
        for name in self.required_arrays():
            h.update(np.ascontiguousarray(getattr(self, name), dtype=np.float64).tobytes())
        return h.hexdigest()


#: ``build(pair_ids, out)``: candidates 2b and 2b + 1 of each listed pair b (int64), in that order, into
#: ``out`` (2 len(pair_ids), n), C-contiguous float64; returns ``out``
BuildPairs = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Candidates:
    """The keyed candidates of one generation: what the evaluator runs episodes of.

    Candidates 2b and 2b + 1, b < ``pairs``, each rebuilt on any rank by ``build`` from the state and
    the keyed noise of ``generation`` (which also keys their episodes' starts), then the ``centroid``."""

    generation: int
    pairs: int
    build: BuildPairs
    centroid: np.ndarray


@dataclass
class RankShare:
    """This rank's part of a generation, for a strategy whose update divides over the ranks: the pairs
    whose first episode ran here (over all ranks, every pair exactly once) and an exact sum of int64
    vectors over every rank. ``comm_seconds`` counts the time the sums spent communicating."""

    pairs_here: np.ndarray
    sum_int64: Callable[[np.ndarray], np.ndarray]
    comm_seconds: float = 0.0

    @classmethod
    def alone(cls, pairs: int) -> RankShare:
        """One process that evaluated everything: every pair is here, a sum over the ranks is the value."""
        return cls(np.arange(pairs, dtype=np.int64), lambda local: local)

    def sum_over_ranks(self, local: np.ndarray) -> np.ndarray:
        """The sum of every rank's ``local`` (int64), timed."""
        started = time.perf_counter()
        total = self.sum_int64(local)
        self.comm_seconds += time.perf_counter() - started
        return total


class Strategy(BestSoFar):
    """The base of every strategy: the interface the generation step uses (see the module docstring).

    A subclass sets ``state`` (its :class:`StrategyState`), ``pairs`` (popsize / 2) and ``nparams``,
    and implements :meth:`candidate_builder` and :meth:`tell`."""

    state: StrategyState
    pairs: int
    nparams: int
    #: how the update's noise is formed over the ranks (:data:`evoseed.es.openai_es.NOISE_MODES`): the
    #: strategies but OpenAI-ES rebuild what they need on every rank
    noise_mode: str = "shared"

    def candidate_builder(self) -> BuildPairs:
        raise NotImplementedError

    def keyed_candidates(self) -> Candidates:
        """What the generation about to run evaluates: its 2 * pairs candidates, then the centroid."""
        return Candidates(self.state.generation + 1, self.pairs, self.candidate_builder(), self.state.centroid)

    def tell(self, fitness, centroid_fitness: float | None = None, share: RankShare | None = None) -> dict[str, Any]:
        """Finish the generation from the candidates' ``fitness`` (candidate order); returns information,
        ``test_candidate`` among it (what to test for generalisation, chosen before the update)."""
        raise NotImplementedError
