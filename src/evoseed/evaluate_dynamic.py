"""``split = dynamic``: a generation's episodes handed out as the ranks become free.

Episode lengths vary from 1 to ``maxsteps`` steps, and a core shared with other work slows down
unannounced, so a fixed split leaves ranks waiting for the slowest. Here each phase's items (one
episode of one genotype each; :func:`evoseed.schedule.sample_items`) are cut into guided chunks
(:func:`evoseed.schedule.guided_chunks`), and a rank takes the next chunk from a counter in its
node's shared memory (``MPI_Fetch_and_op``, no message to another process) whenever it is free.
Across nodes the items are split in fixed ranges. Each rank then sends the ids of the chunks it
ran and their returns; every rank puts every return in its place. Which rank ran an episode varies
between runs, its return does not: the run is the same for any number of ranks, bit for bit.
"""

from __future__ import annotations

import time
from typing import Callable, Iterator

import numpy as np

from evoseed.es import noise
from evoseed.evaluate import CANDIDATE_BYTES, Evaluator, PhaseTimes, SampleResults, _split_wait, reduced_noise_sum
from evoseed.schedule import guided_chunks, node_ranges, sample_items
from evoseed.task import Task


class DynamicEvaluator(Evaluator):
    """The interface of :class:`evoseed.evaluate.GenerationEvaluator`, with chunks taken on demand."""

    split = "dynamic"

    def __init__(self, task: Task, seed: int, comm, noise_mode: str = "shared"):
        super().__init__(task, seed, comm, noise_mode)
        self._owned_pairs: list[np.ndarray] = []  # reduce mode: pairs whose noise this rank sums
        groups = comm.node_groups()
        self._node_of_rank = {r: k for k, g in enumerate(groups) for r in g}
        self._node = self._node_of_rank[comm.rank]
        self._node_size = len(groups[self._node])
        self.counter = comm.work_counter()
        self._base = 0  # counter value at the start of the current phase

        E = self.ntrials
        # a chunk's candidates (its pairs, whole, and perhaps the centroid) fit in CANDIDATE_BYTES
        genotypes = max(6, CANDIDATE_BYTES // (8 * task.nparams))
        self._sample_genotype, self._sample_episode = sample_items(self.pairs, E)
        self._sample_edges = [guided_chunks(lo, hi, len(g), max_chunk=(genotypes - 4) * E)
                              for (lo, hi), g in zip(node_ranges(self._sample_genotype.size, groups), groups)]
        self._gen_edges = [guided_chunks(lo, hi, len(g))
                           for (lo, hi), g in zip(node_ranges(self.nttrials, groups), groups)]
        self._buffer = np.empty((min(genotypes, 2 * self.pairs + 3), task.nparams))
        self.gen_states = task.episode_conditions(seed, noise.GENERALISATION, episodes=self.nttrials)

    # -- one phase ------------------------------------------------------------------------------

    def _my_chunks(self, nchunks: int) -> Iterator[int]:
        """Chunk indices this rank takes in this phase. Every rank of the node takes until the
        counter runs past ``nchunks`` (one extra take each), so the next phase's base is known."""
        base = self._base
        self._base += nchunks + self._node_size
        while True:
            j = self.counter.take() - base
            if j >= nchunks:
                return
            yield j

    def _phase(self, edges_per_node: list[np.ndarray], total: int, run_chunk: Callable, stop: bool = False):
        """Run this rank's chunks, then gather everyone's: (values (total,), steps, compute_r, stop, times)."""
        t0 = time.perf_counter()
        edges = edges_per_node[self._node]
        done, values, steps = [], [], 0
        building = 0.0
        for j in self._my_chunks(len(edges) - 1):
            returns, chunk_steps, built = run_chunk(int(edges[j]), int(edges[j + 1]))
            done.append(j)
            values.append(returns)
            steps += chunk_steps
            building += built
        t1 = time.perf_counter()
        local = np.concatenate([[len(done)], done, *values, [steps, t1 - t0, float(stop)]]).astype(np.float64)
        sizes = self.comm.allgather_vectors(np.array([float(local.size)]), [1] * self.comm.size)
        gathered = self.comm.allgather_vectors(local, [int(x) for x in sizes])
        t2 = time.perf_counter()

        out = np.empty(total)
        compute_r = np.empty(self.comm.size)
        steps_total, stop_any, offset = 0, False, 0
        for r in range(self.comm.size):
            node_edges = edges_per_node[self._node_of_rank[r]]
            count = int(gathered[offset])
            chunks = gathered[offset + 1:offset + 1 + count].astype(np.int64)
            offset += 1 + count
            for j in chunks:
                lo, hi = node_edges[j], node_edges[j + 1]
                out[lo:hi] = gathered[offset:offset + hi - lo]
                offset += hi - lo
            steps_total += int(gathered[offset])
            compute_r[r] = gathered[offset + 1]
            stop_any |= gathered[offset + 2] != 0.0
            offset += 3
        wait, comm = _split_wait(t2 - t1, compute_r, self.comm.rank)
        times = PhaseTimes(noise=building, evaluate=t1 - t0 - building, wait=wait, comm=comm)
        return out, steps_total, compute_r, stop_any, times

    # -- the two phases of a generation ---------------------------------------------------------

    def samples_and_centroid(self, es, stop: bool = False) -> SampleResults:
        """Fitness of all 2B candidates and of the centroid (see GenerationEvaluator)."""
        generation = es.state.generation + 1
        E, B = self.ntrials, self.pairs
        centroid_states = self.task.episode_conditions(self.seed, noise.EPISODES, generation, episodes=E)
        self._owned_pairs = []

        def run_chunk(lo: int, hi: int):
            tb = time.perf_counter()
            if self.noise_mode == "reduce":  # a pair's noise is summed where the first episode of its +eps ran
                self._owned_pairs.append(np.arange(-(-lo // (2 * E)), min(B, (hi - 1) // (2 * E) + 1)))
            genotype, episode = self._sample_genotype[lo:hi], self._sample_episode[lo:hi]
            first, last = int(genotype[0]), int(genotype[-1])
            pairs = np.arange(first // 2, min(last, 2 * B - 1) // 2 + 1) if first < 2 * B else np.arange(0)
            rows = 2 * len(pairs)
            params = es.candidates(pairs, out=self._buffer[:rows]) if rows else self._buffer[:0]
            if last == 2 * B:  # the centroid, after the candidates
                params = self._buffer[:rows + 1]
                params[rows] = es.state.centroid
            item_row = np.where(genotype < 2 * B, genotype - 2 * (first // 2), rows)
            if self.same_conditions:
                table, item_state = centroid_states, episode
            else:
                table = np.concatenate([
                    self.task.episode_conditions(self.seed, noise.EPISODES, generation, c // 2, c % 2, episodes=E)
                    if c < 2 * B else centroid_states for c in range(first, last + 1)])
                item_state = (genotype - first) * E + episode
            built = time.perf_counter() - tb
            returns, steps = self.task.items(params, table, item_row, item_state)
            return returns, int(steps.sum()), built

        values, steps, compute_r, stop_any, times = self._phase(self._sample_edges, self._sample_genotype.size,
                                                                run_chunk, stop)
        returns_ce = values.reshape(2 * B + 1, E)
        return SampleResults(returns_ce[:-1].mean(axis=1), float(returns_ce[-1].mean()), steps, times, compute_r,
                             stop_any)

    def close(self) -> None:
        """Free the counter: every rank at the same point (the end of the run, or an agreed stop)."""
        self.counter.close()

    def noise_sum(self, es):
        """None in shared mode (OpenAIES.tell regenerates every pair); in reduce mode the sum over
        the pairs this rank owned in the generation just evaluated."""
        if self.noise_mode != "reduce":
            return None
        owned = np.concatenate(self._owned_pairs) if self._owned_pairs else np.zeros(0, dtype=np.int64)
        return reduced_noise_sum(self, es, owned.astype(np.int64))

    def generalisation(self, params_n: np.ndarray) -> tuple[float, int, PhaseTimes, np.ndarray]:
        """(mean return, steps, times, per-rank compute seconds) of the generalisation test of ``params_n``."""

        def run_chunk(lo: int, hi: int):
            returns, steps = self.task.episodes(params_n, self.gen_states[lo:hi])
            return returns, int(steps.sum()), 0.0

        values, steps, compute_r, _, times = self._phase(self._gen_edges, self.nttrials, run_chunk)
        return float(values.mean()), steps, times, compute_r
