"""Fitness shaping: centred ranks and antithetic pair weights.

Salimans et al. (2017), arXiv:1703.03864, section 2.2 ("fitness shaping ... a rank transformation")
and evorobotpy's ``bin/salimans.py``: the 2B fitnesses are sorted ascending, candidate of rank i
gets utility u = i / (2B - 1) - 0.5, so the utilities span exactly [-0.5, 0.5]. evorobotpy's
``ascendent_sort`` is a selection sort that keeps the first minimum it meets, so ties keep index
order: of equal fitnesses, the lower index gets the lower rank (a stable sort).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["centered_ranks", "pair_weights", "ranked_pair_weights"]


def centered_ranks(fitness: ArrayLike) -> np.ndarray:
    """Centred ranks of a 1-D fitness vector (maximised): float64, same shape, in [-0.5, 0.5].

    ``u[idx_of_rank_i] = i / (len - 1) - 0.5`` with ranks from a stable ascending sort. NaN is
    refused (its rank would be arbitrary); replace it with ``-inf`` first to rank it worst.
    """
    fitness_p = np.asarray(fitness, dtype=np.float64)
    if fitness_p.ndim != 1 or fitness_p.shape[0] < 2:
        raise ValueError(f"fitness must be 1-D with at least 2 values, got shape {fitness_p.shape}")
    if np.isnan(fitness_p).any():
        raise ValueError("fitness contains NaN; replace it (e.g. with -inf) before ranking")
    npop = fitness_p.shape[0]
    order_p = np.argsort(fitness_p, kind="stable")
    u_p = np.empty(npop, dtype=np.float64)
    # evorobotpy: utilities[index[i]] = i; utilities /= (2B - 1); utilities -= 0.5
    u_p[order_p] = np.arange(npop, dtype=np.float64) / (npop - 1) - 0.5
    return u_p


def pair_weights(u: ArrayLike) -> np.ndarray:
    """Weights of the antithetic pairs for candidates ordered [+eps_0, -eps_0, +eps_1, -eps_1, ...].

    ``w_b = u[2b] - u[2b + 1]`` (positive minus negative): shape (len(u) // 2,).
    """
    u_p = np.asarray(u, dtype=np.float64)
    if u_p.ndim != 1 or u_p.shape[0] % 2 != 0 or u_p.shape[0] == 0:
        raise ValueError(f"u must be 1-D with an even, non-zero length, got shape {u_p.shape}")
    w_b = u_p[0::2] - u_p[1::2]
    return w_b


def ranked_pair_weights(fitness: ArrayLike) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """(w_b, u_p, top, first_best, nan_count) of a (2B,) fitness vector, every non-finite value ranked
    worst (as -inf): ``pair_weights(centered_ranks(f))``, the centred ranks, the last index of the stable
    ascending sort (of tied best values the highest index), the first index of the best value, how many
    values are not finite. What one generation's tell needs, from one sort."""
    fitness_p = np.asarray(fitness, dtype=np.float64)
    finite_p = np.isfinite(fitness_p)
    ranked_p = np.where(finite_p, fitness_p, -np.inf)
    npop = ranked_p.shape[0]
    order_p = np.argsort(ranked_p, kind="stable")
    u_p = np.empty(npop)
    u_p[order_p] = np.arange(npop, dtype=np.float64) / (npop - 1) - 0.5
    return (pair_weights(u_p), u_p, int(order_p[-1]), int(np.argmax(ranked_p)),
            int(npop - np.count_nonzero(finite_p)))
