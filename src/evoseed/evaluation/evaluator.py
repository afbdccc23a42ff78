"""One generation's evaluations, shared out over the ranks and gathered back in order.

Turns (the ES state, keyed episode starts) into fitness values through the task's rollout. Each
rank runs the chunks it takes (:mod:`evoseed.evaluation.schedule`) of the episodes of the 2B
candidates and of the centroid, then of the generalisation test (:mod:`evoseed.evaluation.phase`).
The episodes' starts are pure functions of keys (docs/shared_seed.md section 4):

- ``sameenvcond = 1``: every candidate and the centroid of generation g meet the conditions keyed
  (seed, EPISODES, g);
- ``sameenvcond = 0``: candidate (b, sign) meets (seed, EPISODES, g, b, sign), the centroid
  (seed, EPISODES, g);
- the generalisation test always uses (seed, GENERALISATION): the same episodes every generation.

The noise modes, in this one place: ``shared`` (every rank rebuilds every perturbation in
:meth:`OpenAIES.tell`, the classic shared-seed strategy) or ``reduce`` (each rank sums the
weighted noise of the pairs it owns, exactly, as int64; one Allreduce adds the sums; a pair is
owned by the rank that ran the first episode of its +eps). Both give a run independent of the rank
count; ``auto`` is ``reduce``, whose update divides over the ranks (issue 15: the shared mode's
regeneration of all 2B perturbations on every rank is the cost that does not divide).

With ``normalize = 1`` each episode feeds the observation statistics with probability
:data:`COLLECT_SHARE`, as in evorobotpy, but chosen by a keyed draw (seed, NORMALIZE, generation,
phase) that every rank makes alike; each such episode's sums travel with the returns and are put back
in item order, so the statistics are the same on every rank for any number of ranks.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from evoseed import keys
from evoseed.es import philox
from evoseed.evaluation.phase import PhaseTimes, run_phase
from evoseed.evaluation.schedule import ChunkTaker, PhaseChunks, sample_items
from evoseed.evaluation.wire import values_sent_per_rank

#: a chunk's candidates are built at once in at most this many bytes of parameters
CANDIDATE_BYTES = 128 * 2**20
#: generations whose episode starts are drawn at once (:meth:`Evaluator._centroid_conditions`)
CONDITIONS_AHEAD = 64
#: the share of episodes whose observations feed the normalisation (evorobotpy's policy.py: 0.01)
COLLECT_SHARE = 0.01


def resolve_noise_mode(mode: str, saved: str | None = None) -> str:
    """``shared`` or ``reduce`` for a config's ``noise_mode``: ``auto`` is ``reduce``, or for a resumed
    run the mode its checkpoint ``saved`` (a run keeps the mode it started with)."""
    if mode == "auto":
        return saved or "reduce"
    return mode


def chunk_genotypes(nparams: int) -> int:
    """How many genotypes a chunk's candidate buffer holds (a chunk's pairs, whole, and the centroid fit
    in CANDIDATE_BYTES)."""
    return max(6, CANDIDATE_BYTES // (8 * nparams))


def phase_chunks(config, nparams: int, groups: list[list[int]], pairs: int | None = None) -> tuple[PhaseChunks, PhaseChunks]:
    """The chunks of a generation's two phases (samples + centroid, generalisation test) for these nodes;
    ``pairs`` candidate pairs a generation (default the config's sampleSize)."""
    pairs = config.adapt.pairs if pairs is None else pairs
    ntrials = config.policy.ntrials
    max_chunk = (chunk_genotypes(nparams) - 4) * ntrials
    items = (2 * pairs + 1) * ntrials
    return (PhaseChunks(items, groups, max_chunk=max_chunk, align=2 * ntrials,
                        means_of=np.arange(0, items + 1, ntrials)),  # each candidate's, then the centroid's
            PhaseChunks(config.policy.nttrials, groups))


def folded_chunks(config, nparams: int, groups: list[list[int]], pairs: int | None = None) -> PhaseChunks:
    """The chunks of a phase of a generation's samples + centroid followed by the previous generation's
    generalisation test (:meth:`Evaluator.test_and_next_samples`)."""
    samples, _ = phase_chunks(config, nparams, groups, pairs)
    items = samples.items + config.policy.nttrials
    return PhaseChunks(items, groups, max_chunk=samples.max_chunk, align=2 * config.policy.ntrials,
                       means_of=np.append(samples.means_of, items))  # the samples', then the test's


def values_sent_per_generation(config, nparams: int, ranks: int) -> float:
    """Mean float64 values a rank sends in a generation's exchanges, ``ranks`` ranks on one node (the
    reduce mode's sum aside)."""
    phases = phase_chunks(config, nparams, [list(range(ranks))])
    return values_sent_per_rank([p.count(0) for p in phases], [p.items for p in phases], ranks)


@dataclass(frozen=True)
class SamplePlan:
    """Sample items [lo, hi) as the stream takes them: candidate pairs ``pairs`` built into buffer rows
    0 .. rows - 1 (pair b's two rows in order), then the centroid's row if ``centroid``; genotypes
    first .. last; each item's buffer row, episode start row (of the table :meth:`Evaluator._conditions`
    gives) and genotype key; ``owned``: the pairs whose noise this chunk sums in the reduce mode
    (those whose first item it holds)."""

    pairs: np.ndarray
    owned: np.ndarray
    rows: int
    centroid: bool
    first: int
    last: int
    item_row: np.ndarray
    item_condition: np.ndarray
    item_key: np.ndarray


@dataclass
class SampleResults:
    fitness: np.ndarray  # (2B,), candidate order [+eps_0, -eps_0, +eps_1, ...]
    centroid_fitness: float
    steps: int
    times: PhaseTimes
    rank_seconds: np.ndarray  # (size,) compute seconds of each rank
    stop_requested: bool  # some rank was asked to stop: all stop after this generation
    stats: np.ndarray  # (collecting episodes, 2 I + 1) observation statistics, in item order


@dataclass
class TestResults:
    fitness: float  # mean return over the generalisation episodes
    steps: int
    times: PhaseTimes
    rank_seconds: np.ndarray
    stats: np.ndarray
    stop_requested: bool = False  # some rank was asked to stop: all stop after this generation


class Evaluator:
    """Evaluates the samples, the centroid and the generalisation test of a run on this rank."""

    def __init__(self, task, seed: int, comm, noise_mode: str = "shared", pairs: int | None = None):
        """``pairs``: candidate pairs (2b, 2b + 1) a generation, default the config's sampleSize (OpenAI-ES);
        a population strategy of lambda candidates passes lambda / 2."""
        config = task.config
        self.task, self.seed, self.comm = task, seed, comm
        self.pairs = config.adapt.pairs if pairs is None else pairs
        self.ntrials, self.nttrials = config.policy.ntrials, config.policy.nttrials
        self.same_conditions = bool(config.adapt.sameenvcond)
        self.noise_mode = noise_mode
        groups = comm.node_groups()
        node = next(k for k, g in enumerate(groups) if comm.rank in g)
        self.taker = ChunkTaker(comm.work_counter(), len(groups[node]))
        self._genotype, self._episode = sample_items(self.pairs, self.ntrials)
        self.sample_chunks, self.test_chunks = phase_chunks(config, task.nparams, groups, self.pairs)
        self.folded_chunks = folded_chunks(config, task.nparams, groups, self.pairs)
        self._buffer = np.empty((min(chunk_genotypes(task.nparams), 2 * self.pairs + 3), task.nparams))
        self.test_conditions = task.episode_conditions(seed, keys.GENERALISATION, episodes=self.nttrials)
        self._owned_pairs: list[np.ndarray] = []  # reduce mode: this generation's pairs summed here
        self.normalize = task.network.normalize
        self.stats_width = 2 * task.ninputs + 1
        self._streams: dict[int, object] = {}  # phase size -> its stream, reused (:meth:`_stream`)
        self._conditions_ahead: dict[int, np.ndarray] = {}  # generation -> its episode starts
        self._plans: dict[tuple[int, int], SamplePlan] = {}  # sample chunk [lo, hi) -> :meth:`_sample_plan`
        self._deferred = None  # work for the start of the next phase (:meth:`defer`)

    def defer(self, work) -> None:
        """Run ``work()`` on this rank at the start of the next phase, before it takes a chunk: rank 0's
        checkpoint, which the node's other ranks then absorb by taking more chunks, where at the end of
        a generation they would all wait for it at the next collective (docs/scaling.md section 4)."""
        self._deferred = work

    def deferred(self):
        """The work :meth:`defer` left for the next phase (None if none), now no longer pending."""
        work, self._deferred = self._deferred, None
        return work

    def _stream(self, items: int, collect: np.ndarray | None = None):
        """The task's stream (:class:`evoseed.rollouts.ItemStream`) of a phase of ``items`` items: made
        once, restarted for every later phase of that size (its buffers stay allocated and in cache)."""
        stream = self._streams.get(items)
        if stream is None:
            stream = self._streams[items] = self.task.stream(items, collect)
        else:
            stream.restart(collect)
        return stream

    def _centroid_conditions(self, generation: int) -> np.ndarray:
        """The episode starts keyed (seed, EPISODES, generation), which the centroid (and with
        ``sameenvcond = 1`` every candidate) meets: drawn for CONDITIONS_AHEAD generations at a time,
        since one keyed draw on its own, between the kernel's calls, costs about 0.25 ms of cold
        Python on every rank (a tenth of that in a loop). The same arrays either way: pure functions
        of the keys."""
        if generation not in self._conditions_ahead:
            draw = self.task.episode_conditions
            self._conditions_ahead.clear()  # in place: evaluators that share the dict (bench scale) see the draw
            self._conditions_ahead.update({g: draw(self.seed, keys.EPISODES, g, episodes=self.ntrials)
                                           for g in range(generation, generation + CONDITIONS_AHEAD)})
        return self._conditions_ahead[generation]

    def collecting(self, generation: int, phase: int, items: int) -> np.ndarray | None:
        """Which of a phase's items feed the observation statistics (None without ``normalize``)."""
        if not self.normalize:
            return None
        return keys.keyed_rng(self.seed, keys.NORMALIZE, generation, phase).random(items) < COLLECT_SHARE

    def warm_up(self, es) -> float:
        """Load (or compile) the compiled functions a generation calls, before the first one, so that
        the generations' timings hold no start-up; returns the seconds it took. Nothing here changes
        a state: candidates go to the scratch buffer, the update runs on a copy of ``es``, the kernel
        runs no episode."""
        started = time.perf_counter()
        no_pairs = np.zeros(0, dtype=np.int64)
        es.candidate_builder()(np.zeros(1, dtype=np.int64), self._buffer[:2])  # the chunks' candidates
        noise_sum = es.noise.quantized_sum if self.noise_mode == "reduce" else es.noise.weighted_sum
        noise_sum(1, no_pairs, np.zeros(0))  # the update's, in this mode
        scratch, fitness = copy.deepcopy(es), np.zeros(es.popsize)  # the rest of the update, on a copy
        scratch.generalisation_candidate(fitness, 0.0)
        summed = scratch.pair_weights(fitness) is not None  # OpenAI-ES: its noise sum given (warmed above)
        scratch.tell(fitness, centroid_fitness=0.0, noise_sum=np.zeros(self.task.nparams) if summed else None)
        self.task.items(self._buffer[:1], self.test_conditions, no_pairs, no_pairs,
                        np.zeros(0, dtype=np.bool_) if self.normalize else None)
        return time.perf_counter() - started

    # -- the sample phase -------------------------------------------------------------------------

    def _conditions(self, generation: int, first: int, last: int, centroid_conditions: np.ndarray) -> np.ndarray:
        """The episode starts of genotypes first..last (2B: the centroid), one genotype's E after
        another's (``sameenvcond = 1``: the centroid's E, which every genotype meets)."""
        E, B = self.ntrials, self.pairs
        if self.same_conditions:
            return centroid_conditions
        return np.concatenate([
            self.task.episode_conditions(self.seed, keys.EPISODES, generation, c // 2, c % 2, episodes=E)
            if c < 2 * B else centroid_conditions for c in range(first, last + 1)])

    def _sample_plan(self, lo: int, hi: int) -> SamplePlan:
        """What feeding sample items [lo, hi) takes besides the generation's candidates: the same every
        generation, so made once per chunk (its dozen numpy calls cost about 15 us a chunk, cold
        after the kernel, on every rank)."""
        plan = self._plans.get((lo, hi))
        if plan is None:
            E, B = self.ntrials, self.pairs
            genotype, episode = self._genotype[lo:hi], self._episode[lo:hi]
            first, last = int(genotype[0]), int(genotype[-1])
            pairs = np.arange(first // 2, min(last, 2 * B - 1) // 2 + 1) if first < 2 * B else np.arange(0)
            rows = 2 * len(pairs)
            plan = self._plans[(lo, hi)] = SamplePlan(
                pairs=pairs, owned=np.arange(-(-lo // (2 * E)), min(B, (hi - 1) // (2 * E) + 1)),
                rows=rows, centroid=last == 2 * B, first=first, last=last,
                item_row=np.where(genotype < 2 * B, genotype - 2 * (first // 2), rows),
                item_condition=episode if self.same_conditions else (genotype - first) * E + episode,
                item_key=genotype)
        return plan

    def _feed_samples(self, stream, build, es, generation: int, centroid_conditions: np.ndarray, lo: int, hi: int,
                      first_item: int = 0) -> float:
        """Build the candidates of sample items [lo, hi) (``build``: ``es.candidate_builder()``'s) and feed them
        to ``stream`` (as its items first_item + lo ..); returns the seconds spent building."""
        started = time.perf_counter()
        plan = self._sample_plan(lo, hi)
        if self.noise_mode == "reduce":
            self._owned_pairs.append(plan.owned)
        rows = plan.rows
        params = build(plan.pairs, self._buffer[:rows]) if rows else self._buffer[:0]
        if plan.centroid:  # the centroid, after the candidates
            params = self._buffer[:rows + 1]
            params[rows] = es.state.centroid
        table = self._conditions(generation, plan.first, plan.last, centroid_conditions)
        built = time.perf_counter() - started
        stream.feed(first_item + lo, params, table, plan.item_row, plan.item_condition, item_key=plan.item_key)
        return built

    def _feed_test(self, stream, params: np.ndarray, lo: int, hi: int, first_item: int = 0) -> float:
        """Feed the generalisation episodes [lo, hi) of ``params`` (1, n) to ``stream`` (its items
        first_item + lo ..); the genotype's key is 2B + 1, after the candidates' and the centroid's."""
        stream.feed(first_item + lo, params, self.test_conditions[lo:hi], np.zeros(hi - lo, np.int64),
                    np.arange(hi - lo), item_key=np.full(hi - lo, 2 * self.pairs + 1, np.int64))
        return 0.0

    def _sample_results(self, phase, means: np.ndarray, stats: np.ndarray) -> SampleResults:
        """From the phase's mean returns of the 2B candidates, then the centroid."""
        return SampleResults(means[:-1], float(means[-1]), phase.steps, phase.times, phase.rank_seconds, phase.stop,
                             stats)

    def samples_and_centroid(self, es, stop: Callable[[], bool] | bool = False) -> SampleResults:
        """Fitness of all 2B candidates and of the centroid of the generation about to run.

        ``stop`` (whether this rank received a stop signal, read at the phase's end) travels with the
        results, so that every rank learns of it in the same generation and they all stop together.
        """
        generation = es.state.generation + 1
        centroid_conditions = self._centroid_conditions(generation)
        self._owned_pairs = []
        collect = self.collecting(generation, 0, self.sample_chunks.items)
        stream = self._stream(self.sample_chunks.items, collect)
        build = es.candidate_builder()  # the generation's candidates, chunk by chunk
        phase = run_phase(self.comm, self.sample_chunks, self.taker,
                          lambda lo, hi: self._feed_samples(stream, build, es, generation, centroid_conditions, lo, hi),
                          stream, stop, collect, self.stats_width, first=self.deferred())
        return self._sample_results(phase, phase.means, phase.stats)

    # -- the generalisation test ------------------------------------------------------------------

    def generalisation(self, params_n: np.ndarray, generation: int,
                       stop: Callable[[], bool] | bool = False) -> TestResults:
        """Mean return of ``params_n`` over the generalisation episodes of ``generation`` (and whether a
        rank was asked to stop: ``stop``, as for :meth:`samples_and_centroid`)."""
        collect = self.collecting(generation, 1, self.nttrials)
        params = np.asarray(params_n, dtype=np.float64)[None, :]
        stream = self._stream(self.nttrials, collect)
        phase = run_phase(self.comm, self.test_chunks, self.taker, lambda lo, hi: self._feed_test(stream, params, lo, hi),
                          stream, stop, collect=collect, width=self.stats_width, first=self.deferred())
        return TestResults(float(phase.means[0]), phase.steps, phase.times, phase.rank_seconds, phase.stats, phase.stop)

    # -- both in one phase --------------------------------------------------------------------------

    def test_and_next_samples(self, params_n: np.ndarray, es,
                              stop: Callable[[], bool] | bool = False) -> tuple[TestResults, SampleResults]:
        """The generalisation test of ``params_n`` (the generation just updated, ``es.state.generation``)
        and the next generation's samples and centroid, in one phase: its items are the samples', then
        the test's, in one stream, so the lanes run full across both and the ranks meet once. Only
        without ``normalize`` (the next samples would need the test's statistics first). Every return
        is the one the two phases give apart; the phase's times are shared out between the two by their
        steps (the test's share in its results, the rest in the samples'), so that each generation's
        figures count the work done for it."""
        assert not self.normalize
        generation = es.state.generation + 1
        centroid_conditions = self._centroid_conditions(generation)
        self._owned_pairs = []
        params = np.asarray(params_n, dtype=np.float64)[None, :]
        split = self.sample_chunks.items
        stream = self._stream(self.folded_chunks.items)
        build = es.candidate_builder()

        def feed(lo: int, hi: int) -> float:
            built = (self._feed_samples(stream, build, es, generation, centroid_conditions, lo, min(hi, split))
                     if lo < split else 0.0)
            if hi > split:
                self._feed_test(stream, params, max(lo, split) - split, hi - split, first_item=split)
            return built

        phase = run_phase(self.comm, self.folded_chunks, self.taker, feed, stream, stop, split=split,
                          first=self.deferred())
        no_stats = np.zeros((0, self.stats_width))
        share = phase.later_steps / phase.steps if phase.steps else 1.0
        test = TestResults(float(phase.means[-1]), phase.later_steps, phase.times.scaled(share),
                           phase.rank_seconds * share, no_stats)
        samples = self._sample_results(phase, phase.means[:-1], no_stats)
        samples.times, samples.rank_seconds = phase.times.scaled(1.0 - share), phase.rank_seconds * (1.0 - share)
        return test, samples

    # -- the update's noise sum -------------------------------------------------------------------

    def noise_sum(self, es, w_b: np.ndarray) -> tuple[np.ndarray | None, PhaseTimes]:
        """sum_b w_b eps_b for :meth:`OpenAIES.tell` in reduce mode, and its (noise, comm) times;
        (None, no time) in shared mode, where ``tell`` regenerates every pair itself."""
        if self.noise_mode != "reduce":
            return None, PhaseTimes()
        t0 = time.perf_counter()
        owned = np.concatenate(self._owned_pairs).astype(np.int64) if self._owned_pairs else np.zeros(0, np.int64)
        local = es.noise.quantized_sum(es.state.generation + 1, owned, w_b[owned])
        t1 = time.perf_counter()
        total = self.comm.allreduce_sum_int64(local)
        t2 = time.perf_counter()
        return total.astype(np.float64) / float(2**philox.QUANTUM_BITS), PhaseTimes(noise=t1 - t0, comm=t2 - t1)

    def close(self) -> None:
        """Free the node's counter: every rank at the same point (the end of the run, or an agreed stop)."""
        self.taker.counter.close()
