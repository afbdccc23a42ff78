"""The schedule: every item exactly once, in chunks that shrink, per node in proportion to its ranks."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evoseed.evaluation.schedule import ChunkTaker, PhaseChunks, guided_chunks, node_ranges, sample_items
from evoseed.parallel.base import LocalCounter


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


def test_chunk_taker_hands_out_each_chunk_of_every_phase_once():
    """Three ranks of one node sharing a counter, phase after phase: each chunk once, and every
    rank knows where the next phase starts (the extra take each rank makes at the end)."""
    counter = LocalCounter()
    takers = [ChunkTaker(counter, 3) for _ in range(3)]
    for phase_chunks in (PhaseChunks(500, [[0, 1, 2]]), PhaseChunks(7, [[0, 1, 2]]), PhaseChunks(0, [[0, 1, 2]])):
        n = phase_chunks.count(0)
        iterators = [t.take(n) for t in takers]
        taken, live = [], list(iterators)
        while live:  # the ranks take in turn until each has run out
            for it in list(live):
                j = next(it, None)
                if j is None:
                    live.remove(it)
                else:
                    taken.append(j)
        assert sorted(taken) == list(range(n))
    assert counter.value == sum(PhaseChunks(i, [[0, 1, 2]]).count(0) for i in (500, 7, 0)) + 3 * 3


def test_aligned_chunks_end_on_pairs_while_they_are_at_least_a_pair():
    """Sample chunks aligned on candidate pairs (20 items of ErDpole): every chunk of at least a pair
    ends on a pair boundary or at the range's end, so no pair is built by two of them; the last
    chunks still shrink to single items; the edges cover the range in increasing order."""
    for lo, hi, workers in ((0, 5510, 2), (0, 5510, 64), (0, 5010, 7), (2755, 5510, 3), (0, 13, 4), (40, 5010, 1000)):
        edges = guided_chunks(lo, hi, workers, align=20)
        sizes = np.diff(edges)
        assert edges[0] == lo and edges[-1] == hi and (sizes > 0).all()
        plain = np.diff(guided_chunks(lo, hi, workers))
        for end, size in zip(edges[1:], sizes):
            if size >= 20:
                assert end % 20 == 0 or end == hi
        if hi - lo > 100:
            assert sizes[-1] == 1 and abs(len(sizes) - len(plain)) <= len(plain) // 10
