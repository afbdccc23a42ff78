"""One generation, written once: candidates, evaluation phases, the exchange, the update, bests,
normalisation, checksum.

The order is evorobotpy's (``bin/salimans.py``, docs/openai_es.md section 2), on every rank alike:

1. ``normalize = 1``: the network normalises with the statistics of the generations before;
2. the samples: the strategy's keyed candidates and its centroid, over the ranks (one phase, one
   exchange of fitness values);
3. the update: the strategy's ``tell``, which also chooses what the generalisation test evaluates
   (the better of the best sample and the centroid, before the update moves the centroid);
4. the generalisation test of that genotype (one phase); when the next generation is certain to run
   and does not depend on this test (no ``normalize``), its samples run in the same phase, so the lanes
   run full across both and the ranks meet once;
5. the best generalisation so far; the observation statistics of this generation's episodes;
6. every ``checksumeach`` generations, a checksum of the state compared across ranks.

The loop around it (:mod:`evoseed.train`) owns the budget, stops and files; it hands a step the
checkpoint it wants written (``before``), which rank 0 writes at the start of the next phase while
the node's other ranks take its share of chunks (docs/scaling.md section 4).
"""

from __future__ import annotations

import copy
import math
import time
from typing import Callable

import numpy as np

from evoseed.es.strategy import RankShare
from evoseed.evaluation import PhaseTimes
from evoseed.parallel.agreement import check_same_state
from evoseed.policies.normalization import ObservationStatistics
from evoseed.record import GenerationRecord


def idle_share(*rank_seconds: np.ndarray) -> float:
    """Rank-seconds spent waiting for the slowest rank, over all rank-seconds of the work phases."""
    slowest = [np.maximum.reduce(r) for r in rank_seconds]
    busiest = sum(slowest)
    idle = sum(np.add.reduce(m - r) for m, r in zip(slowest, rank_seconds))
    return float(idle / (len(rank_seconds[0]) * busiest)) if busiest > 0 else 0.0


class Normalisation:
    """``normalize = 1``: the running observation statistics, and the (mean, std) each best was evaluated
    with (evorobotpy writes it beside the genotype)."""

    def __init__(self, network, ninputs: int):
        self.network = network
        self.stats = ObservationStatistics(ninputs)
        self.norms: dict[str, np.ndarray] = {}

    def to_arrays(self) -> dict[str, np.ndarray]:
        """What a checkpoint keeps of it: the statistics, and each best's (mean, std)."""
        return dict({f"norm_{k}": v.copy() for k, v in self.norms.items()}, obs_stats=self.stats.to_array())

    def restore(self, arrays: dict) -> None:
        """As a checkpoint's arrays (:meth:`to_arrays`) describe it."""
        if "obs_stats" in arrays:
            self.stats = ObservationStatistics.from_array(arrays["obs_stats"])
        self.norms = {k[len("norm_"):]: v.copy() for k, v in arrays.items() if k.startswith("norm_")}

    def apply(self) -> None:
        """This generation's normalisation, from the episodes of the ones before."""
        self.network.set_normalization(*self.stats.mean_std())

    def current(self) -> np.ndarray:
        """[mean, std] the network normalises with now."""
        return np.concatenate([self.network.mean, self.network.std])

    def keep_for_new_bests(self, state, bests_before) -> None:
        """A best found this generation keeps the (mean, std) it was evaluated with."""
        for name, before, now in (("best", bests_before[0], state.best_params),
                                  ("best_gen", bests_before[1], state.best_gen_params)):
            if now is not None and now is not before:
                self.norms[name] = self.current()


