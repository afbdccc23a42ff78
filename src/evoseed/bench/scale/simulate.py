"""The real scheduler on P virtual ranks, over the costs of a measured generation (docs/scaling.md section 2).

The chunks are the training's own: :func:`evoseed.evaluation.plan.phase_chunks` cuts each phase
into node ranges and guided chunks (:mod:`evoseed.evaluation.schedule`) for the node groups of a
packed job. Within a node the ranks start the phase together after its set-up (every rank builds
the phase's episode starts), and a rank that is free takes the next chunk from the node's counter
(ties: the lower rank), as :class:`evoseed.evaluation.schedule.ChunkTaker` hands them out; a chunk
costs one take, the gap before its episodes (building its pairs' candidates) and its episodes.
Every rank takes once more to find the phase over. Then every rank gathers every rank's report
(two Allgatherv, :mod:`evoseed.bench.scale.network`) and places all returns, and the next phase starts
when the slowest rank is done. A chunk's seconds are the measured ones of that very chunk when the
costs file holds it (:mod:`evoseed.bench.scale.costs`), else the fitted chunk cost of its episodes.
"""

from __future__ import annotations

import dataclasses
import heapq
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from evoseed.evaluation.plan import chunk_genotypes, folded_chunks, phase_chunks
from evoseed.evaluation.schedule import guided_chunks, node_ranges
from evoseed.evaluation.wire import values_sent_per_rank
from evoseed.bench.scale.costs import (CHUNK_COLUMNS, FOLDED, TAIL_COLUMNS, ChunkCost, fit_nonnegative, node_groups,
                                       pairs_built, sample_items)
from evoseed.bench.scale.network import Network


@dataclass
class NodeSchedule:
    """One node's phase: per rank, busy seconds (set-up, takes, gaps, episodes), chunks and episodes taken."""

    seconds: np.ndarray
    chunks: np.ndarray
    episodes: np.ndarray
    building: float  # seconds of gaps (candidate building) over the node's ranks
    evaluating: float  # seconds of episodes over the node's ranks


def _ranks_at_start(workers: int, setup_s: float, late_s: float = 0.0):
    """(heap of (time free, rank), chunks taken, episodes taken) of a node's ranks starting at ``setup_s``,
    its first rank ``late_s`` later (rank 0 writing the checkpoint)."""
    free = [(setup_s + (late_s if r == 0 else 0.0), r) for r in range(workers)]
    heapq.heapify(free)
    return free, np.zeros(workers, dtype=np.int64), np.zeros(workers, dtype=np.int64)


def schedule_node(edges: np.ndarray, gap_s: np.ndarray, eval_s: np.ndarray, workers: int, take_s: float = 0.0,
                  setup_s: float = 0.0, late_s: float = 0.0) -> NodeSchedule:
    """List-schedule the chunks ``edges`` (in order) on ``workers`` ranks that start at ``setup_s`` (the
    first ``late_s`` later): the earliest free rank (the lower one on a tie) takes the next chunk, paying
    ``take_s`` + its gap + its episodes; each rank pays one more take at the end (the counter past the last
    chunk)."""
    free, chunks, episodes = _ranks_at_start(workers, setup_s, late_s)
    for j in range(len(edges) - 1):
        t, r = heapq.heappop(free)
        chunks[r] += 1
        episodes[r] += edges[j + 1] - edges[j]
        heapq.heappush(free, (t + take_s + gap_s[j] + eval_s[j], r))
    seconds = np.zeros(workers)
    for t, r in free:
        seconds[r] = t + take_s
    return NodeSchedule(seconds, chunks, episodes, float(np.sum(gap_s)), float(np.sum(eval_s)))


class _StreamingRank:
    """One rank's lanes under :class:`evoseed.rollouts.lanes.LaneStream`: the episodes in its lanes (steps
    left) and the items fed but not yet in a lane; a lane-loop iteration costs ``iteration + step * busy``."""

    def __init__(self, cost: ChunkCost):
        self.cost, self.left, self.queue = cost, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)

    def _fill(self) -> None:
        free = self.cost.lanes - self.left.size
        if free > 0 and self.queue.size:
            self.left, self.queue = np.concatenate([self.left, self.queue[:free]]), self.queue[free:]

    def run(self, t: float, drain: bool) -> float:
        """Step the lanes from time ``t`` until one is free with nothing queued (or, ``drain``, all are
        done); returns the time then."""
        self._fill()
        while self.left.size and (drain or self.left.size == self.cost.lanes):
            k = int(self.left.min())  # iterations until the next episode ends
            t += k * (self.cost.iteration + self.cost.step * self.left.size)
            self.left = self.left[self.left > k] - k
            self._fill()
        return t


