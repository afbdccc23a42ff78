"""The compiled noise: Philox bits against numpy's Philox, ziggurat normals against the normal law."""

import numpy as np
import pytest
from scipy import stats

from evoseed.es import philox
from evoseed.es.noise import PerturbationSource, perturbation


@pytest.mark.parametrize("key,counter", [((0, 0), 0), ((1, 2), 0), ((123456789, 2**63 + 5), 7),
                                         ((2**64 - 1, 2**64 - 1), 2**64 - 1)])
def test_philox_words_equal_numpys_philox(key, counter):
    ours = np.empty(37, dtype=np.uint64)
    philox.philox_raw(np.uint64(key[0]), np.uint64(key[1]), np.uint64(counter), ours)
    reference = np.random.Philox(key=np.array(key, dtype=np.uint64),
                                 counter=np.array([0, counter, 0, 0], dtype=np.uint64)).random_raw(37)
    np.testing.assert_array_equal(ours, reference)


def test_normals_follow_the_normal_law():
    z = philox.normals((3, 4), 0, 2_000_000)
    assert abs(z.mean()) < 5 / np.sqrt(len(z))
    assert abs(z.std() - 1) < 5 / np.sqrt(2 * len(z))
    assert stats.kstest(z, "norm").pvalue > 1e-4
    assert abs(stats.skew(z)) < 0.01 and abs(stats.kurtosis(z)) < 0.02
    # the tail beyond the ziggurat's base (drawn by a separate method) has the right mass
    tail = np.mean(np.abs(z) > philox.ZIG_R)
    expected = 2 * stats.norm.sf(philox.ZIG_R)
    assert abs(tail - expected) < 5 * np.sqrt(expected / len(z))
    # every layer's wedge is used: a fine histogram matches the density
    counts, edges = np.histogram(z, bins=200, range=(-4, 4))
    expected_counts = len(z) * np.diff(stats.norm.cdf(edges))
    chi2 = np.sum((counts - expected_counts) ** 2 / expected_counts)
    assert stats.chi2.sf(chi2, 199) > 1e-4


def test_streams_are_independent_and_prefix_stable():
    a = philox.normals((3, 4), 5, 10_000)
    b = philox.normals((3, 4), 6, 10_000)
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.05
    np.testing.assert_array_equal(philox.normals((3, 4), 5, 541), a[:541])


def test_result_does_not_depend_on_buffer_size():
    reference = philox.normals((9, 9), 1, 50_000)
    out = np.empty(50_000)
    philox.fill_normals(np.array([9, 9], dtype=np.uint64), np.uint64(1), out, np.empty(8, dtype=np.uint64),
                        philox.ZIGGURAT)
    np.testing.assert_array_equal(out, reference)


def test_weighted_sum_equals_pair_by_pair_loop():
    source = PerturbationSource(11, 77)
    weights = np.random.default_rng(0).normal(size=20)
    pairs = np.arange(20)
    expected = np.zeros(77)
    for b, w in zip(pairs, weights):
        expected += w * perturbation(11, 3, int(b), 77)
    np.testing.assert_array_equal(source.weighted_sum(3, pairs, weights), expected)
    np.testing.assert_array_equal(source.pair(3, 4), perturbation(11, 3, 4, 77))
