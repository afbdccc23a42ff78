"""A generation's episode plan, as pure functions of its sizes and keys: items, chunks, starts, statistics.

A phase's *items* are episodes (:mod:`evoseed.evaluation.schedule`). The sample phase holds candidate
2b's E episodes, then 2b + 1's, ..., then the centroid's (genotype 2B); the generalisation test holds
its ``nttrials`` episodes; the phase that runs one generation's test with the next one's samples holds
the samples' items, then the test's. Everything here is the same on every rank and for any number of
ranks: what a chunk builds, which episode start each item meets, which items feed the observation
statistics, which pairs' noise a chunk's rank sums in the reduce mode.

The episodes' starts are pure functions of keys (docs/shared_seed.md section 4):

- ``sameenvcond = 1``: every candidate and the centroid of generation g meet the conditions keyed
  (seed, EPISODES, g);
- ``sameenvcond = 0``: candidate (b, sign) meets (seed, EPISODES, g, b, sign), the centroid
  (seed, EPISODES, g); with ``symseed = 1`` (evorobotpy2's default) both candidates of pair b meet
  (seed, EPISODES, g, b);
- the generalisation test always uses (seed, GENERALISATION): the same episodes every generation.

``evalCenter = 0`` (evorobotpy2, which never evaluates the centroid) leaves the centroid's items out.

With ``normalize = 1`` and ``normfrom = all`` (evorobotpy) each episode feeds the observation statistics
with probability :data:`COLLECT_SHARE`, as in evorobotpy, but chosen by a keyed draw (seed, NORMALIZE,
generation, phase) that every rank makes alike; with ``normfrom = test`` (evorobotpy2's bin/openaies.py)
only the generalisation test's first episodes do, as many as keep the total at 1% of the samples'
episodes so far (:func:`test_collecting_count`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evoseed import keys
from evoseed.evaluation.schedule import PhaseChunks
from evoseed.evaluation.wire import values_sent_per_rank

#: a chunk's candidates are built at once in at most this many bytes of parameters
CANDIDATE_BYTES = 128 * 2**20
#: the share of episodes whose observations feed the normalisation (evorobotpy's policy.py: 0.01)
COLLECT_SHARE = 0.01


def chunk_genotypes(nparams: int) -> int:
    """How many genotypes a chunk's candidate buffer holds (a chunk's pairs, whole, and the centroid fit
    in CANDIDATE_BYTES)."""
    return max(6, CANDIDATE_BYTES // (8 * nparams))


def phase_chunks(config, nparams: int, groups: list[list[int]], pairs: int | None = None) -> tuple[PhaseChunks, PhaseChunks]:
    """The chunks of a generation's two phases (samples + centroid, generalisation test) for these nodes;
    ``pairs`` candidate pairs a generation (default the config's sampleSize)."""
    pairs = config.adapt.sample_size if pairs is None else pairs
    ntrials = config.policy.ntrials
    max_chunk = (chunk_genotypes(nparams) - 4) * ntrials
    items = (2 * pairs + config.adapt.evalcenter) * ntrials
    return (PhaseChunks(items, groups, max_chunk=max_chunk, align=2 * ntrials,
                        means_of=np.arange(0, items + 1, ntrials)),  # each candidate's, then the centroid's
            PhaseChunks(config.policy.nttrials, groups))


def folded_chunks(config, nparams: int, groups: list[list[int]], pairs: int | None = None) -> PhaseChunks:
    """The chunks of a phase of a generation's samples + centroid followed by the previous generation's
    generalisation test."""
    samples, _ = phase_chunks(config, nparams, groups, pairs)
    items = samples.items + config.policy.nttrials
    return PhaseChunks(items, groups, max_chunk=samples.max_chunk, align=2 * config.policy.ntrials,
                       means_of=np.append(samples.means_of, items))  # the samples', then the test's


def values_sent_per_generation(config, nparams: int, ranks: int) -> float:
    """Mean float64 values a rank sends in a generation's exchanges, ``ranks`` ranks on one node (the
    reduce mode's sum aside)."""
    phases = phase_chunks(config, nparams, [list(range(ranks))])
    return values_sent_per_rank([p.count(0) for p in phases], [p.items for p in phases], ranks)


@dataclass(frozen=True)
class SamplePlan:
    """Sample items [lo, hi): candidate pairs ``pairs`` built into buffer rows 0 .. rows - 1 (pair b's two
    rows in order), then the centroid's row if ``centroid``; genotypes first .. last; each item's buffer
    row, episode start row (of :func:`chunk_starts`' table) and genotype key."""

    pairs: np.ndarray
    rows: int
    centroid: bool
    first: int
    last: int
    item_row: np.ndarray
    item_condition: np.ndarray
    item_key: np.ndarray


def sample_plan(lo: int, hi: int, pairs: int, episodes: int, same_conditions: bool) -> SamplePlan:
    """What feeding sample items [lo, hi) takes besides the generation's candidates. A pair cut by the
    chunk's edge is built whole by both chunks."""
    B, E = pairs, episodes
    genotype = np.arange(lo, hi, dtype=np.int64) // E
    episode = np.arange(lo, hi, dtype=np.int64) % E
    first, last = int(genotype[0]), int(genotype[-1])
    built = np.arange(first // 2, min(last, 2 * B - 1) // 2 + 1) if first < 2 * B else np.arange(0)
    rows = 2 * len(built)
    return SamplePlan(pairs=built, rows=rows, centroid=last == 2 * B, first=first, last=last,
                      item_row=np.where(genotype < 2 * B, genotype - 2 * (first // 2), rows),
                      item_condition=episode if same_conditions else (genotype - first) * E + episode,
                      item_key=genotype)


def pairs_first_in(lo: int, hi: int, pairs: int, episodes: int) -> np.ndarray:
    """The pairs whose first item (the first episode of +eps_b, item 2 b E) lies in sample items [lo, hi):
    over a phase's chunks, every pair exactly once."""
    return np.arange(-(-lo // (2 * episodes)), min(pairs, (hi - 1) // (2 * episodes) + 1), dtype=np.int64)


def centroid_starts(task, seed: int, generation: int, episodes: int) -> np.ndarray:
    """The episode starts keyed (seed, EPISODES, generation): the centroid's, and with ``sameenvcond = 1``
    every candidate's."""
    return task.episode_conditions(seed, keys.EPISODES, generation, episodes=episodes)


def test_starts(task, seed: int, episodes: int) -> np.ndarray:
    """The generalisation test's episode starts, keyed (seed, GENERALISATION): the same every generation."""
    return task.episode_conditions(seed, keys.GENERALISATION, episodes=episodes)


def chunk_starts(task, seed: int, generation: int, plan: SamplePlan, pairs: int, episodes: int,
                 same_conditions: bool, centroid: np.ndarray, pair_conditions: bool = False) -> np.ndarray:
    """The episode starts of genotypes plan.first .. plan.last, one genotype's E after another's
    (``sameenvcond = 1``: the centroid's E, which every genotype meets; ``pair_conditions``, symseed = 1: a
    pair's two candidates meet the same E)."""
    if same_conditions:
        return centroid

    def starts(c: int) -> np.ndarray:
        if c >= 2 * pairs:
            return centroid
        sign = () if pair_conditions else (c % 2,)
        return task.episode_conditions(seed, keys.EPISODES, generation, c // 2, *sign, episodes=episodes)

    return np.concatenate([starts(c) for c in range(plan.first, plan.last + 1)])


def test_collecting_count(generation: int, quota: float, nttrials: int) -> int:
    """How many of generation ``generation``'s generalisation episodes (the first ones) feed the observation
    statistics with ``normfrom = test``: evorobotpy2's bin/openaies.py raises a float allowance by ``quota``
    (1% of a generation's sample episodes) each generation and collects in the test's episodes while the
    episodes collected so far are fewer than the allowance. Its float sum, step by step: the sums are kept from
    one generation to the next (a run asks for generations in order), and a resume's first call sums from 1."""
    start, allowance, collected, now = _quota_sums.get((quota, nttrials), (0, 0.0, 0, 0))
    if start > generation:
        start, allowance, collected, now = 0, 0.0, 0, 0
    for _ in range(start, generation):
        allowance += quota
        now = 0
        while now < nttrials and collected + now < allowance:
            now += 1
        collected += now
    _quota_sums[(quota, nttrials)] = (generation, allowance, collected, now)
    return now


#: (quota, nttrials) -> the sums of test_collecting_count after its last generation: (generation, allowance,
#: collected, that generation's count)
_quota_sums: dict[tuple[float, int], tuple[int, float, int, int]] = {}


def collecting(normalize: bool, seed: int, generation: int, phase: int, items: int,
               source: str = "all", quota: float = 0.0) -> np.ndarray | None:
    """Which of a phase's items feed the observation statistics (None without ``normalize``); ``phase``
    0 for the samples, 1 for the generalisation test; ``source``: ``normfrom`` (module docstring), ``quota``
    its allowance a generation."""
    if not normalize:
        return None
    if source == "test":
        flags = np.zeros(items, dtype=np.bool_)
        if phase == 1:
            flags[:test_collecting_count(generation, quota, items)] = True
        return flags
    return keys.keyed_rng(seed, keys.NORMALIZE, generation, phase).random(items) < COLLECT_SHARE
