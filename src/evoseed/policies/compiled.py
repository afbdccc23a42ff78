"""evorobotpy's networks compiled with numba: the one policy step every compiled rollout calls.

The code mirrors :mod:`evoseed.policies.networks` operation for operation (same layout, same order
of every sum, evorobotpy's tanh from that module itself), so a compiled rollout gives the numbers
of the readable reference; ``tests/test_rollouts.py`` holds them equal. See docs/networks.md.

A network reaches compiled code as a small int64 *spec* vector (:func:`network_spec`), the floats its
action needs as a *constants* vector (:func:`action_constants`: noise range, bins' low and high), its state
and scratch as seven float64 buffers (x, hidden, cell, h_prev, output, out_prev, gate sums): seven
arrays of their own (:func:`new_buffers`, for a compiled rollout: the compiler then knows they do not
overlap; views of one array made the double-pole rollout about 10% slower) or views of one *work* array (:func:`work_size`,
:func:`buffers`: one argument for a call from Python each step), and an LSTM's gate weights
re-packed sender-major (:func:`pack_lstm`) once per genotype.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from evoseed.elementary import exp
from evoseed.policies import networks
from evoseed.policies.codes import (ARCH_FULLY_RECURRENT, ARCH_LSTM, ARCH_RECURRENT, BINARY, BINS_NOISE, CLIP_VALUE,
                                    LOGISTIC, NOISE_FIXED, NOISE_NONE, TANH)

# Layout of the network spec vector (S_OUTPUTS counts output units: nbins per action; S_HIDDENS all hidden
# units; S_NLAYERS the hidden layers, whose sizes follow from S_LAYERS on, input side first).
(S_ARCH, S_INPUTS, S_HIDDENS, S_OUTPUTS, S_BIAS, S_AFUNCTION, S_OUT_TYPE, S_CLIP, S_NORMALIZE, S_NOISE,
 S_NBINS, S_NLAYERS, S_LAYERS) = range(13)
# Layout of the action constants vector (``action_consts``: A_*; the physics constants are C_*, evoseed.envs.physics).
A_NOISE_RANGE, A_LOW, A_HIGH = range(3)
_CLIP = np.float32(CLIP_VALUE)


def network_spec(network) -> np.ndarray:
    """The int64 spec vector of a :class:`evoseed.policies.Network` (its length grows with the hidden layers,
    its type does not: one compiled step for every depth)."""
    return np.array([network.architecture, network.ninputs, network.nhiddens, network.noutputs,
                     int(network.bias), network.afunction, network.out_type, int(network.clip),
                     int(network.normalize), network.action_noise, network.nbins, len(network.layers),
                     *network.layers], dtype=np.int64)


def action_constants(network) -> np.ndarray:
    """The float64 constants :func:`action_output` reads: action_noise_range, then the bins' low and high."""
    return np.array([network.action_noise_range, *network.bins_range], dtype=np.float64)


def normalization(network) -> np.ndarray:
    """The (2, I) float64 array the compiled step normalises with: mean, then std."""
    return np.ascontiguousarray(np.stack([network.mean, network.std]))


def work_size(spec: np.ndarray) -> int:
    """Length of the work array of a network: inputs, hidden, cell, previous hidden, outputs,
    previous outputs, gate sums (see :func:`buffers`)."""
    I, H, O = int(spec[S_INPUTS]), int(spec[S_HIDDENS]), int(spec[S_OUTPUTS])
    return I + 3 * max(H, 1) + 2 * max(O, 1) + max(4 * H, 1)


def packed_weights(spec: np.ndarray) -> np.ndarray:
    """The buffer :func:`pack_lstm` fills ((I + H, 4H) for an LSTM; a dummy otherwise)."""
    I, H = int(spec[S_INPUTS]), int(spec[S_HIDDENS])
    return np.zeros((I + H, 4 * H)) if spec[S_ARCH] == ARCH_LSTM else np.zeros((1, 1))


