"""The task a config describes: which environment, which network, how episodes start.

``[ADAPT] environment`` names the task:

- ``ErDpole`` (and the classic variants, :data:`DOUBLE_POLE_TASKS`) run on the compiled rollout;
  an episode starts from an initial *state* (6,);
- any other name is a Gymnasium id (``CartPole-v1``, ``Pendulum-v1``, ``evoseed/ErDpole-v0``,
  ``module:Id`` to import a module that registers it) with a Box observation and Box or Discrete
  actions (:mod:`evoseed.rollouts.gym`); an episode starts from ``env.reset(seed=...)``.

``Task(config)`` returns the right kind (:class:`DoublePoleTask` or :class:`GymTask`); both take
their episodes' *conditions* (an array whose first axis is the episode: (E, 6) states or (E,)
reset seeds) from :meth:`Task.episode_conditions`, a pure function of integer keys
(:mod:`evoseed.keys`), so that any rank can rebuild them, and evaluate them with their rollout
(:mod:`evoseed.rollouts`).
"""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass

import numpy as np

from evoseed import keys
from evoseed.config import Config, ConfigError
from evoseed.envs import physics
from evoseed.envs.physics import CLASSIC, ERDPOLE, PoleConstants
from evoseed.policies import Network, policy_from_config
from evoseed.policies.networks import initial_params
from evoseed.rollouts import Rollout


@dataclass(frozen=True)
class DoublePoleVariant:
    constants: PoleConstants
    velocities: bool


#: The double pole's action range (lib/dpole.cpp ``Problem::Problem``: m_low, m_high), where binned outputs lie.
DOUBLE_POLE_ACTION_RANGE = (-1.0, 1.0)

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
    ``ninputs``, ``max_steps``, its ``rollout`` and the methods below; an episode's *condition*
    is one row of the array :meth:`episode_conditions` returns.
    """

    name: str
    config: Config
    network: Network
    nparams: int
    ninputs: int
    max_steps: int
    rollout: Rollout

    def __new__(cls, config: Config | None = None, **kwargs):
        if cls is Task and config is not None:
            cls = DoublePoleTask if config.adapt.environment in DOUBLE_POLE_TASKS else GymTask
        return super().__new__(cls)

    def episode_conditions(self, seed: int, stream: int, *indices: int, episodes: int) -> np.ndarray:
        """The conditions of ``episodes`` episodes, drawn from the generator keyed by (seed, stream, *indices)."""
        raise NotImplementedError

    def items(self, params_kn: np.ndarray, conditions: np.ndarray, item_genotype, item_condition, item_collect=None):
        """Per-item (returns (M,), steps (M,) int64, observation statistics of the ``item_collect``
        items): item i is one episode of genotype row ``item_genotype[i]`` under condition row
        ``item_condition[i]`` (:meth:`evoseed.rollouts.Rollout.items`)."""
        return self.rollout.items(params_kn, conditions, item_genotype, item_condition, item_collect)

    def stream(self, items: int, item_collect=None):
        """A phase's ``items`` items, fed chunk by chunk (:class:`evoseed.rollouts.ItemStream`)."""
        return self.rollout.stream(items, item_collect)

    def episodes(self, params_n: np.ndarray, conditions_e: np.ndarray):
        """Per-episode (returns, steps) of one genotype."""
        return self.rollout.episodes(params_n, conditions_e)

    def batch(self, params_kn: np.ndarray, conditions):
        """Per-episode (returns, steps) of K genotypes, shapes (K, E); ``conditions`` holds E
        conditions (every genotype meets them) or K x E."""
        return self.rollout.batch(params_kn, conditions)

    @property
    def genotype_size(self) -> int:
        """Values in a genotype file: the parameters, then with ``normalize = 1`` the observation's
        mean and std (evorobotpy's layout, docs/evorobotpy_policy.md section 3.5)."""
        return self.nparams + (2 * self.ninputs if self.network.normalize else 0)

    def genotype_needs(self) -> str:
        """What a genotype file of this task holds, in words (for messages)."""
        if self.network.normalize:
            return (f"{self.genotype_size} values: {self.nparams} parameters, then the {self.ninputs} means and "
                    f"{self.ninputs} standard deviations of the observation (normalize = 1)")
        return f"{self.nparams} parameters"

    def use_genotype(self, vector: np.ndarray) -> np.ndarray:
        """The parameters of a genotype file's ``vector``; its normalisation, if any, goes to the network."""
        if self.network.normalize:
            n = self.ninputs
            self.network.set_normalization(vector[self.nparams:self.nparams + n], vector[self.nparams + n:])
        return vector[:self.nparams]

    def initial_params(self, seed: int) -> np.ndarray:
        """The initial centroid (``[POLICY] winit``), keyed by the run seed."""
        return initial_params(self.network, self.config.policy, keys.keyed_rng(seed, keys.INIT))


