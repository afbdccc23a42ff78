"""The dynamic split computes what the static splits compute, number for number."""

import numpy as np
import pytest

import evoseed.evaluate_dynamic as dynamic
from evoseed.config import parse_config
from evoseed.es import OpenAIES
from evoseed.evaluate import GenerationEvaluator, make_evaluator
from evoseed.parallel import SerialCommunicator
from evoseed.task import Task

CONFIG = """[ADAPT]
environment = ErDpole
sampleSize = 5
sameenvcond = {same}
split = {split}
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


def _results(task, evaluator, generations=3):
    es = OpenAIES(task.initial_params(3), pairs=5, noise_std=0.02, stepsize=0.01, seed=3)
    out = []
    for _ in range(generations):
        s = evaluator.samples_and_centroid(es)
        x = es.generalisation_candidate(s.fitness, s.centroid_fitness)
        gen_fit, gen_steps, _, _ = evaluator.generalisation(x)
        out.append((s.fitness.copy(), s.centroid_fitness, s.steps, gen_fit, gen_steps))
        es.tell(s.fitness, centroid_fitness=s.centroid_fitness)
    return out


@pytest.mark.parametrize("same", [0, 1])
@pytest.mark.parametrize("candidate_bytes", [None, 1])
def test_dynamic_equals_static(monkeypatch, same, candidate_bytes):
    """candidate_bytes = 1 caps chunks at (6 - 4) candidates' items, so chunks cut through pairs."""
    if candidate_bytes is not None:
        monkeypatch.setattr(dynamic, "CANDIDATE_BYTES", candidate_bytes)
    task = Task(parse_config(CONFIG.format(same=same, split="dynamic"), "dyn.ini"))
    evaluator = make_evaluator(task, 3, SerialCommunicator())
    assert isinstance(evaluator, dynamic.DynamicEvaluator)
    got = _results(task, evaluator)
    want = _results(task, GenerationEvaluator(task, 3, SerialCommunicator(), split="pairs"))
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g[0], w[0])
        assert g[1:] == w[1:]
    assert len(set(np.diff(evaluator._sample_edges[0]).tolist())) > 1  # really several chunk sizes


def test_auto_split_is_dynamic_in_both_noise_modes():
    task = Task(parse_config(CONFIG.format(same=1, split="auto"), "a.ini"))
    assert make_evaluator(task, 1, SerialCommunicator(), "shared", "auto").split == "dynamic"
    assert make_evaluator(task, 1, SerialCommunicator(), "reduce", "auto").split == "dynamic"


@pytest.mark.parametrize("candidate_bytes", [None, 1])
def test_dynamic_reduce_mode_owns_every_pair_once(monkeypatch, candidate_bytes):
    """In reduce mode a pair's noise is summed where the first episode of its +eps ran: over the
    chunks of a generation, every pair exactly once (so the ranks' integer sums add up to all)."""
    if candidate_bytes is not None:
        monkeypatch.setattr(dynamic, "CANDIDATE_BYTES", candidate_bytes)
    task = Task(parse_config(CONFIG.format(same=1, split="dynamic"), "r.ini"))
    evaluator = make_evaluator(task, 3, SerialCommunicator(), "reduce", "dynamic")
    es = OpenAIES(task.initial_params(3), pairs=5, noise_std=0.02, stepsize=0.01, seed=3)
    s = evaluator.samples_and_centroid(es)
    assert len(evaluator._owned_pairs) == len(evaluator._sample_edges[0]) - 1  # one entry per chunk
    np.testing.assert_array_equal(np.concatenate(evaluator._owned_pairs), np.arange(5))
    w_b = np.linspace(-0.5, 0.5, 5)
    static = GenerationEvaluator(task, 3, SerialCommunicator(), "reduce", "pairs")
    np.testing.assert_array_equal(evaluator.noise_sum(es)(1, w_b), static.noise_sum(es)(1, w_b))
    assert s.fitness.shape == (10,)