# The reference path's own activation functions, compiled: one definition for both paths.
_logistic = njit(cache=True, error_model="numpy", inline="always")(networks.logistic)
_evo_tanh = njit(cache=True, error_model="numpy", inline="always")(networks.evo_tanh)
_binary = njit(cache=True, error_model="numpy", inline="always")(networks.binary)
_strongest_bin = njit(cache=True, error_model="numpy", inline="always")(networks.strongest_bin)
_bin_value = njit(cache=True, error_model="numpy", inline="always")(networks.bin_value)


@njit(cache=True, error_model="numpy", inline="always")
def _activate(kind, z):
    if kind == LOGISTIC:
        return _logistic(z)
    if kind == TANH:
        return _evo_tanh(z)
    if kind == BINARY:
        return _binary(z)
    return z


@njit(cache=True, error_model="numpy")
def new_buffers(spec):
    """Seven arrays of their own: (x, hidden, cell, h_prev, output, out_prev, z)."""
    I, H, O = spec[S_INPUTS], spec[S_HIDDENS], spec[S_OUTPUTS]
    h1, o1 = max(H, 1), max(O, 1)
    return (np.zeros(I), np.zeros(h1), np.zeros(h1), np.zeros(h1), np.zeros(o1), np.zeros(o1),
            np.zeros(max(4 * H, 1)))


@njit(cache=True, error_model="numpy", inline="always")
def buffers(spec, work):
    """Views of ``work``: (x, hidden, cell, h_prev, output, out_prev, z)."""
    I, H, O = spec[S_INPUTS], spec[S_HIDDENS], spec[S_OUTPUTS]
    h1, o1 = max(H, 1), max(O, 1)
    a = I
    b = a + h1
    c = b + h1
    d = c + h1
    e = d + o1
    f = e + o1
    return work[0:a], work[a:b], work[b:c], work[c:d], work[d:e], work[e:f], work[f:f + max(4 * H, 1)]


class Layer(NamedTuple):
    """A layer of receivers: whether they have biases, the index of receiver 0's bias (receiver r's at
    ``bias_row + r``), how many receivers, their activation (codes)."""
    has_bias: int
    bias_row: int
    receivers: int
    kind: int


class Senders(NamedTuple):
    """The units a layer's receivers sum over: their ``values`` (units first), how many (``count``), and
    the index of receiver 0's first weight on them (receiver r's ``count`` weights start at ``row + r * count``)."""
    values: np.ndarray
    count: int
    row: int


@njit(cache=True, error_model="numpy", inline="always")
def _layer(p, layer, inputs, recurrent, recurrent_inputs, out):
    """Receiver r = activation(bias + weights over ``inputs`` + weights over ``recurrent_inputs`` if
    ``recurrent``), each sum from the bias, sender by sender (evorobotpy's order); ``layer``: :class:`Layer`,
    ``inputs`` and ``recurrent_inputs``: :class:`Senders` (their weights in ``p``)."""
    has_bias, bias_base, kind = layer.has_bias, layer.bias_row, layer.kind
    senders, nsenders, w_in = inputs.values, inputs.count, inputs.row
    previous, nprevious, w_rec = recurrent_inputs.values, recurrent_inputs.count, recurrent_inputs.row
    for r in range(layer.receivers):
        z = p[bias_base + r] if has_bias else 0.0
        for j in range(nsenders):
            z += p[w_in + r * nsenders + j] * senders[j]
        if recurrent:
            for j in range(nprevious):
                z += p[w_rec + r * nprevious + j] * previous[j]
        out[r] = _activate(kind, z)


@njit(cache=True, error_model="numpy", inline="always")
def _outputs(spec, p, pos, senders, nsenders, output, recurrent_outputs, out_prev):
    """Output layer over ``senders`` (the hidden units, or the inputs of a feed-forward net without
    them), plus the previous outputs for Elman; the output biases follow the hidden ones, at index H."""
    H, O = spec[S_HIDDENS], spec[S_OUTPUTS]
    _layer(p, Layer(spec[S_BIAS], H, O, spec[S_OUT_TYPE]), Senders(senders, nsenders, pos), recurrent_outputs,
           Senders(out_prev, O, pos + O * nsenders), output)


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
def _lstm_step(spec, p, packed_sq, views):
    """LSTM update with the packed gate weights (see :func:`pack_lstm`); ``views``: the seven buffers."""
    x, hidden, cell, _, output, out_prev, z = views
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
    _outputs(spec, p, nbias + H * 4 * (I + H), hidden, H, output, False, out_prev)