class DoublePoleTask(Task):
    """The double pole on the lane kernel (:mod:`evoseed.rollouts.lanes`), or with ``kernel="scalar"``
    (or ``EVOSEED_KERNEL=scalar``, for ``evoseed bench train``), and for the networks the lanes do not
    run, the scalar one: both give the same numbers (docs/lanes.md). An episode's condition is its initial state (6,)."""

    def __init__(self, config: Config, kernel: str | None = None):
        from evoseed.rollouts.double_pole import DoublePoleRollout
        from evoseed.rollouts.lanes import DoublePoleLanes

        name = config.adapt.environment
        if name not in DOUBLE_POLE_TASKS:
            raise ConfigError(f"{config.path}: [ADAPT] environment = {name!r}: not a double-pole task "
                              f"(known: {', '.join(DOUBLE_POLE_TASKS)})")
        variant = DOUBLE_POLE_TASKS[name]
        if config.policy.action_noise:
            raise ConfigError(f"{config.path}: [POLICY] action_noise = {config.policy.action_noise}: not supported by "
                              f"evoseed on the double pole (supported: 0)")
        self.config = config
        self.name = name
        self.ninputs = 6 if variant.velocities else 3
        self.network: Network = policy_from_config(config.policy, self.ninputs, 1, DOUBLE_POLE_ACTION_RANGE)
        self.nparams = self.network.nparams
        self.max_steps = config.policy.maxsteps
        kernel = kernel or os.environ.get("EVOSEED_KERNEL") or "lanes"
        kernels = {"lanes": DoublePoleLanes, "scalar": DoublePoleRollout}
        if kernel not in kernels:
            raise ConfigError(f"EVOSEED_KERNEL = {kernel!r}: not a double-pole kernel (known: {', '.join(kernels)})")
        rollout = kernels[kernel] if DoublePoleLanes.runs_on_lanes(self.network) else DoublePoleRollout
        self.rollout = rollout(self.network, variant.constants, variant.velocities, self.max_steps)
        self.variant = variant

    def episode_conditions(self, seed: int, stream: int, *indices: int, episodes: int) -> np.ndarray:
        """(episodes, 6) initial states (:func:`episode_states`)."""
        return episode_states(seed, stream, *indices, episodes=episodes)


class GymTask(Task):
    """A Gymnasium env (one instance) driven by the compiled network; an episode's condition is
    its reset seed (a uint32). See :mod:`evoseed.rollouts.gym` for the actions."""

    def __init__(self, config: Config):
        from evoseed.envs import bullet
        from evoseed.rollouts import gym as gym_rollouts

        name = config.adapt.environment
        where = f"{config.path}: [ADAPT] environment = {name!r}"
        self.config = config
        self.name = name
        self.max_steps = config.policy.maxsteps
        if bullet.is_bullet_id(name):  # evorobotpy passes a linear output on unclipped (its rewards see it)
            try:
                env = bullet.make_bullet_env(name, self.max_steps, unbounded_actions=True)
            except bullet.BulletUnavailable as err:
                raise ConfigError(f"{where}: {err}") from None
        else:
            try:
                gym_rollouts.find_spec(name)
            except Exception as err:  # noqa: BLE001 - gymnasium raises several kinds for unknown ids
                raise ConfigError(f"{where}: {_unknown_environment(name, err)}") from None
            try:
                env = gym_rollouts.make_env(name, self.max_steps)
            except Exception as err:  # noqa: BLE001 - missing dependencies, bad kwargs, ...
                raise ConfigError(f"{where}: Gymnasium cannot make it: {type(err).__name__}: "
                                  f"{_one_line(err)}") from None
        nbins = config.policy.nbins
        try:
            actions = gym_rollouts.ActionMap(env.observation_space, env.action_space, config.policy.out_type, nbins)
            bins_range = _bins_range(env, actions, nbins)
        except gym_rollouts.UnsupportedSpace as err:
            env.close()
            raise ConfigError(f"{where}: {err}") from None
        except ConfigError as err:
            env.close()
            raise ConfigError(f"{config.path}: {err}") from None
        self.env = env
        self.actions = actions
        self.ninputs = actions.ninputs
        self.noutputs = actions.noutputs
        self.network: Network = policy_from_config(config.policy, self.ninputs, self.noutputs, bins_range)
        self.nparams = self.network.nparams
        self.rollout = gym_rollouts.GymRollout(env, self.network, actions, self.max_steps)

    def episode_conditions(self, seed: int, stream: int, *indices: int, episodes: int) -> np.ndarray:
        """(episodes,) uint32 reset seeds drawn from the generator keyed by (seed, stream, *indices)."""
        return episode_seeds(seed, stream, *indices, episodes=episodes)

    def close(self) -> None:
        self.env.close()


