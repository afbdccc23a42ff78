"""One generation's evaluations, shared out over the ranks and gathered back in order.

Turns (centroid, pair ids, episode keys) into fitness values via the kernel. Each rank evaluates
its share (:mod:`evoseed.schedule`) of the 2B candidates *and* of the centroid's and the
generalisation test's episodes; one collective per phase moves the numbers. The initial states
of episodes are pure functions of keys (DESIGN.md section 4):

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

from evoseed.es import noise
from evoseed.schedule import split_episodes, split_generation
from evoseed.task import Task, episode_states


@dataclass
class SampleResults:
    fitness: np.ndarray  # (2B,), candidate order [+eps_0, -eps_0, +eps_1, ...]
    centroid_fitness: float
    steps: int
    timings: dict = field(default_factory=dict)


class GenerationEvaluator:
    """Evaluates the samples, the centroid and the generalisation test of a run on this rank."""

    def __init__(self, task: Task, seed: int, comm):
        config = task.config
        self.task = task
        self.seed = seed
        self.comm = comm
        self.pairs = config.adapt.pairs
        self.ntrials = config.policy.ntrials
        self.nttrials = config.policy.nttrials
        self.same_conditions = bool(config.adapt.sameenvcond)
        self.shares = split_generation(self.pairs, self.ntrials, self.ntrials, comm.size)
        self.mine = self.shares[comm.rank]
        self.sample_counts = [s.result_count() + 1 for s in self.shares]  # + 1: the rank's step count
        self.gen_blocks = split_episodes(self.nttrials, comm.size)
        self.gen_counts = [len(b) + 1 for b in self.gen_blocks]
        self.gen_states = episode_states(seed, noise.GENERALISATION, episodes=self.nttrials)

    def _candidate_states(self, generation: int):
        if self.same_conditions:
            return episode_states(self.seed, noise.EPISODES, generation, episodes=self.ntrials)
        return np.stack([episode_states(self.seed, noise.EPISODES, generation, int(b), sign, episodes=self.ntrials)
                         for b in self.mine.pairs for sign in (0, 1)])

    def samples_and_centroid(self, es) -> SampleResults:
        """Fitness of all 2B candidates and of the centroid of the generation about to run."""
        generation = es.state.generation + 1
        t0 = time.perf_counter()
        candidates_kn = es.candidates(self.mine.pairs)
        t1 = time.perf_counter()
        returns_ke, steps_ke = self.task.batch(candidates_kn, self._candidate_states(generation))
        centroid_states = episode_states(self.seed, noise.EPISODES, generation, episodes=self.ntrials)
        c_returns, c_steps = self.task.episodes(es.state.centroid, centroid_states[self.mine.centroid_episodes])
        local = np.concatenate([returns_ke.mean(axis=1), c_returns, [steps_ke.sum() + c_steps.sum()]])
        t2 = time.perf_counter()
        gathered = self.comm.allgather_vectors(local, self.sample_counts)
        t3 = time.perf_counter()

        fitness = np.empty(2 * self.pairs)
        centroid_returns = np.empty(self.ntrials)
        steps = 0
        offset = 0
        for share in self.shares:
            k = 2 * len(share.pairs)
            fitness[0::2][share.pairs] = gathered[offset:offset + k:2]
            fitness[1::2][share.pairs] = gathered[offset + 1:offset + k:2]
            offset += k
            centroid_returns[share.centroid_episodes] = gathered[offset:offset + len(share.centroid_episodes)]
            offset += len(share.centroid_episodes)
            steps += int(gathered[offset])
            offset += 1
        timings = {"noise": t1 - t0, "evaluate": t2 - t1, "exchange": t3 - t2}
        return SampleResults(fitness, float(centroid_returns.mean()), steps, timings)

    def generalisation(self, params_n: np.ndarray) -> tuple[float, int, float]:
        """(mean return, steps, seconds spent exchanging) of the generalisation test of ``params_n``."""
        block = self.gen_blocks[self.comm.rank]
        t_start = time.perf_counter()
        returns, steps = self.task.episodes(params_n, self.gen_states[block])
        t0 = time.perf_counter()
        self.gen_evaluate_seconds = t0 - t_start
        gathered = self.comm.allgather_vectors(np.concatenate([returns, [steps.sum()]]), self.gen_counts)
        exchange = time.perf_counter() - t0
        all_returns = np.empty(self.nttrials)
        total_steps = 0
        offset = 0
        for b in self.gen_blocks:
            all_returns[b] = gathered[offset:offset + len(b)]
            total_steps += int(gathered[offset + len(b)])
            offset += len(b) + 1
        return float(all_returns.mean()), total_steps, exchange
