"""The one message a rank sends after a phase (docs/shared_seed.md section 7), encoded and decoded here.

As float64 values, in this order::

    [number of chunks k, number of returns m, number of statistics values s, chunk ids (k),
     returns (m, chunk by chunk), observation statistics (s: the rows of the chunks' collecting
     episodes, chunk by chunk; normalize = 1 only), steps, steps of the phase's second part (a
     generalisation test run with the next generation's samples), compute seconds, stop flag]

Steps are integers below 2**53, exact in a float64. Every rank gathers every rank's message
(one 8-byte Allgather of the sizes, then one Allgatherv) and decodes them all alike
(:func:`place_reports`; tests/test_evaluate.py holds it to a loop over the reports).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from evoseed.reductions import mean_of

_HEAD, _TAIL = 3, 4
#: where a message holds the rank's compute seconds (the next-to-last value)
SECONDS_AT = -2


@dataclass
class Report:
    """What one rank did in a phase."""

    chunks: np.ndarray  # (k,) int64 chunk ids, in the order run
    returns: np.ndarray  # (m,) float64, the items of those chunks in that order
    steps: int  # environment steps taken (in the phase's first part)
    seconds: float  # compute time of the phase (not the waiting)
    stop: bool  # this rank was asked to stop after this generation
    stats: np.ndarray = field(default_factory=lambda: np.zeros(0))  # flattened statistics rows
    later_steps: int = 0  # environment steps taken in the phase's second part

    def encode(self) -> np.ndarray:
        return np.concatenate([[len(self.chunks), len(self.returns), self.stats.size], self.chunks, self.returns,
                               self.stats, [self.steps, self.later_steps, self.seconds, float(self.stop)]]
                              ).astype(np.float64)


@njit(cache=True)
def own_message(edges, done, split, returns, steps, flags, row_of, stats, stop):
    """This rank's encoded :class:`Report` of a phase, straight from its
    stream's results (item order): the chunks ``done`` (chunk j holds items edges[j] .. edges[j + 1] - 1)
    in the order run, their items' returns and collecting items' statistics rows chunk after chunk,
    their steps before item ``split`` and from it on, the stop flag; the compute seconds (the
    next-to-last value) left 0 for the caller. tests/test_evaluate.py holds it to :meth:`Report.encode`."""
    count, rows = 0, 0
    for j in done:
        for item in range(edges[j], edges[j + 1]):
            count += 1
            rows += flags[item]
    k, width = done.shape[0], stats.shape[1]
    message = np.empty(_HEAD + k + count + rows * width + _TAIL)
    message[0], message[1], message[2] = k, count, rows * width
    at, row_at = _HEAD + k, _HEAD + k + count
    first_steps, later_steps = 0, 0
    for c in range(k):
        j = done[c]
        message[_HEAD + c] = j
        for item in range(edges[j], edges[j + 1]):
            message[at] = returns[item]
            at += 1
            if item < split:
                first_steps += steps[item]
            else:
                later_steps += steps[item]
            if flags[item]:
                for w in range(width):
                    message[row_at + w] = stats[row_of[item], w]
                row_at += width
    message[row_at], message[row_at + 1], message[row_at + 2], message[row_at + 3] = first_steps, later_steps, 0.0, stop
    return message


@njit(cache=True)
def place_reports(gathered, sizes, chunk_lo, chunk_hi, chunk_base, flags, row_of, placed, placed_stats, per_rank,
                  group_edges, means):
    """Decode the concatenated messages of every rank (rank r's is ``sizes[r]`` values long) and put
    each return where its item belongs: rank r's chunk id j is chunk ``chunk_base[r] + j`` of the
    tables ``chunk_lo``/``chunk_hi`` (items [lo, hi)), its returns go to ``placed[lo:hi]`` and the
    statistics rows of its items that ``flags`` marks to ``placed_stats[row_of[item]]``;
    ``per_rank[r]`` gets [steps, later steps, compute seconds, stop]; ``means[g]`` the mean return of
    items group_edges[g] .. group_edges[g + 1] - 1 (a candidate's episodes, the test's), as numpy's mean.
    Returns the sums of the steps and later steps over the ranks, whether any rank asked to stop and the
    slowest rank's seconds. One compiled pass, whatever the rank count: each numpy call here would cost
    10-70 us of cold Python on every rank after the kernel (docs/scaling.md)."""
    width = placed_stats.shape[1]
    start, steps, later_steps, stop, slowest = 0, 0, 0, False, 0.0
    for r in range(sizes.shape[0]):
        k, m, s = int(gathered[start]), int(gathered[start + 1]), int(gathered[start + 2])
        value = start + _HEAD + k  # the next return
        row = value + m  # the next statistics value
        for c in range(k):
            j = chunk_base[r] + int(gathered[start + _HEAD + c])
            for item in range(chunk_lo[j], chunk_hi[j]):
                placed[item] = gathered[value]
                value += 1
                if flags[item]:
                    for w in range(width):
                        placed_stats[row_of[item], w] = gathered[row + w]
                    row += width
        tail = start + _HEAD + k + m + s
        for i in range(_TAIL):
            per_rank[r, i] = gathered[tail + i]
        steps += int(gathered[tail])
        later_steps += int(gathered[tail + 1])
        slowest = max(slowest, gathered[tail + 2])
        stop = stop or gathered[tail + 3] != 0.0
        start += sizes[r]
    for g in range(means.shape[0]):
        means[g] = mean_of(placed, group_edges[g], group_edges[g + 1])
    return steps, later_steps, stop, slowest


def values_sent_per_rank(chunks_per_phase: list[int], items_per_phase: list[int], size: int) -> float:
    """Mean float64 values a rank sends in a generation (its messages and their sizes, every phase)."""
    return sum((c + n) / size + _HEAD + _TAIL + 1 for c, n in zip(chunks_per_phase, items_per_phase) if n)
