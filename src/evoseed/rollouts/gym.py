"""Rollouts in Gymnasium environments: evorobotpy's networks acting in any Box-observation env.

The environment is Gymnasium's own (Python, one instance per task); the network runs compiled:
one small numba function, :func:`act`, takes the observation and returns the action, once per
step, with the compiled policy step (so the numbers are those of
:class:`evoseed.policies.Network.act`; :func:`evoseed.rollouts.reference.run_episode` with
:meth:`ActionMap.action` is the plain-Python episode this is tested against).

Actions, as evorobotpy's ``GymPolicy`` takes them, with one documented difference:

| action space          | action                                                                    |
|-----------------------|---------------------------------------------------------------------------|
| ``Discrete(n, start)`` | ``start + argmax(outputs)`` (ties: the lowest index)                     |
| ``Box(low, high, (n,))`` | outputs mapped affinely onto [low, high] in every dimension whose bounds are both finite, when ``out_type`` is tanh or binary ([-1, 1]) or logistic ([0, 1]); else the raw outputs; then clipped to [low, high] and cast to the space's dtype |

evorobotpy passes the raw outputs to a Box env, which leaves for instance Pendulum's torque
within +-1 of its +-2; the affine map lets a tanh network use the whole range. An env with
infinite bounds (``evoseed/ErDpole-v0``) receives the raw outputs, as the kernel does. With
``nbins > 1`` the network's action is already a bin value in [low[0], high[0]] (evorobotpy's
bin/es.py passes the first dimension's bounds), passed on as it is (then clipped).

The observation reaches the network as float32 (clipped to +-5 with ``[POLICY] clip = 1``).
An episode is ``env.reset(seed=condition)``, then steps until terminated, truncated or
``maxsteps``; its return is the sum of the rewards and every step taken is counted. A
non-finite observation or network output (a diverging policy or simulation) ends the episode
with return NaN, and a non-finite reward ends it with the non-finite sum: the ES ranks
non-finite fitness as the worst and counts it (``S<seed>.csv``).
"""

from __future__ import annotations

import importlib
import math
import sys

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from evoseed.policies.codes import ARCH_LSTM, BINARY, LOGISTIC, TANH
from evoseed.policies.compiled import (action_constants, action_output, buffers, n_actions, network_spec, normalization,
                                       pack_lstm, packed_weights, policy_step, seed_action_noise, work_size)
from evoseed.rollouts import Rollout

#: How a Box dimension maps a network output o onto [low, high] (row 2 of the ``bounds`` array).
MAP_RAW, MAP_FROM_TANH, MAP_FROM_LOGISTIC = 0.0, 1.0, 2.0
#: :func:`act`'s return codes besides a Discrete action index (>= 0; Box actions return 0).
BAD_OUTPUT, BAD_OBSERVATION = -1, -2


def box_action(low: float, high: float, kind: float, o: float) -> float:
    """A Box dimension's action for network output ``o``: mapped onto [low, high] (``MAP_*``), clipped.
    One definition for the reference (:meth:`ActionMap.action`) and, compiled, for :func:`act`."""
    a = o
    if kind == MAP_FROM_TANH:
        a = low + (o + 1.0) * 0.5 * (high - low)
    elif kind == MAP_FROM_LOGISTIC:
        a = low + o * (high - low)
    return min(max(a, low), high)


_box_action = njit(cache=True, error_model="numpy", inline="always")(box_action)


class UnsupportedSpace(ValueError):
    """An env whose observation or action space evoseed cannot drive (one-line message)."""


def _describe(space) -> str:
    return " ".join(repr(space).split())[:200]


