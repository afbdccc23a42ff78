"""CMA-ES (rank-one and rank-mu updates, cumulative step-size adaptation) on the shared seed; ask/tell.

Hansen & Ostermeier (2001), "Completely derandomized self-adaptation in evolution strategies",
Evolutionary Computation 9(2), and Hansen (2016), "The CMA evolution strategy: a tutorial",
arXiv:1604.00772, with the defaults and the restarts of Pagliuca, Milano & Nolfi (2020)
(PaoloP84/EfficacyModernES ``cmaes.py``; ``[ADAPT] algo = CMAES``). One generation, lambda candidates:

1. z_k ~ N(0, I) keyed (seed, g, k); y_k = B (D z_k); candidate k = m + sigma y_k.
2. Rank (descending); weights w_r = ln(mu + 1) - ln(r + 1) for the mu = floor(lambda / 2) best,
   normalised; mu_eff = 1 / sum w^2.
3. y_w = sum w_r y_r, z_w = sum w_r z_r;  m <- m + sigma y_w;
   p_s <- (1 - c_s) p_s + sqrt(c_s (2 - c_s) mu_eff) B z_w;
   h_s = ||p_s|| / sqrt(1 - (1 - c_s)^(2 g)) / chi_n < 1.4 + 2 / (n + 1);
   p_c <- (1 - c_c) p_c + h_s sqrt(c_c (2 - c_c) mu_eff) y_w;
   C <- (1 - c_cov) C + c_cov / mu_cov (p_c p_c^T + (1 - h_s) c_c (2 - c_c) C)
        + c_cov (1 - 1 / mu_cov) sum w_r y_r y_r^T;
   sigma <- sigma exp(c_s / d_s (||p_s|| / chi_n - 1));  (eigenvalues D^2, eigenvectors B) = eigh(C).
4. EfficacyModernES's restart: if sigma >= 10, or sum |C_ij| / n >= 100, or (sigma >= 5 and
   sum |C_ij| / n >= 20), then p_s = p_c = 0, C = B = D = I, sigma = sigma_0.

Defaults (EfficacyModernES, after Hansen's purecma): sigma_0 = 0.5, c_c = 4 / (n + 4),
c_s = (mu_eff + 2) / (n + mu_eff + 3), mu_cov = mu_eff,
c_cov = (1 / mu_cov) 2 / (n + 1.4)^2 + (1 - 1 / mu_cov) (2 mu_eff - 1) / ((n + 2)^2 + 2 mu_eff),
d_s = 1 + 2 max(0, sqrt((mu_eff - 1) / (n + 1)) - 1) + c_s,
chi_n = sqrt(n) (1 - 1 / (4 n) + 1 / (21 n^2)), lambda = ``sampleSize``. Two differences from
EfficacyModernES, both to Hansen's tutorial: h_s counts generations g (EfficacyModernES divides its
environment-step count by lambda), and the rank-mu term uses y = (x - m) / sigma (EfficacyModernES
leaves out the division by sigma).

Not pycma: pycma's ``tell`` accepts solutions made elsewhere, but its state is saved only by
pickling the whole object, which evoseed's checkpoints refuse (docs/strategies.md). The eigen
decomposition is numpy's ``eigh``, a deterministic LAPACK call every rank makes alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from .population import PopulationStrategy
from .strategy import StrategyState
from .xnes import log_weights

__all__ = ["CMAES", "CMAESState", "CMAParameters"]


@dataclass(frozen=True)
class CMAParameters:
    """The strategy parameters of CMA-ES for n parameters and lambda candidates (EfficacyModernES)."""

    nparams: int
    popsize: int

    @property
    def weights(self) -> np.ndarray:
        return log_weights(self.popsize)

    @property
    def mu_eff(self) -> float:
        w = self.weights
        return float(w.sum() ** 2 / (w * w).sum())

    @property
    def c_c(self) -> float:
        return 4.0 / (self.nparams + 4)

    @property
    def c_s(self) -> float:
        return (self.mu_eff + 2) / (self.nparams + self.mu_eff + 3)

    @property
    def c_cov(self) -> float:
        n, mu_cov, mu_eff = self.nparams, self.mu_eff, self.mu_eff
        return ((1 / mu_cov) * 2 / (n + 1.4) ** 2
                + (1 - 1 / mu_cov) * ((2 * mu_eff - 1) / ((n + 2) ** 2 + 2 * mu_eff)))

    @property
    def damping(self) -> float:
        return 1 + 2 * max(0.0, math.sqrt((self.mu_eff - 1) / (self.nparams + 1)) - 1) + self.c_s

    @property
    def chi_n(self) -> float:
        n = self.nparams
        return n ** 0.5 * (1 - 1.0 / (4.0 * n) + 1 / (21.0 * n ** 2))


def needs_restart(sigma: float, C: np.ndarray) -> bool:
    """EfficacyModernES's divergence test: sigma >= 10, or sum |C| / n >= 100, or both sigma >= 5 and >= 20."""
    size = float(np.abs(C).sum()) / C.shape[0]
    return sigma >= 10.0 or size >= 100.0 or (sigma >= 5.0 and size >= 20.0)


