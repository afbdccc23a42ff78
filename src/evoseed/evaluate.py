"""One generation's evaluations, shared out over the ranks and gathered back in order.

Turns (centroid, pair ids, episode keys) into fitness values via the kernel. Each rank evaluates
its share (:mod:`evoseed.schedule`) of the episodes of the 2B candidates *and* of the centroid,
then of the generalisation test; one collective per phase moves the numbers (with each rank's
compute time, so the waiting can be told apart from the communication). The initial states of
episodes are pure functions of keys (DESIGN.md section 4):

- ``sameenvcond = 1``: every candidate and the centroid of generation g meet the states keyed
  (seed, EPISODES, g);
- ``sameenvcond = 0``: candidate (b, sign) meets (seed, EPISODES, g, b, sign), the centroid
  (seed, EPISODES, g);
- the generalisation test always uses (seed, GENERALISATION): the same episodes every generation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from evoseed.es import noise, philox
from evoseed.schedule import SPLITS, split_episodes
from evoseed.task import Task


@dataclass
class PhaseTimes:
    """Seconds one rank spent in a phase: its own work, waiting for the slowest, moving data."""

    noise: float = 0.0
    evaluate: float = 0.0
    wait: float = 0.0
    comm: float = 0.0


@dataclass
class SampleResults:
    fitness: np.ndarray  # (2B,), candidate order [+eps_0, -eps_0, +eps_1, ...]
    centroid_fitness: float
    steps: int
    times: PhaseTimes = field(default_factory=PhaseTimes)
    rank_compute: np.ndarray | None = None  # (size,) seconds of work per rank
    stop_requested: bool = False  # some rank was asked to stop (SIGINT/SIGTERM): all stop after this generation


def _split_wait(exchange: float, compute_r: np.ndarray, rank: int) -> tuple[float, float]:
    """(wait, comm): time in the collective spent waiting for the slowest rank, and the rest."""
    wait = float(compute_r.max() - compute_r[rank])
    return wait, max(exchange - wait, 0.0)


#: ``noise_mode = auto`` picks ``reduce`` from this many parameters on (a property of the
#: config, never of the number of ranks, so that the run stays the same for any number of ranks).
REDUCE_FROM_NPARAMS = 500_000
#: candidates are built and evaluated in chunks of at most this many bytes of parameters
CANDIDATE_BYTES = 128 * 2**20


def resolve_noise_mode(mode: str, nparams: int) -> str:
    """``shared``: every rank rebuilds every perturbation (the classic shared-seed strategy);
    ``reduce``: each rank sums its own pairs' weighted noise, one exact integer Allreduce
    combines the sums. ``auto``: ``reduce`` for large networks."""
    if mode == "auto":
        return "reduce" if nparams >= REDUCE_FROM_NPARAMS else "shared"
    return mode


def resolve_split(split: str) -> str:
    """``auto`` is ``dynamic`` (measured: the least waiting, README.md), in either noise mode."""
    return "dynamic" if split == "auto" else split


def reduced_noise_sum(evaluator, es, pairs: np.ndarray):
    """``noise_sum`` of the reduce mode: this rank sums the quantised weighted noise of ``pairs``
    (exact int64), one Allreduce adds the ranks' sums; any partition of the pairs over the ranks
    gives the same integers. Times land in ``evaluator.last_noise_sum_times``."""

    def reduced(generation: int, w_b: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        local = es._noise.quantized_sum(generation, pairs, w_b[pairs])
        t1 = time.perf_counter()
        total = evaluator.comm.allreduce_sum_int64(local)
        evaluator.last_noise_sum_times = (t1 - t0, time.perf_counter() - t1)
        return total.astype(np.float64) / float(2**philox.QUANTUM_BITS)

    return reduced


def values_sent_per_rank(pairs: int, episodes: int, nttrials: int, size: int, split: str) -> float:
    """Mean float64 values a rank sends in a generation's collectives on one node (both phases;
    the reduce mode's noise sum and the periodic checksum come on top)."""
    from evoseed.schedule import guided_chunks, split_episodes

    if split == "dynamic":  # per phase: its message size, chunk count, chunk ids, returns, 3 numbers
        phases = ((2 * pairs + 1) * episodes, nttrials)
        chunks = sum(len(guided_chunks(0, n, size)) - 1 for n in phases if n)
        return (sum(phases) + chunks) / size + 5 * sum(1 for n in phases if n)
    shares = SPLITS[split](pairs, episodes, size)
    blocks = split_episodes(nttrials, size)
    return float(np.mean([s.size + 3 + (len(b) + 2 if nttrials else 0) for s, b in zip(shares, blocks)]))