def stream_node(edges: np.ndarray, gap_s: np.ndarray, steps: np.ndarray, cost: ChunkCost, workers: int,
                take_s: float = 0.0, setup_s: float = 0.0, late_s: float = 0.0) -> NodeSchedule:
    """The node's phase as the code runs it: a rank takes the next chunk (take, gap, ``cost.call`` to
    feed it) whenever one of its lanes is free and nothing is queued (the earliest such rank first, the
    lower on a tie), its lanes run on from chunk to chunk, and once the counter is past the last chunk
    (one more take) it runs its lanes to the end. ``steps``: every item's episode length; the first rank
    starts ``late_s`` after the others."""
    ranks = [_StreamingRank(cost) for _ in range(workers)]
    free, chunks, episodes = _ranks_at_start(workers, setup_s, late_s)
    seconds = np.zeros(workers)
    evaluating = 0.0
    for j in range(len(edges) - 1):
        t, r = heapq.heappop(free)
        lo, hi = int(edges[j]), int(edges[j + 1])
        chunks[r] += 1
        episodes[r] += hi - lo
        t += take_s + gap_s[j]
        ranks[r].queue = np.concatenate([ranks[r].queue, np.asarray(steps[lo:hi], dtype=np.int64)])
        started = t
        t = ranks[r].run(t + cost.call, drain=False)
        evaluating += t - started
        heapq.heappush(free, (t, r))
    for t, r in free:
        done = ranks[r].run(t + take_s, drain=True)
        evaluating += done - t - take_s
        seconds[r] = done
    return NodeSchedule(seconds, chunks, episodes, float(np.sum(gap_s)), evaluating)


def phase_edges(meta: dict, ranks: int, cores_per_node: int, phase: int) -> list[np.ndarray]:
    """Per node, the chunk edges of a phase (0 samples + centroid, 1 generalisation test, 2 both): the
    training's own (:func:`evoseed.evaluation.plan.phase_chunks`, ``folded_chunks``, for the packed
    job's node groups)."""
    groups = node_groups(ranks, cores_per_node)
    if phase == FOLDED:
        return folded_chunks(_config(meta), meta["nparams"], groups).edges
    return phase_chunks(_config(meta), meta["nparams"], groups)[phase].edges


def folds_test(meta: dict) -> bool:
    """Whether the measured config's training runs each test with the next samples (no ``normalize``;
    files measured before the key was recorded: ErDpole's, which has none)."""
    return bool(meta.get("folds_test", True)) and int(meta["nttrials"]) > 0


def _config(meta: dict):
    """The config fields :func:`phase_chunks` reads, from a costs file's meta."""
    return SimpleNamespace(adapt=SimpleNamespace(sample_size=meta["pairs"], evalcenter=int(meta.get("evalcenter", 1))),
                           policy=SimpleNamespace(ntrials=meta["ntrials"], nttrials=meta["nttrials"]))


