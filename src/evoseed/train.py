"""The generation loop: ask, evaluate (shared out over ranks), exchange, tell, log, save.

One generation is evorobotpy's (``bin/salimans.py``, docs/openai_es.md section 2): evaluate the 2B
samples and the centroid, then the generalisation test of the better of the two, then the update.
``[ADAPT] algo`` chooses the strategy (:mod:`evoseed.es.registry`); SSS, CMA-ES, xNES and sNES run the
same loop on their lambda = sampleSize candidates (docs/strategies.md).
Every rank runs this loop on the same state; only fitness values travel, and a checksum of the
state is compared across ranks every ``checksumeach`` generations. Rank 0 alone prints and writes.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evoseed.config import Config, load_config, override_budget, parse_config
from evoseed.errors import EvoseedError, StopRequested
from evoseed.es.registry import make_strategy
from evoseed.evaluation import Evaluator, PhaseTimes, resolve_noise_mode
from evoseed.faults import FaultInjection
from evoseed.io.lock import RunLock
from evoseed.io.run_folder import RunFolder
from evoseed.memory import check_memory
from evoseed.parallel.agreement import check_same_state, on_every_rank
from evoseed.policies.normalization import ObservationStatistics
from evoseed.record import GenerationRecord, LogArray, steps_per_second
from evoseed.signals import FORWARDED, StopRequest
from evoseed.task import Task


@dataclass
class RunSummary:
    seed: int
    generations: int
    steps: int
    best_fitness: float
    best_gen_fitness: float
    seconds: float  # of this session (a resumed run counts from the resume)
    steps_this_session: int
    timings: dict

    def time_split(self) -> str:
        return ", ".join(f"{k} {v:.1f} s" for k, v in self.timings.items())


def _idle_share(*rank_seconds: np.ndarray) -> float:
    """Rank-seconds spent waiting for the slowest rank, over all rank-seconds of the work phases."""
    slowest = [np.maximum.reduce(r) for r in rank_seconds]  # numpy's C calls (cold after the kernel)
    busiest = sum(slowest)
    idle = sum(np.add.reduce(m - r) for m, r in zip(slowest, rank_seconds))
    return float(idle / (len(rank_seconds[0]) * busiest)) if busiest > 0 else 0.0


def is_finished(steps: int, generation: int, max_steps: int, max_generations: int | None) -> bool:
    """Whether a run at ``steps`` and ``generation`` has spent its budget or reached its generation cap."""
    return steps >= max_steps or (max_generations is not None and generation >= max_generations)


class Run:
    """One seed of a training run on this rank."""

    def __init__(self, config: Config, seed: int, folder: RunFolder, comm, task: Task, quiet: bool = False,
                 out=print, max_generations: int | None = None, stop: StopRequest | None = None):
        self.config, self.seed, self.folder, self.comm, self.task = config, seed, folder, comm, task
        self.is_root = comm.rank == 0
        self.quiet, self.out = quiet, out
        a = config.adapt
        self.es = make_strategy(a, task.initial_params(seed), seed)
        # the reduce mode sums OpenAI-ES's weighted noise; the other strategies rebuild what they need
        self.noise_mode = resolve_noise_mode(a.noise_mode) if a.algo == "Salimans" else "shared"
        self.evaluator = Evaluator(task, seed, comm, self.noise_mode, pairs=self.es.pairs)
        self.max_steps = a.maxsteps_total
        self.max_generations = max_generations
        self.records: list[GenerationRecord] = []
        self.log = LogArray()  # the records as the checkpoint's array
        self.fault = FaultInjection.from_environment()
        self.total_timings: dict[str, float] = {}
        self.stop = stop or StopRequest()
        self.elapsed_before = 0.0  # seconds of earlier sessions of this run (resume)
        self._next_samples = None  # the next generation's samples, run with this one's test
        self._carried_seconds = 0.0  # the share of the time of this one's test phase that was theirs
        # normalize = 1: the observation statistics, and the (mean, std) each best was evaluated with
        self.obs_stats = ObservationStatistics(task.ninputs) if task.network.normalize else None
        self.norms: dict[str, np.ndarray] = {}

    # -- checkpoints -----------------------------------------------------------------------------

    def checkpoint(self, runtime: float, finished: bool = False) -> None:
        self._checkpoint_of_now(runtime, finished)()

    def _checkpoint_of_now(self, runtime: float, finished: bool = False):
        """A function that writes the checkpoint of the run as it stands now, whenever it is called: the
        state copied (the log's rows up to now never change)."""
        extra = {f"norm_{k}": v.copy() for k, v in self.norms.items()}
        if self.obs_stats is not None:
            extra["obs_stats"] = self.obs_stats.to_array()
        state = self.es.state
        state = type(state).from_arrays(*state.to_arrays())
        log, noise_mode = self.log.rows, self.noise_mode
        return lambda: self.folder.write_checkpoint(self.seed, state, log, self.config, runtime, finished, noise_mode,
                                                    extra)

    def restore(self, meta: dict, arrays: dict) -> None:
        """Continue from a checkpoint: the state, the statistics and the records exactly as they were."""
        self.es.state = type(self.es.state).from_arrays(meta, arrays)
        if self.config.adapt.algo == "Salimans":
            self.noise_mode = self.evaluator.noise_mode = resolve_noise_mode(self.config.adapt.noise_mode,
                                                                             meta.get("noise_mode"))
        self.records = [GenerationRecord.from_log_row(row) for row in arrays["log"]]
        self.log = LogArray(arrays["log"])
        self.elapsed_before = float(meta.get("runtime", 0.0))
        if self.obs_stats is not None and "obs_stats" in arrays:
            self.obs_stats = ObservationStatistics.from_array(arrays["obs_stats"])
        self.norms = {k[len("norm_"):]: v.copy() for k, v in arrays.items() if k.startswith("norm_")}

    def current_norm(self) -> np.ndarray | None:
        """[mean, std] the network normalises with now (``normalize = 1``; None otherwise)."""
        if self.obs_stats is None:
            return None
        return np.concatenate([self.task.network.mean, self.task.network.std])

    def save_results(self, runtime: float) -> None:
        norms = None if self.obs_stats is None else dict(self.norms, centroid=self.current_norm())
        self.folder.write_results(self.seed, self.es.state, self.records, runtime, norms)

    @property
    def finished(self) -> bool:
        s = self.es.state
        return is_finished(s.steps, s.generation, self.max_steps, self.max_generations)

    # -- one generation --------------------------------------------------------------------------

    def generation(self) -> tuple[GenerationRecord, bool]:
        """Run the next generation; returns its record and whether the ranks agreed to stop after it.

        Its seconds are its own work's: a phase that runs this generation's test with the next one's
        samples shares its time between the two by their steps (:meth:`Evaluator.test_and_next_samples`)."""
        es, state = self.es, self.es.state
        start = time.perf_counter()
        if self.fault is not None:
            self.fault.maybe_strike(self.comm.rank, state)
        g = state.generation + 1
        steps_before = state.steps
        if self.obs_stats is not None:  # this generation's normalisation, from the episodes of the ones before
            self.task.network.set_normalization(*self.obs_stats.mean_std())
        bests = (state.best_params, state.best_gen_params)
        tested = self.evaluator.nttrials > 0
        samples, self._next_samples = self._next_samples, None  # run with the previous generation's test
        carried_in, carried_out = self._carried_seconds, 0.0
        self._carried_seconds = 0.0
        if samples is None:  # a stop read here ends the run after g; once read, after g's last phase
            samples = self.evaluator.samples_and_centroid(es, stop=lambda: self.stop.read(g if tested else g + 1))
        stop = samples.stop_requested
        state.steps += samples.steps
        times, rank_seconds = samples.times, [samples.rank_seconds]
        if tested:  # chosen before the update moves the centroid
            x_gen = np.array(es.generalisation_candidate(samples.fitness, samples.centroid_fitness), dtype=np.float64)
        t_update = time.perf_counter()
        noise_sum, noise_times = self.evaluator.noise_sum(es, es.pair_weights(samples.fitness))
        info = es.tell(samples.fitness, centroid_fitness=samples.centroid_fitness, noise_sum=noise_sum)
        update_s = time.perf_counter() - t_update - noise_times.comm  # the noise sum included (issue 15's columns)
        if tested:
            read_stop = lambda: self.stop.read(g + 1)  # noqa: E731 - the test is g's last phase
            if self._next_generation_certain():
                test, following = self.evaluator.test_and_next_samples(x_gen, es, stop=read_stop)
                stop = stop or following.stop_requested
                if stop:  # the run stops after this generation: a resume runs them again; their time was spent here
                    times, rank_seconds = times + following.times, rank_seconds + [following.rank_seconds]
                else:  # their share of the phase is the next generation's
                    self._next_samples, carried_out = following, following.times.total
            else:
                test = self.evaluator.generalisation(x_gen, state.generation, stop=read_stop)
                stop = stop or test.stop_requested
            state.steps += test.steps
            times, rank_seconds = times + test.times, rank_seconds + [test.rank_seconds]
            es.update_best_generalisation(test.fitness, x_gen)
        if self.obs_stats is not None:
            self._keep_normalisation(bests)
            self.obs_stats.add(samples.stats)
            if tested:
                self.obs_stats.add(test.stats)
        t_check = time.perf_counter()
        if state.generation % self.config.adapt.checksumeach == 0:
            check_same_state(self.comm, state.fingerprint(), state.generation)
        end = time.perf_counter()
        update_s += end - t_check
        times = times + PhaseTimes(comm=noise_times.comm)
        record = GenerationRecord(
            generation=state.generation, steps=state.steps, best_fitness=state.best_fitness,
            best_generalisation=state.best_gen_fitness, mean_sample_fitness=info["mean_fitness"],
            centroid_fitness=samples.centroid_fitness, best_sample_fitness=info["best_sample_fitness"],
            seconds=end - start - carried_out + carried_in, noise_s=times.noise, evaluate_s=times.evaluate,
            wait_s=times.wait, comm_s=times.comm, update_s=update_s,
            idle_share=_idle_share(*rank_seconds), nan_fitness=info["nan_count"],
            generation_steps=state.steps - steps_before, tested=tested)
        self._carried_seconds = carried_out
        self.records.append(record)
        self.log.append(record)
        for k in ("noise", "evaluate", "wait", "comm", "update"):
            self.total_timings[k] = self.total_timings.get(k, 0.0) + getattr(record, f"{k}_s")
        return record, stop

    def _next_generation_certain(self) -> bool:
        """Whether the generation after this one runs whatever its test costs (budget left beyond a test
        of full-length episodes, under the generation cap; the same on every rank: a stop asked is agreed
        through the phase), and its samples may run with
        this generation's test: they do not depend on it without ``normalize``. Then the two run as one
        phase (:meth:`Evaluator.test_and_next_samples`)."""
        state = self.es.state
        longest_test = self.evaluator.nttrials * self.task.max_steps
        return (self.obs_stats is None and state.steps + longest_test < self.max_steps
                and (self.max_generations is None or state.generation < self.max_generations))

    def _keep_normalisation(self, bests_before) -> None:
        """A best found this generation keeps the (mean, std) it was evaluated with (evorobotpy's files)."""
        current = self.current_norm()
        state = self.es.state
        for name, before, now in (("best", bests_before[0], state.best_params),
                                  ("best_gen", bests_before[1], state.best_gen_params)):
            if now is not None and now is not before:
                self.norms[name] = current

    # -- the loop ------------------------------------------------------------------------------

    def run(self) -> RunSummary:
        start = time.perf_counter()
        a = self.config.adapt
        steps_before = self.es.state.steps
        if self.is_root:
            resumed = f", resumed at generation {self.es.state.generation}" if self.es.state.generation else ""
            population = f"{a.pairs} pairs" if a.algo == "Salimans" else f"{a.algo}, population {a.pairs}"
            self.out(f"seed {self.seed}: {self.task.name}, {self.task.nparams} parameters, {population}, "
                     f"budget {self.max_steps} steps, {self.comm.size} rank(s), noise mode {self.noise_mode}{resumed}")
        self.stop.after = self.es.state.generation + 1  # what a stop asked during the start-up ends after
        # start-up (loading the compiled code) stays out of the generations' figures, reported apart
        self.total_timings["start-up"] = self.total_timings.get("start-up", 0.0) + self.evaluator.warm_up(self.es)
        try:
            self._generations(start)
        except BaseException:
            self._write_deferred()
            raise
        self.evaluator.deferred()  # a checkpoint left for a next phase: the final one below replaces it
        self.evaluator.close()
        seconds = time.perf_counter() - start
        runtime = self.elapsed_before + seconds
        if self.is_root:
            self.save_results(runtime)
            self.checkpoint(runtime, finished=True)
        s = self.es.state
        return RunSummary(self.seed, s.generation, s.steps, s.best_fitness, s.best_gen_fitness, seconds,
                          s.steps - steps_before, dict(self.total_timings))

    def _write_deferred(self) -> None:
        """On the way out of a failed run, write the checkpoint left for the next phase (a whole generation's,
        consistent): the run resumes from there. A failure to write it leaves the one before, and the
        first error is what the user sees."""
        work = self.evaluator.deferred()
        if work is not None:
            try:
                work()
            except Exception:  # noqa: BLE001 - the error being raised is the one to report
                pass

    def _generations(self, start: float) -> None:
        """Generations until the run is finished (or stopped as asked), rank 0 writing as it goes."""
        a = self.config.adapt
        last_save = time.monotonic()
        while not self.finished:
            record, stop = self.generation()
            runtime = self.elapsed_before + time.perf_counter() - start
            if self.is_root:
                if not self.quiet:
                    self.out(record.terminal_line(self.max_steps))
                if a.saveeachg > 0 and record.generation % a.saveeachg == 0:  # before the checkpoint: resumable
                    self.folder.write_generation(self.seed, self.es.state, self.current_norm())
                if stop:
                    self.checkpoint(runtime)
                elif record.generation % a.checkpointeach == 0:  # written while the other ranks run chunks
                    self.evaluator.defer(self._checkpoint_of_now(runtime))
                if stop or (a.saveeach > 0 and time.monotonic() - last_save > 60 * a.saveeach):
                    self.save_results(runtime)
                    last_save = time.monotonic()
            if stop:
                self.evaluator.close()
                raise StopRequested(f"stopped as asked after generation {record.generation}; its files and "
                                    f"checkpoint are written; continue with: evoseed train --resume "
                                    f"{self.folder.path}", exit_code=128 + (self.stop.signum or FORWARDED))


# -- setting up -------------------------------------------------------------------------------------


def _setup(config_path: str | None, folder: RunFolder, comm, maxmsteps: float | None, resume: bool,
           seed: int, replications: int, max_generations: int | None,
           overwrite: bool = False) -> tuple[Config, Task, dict, RunLock | None]:
    """Load and check everything before the first generation, then (rank 0) lock the folder's seeds and
    write the manifest; returns (config, task, manifest, the lock on rank 0).

    Every refusal comes before anything is written: a bad config, a run that needs more memory than the
    machine has, a resume whose seed has results but no checkpoint. The checks that depend on what the
    folder holds are made again once the lock is held: a run started at the same instant has had no
    chance to write in between."""
    restored_config = None
    if resume:
        manifest = folder.read_manifest()
        saved_text, from_checkpoint = folder.saved_config_text(manifest)
        saved_config = folder.saved_config_path(manifest)
        if config_path is None and from_checkpoint:
            config = parse_config(saved_text, source=str(saved_config))
        else:
            config = load_config(config_path or saved_config)
        if config_path is not None:  # a changed config may only change what does not alter the run
            from evoseed.io.checkpoint import check_compatible

            check_compatible(folder.path, saved_text, config)
        if from_checkpoint:
            restored_config = saved_text
        budget = maxmsteps if maxmsteps is not None else manifest.get("maxmsteps")
        config = override_budget(config, budget)
        manifest = dict(manifest, maxmsteps=budget,
                        max_generations=max_generations if max_generations is not None
                        else manifest.get("max_generations"))
    else:
        if config_path is None:
            raise EvoseedError("train: give a config with -f CONFIG (or --resume OUTDIR)")
        if not overwrite:
            folder.refuse_to_overwrite(seed, replications)
        config = override_budget(load_config(config_path), maxmsteps)
        manifest = {"config": Path(config.path).name, "seed": seed, "replications": replications,
                    "maxmsteps": maxmsteps, "max_generations": max_generations}
    task = Task(config)  # validates the environment and the network now, not mid-run
    check_memory(config, task.nparams, comm.size)
    seeds = range(int(manifest["seed"]), int(manifest["seed"]) + int(manifest["replications"]))

    def check_folder() -> bool:
        """Refuse what the folder holds now; True if a resume has nothing left to run."""
        finished = resume
        if resume:  # every seed must continue from its checkpoint, which must fit
            cap = manifest.get("max_generations")
            for s in seeds:
                folder.refuse_resume_without_checkpoint(s, manifest["config"])
                meta = (folder.read_checkpoint(s, config, task.nparams) or ({},))[0]
                finished = finished and bool(meta) and is_finished(meta["steps"], meta["generation"],
                                                                   config.adapt.maxsteps_total, cap)
        elif not overwrite:
            folder.refuse_to_overwrite(seed, replications)
        return finished

    check_folder()
    manifest = dict(manifest, workers=comm.size)  # what a plain --resume starts again
    lock = None
    if comm.rank == 0:
        folder.create()
        lock = RunLock(folder.path, seeds).acquire()
        try:
            nothing_to_run = check_folder()
            folder.remove_temporary_files(seeds)
            if restored_config is not None:
                folder.restore_config(manifest, restored_config)
            elif not resume:
                folder.copy_config(config)
            if not nothing_to_run:  # a resume of a finished run changes nothing
                folder.write_manifest(manifest)
        except BaseException:
            lock.release()
            raise
    return config, task, manifest, lock


def _resume_seed(run: Run, comm, out) -> bool:
    """Load this seed's checkpoint into ``run`` if there is one; True if the seed is already finished."""
    loaded = on_every_rank(comm, lambda: run.folder.read_checkpoint(run.seed, run.config, run.task.nparams))
    if loaded is None:
        return False
    run.restore(*loaded)
    if run.finished and comm.rank == 0:
        out(f"seed {run.seed}: already finished ({run.es.state.generation} generations)")
    return run.finished


def train(config_path: str | None, seed: int = 1, replications: int = 1, outdir: str = ".", comm=None,
          quiet: bool = False, out=print, maxmsteps: float | None = None,
          max_generations: int | None = None, resume: bool = False, overwrite: bool = False) -> list[RunSummary]:
    """``evoseed train``: run ``replications`` seeds (seed, seed + 1, ...) on every rank of ``comm``.

    With ``resume``, ``outdir`` is a folder an earlier ``evoseed train`` wrote: finished seeds are
    skipped, an interrupted one continues from its checkpoint, the rest start; ``config_path``
    (optional then) may change only the keys that do not alter the run. Without ``resume``, the
    files of an earlier run of the same seeds in ``outdir`` are replaced only with ``overwrite``.
    """
    if comm is None:
        from evoseed.parallel import get_communicator

        comm = get_communicator()
    folder = RunFolder(outdir)
    config, task, manifest, lock = on_every_rank(comm, lambda: _setup(config_path, folder, comm, maxmsteps, resume,
                                                                      seed, replications, max_generations, overwrite))
    first_seed, replications = int(manifest["seed"]), int(manifest["replications"])
    max_generations = manifest.get("max_generations")

    summaries = []
    try:
        with StopRequest(announce=comm.rank == 0) as stop:
            for r in range(replications):
                run = Run(config, first_seed + r, folder, comm, task, quiet=quiet, out=out,
                          max_generations=max_generations, stop=stop)
                if resume and _resume_seed(run, comm, out):  # every rank reads the same checkpoint
                    run.evaluator.close()
                    continue
                summary = run.run()
                summaries.append(summary)
                if comm.rank == 0:
                    _print_summary(summary, out)
    except StopRequested as err:  # every rank stops at the same generation: a clean, collective exit
        err.quiet = comm.rank != 0
        raise
    except Exception as err:  # noqa: BLE001 - any failure on any rank must end the whole job
        if comm.size == 1:
            raise
        if isinstance(err, EvoseedError):
            message = f"evoseed: rank {comm.rank}: error: {err}"
        else:
            message = f"evoseed: rank {comm.rank}: unexpected error:\n{traceback.format_exc()}"
        comm.abort(message, getattr(err, "exit_code", 1))
    finally:
        if lock is not None:
            lock.release()
    return summaries


def _print_summary(summary: RunSummary, out) -> None:
    resumed = "" if summary.steps_this_session == summary.steps else f" ({summary.steps_this_session} since the resume)"
    out(f"seed {summary.seed}: done, {summary.generations} generations, {summary.steps} steps{resumed}, best "
        f"generalisation {summary.best_gen_fitness:.2f}, {summary.seconds:.1f} s, "
        f"{steps_per_second(summary.steps_this_session, summary.seconds).strip()}")
    out(f"seed {summary.seed}: time on rank 0: {summary.time_split()}")
