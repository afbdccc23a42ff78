"""Exponential natural evolution strategy (xNES), in EfficacyModernES's form; ask/tell.

Glasmachers, Schaul, Sun, Wierstra & Schmidhuber (2010), "Exponential natural evolution
strategies", GECCO 2010 (Algorithm 1), as Pagliuca, Milano & Nolfi (2020) run it on evorobotpy's
tasks (PaoloP84/EfficacyModernES, ``xnes.py``; ``[ADAPT] algo = xNES``). The search distribution
is N(mu, A A^T) with A = expm(L) for a symmetric L (the step size is folded into A):

1. s_k ~ N(0, I) keyed (seed, g, k); candidate k = mu + A s_k.
2. Rank the fitnesses (descending); the r-th best of the top m = floor(lambda / 2) gets
   u_r = (ln(m + 1) - ln(r + 1)) / sum, the others 0 (the CMA-ES weights, sum 1).
3. G = sum_k u_k s_k s_k^T - (sum_k u_k) I;  mu <- mu + eta_mu A sum_k u_k s_k;  L <- L + eta_A G;
   A <- expm(L). If sum |L_ij| / n >= 100, L is reset to L_0 (EfficacyModernES: to 0).

Defaults (EfficacyModernES): eta_mu = 1, eta_A = 0.5 min(1 / n, 1 / 4), L_0 = 0 (A_0 = I; ``sigma0``
gives L_0 = ln(sigma0) I, A_0 = sigma0 I, the paper's sigma_0 with B_0 = I),
lambda = ``sampleSize``. The paper multiplies A by expm(eta_A / 2 G) each generation; EfficacyModernES
adds eta_A G to the logarithm L, which agrees to first order; this module follows EfficacyModernES.
L stays symmetric, so expm(L) = V diag(exp(w)) V^T from numpy's ``eigh``: a deterministic LAPACK call
that every rank makes alike on the same numbers (docs/shared_seed.md). Memory and time are O(n^2) and
O(n^3) a generation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from .population import PopulationStrategy
from .strategy import StrategyState

__all__ = ["XNES", "XNESState", "log_weights", "xnes_cov_rate", "symmetric_expm", "XNES_RESET_SIZE"]

#: EfficacyModernES resets L to 0 when sum |L_ij| / n reaches this
XNES_RESET_SIZE = 100.0


def log_weights(popsize: int) -> np.ndarray:
    """Weights by rank (0 = best): ln(m + 1) - ln(r + 1) for r < m = floor(lambda / 2), 0 below, sum 1."""
    mu = popsize // 2
    w = np.zeros(popsize)
    w[:mu] = math.log(mu + 1) - np.log(np.arange(1, mu + 1))
    w[:mu] /= w[:mu].sum()
    return w


def xnes_cov_rate(nparams: int) -> float:
    """eta_A = 0.5 min(1 / n, 0.25) (EfficacyModernES ``covLearningRate``)."""
    return 0.5 * min(1.0 / nparams, 0.25)


def symmetric_expm(L: np.ndarray) -> np.ndarray:
    """expm(L) of a symmetric matrix: V diag(exp(w)) V^T with (w, V) = eigh(L)."""
    w, V = np.linalg.eigh(L)
    return (V * np.exp(w)) @ V.T


@dataclass
class XNESState(StrategyState):
    """xNES's state: the mean (``centroid``), the symmetric log-factor ``log_a`` and ``a`` = expm(log_a)."""

    log_a: np.ndarray | None = None
    a: np.ndarray | None = None
    STRATEGY_ARRAYS: ClassVar[tuple[str, ...]] = ("log_a", "a")


class XNES(PopulationStrategy):
    """xNES (Glasmachers et al. 2010) as EfficacyModernES runs it; fitness is maximised.

    >>> import numpy as np
    >>> es = XNES(np.full(4, 2.0), popsize=10, seed=1, cov_rate=0.1)
    >>> for _ in range(200):
    ...     info = es.tell(-np.sum(es.ask() ** 2, axis=1))
    >>> float(np.sum(es.state.centroid ** 2)) < 1e-4
    True
    """

    name = "xNES"

    def __init__(self, x0: ArrayLike, popsize: int, seed: int = 1, center_rate: float = 1.0,
                 cov_rate: float | None = None, sigma0: float = 1.0):
        super().__init__(x0, popsize, seed)
        self.center_rate = float(center_rate)
        self.cov_rate = xnes_cov_rate(self.nparams) if cov_rate is None else float(cov_rate)
        self.utilities = log_weights(self.popsize)
        if not (math.isfinite(sigma0) and sigma0 > 0):
            raise ValueError(f"xNES: sigma0 must be a finite number > 0, got {sigma0!r}")
        n = self.nparams
        #: the initial step size: A_0 = sigma0 I, L_0 = ln(sigma0) I (EfficacyModernES: 1, so L_0 = 0)
        self.sigma0 = float(sigma0)
        self.state = XNESState(centroid=np.array(x0, dtype=np.float64), log_a=math.log(self.sigma0) * np.eye(n),
                               a=self.sigma0 * np.eye(n))

    def candidate(self, index: int) -> np.ndarray:
        """mu + A s_k, s_k keyed (seed, g, k); one matrix-vector product per candidate."""
        return self.state.centroid + self.state.a @ self.noise_of(index)

    def _update(self, X: np.ndarray, ranked_p: np.ndarray, order: np.ndarray) -> None:
        state, n = self.state, self.nparams
        top = [int(k) for r, k in enumerate(order) if self.utilities[r] != 0.0]
        S = np.array([self.noise_of(k) for k in top])  # (m, n): the selected s_k, best first
        u = self.utilities[:len(top)]
        G = (S.T * u) @ S - u.sum() * np.eye(n)
        state.centroid = state.centroid + self.center_rate * (state.a @ (u @ S))
        log_a = state.log_a + self.cov_rate * G
        log_a = 0.5 * (log_a + log_a.T)  # symmetric to the last bit
        if np.abs(log_a).sum() / n >= XNES_RESET_SIZE:
            log_a = math.log(self.sigma0) * np.eye(n)  # back to L_0 (0 for the default sigma0 = 1)
        state.log_a = log_a
        state.a = symmetric_expm(log_a)
