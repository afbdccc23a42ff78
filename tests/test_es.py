"""Tests of evoseed.es: the fast path against the readable reference, ranks, noise, Adam, convergence."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import evoseed.es.openai_es as openai_es_module
from evoseed.es import ESState, OpenAIES
from evoseed.es.adam import adam_step, es_step
from evoseed.es.noise import PerturbationSource, perturbation
from evoseed.keys import EPISODES, GENERALISATION, NOISE, keyed_rng
from evoseed.es.openai_es import INITIAL_BEST, WEIGHT_DECAY
from evoseed.reference.openai_es import reference_generation
from evoseed.es.shaping import centered_ranks, pair_weights, ranked_pair_weights


def sphere_fitness(x_n: np.ndarray) -> float:
    return -float(np.sum(x_n * x_n))


def evaluate(fn, x_kn: np.ndarray) -> np.ndarray:
    """Row by row with the same function the reference calls, so both paths see identical fitness."""
    return np.array([fn(x_n) for x_n in x_kn])


# -- fast path == reference ------------------------------------------------------------------

def _random_quadratic(n: int, seed: int):
    rng = np.random.default_rng(seed)
    a_nn = rng.standard_normal((n, n))
    h_nn = a_nn @ a_nn.T / n + np.eye(n)
    x_star = rng.standard_normal(n)

    def fn(x_n: np.ndarray) -> float:
        z = x_n - x_star
        return -float(z @ h_nn @ z)

    return fn


def _rounded_quadratic(n: int, seed: int):
    fn = _random_quadratic(n, seed)

    def rounded(x_n: np.ndarray) -> float:
        return float(np.round(fn(x_n), 0))  # many ties among 2B = 40 candidates

    return rounded


@pytest.mark.parametrize("wdecay", [False, True])
@pytest.mark.parametrize("objective", ["quadratic", "rounded"])
def test_fast_path_equals_reference(objective, wdecay):
    n, pairs, seed = 17, 20, 11
    fn = _random_quadratic(n, 5) if objective == "quadratic" else _rounded_quadratic(n, 5)
    x0 = np.random.default_rng(0).standard_normal(n) * 3.0
    es = OpenAIES(x0, pairs=pairs, noise_std=0.05, stepsize=0.03, wdecay=wdecay, seed=seed)
    c, m, v = x0.copy(), np.zeros(n), np.zeros(n)
    ties = 0
    for generation in range(1, 6):
        fitness = evaluate(fn, es.ask())
        ties += fitness.size - np.unique(fitness).size
        es.tell(fitness)
        c, m, v = reference_generation(c, m, v, generation, fn, pairs, 0.05, 0.03, wdecay, seed)
        # Bit-equal: both paths draw the same keyed noise, build the candidates with the same
        # float operations, rank with a stable sort, sum g sequentially over b = 0..B-1 and write
        # Adam in the same order of operations.
        np.testing.assert_array_equal(es.state.centroid, c)
        np.testing.assert_array_equal(es.state.m, m)
        np.testing.assert_array_equal(es.state.v, v)
        assert es.state.generation == generation
    if objective == "rounded":
        assert ties > 20  # the tie-breaking rule is really exercised


def test_reference_treats_nan_like_fast_path():
    n, pairs, seed = 5, 6, 2

    def fn(x_n):
        return math.nan if x_n[0] > 0.5 else sphere_fitness(x_n)

    x0 = np.full(n, 0.5)
    es = OpenAIES(x0, pairs=pairs, seed=seed)
    info = es.tell(evaluate(fn, es.ask()))
    assert info["nan_count"] > 0
    c, _, _ = reference_generation(x0, np.zeros(n), np.zeros(n), 1, fn, pairs, 0.02, 0.01, False, seed)
    np.testing.assert_array_equal(es.state.centroid, c)


# -- centred ranks ---------------------------------------------------------------------------

def test_centered_ranks_hand_example():
    fitness = np.array([3.0, 1.0, 2.0, 5.0, 4.0, 0.0])
    # ascending: 0.0 (idx 5), 1.0 (1), 2.0 (2), 3.0 (0), 4.0 (4), 5.0 (3); u = rank / 5 - 0.5
    expected = np.array([3, 1, 2, 5, 4, 0]) / 5 - 0.5
    np.testing.assert_array_equal(centered_ranks(fitness), expected)
    # w_b = u[2b] - u[2b+1]: (0.1 - -0.3, -0.1 - 0.5, 0.3 - -0.5), up to rounding of i / 5 - 0.5
    np.testing.assert_allclose(pair_weights(expected), [0.4, -0.6, 0.8], rtol=0, atol=1e-15)


def test_centered_ranks_ties_go_by_index():
    u = centered_ranks([1.0, 1.0, 0.0, 1.0])
    # 0.0 gets rank 0; the three 1.0 get ranks 1, 2, 3 in index order.
    np.testing.assert_array_equal(u, np.array([1, 2, 0, 3]) / 3 - 0.5)
    np.testing.assert_array_equal(centered_ranks([7.0, 7.0]), [-0.5, 0.5])


def test_centered_ranks_refuse_nan_and_bad_shapes():
    with pytest.raises(ValueError, match="NaN"):
        centered_ranks([1.0, np.nan])
    with pytest.raises(ValueError):
        centered_ranks([1.0])
    with pytest.raises(ValueError):
        pair_weights([0.0, 1.0, 2.0])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=2, max_size=40))
def test_centered_ranks_properties(values):
    fitness = np.array(values, dtype=float)
    u = centered_ranks(fitness)
    npop = len(values)
    assert u.min() == -0.5 and u.max() == 0.5
    ranks = np.rint((u + 0.5) * (npop - 1)).astype(int)
    assert sorted(ranks) == list(range(npop))
    for i in range(npop):
        for j in range(i + 1, npop):
            # higher fitness -> higher rank; equal fitness -> lower index, lower rank
            assert (ranks[i] < ranks[j]) == (fitness[i] <= fitness[j])


# -- noise -----------------------------------------------------------------------------------

def test_noise_is_a_pure_function_of_keys():
    keys = [(1, 1, 0), (1, 1, 3), (1, 2, 0), (2, 1, 0), (1, 7, 249)]
    forward = {k: perturbation(*k, nparams=50) for k in keys}
    backward = {k: perturbation(*k, nparams=50) for k in reversed(keys)}
    for k in keys:
        np.testing.assert_array_equal(forward[k], backward[k])
        assert forward[k].dtype == np.float64 and forward[k].shape == (50,)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            assert not np.array_equal(forward[a], forward[b])
    source = PerturbationSource(1, 50)  # the compiled draws are the same numbers
    np.testing.assert_array_equal(source.pair(1, 3), forward[(1, 1, 3)])
    rows = source.antithetic(1, np.array([3, 0]), np.zeros(50), 1.0)
    np.testing.assert_array_equal(rows[2], forward[(1, 1, 0)])
    np.testing.assert_array_equal(rows[1], -forward[(1, 1, 3)])


def test_noise_streams_and_key_validation():
    assert (NOISE, EPISODES, GENERALISATION) == (0, 1, 2)
    a = keyed_rng(5, NOISE, 1, 2).standard_normal(4)
    b = keyed_rng(5, EPISODES, 1, 2).standard_normal(4)
    assert not np.array_equal(a, b)
    assert not np.array_equal(perturbation(5, 1, 2, 4), b)
    # the documented definition: the Philox stream keyed by (seed, NOISE, generation), from counter pair
    from evoseed.es import philox

    key = np.random.SeedSequence([5, NOISE, 1]).generate_state(2, np.uint64)
    a = philox.normals((int(key[0]), int(key[1])), 2, 4)
    np.testing.assert_array_equal(perturbation(5, 1, 2, 4), a)
    # a prefix of a longer draw: the vector does not depend on nparams beyond its length
    np.testing.assert_array_equal(perturbation(5, 1, 2, 10)[:4], a)
    with pytest.raises(ValueError):
        keyed_rng(-1, NOISE)
    with pytest.raises(TypeError):
        keyed_rng(1.5, NOISE)
    with pytest.raises(TypeError):
        keyed_rng(1, NOISE, True)


def test_perturbation_source_equals_perturbation():
    from evoseed.es.noise import PerturbationSource

    source = PerturbationSource(7, 33)
    for g, b in [(1, 0), (1, 5), (3, 0), (1, 0), (2, 2**20)]:
        np.testing.assert_array_equal(source.pair(g, b), perturbation(7, g, b, 33))


def test_candidates_are_rows_of_ask():
    es = OpenAIES(np.linspace(-1, 1, 9), pairs=5, noise_std=0.1, seed=4)
    x_kn = es.ask()
    assert x_kn.shape == (10, 9)
    np.testing.assert_array_equal(es.candidates([1, 3]), x_kn[[2, 3, 6, 7]])
    np.testing.assert_array_equal(x_kn[0] + x_kn[1], 2 * es.state.centroid)  # antithetic
    # shares assembled from any split of the pairs give the same population
    shares = [es.candidates(ids) for ids in ([0, 1], [2], [3, 4])]
    np.testing.assert_array_equal(np.concatenate(shares), x_kn)
    for k in range(10):
        np.testing.assert_array_equal(es.candidate(k), x_kn[k])
    np.testing.assert_array_equal(es.candidates(np.arange(1, 3)), x_kn[2:6])  # the evaluator's int64 ranges
    for bad in ([5], np.array([5]), np.array([-1, 2])):
        with pytest.raises(ValueError, match="pair ids must be in"):
            es.candidates(bad)
    es.tell(np.arange(10.0))
    assert not np.array_equal(es.ask(), x_kn)  # a new generation, new noise


@settings(max_examples=80, deadline=None)
@given(st.lists(st.sampled_from([-2.0, -1.0, 0.0, 0.5, 1.0, 3.0, np.nan, np.inf, -np.inf]), min_size=1, max_size=30)
       .map(lambda v: v + v[:1] if len(v) % 2 else v))
def test_ranked_pair_weights_equal_the_readable_ranks(values):
    """The generation's one ranking gives the readable functions' doubles (ties, NaN and
    infinities ranked worst), the count of non-finite values, the top of the stable sort and the
    first best value's index."""
    fitness = np.array(values, dtype=float)
    ranked = np.where(np.isfinite(fitness), fitness, -np.inf)
    u = centered_ranks(ranked)
    w, u_fast, top, first_best, bad = ranked_pair_weights(fitness)
    assert w.tobytes() == pair_weights(u).tobytes() and u_fast.tobytes() == u.tobytes()
    assert top == int(np.argsort(ranked, kind="stable")[-1]) and first_best == int(np.argmax(ranked))
    assert bad == int((~np.isfinite(fitness)).sum())


