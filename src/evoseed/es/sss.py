"""evorobotpy's stochastic steady-state strategy (SSS), on the shared seed; ask/tell.

Pagliuca, Milano & Nolfi (2018), "Maximizing adaptive power in neuroevolution", PLoS ONE 13(7):
e0198788, and Pagliuca, Milano & Nolfi (2020), "Efficacy of modern neuro-evolutionary strategies for
continuous control optimization", Frontiers in Robotics and AI 7:98; evorobotpy's ``bin/sss.py``
(``[ADAPT] algo = SSS``; Nolfi, "Behavioral and Cognitive Robotics", evorobotpy's docs). A population
of lambda individuals (``sampleSize``, even), all copies of the initial genotype at first. One generation:

1. evaluate every individual (all are evaluated anew each generation, parents too);
2. rank them (descending; ties: lower index first, evorobotpy's ``descendent_sort``);
3. the worse half is replaced: the individual ranked lambda/2 + i becomes the one ranked i plus
   sigma z_i, i < lambda / 2, z_i ~ N(0, I) keyed (seed, g, i); sigma = ``noiseStdDev`` (0.02).

There is no search distribution, so the "centroid" the evaluator also evaluates (and that
``centroidS<seed>.npy`` holds) is the best individual of the last generation (the initial genotype
before the first): its fitness on the new generation's episodes, one extra evaluation a generation.
The population is the state (lambda x n floats, in the checkpoint); the mutations are keyed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from .population import PopulationStrategy
from .strategy import StrategyState

__all__ = ["SSS", "SSSState"]


@dataclass
class SSSState(StrategyState):
    """SSS's state: the ``population`` (lambda, n); ``centroid`` is the best of the last generation."""

    population: np.ndarray | None = None
    STRATEGY_ARRAYS: ClassVar[tuple[str, ...]] = ("population",)


class SSS(PopulationStrategy):
    """evorobotpy's SSS (Pagliuca, Milano & Nolfi 2018); fitness is maximised.

    >>> import numpy as np
    >>> es = SSS(np.full(5, 1.0), popsize=20, seed=1, noise_std=0.1)
    >>> for _ in range(200):
    ...     info = es.tell(-np.sum(es.ask() ** 2, axis=1))
    >>> bool(np.linalg.norm(es.state.centroid) < 0.2)
    True
    """

    name = "SSS"

    def __init__(self, x0: ArrayLike, popsize: int, seed: int = 1, noise_std: float = 0.02):
        super().__init__(x0, popsize, seed)
        self.noise_std = float(noise_std)
        x = np.array(x0, dtype=np.float64)
        self.state = SSSState(centroid=x.copy(), population=np.tile(x, (self.popsize, 1)))

    def candidate(self, index: int) -> np.ndarray:
        """Individual ``index`` of the population (a copy)."""
        return self.state.population[index].copy()

    def _update(self, X: np.ndarray, ranked_p: np.ndarray, order: np.ndarray) -> None:
        half = self.popsize // 2
        population = X.copy()
        for i in range(half):
            population[order[half + i]] = X[order[i]] + self.noise_of(i) * self.noise_std
        self.state.population = population
        self.state.centroid = X[order[0]].copy()
