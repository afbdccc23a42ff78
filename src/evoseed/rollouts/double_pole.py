"""Double-pole rollouts of evorobotpy networks, compiled: no Python runs per step.

The physics is :mod:`evoseed.envs.physics` itself and the network is the one compiled policy step
(:func:`evoseed.policies.compiled.policy_step`), so the returns and step counts are those of the
readable reference (:mod:`evoseed.rollouts.reference` on :class:`evoseed.envs.DoublePole`);
``tests/test_rollouts.py`` holds them equal. The rules of an episode are in docs/double_pole.md.

The unit of work is an *item*: one episode of one genotype from one start state. Everything is
compiled once and cached on disk.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from evoseed.envs import physics
from evoseed.envs.physics import PoleConstants
from evoseed.policies.compiled import (S_ARCH, action_constants, action_output, network_spec, new_buffers, normalization,
                                       pack_lstm, packed_weights, policy_step, reset_state)
from evoseed.policies.codes import ARCH_LSTM
from evoseed.rollouts import Rollout


class EpisodeTask(NamedTuple):
    """What every episode of a call shares: the network spec, the normalisation (mean, std) rows, the action
    constants, the physics constants, the observed rows of the state and their scales, the step limit."""
    spec: np.ndarray
    norm: np.ndarray
    action_consts: np.ndarray
    constants: np.ndarray
    obs_index: np.ndarray
    obs_scale: np.ndarray
    max_steps: int


class EpisodeBuffers(NamedTuple):
    """An episode's scratch: the state (6,), the float32 observation, the network's seven buffers
    (:func:`evoseed.policies.compiled.new_buffers`)."""
    state: np.ndarray
    obs: np.ndarray
    views: tuple


class Results(NamedTuple):
    """A phase's returns and steps (item order) and statistics rows."""
    returns: np.ndarray
    steps: np.ndarray
    stats: np.ndarray


@njit(cache=True, error_model="numpy")
def _episode(task, params, packed, start_state, buffers, stats, collect):
    """One episode of :class:`EpisodeTask` ``task`` from ``start_state`` (6,); returns (return, steps).
    Buffers (:class:`EpisodeBuffers`, ``stats``) are the caller's.

    An episode earns 1 per step that ends inside the limits, 0 for the failing step, and stops
    at failure or after ``max_steps`` steps; the failing step is counted in the steps.
    """
    constants, obs_index, obs_scale, spec = task.constants, task.obs_index, task.obs_scale, task.spec
    norm, action_consts, max_steps = task.norm, task.action_consts, task.max_steps
    state, obs, views = buffers.state, buffers.obs, buffers.views
    for i in range(6):
        state[i] = start_state[i]
    reset_state(views)
    total = 0.0
    t = 0
    while t < max_steps:
        physics.observe(state, obs_index, obs_scale, obs)
        if not policy_step(spec, params, packed, obs, views, norm, stats, collect):
            return np.nan, t
        action = action_output(spec, params, views[4], 0, action_consts)  # no action noise on the double pole
        physics.step_state(constants, action, state)
        t += 1
        if physics.failed(constants, state):
            break
        total += 1.0
    return total, t


@njit(cache=True, error_model="numpy")
def rollout_items(task, params_kn, states_s6, item_genotype, item_state, item_collect, packed, results):
    """Evaluate work items of :class:`EpisodeTask` ``task``: item i runs genotype ``item_genotype[i]`` from state
    ``item_state[i]``, its return and steps into ``results`` (:class:`Results`); the observations of the items
    with ``item_collect`` go to the next row of ``results.stats``.

    A genotype's LSTM weights are re-packed only when the genotype changes from one item to the next.
    """
    spec, returns_out, steps_out, stats_out = task.spec, results.returns, results.steps, results.stats
    buffers = EpisodeBuffers(np.empty(6), np.empty(task.obs_index.shape[0], dtype=np.float32), new_buffers(spec))
    is_lstm = spec[S_ARCH] == ARCH_LSTM
    packed_for = -1
    row = 0
    for i in range(item_genotype.shape[0]):
        g = item_genotype[i]
        if is_lstm and g != packed_for:
            pack_lstm(spec, params_kn[g], packed)
            packed_for = g
        collect = item_collect[i]
        total, t = _episode(task, params_kn[g], packed, states_s6[item_state[i]], buffers, stats_out[row], collect)
        row += collect
        returns_out[i] = total
        steps_out[i] = t


