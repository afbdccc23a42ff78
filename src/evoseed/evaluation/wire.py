"""The one message a rank sends after a phase (docs/shared_seed.md section 7), encoded and decoded here.

As float64 values, in this order::

    [number of chunks k, number of returns m, number of statistics values s, chunk ids (k),
     returns (m, chunk by chunk), observation statistics (s: the rows of the chunks' collecting
     episodes, chunk by chunk; normalize = 1 only), steps, steps of the phase's second part (a
     generalisation test run with the next generation's samples), compute seconds, stop flag]

Steps are integers below 2**53, exact in a float64. Every rank gathers every rank's message
(one 8-byte Allgather of the sizes, then one Allgatherv) and decodes them all alike
(:func:`place_reports`; tests/test_evaluate.py holds it to a loop over the reports), in numpy:
a compiled pass saved under 2% of a run's wall time (issue 26).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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


def _items_of(lo: np.ndarray, hi: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """The items of chunks ``ids`` (chunk j holds items lo[j] .. hi[j] - 1), chunk after chunk."""
    if ids.size == 0:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([np.arange(lo[j], hi[j]) for j in ids.tolist()])


def own_message(edges, done, split, returns, steps, flags, row_of, stats, stop) -> np.ndarray:
    """This rank's encoded :class:`Report` of a phase, straight from its stream's results (item order):
    the chunks ``done`` of ``edges`` in the order run, their items' returns and collecting items'
    statistics rows chunk after chunk, their steps before item ``split`` and from it on, the stop flag;
    the compute seconds (the next-to-last value) left 0 for the caller."""
    items = _items_of(edges[:-1], edges[1:], done)
    before = items < split
    rows = row_of[items[flags[items]]]
    return Report(done, returns[items], int(steps[items[before]].sum()), 0.0, bool(stop),
                  stats[rows].reshape(-1), int(steps[items[~before]].sum())).encode()


def run_means(values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The mean of each run values[edges[g]:edges[g + 1]], ``ndarray.mean``'s bits: each stretch of runs of
    one length as one ``reshape(-1, length).mean(axis=1)`` (numpy sums each row in the slice's own pairwise
    order; tests/test_evaluate.py holds it to the slices' means)."""
    lengths = np.diff(edges)
    means = np.empty(lengths.size)
    cuts = [0, *(np.flatnonzero(lengths[1:] != lengths[:-1]) + 1).tolist(), lengths.size]
    for a, b in zip(cuts[:-1], cuts[1:]):
        if a < b:
            n = int(lengths[a])
            means[a:b] = values[edges[a]:edges[b]].reshape(b - a, n).mean(axis=1)
    return means


def place_reports(gathered, sizes, chunk_lo, chunk_hi, chunk_base, flags, row_of, placed, placed_stats, per_rank,
                  group_edges, means):
    """Decode the concatenated messages of every rank (rank r's is ``sizes[r]`` values long) and put
    each return where its item belongs: rank r's chunk id j is chunk ``chunk_base[r] + j`` of the
    tables ``chunk_lo``/``chunk_hi`` (items [lo, hi)), its returns go to ``placed[lo:hi]`` and the
    statistics rows of its items that ``flags`` marks to ``placed_stats[row_of[item]]``;
    ``per_rank[r]`` gets [steps, later steps, compute seconds, stop]; ``means[g]`` the mean return of
    items group_edges[g] .. group_edges[g + 1] - 1 (a candidate's episodes, the test's), as numpy's mean.
    Returns the sums of the steps and later steps over the ranks, whether any rank asked to stop and the
    slowest rank's seconds."""
    width = placed_stats.shape[1]
    start, steps, later_steps = 0, 0, 0
    for r, size in enumerate(sizes.tolist()):
        k, m, s = (int(x) for x in gathered[start:start + _HEAD])
        ids = chunk_base[r] + gathered[start + _HEAD:start + _HEAD + k].astype(np.int64)
        items = _items_of(chunk_lo, chunk_hi, ids)
        value = start + _HEAD + k
        placed[items] = gathered[value:value + m]
        if s:
            placed_stats[row_of[items[flags[items]]]] = gathered[value + m:value + m + s].reshape(-1, width)
        per_rank[r] = gathered[value + m + s:value + m + s + _TAIL]
        steps += int(per_rank[r, 0])
        later_steps += int(per_rank[r, 1])
        start += size
    means[:] = run_means(placed, group_edges)
    return steps, later_steps, bool((per_rank[:, 3] != 0.0).any()), float(per_rank[:, 2].max(initial=0.0))


def values_sent_per_rank(chunks_per_phase: list[int], items_per_phase: list[int], size: int) -> float:
    """Mean float64 values a rank sends in a generation (its messages and their sizes, every phase)."""
    return sum((c + n) / size + _HEAD + _TAIL + 1 for c, n in zip(chunks_per_phase, items_per_phase) if n)