def test_es_step_equals_the_readable_one():
    """g = sum / 2B, d = -g (+ 0.005 c with weight decay), Adam, c + delta: the whole step gives the
    readable numpy steps' doubles, step after step."""
    rng = np.random.default_rng(5)
    for decay in (0.0, WEIGHT_DECAY):
        c, m, v = rng.normal(size=541), np.zeros(541), np.zeros(541)
        for t in range(1, 60):
            noise_sum = rng.normal(size=541) * 10.0 ** rng.integers(-6, 3, 541)
            g = noise_sum / 500
            d = -g + decay * c if decay else -g
            delta, m_expected, v_expected = adam_step(m, v, t, d, 0.01)
            got = es_step(c, m, v, t, noise_sum, 500, decay, 0.01)
            assert [a.tobytes() for a in got] == [(c + delta).tobytes(), m_expected.tobytes(), v_expected.tobytes()]
            c, m, v = got
    with pytest.raises(ValueError):
        es_step(c, m, v, 0, noise_sum, 500, 0.0, 0.01)


# -- Adam ------------------------------------------------------------------------------------

def test_adam_first_step_moves_by_stepsize():
    rng = np.random.default_rng(1)
    d = rng.choice([-1.0, 1.0], 100) * rng.uniform(0.01, 10.0, 100)
    for stepsize in (0.01, 0.1):
        delta, m, v = adam_step(np.zeros(100), np.zeros(100), 1, d, stepsize)
        np.testing.assert_allclose(np.abs(delta), stepsize, rtol=0, atol=1e-6)
        assert np.all(np.sign(delta) == -np.sign(d))  # moves against the descent direction
        np.testing.assert_allclose(m, 0.1 * d, rtol=1e-14)
        np.testing.assert_allclose(v, 0.001 * d * d, rtol=1e-14)


