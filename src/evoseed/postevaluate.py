"""``evoseed test``: post-evaluate a saved genotype on fresh episodes (evorobotpy's ``-t``)."""

from __future__ import annotations

import json
import math
import time

from evoseed.config import load_config
from evoseed.errors import EvoseedError
from evoseed import keys
from evoseed.io.files import load_genotype
from evoseed.task import Task, print_notices


def check_test_episodes(episodes: int, seed: int, error=EvoseedError) -> None:
    """``--episodes`` and ``--seed`` of the commands that replay test episodes (``test``, ``render``)."""
    if episodes < 1:
        raise error(f"--episodes {episodes}: expected at least 1 episode")
    if seed < 0:
        raise error(f"--seed {seed}: expected a non-negative integer")


def test_genotype(config_path: str, genotype_path: str, episodes: int | None = None, seed: int = 1,
                  as_json: bool = False, out=print) -> dict:
    """Mean return and its standard error of a genotype over ``episodes`` fresh episodes.

    The initial states come from the generator keyed by (seed, TEST): the same seed gives the
    same episodes, whatever the genotype, so two genotypes can be compared on equal terms.
    """
    config = load_config(config_path)
    task = Task(config)
    print_notices(task)
    genotype = task.use_genotype(load_genotype(genotype_path, task.genotype_size, task.genotype_needs()))
    if episodes is None:
        episodes = config.policy.nttrials or config.policy.ntrials
    check_test_episodes(episodes, seed)
    states = task.episode_conditions(seed, keys.TEST, episodes=episodes)
    start = time.perf_counter()
    returns, steps = task.episodes(genotype, states)
    seconds = time.perf_counter() - start
    std = float(returns.std(ddof=1)) if episodes > 1 else 0.0
    result = {
        "genotype": str(genotype_path), "config": str(config_path), "environment": task.name,
        "episodes": episodes, "seed": seed, "mean": float(returns.mean()), "std": std,
        "se": std / math.sqrt(episodes), "min": float(returns.min()), "max": float(returns.max()),
        "steps": int(steps.sum()), "seconds": round(seconds, 3),
    }
    out(f"{genotype_path}: mean return {result['mean']:.2f} +- {result['se']:.2f} (standard error) "
        f"over {episodes} episodes, std {std:.2f}, range {result['min']:.0f}..{result['max']:.0f}, "
        f"{result['steps']} steps")
    if as_json:
        out(json.dumps(result))
    return result
