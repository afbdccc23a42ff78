"""Which rank evaluates what: a phase's items in a fixed order, cut into chunks taken at run time.

The unit of work is an *item*, one episode of one genotype. The sample phase's items come
candidate by candidate (+eps_0, -eps_0, +eps_1, ..., genotype 2B the centroid), each candidate's
episodes in order (:func:`sample_items`); the generalisation test's items are its episodes.

Each node of the job gets a fixed, contiguous range of the items, in proportion to its ranks
(:func:`node_ranges`), so nothing but results crosses the network. Within a node the range is cut
into chunks that shrink as the work runs out (guided self-scheduling, Polychronopoulos and Kuck
1987: :func:`guided_chunks`), and a rank that is free takes the next chunk from a counter in the
node's shared memory (:class:`ChunkTaker`). Which rank runs a chunk varies from run to run; what
the chunk computes does not, so the run is the same for any number of ranks.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np


def sample_items(pairs: int, episodes: int) -> tuple[np.ndarray, np.ndarray]:
    """The sample phase's items in order: (genotype, episode) arrays, candidate by candidate, then
    the centroid (genotype 2B)."""
    k = np.arange((2 * pairs + 1) * episodes, dtype=np.int64)
    return k // episodes, k % episodes


def node_ranges(items: int, groups: list[list[int]]) -> list[tuple[int, int]]:
    """Contiguous item ranges [lo, hi), one per node, sizes in proportion to the node's ranks."""
    size = sum(len(g) for g in groups)
    edges = [0]
    ranks_before = 0
    for g in groups:
        ranks_before += len(g)
        edges.append((items * ranks_before) // size)
    return list(zip(edges[:-1], edges[1:]))


def guided_chunks(lo: int, hi: int, workers: int, max_chunk: int | None = None, min_chunk: int = 1,
                  align: int = 1) -> np.ndarray:
    """Boundaries of the chunks of [lo, hi): each chunk takes 1/(2 * workers) of what is left
    (at least ``min_chunk``, at most ``max_chunk`` items), so the first chunks are large (few
    trips to the counter) and the last are single items (ranks finish within about one episode
    of each other). A chunk of at least ``align`` items ends on a multiple of ``align`` (the sample
    phase aligns on candidate pairs, so no pair is built by two chunks). Returns the (chunks + 1,) edges."""
    edges = [lo]
    start = lo
    while start < hi:
        take = max(min_chunk, -(-(hi - start) // (2 * workers)))
        if max_chunk is not None:
            take = min(take, max_chunk)
        end = min(hi, start + take)
        if take >= align and end < hi:  # the nearest multiple of align (ties: the lower), still past start
            down = end - end % align
            end = down if end - down <= align // 2 else min(hi, down + align)
        start = end
        edges.append(start)
    return np.asarray(edges, dtype=np.int64)


class PhaseChunks:
    """The chunks of one phase: per node, the edges of its guided chunks; the same on every rank."""

    def __init__(self, items: int, groups: list[list[int]], max_chunk: int | None = None, align: int = 1,
                 means_of: np.ndarray | None = None):
        """``means_of``: the edges of the runs of items whose mean returns the phase gives (a candidate's
        episodes; default the whole phase)."""
        self.items, self.max_chunk = items, max_chunk
        self.means_of = np.array([0, items] if means_of is None else means_of, dtype=np.int64)
        self.edges = [guided_chunks(lo, hi, len(g), max_chunk, align=align)
                      for (lo, hi), g in zip(node_ranges(items, groups), groups)]
        self.node_of_rank = {r: k for k, g in enumerate(groups) for r in g}
        # every node's chunks in one list (node n's chunk j is chunk first_chunk[n] + j), for placing returns
        self.first_chunk = np.cumsum([0] + [len(e) - 1 for e in self.edges]).astype(np.int64)
        self.all_lo = np.concatenate([e[:-1] for e in self.edges])
        self.all_hi = np.concatenate([e[1:] for e in self.edges])
        self.rank_node = np.array([self.node_of_rank[r] for r in range(len(self.node_of_rank))], dtype=np.int64)
        self.rank_base = self.first_chunk[self.rank_node]  # rank r's chunk j is chunk rank_base[r] + j of all_lo/all_hi
        self._none_collect = np.zeros(items, dtype=np.bool_), np.zeros(items, dtype=np.int64), 0

    def collecting(self, collect: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, int]:
        """(flags, row, count) of the items whose observation statistics travel (``collect``, or none):
        row[i] is item i's row among the flagged ones, in item order."""
        if collect is None:
            return self._none_collect
        flags = np.asarray(collect, dtype=np.bool_)
        return flags, np.cumsum(flags) - 1, int(flags.sum())

    def count(self, node: int) -> int:
        return len(self.edges[node]) - 1

    def bounds(self, rank: int, chunk: int) -> tuple[int, int]:
        """Item range [lo, hi) of chunk ``chunk`` of the node of ``rank``."""
        edges = self.edges[self.node_of_rank[rank]]
        return int(edges[chunk]), int(edges[chunk + 1])


class ChunkTaker:
    """Chunk indices for this rank, phase after phase, from its node's shared counter.

    In each phase every rank of the node takes until the counter runs past the phase's chunk count
    (one extra take each), so every rank knows where the next phase starts without talking.
    """

    def __init__(self, counter, node_size: int):
        self.counter = counter
        self.node_size = node_size
        self._base = 0  # counter value at the start of the current phase

    def take(self, nchunks: int) -> Iterator[int]:
        base = self._base
        self._base += nchunks + self.node_size
        while True:
            j = self.counter.take() - base
            if j >= nchunks:
                return
            yield j
