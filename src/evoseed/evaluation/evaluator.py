"""One generation's episodes, shared out over the ranks and gathered back in order.

Turns keyed candidates (:class:`evoseed.es.strategy.Candidates`) and a genotype to test into fitness
values through the task's rollout, and nothing else: each rank runs the chunks it takes
(:mod:`evoseed.evaluation.schedule`) of a phase's episodes, whose plan (chunks, starts, statistics) is
:mod:`evoseed.evaluation.plan`'s, and one exchange gathers every rank's returns
(:mod:`evoseed.evaluation.phase`). What to evaluate, in which order and what follows is the generation
step's (:mod:`evoseed.generation`).

With ``normalize = 1`` the observation statistics of the episodes that :func:`plan.collecting` flags
travel with the returns and are put back in item order, so they are the same on every rank for any
number of ranks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from evoseed.evaluation import plan
from evoseed.evaluation.phase import PhaseTimes, run_phase
from evoseed.evaluation.schedule import ChunkTaker

#: ``stop``: whether this rank was asked to stop, read at the phase's end (a callable), or a flag
Stop = Callable[[], bool] | bool


@dataclass
class SampleResults:
    fitness: np.ndarray  # (2B,), candidate order [+eps_0, -eps_0, +eps_1, ...]
    centroid_fitness: float | None  # None with evalCenter = 0 (evorobotpy2 never evaluates the centroid)
    steps: int
    times: PhaseTimes
    rank_seconds: np.ndarray  # (size,) compute seconds of each rank
    stop_requested: bool  # some rank was asked to stop: all stop after this generation
    stats: np.ndarray  # (collecting episodes, 2 I + 1) observation statistics, in item order
    pairs_here: np.ndarray  # the pairs whose first episode ran on this rank (plan.pairs_first_in)


@dataclass
class TestResults:
    fitness: float  # mean return over the generalisation episodes
    steps: int
    times: PhaseTimes
    rank_seconds: np.ndarray
    stats: np.ndarray
    stop_requested: bool = False  # some rank was asked to stop: all stop after this generation


class Evaluator:
    """Runs the episodes of a run's phases on this rank, with every other rank of ``comm``.

    ``taker``: how this rank takes chunks (default: from the node's shared counter, ``comm.work_counter()``;
    a measurement passes its own)."""

    def __init__(self, task, seed: int, comm, taker: ChunkTaker | None = None):
        config = task.config
        self.task, self.seed, self.comm = task, seed, comm
        self.ntrials, self.nttrials = config.policy.ntrials, config.policy.nttrials
        self.same_conditions = bool(config.adapt.sameenvcond)
        self.pair_conditions = bool(config.adapt.symseed)  # a pair's two candidates meet the same episodes
        self.centre = bool(config.adapt.evalcenter)  # the centroid is evaluated after the candidates
        # normfrom = test: the test's allowance a generation, 1% of a sample phase's candidate episodes
        # (plan.collecting); set by each sample phase, which precedes its generation's test
        self.norm_source = config.adapt.normfrom
        self.norm_quota = 0.0
        self.normalize = task.network.normalize
        self.stats_width = 2 * task.ninputs + 1
        self.groups = comm.node_groups()
        node = next(k for k, g in enumerate(self.groups) if comm.rank in g)
        self.taker = ChunkTaker(comm.work_counter(), len(self.groups[node])) if taker is None else taker
        self.test_conditions = plan.test_starts(task, seed, self.nttrials)
        self._chunks: dict[tuple[str, int], object] = {}  # (phase kind, pairs) -> its chunks
        self._buffer = np.empty((0, task.nparams))
        self._streams: dict[int, object] = {}  # phase size -> its stream, reused (:meth:`_stream`)

    def chunks(self, kind: str, pairs: int = 0):
        """The :class:`~evoseed.evaluation.schedule.PhaseChunks` of a phase of ``pairs`` candidate pairs:
        ``samples``, ``test`` or ``folded`` (the samples, then a test)."""
        key = (kind, pairs)
        if key not in self._chunks:
            config, n = self.task.config, self.task.nparams
            if kind == "folded":
                self._chunks[key] = plan.folded_chunks(config, n, self.groups, pairs)
            else:
                self._chunks[key] = plan.phase_chunks(config, n, self.groups, pairs)[kind == "test"]
        return self._chunks[key]

    def _stream(self, items: int, collect: np.ndarray | None = None):
        """The task's stream (:class:`evoseed.rollouts.ItemStream`) of a phase of ``items`` items: made
        once, restarted for every later phase of that size (its buffers stay allocated and in cache)."""
        stream = self._streams.get(items)
        if stream is None:
            stream = self._streams[items] = self.task.stream(items, collect)
        else:
            stream.restart(collect)
        return stream

    def _candidate_rows(self, pairs: int) -> np.ndarray:
        """The buffer a chunk's candidates are built into (a chunk's pairs and the centroid)."""
        rows = min(plan.chunk_genotypes(self.task.nparams), 2 * pairs + 3)
        if self._buffer.shape[0] != rows:
            self._buffer = np.empty((rows, self.task.nparams))
        return self._buffer

    def warm_up(self, candidates) -> float:
        """Load (or compile) the compiled functions a phase calls, before the first generation, so that
        the generations' timings hold no start-up; returns the seconds it took. Candidates go to the
        scratch buffer, the kernel runs no episode."""
        started = time.perf_counter()
        none = np.zeros(0, dtype=np.int64)
        buffer = self._candidate_rows(candidates.pairs)
        candidates.build(np.zeros(1, dtype=np.int64), buffer[:2])
        self.task.items(buffer[:1], self.test_conditions, none, none,
                        np.zeros(0, dtype=np.bool_) if self.normalize else None)
        return time.perf_counter() - started

    # -- feeding a phase's stream -------------------------------------------------------------------

    def _feed_samples(self, stream, candidates, starts: np.ndarray, lo: int, hi: int, first_item: int = 0) -> float:
        """Build the candidates of sample items [lo, hi) and feed them to ``stream`` (as its items
        first_item + lo ..); returns the seconds spent building."""
        started = time.perf_counter()
        chunk = plan.sample_plan(lo, hi, candidates.pairs, self.ntrials, self.same_conditions)
        buffer, rows = self._candidate_rows(candidates.pairs), chunk.rows
        params = candidates.build(chunk.pairs, buffer[:rows]) if rows else buffer[:0]
        if chunk.centroid:  # the centroid, after the candidates
            params = buffer[:rows + 1]
            params[rows] = candidates.centroid
        table = plan.chunk_starts(self.task, self.seed, candidates.generation, chunk, candidates.pairs, self.ntrials,
                                  self.same_conditions, starts, self.pair_conditions)
        built = time.perf_counter() - started
        stream.feed(first_item + lo, params, table, chunk.item_row, chunk.item_condition, item_key=chunk.item_key)
        return built

    def _feed_test(self, stream, params: np.ndarray, key: int, lo: int, hi: int, first_item: int = 0) -> float:
        """Feed the generalisation episodes [lo, hi) of ``params`` (1, n) to ``stream`` (its items
        first_item + lo ..) under the genotype key ``key`` (after the samples': 2B + 1; a lane's keys are a
        phase's)."""
        stream.feed(first_item + lo, params, self.test_conditions[lo:hi], np.zeros(hi - lo, np.int64),
                    np.arange(hi - lo), item_key=np.full(hi - lo, key, np.int64))
        return 0.0

    def _pairs_here(self, chunks, done, pairs: int, split: int) -> np.ndarray:
        """The pairs whose first episode this rank ran (the sample items below ``split`` of its chunks)."""
        here = [plan.pairs_first_in(lo, min(hi, split), pairs, self.ntrials)
                for lo, hi in (chunks.bounds(self.comm.rank, j) for j in done) if lo < split]
        return np.concatenate(here) if here else np.zeros(0, np.int64)

    # -- the phases --------------------------------------------------------------------------------

    def evaluate(self, candidates=None, test: tuple[np.ndarray, int] | None = None, stop: Stop = False,
                 before: Callable[[], None] | None = None) -> tuple[SampleResults | None, TestResults | None]:
        """The fitness of ``candidates`` (each of 2B candidates and the centroid, on their generation's
        episodes) and of ``test`` = (genotype, generation): its generalisation episodes, in one phase:
        the samples' items, then the test's, so the lanes run full across both and the ranks meet
        once. Both together only without ``normalize`` (the samples would need the test's statistics
        first). Each result is the one the two give apart; the phase's times are shared out between
        the two by their steps.

        ``stop`` (whether this rank was asked to stop, read at the phase's end) travels with the
        results, so that every rank learns of it in the same generation and they all stop together.
        ``before``: work this rank does before it takes a chunk (rank 0's checkpoint), while the node's
        other ranks take its share."""
        if candidates is not None and test is not None:
            assert not self.normalize
            return self._samples_and_test(candidates, *test, stop, before)
        if candidates is not None:
            return self._samples(candidates, stop, before), None
        return None, self._test(*test, stop, before)

    def _samples(self, candidates, stop: Stop, before) -> SampleResults:
        g, B = candidates.generation, candidates.pairs
        self.norm_quota = 2 * B * self.ntrials / 100.0
        starts = plan.centroid_starts(self.task, self.seed, g, self.ntrials)
        chunks = self.chunks("samples", B)
        collect = self._collecting(g, 0, chunks.items)
        stream = self._stream(chunks.items, collect)
        phase = run_phase(self.comm, chunks, self.taker,
                          lambda lo, hi: self._feed_samples(stream, candidates, starts, lo, hi),
                          stream, stop, collect, self.stats_width, first=before)
        fitness, centroid = self._split_centroid(phase.means)
        return SampleResults(fitness, centroid, phase.steps, phase.times, phase.rank_seconds,
                             phase.stop, phase.stats, self._pairs_here(chunks, phase.done, B, chunks.items))

    def _collecting(self, generation: int, phase: int, items: int) -> np.ndarray | None:
        return plan.collecting(self.normalize, self.seed, generation, phase, items, self.norm_source, self.norm_quota)

    def _split_centroid(self, means: np.ndarray) -> tuple[np.ndarray, float | None]:
        """The candidates' fitness and the centroid's (None with ``evalCenter = 0``) of a sample phase's means."""
        return (means[:-1], float(means[-1])) if self.centre else (means, None)

    def _test(self, params_n: np.ndarray, generation: int, stop: Stop, before) -> TestResults:
        chunks = self.chunks("test")
        collect = self._collecting(generation, 1, self.nttrials)
        params = np.asarray(params_n, dtype=np.float64)[None, :]
        stream = self._stream(self.nttrials, collect)
        phase = run_phase(self.comm, chunks, self.taker, lambda lo, hi: self._feed_test(stream, params, 0, lo, hi),
                          stream, stop, collect=collect, width=self.stats_width, first=before)
        return TestResults(float(phase.means[0]), phase.steps, phase.times, phase.rank_seconds, phase.stats, phase.stop)

    def _samples_and_test(self, candidates, params_n: np.ndarray, generation: int, stop: Stop,
                          before) -> tuple[SampleResults, TestResults]:
        g, B = candidates.generation, candidates.pairs
        starts = plan.centroid_starts(self.task, self.seed, g, self.ntrials)
        params = np.asarray(params_n, dtype=np.float64)[None, :]
        chunks = self.chunks("folded", B)
        split = chunks.items - self.nttrials
        stream = self._stream(chunks.items)

        def feed(lo: int, hi: int) -> float:
            built = self._feed_samples(stream, candidates, starts, lo, min(hi, split)) if lo < split else 0.0
            if hi > split:
                self._feed_test(stream, params, 2 * B + 1, max(lo, split) - split, hi - split, first_item=split)
            return built

        phase = run_phase(self.comm, chunks, self.taker, feed, stream, stop, split=split, first=before)
        no_stats = np.zeros((0, self.stats_width))
        share = phase.later_steps / phase.steps if phase.steps else 1.0
        test = TestResults(float(phase.means[-1]), phase.later_steps, phase.times.scaled(share),
                           phase.rank_seconds * share, no_stats)
        fitness, centroid = self._split_centroid(phase.means[:-1])
        samples = SampleResults(fitness, centroid, phase.steps, phase.times.scaled(1.0 - share),
                                phase.rank_seconds * (1.0 - share), phase.stop, no_stats,
                                self._pairs_here(chunks, phase.done, B, split))
        return samples, test

    def close(self) -> None:
        """Free the node's counter: every rank at the same point (the end of the run, or an agreed stop)."""
        self.taker.counter.close()