class CostTable:
    """A costs file's seconds for the simulator: measured chunks by (generation, layout, node, phase, chunk),
    the fitted chunk cost, the per-phase set-up and after-chunks costs; ``clock`` ``cpu`` or ``wall``."""

    def __init__(self, costs: dict, clock: str = "cpu"):
        from evoseed.bench.scale.costs import fit_chunk_cost

        self.costs, self.meta, self.clock = costs, costs["meta"], clock
        ch = costs["chunks"]
        c = {name: ch[:, i] for i, name in enumerate(CHUNK_COLUMNS)}
        self.col = c
        work, gap = ("cpu_s", "gap_cpu_s") if clock == "cpu" else ("wall_s", "gap_wall_s")
        self.measured = {}
        for i in range(len(ch)):
            key = tuple(int(c[k][i]) for k in ("generation", "ranks", "per_node", "node", "phase", "chunk"))
            self.measured[key] = (int(c["lo"][i]), int(c["hi"][i]), float(c[gap][i]), float(c[work][i]))
        self.fitted = (ChunkCost.from_array(costs["chunk_cost"]) if clock == "cpu"
                       else fit_chunk_cost(ch, int(self.meta["lanes"]), clock="wall"))
        # streaming lanes: a chunk costs its feed's overhead, not a whole kernel call (files measured before
        # LaneStream lack it: the call's fitted cost then, an upper bound); a phase makes one stream
        self.streamed = dataclasses.replace(self.fitted, call=float(self.meta.get("feed_s", self.fitted.call)))
        self.stream_s = float(self.meta.get("stream_s", 0.0))
        # set-up of a phase: a node's first gap less what building its chunk's pairs costs
        first = c["chunk"] == 0
        self.setup = {}
        for phase in (0, 1, FOLDED):
            m = first & (c["phase"] == phase)
            extra = c[gap][m] - (self.fitted.gap + self.fitted.pair * c["pairs"][m])
            self.setup[phase] = max(0.0, float(np.median(extra))) if m.any() else 0.0
        # after the chunks: t0 + per chunk placed + per report decoded
        t = costs["tails"]
        tc = {name: t[:, i] for i, name in enumerate(TAIL_COLUMNS)}
        self.tail = {}
        for phase in (0, 1, FOLDED):
            m = tc["phase"] == phase
            x = np.stack([np.ones(m.sum()), tc["chunks"][m], tc["ranks"][m]], axis=1)
            self.tail[phase] = (fit_nonnegative(x, tc["cpu_s" if clock == "cpu" else "wall_s"][m]) if m.sum() >= 3
                                else np.zeros(3))
        if not (first & (c["phase"] == FOLDED)).any():  # files measured before its first chunk was kept
            self.setup[FOLDED] = self.setup[0] + self.setup[1]
        for phase in (0, FOLDED):  # a generation's episode starts, drawn for many generations at once (meta)
            self.setup[phase] += float(self.meta.get("conditions_s", 0.0))
        if not (tc["phase"] == FOLDED).sum() >= 3:  # files measured before the one phase: both phases' fixed tails
            self.tail[FOLDED] = self.tail[0] + np.array([self.tail[1][0], 0.0, 0.0])
        u = costs["updates"]
        self.update_s = {int(g): float(s) for g, s in zip(u[:, 0], u[:, 1 if clock == "cpu" else 2])}
        self.choose_s = {int(g): float(s) for g, s in zip(u[:, 0], u[:, 4])}
        self.noise_s = {int(g): min(float(n), self.update_s[int(g)]) for g, n in zip(u[:, 0], u[:, 3])}
        self.generations = [int(g) for g in self.meta["generations"]]

    def steps(self, generation: int, phase: int) -> np.ndarray:
        """Every item's episode steps: phase 0 samples + centroid, 1 the generalisation test, 2 both in one
        phase (the what-if ``fold_test``)."""
        k = self.generations.index(generation)
        if phase == FOLDED:
            return np.concatenate([self.costs["sample_steps"][k], self.costs["test_steps"][k]])
        return self.costs["sample_steps" if phase == 0 else "test_steps"][k]

    def chunk_seconds(self, generation: int, ranks: int, per_node: int, node: int, phase: int,
                      edges: np.ndarray, fitted_only: bool = False,
                      gaps_only: bool = False) -> tuple[np.ndarray, np.ndarray, int]:
        """(gap seconds, episode seconds) of each chunk of a node, and how many were measured ones
        (none with ``fitted_only``: every chunk from the fitted chunk cost; ``gaps_only``: the episode
        seconds left 0, for the streaming schedule, which costs the episodes lane by lane)."""
        steps = self.steps(generation, phase)
        gaps, evals, measured = np.zeros(len(edges) - 1), np.zeros(len(edges) - 1), 0
        for j in range(len(edges) - 1):
            lo, hi = int(edges[j]), int(edges[j + 1])
            hit = None if fitted_only else self.measured.get((generation, ranks, per_node, node, phase, j))
            if hit is not None and hit[:2] == (lo, hi):
                gaps[j] = hit[2] if j > 0 else hit[2] - self.setup[phase]
                evals[j] = hit[3]
                measured += 1
            else:
                gaps[j] = self.fitted.build(self.pairs(phase, lo, hi))
                evals[j] = 0.0 if gaps_only else self.fitted.evaluate(steps[lo:hi])
        return np.maximum(gaps, 0.0), evals, measured

    def pairs(self, phase: int, lo: int, hi: int) -> int:
        """Candidate pairs a chunk of items [lo, hi) of ``phase`` builds (the test builds none)."""
        return 0 if phase == 1 else pairs_built(lo, hi, self.meta["ntrials"], self.meta["pairs"])

    def tail_seconds(self, phase: int, chunks: int, ranks: int) -> float:
        t0, per_chunk, per_rank = self.tail[phase]
        return t0 + per_chunk * chunks + per_rank * ranks



