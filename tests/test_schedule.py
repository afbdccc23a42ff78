"""The work splits: every item exactly once, balanced, the same on every rank."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evoseed.schedule import SPLITS, split_episodes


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
