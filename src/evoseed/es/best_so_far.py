"""What every strategy keeps the same way: evorobotpy's best-so-far genotypes, and checked pair ids.

evorobotpy's ``EvoAlgo.updateBest`` and ``updateBestg`` (bin/evoalgo.py): a fitness strictly greater
than the best so far replaces it, with a copy of the genotype (``bestS<seed>.npy``, ``bestgS<seed>.npy``).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["BestSoFar", "checked_pair_ids"]


def checked_pair_ids(pair_ids: Iterable[int], pairs: int) -> np.ndarray:
    """``pair_ids`` as an int64 array, each in [0, pairs); a ValueError naming the bad ones otherwise.
    An int64 array (the evaluator's ranges, every chunk) is checked without a Python loop."""
    if isinstance(pair_ids, np.ndarray) and pair_ids.dtype == np.int64 and pair_ids.ndim == 1:
        ids = pair_ids
    else:
        ids = np.array([int(b) for b in pair_ids], dtype=np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= pairs):
        raise ValueError(f"pair ids must be in [0, {pairs}), got {ids[(ids < 0) | (ids >= pairs)][:5].tolist()}")
    return ids


class BestSoFar:
    """The best-so-far updates of a strategy whose ``state`` has ``best_fitness``/``best_params`` and
    ``best_gen_fitness``/``best_gen_params``."""

    state: object

    def _replace_if_better(self, which: str, fitness: float, params: ArrayLike) -> bool:
        """Strictly greater replaces (evorobotpy's rule); stores a copy. True if replaced."""
        if fitness > getattr(self.state, f"{which}_fitness"):
            setattr(self.state, f"{which}_fitness", float(fitness))
            setattr(self.state, f"{which}_params", np.array(params, dtype=np.float64))
            return True
        return False

    def update_best(self, fitness: float, params: ArrayLike) -> bool:
        """evorobotpy's ``updateBest``: strictly greater replaces; stores a copy. True if replaced."""
        return self._replace_if_better("best", fitness, params)

    def update_best_generalisation(self, fitness: float, params: ArrayLike) -> bool:
        """evorobotpy's ``updateBestg`` (the ``bestgS<seed>.npy`` genotype); as :meth:`update_best`."""
        return self._replace_if_better("best_gen", fitness, params)
