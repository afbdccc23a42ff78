"""``evoseed bench scale``: predicted time a generation and efficiency for 1 to 1024 ranks, and what limits each.

Efficiency at P ranks is T(1) / (P T(P)), T the simulated time of a generation
(:mod:`evoseed.bench.scale.simulate`) averaged over the measured generations. The rank-seconds a
generation loses, P T(P) - T(1), are split into named terms; the largest one is the limit:

- ``lanes part-empty``: the episodes cost more at P ranks than on one rank's lanes, which run full
  but for the phase's last episodes (the lane kernel, docs/lanes.md, runs up to 64 episodes side by
  side; a rank's lanes run on from chunk to chunk and empty once, at the phase's end: the fewer
  episodes a rank has, the more of them run in part-empty lanes);
- ``candidate building``: the gaps before the chunks (more chunks: more pairs built twice, a
  one-episode chunk builds its whole pair) and each phase's set-up, which every rank does;
- ``tail of the last chunks``: ranks waiting for the slowest of their phase;
- ``fewer episodes than ranks``: ranks that got no episode at all in a phase (the generalisation
  test has 500 episodes);
- ``update noise``: the update on every rank (shared noise mode: every rank regenerates all pairs), and
  the rest that does not divide (choosing what to test, the checksum; rank 0's checkpoint, every 10
  generations at the start of a phase, costs its own seconds and what the schedule loses to it);
- ``allgather``: the phases' collectives (:mod:`evoseed.bench.scale.network`);
- ``placing returns``: after the chunks, every rank decodes every report and places every return.
"""

from __future__ import annotations

import json

import numpy as np

from evoseed.bench.bundled import scale_costs
from evoseed.errors import EvoseedError
from evoseed.bench.scale import costs as costs_mod
from evoseed.bench.scale.network import Network
from evoseed.bench.scale.simulate import CHECKPOINT_EACH, CostTable, GenerationResult, WhatIf, folds_test, simulate_generation

RANKS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024)
#: the committed measurement of configs/ErDpole.ini, bundled (docs/scaling.md says how it was made)
DEFAULT_COSTS = scale_costs()


def losses(result: GenerationResult, one: GenerationResult) -> dict[str, float]:
    """Rank-seconds lost at P ranks against one rank, by term (they add up to P T(P) - T(1))."""
    P = result.ranks
    eval_p = sum(p.evaluating for p in result.phases)
    eval_1 = sum(p.evaluating for p in one.phases)
    build_p = sum(p.building + P * p.setup for p in result.phases)
    build_1 = sum(p.building + p.setup for p in one.phases)
    idle_none = idle_tail = 0.0
    for p in result.phases:
        waiting = p.rank_seconds.max() - p.rank_seconds
        none = p.chunks == 0
        idle_none += float(waiting[none].sum())
        idle_tail += float(waiting[~none].sum())
    busy_p = sum(p.rank_seconds.sum() for p in result.phases)
    busy_1 = sum(p.rank_seconds.sum() for p in one.phases)
    checkpoint = result.late - one.late  # rank 0's checkpoint, in its busy seconds
    takes = busy_p - busy_1 - (eval_p - eval_1) - (build_p - build_1) - checkpoint  # the counter's takes
    return {
        "lanes part-empty": eval_p - eval_1,
        "candidate building": build_p - build_1 + takes,
        "tail of the last chunks": idle_tail,
        "fewer episodes than ranks": idle_none,
        "update noise": P * (result.update + result.other) - (one.update + one.other) + checkpoint,
        "allgather": P * sum(p.gather for p in result.phases),
        "placing returns": P * sum(p.tail for p in result.phases) - sum(p.tail for p in one.phases),
    }


