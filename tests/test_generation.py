"""One generation, one home: the strategy interface every strategy fits, and the order of a generation
written in evoseed.generation alone (read from the sources with ``ast``)."""

import ast

import numpy as np
import pytest

from conftest import ROOT
from evoseed.es import OpenAIES
from evoseed.es.registry import POPULATION_STRATEGIES
from evoseed.es.strategy import Candidates, RankShare, Strategy

PACKAGE = ROOT / "src" / "evoseed"


def _strategies(n=6, popsize=8):
    x0 = np.linspace(-1.0, 1.0, n)
    yield OpenAIES(x0, pairs=popsize // 2, seed=4)
    yield OpenAIES(x0, pairs=popsize // 2, seed=4, noise_mode="reduce")
    for cls in POPULATION_STRATEGIES.values():
        yield cls(x0, popsize=popsize, seed=4)


@pytest.mark.parametrize("centroid_offset", [None, -1.0, 0.0, 1.0])
def test_tell_tests_what_generalisation_candidate_chose_before_the_update(centroid_offset):
    """For every strategy, three generations of fitness with ties and a NaN: ``tell``'s test candidate is
    the genotype ``generalisation_candidate`` gives before the update (the centroid beating the best
    sample, or the best sample), bit for bit."""
    rng = np.random.default_rng(1)
    for es in _strategies():
        assert isinstance(es, Strategy)
        for _ in range(3):
            fitness = rng.integers(0, 3, es.popsize).astype(float)
            fitness[0] = np.nan
            centroid = None if centroid_offset is None else float(np.nanmax(fitness)) + centroid_offset
            chosen = es.generalisation_candidate(fitness, centroid)
            info = es.tell(fitness, centroid_fitness=centroid)
            assert info["test_candidate"].tobytes() == chosen.tobytes(), type(es).__name__


def test_keyed_candidates_build_what_ask_gives():
    """The candidates the evaluator is handed, rebuilt for any pairs, are ``ask``'s rows bit for bit, and
    they name the generation about to run."""
    for es in _strategies():
        es.tell(np.arange(es.popsize, dtype=float))
        candidates = es.keyed_candidates()
        assert isinstance(candidates, Candidates)
        assert (candidates.generation, candidates.pairs) == (2, es.popsize // 2)
        rows = candidates.build(np.array([3, 0], dtype=np.int64), np.empty((4, es.nparams)))
        X = es.ask()
        assert rows.tobytes() == X[[6, 7, 0, 1]].tobytes(), type(es).__name__
        assert candidates.centroid.tobytes() == es.state.centroid.tobytes()


def test_reduce_mode_over_any_share_of_the_ranks_is_one_run():
    """OpenAI-ES in the reduce mode: the update from one rank's pairs plus the others' sum is the update
    from every pair here, bit for bit, and within the integer sum's quantum of the shared mode's."""
    x0 = np.zeros(50)
    alone = OpenAIES(x0, pairs=6, seed=2, noise_mode="reduce")
    split = OpenAIES(x0, pairs=6, seed=2, noise_mode="reduce")
    shared = OpenAIES(x0, pairs=6, seed=2)
    rng = np.random.default_rng(5)
    for _ in range(4):
        fitness = rng.normal(size=12)
        w_b = split.pair_weights(fitness)
        g = split.state.generation + 1
        others = np.array([0, 2, 3, 5])
        other_sum = split.noise.quantized_sum(g, others, w_b[others])
        alone.tell(fitness)
        split.tell(fitness, share=RankShare(np.array([4, 1]), lambda local: local + other_sum))
        shared.tell(fitness)
        assert split.state.centroid.tobytes() == alone.state.centroid.tobytes()
        np.testing.assert_allclose(split.state.centroid, shared.state.centroid, rtol=0, atol=1e-9)


def _calls(path):
    """The names of the attributes called in a module (``x.tell(...)`` gives ``tell``; an evaluator's
    ``evaluate`` gives ``evaluator.evaluate``)."""
    tree = ast.parse(path.read_text())
    calls = [node.func for node in ast.walk(tree) if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)]
    return {f"evaluator.{f.attr}" if "evaluator" in ast.unparse(f.value) else f.attr for f in calls}


def test_the_order_of_a_generation_is_written_once():
    """Outside the strategies, only evoseed.generation asks a strategy for its candidates, tells it the
    fitnesses, updates its best generalisation and runs the evaluator's phases; plain ask/tell loops
    (the DPNV benchmark's) use the strategies' own ask."""
    steps = {"keyed_candidates", "update_best_generalisation", "evaluator.evaluate"}
    writers = sorted(str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                     if p.parts[-2] != "es" and _calls(p) & steps)
    assert writers == ["generation.py"], writers


def test_no_strategy_name_is_tested_outside_the_registry():
    """``algo`` decides which strategy runs in evoseed.es.registry; the config's key table validates it."""
    for path in PACKAGE.rglob("*.py"):
        if path.name in ("registry.py", "config.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Compare):
                names = [n for n in [node.left, *node.comparators] if isinstance(n, ast.Attribute)]
                assert not any(n.attr == "algo" for n in names), f"{path.relative_to(PACKAGE)}:{node.lineno}"
