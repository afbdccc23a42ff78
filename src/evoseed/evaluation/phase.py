"""One phase of a generation on this rank: run the chunks it takes, time them, gather everyone's.

The phase runner owns the timing (work, waiting for the slowest rank, moving data) and the one
exchange of :mod:`evoseed.evaluation.wire`; what a chunk computes is the caller's ``feed_chunk``, which
hands the chunk's items to the phase's stream (:class:`evoseed.rollouts.ItemStream`): the lane kernel
keeps running episodes from one chunk to the next and is drained once, at the phase's end.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from typing import Callable

import numpy as np

from evoseed.evaluation.schedule import ChunkTaker, PhaseChunks
from evoseed.evaluation.wire import Gathered, Report, concatenated_ranges, decode_gathered


@dataclass
class PhaseTimes:
    """Seconds one rank spent: building candidates, evaluating, waiting for the slowest rank, moving data."""

    noise: float = 0.0
    evaluate: float = 0.0
    wait: float = 0.0
    comm: float = 0.0

    def __add__(self, other: PhaseTimes) -> PhaseTimes:
        return PhaseTimes(*(getattr(self, f.name) + getattr(other, f.name) for f in fields(self)))


@dataclass
class PhaseResult:
    returns: np.ndarray  # (items,) every item's return, in item order
    steps: int  # steps taken by all ranks
    rank_seconds: np.ndarray  # (size,) compute seconds of each rank
    stop: bool  # some rank was asked to stop
    times: PhaseTimes  # this rank's
    stats: np.ndarray  # (collecting items, width) observation statistics, in item order
    later_steps: int = 0  # steps of the items from ``split`` on (all ranks)


#: ``feed_chunk(lo, hi)`` hands items [lo, hi) to the phase's stream (building their candidates first) and
#: returns the seconds spent building candidates
FeedChunk = Callable[[int, int], float]


def chunk_items(edges: np.ndarray, chunk_ids: np.ndarray) -> np.ndarray:
    """The items of the listed chunks, chunk after chunk in the order listed (chunk j holds items
    edges[j] .. edges[j + 1] - 1)."""
    chunk_ids = np.asarray(chunk_ids, dtype=np.int64)
    return concatenated_ranges(edges[chunk_ids], edges[chunk_ids + 1] - edges[chunk_ids])


def gathered_items(chunks: PhaseChunks, gathered: Gathered) -> np.ndarray:
    """The items of every rank's reported chunks, in the reports' order (each node's chunk ids index
    that node's edges): what the gathered returns and statistics rows belong to."""
    ids = gathered.chunks
    if len(chunks.edges) > 1:
        ids = ids + chunks.first_chunk[np.repeat(chunks.rank_node, gathered.chunk_counts)]
    lo = chunks.all_lo[ids]
    return concatenated_ranges(lo, chunks.all_hi[ids] - lo)


def run_phase(comm, chunks: PhaseChunks, taker: ChunkTaker, feed_chunk: FeedChunk, stream, stop: bool = False,
              collect: np.ndarray | None = None, width: int = 0, split: int | None = None) -> PhaseResult:
    """Take chunks until the node's are gone, feeding each to ``stream`` (an
    :class:`evoseed.rollouts.ItemStream` of the phase's items), finish it, then exchange reports and
    place every return (and every statistics row of the items ``collect`` flags, rows ``width``
    wide) in item order. With ``split``, the steps of items ``split`` on are counted apart."""
    t0 = time.perf_counter()
    node = chunks.node_of_rank[comm.rank]
    done, building = [], 0.0
    for j in taker.take(chunks.count(node)):
        building += feed_chunk(*chunks.bounds(comm.rank, j))
        done.append(j)
    all_returns, all_steps, all_stats = stream.finish()
    mine = chunk_items(chunks.edges[node], np.asarray(done, dtype=np.int64))  # this rank's items, chunk by chunk
    flags = np.zeros(chunks.items, dtype=np.bool_) if collect is None else collect
    row_of = np.cumsum(flags) - 1  # the row of a collecting item among all of the phase's, in item order
    returns = all_returns[mine]
    later = mine >= (chunks.items if split is None else split)
    steps, later_steps = int(all_steps[mine[~later]].sum()), int(all_steps[mine[later]].sum())
    stats = all_stats[row_of[mine[flags[mine]]]].reshape(-1)
    t1 = time.perf_counter()
    message = Report(np.asarray(done, dtype=np.int64), returns, steps, t1 - t0, stop, stats, later_steps).encode()
    sizes = comm.allgather_vectors(np.array([float(message.size)]), [1] * comm.size)
    gathered = decode_gathered(comm.allgather_vectors(message, [int(s) for s in sizes]), sizes)
    t2 = time.perf_counter()

    placed = np.empty(chunks.items)
    items = gathered_items(chunks, gathered)
    placed[items] = gathered.returns
    collecting = items[flags[items]]
    placed_stats = np.empty((int(flags.sum()), width))
    placed_stats[row_of[collecting]] = gathered.stats.reshape(collecting.size, width)
    rank_seconds = gathered.seconds
    wait = float(rank_seconds.max() - rank_seconds[comm.rank])
    times = PhaseTimes(noise=building, evaluate=t1 - t0 - building, wait=wait, comm=max(t2 - t1 - wait, 0.0))
    return PhaseResult(placed, int(gathered.steps.sum()), rank_seconds, bool(gathered.stop.any()), times,
                       placed_stats, int(gathered.later_steps.sum()))
