"""The DPNV protocol compiled: trials of evoseed networks on the classic double pole, no Python per step.

The rules are :mod:`evoseed.envs.dpnv` (and docs/dpnv.md); the physics is :mod:`evoseed.envs.physics` with
the constants :data:`evoseed.envs.physics.DPNV`, the network the one compiled policy step
(:func:`evoseed.policies.compiled.policy_step`). ``tests/test_dpnv.py`` holds these trials equal, bit for
bit, to the plain-Python reference :mod:`evoseed.reference.dpnv`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from evoseed.envs import physics
from evoseed.envs.dpnv import (JIGGLE_WINDOW, LONG_TEST_STEPS, START_STATE, TRIAL_STEPS, SolutionCheck,
                               generalisation_starts, gruau_fitness)
from evoseed.envs.physics import PoleConstants
from evoseed.policies.codes import ARCH_LSTM, LOGISTIC
from evoseed.policies.compiled import (S_ARCH, action_constants, action_output, network_spec, new_buffers,
                                       normalization, pack_lstm, packed_weights, policy_step, reset_state)
from evoseed.rollouts.double_pole import EpisodeBuffers, EpisodeTask


@njit(cache=True, error_model="numpy")
def run_trial(task, params, packed, start_state, buffers, stats, jiggle_ring):
    """One trial of one network from ``start_state`` for up to ``task.max_steps`` steps (``task``:
    :class:`evoseed.rollouts.double_pole.EpisodeTask`, the observation DPNV's): (balanced, fitness).

    Each step: observe (float32 x/4.8, theta1/0.52, theta2/0.52), one network update, the float32 output a,
    F = (a - 0.5) * 20 held for the two RK4 sub-steps; the step fails if the new state is outside the
    limits (or not finite). ``balanced`` counts the steps that did not fail; ``fitness`` is Gruau's
    (:func:`gruau_fitness`, meaningful for ``max_steps`` = 1,000). The buffers
    (:class:`~evoseed.rollouts.double_pole.EpisodeBuffers`, ``stats``, ``jiggle_ring``) are the caller's.
    """
    constants, spec, norm, action_consts, max_steps = task.constants, task.spec, task.norm, task.action_consts, task.max_steps
    state, obs, views = buffers.state, buffers.obs, buffers.views
    state[:] = start_state
    reset_state(views)
    balanced = 0
    while balanced < max_steps:
        physics.observe(state, task.obs_index, task.obs_scale, obs)
        if not policy_step(spec, params, packed, obs, views, norm, stats, False):
            break
        action = action_output(spec, params, views[4], 0, action_consts)
        physics.step_state(constants, action, state)
        if physics.failed(constants, state):
            break
        jiggle_ring[balanced % JIGGLE_WINDOW] = abs(state[0]) + abs(state[1]) + abs(state[2]) + abs(state[3])
        balanced += 1
    return balanced, gruau_fitness(balanced, jiggle_ring)


@njit(cache=True, error_model="numpy")
def _trial_buffers(spec):
    """The scratch :func:`run_trial` works in: (episode buffers (state, observation, network buffers), statistics
    row, jiggle ring)."""
    return (EpisodeBuffers(np.empty(6), np.empty(3, dtype=np.float32), new_buffers(spec)), np.zeros(7),
            np.zeros(JIGGLE_WINDOW))


@njit(cache=True, error_model="numpy")
def run_trials(task, params_kn, starts_s6, packed, balanced_ks, fitness_ks):
    """Every genotype row k from every start row s: (balanced, fitness) into ``[k, s]`` of the outputs."""
    spec = task.spec
    buffers, stats, jiggle_ring = _trial_buffers(spec)
    for k in range(params_kn.shape[0]):
        if spec[S_ARCH] == ARCH_LSTM:
            pack_lstm(spec, params_kn[k], packed)
        for s in range(starts_s6.shape[0]):
            balanced_ks[k, s], fitness_ks[k, s] = run_trial(task, params_kn[k], packed, starts_s6[s], buffers, stats,
                                                            jiggle_ring)


@njit(cache=True, error_model="numpy")
def run_trials_until(task, params_n, starts_s6, order, max_failures, packed, balanced_s):
    """One genotype from the starts ``starts_s6[order[0]], starts_s6[order[1]], ...``, up to ``task.max_steps``
    steps each, until ``max_failures`` trials have failed (fallen before ``max_steps``) or the order is done.
    Balanced steps go into ``balanced_s[s]`` of each start run, -1 into the others; returns the trials run.

    Each trial starts from a reset network and its start state (:func:`run_trial`), so a start's step count
    does not depend on the order or on the trials run before it: these are :func:`run_trials`'s numbers.
    """
    spec, max_steps = task.spec, task.max_steps
    buffers, stats, jiggle_ring = _trial_buffers(spec)
    balanced_s[:] = -1
    if spec[S_ARCH] == ARCH_LSTM:
        pack_lstm(spec, params_n, packed)
    failures = 0
    run = 0
    while run < order.shape[0] and failures < max_failures:
        s = order[run]
        balanced_s[s], _ = run_trial(task, params_n, packed, starts_s6[s], buffers, stats, jiggle_ring)
        if balanced_s[s] < max_steps:
            failures += 1
        run += 1
    return run


class DPNV:
    """The DPNV protocol for one network shape (an evoseed network, :func:`evoseed.policies.make_network`,
    3 inputs, 1 logistic output): fitness trials, the long test, the generalisation test.

    >>> from evoseed.policies import make_network
    >>> net = make_network(1, 3, 5, 1, out_type=1)
    >>> task = DPNV(net)
    >>> balanced, fitness = task.fitness(np.zeros((1, net.nparams)))
    """

    def __init__(self, network, constants: PoleConstants = physics.DPNV):
        if network.ninputs != 3 or network.noutputs != 1:
            raise ValueError(f"DPNV needs a network with 3 inputs and 1 output, got {network.ninputs} and "
                             f"{network.noutputs}")
        if network.out_type != LOGISTIC:
            raise ValueError("DPNV needs a logistic output (out_type = 1): the force is (a - 0.5) * 20 N, a in [0, 1]")
        if network.action_noise or network.normalize:
            raise ValueError("DPNV runs networks without action noise or input normalisation")
        self.network = network
        self.nparams = network.nparams
        self.constants = constants.as_array()
        self._spec = network_spec(network)
        self._packed = packed_weights(self._spec)
        self._norm = normalization(network)
        self._consts = action_constants(network)
        self._start = START_STATE.reshape(1, 6).copy()
        self._grid = generalisation_starts()

    def _task(self, max_steps: int) -> EpisodeTask:
        """The trials' shared data, up to ``max_steps`` steps each (DPNV observes x, theta1, theta2)."""
        return EpisodeTask(self._spec, self._norm, self._consts, self.constants, physics.OBS_INDEX_NO_VELOCITIES,
                           physics.OBS_SCALE_NO_VELOCITIES, int(max_steps))

    def trials(self, params_kn: np.ndarray, starts_s6: np.ndarray, max_steps: int):
        """Every genotype row from every start row, up to ``max_steps`` steps each: (balanced (K, S),
        Gruau fitness (K, S))."""
        params_kn = np.ascontiguousarray(params_kn, dtype=np.float64)
        starts_s6 = np.ascontiguousarray(starts_s6, dtype=np.float64)
        assert params_kn.ndim == 2 and params_kn.shape[1] == self.nparams, (params_kn.shape, self.nparams)
        assert starts_s6.ndim == 2 and starts_s6.shape[1] == 6, starts_s6.shape
        balanced = np.empty((params_kn.shape[0], starts_s6.shape[0]), dtype=np.int64)
        fitness = np.empty(balanced.shape)
        run_trials(self._task(max_steps), params_kn, starts_s6, self._packed, balanced, fitness)
        return balanced, fitness

    def fitness(self, params_kn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One fitness trial per genotype row (one *evaluation* each, as the literature counts them):
        (balanced steps (K,), Gruau fitness (K,))."""
        balanced, fitness = self.trials(params_kn, self._start, TRIAL_STEPS)
        return balanced[:, 0], fitness[:, 0]

    def long_test(self, params_n: np.ndarray) -> int:
        """Steps balanced from the start state, up to 100,000."""
        return self.balances(params_n, LONG_TEST_STEPS)

    def generalisation_balanced(self, params_n: np.ndarray) -> np.ndarray:
        """Steps balanced (625,) from each generalisation start, up to 1,000."""
        balanced, _ = self.trials(np.reshape(params_n, (1, -1)), self._grid, TRIAL_STEPS)
        return balanced[0]

    def generalisation_until(self, params_n: np.ndarray, order: np.ndarray, max_failures: int) -> np.ndarray:
        """Steps balanced (625,) from the generalisation starts taken in ``order`` (a permutation of 0..624),
        stopping once ``max_failures`` of them have failed; -1 for the starts not run. Every start run has
        :meth:`generalisation_balanced`'s count."""
        params_n = np.ascontiguousarray(params_n, dtype=np.float64).reshape(-1)
        order = np.ascontiguousarray(order, dtype=np.int64)
        assert params_n.shape[0] == self.nparams, (params_n.shape, self.nparams)
        assert np.array_equal(np.sort(order), np.arange(len(self._grid))), "order must be a permutation of the starts"
        balanced = np.empty(len(self._grid), dtype=np.int64)
        run_trials_until(self._task(TRIAL_STEPS), params_n, self._grid, order, int(max_failures), self._packed, balanced)
        return balanced

    def balances(self, params_n: np.ndarray, steps: int) -> int:
        """Steps balanced from the start state, up to ``steps``: the first ``steps`` of the long test, so
        min(:meth:`long_test`, ``steps``)."""
        balanced, _ = self.trials(np.reshape(params_n, (1, -1)), self._start, steps)
        return int(balanced[0, 0])

    def generalisation(self, params_n: np.ndarray) -> int:
        """Of the 625 generalisation starts, the number from which the network balances 1,000 steps."""
        return int(np.sum(self.generalisation_balanced(params_n) == TRIAL_STEPS))

    def check_solution(self, params_n: np.ndarray) -> SolutionCheck:
        """The literature's success test: the long test, then (only if it passed) the generalisation test."""
        steps = self.long_test(params_n)
        if steps < LONG_TEST_STEPS:
            return SolutionCheck(steps, -1)
        return SolutionCheck(steps, self.generalisation(params_n))