def test_adam_is_pure_and_steps():
    m0, v0 = np.zeros(3), np.zeros(3)
    adam_step(m0, v0, 1, np.ones(3), 0.01)
    assert not m0.any() and not v0.any()
    with pytest.raises(ValueError):
        adam_step(m0, v0, 0, np.ones(3), 0.01)
    _, m, v = adam_step(m0, v0, 1, np.ones(3), 0.01)
    delta2, _, _ = adam_step(m, v, 2, np.ones(3), 0.01)
    np.testing.assert_allclose(delta2, -0.01, atol=1e-6)  # a constant direction: steps of ~stepsize


# -- the optimiser ---------------------------------------------------------------------------

def test_state_init_copy_and_fingerprint():
    es = OpenAIES(np.ones(4), pairs=3)
    s = es.state
    assert s.generation == 0 and s.steps == 0
    assert s.best_fitness == INITIAL_BEST == -999999999.0 and s.best_gen_fitness == INITIAL_BEST
    assert s.best_params is None and s.best_gen_params is None
    assert es.popsize == 6 and es.nparams == 4 and es.pairs == 3
    copy = s.copy()
    assert copy.fingerprint() == s.fingerprint()
    es.tell(np.arange(6.0))
    assert copy.generation == 0 and np.array_equal(copy.centroid, np.ones(4))
    assert copy.fingerprint() != es.state.fingerprint()


