"""``evoseed bench``: figures that README.md quotes, measured, never asserted in tests.

``rollout``: environment steps per second on one core, the LSTM + ErDpole kernel against the plain
Python path (environment object + policy object), both on evorobotpy's published genotypes so the
episodes are long, as late in training.
"""

from __future__ import annotations

import json
import time
from importlib import resources
from pathlib import Path

import numpy as np

from evoseed.envs.double_pole import DoublePole
from evoseed.es import noise
from evoseed.kernel import DoublePoleKernel
from evoseed.policies import LSTM
from evoseed.rollout import run_double_pole_episodes
from evoseed.task import episode_states


def reference_dir() -> Path:
    """The bundled copy of evorobotpy's published double-pole results."""
    return Path(str(resources.files("evoseed") / "data" / "evorobotpy"))


def reference_genotypes() -> np.ndarray:
    return np.array([np.load(reference_dir() / f"bestgS{s}.npy") for s in range(1, 11)])


def bench_rollout(episodes: int = 100, repeats: int = 5, python_seconds: float = 3.0) -> dict:
    """Kernel and Python-path steps per second (best of ``repeats``) on the ten genotypes."""
    network = LSTM(3, 10, 1)
    kernel = DoublePoleKernel(network)
    params_kn = reference_genotypes()
    states_e6 = episode_states(0, noise.TEST, episodes=episodes)
    kernel.batch(params_kn[:1], states_e6[:1])  # compile (or load from cache) outside the timing
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        _, steps_ke = kernel.batch(params_kn, states_e6)
        rates.append(steps_ke.sum() / (time.perf_counter() - start))
    env = DoublePole()
    py_steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < python_seconds:
        _, steps = run_double_pole_episodes(env, network, params_kn[py_steps % 10], states_e6[:1], 1000)
        py_steps += int(steps.sum())
    python_rate = py_steps / (time.perf_counter() - start)
    kernel_rate = float(max(rates))
    return {
        "kernel_steps_per_s": kernel_rate,
        "kernel_steps_per_s_median": float(np.median(rates)),
        "python_steps_per_s": python_rate,
        "speedup_vs_python": kernel_rate / python_rate,
        "kernel_steps_timed": int(steps_ke.sum()),
        "episodes_per_genotype": episodes,
        "genotypes": 10,
    }


def run_bench(what: str, as_json: bool = False, out=print) -> dict:
    if what == "rollout":
        result = bench_rollout()
        out(f"kernel (LSTM 3-10-1 + ErDpole, one core): {result['kernel_steps_per_s'] / 1e6:.2f} M steps/s "
            f"(median {result['kernel_steps_per_s_median'] / 1e6:.2f}) over {result['kernel_steps_timed']} steps")
        out(f"python reference path:                   {result['python_steps_per_s'] / 1e3:.1f} k steps/s")
        out(f"kernel / python:                         {result['speedup_vs_python']:.0f}x")
    else:  # argparse restricts the choices
        raise ValueError(what)
    if as_json:
        out(json.dumps(result))
    return result
