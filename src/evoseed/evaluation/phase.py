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
from evoseed.evaluation.wire import SECONDS_AT, own_message, place_reports


@dataclass
class PhaseTimes:
    """Seconds one rank spent: building candidates, evaluating, waiting for the slowest rank, moving data."""

    noise: float = 0.0
    evaluate: float = 0.0
    wait: float = 0.0
    comm: float = 0.0

    def __add__(self, other: PhaseTimes) -> PhaseTimes:
        return PhaseTimes(*(getattr(self, f.name) + getattr(other, f.name) for f in fields(self)))

    @property
    def total(self) -> float:
        return sum(getattr(self, f.name) for f in fields(self))

    def scaled(self, share: float) -> PhaseTimes:
        """``share`` of every figure: the part of a phase that two generations share (the test of one,
        the samples of the next) that falls to one of them."""
        return PhaseTimes(*(getattr(self, f.name) * share for f in fields(self)))


@dataclass
class PhaseResult:
    returns: np.ndarray  # (items,) every item's return, in item order
    steps: int  # steps taken by all ranks
    rank_seconds: np.ndarray  # (size,) compute seconds of each rank
    stop: bool  # some rank was asked to stop
    times: PhaseTimes  # this rank's
    stats: np.ndarray  # (collecting items, width) observation statistics, in item order
    later_steps: int = 0  # steps of the items from ``split`` on (all ranks)
    means: np.ndarray | None = None  # the mean return of each run of items of ``PhaseChunks.means_of``
    done: list[int] | None = None  # the chunks this rank ran, in the order run


#: ``feed_chunk(lo, hi)`` hands items [lo, hi) to the phase's stream (building their candidates first) and
#: returns the seconds spent building candidates
FeedChunk = Callable[[int, int], float]


def run_phase(comm, chunks: PhaseChunks, taker: ChunkTaker, feed_chunk: FeedChunk, stream,
              stop: Callable[[], bool] | bool = False,
              collect: np.ndarray | None = None, width: int = 0, split: int | None = None,
              first: Callable[[], None] | None = None) -> PhaseResult:
    """Take chunks until the node's are gone, feeding each to ``stream`` (an
    :class:`evoseed.rollouts.ItemStream` of the phase's items), finish it, then exchange reports and
    place every return (and every statistics row of the items ``collect`` flags, rows ``width``
    wide) in item order. With ``split``, the steps of items ``split`` on are counted apart.
    ``stop``: whether this rank was asked to stop, read once its work is done (a callable), so that a
    stop asked while the phase ran is agreed at its end.
    ``first``: work this rank does before it takes a chunk (rank 0's checkpoint), while the node's
    other ranks take its share; counted in its compute seconds, not in its evaluation time."""
    t0 = time.perf_counter()
    aside = 0.0
    if first is not None:
        first()
        aside = time.perf_counter() - t0
    node = chunks.node_of_rank[comm.rank]
    done, building = [], 0.0
    for j in taker.take(chunks.count(node)):
        building += feed_chunk(*chunks.bounds(comm.rank, j))
        done.append(j)
    all_returns, all_steps, all_stats = stream.finish()
    flags, row_of, collecting = chunks.collecting(collect)
    split = chunks.items if split is None else split
    message = own_message(chunks.edges[node], np.asarray(done, dtype=np.int64), split, all_returns, all_steps, flags,
                          row_of, all_stats, stop() if callable(stop) else stop)
    t1 = time.perf_counter()
    message[SECONDS_AT] = t1 - t0
    gathered, sizes = comm.allgather_sized(message)
    t2 = time.perf_counter()

    placed = np.empty(chunks.items)
    placed_stats = np.empty((collecting, width))
    per_rank = np.empty((comm.size, 4))  # steps, later steps, seconds, stop
    means = np.empty(chunks.means_of.size - 1)
    steps, later_steps, stopped, slowest = place_reports(gathered, sizes, chunks.all_lo, chunks.all_hi, chunks.rank_base,
                                                         flags, row_of, placed, placed_stats, per_rank, chunks.means_of,
                                                         means)
    wait = slowest - (t1 - t0)
    times = PhaseTimes(noise=building, evaluate=t1 - t0 - aside - building, wait=wait, comm=max(t2 - t1 - wait, 0.0))
    return PhaseResult(placed, steps, per_rank[:, 2], stopped, times, placed_stats, later_steps, means, done)