class ActionMap:
    """Network sizes for an env's spaces and the mapping of network outputs to actions.

    ``discrete``: Discrete actions (``start`` + argmax); else a 1-D Box with ``bounds`` (3, n):
    low, high and the map of each dimension (``MAP_*``; raw for binned actions, ``nbins > 1``), and
    ``dtype`` the space's dtype.
    """

    def __init__(self, observation_space, action_space, out_type: int, nbins: int = 1):
        obs = observation_space
        if not isinstance(obs, spaces.Box) or len(obs.shape) > 1:
            raise UnsupportedSpace(f"observation space {_describe(obs)} is not supported "
                                   f"(evoseed needs a Box of at most one dimension)")
        self.ninputs = int(np.prod(obs.shape, dtype=np.int64))
        self.flatten = len(obs.shape) == 0
        act = action_space
        if isinstance(act, spaces.Discrete):
            self.discrete = True
            self.noutputs = int(act.n)
            self.start = int(act.start)
            self.bounds = np.zeros((3, 0))
            self.dtype = np.dtype(np.int64)
        elif isinstance(act, spaces.Box) and len(act.shape) == 1 and act.dtype in (np.float32, np.float64):
            self.discrete = False
            self.noutputs = int(act.shape[0])
            self.start = 0
            low = np.asarray(act.low, dtype=np.float64)
            high = np.asarray(act.high, dtype=np.float64)
            finite = np.isfinite(low) & np.isfinite(high)
            kind = {TANH: MAP_FROM_TANH, BINARY: MAP_FROM_TANH, LOGISTIC: MAP_FROM_LOGISTIC}.get(int(out_type), MAP_RAW)
            if nbins > 1:
                kind = MAP_RAW
            self.bounds = np.ascontiguousarray(np.stack([low, high, np.where(finite, kind, MAP_RAW)]))
            self.dtype = np.dtype(act.dtype)
        else:
            raise UnsupportedSpace(f"action space {_describe(act)} is not supported "
                                   f"(evoseed needs Discrete or a 1-D float32/float64 Box)")
        if self.ninputs < 1 or self.noutputs < 1:
            raise UnsupportedSpace(f"spaces {_describe(obs)} -> {_describe(act)} give a network "
                                   f"with no inputs or no outputs")

    def action(self, outputs_f32: np.ndarray):
        """The action for float32 network outputs (the reference of :func:`act`), or None if they
        are not all finite."""
        o = np.asarray(outputs_f32, dtype=np.float32)
        if not np.all(np.isfinite(o)):
            return None
        if self.discrete:
            return self.start + int(np.argmax(o))  # argmax: the first of equal maxima
        out = np.empty(self.noutputs, dtype=self.dtype)
        for k in range(self.noutputs):
            out[k] = box_action(*(float(v) for v in self.bounds[:, k]), float(o[k]))
        return out


@njit(cache=True, error_model="numpy")
def act(spec, params, packed, obs, work, norm, stats, collect, action_consts, discrete, bounds, action):
    """One policy step on ``obs`` and the action it takes (with its action noise, if any; ``action_consts``:
    :func:`evoseed.policies.compiled.action_constants`).

    ``work`` holds the network's state and scratch (:func:`evoseed.policies.compiled.work_size`;
    zero it at each episode start). Returns the Discrete action index (without ``start``), or 0 for
    a Box action written to ``action``; ``BAD_OBSERVATION`` / ``BAD_OUTPUT`` when the observation /
    the outputs are not all finite.
    """
    views = buffers(spec, work)
    if not policy_step(spec, params, packed, obs, views, norm, stats, collect):
        return BAD_OBSERVATION
    output = views[4]
    best = 0
    best_value = 0.0
    for k in range(n_actions(spec)):
        o = action_output(spec, params, output, k, action_consts)  # float32, as Network.act's outputs
        if not math.isfinite(o):
            return BAD_OUTPUT
        if discrete:
            if k == 0 or o > best_value:
                best, best_value = k, o
        else:
            action[k] = _box_action(bounds[0, k], bounds[1, k], bounds[2, k], o)
    return best if discrete else 0


def find_spec(env_id: str):
    """The registered ``EnvSpec`` of ``env_id``; ``module:Id`` imports ``module`` first (it registers
    ``Id``). Versions are not guessed: ``CartPole`` is unknown, ``CartPole-v1`` is the env."""
    module, _, name = env_id.rpartition(":")
    if module:
        importlib.import_module(module)
    return gym.spec(name)


def make_env(env_id: str, max_steps: int):
    """``gym.make(env_id)``, with ``max_episode_steps = max_steps`` only if that is shorter than
    the env's own time limit (or it has none). A MuJoCo env writes no ``MUJOCO_LOG.TXT``
    (:mod:`evoseed.envs.mujoco_log`)."""
    spec = find_spec(env_id)
    if "mujoco" in str(spec.entry_point) or "mujoco" in sys.modules:
        from evoseed.envs.mujoco_log import no_log_file

        no_log_file()
    limit = spec.max_episode_steps
    if limit is None or max_steps < limit:
        return gym.make(spec, max_episode_steps=max_steps)
    return gym.make(spec)


