"""Episodes of genotypes: compiled rollouts on the double pole (:mod:`.double_pole`) and in
Gymnasium environments (:mod:`.gym`), and the readable reference both are held equal to
(:mod:`.reference`). The only modules that call the compiled policy step."""

from __future__ import annotations

import numpy as np


class Rollout:
    """What a rollout offers besides ``items`` (one episode per item): whole genotypes.

    ``condition_ndim`` is the number of dimensions of one episode's condition (a start state (6,)
    or a reset seed ()).
    """

    condition_ndim = 0
    spec: np.ndarray

    def items(self, params_kn, conditions, item_genotype, item_condition, item_collect=None):
        """(returns (M,), steps (M,), statistics (collected items, 2 I + 1)): item i is one episode of
        genotype row ``item_genotype[i]`` under condition row ``item_condition[i]``; the raw
        observations of the items with ``item_collect`` are summed, one row per such item, in item
        order ([sum, sum of squares, count], docs/evorobotpy_policy.md section 3)."""
        raise NotImplementedError

    def stream(self, items: int, item_collect=None) -> ItemStream:
        """A phase of ``items`` items, fed chunk by chunk (:class:`ItemStream`); results at :meth:`ItemStream.finish`."""
        return ItemStream(self, items, item_collect)

    def collection(self, item_collect, items: int) -> tuple[np.ndarray, np.ndarray]:
        """(per-item flags, zeroed statistics rows: one per flagged item and one spare)."""
        from evoseed.policies.compiled import stats_size

        flags = np.zeros(items, dtype=np.bool_) if item_collect is None else np.asarray(item_collect, dtype=np.bool_)
        assert flags.shape == (items,), flags.shape
        return flags, np.zeros((int(flags.sum()) + 1, stats_size(self.spec)))

    def episodes(self, params_n: np.ndarray, conditions_e) -> tuple[np.ndarray, np.ndarray]:
        """Per-episode (returns (E,), steps (E,)) of one genotype."""
        conditions_e = np.asarray(conditions_e)
        E = conditions_e.shape[0]
        returns, steps, _ = self.items(np.asarray(params_n, dtype=np.float64)[None, :], conditions_e,
                                       np.zeros(E, dtype=np.int64), np.arange(E))
        return returns, steps

    def batch(self, params_kn: np.ndarray, conditions) -> tuple[np.ndarray, np.ndarray]:
        """Per-episode (returns, steps) of K genotypes, shapes (K, E); ``conditions`` holds E
        conditions (every genotype meets them) or K x E."""
        params_kn = np.asarray(params_kn, dtype=np.float64)
        K = params_kn.shape[0]
        conditions = np.asarray(conditions)
        row = self.condition_ndim
        if conditions.ndim == row + 1:
            conditions = np.broadcast_to(conditions, (K,) + conditions.shape)
        assert conditions.ndim == row + 2 and conditions.shape[0] == K, conditions.shape
        E = conditions.shape[1]
        flat = conditions.reshape((K * E,) + conditions.shape[2:])
        returns, steps, _ = self.items(params_kn, flat, np.repeat(np.arange(K), E), np.arange(K * E))
        return returns.reshape(K, E), steps.reshape(K, E)


class ItemStream:
    """One phase's items, fed in chunks of consecutive items, read back whole at the end.

    ``feed(lo, params_kn, conditions, item_genotype, item_condition)`` hands over items lo, lo + 1, ...
    (arguments as :meth:`Rollout.items`; ``item_key`` names each item's genotype across feeds, for
    rollouts that keep genotypes loaded); ``finish()`` returns the phase's (returns (items,), steps
    (items,), statistics rows of its collecting items in item order), defined for the items fed.
    This one runs each feed at once through ``items``; the lane kernel's keeps its lanes running
    from one feed to the next (:class:`evoseed.rollouts.lanes.LaneStream`). The caller may reuse
    ``params_kn`` once ``feed`` returns.
    """

    def __init__(self, rollout, items: int, item_collect=None, run_items=None):
        self._rollout = rollout
        self._items = run_items or rollout.items
        self.returns = np.empty(items)
        self.steps = np.empty(items, dtype=np.int64)
        self._collecting = None
        self.restart(item_collect)

    def restart(self, item_collect=None) -> None:
        """Ready for another phase of as many items, its buffers reused (a phase's set-up runs on
        every rank, so it costs what does not divide; docs/scaling.md). The caller has read the
        last phase's results."""
        if self._collecting is not False or item_collect is not None:
            # the statistics rows, one spare at the end (the kernels' scratch for items that do not collect)
            flags, self.stats = self._rollout.collection(item_collect, self.returns.size)
            self.rows = np.where(flags, np.cumsum(flags) - 1, -1).astype(np.int64)
            self._collecting = item_collect is not None
        self.returns.fill(np.nan)
        self.steps.fill(0)

    def feed(self, lo, params_kn, conditions, item_genotype, item_condition, item_key=None) -> None:
        hi = lo + len(item_genotype)
        rows = self.rows[lo:hi]
        returns, steps, stats = self._items(params_kn, conditions, item_genotype, item_condition, rows >= 0)
        self.returns[lo:hi], self.steps[lo:hi] = returns, steps
        self.stats[rows[rows >= 0]] = stats

    def finish(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.returns, self.steps, self.stats[:-1]
