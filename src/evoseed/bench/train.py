"""``evoseed bench train``: whole ``evoseed train`` runs at several rank counts, their wall time,
speedup, per-generation time split and bytes sent (docs/results.md)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from evoseed.config import load_config
from evoseed.errors import EvoseedError
from evoseed.evaluation.plan import values_sent_per_generation


def read_log(path: Path) -> dict[str, np.ndarray]:
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.atleast_1d(data[name]) for name in data.dtype.names}


def bench_train(config: str, ranks=(1, 2, 4, 8), maxmsteps: float = 20.0, seed: int = 1, cores: int | None = None,
                repeat: int = 1) -> dict:
    """Whole ``evoseed train`` runs at several rank counts, one after the other, in this session.

    For each: wall time, speedup and efficiency against 1 rank, per-generation time split on rank 0
    (evaluation, waiting for the slowest rank, communication, noise, update), idle share of the
    early, middle and late thirds of the run, and bytes sent per generation per rank, next to what
    a design that broadcasts the parameter vector every generation would send. Rank counts above
    the core count are oversubscribed: reported, not judged. With ``repeat`` > 1 the rank counts
    are run in turn that many times (1, 2, ..., 1, 2, ...) and the run with the median wall time
    of each count is reported, so that a burst of load from a neighbour on a shared machine does
    not decide a ratio.
    """
    import os
    import sys
    import tempfile

    from evoseed.task import Task

    cfg = load_config(config)
    task = Task(cfg)

    def sent_per_rank(n: int) -> float:
        return values_sent_per_generation(cfg, task.nparams, n)

    cores = cores or os.cpu_count() or 1
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        warm = [sys.executable, "-m", "evoseed", "train", "-f", config, "-d", f"{tmp}/warm", "--maxmsteps", "0.01", "-q"]
        run_quietly(warm)  # numba caches loaded/compiled outside the timings
        by_ranks: dict[int, list[dict]] = {n: [] for n in ranks}
        for attempt in range(repeat):
            for n in ranks:
                outdir = Path(tmp) / f"w{n}-{attempt}"
                command = [sys.executable, "-m", "evoseed", "train", "-f", config, "-s", str(seed), "-d", str(outdir),
                           "--maxmsteps", str(maxmsteps), "-w", str(n), "-q"]
                start = time.perf_counter()
                run_quietly(command)  # its own lines: the S1.csv tells
                wall = time.perf_counter() - start
                by_ranks[n].append(_train_row(outdir, seed, n, wall, cores, cfg, task, sent_per_rank(n)))
        for n in ranks:
            runs = sorted(by_ranks[n], key=lambda r: r["wall_s"])
            row = runs[len(runs) // 2]
            row["wall_s_all"] = [r["wall_s"] for r in by_ranks[n]]
            rows.append(row)
    base = rows[0]["wall_s"] if rows and rows[0]["ranks"] == 1 else None
    identical = all(r["_stats"] == rows[0]["_stats"] for r in rows)
    for r in rows:
        r.pop("_stats")
        if base is not None:
            r["speedup"] = base / r["wall_s"]
            r["efficiency"] = base / r["wall_s"] / min(r["ranks"], cores) if r["ranks"] <= cores else None
    return {"config": config, "maxmsteps": maxmsteps, "cores": cores, "repeat": repeat, "runs": rows,
            "identical_stats": identical}


def run_quietly(command: list[str]) -> None:
    """Run an ``evoseed train`` of a benchmark, its output discarded; a failure is one line (the run's
    own error line is above it)."""
    import subprocess

    code = subprocess.run(command, stdout=subprocess.DEVNULL).returncode
    if code:
        raise EvoseedError(f"bench: the run {' '.join(command[2:])} failed (exit status {code})",
                           exit_code=code if 0 < code < 256 else 1)


def _idle_share(log: dict[str, np.ndarray], generations: np.ndarray) -> float | None:
    """The idle share of these generations, weighed by their seconds; None for none (a run of 1 or 2)."""
    if generations.size == 0:
        return None
    return float(np.average(log["idle_share"][generations], weights=log["seconds"][generations]))


def _train_row(outdir: Path, seed: int, n: int, wall: float, cores: int, cfg, task, sent_values: float) -> dict:
    log = read_log(outdir / f"S{seed}.csv")
    gens = len(log["generation"])
    thirds = np.array_split(np.arange(gens), 3)
    return {
        "ranks": n, "oversubscribed": n > cores, "wall_s": wall, "generations": gens,
        "steps": int(log["steps"][-1]),
        "per_generation_ms": {k: 1e3 * float(log[f"{k}_s"].mean()) for k in ("evaluate", "wait", "comm", "noise", "update")},
        "generation_ms": 1e3 * float(log["seconds"].mean()),
        "idle_share_thirds": [_idle_share(log, t) for t in thirds],
        "idle_share": float(np.average(log["idle_share"], weights=log["seconds"])),
        "bytes_sent_per_generation_per_rank": 8 * sent_values,
        "broadcast_design_bytes_per_generation_per_worker": 8 * task.nparams + 8 * (2 * cfg.adapt.sample_size) / n,
        "_stats": (outdir / f"statS{seed}.npy").read_bytes(),
    }


def print_train(result: dict, out) -> None:
    out(f"evoseed train {result['config']} to {result['maxmsteps']} M steps, {result['cores']} cores, "
        f"median of {result['repeat']} run(s) a rank count; "
        f"statS identical for all rank counts: {result['identical_stats']}")
    out("ranks  wall s  speedup  effic.  gen ms | eval   wait   comm  noise update (ms/gen) | idle early/mid/late  "
        "| bytes/gen/rank  (broadcast design)")
    for r in result["runs"]:
        t = r["per_generation_ms"]
        eff = "   -  " if r.get("efficiency") is None else f"{r['efficiency']:6.3f}"
        note = " (oversubscribed)" if r["oversubscribed"] else ""
        idle = "/".join("  -  " if x is None else f"{100 * x:4.1f}%" for x in r["idle_share_thirds"])
        out(f"{r['ranks']:5d} {r['wall_s']:7.1f} {r.get('speedup', float('nan')):8.3f} {eff} {r['generation_ms']:7.1f} | "
            f"{t['evaluate']:6.1f} {t['wait']:6.1f} {t['comm']:6.2f} {t['noise']:6.2f} {t['update']:6.2f}        | "
            f"{idle}  | {r['bytes_sent_per_generation_per_rank']:10.0f}  ({r['broadcast_design_bytes_per_generation_per_worker']:.0f}){note}")
