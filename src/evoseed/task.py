"""The task a config describes: which environment, which network, how episodes start.

``[ADAPT] environment`` names the task; the first rule that matches decides:

1. ``ErDpole`` (and the classic variants, :data:`DOUBLE_POLE_TASKS`) run on the compiled rollout;
   an episode starts from an initial *state* (6,);
2. PyBullet's five locomotion ids (``HopperBulletEnv-v0``, ...; ``pybullet_envs:<id>`` for the
   stock rewards), with evorobotpy's rewards (:mod:`evoseed.envs.bullet`);
3. a Gym id Gymnasium retired runs as its successor, with one notice line on stderr (rank 0, once):
   ``Pendulum-v0`` as ``Pendulum-v1`` (:mod:`evoseed.envs.retired`: the term-by-term comparison);
4. ``module:Name``: ``module`` is imported (from the config's folder if it is there, else from the
   Python path); if ``module.Name`` is a class with ``reset`` and ``step`` it is the environment
   (``Name()``), else ``Name`` is a Gymnasium id the module registers (``evoseed.envs:evoseed/ErDpole-v0``);
5. a name that can name a Python module and is found in the config's folder (``<name>.py``), then
   on the Python path, is a custom module as in evorobotpy2 (``envSwingupCustom``): its class
   ``customEnv`` is the environment;
6. anything else is a registered Gymnasium id (``CartPole-v1``, ``Pendulum-v1``, ``evoseed/ErDpole-v0``).

Rules 2 to 6 give a :class:`GymTask`: a Box observation and Box or Discrete actions
(:mod:`evoseed.rollouts.gym`), an episode started from ``env.reset(seed=...)``. A user's env (rules 4
and 5) may follow gym 0.23's API (``seed``, ``reset() -> obs``, 4-tuple ``step``) or Gymnasium's; each
of its episodes runs on a new instance, started from the keyed seed through ``np.random.seed``,
``random.seed``, the instance's ``seed()`` and ``reset()`` (:mod:`evoseed.envs.user_env`). An env with ``getNumParams()`` / ``setParams()`` has body
parameters: the genotype's last N values (N = ``getNumParams()``), 0 in the initial centroid, handed
to ``setParams`` before the genotype's episodes, as evorobotpy2's ``bin/policy.py`` does; a genotype
file is then [network, body, (normalize = 1) means, stds]. Why this order, and the details:
docs/custom_envs.md; the code of rules 2 to 6: :mod:`evoseed.env_names`.

``Task(config)`` returns the right kind (:class:`DoublePoleTask` or :class:`GymTask`); both take
their episodes' *conditions* (an array whose first axis is the episode: (E, 6) states or (E,)
reset seeds) from :meth:`Task.episode_conditions`, a pure function of integer keys
(:mod:`evoseed.keys`), so that any rank can rebuild them, and evaluate them with their rollout
(:mod:`evoseed.rollouts`).
"""

from __future__ import annotations

import os
import sys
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
#: Where binned outputs lie in evorobotpy2's files, whatever the task (its bin/policy.py: low, high)
EVOROBOTPY2_BINS_RANGE = (-1.0, 1.0)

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
    #: lines to print once per run, on stderr, by rank 0 (what runs instead of a retired id)
    notices: tuple[str, ...] = ()
    #: the user's env module, when it came from the config's folder (copied beside the config's copy)
    env_source = None
    #: body (morphological) parameters at the end of the parameters (a user's env with getNumParams)
    body_size = 0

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
        body = self.body_size
        params = (f"{self.nparams} parameters ({self.network.nparams} of the network, then {body} of the body)"
                  if body else f"{self.nparams} parameters")
        if self.network.normalize:
            return (f"{self.genotype_size} values: {params}, then the {self.ninputs} means and "
                    f"{self.ninputs} standard deviations of the observation (normalize = 1)")
        return params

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
            raise ConfigError(f"{config.path}: {config.key('environment')} = {name!r}: not a double-pole task "
                              f"(known: {', '.join(DOUBLE_POLE_TASKS)})")
        variant = DOUBLE_POLE_TASKS[name]
        if config.policy.action_noise:
            raise ConfigError(f"{config.path}: {config.key('action_noise')} = {config.policy.action_noise}: not supported by "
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
    """A Gymnasium-API env (Gymnasium's or PyBullet's, one instance; a user's class through
    :class:`evoseed.envs.user_env.UserEnv`, an instance per episode) driven by the compiled network; an
    episode's condition is its reset seed (a uint32). See :mod:`evoseed.rollouts.gym` for the actions."""

    def __init__(self, config: Config):
        from evoseed.env_names import open_environment
        from evoseed.rollouts import gym as gym_rollouts

        name = config.adapt.environment
        where = f"{config.path}: {config.key('environment')} = {name!r}"
        self.config = config
        self.name = name
        self.max_steps = config.policy.maxsteps
        opened = open_environment(name, config.path, self.max_steps, tuple(DOUBLE_POLE_TASKS),
                                  key=config.key("environment"))
        env = opened.env
        self.notices, self.env_source = opened.notices, opened.source
        nbins = config.policy.nbins
        try:
            actions = gym_rollouts.ActionMap(env.observation_space, env.action_space, config.policy.out_type, nbins)
            bins_range = EVOROBOTPY2_BINS_RANGE if config.evorobotpy2 else _bins_range(env, actions, nbins)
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
        self.body_size = int(getattr(env, "body_size", 0))
        self.nparams = self.network.nparams + self.body_size
        self.rollout = gym_rollouts.GymRollout(env, self.network, actions, self.max_steps, self.body_size)

    def episode_conditions(self, seed: int, stream: int, *indices: int, episodes: int) -> np.ndarray:
        """(episodes,) uint32 reset seeds drawn from the generator keyed by (seed, stream, *indices)."""
        return episode_seeds(seed, stream, *indices, episodes=episodes)

    def initial_params(self, seed: int) -> np.ndarray:
        """The network's initial centroid (``[POLICY] winit``, keyed by the run seed), then the body
        parameters at 0 (evorobotpy2's ``Policy.__init__``)."""
        return np.concatenate([super().initial_params(seed), np.zeros(self.body_size)])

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


def print_notices(task: Task) -> None:
    """The task's notices on stderr (call it once per run, on rank 0)."""
    for line in task.notices:
        print(line, file=sys.stderr, flush=True)


def episode_states(seed: int, stream: int, *indices: int, episodes: int) -> np.ndarray:
    """(episodes, 6) initial states drawn from the generator keyed by (seed, stream, *indices)."""
    return physics.sample_initial_states(keys.keyed_rng(seed, stream, *indices), episodes)


def episode_seeds(seed: int, stream: int, *indices: int, episodes: int) -> np.ndarray:
    """(episodes,) uint32 ``env.reset`` seeds drawn from the generator keyed by (seed, stream, *indices)."""
    return keys.keyed_rng(seed, stream, *indices).integers(0, 2**32, size=episodes, dtype=np.uint32)