@njit(cache=True, error_model="numpy", inline="always")
def _keep_previous(H, O, hidden, output, h_prev, out_prev):
    """Copy this step's hidden and output activations before the update overwrites them."""
    for j in range(H):
        h_prev[j] = hidden[j]
    for j in range(O):
        out_prev[j] = output[j]


@njit(cache=True, error_model="numpy")
def _feedforward_or_elman_step(spec, p, x, hidden, output, h_prev, out_prev):
    """One update of a feed-forward network (one hidden layer at most) or an Elman network on float64 inputs ``x``."""
    I, H, O = spec[S_INPUTS], spec[S_HIDDENS], spec[S_OUTPUTS]
    has_bias = spec[S_BIAS]
    w_ih = (H + O) if has_bias else 0
    if H == 0:  # feed-forward, inputs straight to outputs
        _outputs(spec, p, w_ih, x, I, output, False, out_prev)
        return
    elman = spec[S_ARCH] == ARCH_RECURRENT
    if elman:
        _keep_previous(H, O, hidden, output, h_prev, out_prev)
    w_hh = w_ih + H * I
    _layer(p, Layer(has_bias, 0, H, spec[S_AFUNCTION]), Senders(x, I, w_ih), elman, Senders(h_prev, H, w_hh), hidden)
    _outputs(spec, p, w_hh + H * H if elman else w_hh, hidden, H, output, elman, out_prev)


@njit(cache=True, error_model="numpy")
def _layered_step(spec, p, x, hidden, output):
    """A feed-forward network of several hidden layers (evorobotpy2's, docs/networks.md section 16), their sizes
    from :data:`S_LAYERS` on: the layers sit one after the other in ``hidden``, each over the one before (the
    first over ``x``), their weight blocks in the same order after the biases, the output block last. One
    compiled loop for any number of layers."""
    I, O = spec[S_INPUTS], spec[S_OUTPUTS]
    has_bias, kind = spec[S_BIAS], spec[S_AFUNCTION]
    w = (spec[S_HIDDENS] + O) if has_bias else 0
    n = spec[S_LAYERS]
    _layer(p, Layer(has_bias, 0, n, kind), Senders(x, I, w), False, Senders(x, 0, w), hidden)
    w += n * I
    first = 0  # the previous layer's first unit
    for l in range(1, spec[S_NLAYERS]):
        m = spec[S_LAYERS + l]
        _layer(p, Layer(has_bias, first + n, m, kind), Senders(hidden[first:], n, w), False, Senders(x, 0, w),
               hidden[first + n:])
        w += m * n
        first, n = first + n, m
    _outputs(spec, p, w, hidden[first:], n, output, False, output)


@njit(cache=True, error_model="numpy")
def _fully_recurrent_step(spec, p, x, hidden, output, h_prev, out_prev):
    """``architecture = 2``: every hidden and output unit over [x, previous hidden, previous outputs],
    from its bias, sender by sender (:class:`evoseed.policies.networks.FullyRecurrent`)."""
    I, H, O = spec[S_INPUTS], spec[S_HIDDENS], spec[S_OUTPUTS]
    has_bias = spec[S_BIAS]
    n = I + H + O
    w = (H + O) if has_bias else 0
    _keep_previous(H, O, hidden, output, h_prev, out_prev)
    for r in range(H + O):
        base = w + r * n
        z = p[r] if has_bias else 0.0
        for i in range(I):
            z += p[base + i] * x[i]
        for j in range(H):
            z += p[base + I + j] * h_prev[j]
        for j in range(O):
            z += p[base + I + H + j] * out_prev[j]
        if r < H:
            hidden[r] = _activate(spec[S_AFUNCTION], z)
        else:
            output[r - H] = _activate(spec[S_OUT_TYPE], z)


