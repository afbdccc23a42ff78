"""evoseed.bench.scale: the scheduler simulator against hand-computed cases, the network model's formulas against
its stated figures, the measurement's chunk rule against the evaluator's, the CLI's error path."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from evoseed.cli import main
from evoseed.evaluation.schedule import guided_chunks, node_ranges
from evoseed.bench.scale import costs as costs_mod
from evoseed.bench.scale.costs import CHUNK_COLUMNS, TAIL_COLUMNS, ChunkCost, lane_iterations, pairs_built
from evoseed.bench.scale.model import WHAT_IF_RANKS, losses, predict, what_ifs
from evoseed.bench.scale.network import INFINIBAND_HDR, SHARED_MEMORY, Link, Network, flat_allgather
from evoseed.bench.scale.simulate import (CHECKPOINT_S, CostTable, WhatIf, phase_edges, schedule_node, simulate_generation,
                                    stream_node)


def synthetic_costs(pairs=5, ntrials=4, nttrials=6, steps=10, item_s=1e-3, gap=0.0, pair=0.0, update=2e-3):
    """A costs file's content with no measured chunks: every episode ``steps`` long and ``item_s`` seconds."""
    meta = {"version": 1, "config": "synthetic", "environment": "ErDpole", "nparams": 541, "pairs": pairs,
            "ntrials": ntrials, "nttrials": nttrials, "noise_mode": "shared", "lanes": 1, "seed": 1,
            "run_dir": "-", "generations": [7], "layouts": [], "repeats": 1, "clock": "process_time",
            "load_average": [0, 0, 0], "measured_at": "-", "folds_test": False}
    items = (2 * pairs + 1) * ntrials
    return {"meta": meta, "sample_steps": np.full((1, items), steps, np.int64),
            "test_steps": np.full((1, nttrials), steps, np.int64),
            "chunks": np.zeros((0, len(CHUNK_COLUMNS))), "tails": np.zeros((0, len(TAIL_COLUMNS))),
            "updates": np.array([[7, update, update, update, 0.0]]),
            # one lane, so an episode's iterations are its steps: item_s / steps a step
            "chunk_cost": ChunkCost(0.0, 0.0, 0.0, item_s / steps, gap, pair, 1).to_array()}


def test_lane_iterations_by_hand():
    assert lane_iterations(np.array([3, 1, 1, 1]), 2) == 3  # lane 1 runs the three short ones while lane 0 runs 3
    assert lane_iterations(np.array([2, 2, 2]), 2) == 4
    assert lane_iterations(np.array([5, 7]), 64) == 7
    assert lane_iterations(np.array([4] * 10), 1) == 40


def test_schedule_by_hand():
    """8 equal items on 2 ranks: guided chunks [0,2,4,5,6,7,8]; each rank runs 4 items, 3 chunks and 4 takes."""
    edges = guided_chunks(0, 8, 2)
    assert edges.tolist() == [0, 2, 4, 5, 6, 7, 8]
    c, tau, setup = 1.0, 0.01, 0.5
    evals = np.diff(edges) * c
    s = schedule_node(edges, np.zeros(6), evals, 2, take_s=tau, setup_s=setup)
    assert s.chunks.tolist() == [3, 3] and s.episodes.tolist() == [4, 4]
    assert s.seconds == pytest.approx([setup + 4 * c + 4 * tau] * 2)


