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

The keys and stream tags themselves are :mod:`evoseed.keys`; this module draws the perturbations
(docs/shared_seed.md).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from evoseed.es import philox
from evoseed.keys import NOISE, check_key

__all__ = ["perturbation", "PerturbationSource"]


@lru_cache(maxsize=64)
def _generation_key(seed: int, generation: int) -> tuple[int, int]:
    """The 128-bit Philox key of one generation's perturbations, hashed by SeedSequence.

    Pair b then reads the stream from counter (0, b, 0, 0), i.e. from b * 2**64: disjoint blocks.
    """
    words = np.random.SeedSequence([seed, NOISE, generation]).generate_state(2, np.uint64)
    return int(words[0]), int(words[1])


@lru_cache(maxsize=64)
def _generation_keys(seed: int, generation: int) -> np.ndarray:
    """:func:`_generation_key` as the compiled fills take it, uint64 (2,) (made once: every chunk builds
    candidates; shared, never written: writeable, so that it has the type of any other key array)."""
    return np.array(_generation_key(seed, generation), dtype=np.uint64)


#: the ziggurat tables the compiled normals read (:class:`evoseed.es.philox.Ziggurat`)
_ZIGGURAT = philox.ZIGGURAT


def perturbation(seed: int, generation: int, pair: int, nparams: int) -> np.ndarray:
    """eps ~ N(0, I) of antithetic pair ``pair`` in generation ``generation``: shape (nparams,), float64.

    The normals (:mod:`evoseed.es.philox`) of the Philox stream keyed by
    SeedSequence([seed, NOISE, generation]), its counter started at ``pair * 2**64``: a pure
    function of the three keys, rebuilt alone by any rank.
    """
    seed, generation, pair = check_key("seed", seed), check_key("generation", generation), check_key("pair", pair)
    nparams = check_key("nparams", nparams)
    return philox.normals(_generation_key(seed, generation), pair, nparams)


class PerturbationSource:
    """The perturbations of one run (the numbers of :func:`perturbation`), drawn in compiled code.

    ``weighted_sum`` forms sum_b w_b eps_b while drawing, without storing the eps: the gradient
    of the ES at O(n) memory, whatever the population.
    """

    def __init__(self, seed: int, nparams: int):
        self.seed = check_key("seed", seed)
        self.nparams = check_key("nparams", nparams)
        self._buffer = np.empty(philox._buffer_words(self.nparams), dtype=np.uint64)

    def pair(self, generation: int, pair: int) -> np.ndarray:
        key = _generation_keys(self.seed, generation)
        out = np.empty(self.nparams)
        philox.fill_normals(key, np.uint64(pair), out, self._buffer, _ZIGGURAT)
        return out

    def weighted_sum(self, generation: int, pairs: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """sum_j weights[j] * eps_{pairs[j]}, accumulated element-wise in the order of ``pairs``."""
        key = _generation_keys(self.seed, generation)
        out = np.zeros(self.nparams)
        philox.accumulate_weighted_normals(key, np.asarray(pairs, dtype=np.int64), np.asarray(weights, dtype=np.float64),
                                           out, self._buffer, _ZIGGURAT)
        return out

    def antithetic(self, generation: int, pairs: np.ndarray, centroid: np.ndarray, noise_std: float,
                   out: np.ndarray | None = None, pairs_below: int = 2**62) -> np.ndarray:
        """Rows [c + sigma eps_b, c - sigma eps_b] for each listed pair: (2 len(pairs), n); a ValueError
        naming them if some pair ids are outside [0, pairs_below).

        ``out`` (float64, C-contiguous, that shape) is filled and returned instead of a new array:
        a buffer kept from one generation to the next is not page-faulted in again each time.
        """
        pairs = np.asarray(pairs, dtype=np.int64)
        shape = (2 * len(pairs), self.nparams)
        if out is None:
            out = np.empty(shape)
        elif out.shape != shape or out.dtype.char != "d" or not out.flags.c_contiguous:
            raise ValueError(f"out must be a C-contiguous float64 array of shape {shape}")
        return self.antithetic_builder(generation, centroid, noise_std, pairs_below)(pairs, out)

    def antithetic_builder(self, generation: int, centroid: np.ndarray, noise_std: float, pairs_below: int):
        """``build(pairs, out)``: :meth:`antithetic` of this generation and centroid into ``out``, the same rows bit
        for bit, with the key, the centroid and the constants made once: each call is one compiled call (the
        evaluator builds a chunk's candidates this way; the Python of :meth:`antithetic` costs some 20 us cold
        after the kernel, every chunk). ``pairs``: an int64 array; ``out``: C-contiguous float64, (2 len(pairs), n)."""
        key = _generation_keys(self.seed, generation)
        centroid, noise_std, buf = np.ascontiguousarray(centroid, dtype=np.float64), float(noise_std), self._buffer
        zig = _ZIGGURAT

        def build(pairs: np.ndarray, out: np.ndarray) -> np.ndarray:
            if out.shape[0] != 2 * pairs.shape[0] or out.shape[1] != centroid.shape[0]:
                raise ValueError(f"out must have shape {(2 * pairs.shape[0], centroid.shape[0])}, got {out.shape}")
            if philox.fill_antithetic(key, pairs, pairs_below, centroid, noise_std, out, buf, zig) >= 0:
                raise ValueError(f"pair ids must be in [0, {pairs_below}), got "
                                 f"{pairs[(pairs < 0) | (pairs >= pairs_below)][:5].tolist()}")
            return out

        return build

    def quantized_sum(self, generation: int, pairs: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """sum_j round(weights[j] * eps_{pairs[j]} * 2**QUANTUM_BITS) as int64: exact, so partial
        sums from any split of the pairs add up to the same integers."""
        key = _generation_keys(self.seed, generation)
        out = np.zeros(self.nparams, dtype=np.int64)
        philox.accumulate_quantized_normals(key, np.asarray(pairs, dtype=np.int64), np.asarray(weights, dtype=np.float64),
                                            out, self._buffer, float(2**philox.QUANTUM_BITS), _ZIGGURAT)
        return out
