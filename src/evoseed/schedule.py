"""Which rank evaluates what: static splits that every rank computes alike.

A split only decides *where* a number is computed, never *what* it is: each episode's return
depends on keys alone (:mod:`evoseed.es.noise`), so the run is the same for any number of ranks.
The unit of work is one episode of one genotype (an *item*); genotype index ``c < 2B`` is
candidate c (pair c // 2, sign c % 2), ``c = 2B`` the centroid.

- :func:`split_by_episodes`: items dealt round-robin, episodes rotated. Every rank
  gets about E / size episodes of *every* candidate, with alternating initial states, so neither a
  long-lived candidate nor a hard initial state lands on one rank alone. Every rank builds every
  candidate (cheap for small networks).
- :func:`split_by_pairs` (the default): pair b goes whole to rank b mod size, the centroid's
  episodes one by one to the least-loaded rank. A rank builds only its own candidates; measured,
  it waits no longer than the episode split (README.md, performance).
- :func:`guided_chunks` with :func:`node_ranges` (``split = dynamic``): the items, in a fixed order,
  are cut into chunks that shrink as the work runs out (guided self-scheduling, Polychronopoulos
  and Kuck 1987), and each rank takes the next chunk from a counter shared within its node when it
  is free. Nodes get fixed, contiguous ranges in proportion to their ranks. Which rank runs a chunk
  varies from run to run; what the chunk computes does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Share:
    """One rank's work in the sample phase of a generation."""

    item_genotype: np.ndarray  # (M,) genotype index: candidate c < 2B, or 2B for the centroid
    item_episode: np.ndarray  # (M,) episode index e < E
    pairs: np.ndarray  # pairs whose candidates this rank builds, ascending

    @property
    def size(self) -> int:
        return int(self.item_genotype.shape[0])


def _share(items: list[tuple[int, int]], pairs) -> Share:
    g = np.array([c for c, _ in items], dtype=np.int64)
    e = np.array([ep for _, ep in items], dtype=np.int64)
    return Share(g, e, np.asarray(sorted(pairs), dtype=np.int64))


def split_by_episodes(pairs: int, episodes: int, size: int) -> list[Share]:
    """Items dealt round-robin in the order candidate by candidate, each candidate's episodes
    rotated by its index (c, c + 1, ..., mod E): item counts differ by at most one, and each
    rank sees different episodes of consecutive candidates (with E = 10, 2 ranks: rank
    (c + e) mod 2)."""
    per_rank: list[list[tuple[int, int]]] = [[] for _ in range(size)]
    k = 0
    for c in range(2 * pairs + 1):
        for j in range(episodes):
            per_rank[k % size].append((c, (j + c) % episodes))
            k += 1
    shares = []
    for items in per_rank:
        built = {c // 2 for c, _ in items if c < 2 * pairs}
        shares.append(_share(items, built))
    return shares


def split_by_pairs(pairs: int, episodes: int, size: int) -> list[Share]:
    """Pair b (both candidates, all episodes) to rank b mod size; centroid episodes to the least loaded."""
    per_rank: list[list[tuple[int, int]]] = [[] for _ in range(size)]
    built: list[set[int]] = [set() for _ in range(size)]
    for b in range(pairs):
        r = b % size
        built[r].add(b)
        per_rank[r].extend((c, e) for c in (2 * b, 2 * b + 1) for e in range(episodes))
    for e in range(episodes):
        r = int(np.argmin([len(items) for items in per_rank]))  # ties: the lowest rank
        per_rank[r].append((2 * pairs, e))
    return [_share(items, b) for items, b in zip(per_rank, built)]


SPLITS = {"episodes": split_by_episodes, "pairs": split_by_pairs}


def split_episodes(episodes: int, size: int) -> list[np.ndarray]:
    """Contiguous, near-equal blocks of episode indices, one per rank (the generalisation test)."""
    return np.array_split(np.arange(episodes), size)


def sample_items(pairs: int, episodes: int) -> tuple[np.ndarray, np.ndarray]:
    """The sample phase's items in the dynamic split's order: candidate by candidate
    (+eps_0, -eps_0, +eps_1, ...), then the centroid (genotype 2B); (genotype, episode) arrays."""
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


def guided_chunks(lo: int, hi: int, workers: int, max_chunk: int | None = None, min_chunk: int = 1) -> np.ndarray:
    """Boundaries of the chunks of [lo, hi): each chunk takes 1/(2 * workers) of what is left
    (at least ``min_chunk``, at most ``max_chunk`` items), so the first chunks are large (few
    trips to the counter) and the last are single items (ranks finish within about one episode
    of each other). Returns the (chunks + 1,) edges."""
    edges = [lo]
    start = lo
    while start < hi:
        take = max(min_chunk, -(-(hi - start) // (2 * workers)))
        if max_chunk is not None:
            take = min(take, max_chunk)
        start = min(hi, start + take)
        edges.append(start)
    return np.asarray(edges, dtype=np.int64)
