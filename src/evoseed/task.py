"""The task a config describes: which environment, which network, how episodes start.

``[ADAPT] environment`` names the task:

- ``ErDpole`` (and the classic variants, :data:`DOUBLE_POLE_TASKS`) run on the compiled kernel;
  an episode starts from an initial *state* (6,);
- any other name is a Gymnasium id (``CartPole-v1``, ``Pendulum-v1``, ``evoseed/ErDpole-v0``,
  ``module:Id`` to import a module that registers it) with a Box observation and Box or Discrete
  actions (:mod:`evoseed.envs.gym_adapter`); an episode starts from ``env.reset(seed=...)``.

``Task(config)`` returns the right kind (:class:`DoublePoleTask` or :class:`GymTask`); both take
their episodes' *conditions* (an array whose first axis is the episode: (E, 6) states or (E,)
reset seeds) from :meth:`Task.episode_conditions`, a pure function of integer keys
(:mod:`evoseed.es.noise`), so that any rank can rebuild them.
"""

from __future__ import annotations

import difflib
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
    """A config's environment + network: evaluates genotypes on given episodes.

    ``Task(config)`` builds a :class:`DoublePoleTask` for the double-pole names, else a
    :class:`GymTask`. Every task has ``name``, ``config``, ``network``, ``nparams``,
    ``ninputs``, ``max_steps`` and the methods below; an episode's *condition* is one row of
    the array :meth:`episode_conditions` returns.
    """

    name: str
    config: Config
    network: Network
    nparams: int
    ninputs: int
    max_steps: int

    def __new__(cls, config: Config | None = None):
        if cls is Task and config is not None:
            cls = DoublePoleTask if config.adapt.environment in DOUBLE_POLE_TASKS else GymTask
        return super().__new__(cls)

    def episode_conditions(self, seed: int, stream: int, *keys: int, episodes: int) -> np.ndarray:
        """The conditions of ``episodes`` episodes, drawn from the generator keyed by (seed, stream, *keys)."""
        raise NotImplementedError

    def items(self, params_kn: np.ndarray, conditions: np.ndarray, item_genotype, item_condition):
        """Per-item (returns (M,), steps (M,) int64): item i is one episode of genotype row
        ``item_genotype[i]`` under condition row ``item_condition[i]``."""
        raise NotImplementedError

    def episodes(self, params_n: np.ndarray, conditions_e: np.ndarray):
        """Per-episode (returns, steps) of one genotype."""
        conditions_e = np.asarray(conditions_e)
        E = conditions_e.shape[0]
        return self.items(np.asarray(params_n, dtype=np.float64)[None, :], conditions_e,
                          np.zeros(E, dtype=np.int64), np.arange(E))

    def batch(self, params_kn: np.ndarray, conditions):
        """Per-episode (returns, steps) of K genotypes, shapes (K, E); ``conditions`` holds E
        conditions (every genotype meets them) or K x E."""
        params_kn = np.asarray(params_kn, dtype=np.float64)
        K = params_kn.shape[0]
        conditions = np.asarray(conditions)
        row = self.condition_ndim
        if conditions.ndim == row + 1:
            conditions = np.broadcast_to(conditions, (K,) + conditions.shape)
        assert conditions.ndim == row + 2 and conditions.shape[0] == K, conditions.shape
        E = conditions.shape[1]
        flat = conditions.reshape((K * E,) + conditions.shape[2:])
        returns, steps = self.items(params_kn, flat, np.repeat(np.arange(K), E), np.arange(K * E))
        return returns.reshape(K, E), steps.reshape(K, E)

    def initial_params(self, seed: int) -> np.ndarray:
        """The initial centroid: evorobotpy's Xavier initialisation, keyed by the run seed."""
        return self.network.xavier_init(noise.keyed_rng(seed, noise.INIT))

    #: dimensions of one episode's condition (0: a scalar seed, 1: a state vector)
    condition_ndim = 0


