"""The generation loop: ask, evaluate (shared out over ranks), exchange, tell, log, save.

One generation is evorobotpy's (``bin/salimans.py``): evaluate the 2B samples, then the centroid,
then the generalisation test of the better of the two, then the update. Every rank runs this loop
on the same state; only fitness values travel, and a checksum of the parameters is compared
across ranks every ``checksumeach`` generations. Rank 0 alone prints and writes files.
"""

from __future__ import annotations

import os
import shutil
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from evoseed.config import Config, load_config
from evoseed.errors import EvoseedError
from evoseed.es import OpenAIES
from evoseed.evaluate import GenerationEvaluator, PhaseTimes, resolve_noise_mode
from evoseed.io.files import ensure_output_dir, fit_line, save_npy_atomic, write_bytes_atomic, write_text_atomic
from evoseed.task import Task


class DivergenceError(EvoseedError):
    """Ranks hold different parameters: the run can no longer be trusted."""

    exit_code = 3


@dataclass(frozen=True)
class FaultInjection:
    """For tests of failure handling: ``EVOSEED_FAULT=rank:generation:kind`` makes one rank fail.

    ``raise`` raises an error at the start of that generation; ``diverge`` nudges that rank's
    centroid by one ulp, which the cross-rank checksum must catch.
    """

    rank: int
    generation: int
    kind: str

    @classmethod
    def from_environment(cls) -> FaultInjection | None:
        spec = os.environ.get("EVOSEED_FAULT")
        if not spec:
            return None
        rank, generation, kind = spec.split(":")
        return cls(int(rank), int(generation), kind)

    def maybe_strike(self, rank: int, state) -> None:
        if rank != self.rank or state.generation + 1 != self.generation:
            return
        if self.kind == "raise":
            raise RuntimeError(f"injected fault (EVOSEED_FAULT) at generation {self.generation}")
        if self.kind == "diverge":
            state.centroid = state.centroid.copy()
            state.centroid[0] = np.nextafter(state.centroid[0], np.inf)


@dataclass
class RunSummary:
    seed: int
    generations: int
    steps: int
    best_fitness: float
    best_gen_fitness: float
    seconds: float
    timings: dict

    def time_split(self) -> str:
        return ", ".join(f"{k} {v:.1f} s" for k, v in self.timings.items())