class GenerationStep:
    """Runs the generations of one seed on this rank; :meth:`run` is one generation.

    ``max_steps`` and ``max_generations`` (the run's budget) only decide whether the next generation is
    certain to run, so that its samples may share this one's test phase."""

    def __init__(self, strategy, evaluator, comm, checksumeach: int, max_steps: int,
                 max_generations: int | None = None):
        self.strategy, self.evaluator, self.comm = strategy, evaluator, comm
        self.checksumeach = checksumeach
        self.max_steps, self.max_generations = max_steps, max_generations
        self.tested = evaluator.nttrials > 0
        task = evaluator.task
        self.normalisation = Normalisation(task.network, task.ninputs) if task.network.normalize else None
        self._next_samples = None  # the next generation's samples, run with this one's test
        self._carried_seconds = 0.0  # the share of this one's test phase that was theirs

    def warm_up(self) -> float:
        """Load (or compile) what a generation calls, on copies: nothing of the run changes. Seconds."""
        started = time.perf_counter()
        scratch = copy.deepcopy(self.strategy)
        self.evaluator.warm_up(scratch.keyed_candidates())
        none = RankShare(np.zeros(0, np.int64), lambda local: local)
        scratch.tell(np.zeros(scratch.popsize), centroid_fitness=0.0, share=none)
        return time.perf_counter() - started

    def run(self, stop, before: Callable[[], None] | None = None) -> tuple[GenerationRecord, bool]:
        """The next generation; returns its record and whether the ranks agreed to stop after it.

        ``stop``: the run's :class:`evoseed.signals.StopRequest`; a stop read during the sample phase ends
        the run after this generation, and once read, after its last phase. ``before``: see the module.
        Its seconds are its own work's: a phase that runs this generation's test with the next one's
        samples shares its time between the two by their steps."""
        es, evaluator = self.strategy, self.evaluator
        state = es.state
        start = time.perf_counter()
        g = state.generation + 1
        steps_before = state.steps
        if self.normalisation is not None:
            self.normalisation.apply()
        bests = (state.best_params, state.best_gen_params)
        samples, self._next_samples = self._next_samples, None
        carried_in, carried_out, self._carried_seconds = self._carried_seconds, 0.0, 0.0
        if samples is None:
            samples = self.samples(stop=lambda: stop.read(g if self.tested else g + 1), before=before)
            before = None
        stopping = samples.stop_requested
        state.steps += samples.steps
        times, rank_seconds = samples.times, [samples.rank_seconds]

        t_update = time.perf_counter()
        info, comm_s = self.update(samples)
        update_s = time.perf_counter() - t_update - comm_s

        if self.tested:
            x_gen = np.asarray(info["test_candidate"], dtype=np.float64)
            read_stop = lambda: stop.read(g + 1)  # noqa: E731 - the test is g's last phase
            if self._next_generation_certain():
                following, test = self.test_and_next_samples(x_gen, stop=read_stop, before=before)
                stopping = stopping or following.stop_requested
                if stopping:  # the run stops after this generation: a resume runs them again; their time was spent here
                    times, rank_seconds = times + following.times, rank_seconds + [following.rank_seconds]
                else:  # their share of the phase is the next generation's
                    self._next_samples, carried_out = following, following.times.total
            else:
                test = self.test(x_gen, stop=read_stop, before=before)
                stopping = stopping or test.stop_requested
            state.steps += test.steps
            times, rank_seconds = times + test.times, rank_seconds + [test.rank_seconds]
            es.update_best_generalisation(test.fitness, x_gen)
        if self.normalisation is not None:
            self.normalisation.keep_for_new_bests(state, bests)
            self.normalisation.stats.add(samples.stats)
            if self.tested:
                self.normalisation.stats.add(test.stats)

        t_check = time.perf_counter()
        if state.generation % self.checksumeach == 0:
            check_same_state(self.comm, state.fingerprint(), state.generation)
        end = time.perf_counter()
        update_s += end - t_check
        times = times + PhaseTimes(comm=comm_s)
        self._carried_seconds = carried_out
        record = GenerationRecord(
            generation=state.generation, steps=state.steps, best_fitness=state.best_fitness,
            best_generalisation=state.best_gen_fitness, mean_sample_fitness=info["mean_fitness"],
            centroid_fitness=math.nan if samples.centroid_fitness is None else samples.centroid_fitness,
            best_sample_fitness=info["best_sample_fitness"],
            seconds=end - start - carried_out + carried_in, noise_s=times.noise, evaluate_s=times.evaluate,
            wait_s=times.wait, comm_s=times.comm, update_s=update_s,
            idle_share=idle_share(*rank_seconds), nan_fitness=info["nan_count"],
            generation_steps=state.steps - steps_before, tested=self.tested,
            weight_size=float(np.mean(np.abs(state.centroid))))
        return record, stopping

    # -- the pieces, each as :meth:`run` uses it (a measurement times them one by one) -----------

    def samples(self, stop=False, before=None):
        """The phase of the strategy's candidates and centroid: :class:`evoseed.evaluation.SampleResults`."""
        return self.evaluator.evaluate(self.strategy.keyed_candidates(), stop=stop, before=before)[0]

    def test(self, x_gen: np.ndarray, stop=False, before=None):
        """The generalisation test of ``x_gen``, the generation just updated: :class:`~evoseed.evaluation.TestResults`."""
        return self.evaluator.evaluate(test=(x_gen, self.strategy.state.generation), stop=stop, before=before)[1]

    def test_and_next_samples(self, x_gen: np.ndarray, stop=False, before=None):
        """:meth:`test` and the next generation's :meth:`samples` in one phase: (samples, test)."""
        return self.evaluator.evaluate(self.strategy.keyed_candidates(), (x_gen, self.strategy.state.generation),
                                       stop, before)

    def update(self, samples) -> tuple[dict, float]:
        """The strategy's update from the samples' fitness, the sum over the ranks its own: (its information,
        the seconds the sums spent communicating)."""
        share = RankShare(samples.pairs_here, self.comm.allreduce_sum_int64)
        info = self.strategy.tell(samples.fitness, centroid_fitness=samples.centroid_fitness, share=share)
        return info, share.comm_seconds

    def _next_generation_certain(self) -> bool:
        """Whether the generation after this one runs whatever its test costs (budget left beyond a test
        of full-length episodes, under the generation cap; the same on every rank: a stop asked is agreed
        through the phase), and its samples may run with this generation's test: they do not depend on
        it without ``normalize``."""
        state = self.strategy.state
        longest_test = self.evaluator.nttrials * self.evaluator.task.max_steps
        return (self.normalisation is None and state.steps + longest_test < self.max_steps
                and (self.max_generations is None or state.generation < self.max_generations))
