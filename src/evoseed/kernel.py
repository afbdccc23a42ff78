"""The compiled evaluation kernel: double-pole rollouts of evorobotpy networks, no Python per step.

The network code mirrors :mod:`evoseed.policies.networks` operation for operation (same layout,
same order of every sum, evorobotpy's tanh), and the physics is :mod:`evoseed.envs.physics`
itself, so the kernel and the Python reference path give the same returns and step counts;
``tests/test_kernel.py`` holds them equal. Everything is compiled once and cached on disk.

A network is described to the kernel by a small int64 vector (see :func:`network_spec`).
"""

from __future__ import annotations


import numpy as np
from numba import njit

from evoseed.envs import physics
from evoseed.envs.physics import PoleConstants
from evoseed.policies import networks

# Layout of the network spec vector.
S_ARCH, S_INPUTS, S_HIDDENS, S_OUTPUTS, S_BIAS, S_AFUNCTION, S_OUT_TYPE, S_CLIP = range(8)
ARCH_FEEDFORWARD, ARCH_RECURRENT, ARCH_LSTM = 0, 1, 3
CLIP_VALUE = np.float32(5.0)


def network_spec(network) -> np.ndarray:
    """The int64 spec vector of a :class:`evoseed.policies.Network`."""
    return np.array([network.architecture, network.ninputs, network.nhiddens, network.noutputs,
                     int(network.bias), network.afunction, network.out_type, int(network.clip)],
                    dtype=np.int64)


# The reference path's own activation functions, compiled: one definition for both paths.
_logistic = njit(cache=True, error_model="numpy", inline="always")(networks.logistic)
_evo_tanh = njit(cache=True, error_model="numpy", inline="always")(networks.evo_tanh)


@njit(cache=True, error_model="numpy", inline="always")
def _activate(kind, z):
    if kind == 1:
        return _logistic(z)
    if kind == 2:
        return _evo_tanh(z)
    return z


@njit(cache=True, error_model="numpy")
def _outputs(spec, p, pos, hidden, output, recurrent_outputs, out_prev):
    """Output layer: bias + weights over the hidden units (+ previous outputs for Elman)."""
    H, O = spec[S_HIDDENS], spec[S_OUTPUTS]
    bias_base = H  # output biases follow the hidden biases
    w_out = pos
    w_rec = pos + O * H
    for k in range(O):
        z = p[bias_base + k] if spec[S_BIAS] else 0.0
        for j in range(H):
            z += p[w_out + k * H + j] * hidden[j]
        if recurrent_outputs:
            for j in range(O):
                z += p[w_rec + k * O + j] * out_prev[j]
        output[k] = _activate(spec[S_OUT_TYPE], z)


@njit(cache=True, error_model="numpy")
def pack_lstm(spec, p, packed_sq):
    """Reorder LSTM gate weights sender-major: packed[i, g*H + t] = weight of sender i, gate g, unit t.

    Every gate sum then runs over the senders in the same order as before (so the rounding is
    unchanged) while the 4H independent sums sit side by side in memory and vectorise.
    """
    I, H, O = spec[S_INPUTS], spec[S_HIDDENS], spec[S_OUTPUTS]
    n = I + H
    nbias = (H + O) if spec[S_BIAS] else 0
    for t in range(H):
        for g in range(4):
            base = nbias + (t * 4 + g) * n
            for i in range(n):
                packed_sq[i, g * H + t] = p[base + i]


@njit(cache=True, error_model="numpy", inline="always")
def lstm_step(spec, p, packed_sq, x, hidden, cell, output, z, out_prev):
    """LSTM update with the packed gate weights (see :func:`pack_lstm`)."""
    I, H = spec[S_INPUTS], spec[S_HIDDENS]
    nq = 4 * H
    for q in range(nq):
        z[q] = 0.0
    for i in range(I):
        s = x[i]
        for q in range(nq):
            z[q] += packed_sq[i, q] * s
    for j in range(H):
        s = hidden[j]
        for q in range(nq):
            z[q] += packed_sq[I + j, q] * s
    for t in range(H):
        forget = _logistic(z[t] + 1.0)
        input_gate = _logistic(z[H + t])
        output_gate = _logistic(z[2 * H + t])
        candidate = _evo_tanh(z[3 * H + t])
        c = cell[t] * forget + candidate * input_gate
        cell[t] = c
        hidden[t] = _evo_tanh(c) * output_gate
    nbias = (H + spec[S_OUTPUTS]) if spec[S_BIAS] else 0
    _outputs(spec, p, nbias + H * 4 * (I + H), hidden, output, False, out_prev)


