"""Separable natural evolution strategy (sNES), with EfficacyModernES's defaults; ask/tell.

Schaul, Glasmachers & Schmidhuber (2011), "High dimensions and heavy tails for natural evolution
strategies", GECCO 2011 (SNES, Algorithm 2), as Pagliuca, Milano & Nolfi (2020), "Efficacy of modern
neuro-evolutionary strategies for continuous control optimization" (PaoloP84/EfficacyModernES,
``snes.py``) run it on evorobotpy's tasks (``[ADAPT] algo = sNES``). One generation, lambda
candidates, a diagonal Gaussian N(mu, diag(sigma^2)):

1. s_k ~ N(0, I) keyed (seed, g, k); candidate k = mu + sigma * s_k (element-wise).
2. Rank the fitnesses (descending); the r-th best of the top floor(lambda / 2) gets the utility
   u_r proportional to (floor(lambda / 2) - r), normalised to sum 1; the others 0
   (EfficacyModernES's linear weights).
3. mu <- mu + eta_mu * sigma * sum_k u_k s_k;  sigma <- sigma * exp(eta_sigma / 2 * sum_k u_k (s_k^2 - 1)).

Defaults (EfficacyModernES): eta_mu = 1, eta_sigma = 0.6 (3 + ln n) / (3 sqrt n), sigma_0 = 1,
lambda = ``sampleSize``. EfficacyModernES adds sum_k u_k s_k to mu without the factor sigma; here mu
moves by sigma * sum_k u_k s_k as in the paper's Algorithm 2 (the two agree while sigma = 1).
All arithmetic is element-wise in a fixed order, so every rank computes the same bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from .population import PopulationStrategy
from .strategy import StrategyState

__all__ = ["SNES", "SNESState", "snes_utilities", "snes_sigma_rate"]


def snes_utilities(popsize: int) -> np.ndarray:
    """EfficacyModernES's sNES weights by rank (0 = best): (mu - r) / mu for r < mu = floor(lambda/2),
    0 below, normalised to sum 1: shape (popsize,)."""
    mu = popsize // 2
    u = np.zeros(popsize)
    u[:mu] = (mu - np.arange(mu)) / mu
    return u / u.sum()


def snes_sigma_rate(nparams: int) -> float:
    """eta_sigma = 0.6 (3 + ln n) / (3 sqrt n) (EfficacyModernES ``covLearningRate``)."""
    return 0.6 * (3.0 + math.log(nparams)) / 3.0 / math.sqrt(nparams)


@dataclass
class SNESState(StrategyState):
    """sNES's state: the mean (``centroid``) and the per-parameter standard deviations ``sigma``."""

    sigma: np.ndarray | None = None
    STRATEGY_ARRAYS: ClassVar[tuple[str, ...]] = ("sigma",)


class SNES(PopulationStrategy):
    """sNES (Schaul, Glasmachers & Schmidhuber 2011) as EfficacyModernES runs it; fitness is maximised.

    >>> import numpy as np
    >>> es = SNES(np.full(5, 3.0), popsize=10, seed=1)
    >>> for _ in range(150):
    ...     info = es.tell(-np.sum(es.ask() ** 2, axis=1))
    >>> bool(np.linalg.norm(es.state.centroid) < 0.01)
    True
    """

    name = "sNES"

    def __init__(self, x0: ArrayLike, popsize: int, seed: int = 1, sigma0: float = 1.0,
                 center_rate: float = 1.0, sigma_rate: float | None = None):
        super().__init__(x0, popsize, seed)
        self.center_rate = float(center_rate)
        self.sigma_rate = snes_sigma_rate(self.nparams) if sigma_rate is None else float(sigma_rate)
        self.utilities = snes_utilities(self.popsize)
        centroid = np.array(x0, dtype=np.float64)
        self.state = SNESState(centroid=centroid, sigma=np.full(self.nparams, float(sigma0)))

    def candidate(self, index: int) -> np.ndarray:
        """mu + sigma * s_k, s_k keyed (seed, g, k)."""
        return self.state.centroid + self.state.sigma * self.noise_of(index)

    def _update(self, X: np.ndarray, ranked_p: np.ndarray, order: np.ndarray) -> None:
        state = self.state
        grad_mu = np.zeros(self.nparams)
        grad_sigma = np.zeros(self.nparams)
        for r, k in enumerate(order):  # best first; the weights below the top half are 0
            if self.utilities[r] == 0.0:
                break
            s_n = self.noise_of(int(k))
            grad_mu = grad_mu + self.utilities[r] * s_n
            grad_sigma = grad_sigma + self.utilities[r] * (s_n * s_n - 1.0)
        state.centroid = state.centroid + self.center_rate * state.sigma * grad_mu
        state.sigma = state.sigma * np.exp(0.5 * self.sigma_rate * grad_sigma)