def test_resume_from_copied_state_is_bit_identical():
    def run(es, gens):
        for _ in range(gens):
            es.tell(evaluate(sphere_fitness, es.ask()))

    a = OpenAIES(np.full(6, 2.0), pairs=8, seed=9)
    run(a, 7)
    b = OpenAIES(np.full(6, 2.0), pairs=8, seed=9)
    run(b, 3)
    c = OpenAIES(np.zeros(6), pairs=8, seed=9)
    c.state = b.state.copy()
    run(c, 4)
    assert c.state.fingerprint() == a.state.fingerprint()
    np.testing.assert_array_equal(c.state.best_params, a.state.best_params)


def test_tell_validates_fitness_shape():
    es = OpenAIES(np.zeros(3), pairs=4)
    with pytest.raises(ValueError, match=r"\(8,\)"):
        es.tell(np.zeros(7))
    with pytest.raises(ValueError, match=r"\(8,\)"):
        es.tell(np.zeros((2, 4)))
    assert es.state.generation == 0


def test_constructor_validation():
    for kwargs in ({"pairs": 0}, {"pairs": 2, "noise_std": 0.0}, {"pairs": 2, "stepsize": -1.0},
                   {"pairs": 2, "seed": -1}):
        with pytest.raises(ValueError):
            OpenAIES(np.zeros(3), **kwargs)
    with pytest.raises(ValueError):
        OpenAIES(np.zeros((2, 2)), pairs=2)


def test_nan_fitness_is_worst_and_counted():
    es = OpenAIES(np.zeros(4), pairs=3, seed=1)
    x_kn = es.ask()
    fitness = np.array([np.nan, 1.0, 2.0, np.nan, 0.5, -1.0])
    info = es.tell(fitness)
    assert info["nan_count"] == 2
    # NaN ranks below everything, ties between NaNs by index: ranks 0 (idx 0), 1 (idx 3)
    np.testing.assert_array_equal(info["utilities"], np.array([0, 4, 5, 1, 3, 2]) / 5 - 0.5)
    assert es.state.best_fitness == 2.0
    np.testing.assert_array_equal(es.state.best_params, x_kn[2])
    assert info["best_index"] == 2 and info["best_sample_fitness"] == 2.0
    assert info["mean_fitness"] == pytest.approx(2.5 / 4)
    assert np.all(np.isfinite(es.state.centroid))
    # all NaN: still a finite, valid update (all weights come from index order), never a best
    info = es.tell(np.full(6, np.nan))
    assert info["nan_count"] == 6 and np.all(np.isfinite(es.state.centroid))
    assert es.state.best_fitness == 2.0 and math.isnan(info["mean_fitness"])


