"""The plain Python rollout: an environment object and a policy object, step by step.

This is the readable reference path (and the path for tasks the compiled kernel does not know).
It follows evorobotpy's ``policy.py`` rollout: reset the network each episode, sum the rewards,
count every step taken including the failing one.
"""

from __future__ import annotations

import numpy as np


def run_episode(env, network, max_steps: int, reset_kwargs: dict) -> tuple[float, int]:
    """One episode of ``network`` (parameters already set) in ``env``; returns (return, steps)."""
    obs, _ = env.reset(**reset_kwargs)
    network.reset()
    total, steps = 0.0, 0
    while steps < max_steps:
        action = network.act(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        steps += 1
        if terminated or truncated:
            break
    return total, steps


def run_double_pole_episodes(env, network, params, initial_states_e6, max_steps: int):
    """Per-episode returns and steps of one genotype on the double pole from given states."""
    network.set_params(params)
    results = [run_episode(env, network, max_steps, {"options": {"state": s}}) for s in initial_states_e6]
    returns = np.array([r for r, _ in results], dtype=np.float64)
    steps = np.array([n for _, n in results], dtype=np.int64)
    return returns, steps