def test_streaming_lanes_by_hand():
    """Chunks [3], [5], [2] (episode steps) on one rank of 2 lanes, an iteration costing 1 + 0.5 busy lanes:
    fed one by one, the first waits in a lane (a lane is free), the second fills the lanes, which run 3
    iterations (2 busy) until the 3-step episode ends; the third joins the 5-step one, 2 left: both end
    after 2 more iterations (2 busy). Run each alone and drained, as before streaming, the chunks cost
    3, 5 and 2 iterations at 1 busy lane."""
    cost = ChunkCost(call=0.25, item=0.0, step=0.5, iteration=1.0, gap=0.0, pair=0.0, lanes=2)
    edges, steps = np.array([0, 1, 2, 3]), np.array([3, 5, 2])
    s = stream_node(edges, np.zeros(3), steps, cost, workers=1, take_s=0.125, setup_s=0.5)
    assert s.chunks.tolist() == [3] and s.episodes.tolist() == [3]
    assert s.seconds == pytest.approx([0.5 + 4 * 0.125 + 3 * 0.25 + 3 * 2.0 + 2 * 2.0])
    assert s.evaluating == pytest.approx(3 * 0.25 + 10.0)
    alone = schedule_node(edges, np.zeros(3), np.array([cost.evaluate(steps[j:j + 1]) for j in range(3)]), 1)
    assert alone.seconds == pytest.approx([3 * 0.25 + 10 * 1.5])


