"""One generation of OpenAI-ES, written to be read line by line (the role of pycma's purecma.py).

Salimans et al. (2017), "Evolution Strategies as a Scalable Alternative to Reinforcement
Learning", arXiv:1703.03864, as evorobotpy's ``bin/salimans.py`` runs it. This module uses no other
part of evoseed except the keyed noise, so that the tests can hold the fast path
(:class:`evoseed.es.openai_es.OpenAIES`) equal to it. It is not meant to be fast.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from evoseed.es.noise import perturbation

__all__ = ["reference_generation"]


def reference_generation(centroid: np.ndarray, m: np.ndarray, v: np.ndarray, generation: int,
                         fitness_fn: Callable[[np.ndarray], float], pairs: int, noise_std: float,
                         stepsize: float, wdecay: bool, seed: int,
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run generation number ``generation`` (1-based: also Adam's t) and return (centroid, m, v).

    ``fitness_fn(x)`` returns the fitness (maximised) of one parameter vector. NaN fitness counts
    as the worst value. The inputs are not modified.
    """
    n = len(centroid)
    B = pairs
    c = np.array(centroid, dtype=np.float64)

    # 1. Antithetic candidates c + sigma * eps_b, c - sigma * eps_b and their fitness.
    eps = [perturbation(seed, generation, b, n) for b in range(B)]
    fitness = []
    for b in range(B):
        fitness.append(float(fitness_fn(c + noise_std * eps[b])))
        fitness.append(float(fitness_fn(c - noise_std * eps[b])))
    fitness = [f if math.isfinite(f) else -math.inf for f in fitness]  # diverged: the worst

    # 2. Centred ranks: sort ascending (Python's sort is stable: ties keep index order),
    #    the candidate of rank i gets i / (2B - 1) - 0.5.
    order = sorted(range(2 * B), key=lambda i: fitness[i])
    utility = [0.0] * (2 * B)
    for rank, i in enumerate(order):
        utility[i] = rank / (2 * B - 1) - 0.5

    # 3. Pair weights (positive minus negative) and the gradient estimate (not divided by sigma).
    weight = [utility[2 * b] - utility[2 * b + 1] for b in range(B)]
    g = np.zeros(n)
    for b in range(B):
        g = g + weight[b] * eps[b]
    g = g / (2 * B)

    # 4. Descent direction, with optional weight decay.
    if wdecay:
        d = -g + 0.005 * c
    else:
        d = -g

    # 5. Adam, t = generation.
    beta1, beta2, epsilon = 0.9, 0.999, 1e-8
    t = generation
    a = stepsize * math.sqrt(1.0 - beta2 ** t) / (1.0 - beta1 ** t)
    m = beta1 * m + (1.0 - beta1) * d
    v = beta2 * v + (1.0 - beta2) * (d * d)
    c = c + (-a * m / (np.sqrt(v) + epsilon))
    return c, m, v
