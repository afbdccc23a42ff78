"""``evoseed bench``: figures that docs/results.md quotes, measured, never asserted in tests.

``rollout``: environment steps per second of CPU time (one core; the process's own time, so other
jobs on a shared machine count less) of the compiled LSTM + ErDpole rollouts (the scalar kernel and
the lane kernel, docs/lanes.md, in one run) against the readable Python path
(environment object + policy object), all on evorobotpy's published genotypes so the episodes are
long, as late in training.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from evoseed import keys
from evoseed.bundled import erdpole_config, hopper_v5_config
from evoseed.config import load_config
from evoseed.envs.double_pole import DoublePole
from evoseed.errors import EvoseedError
from evoseed.evaluation.evaluator import values_sent_per_generation
from evoseed.policies import LSTM
from evoseed.rollouts.double_pole import DoublePoleRollout
from evoseed.rollouts.lanes import DoublePoleLanes
from evoseed.rollouts.reference import double_pole_resets, run_episodes
from evoseed.published import published_root
from evoseed.task import episode_states


def reference_genotypes() -> np.ndarray:
    """evorobotpy's ten published double-pole genotypes."""
    return np.array([np.load(published_root() / f"bestgS{s}.npy") for s in range(1, 11)])


KERNELS = {"scalar": DoublePoleRollout, "lanes": DoublePoleLanes}


def bench_rollout(kernels=("scalar", "lanes"), episodes: int = 100, repeats: int = 5, python_seconds: float = 3.0) -> dict:
    """Steps per CPU second (best of ``repeats``, the kernels' runs interleaved) of each compiled kernel
    and of the Python path, on the ten genotypes; the training path's kernel is the lane kernel."""
    network = LSTM(3, 10, 1)
    params_kn = reference_genotypes()
    states_e6 = episode_states(0, keys.TEST, episodes=episodes)
    rollouts = {name: KERNELS[name](network) for name in kernels}
    rates = {name: [] for name in kernels}
    for rollout in rollouts.values():
        rollout.batch(params_kn[:1], states_e6[:1])  # compile (or load from cache) outside the timing
    for _ in range(repeats):
        for name, rollout in rollouts.items():
            start = time.process_time()
            _, steps_ke = rollout.batch(params_kn, states_e6)
            rates[name].append(steps_ke.sum() / (time.process_time() - start))
    env = DoublePole()
    run_episodes(env, network, params_kn[0], double_pole_resets(states_e6[:1]), 5)  # compile its compiled parts
    py_steps, start = 0, time.process_time()
    while time.process_time() - start < python_seconds:
        _, steps = run_episodes(env, network, params_kn[py_steps % 10], double_pole_resets(states_e6[:1]), 1000)
        py_steps += int(steps.sum())
    python_rate = py_steps / (time.process_time() - start)
    result = {f"{name}_steps_per_s": float(max(r)) for name, r in rates.items()}
    result.update({f"{name}_steps_per_s_median": float(np.median(r)) for name, r in rates.items()})
    fast = "lanes" if "lanes" in kernels else kernels[0]
    result.update({
        "kernel": fast,
        "kernel_steps_per_s": result[f"{fast}_steps_per_s"],
        "python_steps_per_s": python_rate,
        "speedup_vs_python": result[f"{fast}_steps_per_s"] / python_rate,
        "kernel_steps_timed": int(steps_ke.sum()),
        "episodes_per_genotype": episodes,
        "genotypes": 10,
        "lanes": DoublePoleLanes(network).lanes,
    })
    if len(kernels) == 2:
        result["lanes_over_scalar"] = result["lanes_steps_per_s"] / result["scalar_steps_per_s"]
    return result


def _print_rollout(result: dict, kernels, out) -> None:
    for name in kernels:
        label = f"{name} kernel" + (f" ({result['lanes']} lanes)" if name == "lanes" else "")
        out(f"{label + ' (LSTM 3-10-1 + ErDpole, CPU time):':47s} {result[f'{name}_steps_per_s'] / 1e6:.2f} M steps/s "
            f"(median {result[f'{name}_steps_per_s_median'] / 1e6:.2f}) over {result['kernel_steps_timed']} steps")
    if "lanes_over_scalar" in result:
        out(f"{'lanes / scalar:':47s} {result['lanes_over_scalar']:.2f}x")
    out(f"{'python reference path:':47s} {result['python_steps_per_s'] / 1e3:.1f} k steps/s")
    out(f"{result['kernel'] + ' kernel / python:':47s} {result['speedup_vs_python']:.0f}x")