@njit(cache=True, error_model="numpy")
def network_step(spec, p, x, hidden, cell, output, h_prev, out_prev):
    """One update of a feed-forward or Elman network on float64 inputs ``x`` (the LSTM has
    :func:`lstm_step`); writes ``hidden`` and ``output``.

    ``h_prev``/``out_prev`` are scratch buffers of the hidden/output sizes.
    """
    arch, I, H, O = spec[S_ARCH], spec[S_INPUTS], spec[S_HIDDENS], spec[S_OUTPUTS]
    has_bias = spec[S_BIAS]
    nbias = (H + O) if has_bias else 0
    if arch == ARCH_RECURRENT:
        for j in range(H):
            h_prev[j] = hidden[j]
        for j in range(O):
            out_prev[j] = output[j]
        w_ih = nbias
        w_hh = w_ih + H * I
        for t in range(H):
            z = p[t] if has_bias else 0.0
            for i in range(I):
                z += p[w_ih + t * I + i] * x[i]
            for j in range(H):
                z += p[w_hh + t * H + j] * h_prev[j]
            hidden[t] = _activate(spec[S_AFUNCTION], z)
        _outputs(spec, p, w_hh + H * H, hidden, output, True, out_prev)
    else:  # feed-forward
        if H == 0:
            for k in range(O):
                z = p[k] if has_bias else 0.0
                for i in range(I):
                    z += p[nbias + k * I + i] * x[i]
                output[k] = _activate(spec[S_OUT_TYPE], z)
        else:
            for t in range(H):
                z = p[t] if has_bias else 0.0
                for i in range(I):
                    z += p[nbias + t * I + i] * x[i]
                hidden[t] = _activate(spec[S_AFUNCTION], z)
            _outputs(spec, p, nbias + H * I, hidden, output, False, out_prev)


@njit(cache=True, error_model="numpy")
def _episode(constants, obs_index, obs_scale, spec, params, packed, start_state, max_steps,
             state, obs, x, hidden, cell, output, h_prev, out_prev, z):
    """One episode from ``start_state`` (6,); returns (return, steps). Buffers are the caller's.

    An episode earns 1 per step that ends inside the limits, 0 for the failing step, and stops
    at failure or after ``max_steps`` steps; the failing step is counted in the steps.
    """
    I = spec[S_INPUTS]
    clip = spec[S_CLIP]
    is_lstm = spec[S_ARCH] == ARCH_LSTM
    for i in range(6):
        state[i] = start_state[i]
    hidden[:] = 0.0
    cell[:] = 0.0
    output[:] = 0.0
    total = 0.0
    t = 0
    while t < max_steps:
        physics.observe(state, obs_index, obs_scale, obs)
        for i in range(I):
            v = obs[i]
            if clip:
                if v < -CLIP_VALUE:
                    v = -CLIP_VALUE
                elif v > CLIP_VALUE:
                    v = CLIP_VALUE
            x[i] = np.float64(v)
        if is_lstm:
            lstm_step(spec, params, packed, x, hidden, cell, output, z, out_prev)
        else:
            network_step(spec, params, x, hidden, cell, output, h_prev, out_prev)
        action = np.float64(np.float32(output[0]))
        physics.step_state(constants, action, state)
        t += 1
        if physics.failed(constants, state):
            break
        total += 1.0
    return total, t


@njit(cache=True, error_model="numpy")
def rollout_items(constants, obs_index, obs_scale, spec, params_kn, states_s6, item_genotype, item_state,
                  max_steps, returns_out, steps_out):
    """Evaluate work items: item i runs genotype ``item_genotype[i]`` from state ``item_state[i]``.

    The one rollout loop of the kernel (the others call it). Work buffers are allocated once, and
    a genotype's LSTM weights are re-packed only when the genotype changes from one item to the next.
    """
    I, H, O = spec[S_INPUTS], spec[S_HIDDENS], spec[S_OUTPUTS]
    state = np.empty(6)
    obs = np.empty(I, dtype=np.float32)
    x = np.empty(I)
    hidden = np.empty(max(H, 1))
    cell = np.empty(max(H, 1))
    output = np.empty(max(O, 1))
    h_prev = np.empty(max(H, 1))
    out_prev = np.empty(max(O, 1))
    z = np.empty(max(4 * H, 1))
    is_lstm = spec[S_ARCH] == ARCH_LSTM
    packed = np.empty((I + H, 4 * H)) if is_lstm else np.empty((1, 1))
    packed_for = -1
    for i in range(item_genotype.shape[0]):
        g = item_genotype[i]
        if is_lstm and g != packed_for:
            pack_lstm(spec, params_kn[g], packed)
            packed_for = g
        total, t = _episode(constants, obs_index, obs_scale, spec, params_kn[g], packed, states_s6[item_state[i]],
                            max_steps, state, obs, x, hidden, cell, output, h_prev, out_prev, z)
        returns_out[i] = total
        steps_out[i] = t


