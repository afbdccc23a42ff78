"""``evoseed train``: set a run up, then run its generations (:mod:`evoseed.generation`) until the budget
is spent or a stop is asked, writing its files.

``[ADAPT] algo`` chooses the strategy (:mod:`evoseed.es.registry`). Every rank runs this loop on the
same state; only fitness values travel. Rank 0 alone prints and writes: each generation's records,
its checkpoint every ``checkpointeach`` generations, the results every ``saveeach`` minutes.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evoseed.config import Config, load_config, override_budget, parse_config
from evoseed.errors import EvoseedError, StopRequested
from evoseed.es.registry import describe, make_strategy, restore_strategy
from evoseed.evaluation import Evaluator
from evoseed.faults import FaultInjection
from evoseed.generation import GenerationStep, Normalisation
from evoseed.io.lock import RunLock
from evoseed.io.run_folder import RunFolder
from evoseed.memory import check_memory
from evoseed.parallel.agreement import on_every_rank
from evoseed.record import GenerationRecord, LogArray, steps_per_second
from evoseed.signals import FORWARDED, StopRequest
from evoseed.task import Task, print_notices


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


def is_finished(steps: int, generation: int, max_steps: int, max_generations: int | None) -> bool:
    """Whether a run at ``steps`` and ``generation`` has spent its budget or reached its generation cap."""
    return steps >= max_steps or (max_generations is not None and generation >= max_generations)


class Run:
    """One seed of a training run on this rank: the loop around :class:`evoseed.generation.GenerationStep`
    (budget, stops, files)."""

    def __init__(self, config: Config, seed: int, folder: RunFolder, comm, task: Task, quiet: bool = False,
                 out=print, max_generations: int | None = None, stop: StopRequest | None = None):
        self.config, self.seed, self.folder, self.comm, self.task = config, seed, folder, comm, task
        self.is_root = comm.rank == 0
        self.quiet, self.out = quiet, out
        self.max_steps = config.adapt.maxsteps_total
        self.max_generations = max_generations
        self.evaluator = Evaluator(task, seed, comm)
        self._use(make_strategy(config.adapt, task.initial_params(seed), seed))
        self.records: list[GenerationRecord] = []
        self.log = LogArray()  # the records as the checkpoint's array
        self.fault = FaultInjection.from_environment()
        self.total_timings: dict[str, float] = {}
        self.stop = stop or StopRequest()
        self.elapsed_before = 0.0  # seconds of earlier sessions of this run (resume)

    def _use(self, strategy) -> None:
        self.es = strategy
        self.step = GenerationStep(strategy, self.evaluator, self.comm, self.config.adapt.checksumeach, self.max_steps,
                                   self.max_generations)

    @property
    def normalisation(self) -> Normalisation | None:
        return self.step.normalisation

    # -- checkpoints -----------------------------------------------------------------------------

    def checkpoint(self, runtime: float, finished: bool = False) -> None:
        self._checkpoint_of_now(runtime, finished)()

    def _checkpoint_of_now(self, runtime: float, finished: bool = False):
        """A function that writes the checkpoint of the run as it stands now, whenever it is called: the
        state copied (the log's rows up to now never change)."""
        extra = {} if self.normalisation is None else self.normalisation.to_arrays()
        state = self.es.state.copy()
        log, noise_mode = self.log.rows, self.es.noise_mode
        return lambda: self.folder.write_checkpoint(self.seed, state, log, self.config, runtime, finished, noise_mode,
                                                    extra)

    def restore(self, meta: dict, arrays: dict) -> None:
        """Continue from a checkpoint: the state, the statistics and the records exactly as they were."""
        self._use(restore_strategy(self.config.adapt, self.task.initial_params(self.seed), self.seed, meta, arrays))
        self.records = [GenerationRecord.from_log_row(row) for row in arrays["log"]]
        self.log = LogArray(arrays["log"])
        self.elapsed_before = float(meta.get("runtime", 0.0))
        if self.normalisation is not None:
            self.normalisation.restore(arrays)

    def current_norm(self) -> np.ndarray | None:
        """[mean, std] the network normalises with now (``normalize = 1``; None otherwise)."""
        return None if self.normalisation is None else self.normalisation.current()

    def save_results(self, runtime: float) -> None:
        norms = None if self.normalisation is None else dict(self.normalisation.norms, centroid=self.current_norm())
        self.folder.write_results(self.seed, self.es.state, self.records, runtime, norms, self.config.dialect,
                                  self.config.adapt.maxsteps_total)

    @property
    def finished(self) -> bool:
        s = self.es.state
        return is_finished(s.steps, s.generation, self.max_steps, self.max_generations)

    # -- the loop ------------------------------------------------------------------------------

    def run(self) -> RunSummary:
        start = time.perf_counter()
        steps_before = self.es.state.steps
        if self.is_root:
            resumed = f", resumed at generation {self.es.state.generation}" if self.es.state.generation else ""
            self.out(f"seed {self.seed}: {self.task.name}, {self.task.nparams} parameters, {describe(self.config.adapt)}, "
                     f"budget {self.max_steps} steps, {self.comm.size} rank(s), noise mode {self.es.noise_mode}{resumed}")
        self.stop.after = self.es.state.generation + 1  # what a stop asked during the start-up ends after
        # start-up (loading the compiled code) stays out of the generations' figures, reported apart
        self.total_timings["start-up"] = self.total_timings.get("start-up", 0.0) + self.step.warm_up()
        pending = _Once(None)
        try:
            self._generations(start, pending)
        except BaseException:
            pending.run_quietly()  # the checkpoint of the last whole generation: the run resumes from there
            raise
        self.evaluator.close()  # a checkpoint still pending is replaced by the final one below
        seconds = time.perf_counter() - start
        runtime = self.elapsed_before + seconds
        if self.is_root:
            self.save_results(runtime)
            self.checkpoint(runtime, finished=True)
        s = self.es.state
        return RunSummary(self.seed, s.generation, s.steps, s.best_fitness, s.best_gen_fitness, seconds,
                          s.steps - steps_before, dict(self.total_timings))

    def _generations(self, start: float, pending: _Once) -> None:
        """Generations until the run is finished (or stopped as asked), rank 0 writing as it goes: a
        generation's checkpoint is written at the start of the next one's first phase (``pending``)."""
        a = self.config.adapt
        last_save = time.monotonic()
        while not self.finished:
            if self.fault is not None:
                self.fault.maybe_strike(self.comm.rank, self.es.state)
            record, stop = self.step.run(self.stop, before=pending.take())
            self.records.append(record)
            self.log.append(record)
            for k in ("noise", "evaluate", "wait", "comm", "update"):
                self.total_timings[k] = self.total_timings.get(k, 0.0) + getattr(record, f"{k}_s")
            runtime = self.elapsed_before + time.perf_counter() - start
            if self.is_root:
                if not self.quiet:
                    self.out(record.terminal_line(self.max_steps))
                if a.saveeachg > 0 and record.generation % a.saveeachg == 0:  # before the checkpoint: resumable
                    self.folder.write_generation(self.seed, self.es.state, self.current_norm())
                if stop:
                    self.checkpoint(runtime)
                elif record.generation % a.checkpointeach == 0:  # written while the other ranks run chunks
                    pending.set(self._checkpoint_of_now(runtime))
                if stop or (a.saveeach > 0 and time.monotonic() - last_save > 60 * a.saveeach):
                    self.save_results(runtime)
                    last_save = time.monotonic()
            if stop:
                self.evaluator.close()
                raise StopRequested(f"stopped as asked after generation {record.generation}; its files and "
                                    f"checkpoint are written; continue with: evoseed train --resume "
                                    f"{self.folder.path}", exit_code=128 + (self.stop.signum or FORWARDED))


class _Once:
    """Work left for later, run at most once: by whoever takes it, or on the way out of a failed run."""

    def __init__(self, work):
        self.work = work

    def set(self, work) -> None:
        self.work = work

    def take(self):
        """The work (None if none), now no longer pending: the taker runs it."""
        work, self.work = self.work, None
        return work

    def run_quietly(self) -> None:
        """Run the work if still pending; a failure to do it leaves the error being raised the one to report."""
        work = self.take()
        if work is not None:
            try:
                work()
            except Exception:  # noqa: BLE001 - the error being raised is the one to report
                pass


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
            if task.env_source is not None and not resume:
                folder.copy_env_module(task.env_source)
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
    if comm.rank == 0:
        print_notices(task)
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
