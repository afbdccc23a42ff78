"""One generation of SSS, sNES, xNES and CMA-ES, written to be read line by line (as purecma.py is).

The same algorithms as :mod:`evoseed.es.sss`, :mod:`evoseed.es.snes`, :mod:`evoseed.es.xnes` and
:mod:`evoseed.es.cmaes` (whose docstrings cite the papers and give the defaults), in plain numpy and
plain loops, with nothing of evoseed but the keyed noise: ``perturbation(seed, g, k, n)`` is z_k of
candidate k in generation g. The tests hold the ask/tell objects equal to these functions. Each
function takes the state before generation ``g`` (1-based), a ``fitness_fn`` (maximised; NaN counts
as the worst) and returns the new state; it copies its inputs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from evoseed.es.noise import perturbation

__all__ = ["reference_sss", "reference_snes", "reference_xnes", "reference_cmaes"]

Fitness = Callable[[np.ndarray], float]


def _ranked(fitness_fn: Fitness, X: list[np.ndarray]) -> list[int]:
    """Indices of X from the best to the worst (ties: lower index first; NaN the worst)."""
    f = [float(fitness_fn(x)) for x in X]
    f = [v if math.isfinite(v) else -math.inf for v in f]
    return sorted(range(len(X)), key=lambda k: -f[k])  # Python's sort is stable


def reference_sss(population: np.ndarray, g: int, fitness_fn: Fitness, noise_std: float, seed: int):
    """SSS (evorobotpy bin/sss.py): returns (population, best individual of this generation)."""
    lam, n = population.shape
    X = [population[k].copy() for k in range(lam)]
    order = _ranked(fitness_fn, X)
    new = [x.copy() for x in X]
    for i in range(lam // 2):
        new[order[lam // 2 + i]] = X[order[i]] + perturbation(seed, g, i, n) * noise_std
    return np.array(new), X[order[0]].copy()


def reference_snes(mu: np.ndarray, sigma: np.ndarray, g: int, fitness_fn: Fitness, popsize: int, seed: int):
    """sNES (Schaul et al. 2011, Algorithm 2; EfficacyModernES's weights and rates): returns (mu, sigma)."""
    n = len(mu)
    eta_mu, eta_sigma = 1.0, 0.6 * (3.0 + math.log(n)) / 3.0 / math.sqrt(n)
    s = [perturbation(seed, g, k, n) for k in range(popsize)]
    X = [mu + sigma * s[k] for k in range(popsize)]
    order = _ranked(fitness_fn, X)
    m = popsize // 2
    u = [(m - r) / m for r in range(m)]              # linear weights of the m best
    u = [ur / sum(u) for ur in u]
    grad_mu, grad_sigma = np.zeros(n), np.zeros(n)
    for r in range(m):
        k = order[r]
        grad_mu = grad_mu + u[r] * s[k]
        grad_sigma = grad_sigma + u[r] * (s[k] * s[k] - 1.0)
    mu = mu + eta_mu * sigma * grad_mu
    sigma = sigma * np.exp(0.5 * eta_sigma * grad_sigma)
    return mu, sigma


def _symmetric_expm(L: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(L)
    return V @ np.diag(np.exp(w)) @ V.T


def reference_xnes(mu: np.ndarray, log_a: np.ndarray, g: int, fitness_fn: Fitness, popsize: int, seed: int):
    """xNES (Glasmachers et al. 2010, in EfficacyModernES's form): returns (mu, log_a)."""
    n = len(mu)
    eta_mu, eta_a = 1.0, 0.5 * min(1.0 / n, 0.25)
    A = _symmetric_expm(log_a)
    s = [perturbation(seed, g, k, n) for k in range(popsize)]
    X = [mu + A @ s[k] for k in range(popsize)]
    order = _ranked(fitness_fn, X)
    m = popsize // 2
    u = [math.log(m + 1) - math.log(r + 1) for r in range(m)]
    u = [ur / sum(u) for ur in u]
    G = -sum(u) * np.eye(n)
    grad_mu = np.zeros(n)
    for r in range(m):
        k = order[r]
        G = G + u[r] * np.outer(s[k], s[k])
        grad_mu = grad_mu + u[r] * s[k]
    mu = mu + eta_mu * A @ grad_mu
    log_a = log_a + eta_a * G
    if np.abs(log_a).sum() / n >= 100.0:
        log_a = np.zeros((n, n))
    return mu, log_a


def reference_cmaes(mean: np.ndarray, sigma: float, C: np.ndarray, p_c: np.ndarray, p_s: np.ndarray, g: int,
                    fitness_fn: Fitness, popsize: int, seed: int, sigma0: float = 0.5):
    """CMA-ES (Hansen 2016 tutorial; EfficacyModernES's defaults and restart): returns (mean, sigma, C, p_c, p_s).

    B and D are recomputed here from C (the fast object keeps them in its state)."""
    n = len(mean)
    m = popsize // 2
    w = [math.log(m + 1) - math.log(r + 1) for r in range(m)]
    w = [wr / sum(w) for wr in w]
    mu_eff = 1.0 / sum(wr * wr for wr in w)
    c_c = 4.0 / (n + 4)
    c_s = (mu_eff + 2) / (n + mu_eff + 3)
    c_cov = (1 / mu_eff) * 2 / (n + 1.4) ** 2 + (1 - 1 / mu_eff) * (2 * mu_eff - 1) / ((n + 2) ** 2 + 2 * mu_eff)
    d_s = 1 + 2 * max(0.0, math.sqrt((mu_eff - 1) / (n + 1)) - 1) + c_s
    chi_n = n ** 0.5 * (1 - 1 / (4 * n) + 1 / (21 * n ** 2))

    eigvals, B = np.linalg.eigh(C)
    D = np.sqrt(np.maximum(eigvals, 0.0))
    z = [perturbation(seed, g, k, n) for k in range(popsize)]
    X = [mean + sigma * (B @ (D * z[k])) for k in range(popsize)]
    order = _ranked(fitness_fn, X)

    y_w, z_w, rank_mu = np.zeros(n), np.zeros(n), np.zeros((n, n))
    for r in range(m):
        k = order[r]
        y = (X[k] - mean) / sigma
        y_w = y_w + w[r] * y
        z_w = z_w + w[r] * z[k]
        rank_mu = rank_mu + w[r] * np.outer(y, y)
    mean = mean + sigma * y_w
    p_s = (1 - c_s) * p_s + math.sqrt(c_s * (2 - c_s) * mu_eff) * (B @ z_w)
    h_s = np.linalg.norm(p_s) / math.sqrt(1 - (1 - c_s) ** (2 * g)) / chi_n < 1.4 + 2 / (n + 1)
    p_c = (1 - c_c) * p_c + h_s * math.sqrt(c_c * (2 - c_c) * mu_eff) * y_w
    C = ((1 - c_cov) * C + c_cov / mu_eff * (np.outer(p_c, p_c) + (1 - h_s) * c_c * (2 - c_c) * C)
         + c_cov * (1 - 1 / mu_eff) * rank_mu)
    sigma = sigma * math.exp((c_s / d_s) * (np.linalg.norm(p_s) / chi_n - 1))
    size = np.abs(C).sum() / n
    if sigma >= 10 or size >= 100 or (sigma >= 5 and size >= 20):  # EfficacyModernES's restart
        return mean, sigma0, np.eye(n), np.zeros(n), np.zeros(n)
    return mean, sigma, C, p_c, p_s
