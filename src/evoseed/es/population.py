"""What every population strategy here shares: its state's bookkeeping, ranking, bests, candidates.

The strategies of ``[ADAPT] algo = SSS | CMAES | xNES | sNES`` (:mod:`evoseed.es.sss`,
:mod:`evoseed.es.cmaes`, :mod:`evoseed.es.xnes`, :mod:`evoseed.es.snes`) run in the generation loop
of :mod:`evoseed.train` exactly as :class:`evoseed.es.OpenAIES` does: the evaluator asks for the
candidates of a rank's *pairs* (candidates 2b and 2b + 1), the centroid, and then tells the fitness
of all of them. A strategy of lambda candidates is seen by the evaluator as lambda / 2 pairs (lambda
must be even). Everything a rank needs to rebuild candidate k of generation g is the strategy's state
and the normals keyed (seed, g, k) (:class:`evoseed.es.noise.PerturbationSource`, counter k): only
fitness values travel (docs/shared_seed.md, docs/strategies.md).

Ranking follows evorobotpy's ``descendent_sort`` (bin/utils.py): descending fitness, and of equal
fitnesses the lower index first (a stable sort of -fitness). NaN or infinite fitness (a diverging
policy) ranks as the worst value, as in :class:`evoseed.es.OpenAIES`.

Linear algebra (matrix-vector products, ``eigh``) runs on one BLAS thread (threadpoolctl): the same
calls on the same numbers give the same bits on every rank, whatever the core count or the load, and
on a shared machine one thread is also the fastest (threads of several ranks would fight for cores).
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike
from threadpoolctl import ThreadpoolController

from .best_so_far import checked_pair_ids
from .noise import PerturbationSource
from .strategy import RankShare, Strategy, StrategyState

__all__ = ["PopulationStrategy", "descending_order", "nan_to_worst", "one_blas_thread"]

_BLAS: ThreadpoolController | None = None


def one_blas_thread():
    """A context in which BLAS runs on one thread (threadpoolctl), restored on exit.

    ``threadpoolctl.threadpool_limits`` finds the process's thread pools anew at every call (it reads
    the loaded libraries from /proc/self/maps): about 1.4 ms, several times a generation, more than a
    whole generation's linear algebra for a small network (DPNV's 52 parameters). The pools are found
    once here (numpy's BLAS is loaded when numpy is imported), then only their limits are set.
    """
    global _BLAS
    if _BLAS is None:
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def nan_to_worst(fitness_p: np.ndarray) -> tuple[np.ndarray, int]:
    """NaN and infinite fitness rank as -inf (the worst); returns (ranked fitness, their count)."""
    bad_p = ~np.isfinite(fitness_p)
    return np.where(bad_p, -np.inf, fitness_p), int(bad_p.sum())


def descending_order(fitness_p: np.ndarray) -> np.ndarray:
    """Candidate indices from the best to the worst; ties: lower index first (evorobotpy's descendent_sort)."""
    return np.argsort(-np.asarray(fitness_p, dtype=np.float64), kind="stable")


def check_population(name: str, popsize: object) -> int:
    """lambda as an even int >= 2 (the evaluator shares candidates out in pairs)."""
    if isinstance(popsize, bool) or not isinstance(popsize, numbers.Integral) or popsize < 2 or popsize % 2:
        raise ValueError(f"{name}: popsize must be an even int >= 2, got {popsize!r}")
    return int(popsize)


class PopulationStrategy(Strategy):
    """The ask/tell frame of a strategy of ``popsize`` candidates; subclasses define one generation.

    A subclass sets ``self.state`` (a :class:`evoseed.es.strategy.StrategyState`) and implements
    :meth:`candidate` (candidate k of the generation about to run, from the state and the keyed
    normals ``self.noise.pair(g, k)``) and :meth:`_update` (the strategy's update from the
    candidates' fitness). The rest (ask, the evaluator's pairs, tell's bookkeeping, bests) is here.
    """

    name: ClassVar[str] = ""
    state: StrategyState

    def __init__(self, x0: ArrayLike, popsize: int, seed: int):
        centroid = np.array(x0, dtype=np.float64)
        if centroid.ndim != 1 or centroid.shape[0] == 0 or not np.isfinite(centroid).all():
            raise ValueError(f"x0 must be a finite, non-empty 1-D vector, got shape {centroid.shape}")
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or int(seed) < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.popsize = check_population(self.name, popsize)
        self.seed = int(seed)
        self.nparams = centroid.shape[0]
        #: the run's keyed normals: candidate k of generation g reads counter k
        self.noise = PerturbationSource(self.seed, self.nparams)

    @property
    def pairs(self) -> int:
        """How the evaluator sees the population: popsize / 2 pairs of candidates (2b, 2b + 1)."""
        return self.popsize // 2

    # -- ask -------------------------------------------------------------------------------------

    def candidate(self, index: int) -> np.ndarray:
        raise NotImplementedError

    def noise_of(self, index: int) -> np.ndarray:
        """z_k ~ N(0, I) of candidate ``index`` in the generation about to run: keyed (seed, g, k)."""
        return self.noise.pair(self.state.generation + 1, index)

    def candidates(self, pair_ids: Iterable[int], out: np.ndarray | None = None) -> np.ndarray:
        """Candidates 2b and 2b + 1 of each listed pair b, in that order: (2 * len(pair_ids), n).

        Each row is built alone by :meth:`candidate`, so a rank's share is bit for bit the rows of
        :meth:`ask` whatever the share.
        """
        ids = checked_pair_ids(pair_ids, self.pairs)
        shape = (2 * len(ids), self.nparams)
        if out is None:
            out = np.empty(shape)
        elif out.shape != shape:
            raise ValueError(f"out must have shape {shape}, got {out.shape}")
        with one_blas_thread():
            for j, b in enumerate(ids):
                out[2 * j] = self.candidate(2 * b)
                out[2 * j + 1] = self.candidate(2 * b + 1)
        return out

    def candidate_builder(self):
        """``build(pair_ids, out)``: :meth:`candidates` into ``out`` (as OpenAI-ES's, for the evaluator)."""
        return lambda pair_ids, out: self.candidates(pair_ids, out=out)

    def ask(self) -> np.ndarray:
        """All candidates of the generation about to run: (popsize, n)."""
        with one_blas_thread():
            return np.array([self.candidate(k) for k in range(self.popsize)])

    # -- tell ------------------------------------------------------------------------------------

    def _check_fitness(self, fitness: ArrayLike) -> np.ndarray:
        fitness_p = np.asarray(fitness, dtype=np.float64)
        if fitness_p.shape != (self.popsize,):
            raise ValueError(f"fitness must have shape ({self.popsize},), got shape {fitness_p.shape}")
        return fitness_p

    def generalisation_candidate(self, fitness: ArrayLike, centroid_fitness: float | None) -> np.ndarray:
        """What is tested for generalisation this generation (as :meth:`tell` chooses it, before the
        update): the centroid if ``centroid_fitness`` beats the best sample (EfficacyModernES:
        ``centroidfit > fitness[0]``), else the best sample (the first of the descending sort). A copy."""
        ranked_p, _ = nan_to_worst(self._check_fitness(fitness))
        top = int(descending_order(ranked_p)[0])
        return self._test_candidate(ranked_p, top, centroid_fitness, lambda: self.candidates([top // 2])[top % 2])

    def _test_candidate(self, ranked_p: np.ndarray, top: int, centroid_fitness: float | None, best_sample):
        if centroid_fitness is not None and centroid_fitness > ranked_p[top]:
            return self.state.centroid.copy()
        return best_sample()  # built as the evaluator built it (one BLAS thread)

    def tell(self, fitness: ArrayLike, centroid_fitness: float | None = None,
             share: RankShare | None = None) -> dict[str, Any]:
        """Finish the generation: what to test for generalisation, best-so-far (samples in candidate
        order, then the centroid), the strategy's update, the generation count. Returns
        ``test_candidate``, ``generation``, ``nan_count``, ``best_index``, ``best_sample_fitness``,
        ``mean_fitness`` (over finite values), ``order``. ``share`` is not used: every rank rebuilds
        every candidate."""
        fitness_p = self._check_fitness(fitness)
        ranked_p, nan_count = nan_to_worst(fitness_p)
        state = self.state
        X = self.ask()  # every candidate, rebuilt here from the state and the keyed normals
        order = descending_order(ranked_p)
        test_candidate = self._test_candidate(ranked_p, int(order[0]), centroid_fitness, lambda: X[order[0]].copy())
        first_best = int(np.argmax(ranked_p))  # evorobotpy's updateBest in candidate order
        if ranked_p[first_best] > state.best_fitness:
            state.best_fitness = float(ranked_p[first_best])
            state.best_params = X[first_best].copy()
        if centroid_fitness is not None:
            self.update_best(centroid_fitness, state.centroid)
        with one_blas_thread():
            self._update(X, ranked_p, order)
        state.generation += 1
        finite_p = fitness_p[np.isfinite(fitness_p)]
        return {"test_candidate": test_candidate, "generation": state.generation, "nan_count": nan_count,
                "best_index": int(order[0]), "best_sample_fitness": float(fitness_p[order[0]]), "order": order,
                "mean_fitness": float(finite_p.mean()) if finite_p.size else float("nan")}

    def _update(self, X: np.ndarray, ranked_p: np.ndarray, order: np.ndarray) -> None:
        """The strategy's update from the candidates ``X`` (popsize, n), their fitness (NaN as -inf)
        and the descending ``order``; ``self.state.generation`` is still the one before."""
        raise NotImplementedError