class DoublePoleTask(Task):
    """The double pole on the compiled kernel; an episode's condition is its initial state (6,)."""

    condition_ndim = 1

    def __init__(self, config: Config):
        name = config.adapt.environment
        if name not in DOUBLE_POLE_TASKS:
            raise ConfigError(f"{config.path}: [ADAPT] environment = {name!r}: not a double-pole task "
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

    def episode_conditions(self, seed: int, stream: int, *keys: int, episodes: int) -> np.ndarray:
        """(episodes, 6) initial states (:func:`episode_states`)."""
        return episode_states(seed, stream, *keys, episodes=episodes)

    def episodes(self, params_n: np.ndarray, states_e6: np.ndarray):
        """Per-episode (returns, steps) of one genotype."""
        return self.kernel.episodes(params_n, states_e6)

    def batch(self, params_kn: np.ndarray, states):
        """Per-episode (returns, steps) of K genotypes, shapes (K, E)."""
        return self.kernel.batch(params_kn, states)

    def items(self, params_kn: np.ndarray, states_s6: np.ndarray, item_genotype, item_state):
        """Per-item (returns, steps): one episode of genotype row g from state row s per item."""
        return self.kernel.items(params_kn, states_s6, item_genotype, item_state)


class GymTask(Task):
    """A Gymnasium env (one instance) driven by the compiled network; an episode's condition is
    its reset seed (a uint32). See :mod:`evoseed.envs.gym_adapter` for the actions."""

    condition_ndim = 0

    def __init__(self, config: Config):
        from evoseed.envs import gym_adapter

        name = config.adapt.environment
        where = f"{config.path}: [ADAPT] environment = {name!r}"
        try:
            gym_adapter.find_spec(name)
        except Exception as err:  # noqa: BLE001 - gymnasium raises several kinds for unknown ids
            raise ConfigError(f"{where}: {_unknown_environment(name, err)}") from None
        self.config = config
        self.name = name
        self.max_steps = config.policy.maxsteps
        try:
            env = gym_adapter.make_env(name, self.max_steps)
        except Exception as err:  # noqa: BLE001 - missing dependencies, bad kwargs, ...
            raise ConfigError(f"{where}: Gymnasium cannot make it: {type(err).__name__}: "
                              f"{_one_line(err)}") from None
        try:
            actions = gym_adapter.ActionMap(env.observation_space, env.action_space, config.policy.out_type)
        except gym_adapter.UnsupportedSpace as err:
            env.close()
            raise ConfigError(f"{where}: {err}") from None
        self.env = env
        self.actions = actions
        self.ninputs = actions.ninputs
        self.noutputs = actions.noutputs
        self.network: Network = policy_from_config(config.policy, self.ninputs, self.noutputs)
        self.nparams = self.network.nparams
        self.rollout = gym_adapter.GymRollout(env, self.network, actions, self.max_steps)

    def episode_conditions(self, seed: int, stream: int, *keys: int, episodes: int) -> np.ndarray:
        """(episodes,) uint32 reset seeds drawn from the generator keyed by (seed, stream, *keys)."""
        return episode_seeds(seed, stream, *keys, episodes=episodes)

    def items(self, params_kn: np.ndarray, seeds: np.ndarray, item_genotype, item_seed):
        """Per-item (returns, steps): one episode of genotype row g from reset seed row s per item."""
        return self.rollout.items(params_kn, seeds, item_genotype, item_seed)

    def close(self) -> None:
        self.env.close()


def make_task(config: Config) -> Task:
    """The task of a config (the same as ``Task(config)``)."""
    return Task(config)


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())[:300]


def _unknown_environment(name: str, err: BaseException) -> str:
    import gymnasium as gym

    known = list(DOUBLE_POLE_TASKS) + list(gym.registry)
    close = difflib.get_close_matches(name, known, n=1)
    hint = f"; did you mean {close[0]}?" if close else ""
    if isinstance(err, ImportError):
        hint += f"; importing its module failed: {_one_line(err)}"
    return (f"unknown environment (double pole: {', '.join(DOUBLE_POLE_TASKS)}; or any Gymnasium id with "
            f"Box observations and Box or Discrete actions, e.g. CartPole-v1, Pendulum-v1, evoseed/ErDpole-v0, "
            f"or module:Id to import the module that registers it{hint})")


def episode_states(seed: int, stream: int, *keys: int, episodes: int) -> np.ndarray:
    """(episodes, 6) initial states drawn from the generator keyed by (seed, stream, *keys)."""
    return physics.sample_initial_states(noise.keyed_rng(seed, stream, *keys), episodes)


def episode_seeds(seed: int, stream: int, *keys: int, episodes: int) -> np.ndarray:
    """(episodes,) uint32 ``env.reset`` seeds drawn from the generator keyed by (seed, stream, *keys)."""
    return noise.keyed_rng(seed, stream, *keys).integers(0, 2**32, size=episodes, dtype=np.uint32)
