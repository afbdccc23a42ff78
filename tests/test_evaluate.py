"""The evaluator computes what a plain serial computation from the keys computes, number for number,
whatever the chunks; the wire format decodes what it encodes."""

import numpy as np
import pytest

from evoseed import keys
from evoseed.config import parse_config
from evoseed.es import OpenAIES
from evoseed.es.strategy import RankShare
from evoseed.evaluation import Evaluator
from evoseed.evaluation import plan as plan_module
from evoseed.evaluation.schedule import PhaseChunks
from evoseed.evaluation.wire import Report, own_message, place_reports, run_means
from evoseed.parallel import SerialCommunicator
from evoseed.task import Task

CONFIG = """[ADAPT]
environment = ErDpole
sampleSize = 5
sameenvcond = {same}
[POLICY]
ntrials = 4
nttrials = 9
maxsteps = 300
nhiddens = 10
bias = 1
architecture = 3
afunction = 3
out_type = 2
"""


def _by_evaluator(task, evaluator, generations=3):
    es = OpenAIES(task.initial_params(3), pairs=5, noise_std=0.02, stepsize=0.01, seed=3)
    out = []
    for _ in range(generations):
        s, _ = evaluator.evaluate(es.keyed_candidates())
        x = es.generalisation_candidate(s.fitness, s.centroid_fitness)
        _, test = evaluator.evaluate(test=(x, es.state.generation + 1))
        out.append((s.fitness.copy(), s.centroid_fitness, s.steps, test.fitness, test.steps))
        es.tell(s.fitness, centroid_fitness=s.centroid_fitness)
    return out


