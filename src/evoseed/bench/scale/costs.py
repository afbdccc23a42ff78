"""What a real generation costs on one core, measured here, and written to a ``.npz`` the model re-reads.

From a run's checkpoint (``evoseed train ... -d DIR`` writes ``checkpointS<seed>.npz``) the next
generations are evaluated again, on this one process, through the real
:class:`evoseed.evaluation.Evaluator` and the task's kernel: the same candidates, episode starts and
chunks as the training (docs/shared_seed.md), so the episodes' lengths are the run's own. A thin
wrapper of the task times every ``task.items`` call the evaluator makes (one chunk's episodes) and the
gap before it (taking the chunk, building its pairs' candidates, its tables). The evaluator is given a
stand-in communicator of P ranks (:class:`NodeStandIn`: this process is the first rank of node k, the
other ranks report nothing) and a counter of one taker, so this process runs *all* the chunks of node k
of a P-rank generation: chunk sizes from half a phase down to single episodes, on the same generation.

The simulator (:mod:`evoseed.bench.scale.simulate`) uses those measured chunks as they are. For chunks not
measured (other chunkings: the what-ifs) the module fits the cost of *any* chunk (:class:`ChunkCost`):
the lane kernel (docs/lanes.md) advances up to ``lanes`` episodes a step, and an iteration of its loop
costs u + v * busy lanes, so a chunk costs ``u * iterations + v * steps`` (iterations: greedy list
scheduling of the chunk's episode lengths on the lanes, :func:`lane_iterations`) plus the gap before it,
``gap + pair * pairs built``. The per-generation costs that do not divide are
timed as they run: the update (``tell``; in shared noise mode it regenerates all pairs' noise) and
what a phase does after its chunks (placing every rank's returns).

Seconds are process CPU seconds (``time.process_time``): on a shared machine another job's share of
the core does not count, which is what a dedicated cluster core would give; wall seconds are kept
too, for the validation against runs on this machine (:mod:`evoseed.bench.scale.validate`).
"""

from __future__ import annotations

import copy
import heapq
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evoseed.errors import EvoseedError
from evoseed.es import philox
from evoseed.evaluation.schedule import ChunkTaker
from evoseed.evaluation.wire import Report
from evoseed.parallel.base import LocalCounter

COSTS_VERSION = 1
#: the phase code of a generation's one phase (samples, then the test), as in :mod:`evoseed.bench.scale.simulate`
FOLDED = 2


def sample_items(meta: dict) -> int:
    """A sample phase's episodes: each candidate's, and the centroid's unless ``evalCenter = 0`` (evorobotpy2's
    files; costs files measured before the key was recorded evaluate it)."""
    return (2 * meta["pairs"] + int(meta.get("evalcenter", 1))) * meta["ntrials"]


def lane_iterations(steps: np.ndarray, lanes: int) -> int:
    """Iterations of the lane loop over episodes of these lengths, in order: each free lane loads
    the next episode at once (greedy list scheduling, the makespan on ``lanes`` lanes)."""
    steps = np.asarray(steps, dtype=np.int64)
    if steps.size <= lanes:
        return int(steps.max()) if steps.size else 0
    ends = [int(s) for s in steps[:lanes]]
    heapq.heapify(ends)
    for s in steps[lanes:]:
        heapq.heappush(ends, heapq.heappop(ends) + int(s))
    return max(ends)


@dataclass(frozen=True)
class ChunkCost:
    """Seconds of one chunk: ``call + item * episodes + step * steps + iteration * lane iterations``,
    and before it ``gap + pair * pairs built`` (taking it, building its candidates)."""

    call: float
    item: float
    step: float
    iteration: float
    gap: float
    pair: float
    lanes: int

    def evaluate(self, steps: np.ndarray) -> float:
        return (self.call + self.item * len(steps) + self.step * float(np.sum(steps))
                + self.iteration * lane_iterations(steps, self.lanes))

    def build(self, pairs: int) -> float:
        return self.gap + self.pair * pairs

    def to_array(self) -> np.ndarray:
        return np.array([self.call, self.item, self.step, self.iteration, self.gap, self.pair, self.lanes], float)

    @classmethod
    def from_array(cls, a) -> ChunkCost:
        return cls(*(float(v) for v in a[:6]), lanes=int(a[6]))