def make_evaluator(task: Task, seed: int, comm, noise_mode: str = "shared", split: str = "auto"):
    """The evaluator of a run: :class:`GenerationEvaluator` (static splits) or
    :class:`evoseed.evaluate_dynamic.DynamicEvaluator`."""
    split = resolve_split(split)
    if split == "dynamic":
        from evoseed.evaluate_dynamic import DynamicEvaluator

        return DynamicEvaluator(task, seed, comm, noise_mode)
    return GenerationEvaluator(task, seed, comm, noise_mode, split)


class Evaluator:
    """What every evaluator of a run holds: the task, the keys, this rank's communicator, the
    config's sizes, and the reduce mode's last (noise, comm) seconds."""

    def __init__(self, task: Task, seed: int, comm, noise_mode: str):
        config = task.config
        self.task = task
        self.seed = seed
        self.comm = comm
        self.pairs = config.adapt.pairs
        self.ntrials = config.policy.ntrials
        self.nttrials = config.policy.nttrials
        self.same_conditions = bool(config.adapt.sameenvcond)
        self.noise_mode = noise_mode
        self.last_noise_sum_times = (0.0, 0.0)

    def close(self) -> None:
        """Release what the evaluator holds (collective: every rank at the same point)."""


class GenerationEvaluator(Evaluator):
    """Evaluates the samples, the centroid and the generalisation test of a run on this rank.

    A static split, fixed for the run: ``pairs`` (the one ``noise_mode = reduce`` needs) gives each
    rank whole pairs, so it builds only its own candidates; ``episodes`` deals out single episodes.
    The default in shared mode is the dynamic split (:mod:`evoseed.evaluate_dynamic`).
    """

    def __init__(self, task: Task, seed: int, comm, noise_mode: str = "shared", split: str = "pairs"):
        super().__init__(task, seed, comm, noise_mode)
        assert not (noise_mode == "reduce" and split != "pairs"), "checked by train._setup"
        self.split = split
        self.shares = SPLITS[split](self.pairs, self.ntrials, comm.size)
        self.mine = self.shares[comm.rank]
        self.sample_counts = [s.size + 3 for s in self.shares]  # + steps, compute seconds, stop flag
        # row of each genotype index (candidate c, centroid 2B) in this rank's parameter table
        self._row = np.full(2 * self.pairs + 1, -1, dtype=np.int64)
        for j, b in enumerate(self.mine.pairs):
            self._row[2 * b], self._row[2 * b + 1] = 2 * j, 2 * j + 1
        self._row[2 * self.pairs] = 2 * len(self.mine.pairs)
        self._item_rows = self._row[self.mine.item_genotype]
        assert np.all(self._item_rows >= 0)
        # chunks of own pairs whose candidates fit in CANDIDATE_BYTES, and the items of each chunk
        per_chunk = max(1, CANDIDATE_BYTES // (2 * 8 * task.nparams))
        npairs = len(self.mine.pairs)
        self._chunks = []
        for start in range(0, npairs, per_chunk):
            stop = min(start + per_chunk, npairs)
            items = np.flatnonzero((self._item_rows >= 2 * start) & (self._item_rows < 2 * stop))
            self._chunks.append((self.mine.pairs[start:stop], items, self._item_rows[items] - 2 * start))
        self._centroid_items = np.flatnonzero(self._item_rows == 2 * npairs)
        self._buffer = np.empty((2 * min(per_chunk, max(npairs, 1)), task.nparams))  # kept: no page faults
        self.gen_blocks = split_episodes(self.nttrials, comm.size)
        self.gen_counts = [len(b) + 2 for b in self.gen_blocks]
        self.gen_states = task.episode_conditions(seed, noise.GENERALISATION, episodes=self.nttrials)

    def _state_table(self, generation: int) -> tuple[np.ndarray, np.ndarray]:
        """Initial states this rank needs and, per item, the row of its state."""
        E = self.ntrials
        centroid_states = self.task.episode_conditions(self.seed, noise.EPISODES, generation, episodes=E)
        if self.same_conditions:
            return centroid_states, self.mine.item_episode
        own = [self.task.episode_conditions(self.seed, noise.EPISODES, generation, int(b), sign, episodes=E)
               for b in self.mine.pairs for sign in (0, 1)]
        table = np.concatenate(own + [centroid_states])
        return table, self._item_rows * E + self.mine.item_episode

    def samples_and_centroid(self, es, stop: bool = False) -> SampleResults:
        """Fitness of all 2B candidates and of the centroid of the generation about to run.

        ``stop`` (this rank received a stop signal) travels with the results, so that every rank
        learns of it in the same generation and they all stop together.
        """
        generation = es.state.generation + 1
        t0 = time.perf_counter()
        table, item_state = self._state_table(generation)
        returns = np.empty(self.mine.size)
        steps = np.empty(self.mine.size, dtype=np.int64)
        building = 0.0
        for pairs, items, rows in self._chunks:
            tb = time.perf_counter()
            params_kn = es.candidates(pairs, out=self._buffer[:2 * len(pairs)])
            building += time.perf_counter() - tb
            returns[items], steps[items] = self.task.items(params_kn, table, rows, item_state[items])
        c_items = self._centroid_items
        returns[c_items], steps[c_items] = self.task.items(es.state.centroid[None, :], table,
                                                           np.zeros(len(c_items), dtype=np.int64), item_state[c_items])
        t2 = time.perf_counter()
        t1 = t0 + building
        local = np.concatenate([returns, [steps.sum(), t2 - t0, float(stop)]])
        gathered = self.comm.allgather_vectors(local, self.sample_counts)
        t3 = time.perf_counter()

        returns_ce = np.empty((2 * self.pairs + 1, self.ntrials))
        compute_r = np.empty(self.comm.size)
        steps_total = 0
        stop_requested = False
        offset = 0
        for r, share in enumerate(self.shares):
            returns_ce[share.item_genotype, share.item_episode] = gathered[offset:offset + share.size]
            steps_total += int(gathered[offset + share.size])
            compute_r[r] = gathered[offset + share.size + 1]
            stop_requested |= gathered[offset + share.size + 2] != 0.0
            offset += share.size + 3
        fitness = returns_ce[:-1].mean(axis=1)
        wait, comm = _split_wait(t3 - t2, compute_r, self.comm.rank)
        times = PhaseTimes(noise=t1 - t0, evaluate=t2 - t1, wait=wait, comm=comm)
        return SampleResults(fitness, float(returns_ce[-1].mean()), steps_total, times, compute_r, stop_requested)

    def noise_sum(self, es):
        """The ``noise_sum`` for :meth:`OpenAIES.tell` in ``reduce`` mode (None in ``shared`` mode)."""
        if self.noise_mode != "reduce":
            return None
        return reduced_noise_sum(self, es, self.mine.pairs)

    def generalisation(self, params_n: np.ndarray) -> tuple[float, int, PhaseTimes, np.ndarray]:
        """(mean return, steps, times, per-rank compute seconds) of the generalisation test of ``params_n``."""
        block = self.gen_blocks[self.comm.rank]
        t0 = time.perf_counter()
        returns, steps = self.task.episodes(params_n, self.gen_states[block])
        t1 = time.perf_counter()
        gathered = self.comm.allgather_vectors(np.concatenate([returns, [steps.sum(), t1 - t0]]), self.gen_counts)
        t2 = time.perf_counter()
        all_returns = np.empty(self.nttrials)
        compute_r = np.empty(self.comm.size)
        total_steps = 0
        offset = 0
        for r, b in enumerate(self.gen_blocks):
            all_returns[b] = gathered[offset:offset + len(b)]
            total_steps += int(gathered[offset + len(b)])
            compute_r[r] = gathered[offset + len(b) + 1]
            offset += len(b) + 2
        wait, comm = _split_wait(t2 - t1, compute_r, self.comm.rank)
        return float(all_returns.mean()), total_steps, PhaseTimes(evaluate=t1 - t0, wait=wait, comm=comm), compute_r
