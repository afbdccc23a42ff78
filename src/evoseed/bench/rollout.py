"""``evoseed bench rollout``: environment steps per second of CPU time (one core; the process's own
time, so other jobs on a shared machine count less) of the compiled LSTM + ErDpole rollouts (the
scalar kernel and the lane kernel, docs/lanes.md, in one run) against the readable Python path
(environment object + policy object), all on evorobotpy's published genotypes so the episodes are
long, as late in training.
"""

from __future__ import annotations

import time

import numpy as np

from evoseed import keys
from evoseed.envs.double_pole import DoublePole
from evoseed.policies import LSTM
from evoseed.published import published_root
from evoseed.rollouts.double_pole import DoublePoleRollout
from evoseed.rollouts.lanes import DoublePoleLanes
from evoseed.rollouts.reference import double_pole_resets, run_episodes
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


def print_rollout(result: dict, kernels, out) -> None:
    for name in kernels:
        label = f"{name} kernel" + (f" ({result['lanes']} lanes)" if name == "lanes" else "")
        out(f"{label + ' (LSTM 3-10-1 + ErDpole, CPU time):':47s} {result[f'{name}_steps_per_s'] / 1e6:.2f} M steps/s "
            f"(median {result[f'{name}_steps_per_s_median'] / 1e6:.2f}) over {result['kernel_steps_timed']} steps")
    if "lanes_over_scalar" in result:
        out(f"{'lanes / scalar:':47s} {result['lanes_over_scalar']:.2f}x")
    out(f"{'python reference path:':47s} {result['python_steps_per_s'] / 1e3:.1f} k steps/s")
    out(f"{result['kernel'] + ' kernel / python:':47s} {result['speedup_vs_python']:.0f}x")
