"""The OpenAI evolution strategy as evorobotpy runs it, with an ask/tell interface.

Salimans, Ho, Chen, Sidor & Sutskever (2017), "Evolution Strategies as a Scalable Alternative to
Reinforcement Learning", arXiv:1703.03864 (Algorithm 2 with antithetic sampling, centred-rank
fitness shaping, optional weight decay, Adam), in the exact form of evorobotpy's
``bin/salimans.py`` (``[ADAPT] algo = Salimans``). One generation, B antithetic pairs:

1. eps_b ~ N(0, I), b < B, keyed by (seed, generation, b) (:mod:`evoseed.es.noise`);
   candidate 2b = c + sigma * eps_b, candidate 2b + 1 = c - sigma * eps_b.
2. fitness (maximised) of the 2B candidates; centred ranks u (:mod:`evoseed.es.shaping`);
   w_b = u[2b] - u[2b + 1].
3. g = sum_b w_b eps_b / (2B) (not divided by sigma, as evorobotpy); descent direction d = -g,
   plus 0.005 * c with weight decay.
4. Adam step on d with t = the generation number, 1-based (:mod:`evoseed.es.adam`).

Everything a rank needs to rebuild a generation is in :class:`ESState` and the run seed, so the
MPI layer exchanges fitness values only. The gradient is accumulated by regenerating eps_b pair by
pair in a fixed sequential order, so it does not depend on BLAS, on threads or on how many ranks
evaluated the candidates, and it needs O(n) memory.

evorobotpy's generation, and how its steps map onto this interface::

    X = es.candidates(my_pairs)          # each rank, its share (or X = es.ask() serially)
    fitness = exchange(evaluate(X))      # (2B,), candidate order
    centroid_fit = evaluate(es.state.centroid)
    info = es.tell(fitness, centroid_fitness=centroid_fit)   # best over samples, then centroid
    x_gen = info["test_candidate"]       # chosen before the update
    gen_fit = evaluate_generalisation(x_gen)
    es.state.steps += steps_taken        # the caller counts environment steps
    es.update_best_generalisation(gen_fit, x_gen)

(:mod:`evoseed.generation` runs exactly this, over the ranks.)

Passing ``centroid_fitness`` to :meth:`OpenAIES.tell` (rather than calling :meth:`update_best`
before it) keeps evorobotpy's order of the best-so-far updates: samples first, then the centroid,
which decides ties (a centroid equal to the best sample does not replace it).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from . import philox
from .adam import es_step
from .best_so_far import checked_pair_ids
from .noise import PerturbationSource
from .shaping import ranked_pair_weights
from .strategy import INITIAL_BEST, RankShare, Strategy, StrategyState

__all__ = ["ESState", "OpenAIES", "INITIAL_BEST", "NOISE_MODES", "WEIGHT_DECAY"]

#: how the update's sum of weighted perturbations is formed (docs/parallel.md): every rank regenerates
#: every pair (``shared``, the classic shared-seed strategy), or each rank sums the pairs it evaluated
#: first, exactly as int64, and one sum over the ranks adds them (``reduce``: the update divides)
NOISE_MODES = ("shared", "reduce")
#: evorobotpy's weight-decay coefficient (``wdecay = 1``): d = -g + 0.005 * c.
WEIGHT_DECAY = 0.005


@dataclass
class ESState(StrategyState):
    """Everything of OpenAI-ES that changes from one generation to the next: the centroid, Adam's
    moments ``m`` and ``v``, and what every state has (:class:`evoseed.es.strategy.StrategyState`).

    ``generation`` counts completed generations (0 before the first); the generation about to
    run, and the Adam step it takes, is ``generation + 1``."""

    m: np.ndarray | None = None
    v: np.ndarray | None = None
    STRATEGY_ARRAYS: ClassVar[tuple[str, ...]] = ("m", "v")

    @classmethod
    def initial(cls, x0: ArrayLike) -> ESState:
        centroid = np.array(x0, dtype=np.float64)  # a copy
        return cls(centroid=centroid, m=np.zeros_like(centroid), v=np.zeros_like(centroid))


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return int(value)


def _positive_float(name: str, value: object) -> float:
    value = float(value)  # type: ignore[arg-type]
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite float > 0, got {value!r}")
    return value


class OpenAIES(Strategy):
    """OpenAI-ES (Salimans et al. 2017, arXiv:1703.03864) as evorobotpy runs it; ask/tell.

    Parameters
    ----------
    x0 : initial centroid, shape (n,).
    pairs : B, the number of antithetic pairs (evorobotpy's ``sampleSize``); ``popsize = 2B``.
    noise_std : sigma (``noiseStdDev``).
    stepsize : Adam step size (``stepsize``).
    wdecay : add 0.005 * c to the descent direction (``wdecay = 1``).
    seed : the run seed; the perturbations are a pure function of (seed, generation, pair).
    noise_mode : ``shared`` or ``reduce`` (:data:`NOISE_MODES`); the same run either way.

    Example, as a plain optimiser (fitness is maximised):

    >>> import numpy as np
    >>> es = OpenAIES(np.zeros(10), pairs=20, seed=3)
    >>> for _ in range(300):
    ...     X = es.ask()
    ...     info = es.tell(-np.sum(X**2, axis=1))
    >>> es.state.generation
    300
    >>> bool(np.linalg.norm(es.state.centroid) < 0.1)
    True
    """

    def __init__(self, x0: ArrayLike, pairs: int, noise_std: float = 0.02, stepsize: float = 0.01,
                 wdecay: bool = False, seed: int = 1, noise_mode: str = "shared"):
        centroid = np.array(x0, dtype=np.float64)
        if centroid.ndim != 1 or centroid.shape[0] == 0:
            raise ValueError(f"x0 must be a non-empty 1-D vector, got shape {centroid.shape}")
        if not np.isfinite(centroid).all():
            raise ValueError("x0 must be finite")
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or int(seed) < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.pairs = _positive_int("pairs", pairs)
        self.noise_std = _positive_float("noise_std", noise_std)
        self.stepsize = _positive_float("stepsize", stepsize)
        self.wdecay = bool(wdecay)
        if noise_mode not in NOISE_MODES:
            raise ValueError(f"noise_mode must be one of {', '.join(NOISE_MODES)}, got {noise_mode!r}")
        self.noise_mode = noise_mode
        self.seed = int(seed)
        self.nparams = centroid.shape[0]
        self.state = ESState.initial(centroid)
        #: the run's perturbations (:class:`evoseed.es.noise.PerturbationSource`)
        self.noise = PerturbationSource(self.seed, self.nparams)

    @property
    def popsize(self) -> int:
        return 2 * self.pairs

    # -- ask ---------------------------------------------------------------------------------

    def candidates(self, pair_ids: Iterable[int], out: np.ndarray | None = None) -> np.ndarray:
        """Candidates of the listed pairs for the generation about to run: (2 * len(pair_ids), n).

        Rows [c + sigma * eps_b, c - sigma * eps_b] for each b in the order listed; the rows of
        pair b are rows 2b and 2b + 1 of :meth:`ask`, bit for bit. One MPI rank calls this for
        its share; ``out`` (that shape, float64) is filled in place of a new array.
        """
        if not (type(pair_ids) is np.ndarray and pair_ids.ndim == 1 and pair_ids.dtype == np.int64):
            pair_ids = checked_pair_ids(pair_ids, self.pairs)  # the evaluator's int64 ranges: checked in the fill
        return self.noise.antithetic(self.state.generation + 1, pair_ids, self.state.centroid, self.noise_std, out=out,
                                     pairs_below=self.pairs)

    def candidate_builder(self):
        """``build(pair_ids, out)``: :meth:`candidates` of the generation about to run for int64 pair ids into a
        C-contiguous float64 ``out``, bit for bit, made once a phase (valid until :meth:`tell`)."""
        return self.noise.antithetic_builder(self.state.generation + 1, self.state.centroid, self.noise_std,
                                             self.pairs)

    def ask(self) -> np.ndarray:
        """All 2B candidates of the generation about to run, in candidate order: (2B, n)."""
        return self.candidates(range(self.pairs))

    def candidate(self, index: int) -> np.ndarray:
        """Candidate ``index`` (0 <= index < 2B) of the generation about to run: (n,)."""
        index = int(index)
        if not 0 <= index < self.popsize:
            raise ValueError(f"candidate index must be in [0, {self.popsize}), got {index}")
        eps_n = self.noise.pair(self.state.generation + 1, index // 2)
        if index % 2 == 0:
            return self.state.centroid + self.noise_std * eps_n
        return self.state.centroid - self.noise_std * eps_n

    # -- tell --------------------------------------------------------------------------------

    def _check_fitness(self, fitness: ArrayLike) -> np.ndarray:
        fitness_p = np.asarray(fitness, dtype=np.float64)
        if fitness_p.shape != (self.popsize,):
            raise ValueError(f"fitness must have shape ({self.popsize},) (2 * pairs, candidate "
                             f"order [+eps_0, -eps_0, +eps_1, ...]), got shape {fitness_p.shape}")
        return fitness_p

    def generalisation_candidate(self, fitness: ArrayLike, centroid_fitness: float | None) -> np.ndarray:
        """What evorobotpy tests for generalisation this generation (as :meth:`tell` chooses it).

        The centroid if ``centroid_fitness`` is strictly greater than the best sample fitness,
        else the best sample: the top of the stable ascending sort, i.e. of tied best samples
        the one with the *highest* index (evorobotpy's ``index[2B - 1]``). Returns a copy.
        """
        fitness_p = self._check_fitness(fitness)
        return self._test_candidate(fitness_p, int(ranked_pair_weights(fitness_p)[2]), centroid_fitness)

    def _test_candidate(self, fitness_p: np.ndarray, top: int, centroid_fitness: float | None) -> np.ndarray:
        best = fitness_p[top] if math.isfinite(fitness_p[top]) else -math.inf  # NaN ranked worst
        if centroid_fitness is not None and centroid_fitness > best:
            return self.state.centroid.copy()
        return self.candidate(top)

    def pair_weights(self, fitness: ArrayLike) -> np.ndarray:
        """w_b = u(+eps_b) - u(-eps_b) of the centred ranks u of ``fitness`` (NaN ranks worst): (B,),
        what :meth:`tell` weighs the perturbations by."""
        return ranked_pair_weights(self._check_fitness(fitness))[0]

    def tell(self, fitness: ArrayLike, centroid_fitness: float | None = None,
             share: RankShare | None = None) -> dict[str, Any]:
        """Finish the generation: what to test, best-so-far, ranks, gradient, Adam step; returns information.

        ``fitness`` has shape (2B,) in candidate order and is maximised. NaN counts as the worst
        value (it becomes -inf before ranking; it never becomes the best). If
        ``centroid_fitness`` is given, the centroid that produced these candidates enters the
        best-so-far after the samples, as in evorobotpy.

        Returned keys: ``test_candidate`` (:meth:`generalisation_candidate`, before the update),
        ``generation`` (the one just completed), ``weights`` (w_b, (B,)), ``utilities`` (u, (2B,)),
        ``nan_count``, ``best_index`` (candidate at the top of the ranking), ``best_sample_fitness``,
        ``mean_fitness`` (over non-NaN values).

        In the ``reduce`` noise mode the sum of weighted perturbations is formed over ``share`` (the pairs
        this rank evaluated first, and a sum over the ranks; alone: every pair here).
        """
        fitness_p = self._check_fitness(fitness)
        # the centred ranks' pair weights, NaN ranked worst; the top of the ranking; the first best sample
        w_b, u_p, top, first_best, nan_count = ranked_pair_weights(fitness_p)
        test_candidate = self._test_candidate(fitness_p, int(top), centroid_fitness)
        state = self.state
        generation = state.generation + 1
        c_n = state.centroid

        # Best so far over the samples in candidate order, strictly greater replaces: the result
        # of evorobotpy's sequential updateBest is the first index holding the maximum.
        if math.isfinite(fitness_p[first_best]) and fitness_p[first_best] > state.best_fitness:
            state.best_fitness = float(fitness_p[first_best])
            state.best_params = self.candidate(first_best)
        if centroid_fitness is not None:
            self.update_best(centroid_fitness, c_n)

        noise_sum = self._noise_sum(generation, w_b, share)
        # g = noise_sum / 2B, d = -g (+ 0.005 c), Adam, c + delta (adam.es_step); the centroid is a new
        # array: earlier copies of it stay valid
        state.centroid, state.m, state.v = es_step(c_n, state.m, state.v, generation, noise_sum, 2 * self.pairs,
                                                   WEIGHT_DECAY if self.wdecay else 0.0, self.stepsize)
        state.generation = generation

        finite_p = fitness_p if nan_count == 0 else fitness_p[np.isfinite(fitness_p)]
        return {
            "test_candidate": test_candidate,
            "generation": generation,
            "weights": w_b,
            "utilities": u_p,
            "nan_count": int(nan_count),
            "best_index": int(top),
            "best_sample_fitness": float(fitness_p[top]),
            "mean_fitness": float(finite_p.mean()) if finite_p.size else float("nan"),
        }

    def _noise_sum(self, generation: int, w_b: np.ndarray, share: RankShare | None) -> np.ndarray:
        """sum_b w_b eps_b, in the order of the pairs (``shared``: every pair regenerated here, element-wise
        in pair order, O(n) memory, the same sum whatever BLAS, threads or ranks do) or exactly (``reduce``:
        int64 sums of this rank's pairs, added over the ranks, then scaled back)."""
        if self.noise_mode == "shared":
            return self.noise.weighted_sum(generation, np.arange(self.pairs), w_b)
        share = share or RankShare.alone(self.pairs)
        here = share.pairs_here
        total = share.sum_over_ranks(self.noise.quantized_sum(generation, here, w_b[here]))
        return total.astype(np.float64) / float(2**philox.QUANTUM_BITS)
