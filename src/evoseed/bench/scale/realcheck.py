"""The simulated scheduler against the real one, on the same chunks' recorded costs (docs/scaling.md section 5).

``mpiexec -n P python -m evoseed.bench.scale.realcheck RUN_DIR [--generations G]`` evaluates the G generations
after the checkpoint of the run in RUN_DIR (as :mod:`evoseed.bench.scale.costs` does, but on P real MPI ranks,
the real shared-memory counter and the real exchange). On every rank a thin wrapper records which
chunks it took (the counter's values) and each chunk's seconds (its gap and its episodes, wall clock).
Rank 0 then feeds those very seconds, chunk by chunk, to :func:`evoseed.bench.scale.simulate.schedule_node`
and prints, per generation and phase, the chunks each rank took and its busy seconds, real and
simulated: the scheduler model is then the only difference. Nothing of the project's code changes.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from evoseed.evaluation.schedule import ChunkTaker
from evoseed.bench.scale.costs import ChunkAtATime
from evoseed.bench.scale.simulate import schedule_node


class _RecordingCounter:
    """The node's counter, with every value taken kept."""

    def __init__(self, counter):
        self.counter, self.values = counter, []

    def take(self) -> int:
        v = self.counter.take()
        self.values.append(v)
        return v

    def close(self) -> None:
        self.counter.close()


class _TimedItems(ChunkAtATime):
    def __init__(self, task):
        super().__init__(task)
        self.calls, self.mark = [], None

    def items(self, *args, **kwargs):
        w0 = time.perf_counter()
        out = self._task.items(*args, **kwargs)
        w1 = time.perf_counter()
        self.calls.append((w0 - self.mark, w1 - w0))  # (gap since the last chunk or the phase start, episodes)
        self.mark = w1
        return out


def main(argv: list[str] | None = None) -> int:
    from evoseed.config import load_config
    from evoseed.evaluation import Evaluator
    from evoseed.generation import GenerationStep
    from evoseed.io.run_folder import RunFolder
    from evoseed.parallel import get_communicator
    from evoseed.task import Task
    from evoseed.es.registry import restore_strategy

    parser = argparse.ArgumentParser(prog="mpiexec -n P python -m evoseed.bench.scale.realcheck")
    parser.add_argument("run_dir")
    parser.add_argument("--generations", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    comm = get_communicator()
    folder = RunFolder(args.run_dir)
    manifest = folder.read_manifest()
    config = load_config(folder.saved_config_path(manifest))
    task = Task(config)
    strategy = restore_strategy(config.adapt, task.initial_params(args.seed), args.seed,
                                *folder.read_checkpoint(args.seed, config, task.nparams))
    timed = _TimedItems(task)
    groups = comm.node_groups()
    node = next(k for k, g in enumerate(groups) if comm.rank in g)
    counter = _RecordingCounter(comm.work_counter())
    evaluator = Evaluator(timed, args.seed, comm, taker=ChunkTaker(counter, len(groups[node])))
    step = GenerationStep(strategy, evaluator, comm, config.adapt.checksumeach, max_steps=0)  # no phase shared
    timed.mark = time.perf_counter()
    step.samples()  # warm-up (numba caches), not reported: a phase changes no state
    rows = []
    for _ in range(args.generations):
        generation = strategy.state.generation + 1
        for phase, kind in ((0, "samples"), (1, "test")):
            timed.calls.clear()
            counter.values.clear()
            comm.barrier()
            timed.mark = time.perf_counter()
            if phase == 0:
                samples = step.samples()
                info, _ = step.update(samples)
                seconds = samples.rank_seconds
            else:
                test = step.test(info["test_candidate"])
                seconds = test.rank_seconds
            chunks = evaluator.chunks(kind, strategy.pairs)
            n = chunks.count(node)
            mine = {"rank": comm.rank, "values": list(counter.values), "calls": list(timed.calls),
                    "seconds": float(seconds[comm.rank])}
            everyone = comm.allgather_object(mine)
            base = min(v for r in everyone for v in r["values"])  # chunk 0's take: the phase's first value
            for r in everyone:
                r["ids"] = [v - base for v in r["values"] if v - base < n]
            rows.append((generation, phase, n, everyone, chunks.edges[node]))
    if comm.rank == 0:
        print(f"{comm.size} ranks, one node; per generation and phase: chunks a rank and busy ms, real / simulated "
              f"on the same chunks' seconds")
        for generation, phase, n, everyone, edges in rows:
            gap_s, eval_s = np.zeros(n), np.zeros(n)
            for r in everyone:
                for j, (gap, work) in zip(r["ids"], r["calls"]):
                    gap_s[j], eval_s[j] = gap, work
            sim = schedule_node(edges, gap_s, eval_s, comm.size)
            real_chunks = [len(r["ids"]) for r in everyone]
            real_ms = [1e3 * r["seconds"] for r in everyone]
            idle_real = (max(real_ms) - np.array(real_ms)).sum() / (comm.size * max(real_ms))
            idle_sim = (sim.seconds.max() - sim.seconds).sum() / (comm.size * sim.seconds.max())
            print(f"gen {generation} phase {phase}: chunks {real_chunks} / {sim.chunks.tolist()}, busy ms "
                  f"{[round(x, 1) for x in real_ms]} / {[round(1e3 * float(x), 1) for x in sim.seconds]}, idle share "
                  f"{100 * idle_real:.2f}% / {100 * idle_sim:.2f}%")
    evaluator.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