class GymRollout(Rollout):
    """Episodes of one network shape in one Gymnasium env instance, the network compiled; a
    condition is an ``env.reset`` seed.

    With ``body_size`` B > 0 a genotype is the network's parameters, then B body parameters, which go
    to ``env.set_body`` (:class:`evoseed.envs.user_env.UserEnv`) before the genotype's episodes; the
    network reads its own part only (diagonal action noise: the network part's last values, as
    evorobotpy2's evonet, which counts the body parameters out)."""

    condition_ndim = 0

    def __init__(self, env, network, actions: ActionMap, max_steps: int, body_size: int = 0):
        self.env = env
        self.network = network
        self.actions = actions
        self.max_steps = int(max_steps)
        self.spec = network_spec(network)
        self.body_size = int(body_size)
        self.nparams = network.nparams + self.body_size
        self.is_lstm = network.architecture == ARCH_LSTM
        self.packed = packed_weights(self.spec)
        self.work = np.zeros(work_size(self.spec))
        # the Box action act() writes (unused for Discrete actions, which act() returns)
        self.action_buffer = np.zeros(1) if actions.discrete else np.zeros(actions.noutputs, dtype=actions.dtype)

    def episode(self, params_n: np.ndarray, seed: int, stats: np.ndarray, collect: bool = False) -> tuple[float, int]:
        """(return, steps) of one episode from ``env.reset(seed=seed)``; parameters already packed
        (LSTM: :meth:`prepare`, which also sets the body parameters); with ``collect`` its observations
        are summed into ``stats``."""
        params_n = params_n[:self.network.nparams]  # the network's part (a contiguous view)
        step, spec, packed, work = self.env.step, self.spec, self.packed, self.work
        discrete, bounds, action, start = self.actions.discrete, self.actions.bounds, self.action_buffer, self.actions.start
        flatten, max_steps = self.actions.flatten, self.max_steps
        norm, action_consts = normalization(self.network), action_constants(self.network)
        obs, _ = self.env.reset(seed=seed)
        work[:] = 0.0  # the network's state, as evorobotpy's resetNet
        if self.network.action_noise:
            seed_action_noise(seed)
        total, t = 0.0, 0
        while t < max_steps:
            if flatten or type(obs) is not np.ndarray:
                obs = np.asarray(obs).reshape(-1)
            code = act(spec, params_n, packed, obs, work, norm, stats, collect, action_consts, discrete, bounds, action)
            if code < 0:
                return math.nan, t
            obs, reward, terminated, truncated, _ = step(start + code if discrete else action.copy())
            total += float(reward)
            t += 1
            if terminated or truncated or not math.isfinite(total):
                break
        return total, t

    def prepare(self, params_n: np.ndarray) -> None:
        """Ready for a genotype's episodes: its LSTM weights packed, its body parameters set."""
        if self.is_lstm:
            pack_lstm(self.spec, params_n, self.packed)
        if self.body_size:
            self.env.set_body(params_n[self.nparams - self.body_size:])

    def items(self, params_kn: np.ndarray, seeds: np.ndarray, item_genotype: np.ndarray, item_seed: np.ndarray,
              item_collect: np.ndarray | None = None):
        """Returns, steps and statistics (:meth:`Rollout.items`) of single episodes: genotype row
        ``item_genotype[i]`` from reset seed ``seeds[item_seed[i]]``, for every item i."""
        params_kn = np.ascontiguousarray(params_kn, dtype=np.float64)
        seeds = np.asarray(seeds)
        assert params_kn.ndim == 2 and params_kn.shape[1] == self.nparams, (params_kn.shape, self.nparams)
        assert seeds.ndim == 1, seeds.shape
        item_genotype = np.asarray(item_genotype, dtype=np.int64)
        item_seed = np.asarray(item_seed, dtype=np.int64)
        assert item_genotype.shape == item_seed.shape
        M = item_genotype.shape[0]
        returns = np.empty(M)
        steps = np.empty(M, dtype=np.int64)
        collect, stats = self.collection(item_collect, M)
        prepared, row = -1, 0
        for i in range(M):
            g = int(item_genotype[i])
            if g != prepared:
                self.prepare(params_kn[g])
                prepared = g
            returns[i], steps[i] = self.episode(params_kn[g], int(seeds[item_seed[i]]), stats[row], bool(collect[i]))
            row += int(collect[i])
        return returns, steps, stats[:-1]
