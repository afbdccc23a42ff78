"""The model against what this machine measures (docs/scaling.md section 5).

- Runs: the per-generation log ``S<seed>.csv`` of ``evoseed train -f CONFIG -w 1`` and ``-w 2`` (same
  seed: the same generations bit for bit, so the measured generations of the costs file are
  generations of these runs too): time a generation and idle share, beside the simulated ones.
  The runs log wall seconds on a shared machine; the model is given in both clocks, CPU seconds
  (what a dedicated core would give) and wall seconds measured in the same session as the costs.
- The published 4-core result of the mpi4py version the project improves on: 38% less time on 4
  cores than on 1 (docs/results.md, section 7), a speedup of 1 / (1 - 0.38) = 1.61.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evoseed.errors import EvoseedError
from evoseed.bench.scale.network import Network
from evoseed.bench.scale.simulate import CostTable, simulate_generation, writes_checkpoint

#: the published mpi4py version: 38% less time on 4 cores than on 1
PUBLISHED_4_CORE_SPEEDUP = 1.0 / (1.0 - 0.38)


def read_log(run_dir: str, seed: int = 1) -> dict[str, np.ndarray]:
    path = Path(run_dir) / f"S{seed}.csv"
    if not path.is_file():
        raise EvoseedError(f"{run_dir}: no S{seed}.csv there (a folder evoseed train wrote)")
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.atleast_1d(data[name]) for name in data.dtype.names}


def against_runs(costs: dict, run_dirs: dict[int, str], seed: int = 1) -> dict:
    """Per rank count and measured generation: the run's seconds and idle share, the model's in both clocks."""
    tables = {clock: CostTable(costs, clock) for clock in ("cpu", "wall")}
    gens = tables["cpu"].generations
    rows = []
    for ranks, run_dir in sorted(run_dirs.items()):
        log = read_log(run_dir, seed)
        by_gen = {int(g): i for i, g in enumerate(log["generation"])}
        missing = [g for g in gens if g not in by_gen]
        if missing:
            raise EvoseedError(f"{run_dir}: generations {missing} not in its S{seed}.csv (run it further)")
        network = Network(cores_per_node=max(ranks, 1))
        for g in gens:
            i = by_gen[g]
            row = {"ranks": ranks, "generation": g, "run_ms": 1e3 * float(log["seconds"][i]),
                   "run_idle_share": float(log["idle_share"][i]),
                   "run_noise_ms": 1e3 * float(log["noise_s"][i]), "run_evaluate_ms": 1e3 * float(log["evaluate_s"][i]),
                   "run_update_ms": 1e3 * float(log["update_s"][i])}
            for clock, table in tables.items():
                sim = simulate_generation(table, g, ranks, network, checkpoint=writes_checkpoint(g))
                row[f"model_{clock}_ms"] = 1e3 * sim.seconds
                row[f"model_{clock}_idle_share"] = sim.idle_share
                row[f"model_{clock}_chunks_per_rank"] = [int(c) for c in sim.phases[0].chunks]
            rows.append(row)
    summary = {}
    for ranks in sorted(run_dirs):
        mine = [r for r in rows if r["ranks"] == ranks]
        run_ms = np.mean([r["run_ms"] for r in mine])
        summary[ranks] = {"run_ms": run_ms, **{f"model_{c}_ms": float(np.mean([r[f"model_{c}_ms"] for r in mine]))
                                                for c in ("cpu", "wall")},
                          "run_idle_share": float(np.mean([r["run_idle_share"] for r in mine])),
                          "model_idle_share": float(np.mean([r["model_wall_idle_share"] for r in mine]))}
        for c in ("cpu", "wall"):
            summary[ranks][f"error_{c}"] = summary[ranks][f"model_{c}_ms"] / run_ms - 1.0
    if 1 in summary and 2 in summary:
        for c in ("run", "model_cpu", "model_wall"):
            summary[f"speedup_2_{c}"] = summary[1][f"{c}_ms"] / summary[2][f"{c}_ms"]
    network = Network(cores_per_node=4)
    ones = [simulate_generation(tables["cpu"], g, 1, network, checkpoint=writes_checkpoint(g)).seconds for g in gens]
    fours = [simulate_generation(tables["cpu"], g, 4, network, checkpoint=writes_checkpoint(g)).seconds for g in gens]
    summary["speedup_4_model"] = float(np.mean(ones) / np.mean(fours))
    summary["speedup_4_published"] = PUBLISHED_4_CORE_SPEEDUP
    return {"rows": rows, "summary": summary, "generations": gens}


def print_validation(result: dict, out=print) -> None:
    out("rank gen | run ms  model ms (cpu / wall) | idle share run / model(wall) | chunks a rank (model)")
    for r in result["rows"]:
        out(f"{r['ranks']:4d} {r['generation']:3d} | {r['run_ms']:7.1f} {r['model_cpu_ms']:8.1f} {r['model_wall_ms']:7.1f} | "
            f"{100 * r['run_idle_share']:5.2f}% {100 * r['model_wall_idle_share']:5.2f}% | "
            f"{r['model_wall_chunks_per_rank']}")
    s = result["summary"]
    for ranks in (1, 2):
        if ranks in s:
            x = s[ranks]
            out(f"{ranks} rank(s): run {x['run_ms']:.1f} ms a generation; model {x['model_cpu_ms']:.1f} (cpu, "
                f"{100 * x['error_cpu']:+.0f}%), {x['model_wall_ms']:.1f} (wall, {100 * x['error_wall']:+.0f}%)")
    if "speedup_2_run" in s:
        out(f"2-rank speedup: run {s['speedup_2_run']:.2f}, model {s['speedup_2_model_cpu']:.2f} (cpu) "
            f"{s['speedup_2_model_wall']:.2f} (wall)")
    out(f"4-rank speedup: model {s['speedup_4_model']:.2f}, published mpi4py version {s['speedup_4_published']:.2f} "
        f"(38% less time)")


def main(argv: list[str] | None = None) -> int:
    """``python -m evoseed.bench.scale.validate RUN_DIR_1 RUN_DIR_2 [--costs FILE.npz] [--seed S]``: runs of
    ``evoseed train -w 1`` and ``-w 2`` (same seed, past the costs file's generations) beside the model."""
    import argparse
    import sys

    from evoseed.bench.scale import costs as costs_mod
    from evoseed.bench.scale.model import DEFAULT_COSTS

    parser = argparse.ArgumentParser(prog="python -m evoseed.bench.scale.validate")
    parser.add_argument("one_rank_run")
    parser.add_argument("two_rank_run")
    parser.add_argument("--costs", default=str(DEFAULT_COSTS))
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    try:
        costs = costs_mod.load(args.costs)
        print_validation(against_runs(costs, {1: args.one_rank_run, 2: args.two_rank_run}, args.seed))
    except EvoseedError as err:
        print(f"evoseed: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
