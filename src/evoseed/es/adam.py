"""Adam, as evorobotpy's ``bin/salimans.py`` applies it to the ES descent direction.

Kingma & Ba (2014), "Adam: A Method for Stochastic Optimization", arXiv:1412.6980, in the
"efficient" form of its section 2 (bias correction folded into the step size), which is the form
evorobotpy writes::

    a = stepsize * sqrt(1 - beta2^t) / (1 - beta1^t)
    m = beta1 * m + (1 - beta1) * d
    v = beta2 * v + (1 - beta2) * (d * d)
    delta = -a * m / (sqrt(v) + eps)

The operations below are written in exactly that order so that the results match evorobotpy's
formula to the last bit (for the same ``d``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["adam_step", "es_step"]


def adam_step(m: np.ndarray, v: np.ndarray, t: int, direction: np.ndarray, stepsize: float,
              beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8,
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Adam step on a descent ``direction`` (the parameters move by ``delta`` = against it).

    ``t`` is the 1-based number of this step. Pure: returns new arrays (delta, m, v) and leaves
    the inputs untouched.
    """
    if isinstance(t, bool) or int(t) != t or t < 1:
        raise ValueError(f"t is the 1-based step number and must be an int >= 1, got {t!r}")
    t = int(t)
    d = np.asarray(direction, dtype=np.float64)
    if d.shape != np.shape(m) or d.shape != np.shape(v):
        raise ValueError(f"direction, m and v must have the same shape, got {d.shape}, "
                         f"{np.shape(m)}, {np.shape(v)}")
    a = stepsize * math.sqrt(1.0 - beta2 ** t) / (1.0 - beta1 ** t)
    m = beta1 * m + (1.0 - beta1) * d
    v = beta2 * v + (1.0 - beta2) * (d * d)
    delta = -a * m / (np.sqrt(v) + eps)
    return delta, m, v


def es_step(centroid: np.ndarray, m: np.ndarray, v: np.ndarray, t: int, noise_sum: np.ndarray, popsize: int,
            decay: float, stepsize: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OpenAI-ES's whole step from the noise sum: g = noise_sum / popsize, d = -g + decay * c (``decay`` 0:
    d = -g), then :func:`adam_step`; returns (new centroid, m, v), new arrays."""
    d = -(np.asarray(noise_sum, dtype=np.float64) / popsize)
    if decay != 0.0:
        d = d + decay * centroid
    delta, m, v = adam_step(m, v, t, d, stepsize)
    return centroid + delta, m, v