@dataclass
class CMAESState(StrategyState):
    """CMA-ES's state: mean (``centroid``), ``sigma``, ``cov`` (C), its ``eigvecs`` (B) and ``stds`` (D),
    the paths ``path_c`` and ``path_s``."""

    sigma: float = 0.5
    cov: np.ndarray | None = None
    eigvecs: np.ndarray | None = None
    stds: np.ndarray | None = None
    path_c: np.ndarray | None = None
    path_s: np.ndarray | None = None
    STRATEGY_ARRAYS: ClassVar[tuple[str, ...]] = ("cov", "eigvecs", "stds", "path_c", "path_s")
    STRATEGY_SCALARS: ClassVar[dict[str, type]] = {"sigma": float}

    @classmethod
    def initial(cls, x0: ArrayLike, sigma0: float) -> CMAESState:
        n = len(x0)
        return cls(centroid=np.array(x0, dtype=np.float64), sigma=float(sigma0), cov=np.eye(n), eigvecs=np.eye(n),
                   stds=np.ones(n), path_c=np.zeros(n), path_s=np.zeros(n))


class CMAES(PopulationStrategy):
    """CMA-ES (Hansen & Ostermeier 2001; Hansen 2016) with EfficacyModernES's defaults; maximises.

    >>> import numpy as np
    >>> es = CMAES(np.full(5, 2.0), popsize=10, seed=1)
    >>> for _ in range(120):
    ...     info = es.tell(-np.sum(es.ask() ** 2, axis=1))
    >>> bool(np.linalg.norm(es.state.centroid) < 1e-3)
    True
    """

    name = "CMAES"

    def __init__(self, x0: ArrayLike, popsize: int, seed: int = 1, sigma0: float = 0.5):
        super().__init__(x0, popsize, seed)
        self.sigma0 = float(sigma0)
        self.parameters = CMAParameters(self.nparams, self.popsize)
        self.state = CMAESState.initial(x0, self.sigma0)

    def candidate(self, index: int) -> np.ndarray:
        """m + sigma B (D z_k), z_k keyed (seed, g, k)."""
        s = self.state
        return s.centroid + s.sigma * (s.eigvecs @ (s.stds * self.noise_of(index)))

    def _update(self, X: np.ndarray, ranked_p: np.ndarray, order: np.ndarray) -> None:
        s, p, n = self.state, self.parameters, self.nparams
        generation = s.generation + 1
        w = p.weights
        top = [int(k) for r, k in enumerate(order) if w[r] != 0.0]
        w = w[:len(top)]
        Z = np.array([self.noise_of(k) for k in top])  # (mu, n), best first
        Y = (X[top] - s.centroid) / s.sigma           # (mu, n): y_r = (x_r - m) / sigma
        y_w, z_w = w @ Y, w @ Z
        mu_eff, c_s, c_c, c_cov = p.mu_eff, p.c_s, p.c_c, p.c_cov
        centroid = s.centroid + s.sigma * y_w
        path_s = (1 - c_s) * s.path_s + math.sqrt(c_s * (2 - c_s) * mu_eff) * (s.eigvecs @ z_w)
        norm_s = float(np.linalg.norm(path_s))
        h_s = float(norm_s / math.sqrt(1 - (1 - c_s) ** (2 * generation)) / p.chi_n < 1.4 + 2.0 / (n + 1))
        path_c = (1 - c_c) * s.path_c + h_s * math.sqrt(c_c * (2 - c_c) * mu_eff) * y_w
        cov = ((1 - c_cov) * s.cov
               + c_cov / mu_eff * (np.outer(path_c, path_c) + (1 - h_s) * c_c * (2 - c_c) * s.cov)
               + c_cov * (1 - 1 / mu_eff) * ((Y.T * w) @ Y))
        cov = 0.5 * (cov + cov.T)
        sigma = s.sigma * math.exp((c_s / p.damping) * (norm_s / p.chi_n - 1))
        s.centroid = centroid
        if needs_restart(sigma, cov):
            s.sigma, s.cov, s.eigvecs, s.stds = self.sigma0, np.eye(n), np.eye(n), np.ones(n)
            s.path_c, s.path_s = np.zeros(n), np.zeros(n)
            return
        eigvals, eigvecs = np.linalg.eigh(cov)
        s.sigma, s.cov, s.path_c, s.path_s = sigma, cov, path_c, path_s
        s.eigvecs, s.stds = eigvecs, np.sqrt(np.maximum(eigvals, 0.0))