class DoublePoleKernel:
    """Typed front door to the compiled rollouts for one network shape and pole variant."""

    def __init__(self, network, constants: PoleConstants = physics.ERDPOLE, velocities: bool = False,
                 max_steps: int = 1000):
        self.spec = network_spec(network)
        self.nparams = network.nparams
        self.constants = constants.as_array()
        if velocities:
            self.obs_index, self.obs_scale = physics.OBS_INDEX_VELOCITIES, physics.OBS_SCALE_VELOCITIES
        else:
            self.obs_index, self.obs_scale = physics.OBS_INDEX_NO_VELOCITIES, physics.OBS_SCALE_NO_VELOCITIES
        if network.ninputs != len(self.obs_index):
            raise ValueError(f"network has {network.ninputs} inputs, the double pole gives {len(self.obs_index)}")
        self.max_steps = int(max_steps)

    def episodes(self, params_n: np.ndarray, initial_states_e6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-episode returns (E,) and steps (E,) of one genotype."""
        params_n = np.ascontiguousarray(params_n, dtype=np.float64)
        states = np.ascontiguousarray(initial_states_e6, dtype=np.float64)
        assert params_n.shape == (self.nparams,), (params_n.shape, self.nparams)
        assert states.ndim == 2 and states.shape[1] == 6, states.shape
        E = states.shape[0]
        return self.items(params_n[None, :], states, np.zeros(E, dtype=np.int64), np.arange(E))

    def items(self, params_kn: np.ndarray, states_s6: np.ndarray, item_genotype: np.ndarray,
              item_state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns and steps of single episodes: genotype row ``item_genotype[i]`` from state row
        ``item_state[i]``, for every item i."""
        params_kn = np.ascontiguousarray(params_kn, dtype=np.float64)
        states_s6 = np.ascontiguousarray(states_s6, dtype=np.float64)
        item_genotype = np.ascontiguousarray(item_genotype, dtype=np.int64)
        item_state = np.ascontiguousarray(item_state, dtype=np.int64)
        assert params_kn.ndim == 2 and params_kn.shape[1] == self.nparams, (params_kn.shape, self.nparams)
        assert item_genotype.shape == item_state.shape
        if item_genotype.size:
            assert 0 <= item_genotype.min() and item_genotype.max() < params_kn.shape[0]
            assert 0 <= item_state.min() and item_state.max() < states_s6.shape[0]
        returns = np.empty(item_genotype.shape[0])
        steps = np.empty(item_genotype.shape[0], dtype=np.int64)
        rollout_items(self.constants, self.obs_index, self.obs_scale, self.spec, params_kn, states_s6,
                      item_genotype, item_state, self.max_steps, returns, steps)
        return returns, steps

    def batch(self, params_kn: np.ndarray, initial_states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-episode returns (K, E) and steps (K, E) of K genotypes.

        ``initial_states`` is (E, 6) (every genotype meets the same states, ``sameenvcond = 1``)
        or (K, E, 6).
        """
        params_kn = np.ascontiguousarray(params_kn, dtype=np.float64)
        assert params_kn.ndim == 2 and params_kn.shape[1] == self.nparams, (params_kn.shape, self.nparams)
        K = params_kn.shape[0]
        states = np.asarray(initial_states, dtype=np.float64)
        if states.ndim == 2:
            states = np.broadcast_to(states, (K,) + states.shape)
        assert states.shape[0] == K and states.shape[2] == 6, states.shape
        E = states.shape[1]
        returns, steps = self.items(params_kn, states.reshape(-1, 6), np.repeat(np.arange(K), E), np.arange(K * E))
        return returns.reshape(K, E), steps.reshape(K, E)