@dataclass(frozen=True)
class WhatIf:
    """Changes to the real code the simulator can try (docs/scaling.md section 4); the default is the code as it is.

    ``min_chunk``: guided chunks of at least this many episodes (``guided_chunks``' own ``min_chunk``), or
    a node's range over its ranks if that is less;
    ``fitted_only``: every chunk from the fitted chunk cost, none measured (for comparing variants alike);
    ``update_divides``: each rank sums the noise of 1/P of the pairs and one
    Allreduce of the parameters adds the sums (the reduce noise mode; None: as the measured run's mode);
    ``streaming``: the lanes run on from chunk to chunk (:func:`stream_node`, every chunk from the fitted
    cost), False: each chunk runs on its own until its last episode ends (:func:`schedule_node`, the code
    before LaneStream); ``fold_test``: the generalisation test's episodes run in the next generation's
    sample phase, after its samples (one phase a generation, as the training does without ``normalize``;
    None: as the measured config, :func:`folds_test`); ``schedule_only``: the costs that do not divide set to
    0 (the phases' set-up, each chunk's Python but its take and its feed, which order the ranks' race for
    chunks, placing, the collectives, the update but its noise sum's share, choosing what to test, the
    checksum, the checkpoint): the episodes on the lanes and the pairs' building as the schedule deals them
    out, the bound the fixed costs come on top of; ``iteration_s``: the seconds of a lane-loop iteration
    beside its busy lanes' (None: the fitted ``ChunkCost.iteration``; 0: a lane kernel whose loop costs
    nothing but its lanes' steps, on one rank too).
    """

    min_chunk: int = 1
    fitted_only: bool = False
    update_divides: bool | None = None
    streaming: bool = True
    fold_test: bool | None = None
    schedule_only: bool = False
    iteration_s: float | None = None


