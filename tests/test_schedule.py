"""The work splits: every item exactly once, balanced, the same on every rank."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evoseed.schedule import SPLITS, guided_chunks, node_ranges, sample_items, split_episodes


@settings(max_examples=200, deadline=None)
@given(pairs=st.integers(1, 40), episodes=st.integers(1, 12), size=st.integers(1, 9),
       split=st.sampled_from(sorted(SPLITS)))
def test_every_item_once_and_candidates_built_where_needed(pairs, episodes, size, split):
    shares = SPLITS[split](pairs, episodes, size)
    assert len(shares) == size
    seen = np.zeros((2 * pairs + 1, episodes), dtype=int)
    for share in shares:
        np.add.at(seen, (share.item_genotype, share.item_episode), 1)
        needed = {int(c) // 2 for c in share.item_genotype if c < 2 * pairs}
        assert needed <= set(share.pairs.tolist())
    assert np.all(seen == 1)
    sizes = [s.size for s in shares]
    if split == "episodes":
        assert max(sizes) - min(sizes) <= 1  # equal item counts


def test_episode_split_spreads_each_candidate_over_ranks():
    shares = SPLITS["episodes"](250, 10, 2)
    for share in shares:
        per_candidate = np.bincount(share.item_genotype, minlength=501)
        assert np.all(per_candidate == 5)  # half of every candidate's episodes on each rank


def test_generalisation_blocks_cover_all_episodes():
    blocks = split_episodes(500, 3)
    np.testing.assert_array_equal(np.concatenate(blocks), np.arange(500))
    assert max(map(len, blocks)) - min(map(len, blocks)) <= 1


@settings(max_examples=300, deadline=None)
@given(lo=st.integers(0, 50), n=st.integers(0, 6000), workers=st.integers(1, 9),
       max_chunk=st.one_of(st.none(), st.integers(1, 400)))
def test_guided_chunks_cover_the_range_and_shrink_to_single_items(lo, n, workers, max_chunk):
    edges = guided_chunks(lo, lo + n, workers, max_chunk=max_chunk)
    assert edges[0] == lo and edges[-1] == lo + n
    sizes = np.diff(edges)
    assert np.all(sizes >= 1)
    assert np.all(np.diff(sizes) <= 0)  # never growing
    if max_chunk is not None:
        assert sizes.max(initial=0) <= max_chunk
    for start, size in zip(edges[:-1], sizes):  # each takes 1/(2 workers) of what is left, rounded up
        expected = -(-(lo + n - start) // (2 * workers))
        assert size == (expected if max_chunk is None else min(expected, max_chunk))
    if n >= 2 * workers:
        assert sizes[-1] == 1


def test_guided_chunks_of_the_double_pole_generation():
    """configs/ErDpole.ini on 2 ranks: 5010 sample items in 28 chunks, the first a quarter of them."""
    edges = guided_chunks(0, 5010, 2)
    assert len(edges) - 1 == 28 and edges[1] == 1253


@settings(max_examples=200, deadline=None)
@given(items=st.integers(0, 10000), nodes=st.lists(st.integers(1, 8), min_size=1, max_size=6))
def test_node_ranges_are_contiguous_and_proportional(items, nodes):
    groups, r = [], 0
    for k in nodes:
        groups.append(list(range(r, r + k)))
        r += k
    ranges = node_ranges(items, groups)
    assert ranges[0][0] == 0 and ranges[-1][1] == items
    assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:]))
    for (lo, hi), g in zip(ranges, groups):
        assert abs((hi - lo) - items * len(g) / r) < 1 + 1e-9


def test_sample_items_are_candidate_major_then_centroid():
    genotype, episode = sample_items(3, 4)
    assert genotype.tolist() == [c for c in range(7) for _ in range(4)]
    assert episode.tolist() == list(range(4)) * 7