def fit_nonnegative(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least squares with coefficients >= 0 (a cost term is never a gain): drop the most negative and refit."""
    active = list(range(x.shape[1]))
    coef = np.zeros(x.shape[1])
    while active:
        c, *_ = np.linalg.lstsq(x[:, active], y, rcond=None)
        if (c >= 0).all():
            coef[active] = c
            break
        active.pop(int(np.argmin(c)))
    return coef


class ChunkAtATime:
    """A task whose phases run chunk by chunk through this object's ``items`` (the lanes drained at every
    chunk's end, as before the streaming lanes), so that a subclass can time each chunk: what the chunk
    costs of the scaling model are made of; everything else is the task's."""

    def __init__(self, task):
        self._task = task

    def __getattr__(self, name):
        return getattr(self._task, name)

    def stream(self, items: int, item_collect=None):
        from evoseed.rollouts import ItemStream

        return ItemStream(self._task.rollout, items, item_collect, run_items=self.items)


class _TimedTask(ChunkAtATime):
    """The task, with every ``items`` call timed (both clocks) and its per-episode steps kept."""

    def __init__(self, task):
        super().__init__(task)
        self.calls: list[tuple] = []  # (cpu start, cpu end, wall start, wall end, steps (M,))

    def items(self, *args, **kwargs):
        c0, w0 = time.process_time(), time.perf_counter()
        out = self._task.items(*args, **kwargs)
        self.calls.append((c0, time.process_time(), w0, time.perf_counter(), np.array(out[1], dtype=np.int64)))
        return out


def _checkpoint_cpu(config, seed: int, strategy, arrays: dict, repeats: int) -> float:
    """CPU seconds of rank 0's checkpoint of a run as its checkpoint's ``arrays`` and ``strategy`` hold it (its
    generations' records, the state copied as the training copies it), least of ``repeats``, written to a scratch
    folder (the measured run's own stays as it is)."""
    import tempfile

    from evoseed.io.run_folder import RunFolder

    extra = {k: v for k, v in arrays.items() if k == "obs_stats" or k.startswith("norm_")}
    seconds = []
    with tempfile.TemporaryDirectory() as scratch:
        folder = RunFolder(scratch)
        for _ in range(repeats + 1):  # the first creates the file
            c0 = time.process_time()
            folder.write_checkpoint(seed, strategy.state.copy(), arrays["log"], config, 0.0, False,
                                    strategy.noise_mode, extra)
            seconds.append(time.process_time() - c0)
    return min(seconds[1:])


def stream_overheads(task, repeats: int = 3, calls: int = 2000) -> tuple[float, float]:
    """CPU seconds of handing a chunk to the task's stream besides its episodes (a feed of no items)
    and of restarting a phase's stream (the evaluator keeps one per phase size, ``ItemStream.restart``),
    least of ``repeats`` means of ``calls``."""
    none = np.zeros(0, dtype=np.int64)
    params, states = np.zeros((1, task.nparams)), task.episode_conditions(0, 0, episodes=1)
    stream = task.stream(1)
    stream.feed(0, params, states, none, none)
    phase_stream = task.stream(5010)
    feed, restart = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        for _ in range(calls):
            stream.feed(0, params, states, none, none)
        feed.append((time.process_time() - c0) / calls)
        c0 = time.process_time()
        for _ in range(calls // 10):
            phase_stream.restart()
        restart.append((time.process_time() - c0) / (calls // 10))
    return min(feed), min(restart)


def pairs_built(lo: int, hi: int, episodes: int, pairs: int) -> int:
    """Pairs whose two candidates a sample chunk of items [lo, hi) builds: every pair one of its
    items belongs to, whole (the rule of :func:`evoseed.evaluation.plan.sample_plan`: a pair cut by a chunk
    edge is built by both chunks, a single-episode chunk builds a whole pair)."""
    first, last = lo // episodes, (hi - 1) // episodes
    if first >= 2 * pairs:
        return 0
    return min(last, 2 * pairs - 1) // 2 - first // 2 + 1


class NodeStandIn:
    """A communicator of ``groups`` (node groups of ranks) seen from the first rank of node ``node``,
    whose other ranks take no chunk: this process runs every chunk of that node in a generation
    of ``sum(len(g) for g in groups)`` ranks."""

    name = "stand-in"

    def __init__(self, groups: list[list[int]], node: int = 0):
        self.groups = groups
        self.size = sum(len(g) for g in groups)
        self.rank = groups[node][0]
        empty = Report(np.zeros(0, np.int64), np.zeros(0), 0, 0.0, False).encode()
        # the other ranks' empty reports before and after this one's (a real Allgatherv places them in C)
        self._before, self._after = np.tile(empty, self.rank), np.tile(empty, self.size - self.rank - 1)
        self._sizes = np.full(self.size, empty.size, dtype=np.int64)

    def node_groups(self):
        return self.groups

    def work_counter(self):
        return LocalCounter()

    def allgather_sized(self, local):
        sizes = self._sizes.copy()
        sizes[self.rank] = local.size
        return np.concatenate([self._before, np.asarray(local, dtype=np.float64), self._after]), sizes


class _NoStop:
    """A stop request that is never made (the measured generations run whole)."""

    def read(self, generation: int) -> bool:
        return False


def node_groups(ranks: int, cores_per_node: int) -> list[list[int]]:
    """Consecutive ranks, nodes filled in order (what ``comm.node_groups()`` gives a packed job)."""
    return [list(range(lo, min(ranks, lo + cores_per_node))) for lo in range(0, ranks, cores_per_node)]


#: the (ranks, cores per node) whose chunks are run and timed: those the model's table needs
MEASURED_LAYOUTS = tuple((p, min(p, 64)) for p in (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024)) + tuple(
    (p, 32) for p in (64, 128, 256, 512, 1024))


def _phase_rows(calls, chunks, node: int, phase: int, begin, end, layout, sizes) -> tuple[list, list]:
    """A timed phase's rows: one per chunk (:data:`CHUNK_COLUMNS`) and its after-chunks part
    (:data:`TAIL_COLUMNS`), from the task's timed ``calls`` and the phase's (cpu, wall) ``begin`` and ``end``;
    ``layout`` = (generation, ranks, per_node), ``sizes`` = (episodes, pairs, lanes). The folded phase's
    chunks are the other two's items again, cut otherwise (a chunk across the boundary is two calls): only its
    first chunk (its set-up) and after-chunks part are kept."""
    generation, ranks, per_node = layout
    E, B, lanes = sizes
    edges = chunks.edges[node]
    prev_c, prev_w = begin
    rows = []
    for j, (c0, c1, w0, w1, steps) in enumerate(calls if phase != FOLDED else calls[:1]):
        lo, hi = int(edges[j]), int(edges[j + 1])
        built = pairs_built(lo, hi, E, B) if phase != 1 else 0
        rows.append([generation, ranks, per_node, node, phase, j, lo, hi, int(steps.sum()),
                     lane_iterations(steps, lanes), built, c1 - c0, c0 - prev_c, w1 - w0, w0 - prev_w])
        prev_c, prev_w = c1, w1
    if phase == FOLDED and calls:
        prev_c, prev_w = calls[-1][1], calls[-1][3]
    tail = [generation, ranks, per_node, node, phase, chunks.count(node), end[0] - prev_c, end[1] - prev_w]
    return rows, tail


def measure(run_dir: str, seed: int = 1, generations: int = 2, layouts=MEASURED_LAYOUTS, repeats: int = 3,
            config_path: str | None = None, out=None) -> dict:
    """Measure ``generations`` generations after the checkpoint in ``run_dir``: every chunk of every
    layout (ranks, cores per node) in ``layouts``, each ``repeats`` times; the dict :func:`save` writes."""
    from evoseed.config import load_config
    from evoseed.es.strategy import RankShare
    from evoseed.evaluation import Evaluator
    from evoseed.evaluation.plan import centroid_starts
    from evoseed.es.registry import restore_strategy
    from evoseed.generation import GenerationStep, Normalisation
    from evoseed.io.run_folder import RunFolder
    from evoseed.parallel.base import SerialCommunicator
    from evoseed.task import Task

    from evoseed.io.run_folder import MANIFEST

    folder = RunFolder(run_dir)
    if not Path(run_dir).is_dir():
        raise EvoseedError(f"--measure {run_dir}: no such folder")
    if not (Path(run_dir) / MANIFEST).is_file():
        raise EvoseedError(f"--measure {run_dir}: no {MANIFEST} there (not a folder evoseed train wrote)")
    manifest = folder.read_manifest()
    config = load_config(config_path or folder.saved_config_path(manifest))
    task = Task(config)
    loaded = folder.read_checkpoint(seed, config, task.nparams)
    if loaded is None:
        raise EvoseedError(f"--measure {run_dir}: no checkpointS{seed}.npz there")
    meta, arrays = loaded
    es = restore_strategy(config.adapt, task.initial_params(seed), seed, meta, arrays)
    statistics = Normalisation(task.network, task.ninputs)
    statistics.restore(arrays)
    timed_task = _TimedTask(task)
    lanes = int(getattr(task.rollout, "lanes", 1))
    B, E = es.pairs, config.policy.ntrials  # candidate pairs (a population strategy's lambda / 2)
    checksumeach = config.adapt.checksumeach

    def node_step(timed, groups, node=0, strategy=None):
        """The generation step of node ``node`` of ``groups``, all of whose chunks this process runs through
        ``timed``, in order (one taker), on ``strategy`` (default the run's)."""
        stand_in = NodeStandIn(groups, node)
        evaluator = Evaluator(timed, seed, stand_in, taker=ChunkTaker(LocalCounter(), 1))
        return GenerationStep(strategy or es, evaluator, stand_in, checksumeach, max_steps=0)

    def serial_step(timed, strategy=None):
        """One rank's generation step (every chunk, the sums over one rank), with no phase shared by two
        generations."""
        comm = SerialCommunicator()
        step = GenerationStep(strategy or es, Evaluator(timed, seed, comm), comm, checksumeach, max_steps=0)
        if step.normalisation is not None:  # the run's statistics, as the training holds them
            step.normalisation.stats = statistics.stats
        return step

    warm = node_step(task, [[0]])  # numba caches loaded outside the timings
    c0 = time.process_time()
    centroid_starts(task, seed, es.state.generation + 1, E)
    conditions_s = time.process_time() - c0
    warm_samples = warm.samples()
    warm.test(es.state.centroid)
    es.noise.weighted_sum(es.state.generation + 1, np.arange(B), es.pair_weights(warm_samples.fitness))

    folds = not config.policy.normalize and config.policy.nttrials > 0
    last_phase = FOLDED if folds else 1  # the generation's last phase: the update follows it
    phase_kinds = ((0, "samples"), (1, "test")) + (((FOLDED, "folded"),) if folds else ())

    chunk_rows, tails, sample_steps, test_steps, updates, done = [], [], [], [], [], []
    for _ in range(generations):
        generation = es.state.generation + 1
        before = copy.deepcopy(es)  # the state this generation starts from, which every timed layout runs on
        serial_task = _TimedTask(task)  # one rank's chunks, taken in order: the episodes in item order
        step = serial_step(serial_task, before)
        if step.normalisation is not None:  # normalize = 1: the generation's normalisation, as the training sets it
            step.normalisation.apply()
        samples = step.samples()
        sample_steps.append(np.concatenate([c[4] for c in serial_task.calls]))
        serial_task.calls.clear()
        x_gen = copy.deepcopy(before).tell(samples.fitness, centroid_fitness=samples.centroid_fitness)["test_candidate"]

        def update(strategy) -> tuple[float, float]:
            """(CPU seconds of the noise sum, CPU seconds of the rest) of the step's update on ``strategy``. In
            the reduce mode the exact sum of every pair is formed here first (this process owns them all) and
            handed to the update as the ranks' sum; in the shared mode the update regenerates the pairs
            itself (all of it then counted as the rest)."""
            w_b = strategy.pair_weights(samples.fitness)
            c0 = time.process_time()
            total = None
            if strategy.noise_mode == "reduce":
                total = strategy.noise.quantized_sum(generation, np.arange(B), w_b)
            c1 = time.process_time()
            if total is None:
                serial_step(serial_task, strategy).update(samples)
            else:
                strategy.tell(samples.fitness, centroid_fitness=samples.centroid_fitness,
                              share=RankShare(np.zeros(0, np.int64), lambda local: local + total))
            return c1 - c0, time.process_time() - c1

        # the update, and choosing what to test, each timed on a copy of the state right after the generation's
        # last phase, where the training runs them: their code cold after the kernel's (three to ten times what
        # a loop of calls gives); the least over every layout and attempt
        cold = {"noise": [], "rest": [], "wall": []}
        best: dict[tuple, list] = {}  # (ranks, per_node, node, phase, chunk) -> row, least CPU over attempts
        tail_best: dict[tuple, list] = {}
        for attempt in range(repeats):  # attempts outermost: a burst of load on a shared machine hits one only
            for ranks, per_node in layouts:
                groups = node_groups(ranks, per_node)
                for node in range(len(groups)):
                    for phase, kind in phase_kinds:
                        last = phase == last_phase
                        copy_of_es = copy.deepcopy(before)  # the phase's own (the folded one updates nothing)
                        layout = node_step(timed_task, groups, node, copy_of_es)
                        chunks = layout.evaluator.chunks(kind, B)
                        timed_task.calls.clear()
                        begin = (time.process_time(), time.perf_counter())
                        # the stand-in's other ranks report nothing: the means of the phase's returns, which only
                        # the timings are kept of, take unset values
                        with np.errstate(invalid="ignore"):
                            if phase == 0:
                                layout.samples()
                            elif phase == 1:
                                layout.test(x_gen)
                            else:  # the training's one phase: (these) samples, then the test
                                layout.test_and_next_samples(x_gen)
                        end = (time.process_time(), time.perf_counter())
                        if last:  # what follows the phase in the generation loop, timed there
                            w0 = time.perf_counter()
                            noise_cpu, rest_cpu = update(copy.deepcopy(before))
                            cold["wall"].append(time.perf_counter() - w0)
                            cold["noise"].append(noise_cpu)
                            cold["rest"].append(rest_cpu)
                        rows, tail = _phase_rows(timed_task.calls, chunks, node, phase, begin, end,
                                                 (generation, ranks, per_node), (E, B, lanes))
                        for j, row in enumerate(rows):
                            key = (ranks, per_node, node, phase, j)
                            if key not in best or row[11] + row[12] < best[key][11] + best[key][12]:
                                best[key] = row
                        key = (ranks, per_node, node, phase)
                        if key not in tail_best or tail[6] < tail_best[key][6]:
                            tail_best[key] = tail
        chunk_rows += list(best.values())
        tails += list(tail_best.values())
        # the generation for real, through the step, on the run's state: the next generation starts from it
        real = serial_step(serial_task)
        serial_task.calls.clear()
        record, _ = real.run(_NoStop())
        test_steps.append(np.concatenate([c[4] for c in serial_task.calls])[-config.policy.nttrials:]
                          if config.policy.nttrials else np.zeros(0, np.int64))
        assert record.generation_steps == int(sample_steps[-1].sum() + test_steps[-1].sum())
        least = {k: min(v) for k, v in cold.items()}
        updates.append((generation, least["noise"] + least["rest"], least["wall"], least["noise"], 0.0))
        done.append(generation)
        if out is not None:
            out(f"generation {generation}: {int(sample_steps[-1].sum())} sample steps, "
                f"{int(test_steps[-1].sum())} test steps, update {1e3 * updates[-1][1]:.2f} ms CPU")

    feed_s, stream_s = stream_overheads(task, repeats)
    checkpoint_s = _checkpoint_cpu(config, seed, es, arrays, repeats)
    chunk_a = np.array(chunk_rows, dtype=np.float64)
    return {
        "meta": {"version": COSTS_VERSION, "config": str(config.path), "environment": config.adapt.environment,
                 "nparams": task.nparams, "pairs": B, "ntrials": E, "nttrials": config.policy.nttrials,
                 "evalcenter": config.adapt.evalcenter,
                 "noise_mode": es.noise_mode, "lanes": lanes, "seed": seed, "run_dir": str(run_dir),
                 "generations": done, "layouts": [list(x) for x in layouts], "repeats": repeats,
                 "clock": "process_time", "load_average": list(os.getloadavg()),
                 "feed_s": feed_s, "stream_s": stream_s, "checkpoint_s": checkpoint_s,
                 "conditions_s": conditions_s,
                 "folds_test": folds,
                 "measured_at": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())},
        "sample_steps": np.array(sample_steps, dtype=np.int64),  # (G, (2B + 1) E) per-episode steps, item order
        "test_steps": np.array(test_steps, dtype=np.int64),  # (G, nttrials)
        "chunks": chunk_a,  # rows of CHUNK_COLUMNS
        "tails": np.array(tails, dtype=np.float64),  # rows of TAIL_COLUMNS
        "updates": np.array(updates, dtype=np.float64),  # rows of UPDATE_COLUMNS
        "chunk_cost": fit_chunk_cost(chunk_a, lanes).to_array(),
    }


#: a measured chunk (the attempt of least CPU seconds): its layout, node, phase, index, items [lo, hi), their
#: steps and lane iterations, the pairs it builds, its seconds and those of the gap before it
CHUNK_COLUMNS = ("generation", "ranks", "per_node", "node", "phase", "chunk", "lo", "hi", "steps",
                 "iterations", "pairs", "cpu_s", "gap_cpu_s", "wall_s", "gap_wall_s")
#: a measured phase's after-chunks seconds (report, gather, placing the returns) on one node
TAIL_COLUMNS = ("generation", "ranks", "per_node", "node", "phase", "chunks", "cpu_s", "wall_s")
#: (choosing what to test is part of the update, ``tell``: its column is 0)
UPDATE_COLUMNS = ("generation", "cpu_s", "wall_s", "noise_cpu_s", "choose_cpu_s")


def fit_chunk_cost(chunks: np.ndarray, lanes: int, clock: str = "cpu") -> ChunkCost:
    """Fit :class:`ChunkCost` to measured chunks (rows of :data:`CHUNK_COLUMNS`); ``clock`` cpu or wall."""
    col = {name: chunks[:, i] for i, name in enumerate(CHUNK_COLUMNS)}
    y = col["cpu_s" if clock == "cpu" else "wall_s"]
    # per lane-loop iteration u + v * busy lanes: summed over a chunk, u * iterations + v * steps (a per-episode
    # term is too collinear with the steps to fit apart; left at 0). Plain least squares: on the measured
    # ErDpole costs the layouts' totals come within -18% .. +24% of the measured ones, the one-rank total 3%.
    x = np.stack([np.ones_like(y), col["steps"], col["iterations"]], axis=1)
    call, step, iteration = fit_nonnegative(x, y)
    item = 0.0
    later = col["chunk"] > 0  # a node's first gap also holds the phase's set-up (PHASE_SETUP)
    gap_y = col["gap_cpu_s" if clock == "cpu" else "gap_wall_s"][later]
    gx = np.stack([np.ones_like(gap_y), col["pairs"][later]], axis=1)
    gap, pair = fit_nonnegative(gx, gap_y)
    return ChunkCost(call, item, step, iteration, gap, pair, lanes)


def save(costs: dict, path: str) -> None:
    """Compressed; the per-chunk table in float32 (seconds to 7 digits, items and steps below 2**24)."""
    arrays = {k: (v.astype(np.float32) if k == "chunks" else v) for k, v in costs.items() if k != "meta"}
    np.savez_compressed(path, meta=np.array(json.dumps(costs["meta"])), **arrays)


def load(path: str) -> dict:
    """A costs file :func:`save` wrote, checked: a one-line :class:`EvoseedError` otherwise."""
    p = Path(path)
    if not p.is_file():
        raise EvoseedError(f"--costs {path}: no such file")
    try:
        with np.load(p, allow_pickle=False) as data:
            costs = {k: data[k].astype(np.float64) if k == "chunks" else data[k] for k in data.files}
        costs["meta"] = json.loads(str(costs["meta"]))
    except Exception as err:  # noqa: BLE001 - zip, npy and json errors alike
        raise EvoseedError(f"--costs {path}: not a costs file of evoseed bench scale ({type(err).__name__})") from None
    need = {"sample_steps": 2, "test_steps": 2, "chunks": 2, "tails": 2, "updates": 2, "chunk_cost": 1}
    for name, ndim in need.items():
        if name not in costs or costs[name].ndim != ndim:
            raise EvoseedError(f"--costs {path}: {name} missing or not {ndim}-dimensional")
    meta = costs["meta"]
    items = sample_items(meta)
    if costs["sample_steps"].shape[1] != items or costs["test_steps"].shape[1] != meta["nttrials"]:
        raise EvoseedError(f"--costs {path}: sample_steps has shape {costs['sample_steps'].shape}, "
                           f"expected (generations, {items}); test_steps {costs['test_steps'].shape}, "
                           f"expected (generations, {meta['nttrials']})")
    if costs["chunks"].shape[1] != len(CHUNK_COLUMNS) or costs["chunk_cost"].shape != (7,):
        raise EvoseedError(f"--costs {path}: chunks or chunk_cost of the wrong shape")
    return costs