def test_best_so_far_follows_evorobotpy():
    es = OpenAIES(np.zeros(3), pairs=2, seed=3)
    x_kn = es.ask()
    c_before = es.state.centroid.copy()
    # tied best samples: updateBest keeps the first (strictly greater replaces) ...
    fitness = np.array([1.0, 4.0, 4.0, 2.0])
    assert np.array_equal(es.generalisation_candidate(fitness, 4.0), x_kn[2])  # ... the ranking's top is the last
    assert np.array_equal(es.generalisation_candidate(fitness, 4.5), c_before)
    info = es.tell(fitness, centroid_fitness=4.0)  # equal to the best sample: does not replace
    assert info["best_index"] == 2
    np.testing.assert_array_equal(es.state.best_params, x_kn[1])
    assert es.update_best(4.0, np.ones(3)) is False
    params = np.ones(3)
    assert es.update_best(5.0, params) is True
    params[0] = 9.0  # stored as a copy
    np.testing.assert_array_equal(es.state.best_params, np.ones(3))
    # the centroid passed to tell is the one that produced the candidates
    es2 = OpenAIES(np.zeros(3), pairs=2, seed=3)
    es2.tell(fitness, centroid_fitness=10.0)
    np.testing.assert_array_equal(es2.state.best_params, c_before)
    assert es2.update_best_generalisation(3.0, np.ones(3)) is True
    assert es2.update_best_generalisation(3.0, np.zeros(3)) is False
    assert es2.state.best_gen_fitness == 3.0
    np.testing.assert_array_equal(es2.state.best_gen_params, np.ones(3))


def test_docstring_example():
    result = doctest.testmod(openai_es_module)
    assert result.attempted > 0 and result.failed == 0


def test_sphere_converges():
    # 10-D sphere from 3 * ones (||x0|| = 9.49). Adam moves each coordinate by about stepsize
    # per generation, so stepsize 0.05 needs >= 60 generations; measured with seed 1: ||x|| < 0.1
    # first at generation 102, 0.022 at generation 200 (seeds 1..30: max 0.033, median 0.021).
    es = OpenAIES(np.ones(10) * 3.0, pairs=20, noise_std=0.02, stepsize=0.05, seed=1)
    for _ in range(200):
        x_kn = es.ask()
        es.tell(-np.sum(x_kn * x_kn, axis=1))
    assert np.linalg.norm(es.state.centroid) < 0.1
    assert es.state.best_fitness > -0.01


def test_rosenbrock_improves():
    # 2-D Rosenbrock from (-1.5, 2), f0 = 12.5. Measured with seed 1, 500 generations:
    # f = 1.6e-3 (ratio 1.3e-4); seeds 1..30: max ratio 1.4e-3, median 1.6e-4.
    def rosenbrock(x_kn):
        return 100.0 * (x_kn[:, 1] - x_kn[:, 0] ** 2) ** 2 + (1.0 - x_kn[:, 0]) ** 2

    x0 = np.array([-1.5, 2.0])
    f0 = rosenbrock(x0[None])[0]
    es = OpenAIES(x0, pairs=20, noise_std=0.02, stepsize=0.05, seed=1)
    for _ in range(500):
        es.tell(-rosenbrock(es.ask()))
    assert rosenbrock(es.state.centroid[None])[0] < 1e-2 * f0


def test_exports():
    import evoseed.es as es_pkg

    assert set(es_pkg.__all__) == {"OpenAIES", "ESState"}
    assert isinstance(OpenAIES(np.zeros(2), pairs=1).state, ESState)


def test_infinite_fitness_is_worst_too():
    es = OpenAIES(np.zeros(3), pairs=2, seed=1)
    es.ask()
    info = es.tell(np.array([np.inf, 1.0, -np.inf, 2.0]))
    assert info["nan_count"] == 2
    assert es.state.best_fitness == 2.0
    np.testing.assert_array_equal(np.argsort(info["utilities"], kind="stable")[:2], [0, 2])


def test_the_candidate_builder_gives_the_candidates_bit_for_bit():
    """What the evaluator builds a chunk with, made once a phase: the rows of ``candidates`` for any int64 pair
    ids, into the buffer; a bad id or a wrongly shaped buffer is refused as ``candidates`` refuses it."""
    es = OpenAIES(np.linspace(-1, 1, 37), pairs=6, noise_std=0.1, stepsize=0.01, seed=4)
    es.tell(np.arange(12.0))  # a generation past the first, a centroid of its own
    build = es.candidate_builder()
    for ids in (np.array([0]), np.array([5, 2, 3]), np.arange(6)):
        out = np.full((2 * ids.size, 37), np.nan)
        assert build(ids, out) is out
        assert out.tobytes() == es.candidates(ids).tobytes()
    with pytest.raises(ValueError, match="pair ids must be in"):
        build(np.array([6]), np.empty((2, 37)))
    with pytest.raises(ValueError, match="out must have shape"):
        build(np.array([1, 2]), np.empty((2, 37)))