def predict(costs: dict, ranks=RANKS, cores_per_node=(64, 32), clock: str = "cpu", what: WhatIf = WhatIf(),
            table: CostTable | None = None, checkpoint_each: int = CHECKPOINT_EACH) -> dict:
    """The table: per (cores per node, ranks), the mean over the measured generations of the time a
    generation, speedup, efficiency, idle share, each loss term and the limiting one; each generation
    weighed as one of ``checkpoint_each`` of which one holds rank 0's checkpoint."""
    table = table or CostTable(costs, clock)
    share = 1.0 / checkpoint_each
    # (generation, whether rank 0 writes a checkpoint in it) and its weight in the mean
    variants = [((g, c), (share if c else 1.0 - share) / len(table.generations))
                for g in table.generations for c in (False, True)]

    def mean(value) -> float:
        return float(sum(w * value(v) for v, w in variants))

    rows = []
    for per_node in cores_per_node:
        network = Network(cores_per_node=per_node)
        ones = {v: simulate_generation(table, v[0], 1, network, what, checkpoint=v[1]) for v, _ in variants}
        for P in ranks:
            if P <= per_node and per_node != cores_per_node[0]:
                continue  # within one node the node size does not matter: listed once
            results = {v: simulate_generation(table, v[0], P, network, what, checkpoint=v[1]) for v, _ in variants}
            t1 = mean(lambda v: ones[v].seconds)
            tp = mean(lambda v: results[v].seconds)
            terms = {v: losses(results[v], ones[v]) for v, _ in variants}
            lost = {k: mean(lambda v: terms[v][k]) for k in terms[variants[0][0]]}
            limit = max(lost, key=lost.get) if P > 1 else "-"
            rows.append({
                "ranks": P, "cores_per_node": min(P, per_node), "nodes": -(-P // per_node),
                "generation_ms": 1e3 * tp, "speedup": t1 / tp, "efficiency": t1 / (P * tp),
                "idle_share": mean(lambda v: results[v].idle_share),
                "episodes_per_rank": costs_mod.sample_items(costs["meta"]) / P,
                "chunks_max_per_rank": int(max(r.phases[0].chunks.max() for r in results.values())),
                "measured_chunk_share": mean(lambda v: results[v].phases[0].measured_share),
                "lost_ms": {k: 1e3 * v / P for k, v in lost.items()},  # per rank: adds to T(P) - T(1)/P
                "limit": limit,
            })
    return {"config": costs["meta"]["config"], "clock": clock, "generations": table.generations,
            "network": Network().describe(), "rows": rows, "meta": costs["meta"]}


#: the code as it was and as it is, then a change to it the model tries (a config whose test runs with the next
#: samples, ``normalize = 0``)
WHAT_IFS = (
    ("each chunk alone, lanes drained, test apart", WhatIf(streaming=False, fitted_only=True, fold_test=False)),
    ("lanes run on across chunks, test apart", WhatIf(fold_test=False)),
    ("+ test with the next samples: the code as it is", WhatIf(fold_test=True)),
    ("+ chunks of at least 16 episodes", WhatIf(fold_test=True, min_chunk=16)),
    ("the schedule alone: no fixed cost", WhatIf(fold_test=True, schedule_only=True)),
    ("  and a lane loop with no cost of its own", WhatIf(fold_test=True, schedule_only=True, iteration_s=0.0)),
)
#: the same for a config whose test is a phase of its own (``normalize = 1``: the next samples need its statistics)
WHAT_IFS_TEST_APART = (
    ("each chunk alone, lanes drained", WhatIf(streaming=False, fitted_only=True)),
    ("lanes run on across chunks: the code as it is", WhatIf()),
    ("+ chunks of at least 16 episodes", WhatIf(min_chunk=16)),
    ("the schedule alone: no fixed cost", WhatIf(schedule_only=True)),
    ("  and a lane loop with no cost of its own", WhatIf(schedule_only=True, iteration_s=0.0)),
)
WHAT_IF_RANKS = (4, 16, 64, 256, 1024)


def what_ifs(costs: dict, clock: str = "cpu") -> list[dict]:
    """Efficiency at :data:`WHAT_IF_RANKS` (nodes of 64) under each of :data:`WHAT_IFS` (or
    :data:`WHAT_IFS_TEST_APART`, as the measured config runs its test); the lane loop's what-if only for lane
    kernels."""
    table = CostTable(costs, clock)
    rows = []
    for name, what in WHAT_IFS if folds_test(costs["meta"]) else WHAT_IFS_TEST_APART:
        if what.iteration_s is not None and int(costs["meta"]["lanes"]) <= 1:
            continue  # a rollout of one lane (Gymnasium's) has no lane loop: its fit splits a step's cost arbitrarily
        result = predict(costs, ranks=(1,) + WHAT_IF_RANKS, cores_per_node=(64,), clock=clock, what=what, table=table)
        rows.append({"what": name, "efficiency": {r["ranks"]: r["efficiency"] for r in result["rows"] if r["ranks"] > 1},
                     "limit": {r["ranks"]: r["limit"] for r in result["rows"] if r["ranks"] > 1}})
    return rows


def print_what_ifs(rows: list[dict], out=print) -> None:
    out("what if (nodes of 64)                           " + " ".join(f"{p:>6d}" for p in WHAT_IF_RANKS)
        + "  limit at 64 / 1024")
    for r in rows:
        out(f"{r['what']:47s} " + " ".join(f"{r['efficiency'][p]:6.3f}" for p in WHAT_IF_RANKS)
            + f"  {r['limit'][64]} / {r['limit'][1024]}")


def print_table(result: dict, out=print) -> None:
    meta = result["meta"]
    out(f"evoseed bench scale: {meta['environment']} ({meta['nparams']} parameters, {meta['pairs']} pairs x "
        f"{meta['ntrials']} episodes + centroid, {meta['nttrials']} test episodes), generations "
        f"{result['generations']} of the run in {meta['run_dir']}, {result['clock']} seconds measured "
        f"{meta['measured_at']}")
    out(" ranks nodes  gen ms  speedup  effic.  idle  ep/rank | lost ms a rank: lanes build  tail  none update gather "
        "place | limit")
    for r in result["rows"]:
        lost = r["lost_ms"]
        cells = " ".join(f"{lost[k]:5.2f}" for k in ("lanes part-empty", "candidate building",
                                                       "tail of the last chunks", "fewer episodes than ranks",
                                                       "update noise", "allgather", "placing returns"))
        nodes = f"{r['nodes']}x{r['cores_per_node']}"
        out(f"{r['ranks']:6d} {nodes:>6} {r['generation_ms']:7.2f} {r['speedup']:8.2f} {r['efficiency']:7.3f} "
            f"{100 * r['idle_share']:4.1f}% {r['episodes_per_rank']:7.1f} | {cells} | {r['limit']}")


def run_scale(config: str | None = None, costs_path: str | None = None, as_json: bool = False, out=print,
              measure_dir: str | None = None, clock: str = "cpu") -> dict:
    """``evoseed bench scale``: the table from a costs file (default: the committed one), or from a new
    measurement of the run in ``measure_dir`` (then written to ``costs_path`` if given)."""
    if measure_dir is not None:
        costs = costs_mod.measure(measure_dir, config_path=config, out=out)
        if costs_path:
            costs_mod.save(costs, costs_path)
            costs = costs_mod.load(costs_path)
    else:
        costs = costs_mod.load(str(costs_path or DEFAULT_COSTS))
        if config is not None:
            from evoseed.config import load_config

            cfg = load_config(config)
            want = (cfg.adapt.sample_size, cfg.policy.ntrials, cfg.policy.nttrials)
            have = (costs["meta"]["pairs"], costs["meta"]["ntrials"], costs["meta"]["nttrials"])
            if want != have:
                raise EvoseedError(f"-f {config}: (pairs, ntrials, nttrials) = {want}, but the costs file was "
                                   f"measured with {have}; measure this config with --measure RUN_DIR")
    result = predict(costs, clock=clock)
    print_table(result, out)
    result["what_if"] = what_ifs(costs, clock)
    out("")
    print_what_ifs(result["what_if"], out)
    if as_json:
        out(json.dumps({k: v for k, v in result.items()}, default=float))
    return result