class DoublePoleRollout(Rollout):
    """Compiled episodes of one network shape on one pole variant, one after the other (the scalar
    kernel; :class:`evoseed.rollouts.lanes.DoublePoleLanes` runs them in SIMD lanes); a condition is
    a start state (6,)."""

    condition_ndim = 1

    def __init__(self, network, constants: PoleConstants = physics.ERDPOLE, velocities: bool = False,
                 max_steps: int = 1000):
        if network.action_noise:
            raise ValueError("action noise is not implemented on the double pole")
        self.network = network
        self.spec = network_spec(network)
        self.nparams = network.nparams
        self.constants = constants.as_array()
        self.obs_index, self.obs_scale = physics.observation_layout(velocities)
        if network.ninputs != len(self.obs_index):
            raise ValueError(f"network has {network.ninputs} inputs, the double pole gives {len(self.obs_index)}")
        self.max_steps = int(max_steps)
        self._packed = packed_weights(self.spec)

    def checked(self, params_kn, states_s6, item_genotype, item_state):
        """The arrays of :meth:`items`, contiguous and of the kernels' dtypes, their shapes checked."""
        params_kn = np.ascontiguousarray(params_kn, dtype=np.float64)
        states_s6 = np.ascontiguousarray(states_s6, dtype=np.float64)
        item_genotype = np.ascontiguousarray(item_genotype, dtype=np.int64)
        item_state = np.ascontiguousarray(item_state, dtype=np.int64)
        assert params_kn.ndim == 2 and params_kn.shape[1] == self.nparams, (params_kn.shape, self.nparams)
        assert states_s6.ndim == 2 and states_s6.shape[1] == 6, states_s6.shape
        assert item_genotype.shape == item_state.shape and item_genotype.ndim == 1
        assert _rows_within(item_genotype, params_kn.shape[0], item_state, states_s6.shape[0])
        return params_kn, states_s6, item_genotype, item_state

    def items(self, params_kn: np.ndarray, states_s6: np.ndarray, item_genotype: np.ndarray,
              item_state: np.ndarray, item_collect: np.ndarray | None = None):
        """Returns and steps of single episodes: genotype row ``item_genotype[i]`` from state row
        ``item_state[i]``, for every item i; and the observation statistics of the items with
        ``item_collect`` (one row each, in item order)."""
        params_kn, states_s6, item_genotype, item_state = self.checked(params_kn, states_s6, item_genotype, item_state)
        returns = np.empty(item_genotype.shape[0])
        steps = np.empty(item_genotype.shape[0], dtype=np.int64)
        collect, stats = self.collection(item_collect, item_genotype.shape[0])
        self.run_items(params_kn, states_s6, item_genotype, item_state, collect, returns, steps, stats)
        return returns, steps, stats[:-1]

    def run_items(self, params_kn, states_s6, item_genotype, item_state, collect, returns, steps, stats):
        """The compiled call behind :meth:`items` (checked arrays in, results written in place)."""
        task = EpisodeTask(self.spec, normalization(self.network), action_constants(self.network), self.constants,
                           self.obs_index, self.obs_scale, self.max_steps)
        rollout_items(task, params_kn, states_s6, item_genotype, item_state, collect, self._packed,
                      Results(returns, steps, stats))


@njit(cache=True)
def _rows_within(item_genotype, genotypes, item_state, states):
    """Whether every item's genotype row is in [0, genotypes) and start state row in [0, states): the
    kernels index without bounds checks. One compiled pass (four numpy reductions cost about 6 us a
    chunk, cold after the kernel)."""
    for i in range(item_genotype.shape[0]):
        if not (0 <= item_genotype[i] < genotypes and 0 <= item_state[i] < states):
            return False
    return True
