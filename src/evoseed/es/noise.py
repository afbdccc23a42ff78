"""Shared-seed noise: every random draw is a pure function of integer keys.

The shared random seed strategy of Salimans et al. (2017), "Evolution Strategies as a Scalable
Alternative to Reinforcement Learning", arXiv:1703.03864, section 2.1: workers exchange fitness
scalars only, and each rebuilds any perturbation it needs from seeds it already knows.

evorobotpy draws all perturbations of a generation from one ``RandomState`` stream, so a
perturbation is defined by its *position* in that stream. Here a draw is instead keyed by
``(run seed, stream tag, *indices)`` through :class:`numpy.random.SeedSequence`, so any rank can
rebuild the perturbation of pair ``b`` in generation ``g`` alone, in any order, without drawing
the ones before it. The consequence the project relies on is that a run is bit-for-bit the same
whatever the number of workers.

Stream tags keep unrelated uses of one run seed apart:

=================  =====  ==========================================================
tag                value  keys that follow it
=================  =====  ==========================================================
``NOISE``          0      generation, pair
``EPISODES``       1      generation, episode (or generation, pair, sign, episode)
``GENERALISATION`` 2      episode
``TEST``           3      episode (``evoseed test``, not used in training)
``INIT``           4      (none): the initial centroid
=================  =====  ==========================================================
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence

import numpy as np

__all__ = ["NOISE", "EPISODES", "GENERALISATION", "TEST", "INIT", "keyed_rng", "perturbation", "perturbations"]

NOISE = 0
EPISODES = 1
GENERALISATION = 2
TEST = 3
INIT = 4


def _check_key(name: str, value: object) -> int:
    # bool is an int subclass; a True/False key is almost certainly a bug at the call site.
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} ({value!r})")
    value = int(value)
    if value < 0:
        raise ValueError(f"{name} must be non-negative, got {value}")
    return value


def keyed_rng(seed: int, stream: int, *indices: int) -> np.random.Generator:
    """A generator that is a pure function of ``(seed, stream, *indices)``.

    ``np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, stream, *indices])))``;
    all keys must be non-negative integers.
    """
    key = [_check_key("seed", seed), _check_key("stream", stream)]
    key += [_check_key(f"indices[{i}]", index) for i, index in enumerate(indices)]
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(key)))


def perturbation(seed: int, generation: int, pair: int, nparams: int) -> np.ndarray:
    """eps ~ N(0, I) of antithetic pair ``pair`` in generation ``generation``: shape (nparams,), float64."""
    nparams = _check_key("nparams", nparams)
    eps_n = keyed_rng(seed, NOISE, generation, pair).standard_normal(nparams)
    return eps_n


def perturbations(seed: int, generation: int, pairs: Sequence[int], nparams: int) -> np.ndarray:
    """The perturbations of the listed pairs stacked in the order given: shape (len(pairs), nparams)."""
    nparams = _check_key("nparams", nparams)
    pairs = list(pairs)
    eps_bn = np.empty((len(pairs), nparams), dtype=np.float64)
    for row, pair in enumerate(pairs):
        eps_bn[row] = perturbation(seed, generation, pair, nparams)
    return eps_bn