@njit(cache=True, error_model="numpy", inline="always")
def reset_state(views):
    """Zero the network's state, as evorobotpy's resetNet does at each episode start."""
    for a in views:
        a[:] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def policy_step(spec, params, packed, obs, views, norm, stats, collect):
    """One network update on observation ``obs``: cast to float32, normalise (``normalize = 1``:
    float32((x - mean) / std), ``norm`` = (mean, std)), clip (``clip = 1``), widen to float64, run
    the architecture. ``views`` are the seven buffers; the outputs are ``views[4]``. With ``collect``
    the raw observation is added to ``stats`` = [sum (I), sum of squares (I), count].

    Returns False (and leaves the network and ``stats`` as they were) if an observation is not finite.
    """
    x, hidden, cell, h_prev, output, out_prev, z = views
    for i in range(spec[S_INPUTS]):
        v = np.float32(obs[i])
        if not math.isfinite(v):
            return False
        if spec[S_NORMALIZE]:
            v = np.float32((np.float64(v) - norm[0, i]) / norm[1, i])
        if spec[S_CLIP]:
            if v < -_CLIP:
                v = -_CLIP
            elif v > _CLIP:
                v = _CLIP
        x[i] = np.float64(v)
    if collect:
        collect_observation(spec[S_INPUTS], obs, stats)
    if spec[S_ARCH] == ARCH_LSTM:
        _lstm_step(spec, params, packed, views)
    elif spec[S_ARCH] == ARCH_FULLY_RECURRENT:
        _fully_recurrent_step(spec, params, x, hidden, output, h_prev, out_prev)
    elif spec[S_NLAYERS] > 1:
        _layered_step(spec, params, x, hidden, output)
    else:
        _feedforward_or_elman_step(spec, params, x, hidden, output, h_prev, out_prev)
    return True


@njit(cache=True, error_model="numpy")
def collect_observation(n, obs, stats):
    """stats[:n] += x, stats[n:2n] += x * x, stats[2n] += 1, x the raw float32 observation widened
    (evorobotpy's collection, docs/evorobotpy_policy.md section 3.1)."""
    for i in range(n):
        v = np.float64(np.float32(obs[i]))
        stats[i] += v
        stats[n + i] += v * v
    stats[2 * n] += 1.0


def stats_size(spec: np.ndarray) -> int:
    """Values of one episode's observation statistics: sum, sum of squares, count."""
    return 2 * int(spec[S_INPUTS]) + 1



@njit(cache=True, error_model="numpy")
def seed_action_noise(seed):
    """Start the action noise of an episode: numba's Mersenne Twister, the numbers of
    ``numpy.random.RandomState(seed).standard_normal`` (the readable path's)."""
    np.random.seed(seed)


@njit(cache=True, error_model="numpy", inline="always")
def n_actions(spec):
    """The number of actions: output units over ``nbins``."""
    return spec[S_OUTPUTS] // spec[S_NBINS]


@njit(cache=True, error_model="numpy", inline="always")
def action_output(spec, params, output, k, action_consts):
    """Action k as evorobotpy's float32 action vector holds it (lib/evonet.cpp ``updateNet``): the
    activation of output k plus, with action noise, one N(0, 1) draw times ``action_noise_range``
    (mode 1) or exp(p_k) (mode 2, p_k evolved); with ``nbins > 1`` the value of action k's strongest bin
    in [low, high] (``action_consts``, :func:`action_constants`), plus 0.01 times a draw with mode 1 only."""
    B = spec[S_NBINS]
    if B > 1:
        a = np.float32(_bin_value(_strongest_bin(output, k * B, B), B, action_consts[A_LOW], action_consts[A_HIGH]))
        if spec[S_NOISE] == NOISE_FIXED:
            a = np.float32(np.float64(a) + np.random.standard_normal() * BINS_NOISE)
        return np.float64(a)
    if spec[S_NOISE] == NOISE_NONE:
        return np.float64(np.float32(output[k]))
    if spec[S_NOISE] == NOISE_FIXED:
        scale = action_consts[A_NOISE_RANGE]
    else:
        scale = exp(params[params.shape[0] - spec[S_OUTPUTS] + k])
    return np.float64(np.float32(output[k] + np.random.standard_normal() * scale))
