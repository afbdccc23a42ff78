"""The task a config describes: which environment, which network, how episodes start.

``[ADAPT] environment`` names the task; ``ErDpole`` (and the classic variants) run on the
compiled kernel. Initial states of episodes are pure functions of integer keys
(:mod:`evoseed.es.noise`), so that any rank can rebuild them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evoseed.config import Config, ConfigError
from evoseed.envs import physics
from evoseed.envs.physics import CLASSIC, ERDPOLE, PoleConstants
from evoseed.es import noise
from evoseed.kernel import DoublePoleKernel
from evoseed.policies import Network, policy_from_config


@dataclass(frozen=True)
class DoublePoleVariant:
    constants: PoleConstants
    velocities: bool


#: Double-pole tasks by ``[ADAPT] environment`` name.
DOUBLE_POLE_TASKS = {
    "ErDpole": DoublePoleVariant(ERDPOLE, velocities=False),
    "DpoleClassic": DoublePoleVariant(CLASSIC, velocities=False),
    "DpoleClassicVel": DoublePoleVariant(CLASSIC, velocities=True),
}


class Task:
    """A config's environment + network: evaluates genotypes on given episodes."""

    def __init__(self, config: Config):
        name = config.adapt.environment
        if name not in DOUBLE_POLE_TASKS:
            raise ConfigError(f"{config.path}: [ADAPT] environment = {name!r}: unknown environment "
                              f"(known: {', '.join(DOUBLE_POLE_TASKS)})")
        variant = DOUBLE_POLE_TASKS[name]
        self.config = config
        self.name = name
        self.ninputs = 6 if variant.velocities else 3
        self.network: Network = policy_from_config(config.policy, self.ninputs, 1)
        self.nparams = self.network.nparams
        self.max_steps = config.policy.maxsteps
        self.kernel = DoublePoleKernel(self.network, variant.constants, variant.velocities, self.max_steps)
        self.variant = variant

    def episodes(self, params_n: np.ndarray, states_e6: np.ndarray):
        """Per-episode (returns, steps) of one genotype."""
        return self.kernel.episodes(params_n, states_e6)

    def batch(self, params_kn: np.ndarray, states):
        """Per-episode (returns, steps) of K genotypes, shapes (K, E)."""
        return self.kernel.batch(params_kn, states)

    def items(self, params_kn: np.ndarray, states_s6: np.ndarray, item_genotype, item_state):
        """Per-item (returns, steps): one episode of genotype row g from state row s per item."""
        return self.kernel.items(params_kn, states_s6, item_genotype, item_state)

    def initial_params(self, seed: int) -> np.ndarray:
        """The initial centroid: evorobotpy's Xavier initialisation, keyed by the run seed."""
        return self.network.xavier_init(noise.keyed_rng(seed, noise.INIT))


def episode_states(seed: int, stream: int, *keys: int, episodes: int) -> np.ndarray:
    """(episodes, 6) initial states drawn from the generator keyed by (seed, stream, *keys)."""
    return physics.sample_initial_states(noise.keyed_rng(seed, stream, *keys), episodes)