class Run:
    """One seed of a training run on this rank."""

    def __init__(self, config: Config, seed: int, outdir: Path, comm, quiet: bool = False, out=print,
                 max_generations: int | None = None):
        self.config = config
        self.seed = seed
        self.outdir = outdir
        self.comm = comm
        self.is_root = comm.rank == 0
        self.quiet = quiet
        self.out = out
        self.task = Task(config)
        a = config.adapt
        self.es = OpenAIES(self.task.initial_params(seed), pairs=a.pairs, noise_std=a.noise_std,
                           stepsize=a.stepsize, wdecay=bool(a.wdecay), seed=seed)
        self.noise_mode = resolve_noise_mode(a.noise_mode, self.task.nparams)
        self.evaluator = GenerationEvaluator(self.task, seed, comm, self.noise_mode)
        self.max_steps = a.maxsteps_total
        self.max_generations = max_generations
        self.stats: list[list[float]] = []
        self.last = {}
        self.fault = FaultInjection.from_environment()
        self.total_timings: dict[str, float] = {}
        self.log_rows: list[list[float]] = []

    # -- the loop ------------------------------------------------------------------------------

    def generation(self) -> dict:
        es, state = self.es, self.es.state
        start = time.perf_counter()
        if self.fault is not None:
            self.fault.maybe_strike(self.comm.rank, state)
        samples = self.evaluator.samples_and_centroid(es)
        state.steps += samples.steps
        gen_fit, gen_times, gen_compute = None, PhaseTimes(), np.zeros(self.comm.size)
        if self.evaluator.nttrials > 0:
            x_gen = es.generalisation_candidate(samples.fitness, samples.centroid_fitness)
            gen_fit, gen_steps, gen_times, gen_compute = self.evaluator.generalisation(x_gen)
            state.steps += gen_steps
        t_update = time.perf_counter()
        info = es.tell(samples.fitness, centroid_fitness=samples.centroid_fitness,
                       noise_sum=self.evaluator.noise_sum(es))
        if gen_fit is not None:
            es.update_best_generalisation(gen_fit, x_gen)
        if state.generation % self.config.adapt.checksumeach == 0:
            self.check_agreement()
        seconds = time.perf_counter() - start
        self.stats.append([state.steps, state.best_fitness, state.best_gen_fitness, info["mean_fitness"],
                           samples.centroid_fitness, info["best_sample_fitness"]])
        t = samples.times
        reduce_noise, reduce_comm = self.evaluator.last_noise_sum_times
        timings = {"noise": t.noise + reduce_noise, "evaluate": t.evaluate + gen_times.evaluate,
                   "wait": t.wait + gen_times.wait, "comm": t.comm + gen_times.comm + reduce_comm,
                   "update": time.perf_counter() - t_update - reduce_noise - reduce_comm}
        # idle share: rank-seconds spent waiting for the slowest rank, over all rank-seconds of work phases
        busiest = samples.rank_compute.max() + gen_compute.max()
        idle = (samples.rank_compute.max() - samples.rank_compute).sum() + (gen_compute.max() - gen_compute).sum()
        idle_share = float(idle / (self.comm.size * busiest)) if busiest > 0 else 0.0
        self.last = dict(info, centroid_fitness=samples.centroid_fitness, seconds=seconds,
                         gen_fitness=gen_fit, idle_share=idle_share, **timings)
        self.log_rows.append([state.generation, state.steps, state.best_fitness, state.best_gen_fitness,
                              info["mean_fitness"], samples.centroid_fitness, info["best_sample_fitness"],
                              seconds, timings["noise"], timings["evaluate"], timings["wait"], timings["comm"],
                              timings["update"], idle_share, info["nan_count"]])
        for k, v in timings.items():
            self.total_timings[k] = self.total_timings.get(k, 0.0) + v
        return self.last

    def check_agreement(self) -> None:
        """Compare a checksum of (centroid, Adam moments, generation) across ranks."""
        if self.comm.size == 1:
            return
        prints = self.comm.allgather_object(self.es.state.fingerprint())
        if len(set(prints)) > 1:
            odd = [r for r, p in enumerate(prints) if p != prints[0]]
            raise DivergenceError(f"parameter checksum differs across ranks at generation "
                                  f"{self.es.state.generation} (rank 0 vs ranks {odd}); the run is stopped")

    def run(self) -> RunSummary:
        start = time.perf_counter()
        last_save = time.monotonic()
        a = self.config.adapt
        if self.is_root and not self.quiet:
            self.out(f"seed {self.seed}: {self.task.name}, {self.task.nparams} parameters, {a.pairs} pairs, "
                     f"budget {self.max_steps} steps, {self.comm.size} rank(s), noise mode {self.noise_mode}")
        while self.es.state.steps < self.max_steps and (
                self.max_generations is None or self.es.state.generation < self.max_generations):
            before = self.es.state.steps
            info = self.generation()
            if self.is_root:
                if not self.quiet:
                    self.log_line(info, self.es.state.steps - before)
                if a.saveeach > 0 and time.monotonic() - last_save > 60 * a.saveeach:
                    self.save(time.perf_counter() - start)
                    last_save = time.monotonic()
        seconds = time.perf_counter() - start
        if os.environ.get("EVOSEED_DEBUG_TIMINGS"):
            import sys
            print(f"rank {self.comm.rank}: " + ", ".join(f"{k} {v:.2f}" for k, v in self.total_timings.items()), file=sys.stderr)
        if self.is_root:
            self.save(seconds)
        s = self.es.state
        return RunSummary(self.seed, s.generation, s.steps, s.best_fitness, s.best_gen_fitness, seconds,
                          dict(self.total_timings))

    def log_line(self, info: dict, steps: int) -> None:
        s = self.es.state
        gen = "-" if info["gen_fitness"] is None else f"{s.best_gen_fitness:.1f}"
        self.out(f"gen {s.generation:5d} steps {s.steps / 1e6:9.3f}M ({100 * s.steps / self.max_steps:5.1f}%) "
                 f"sample mean {info['mean_fitness']:7.1f} best {info['best_sample_fitness']:7.1f} "
                 f"centroid {info['centroid_fitness']:7.1f} bestg {gen:>7} | {info['seconds']:6.2f} s "
                 f"{steps / max(info['seconds'], 1e-9) / 1e6:5.2f} Msteps/s")

    # -- files -------------------------------------------------------------------------------

    def save(self, runtime: float) -> None:
        """evorobotpy's files for this seed, each written atomically."""
        s, d, seed = self.es.state, self.outdir, self.seed
        if s.best_params is not None:
            save_npy_atomic(d / f"bestS{seed}.npy", s.best_params)
        if s.best_gen_params is not None:
            save_npy_atomic(d / f"bestgS{seed}.npy", s.best_gen_params)
        save_npy_atomic(d / f"centroidS{seed}.npy", s.centroid)
        save_npy_atomic(d / f"statS{seed}.npy", np.asarray(self.stats, dtype=np.float64).reshape(-1))
        write_text_atomic(d / f"S{seed}.csv", log_csv(self.log_rows))
        last = self.stats[-1] if self.stats else [0.0] * 6
        write_text_atomic(d / f"S{seed}.fit", fit_line(seed, s.generation, s.steps, s.best_fitness,
                                                        s.best_gen_fitness, last[4], last[5], last[3],
                                                        s.centroid, runtime))