def _edges(meta: dict, ranks: int, cores_per_node: int, phase: int, min_chunk: int) -> list[np.ndarray]:
    if min_chunk <= 1:
        return phase_edges(meta, ranks, cores_per_node, phase)
    groups = node_groups(ranks, cores_per_node)
    samples = sample_items(meta)
    items = {0: samples, 1: meta["nttrials"], FOLDED: samples + meta["nttrials"]}[phase]
    cap = (chunk_genotypes(meta["nparams"]) - 4) * meta["ntrials"] if phase != 1 else None
    # at most ``min_chunk`` episodes, and no more than a node's share of its range: every rank gets work
    return [guided_chunks(lo, hi, len(g), cap, max(1, min(min_chunk, cap or min_chunk, (hi - lo) // len(g))))
            for (lo, hi), g in zip(node_ranges(items, groups), groups)]


@dataclass
class PhaseResult:
    rank_seconds: np.ndarray  # (P,) busy seconds of each rank (what the run's idle share is made of)
    chunks: np.ndarray  # (P,) chunks each rank took
    episodes: np.ndarray  # (P,) episodes each rank ran
    building: float  # rank-seconds building candidates (the chunks' gaps)
    evaluating: float  # rank-seconds of episodes
    setup: float  # seconds of the phase's set-up, on every rank
    gather: float  # seconds of the phase's two Allgatherv
    tail: float  # seconds of placing the returns, on every rank
    measured_share: float  # share of the chunks whose seconds were measured ones

    @property
    def seconds(self) -> float:
        return float(self.rank_seconds.max()) + self.gather + self.tail


def simulate_phase(table: CostTable, generation: int, phase: int, ranks: int, network: Network,
                   what: WhatIf = WhatIf(), late_s: float = 0.0) -> PhaseResult:
    """One phase on ``ranks`` ranks; rank 0 starts ``late_s`` after the others (its checkpoint)."""
    per_node = min(ranks, network.cores_per_node)
    groups = node_groups(ranks, network.cores_per_node)
    meta = table.meta
    all_edges = _edges(meta, ranks, network.cores_per_node, phase, what.min_chunk)
    items = int(all_edges[-1][-1])
    secs, nchunks, neps, building, evaluating, measured = [], [], [], 0.0, 0.0, 0
    # the schedule alone: no set-up (the take and the feed stay: they order the ranks' race for chunks)
    setup = 0.0 if what.schedule_only else table.setup[phase]
    stream_s = 0.0 if what.schedule_only else table.stream_s
    lane_cost = (table.streamed if what.iteration_s is None
                 else dataclasses.replace(table.streamed, iteration=float(what.iteration_s)))
    for node, group in enumerate(groups):
        edges = all_edges[node]
        gap_s, eval_s, hits = table.chunk_seconds(generation, ranks, per_node, node, phase, edges,
                                                  what.fitted_only or what.streaming, gaps_only=what.streaming)
        take_s = network.take_s if ranks > 1 else 0.0
        if what.schedule_only:  # of each chunk's gap only its pairs' building
            gap_s = np.array([table.fitted.pair * table.pairs(phase, int(lo), int(hi))
                              for lo, hi in zip(edges[:-1], edges[1:])])
        if what.streaming:
            s = stream_node(edges, gap_s, table.steps(generation, phase), lane_cost, len(group), take_s,
                            setup + stream_s, late_s if node == 0 else 0.0)
        else:
            s = schedule_node(edges, gap_s, eval_s, len(group), take_s, setup, late_s if node == 0 else 0.0)
        secs.append(s.seconds)
        nchunks.append(s.chunks)
        neps.append(s.episodes)
        building += s.building
        evaluating += s.evaluating
        measured += hits
    total_chunks = sum(len(e) - 1 for e in all_edges)
    values = values_sent_per_rank([total_chunks], [items], ranks)
    gather = network.allgatherv(ranks, 8.0) + network.allgatherv(ranks, 8.0 * values) if ranks > 1 else 0.0
    tail = table.tail_seconds(phase, total_chunks, ranks)
    if what.schedule_only:
        gather, tail = 0.0, 0.0
    return PhaseResult(np.concatenate(secs), np.concatenate(nchunks), np.concatenate(neps), building, evaluating,
                       setup, gather, tail, measured / max(1, total_chunks))


@dataclass
class GenerationResult:
    ranks: int
    per_node: int
    phases: list[PhaseResult]
    update: float  # the update (tell), on every rank: shared noise mode regenerates every pair
    other: float  # choosing what to test, the checksum
    late: float = 0.0  # rank 0's checkpoint at the start of the first phase (its seconds)

    @property
    def seconds(self) -> float:
        return sum(p.seconds for p in self.phases) + self.update + self.other

    @property
    def idle_share(self) -> float:
        """As the run's ``idle_share`` (train._idle_share): waiting rank-seconds over the work phases'."""
        busiest = sum(p.rank_seconds.max() for p in self.phases)
        idle = sum((p.rank_seconds.max() - p.rank_seconds).sum() for p in self.phases)
        return float(idle / (self.ranks * busiest)) if busiest > 0 else 0.0


#: CPU seconds of rank 0's checkpoint (``Run.checkpoint`` of the ErDpole run at generation 20, least of 5);
#: costs files measure their own (meta ``checkpoint_s``, the measured run's checkpoint at its generation)
CHECKPOINT_S = 1.8e-3
#: generations a checkpoint (the config's ``checkpointeach``, default 10)
CHECKPOINT_EACH = 10


def writes_checkpoint(generation: int, each: int = CHECKPOINT_EACH) -> bool:
    """Whether rank 0 writes a checkpoint in this generation's first phase: that of the generation before,
    every ``each`` generations (the generation step's ``before``)."""
    return generation > 1 and (generation - 1) % each == 0


def simulate_generation(table: CostTable, generation: int, ranks: int, network: Network,
                        what: WhatIf = WhatIf(), checksum_each: int = 10, checkpoint_s: float | None = None,
                        checkpoint: bool = False) -> GenerationResult:
    """One generation; with ``checkpoint``, rank 0 writes the checkpoint (``checkpoint_s``, default the costs
    file's) before it takes a chunk of the first phase, while the other ranks of its node take chunks."""
    if checkpoint_s is None:
        checkpoint_s = float(table.meta.get("checkpoint_s", CHECKPOINT_S))
    late = checkpoint_s if checkpoint and not what.schedule_only else 0.0
    fold = folds_test(table.meta) if what.fold_test is None else what.fold_test
    phases = [simulate_phase(table, generation, phase, ranks, network, what, late_s=late if k == 0 else 0.0)
              for k, phase in enumerate((FOLDED,) if fold else (0, 1))]
    checksum = network.allgatherv(ranks, 64.0) / checksum_each if ranks > 1 else 0.0
    update = table.update_s[generation]
    divides = table.meta.get("noise_mode") == "reduce" if what.update_divides is None else what.update_divides
    if divides and ranks > 1:  # the noise sum divides; the rest of tell (Adam, ranks) does not
        noise = table.noise_s[generation]
        update = update - noise + noise / ranks + network.allreduce(ranks, 8.0 * table.meta["nparams"])
    other = table.choose_s[generation] + checksum
    if what.schedule_only:
        update, other = table.noise_s[generation] / ranks, 0.0
    return GenerationResult(ranks, min(ranks, network.cores_per_node), phases, update, other, late)