def _bins_range(env, actions, nbins: int) -> tuple[float, float]:
    """(low, high) of the binned actions: evorobotpy's bin/es.py passes ``action_space.low[0]``, ``high[0]``
    (PyBullet's stock [-1, 1], which evoseed declares unbounded); for Discrete it passes 0 and 0, and
    every binned action is then 0: refused, as are infinite bounds."""
    if nbins == 1:
        return DOUBLE_POLE_ACTION_RANGE  # unused without bins
    if actions.discrete:
        raise ConfigError(f"[POLICY] nbins = {nbins}: not supported by evoseed with a Discrete action space "
                          f"(evorobotpy's bin/es.py gives GymPolicyDiscr low = high = 0, so every binned action is 0 "
                          f"and argmax always picks the first; supported: 1)")
    space = getattr(env, "old", env).action_space  # a BulletEnv keeps the stock env in ``old``
    low, high = float(space.low[0]), float(space.high[0])
    if not (np.isfinite(low) and np.isfinite(high)):
        raise ConfigError(f"[POLICY] nbins = {nbins}: not supported by evoseed with action bounds [{low}, {high}] "
                          f"(a binned action is low + bin * (high - low) / (nbins - 1); supported: 1)")
    return low, high


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())[:300]


def _unknown_environment(name: str, err: BaseException) -> str:
    import gymnasium as gym

    if name.startswith("Er"):  # evorobotpy's name for its C++ tasks (ErDiscrim, ErPredprey, ...)
        return (f"evorobotpy's C++ task {name} is not part of evoseed (of evorobotpy's C++ tasks it runs the "
                f"double pole: {', '.join(DOUBLE_POLE_TASKS)})")

    from evoseed.envs.bullet import BULLET_IDS, V5_IDS

    known = list(DOUBLE_POLE_TASKS) + list(BULLET_IDS) + list(V5_IDS) + list(gym.registry)
    close = difflib.get_close_matches(name, known, n=1)
    hint = f"; did you mean {close[0]}?" if close else ""
    if isinstance(err, ImportError):
        hint += f"; importing its module failed: {_one_line(err)}"
    return (f"unknown environment (double pole: {', '.join(DOUBLE_POLE_TASKS)}; or any Gymnasium id with "
            f"Box observations and Box or Discrete actions, e.g. CartPole-v1, Pendulum-v1, evoseed/ErDpole-v0, "
            f"or module:Id to import the module that registers it{hint})")


def episode_states(seed: int, stream: int, *indices: int, episodes: int) -> np.ndarray:
    """(episodes, 6) initial states drawn from the generator keyed by (seed, stream, *indices)."""
    return physics.sample_initial_states(keys.keyed_rng(seed, stream, *indices), episodes)


def episode_seeds(seed: int, stream: int, *indices: int, episodes: int) -> np.ndarray:
    """(episodes,) uint32 ``env.reset`` seeds drawn from the generator keyed by (seed, stream, *indices)."""
    return keys.keyed_rng(seed, stream, *indices).integers(0, 2**32, size=episodes, dtype=np.uint32)