LOG_COLUMNS = ("generation", "steps", "best_fitness", "best_generalisation", "mean_sample_fitness",
               "centroid_fitness", "best_sample_fitness", "seconds", "noise_s", "evaluate_s", "wait_s", "comm_s",
               "update_s", "idle_share", "nan_fitness")


def log_csv(rows: list[list[float]]) -> str:
    """The per-generation log (``S<seed>.csv``, rank 0's view of the times) as CSV text."""
    lines = [",".join(LOG_COLUMNS)]
    for row in rows:
        gen, steps, *rest = row
        lines.append(",".join([str(int(gen)), str(int(steps))] + [repr(float(v)) for v in rest[:-1]]
                              + [str(int(rest[-1]))]))
    return "\n".join(lines) + "\n"


def copy_config(config: Config, outdir: Path) -> None:
    """Put the config used next to the results (the original bytes, comments included)."""
    source = Path(config.path)
    target = outdir / source.name
    if target.exists() and target.samefile(source):
        return
    write_bytes_atomic(target, source.read_bytes())


def override_budget(config: Config, maxmsteps: float | None) -> Config:
    """The config with ``[ADAPT] maxmsteps`` replaced (command-line override), validated."""
    if maxmsteps is None:
        return config
    try:
        return replace(config, adapt=replace(config.adapt, maxmsteps=maxmsteps))
    except EvoseedError as err:
        raise EvoseedError(f"--maxmsteps {maxmsteps}: {err}") from None


def _setup(config_path: str, outdir: str, comm, maxmsteps: float | None = None) -> tuple[Config, Path]:
    config = override_budget(load_config(config_path), maxmsteps)
    Task(config)  # validates the environment and the network now, not mid-run
    out = Path(outdir)
    if comm.rank == 0:
        ensure_output_dir(out)
        copy_config(config, out)
    return config, out


def train(config_path: str, seed: int = 1, replications: int = 1, outdir: str = ".", comm=None,
          quiet: bool = False, out=print, maxmsteps: float | None = None,
          max_generations: int | None = None) -> list[RunSummary]:
    """``evoseed train``: run ``replications`` seeds (seed, seed + 1, ...) on every rank of ``comm``."""
    if comm is None:
        from evoseed.parallel import get_communicator

        comm = get_communicator()
    # Setup errors (a bad config, an unwritable folder) are agreed on by all ranks, so every rank
    # exits cleanly with the same one-line message instead of some ranks waiting forever.
    problem = None
    try:
        config, out_path = _setup(config_path, outdir, comm, maxmsteps)
    except EvoseedError as err:
        problem = (comm.rank, str(err), err.exit_code)
    problems = [p for p in comm.allgather_object(problem) if p is not None]
    if problems:
        rank, message, code = problems[0]
        err = EvoseedError(message if rank == 0 else f"rank {rank}: {message}")
        err.exit_code = code
        raise err

    summaries = []
    try:
        for r in range(replications):
            run = Run(config, seed + r, out_path, comm, quiet=quiet, out=out, max_generations=max_generations)
            summary = run.run()
            summaries.append(summary)
            if comm.rank == 0 and not quiet:
                out(f"seed {summary.seed}: done, {summary.generations} generations, {summary.steps} steps, "
                    f"best generalisation {summary.best_gen_fitness:.2f}, {summary.seconds:.1f} s, "
                    f"{summary.steps / max(summary.seconds, 1e-9) / 1e6:.2f} M steps/s")
                out(f"seed {summary.seed}: time on rank 0: {summary.time_split()}")
    except Exception as err:  # noqa: BLE001 - any failure on any rank must end the whole job
        if comm.size == 1:
            raise
        if isinstance(err, EvoseedError):
            message = f"evoseed: rank {comm.rank}: error: {err}"
        else:
            message = f"evoseed: rank {comm.rank}: unexpected error:\n{traceback.format_exc()}"
        comm.abort(message, getattr(err, "exit_code", 1))
    return summaries


def find_mpiexec() -> str:
    """The ``mpiexec`` installed next to this Python (PyPI's mpich wheel), else the one on PATH."""
    import sys

    here = Path(sys.executable).parent / "mpiexec"
    if here.exists():
        return str(here)
    found = shutil.which("mpiexec")
    if found is None:
        raise EvoseedError("-w: no mpiexec found; install MPI with 'pip install mpich' (or your cluster's MPI)")
    return found
