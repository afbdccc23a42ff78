"""The one message a rank sends after a phase (docs/shared_seed.md section 7), encoded and decoded here.

As float64 values, in this order::

    [number of chunks k, number of returns m, number of statistics values s, chunk ids (k),
     returns (m, chunk by chunk), observation statistics (s: the rows of the chunks' collecting
     episodes, chunk by chunk; normalize = 1 only), steps, steps of the phase's second part (a
     generalisation test run with the next generation's samples), compute seconds, stop flag]

Steps are integers below 2**53, exact in a float64. Every rank gathers every rank's message
(one 8-byte Allgather of the sizes, then one Allgatherv) and decodes them all alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

_HEAD, _TAIL = 3, 4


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



def concatenated_ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """starts[0] .. starts[0] + lengths[0] - 1, then starts[1] .. , ... as one int64 array: a
    vectorised expansion instead of a Python loop over ranks or chunks."""
    starts, lengths = np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)
    before = np.cumsum(lengths) - lengths  # where each range begins in the output
    return np.repeat(starts - before, lengths) + np.arange(int(lengths.sum()), dtype=np.int64)


@dataclass
class Gathered:
    """Every rank's report of a phase, decoded at once: arrays over the ranks and their chunks, rank
    by rank (each rank's chunks in the order it ran them)."""

    chunk_counts: np.ndarray  # (P,) chunks each rank ran
    chunks: np.ndarray  # (sum of the counts,) int64 chunk ids
    returns: np.ndarray  # the returns of those chunks' items, in the same order
    stats: np.ndarray  # their collecting items' statistics rows, flattened, in the same order
    steps: np.ndarray  # (P,) int64
    later_steps: np.ndarray  # (P,) int64, of the phase's second part
    seconds: np.ndarray  # (P,)
    stop: np.ndarray  # (P,) bool


def decode_gathered(gathered: np.ndarray, sizes) -> Gathered:
    """The concatenated messages of every rank (rank r's is ``sizes[r]`` values long), decoded with a
    fixed number of array operations whatever the rank count (docs/scaling.md: a loop over ranks cost
    about 10 us a rank on every rank)."""
    sizes = np.asarray(sizes, dtype=np.int64)
    starts = np.cumsum(sizes) - sizes
    k, m, s = (gathered[starts + i].astype(np.int64) for i in range(_HEAD))
    body = starts + _HEAD
    tail = body + k + m + s
    return Gathered(k, gathered[concatenated_ranges(body, k)].astype(np.int64),
                    gathered[concatenated_ranges(body + k, m)], gathered[concatenated_ranges(body + k + m, s)],
                    gathered[tail].astype(np.int64), gathered[tail + 1].astype(np.int64), gathered[tail + 2].copy(),
                    gathered[tail + 3] != 0.0)


def values_sent_per_rank(chunks_per_phase: list[int], items_per_phase: list[int], size: int) -> float:
    """Mean float64 values a rank sends in a generation (its messages and their sizes, every phase)."""
    return sum((c + n) / size + _HEAD + _TAIL + 1 for c, n in zip(chunks_per_phase, items_per_phase) if n)
