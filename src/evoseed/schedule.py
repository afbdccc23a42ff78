"""Which rank evaluates what: a static split that every rank computes alike.

The split only decides *where* a number is computed, never *what* it is: each candidate's fitness
and each episode's return depend on keys alone (:mod:`evoseed.es.noise`), so the run is the same
for any number of ranks. Pairs are dealt round-robin (pair b to rank b mod size); the centroid's
episodes then go one by one to the rank with the least work so far, so rank 0 does no more than the
others.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RankShare:
    pairs: np.ndarray  # pair indices b, ascending
    centroid_episodes: np.ndarray  # episode indices of the centroid evaluation, ascending

    def result_count(self) -> int:
        """Values this rank contributes: one fitness per candidate, one return per centroid episode."""
        return 2 * len(self.pairs) + len(self.centroid_episodes)


def split_generation(pairs: int, episodes_per_candidate: int, centroid_episodes: int, size: int) -> list[RankShare]:
    """The per-rank shares of one generation's samples and centroid episodes."""
    pair_sets = [np.arange(r, pairs, size) for r in range(size)]
    load = [2 * len(p) * episodes_per_candidate for p in pair_sets]
    episodes: list[list[int]] = [[] for _ in range(size)]
    for e in range(centroid_episodes):
        r = int(np.argmin(load))  # ties: the lowest rank
        episodes[r].append(e)
        load[r] += 1
    return [RankShare(pair_sets[r], np.array(episodes[r], dtype=np.int64)) for r in range(size)]


def split_episodes(episodes: int, size: int) -> list[np.ndarray]:
    """Contiguous, near-equal blocks of episode indices, one per rank."""
    return np.array_split(np.arange(episodes), size)