def _read_log(path: Path) -> dict[str, np.ndarray]:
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
        _run_quietly(warm)  # numba caches loaded/compiled outside the timings
        by_ranks: dict[int, list[dict]] = {n: [] for n in ranks}
        for attempt in range(repeat):
            for n in ranks:
                outdir = Path(tmp) / f"w{n}-{attempt}"
                command = [sys.executable, "-m", "evoseed", "train", "-f", config, "-s", str(seed), "-d", str(outdir),
                           "--maxmsteps", str(maxmsteps), "-w", str(n), "-q"]
                start = time.perf_counter()
                _run_quietly(command)  # its own lines: the S1.csv tells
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


WIDE_CONFIG = """[ADAPT]
environment = ErDpole
maxmsteps = 1000
sampleSize = {pairs}
sameenvcond = 1
noise_mode = {mode}
[POLICY]
ntrials = 1
nttrials = 0
maxsteps = {maxsteps}
nhiddens = {hiddens}
bias = 1
architecture = 0
afunction = 2
out_type = 2
"""


def bench_large(sizes=(541, 10**4, 10**5, 10**6), ranks: int = 2, pairs: int = 50, generations: int = 8,
                maxsteps: int = 10) -> dict:
    """Time per generation of the ``shared`` and ``reduce`` noise modes for wide feed-forward policies.

    A 3-H-1 feed-forward network with bias has 5H + 1 parameters; episodes are capped at
    ``maxsteps`` steps so that the evaluation (also O(parameters) a step) does not hide the cost of
    the noise. The first generation (compilation, warm-up) is left out of the means.
    """
    import sys
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for nparams in sizes:
            hiddens = max(1, round((nparams - 1) / 5))
            for mode in ("shared", "reduce"):
                config = Path(tmp) / f"wide{hiddens}{mode}.ini"
                config.write_text(WIDE_CONFIG.format(pairs=pairs, mode=mode, maxsteps=maxsteps, hiddens=hiddens))
                outdir = Path(tmp) / f"out{hiddens}{mode}"
                command = [sys.executable, "-m", "evoseed", "train", "-f", str(config), "-d", str(outdir), "-q",
                           "-w", str(ranks), "--max-generations", str(generations + 1)]
                _run_quietly(command)
                log = _read_log(outdir / "S1.csv")
                keep = slice(1, None)
                n = 5 * hiddens + 1
                sent = 8 * values_sent_per_generation(load_config(config), n, ranks) + (8 * n if mode == "reduce" else 0)
                rows.append({"nparams": n, "mode": mode, "ranks": ranks,
                             "generation_ms": 1e3 * float(log["seconds"][keep].mean()),
                             **{f"{k}_ms": 1e3 * float(log[f"{k}_s"][keep].mean())
                                for k in ("evaluate", "wait", "comm", "noise", "update")},
                             "bytes_sent_per_generation_per_rank": float(sent)})
    return {"ranks": ranks, "pairs": pairs, "maxsteps": maxsteps, "generations": generations, "runs": rows}


def _print_large(result: dict, out) -> None:
    out(f"wide feed-forward policies, {result['ranks']} ranks, {result['pairs']} pairs, episodes <= "
        f"{result['maxsteps']} steps, mean of {result['generations']} generations")
    out("   nparams   mode    gen ms |  eval   wait   comm  noise update | bytes sent/gen/rank")
    for r in result["runs"]:
        out(f"{r['nparams']:10d} {r['mode']:>6} {r['generation_ms']:9.1f} | {r['evaluate_ms']:6.1f} {r['wait_ms']:6.1f} "
            f"{r['comm_ms']:6.1f} {r['noise_ms']:6.1f} {r['update_ms']:6.1f} | {r['bytes_sent_per_generation_per_rank']:12.0f}")


def _run_quietly(command: list[str]) -> None:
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
    log = _read_log(outdir / f"S{seed}.csv")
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
        "broadcast_design_bytes_per_generation_per_worker": 8 * task.nparams + 8 * (2 * cfg.adapt.pairs) / n,
        "_stats": (outdir / f"statS{seed}.npy").read_bytes(),
    }


def _print_train(result: dict, out) -> None:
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


def run_bench(what: str, as_json: bool = False, out=print, config: str | None = None, ranks=(1, 2, 4, 8),
              maxmsteps: float = 20.0, repeat: int = 1, kernels=("scalar", "lanes")) -> dict:
    if what == "large":
        result = bench_large(ranks=max(ranks) if ranks != (1, 2, 4, 8) else 2)
        _print_large(result, out)
    elif what == "train":
        result = bench_train(config or str(erdpole_config()),
                             ranks=ranks, maxmsteps=maxmsteps, repeat=repeat)
        _print_train(result, out)
    elif what == "env":
        from evoseed.bench_env import bench_env, print_env

        result = bench_env(config or str(hopper_v5_config()))
        print_env(result, out)
    elif what == "rollout":
        result = bench_rollout(kernels)
        _print_rollout(result, kernels, out)
    else:  # argparse restricts the choices
        raise ValueError(what)
    if as_json:
        out(json.dumps(result))
    return result