def _by_hand(task, same, generations=3):
    """The same generations from the keys alone: every candidate of es.ask() on its own episodes."""
    es = OpenAIES(task.initial_params(3), pairs=5, noise_std=0.02, stepsize=0.01, seed=3)
    out = []
    for g in range(1, generations + 1):
        centroid_states = task.episode_conditions(3, keys.EPISODES, g, episodes=4)
        if same:
            returns, steps = task.batch(es.ask(), centroid_states)
        else:
            own = np.stack([task.episode_conditions(3, keys.EPISODES, g, c // 2, c % 2, episodes=4) for c in range(10)])
            returns, steps = task.batch(es.ask(), own)
        c_returns, c_steps = task.episodes(es.state.centroid, centroid_states)
        fitness = returns.mean(axis=1)
        x = es.generalisation_candidate(fitness, c_returns.mean())
        t_returns, t_steps = task.episodes(x, task.episode_conditions(3, keys.GENERALISATION, episodes=9))
        out.append((fitness, float(c_returns.mean()), int(steps.sum() + c_steps.sum()), float(t_returns.mean()),
                    int(t_steps.sum())))
        es.tell(fitness, centroid_fitness=c_returns.mean())
    return out


@pytest.mark.parametrize("same", [0, 1])
@pytest.mark.parametrize("candidate_bytes", [None, 1])
def test_evaluator_equals_the_computation_by_hand(monkeypatch, same, candidate_bytes):
    """candidate_bytes = 1 caps chunks at (6 - 4) candidates' items, so chunks cut through pairs."""
    if candidate_bytes is not None:
        monkeypatch.setattr(plan_module, "CANDIDATE_BYTES", candidate_bytes)
    task = Task(parse_config(CONFIG.format(same=same), "e.ini"))
    evaluator = Evaluator(task, 3, SerialCommunicator())
    for got, want in zip(_by_evaluator(task, evaluator), _by_hand(task, same)):
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:] == want[1:]
    assert len(set(np.diff(evaluator.chunks("samples", 5).edges[0]).tolist())) > 1  # really several chunk sizes


def _by_evaluator_folded(task, evaluator, generations=3):
    """As :func:`_by_evaluator`, each generation's test run with the next generation's samples in one phase
    (the update first, as the training does)."""
    es = OpenAIES(task.initial_params(3), pairs=5, noise_std=0.02, stepsize=0.01, seed=3)
    out = []
    s, _ = evaluator.evaluate(es.keyed_candidates())
    for _ in range(generations):
        x = np.array(es.tell(s.fitness, centroid_fitness=s.centroid_fitness)["test_candidate"])
        following, test = evaluator.evaluate(es.keyed_candidates(), (x, es.state.generation))
        out.append((s.fitness.copy(), s.centroid_fitness, s.steps, test.fitness, test.steps))
        np.testing.assert_array_equal(np.sort(following.pairs_here), np.arange(5))  # each pair once
        s = following
    return out


@pytest.mark.parametrize("same", [0, 1])
@pytest.mark.parametrize("candidate_bytes", [None, 1])
def test_test_run_with_the_next_samples_equals_the_computation_by_hand(monkeypatch, same, candidate_bytes):
    """One phase of the next samples + this test: chunks that hold both cut between them, candidates
    and the test genotype share the lanes; every fitness and step count as computed by hand."""
    if candidate_bytes is not None:
        monkeypatch.setattr(plan_module, "CANDIDATE_BYTES", candidate_bytes)
    task = Task(parse_config(CONFIG.format(same=same), "f.ini"))
    evaluator = Evaluator(task, 3, SerialCommunicator())
    for got, want in zip(_by_evaluator_folded(task, evaluator), _by_hand(task, same)):
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:] == want[1:]
    split = evaluator.chunks("samples", 5).items
    edges = evaluator.chunks("folded", 5).edges[0]
    assert any(lo < split < hi for lo, hi in zip(edges[:-1], edges[1:]))  # a chunk holds samples and test


@pytest.mark.parametrize("candidate_bytes", [None, 1])
def test_reduce_mode_owns_every_pair_once(monkeypatch, candidate_bytes):
    """In reduce mode a pair's noise is summed where the first episode of its +eps ran: over the
    chunks of a generation, every pair exactly once, so the sum is the sum over all pairs, whatever
    the ranks' shares."""
    if candidate_bytes is not None:
        monkeypatch.setattr(plan_module, "CANDIDATE_BYTES", candidate_bytes)
    task = Task(parse_config(CONFIG.format(same=1), "r.ini"))
    evaluator = Evaluator(task, 3, SerialCommunicator())
    es = OpenAIES(task.initial_params(3), pairs=5, noise_std=0.02, stepsize=0.01, seed=3, noise_mode="reduce")
    samples, _ = evaluator.evaluate(es.keyed_candidates())
    np.testing.assert_array_equal(samples.pairs_here, np.arange(5))
    chunks = evaluator.chunks("samples", 5)
    firsts = [plan_module.pairs_first_in(lo, hi, 5, 4) for lo, hi in zip(chunks.edges[0][:-1], chunks.edges[0][1:])]
    np.testing.assert_array_equal(np.concatenate(firsts), np.arange(5))  # chunk by chunk, each pair once
    w_b = np.linspace(-0.5, 0.5, 5)
    total = es._noise_sum(1, w_b, RankShare(samples.pairs_here, lambda local: local))
    other = es.noise.quantized_sum(1, np.array([0, 2, 4]), w_b[[0, 2, 4]])  # another rank's pairs
    halves = es._noise_sum(1, w_b, RankShare(np.array([3, 1]), lambda local: local + other))
    exact = es.noise.weighted_sum(1, np.arange(5), w_b)
    assert halves.tobytes() == total.tobytes()  # the same integers, whatever the shares
    np.testing.assert_allclose(total, exact, rtol=0, atol=5 * 2.0**-40)  # the quantum of the integer sum


def test_own_message_is_the_report_of_the_chunks_items_in_the_order_taken():
    """A rank's encoded report: each chunk's returns (and its collecting items' statistics rows),
    chunk after chunk in the order run, and its steps split at ``split``, as ``Report.encode`` writes
    what a loop over the chunks' bounds lists (guided chunks of several node layouts, chunks in a
    shuffled order, none, one)."""
    rng = np.random.default_rng(3)
    for items, groups in ((5010, [[0, 1]]), (500, [[0, 1, 2], [3, 4]]), (7, [[0]])):
        chunks = PhaseChunks(items, groups)
        returns, steps = rng.normal(size=items), rng.integers(1, 1000, items)
        flags, row_of, count = chunks.collecting(rng.random(items) < 0.1)
        stats = rng.normal(size=(count, 3))
        split = items // 3
        for node, edges in enumerate(chunks.edges):
            for taken in (rng.permutation(chunks.count(node)), np.zeros(0, np.int64), np.array([0])):
                looped = [i for j in taken for i in range(edges[j], edges[j + 1])]
                stop = bool(rng.random() < 0.5)
                expected = Report(np.asarray(taken, np.int64), returns[looped], sum(steps[i] for i in looped if i < split),
                                  0.0, stop, stats[[row_of[i] for i in looped if flags[i]]].reshape(-1),
                                  sum(steps[i] for i in looped if i >= split)).encode()
                got = own_message(edges, np.asarray(taken, np.int64), split, returns, steps, flags, row_of, stats, stop)
                assert got.tobytes() == expected.tobytes()


def test_every_ranks_report_is_placed_where_its_items_belong():
    """Two nodes (ranks 0, 1 and rank 2), each rank's chunk ids indexing its own node's edges: what
    the ranks encode, decoded and placed in one pass, is what a loop over the reports puts where: each
    return at its item, each collecting item's statistics row at its row, and every rank's steps
    (2**52 exact), later steps, seconds and stop flag."""
    rng = np.random.default_rng(7)
    chunks = PhaseChunks(100, [[0, 1], [2]])
    flags, row_of, count = chunks.collecting(rng.random(100) < 0.2)
    taken = [[2, 0], [], [0, 2, 1]]  # chunk ids each rank ran, in its order (rank 1 none)
    expected, expected_stats = np.full(100, -1.0), np.full((count, 3), -1.0)
    messages = []
    for rank, ids in enumerate(taken):
        edges = chunks.edges[chunks.node_of_rank[rank]]
        items = [i for j in ids for i in range(edges[j], edges[j + 1])]
        returns = rng.normal(size=len(items))
        returns[:1] = np.nan
        rows = rng.normal(size=(sum(flags[i] for i in items), 3))
        expected[items] = returns
        expected_stats[[row_of[i] for i in items if flags[i]]] = rows
        messages.append(Report(np.array(ids, dtype=np.int64), returns, [1234, 0, 2**52][rank], 0.25 * rank, rank == 1,
                               rows.reshape(-1), 77 * rank).encode())
    placed, placed_stats, per_rank = np.full(100, -1.0), np.full((count, 3), -1.0), np.zeros((3, 4))
    groups = np.array([0, 10, 20, 37, 100])  # the items whose mean return is given: uneven runs
    means = np.empty(4)
    totals = place_reports(np.concatenate(messages), np.array([m.size for m in messages]), chunks.all_lo,
                           chunks.all_hi, chunks.rank_base, flags, row_of, placed, placed_stats, per_rank, groups, means)
    assert totals == (1234 + 2**52, 77 + 154, True, 0.5)  # steps, later steps, a stop, the slowest rank's seconds
    assert means.tobytes() == np.array([expected[a:b].mean() for a, b in zip(groups[:-1], groups[1:])]).tobytes()
    covered = [i for rank, ids in enumerate(taken) for j in ids
               for i in range(chunks.edges[chunks.node_of_rank[rank]][j], chunks.edges[chunks.node_of_rank[rank]][j + 1])]
    assert len(covered) == len(set(covered)) > 30 and chunks.edges[1][0] > 0  # the second node's range is not at 0
    assert placed.tobytes() == expected.tobytes() and placed_stats.tobytes() == expected_stats.tobytes()
    np.testing.assert_array_equal(per_rank, [[1234, 0, 0.0, 0], [0, 77, 0.25, 1], [2**52, 154, 0.5, 0]])


@pytest.mark.parametrize("episodes", [1, 7, 8, 10, 100, 129, 500, 1000, 5010])
def test_the_run_means_are_the_slices_means_bit_for_bit(episodes):
    """A phase's mean returns, formed a stretch of equal runs at a time: each run's ``ndarray.mean`` exactly,
    for runs on either side of the pairwise sum's blocks (8 and 128 values), values of many magnitudes,
    NaN, infinities, all -0.0, and a last run of another length (the test's episodes)."""
    rng = np.random.default_rng(episodes)
    for rows in (1, 3, 501):
        values = rng.normal(0, 1e3, rows * episodes + 37) * rng.choice([1e-9, 1.0, 1e9], rows * episodes + 37)
        values[rng.random(values.size) < 0.002] = np.nan
        values[rng.random(values.size) < 0.002] = -np.inf
        values[-episodes - 37:-37] = -0.0
        edges = np.append(np.arange(0, rows * episodes + 1, episodes), values.size)
        expected = np.array([values[a:b].mean() for a, b in zip(edges[:-1], edges[1:])])
        assert run_means(values, edges).tobytes() == expected.tobytes()