def test_streaming_equal_items_on_many_ranks_stay_near_the_ideal():
    """5010 episodes of 100 steps, 64 lanes a rank, no overheads: 16 ranks each within one lane-full of
    episodes (100 iterations at full lanes' cost) of the ideal, and the work adds up to one rank's."""
    cost = ChunkCost(call=0.0, item=0.0, step=1e-7, iteration=1e-6, gap=0.0, pair=0.0, lanes=64)
    steps = np.full(5010, 100)
    one = stream_node(guided_chunks(0, 5010, 1), np.zeros(len(guided_chunks(0, 5010, 1)) - 1), steps, cost, 1)
    full = 100 * (1e-6 + 64 * 1e-7)
    assert one.seconds[0] == pytest.approx(5010 * 100 * 1e-7 + 1e-6 * 100 * (5010 // 64 + 1))
    edges = guided_chunks(0, 5010, 16)
    s = stream_node(edges, np.zeros(len(edges) - 1), steps, cost, 16)
    assert s.episodes.sum() == 5010
    assert one.seconds[0] / 16 <= s.seconds.max() <= one.seconds[0] / 16 + full


def test_equal_costs_give_ideal_time_plus_overheads():
    """Equal item costs on P ranks: every rank within one item of the ideal N c / P, busy time adding up."""
    for items, ranks in ((5010, 64), (500, 16), (1000, 7)):
        edges = guided_chunks(0, items, ranks)
        c = 1e-4
        s = schedule_node(edges, np.zeros(len(edges) - 1), np.diff(edges) * c, ranks)
        assert s.seconds.sum() == pytest.approx(items * c)
        assert items * c / ranks <= s.seconds.max() + 1e-12 <= items * c / ranks + c + 1e-12


def test_one_rank_is_the_sum_of_the_costs():
    costs = synthetic_costs(gap=1e-4, pair=5e-5)
    table = CostTable(costs)
    sim = simulate_generation(table, 7, 1, Network())
    meta = costs["meta"]
    edges = phase_edges(meta, 1, 64, 0)[0]
    builds = sum(1e-4 + 5e-5 * pairs_built(int(a), int(b), meta["ntrials"], meta["pairs"])
                 for a, b in zip(edges[:-1], edges[1:]))
    tests = len(phase_edges(meta, 1, 64, 1)[0]) - 1
    items = (2 * 5 + 1) * 4 + 6
    assert sim.seconds == pytest.approx(items * 1e-3 + builds + tests * 1e-4 + 2e-3)
    assert sim.idle_share == 0.0
    # rank 0's checkpoint at the start of the first phase: on one rank, all of it
    written = simulate_generation(table, 7, 1, Network(), checkpoint=True)
    assert written.seconds == pytest.approx(sim.seconds + CHECKPOINT_S)
    # the test run with the next samples: one phase of all the items, its chunks cut across both
    folded = simulate_generation(table, 7, 1, Network(), WhatIf(fold_test=True))
    edges = phase_edges(meta, 1, 64, 2)[0]
    assert edges[-1] == items
    builds = sum(1e-4 + 5e-5 * pairs_built(int(a), int(b), meta["ntrials"], meta["pairs"])
                 for a, b in zip(edges[:-1], edges[1:]))
    assert len(folded.phases) == 1
    assert folded.seconds == pytest.approx(items * 1e-3 + builds + 2e-3)
    # the schedule alone: the episodes and the pairs' building (the noise sum, here the whole update, divides)
    alone = simulate_generation(table, 7, 1, Network(), WhatIf(fold_test=True, schedule_only=True))
    pairs_only = sum(5e-5 * pairs_built(int(a), int(b), meta["ntrials"], meta["pairs"])
                     for a, b in zip(edges[:-1], edges[1:]))
    assert alone.seconds == pytest.approx(items * 1e-3 + pairs_only + 2e-3)


def test_a_lane_loop_with_no_cost_of_its_own_leaves_each_step_its_lanes_share():
    """``WhatIf(iteration_s=0)``: on 4 lanes whose iteration costs u + v busy lanes, one rank's generation
    (the schedule alone) is v a step of every episode, the pairs' building and the update, on one rank as
    on four; with the fitted u it is more, by u an iteration."""
    costs = synthetic_costs(pairs=5, ntrials=4, nttrials=6, steps=10, update=2e-3, pair=5e-5)
    u, v = 3e-6, 4e-7
    costs["chunk_cost"] = ChunkCost(0.0, 0.0, v, u, 0.0, 5e-5, 4).to_array()
    meta, table = costs["meta"], CostTable(costs)
    items = (2 * 5 + 1) * 4 + 6
    edges = phase_edges(meta, 1, 64, 2)[0]
    pairs_only = sum(5e-5 * pairs_built(int(a), int(b), meta["ntrials"], meta["pairs"])
                     for a, b in zip(edges[:-1], edges[1:]))
    free = WhatIf(fold_test=True, schedule_only=True, iteration_s=0.0)
    one = simulate_generation(table, 7, 1, Network(), free)
    assert one.seconds == pytest.approx(items * 10 * v + pairs_only + 2e-3)
    fitted = simulate_generation(table, 7, 1, Network(), WhatIf(fold_test=True, schedule_only=True))
    assert fitted.seconds > one.seconds + u * items * 10 / 4 * 0.99  # at least one full-lanes iteration per 4 steps
    # on 4 ranks every step still costs v: the ranks' busy seconds add up to the steps, their chunks' pairs, the takes
    network = Network()
    four = simulate_generation(table, 7, 4, network, free)
    edges = phase_edges(meta, 4, 64, 2)[0]
    pairs_four = sum(5e-5 * pairs_built(int(a), int(b), meta["ntrials"], meta["pairs"])
                     for a, b in zip(edges[:-1], edges[1:]))
    takes = network.take_s * (len(edges) - 1 + 4)
    assert sum(four.phases[0].rank_seconds) == pytest.approx(items * 10 * v + pairs_four + takes, rel=1e-9)


def test_equal_costs_on_p_ranks():
    """P ranks, equal episodes, no building: the time is the phases' ideal plus at most one episode each,
    plus the update on every rank and the collectives of the network model."""
    costs = synthetic_costs(pairs=250, ntrials=10, nttrials=500)
    table = CostTable(costs)
    network = Network(cores_per_node=64)
    one = simulate_generation(table, 7, 1, network)
    for P in (2, 16, 64, 256):
        sim = simulate_generation(table, 7, P, network)
        ideal = one.seconds - one.update - one.other  # the phases' work alone
        gathers = sum(p.gather for p in sim.phases)
        extra = sim.seconds - (ideal / P + sim.update + gathers + sim.other)
        assert -1e-12 <= extra <= 2 * 1e-3 + 1e-12  # within one episode per phase
        assert sum(losses(sim, one).values()) == pytest.approx(P * sim.seconds - one.seconds)


def test_a_checkpoint_before_the_first_chunk_is_shared_out_by_the_node():
    """Rank 0 writes the checkpoint before it takes a chunk; the node's other ranks take its share meanwhile:
    on P ranks of equal episodes the generation is longer by the checkpoint over P, within an episode, not by
    the whole checkpoint (what all ranks waiting for it at the next collective would cost)."""
    costs = synthetic_costs(pairs=250, ntrials=10, nttrials=500)
    table = CostTable(costs)
    network = Network(cores_per_node=64)
    checkpoint_s, episode_s = 5e-3, 1e-3
    one = simulate_generation(table, 7, 1, network, checkpoint_s=checkpoint_s, checkpoint=True)
    for P in (2, 16, 64):
        plain = simulate_generation(table, 7, P, network, checkpoint_s=checkpoint_s)
        written = simulate_generation(table, 7, P, network, checkpoint_s=checkpoint_s, checkpoint=True)
        assert written.late == checkpoint_s and plain.late == 0.0
        longer = written.seconds - plain.seconds
        assert checkpoint_s / P - episode_s <= longer <= checkpoint_s / P + episode_s
        assert sum(losses(written, one).values()) == pytest.approx(P * written.seconds - one.seconds)


def test_chunk_edges_are_the_schedules():
    meta = synthetic_costs(pairs=250, ntrials=10, nttrials=500)["meta"]
    for ranks, per_node in ((1, 64), (48, 64), (256, 64), (1024, 32)):
        groups = [list(range(lo, min(ranks, lo + per_node))) for lo in range(0, ranks, per_node)]
        cap = (max(6, 128 * 2**20 // (8 * 541)) - 4) * 10
        for phase, items, cap, align in ((0, 5010, cap, 20), (1, 500, None, 1), (2, 5510, cap, 20)):
            got = phase_edges(meta, ranks, per_node, phase)
            want = [guided_chunks(lo, hi, len(g), cap, align=align)
                    for (lo, hi), g in zip(node_ranges(items, groups), groups)]
            assert [e.tolist() for e in got] == [w.tolist() for w in want]


def test_pairs_built_is_the_evaluators_rule(tmp_path):
    """Run a small generation's chunks through the real evaluator and count the pairs each chunk builds."""
    from evoseed.config import load_config
    from evoseed.es import OpenAIES
    from evoseed.evaluation import Evaluator
    from evoseed.evaluation.schedule import ChunkTaker
    from evoseed.parallel.base import LocalCounter
    from evoseed.bench.scale.costs import NodeStandIn
    from evoseed.generation import GenerationStep
    from evoseed.task import Task

    ini = tmp_path / "small.ini"
    ini.write_text("[ADAPT]\nenvironment = ErDpole\nsampleSize = 3\nsameenvcond = 1\n"
                   "[POLICY]\nntrials = 3\nnttrials = 2\nmaxsteps = 5\nnhiddens = 2\narchitecture = 0\n")
    config = load_config(str(ini))
    task = Task(config)
    es = OpenAIES(task.initial_params(1), pairs=3, seed=1)
    built = []
    real = es.candidate_builder

    def recording_builder():  # what the evaluator builds each chunk's candidates with
        build = real()
        return lambda ids, out: (built.append(len(ids)), build(ids, out))[1]

    es.candidate_builder = recording_builder
    evaluator = Evaluator(task, 1, NodeStandIn([list(range(4))]), taker=ChunkTaker(LocalCounter(), 1))
    GenerationStep(es, evaluator, None, 1, max_steps=0).samples()
    edges = evaluator.chunks("samples", 3).edges[0]
    rule = [pairs_built(int(a), int(b), 3, 3) for a, b in zip(edges[:-1], edges[1:])]
    assert [b for b in rule if b] == built
    assert sum(rule) > 3  # chunks cut pairs: some are built twice


def test_network_formulas_against_the_stated_figures():
    assert flat_allgather(1, 1e6, INFINIBAND_HDR) == 0.0
    # recursive doubling, Thakur et al. 2005: ceil(lg p) alpha + (p - 1) / p n beta
    assert flat_allgather(64, 64 * 8, SHARED_MEMORY) == pytest.approx(6 * 0.3e-6 + 63 * 8 / 10e9)
    assert flat_allgather(5, 5000, INFINIBAND_HDR) == pytest.approx(3 * 1.1e-6 + 4000 / 24e9)
    assert Link(2e-6, 1e9).message(1000) == pytest.approx(3e-6)
    net = Network(cores_per_node=64, call_s=0.0)
    assert net.allgatherv(1, 8) == 0.0
    assert net.allgatherv(64, 8) == pytest.approx(6 * 0.3e-6 + 63 * 8 / 10e9)
    two_nodes = (6 * 0.3e-6 + 63 * 8 / 10e9) + (1 * 1.1e-6 + 0.5 * 2 * 512 / 24e9) + (6 * 0.3e-6 + 512 / 10e9)
    assert net.allgatherv(128, 8) == pytest.approx(two_nodes)
    assert math.isclose(Network(call_s=5e-6).allgatherv(2, 8) - net.allgatherv(2, 8), 5e-6)


def test_predict_names_a_limit():
    result = predict(synthetic_costs(pairs=250, ntrials=10, nttrials=500, update=5e-3), ranks=(1, 4, 1024),
                     cores_per_node=(64,))
    rows = {r["ranks"]: r for r in result["rows"]}
    assert rows[1]["efficiency"] == pytest.approx(1.0)
    assert rows[4]["efficiency"] < 1.0
    # 1024 ranks, 500 test episodes: half the ranks get none; the update (5 ms on every rank) dominates
    assert rows[1024]["limit"] == "update noise"
    assert rows[1024]["lost_ms"]["fewer episodes than ranks"] > 0


@pytest.mark.parametrize("folds", [False, True])
def test_the_what_if_called_the_code_as_it_is_is_the_prediction(folds):
    """The what-if rows name the code as it runs the measured config (its test with the next samples, or a
    phase of its own with ``normalize = 1``): that row is the table's own prediction."""
    costs = synthetic_costs(pairs=20, ntrials=2, nttrials=6)
    costs["meta"]["folds_test"] = folds
    rows = {r["what"]: r["efficiency"] for r in what_ifs(costs)}
    (code,) = [name for name in rows if name.endswith("the code as it is")]
    plain = predict(costs, ranks=(1,) + WHAT_IF_RANKS, cores_per_node=(64,))
    assert rows[code] == {r["ranks"]: r["efficiency"] for r in plain["rows"] if r["ranks"] > 1}
    assert ("test with the next samples" in code) == folds
    # the lane loop's what-if only for a lane kernel: a one-lane rollout's fit has no loop cost of its own
    assert not any("lane loop" in name for name in rows)
    costs["chunk_cost"][6] = costs["meta"]["lanes"] = 4
    assert any("lane loop" in r["what"] for r in what_ifs(costs))


def test_costs_round_trip(tmp_path):
    costs = synthetic_costs()
    path = tmp_path / "c.npz"
    costs_mod.save(costs, str(path))
    back = costs_mod.load(str(path))
    assert back["meta"] == costs["meta"]
    assert np.array_equal(back["sample_steps"], costs["sample_steps"])


def test_cli_bad_costs_file(tmp_path, capsys):
    assert main(["bench", "scale", "--costs", str(tmp_path / "none.npz")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err
    bad = tmp_path / "bad.npz"
    costs = synthetic_costs()
    costs["sample_steps"] = costs["sample_steps"][:, :5]  # wrong shape
    np.savez(bad, meta=np.array(json.dumps(costs["meta"])), **{k: v for k, v in costs.items() if k != "meta"})
    assert main(["bench", "scale", "--costs", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sample_steps has shape" in err
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    assert main(["bench", "scale", "--costs", str(tmp_path / "junk.npz")]) == 2
    assert "not a costs file" in capsys.readouterr().err


def test_cli_prints_the_table(tmp_path, capsys):
    path = tmp_path / "c.npz"
    costs_mod.save(synthetic_costs(pairs=250, ntrials=10, nttrials=500), str(path))
    assert main(["bench", "scale", "--costs", str(path), "--json"]) == 0
    out = capsys.readouterr().out.splitlines()
    result = json.loads(out[-1])
    assert [r["ranks"] for r in result["rows"]][:3] == [1, 2, 4]
    assert any(line.lstrip().startswith("1024") for line in out)


def test_cli_measure_needs_a_run_folder(tmp_path, capsys):
    assert main(["bench", "scale", "--measure", str(tmp_path / "none")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main(["bench", "scale", "--measure", str(tmp_path)]) == 2
    assert "not a folder evoseed train wrote" in capsys.readouterr().err


def test_cli_config_must_fit_the_costs(capsys):
    from pathlib import Path

    hopper = Path(__file__).resolve().parents[1] / "configs" / "Hopper-v5.ini"
    assert main(["bench", "scale", "-f", str(hopper)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "measure this config with --measure" in err


@pytest.mark.parametrize("normalize", [0, 1])
def test_measure_times_a_real_generation_of_a_small_run(tmp_path, normalize):
    """``bench scale --measure`` end to end on a small run: every layout's chunks and tails, the folded
    phase's first chunk (its set-up; ``normalize = 0``), the update timed after the phase (its noise sum a
    part of it), the checkpoint and the episode starts' draw; the simulator reads what it wrote. The
    measured generations' episodes are the run's own: their steps are those a longer run logs for them
    (``normalize = 1`` too, with the normalisation the run had there)."""
    import csv

    from evoseed.train import train

    ini = tmp_path / "small.ini"
    ini.write_text("[ADAPT]\nenvironment = ErDpole\nsampleSize = 6\nsameenvcond = 1\n"
                   "[POLICY]\nntrials = 3\nnttrials = 4\nmaxsteps = 40\nnhiddens = 3\narchitecture = 3\n"
                   f"normalize = {normalize}\n")
    train(str(ini), outdir=str(tmp_path / "run"), quiet=True, max_generations=2, out=lambda *a: None)
    train(str(ini), outdir=str(tmp_path / "longer"), quiet=True, max_generations=4, out=lambda *a: None)
    costs = costs_mod.measure(str(tmp_path / "run"), generations=2, layouts=((1, 1), (2, 2), (4, 2)), repeats=1)
    meta = costs["meta"]
    assert meta["generations"] == [3, 4] and meta["folds_test"] == (not normalize)
    assert meta["checkpoint_s"] > 0 and meta["conditions_s"] > 0
    assert costs["sample_steps"].shape == (2, 39) and costs["test_steps"].shape == (2, 4)
    steps = [0] + [int(r["steps"]) for r in csv.DictReader(open(tmp_path / "longer" / "S1.csv"))]
    assert (costs["sample_steps"].sum(axis=1) + costs["test_steps"].sum(axis=1)).tolist() == np.diff(steps)[2:4].tolist()
    col = {name: costs["chunks"][:, i] for i, name in enumerate(CHUNK_COLUMNS)}
    folded = col["phase"] == costs_mod.FOLDED
    assert folded.any() != bool(normalize) and (col["chunk"][folded] == 0).all()  # of the folded phase its first chunk
    tails = {name: costs["tails"][:, i] for i, name in enumerate(TAIL_COLUMNS)}
    phases = {0, 1} if normalize else {0, 1, costs_mod.FOLDED}
    assert set(tails["phase"]) == phases and len(tails["phase"]) == 2 * len(phases) * (1 + 1 + 2)
    generation, cpu, wall, noise, choose = costs["updates"][0]
    assert generation == 3 and 0 < noise < cpu < wall + 1e-3 and choose == 0.0  # choosing is tell's: in cpu
    table = CostTable(costs)
    assert simulate_generation(table, 3, 1, Network()).seconds > 0
    assert table.setup[0] >= meta["conditions_s"]
