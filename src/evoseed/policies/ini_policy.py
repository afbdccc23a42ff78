"""A config file's network, stepped one observation at a time on the compiled policy step.

:func:`from_ini` reads an experiment file with :func:`evoseed.config.load_config` (its ``[POLICY]``
section) and returns an :class:`IniPolicy`: evorobotpy's network (evorobotpy2's multi-layer feed-forward
network included) in evorobotpy's parameter layout (docs/networks.md), for a caller that drives its own
environment. Each :meth:`IniPolicy.act` is one :func:`evoseed.policies.compiled.policy_step` (the numbers of
the readable :class:`evoseed.policies.Network`, bit for bit) and the actions evorobotpy's ``updateNet``
writes, with its action noise.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from evoseed.config import load_config
from evoseed.policies import compiled
from evoseed.policies.codes import ARCH_LSTM
from evoseed.policies.networks import policy_from_config


@njit(cache=True, error_model="numpy")
def _act(spec, params, packed, obs, work, norm, stats, action_consts, actions):
    """One policy step on the float32 ``obs``, its actions (noise included) written to the float32 ``actions``;
    False, the network unchanged, if the observation is not finite."""
    views = compiled.buffers(spec, work)
    if not compiled.policy_step(spec, params, packed, obs, views, norm, stats, False):
        return False
    for k in range(actions.shape[0]):
        actions[k] = compiled.action_output(spec, params, views[4], k, action_consts)
    return True


class IniPolicy:
    """The network of a ``[POLICY]`` section for ``n_inputs`` observations and ``n_outputs`` actions.

    - ``nparams``: the parameters (evorobotpy's layout: biases, connection blocks, mode-2 noise parameters);
      ``genotype_sizes``: the lengths :meth:`set_params` takes.
    - :meth:`set_params` (a genotype, as ``np.load`` reads evorobotpy's files), :meth:`reset` (episode start),
      :meth:`act` (one step: float32 actions).
    - ``network``: the readable :class:`evoseed.policies.Network` of the same config (its ``params``, ``mean``,
      ``std`` are the ones in use).

    Action noise (``action_noise = 1`` or ``2``): :meth:`act` adds evorobotpy's noise, one N(0, 1) draw an
    action a step times ``action_noise_range`` (1) or exp(p_k), p_k the action's evolved parameter (2); with
    ``nbins > 1``, 0.01 times the draw with mode 1 and no noise with mode 2 (docs/networks.md section 13).
    The draws come from numba's Mersenne Twister, which :meth:`reset` seeds with its ``seed``: the numbers of
    ``numpy.random.RandomState(seed).standard_normal``, as evoseed's Gym rollouts draw them from an episode's
    reset seed (evorobotpy draws from its own C++ generator, so the noise is not its numbers). Without a seed
    the draws go on from that generator's state, which compiled code shares per thread.
    """

    def __init__(self, policy_cfg, n_inputs: int, n_outputs: int, bins_range: tuple[float, float] = (-1.0, 1.0)):
        for name, value in (("n_inputs", n_inputs), ("n_outputs", n_outputs)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} = {value!r}: expected an integer >= 1")
        self.network = policy_from_config(policy_cfg, int(n_inputs), int(n_outputs), bins_range)
        self.nparams = self.network.nparams
        self.n_inputs, self.n_outputs = int(n_inputs), int(n_outputs)
        n = self.n_inputs
        self.genotype_sizes = (self.nparams, self.nparams + 2 * n) if self.network.normalize else (self.nparams,)
        self._spec = compiled.network_spec(self.network)
        self._packed = compiled.packed_weights(self._spec)
        self._work = np.zeros(compiled.work_size(self._spec))
        self._stats = np.zeros(compiled.stats_size(self._spec))
        self._action_consts = compiled.action_constants(self.network)
        self._norm = compiled.normalization(self.network)
        self._params = np.zeros(self.nparams)

    def set_params(self, genotype) -> None:
        """Use ``genotype``: ``nparams`` parameters, or with ``normalize = 1`` the parameters then the
        ``n_inputs`` means and ``n_inputs`` standard deviations of the observation (the layout of
        evorobotpy's genotype files); the parameters alone leave the normalisation as it was (mean 0, std 1
        at first)."""
        vector = np.asarray(genotype, dtype=np.float64)
        if vector.ndim != 1 or vector.shape[0] not in self.genotype_sizes:
            raise ValueError(f"genotype of shape {vector.shape}: {self._expected()}")
        params = vector[:self.nparams]
        if vector.shape[0] > self.nparams:
            n = self.n_inputs
            self.set_normalization(vector[self.nparams:self.nparams + n], vector[self.nparams + n:])
        self.network.set_params(params)
        self._params = np.ascontiguousarray(self.network.params)
        if self._spec[compiled.S_ARCH] == ARCH_LSTM:
            compiled.pack_lstm(self._spec, self._params, self._packed)

    def set_normalization(self, mean, std) -> None:
        """The observation's mean and standard deviation (``normalize = 1``): each input becomes
        float32((x - mean) / std) before the clip."""
        self.network.set_normalization(mean, std)
        self._norm = compiled.normalization(self.network)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: zero the network's state (evorobotpy's ``resetNet``); with ``seed``, seed the
        action noise's generator (see the class)."""
        self._work[:] = 0.0
        if seed is not None:
            compiled.seed_action_noise(int(seed))

    def act(self, observation) -> np.ndarray:
        """One network update on ``observation`` (``n_inputs`` values, cast to float32): the ``n_outputs``
        float32 actions, as evorobotpy's action vector holds them (the outputs, or with ``nbins > 1`` each
        action's bin value in ``bins_range``), with the action noise if any."""
        obs = np.ascontiguousarray(observation, dtype=np.float32).reshape(-1)
        if obs.shape[0] != self.n_inputs:
            raise ValueError(f"observation of shape {np.shape(observation)}: expected {self.n_inputs} values")
        actions = np.empty(self.n_outputs, dtype=np.float32)
        if not _act(self._spec, self._params, self._packed, obs, self._work, self._norm, self._stats,
                    self._action_consts, actions):
            raise ValueError(f"observation {obs.tolist()}: not finite (NaN or infinity)")
        return actions

    def _expected(self) -> str:
        if not self.network.normalize:
            return f"expected {self.nparams} parameters"
        n = self.n_inputs
        return (f"expected {self.nparams} parameters, or {self.nparams + 2 * n}: the parameters, then the {n} means "
                f"and {n} standard deviations of the observation (normalize = 1)")


def from_ini(ini_path, n_inputs: int, n_outputs: int, bins_range: tuple[float, float] = (-1.0, 1.0)) -> IniPolicy:
    """The network the experiment file ``ini_path`` describes (its ``[POLICY]`` section, read by
    :func:`evoseed.config.load_config`), for ``n_inputs`` observations and ``n_outputs`` actions, as an
    :class:`IniPolicy` (``nparams``, ``set_params``, ``reset``, ``act``). ``bins_range`` is the (low, high) of
    binned actions (``nbins > 1``): evorobotpy2's bin/policy.py fixes them at -1 and 1, evorobotpy's bin/es.py
    takes the environment's. A bad file raises :class:`evoseed.config.ConfigError` (one line)."""
    return IniPolicy(load_config(ini_path).policy, n_inputs, n_outputs, bins_range)
