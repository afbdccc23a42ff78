"""evorobotpy's networks compiled over lanes: one network update for L genotypes at once.

Lane l holds its own genotype and state; every array is lane-minor (row = weight or unit, column =
lane), and every loop over lanes is innermost, so that LLVM turns it into SIMD code (docs/lanes.md);
the only loop inside one, over a sum's senders, has a compile-time count and is unrolled. Each lane
performs the operations of :mod:`evoseed.policies.compiled` (and of the readable
:mod:`evoseed.policies.networks`) in the same order: every sum from its bias, sender by sender; the
logistic and evorobotpy's tanh give the reference's doubles, on evoseed's exp (docs/elementary.md):
:func:`evoseed.elementary.exp_small` or :func:`evoseed.elementary.exp_near` where they equal exp
(the LSTM's loops whose arguments are all small; tanh always; the logistic for z >= -44), exp itself
in a second pass over the few lanes beyond. So lane l's numbers are those of the scalar step,
whatever the other lanes hold; ``tests/test_lanes.py`` holds them equal.

The weights are the flat genotype (docs/networks.md section 2) as a column, ``weights[p, l]``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import literally, njit

from evoseed.elementary import NEAR_LIMIT, SMALL_LIMIT, exp_near, exp_small
from evoseed.policies import networks
from evoseed.policies.codes import ARCH_LSTM, ARCH_RECURRENT, CLIP_VALUE, LOGISTIC, TANH
from evoseed.policies.compiled import (S_AFUNCTION, S_ARCH, S_BIAS, S_CLIP, S_HIDDENS, S_INPUTS, S_NORMALIZE, S_OUT_TYPE,
                                       S_OUTPUTS, Layer, Senders)

_compile = njit(cache=True, error_model="numpy")
_logistic = njit(cache=True, error_model="numpy", inline="always")(networks.logistic)
_inline = njit(cache=True, error_model="numpy", inline="always")


@_inline
def _logistic_near(z):
    """networks.logistic(z) for z >= -NEAR_LIMIT (meaningless below: take networks.logistic there).
    Above NEAR_LIMIT e^-z < 2^-63 leaves 1 + e^-z = 1, so clamping -z there changes nothing."""
    u = -z
    u = -NEAR_LIMIT if u < -NEAR_LIMIT else u
    return 1.0 / (1.0 + exp_near(u))


@_inline
def _evo_tanh(z):
    """networks.evo_tanh(z), every z: below |z| <= 10 its e^-2z is within exp_near's range, beyond
    the result is +-1 whatever e holds."""
    e = exp_near(-2.0 * z)
    t = (1.0 - e) / (1.0 + e)
    return 1.0 if z > 10.0 else (-1.0 if z < -10.0 else t)


@_inline
def _logistic_small(z):
    """networks.logistic(z) for |z| <= SMALL_LIMIT (meaningless beyond)."""
    return 1.0 / (1.0 + exp_small(-z))


@_inline
def _evo_tanh_small(z):
    """networks.evo_tanh(z) for |z| <= SMALL_LIMIT / 2 (meaningless beyond)."""
    e = exp_small(-2.0 * z)
    return (1.0 - e) / (1.0 + e)


_CLIP = np.float32(CLIP_VALUE)


class NetLanes(NamedTuple):
    """A network over lanes, one column a lane: the weights (p, L), the float32 observations (I, L), the
    state (x, hidden, cell, h_prev, output, out_prev), the gate sums (4H, L) and the accumulator (L,)
    (:func:`new_lane_buffers` makes the last three)."""
    weights: np.ndarray
    observations: np.ndarray
    state: tuple
    z: np.ndarray
    acc: np.ndarray


@_compile
def new_lane_buffers(spec, lanes):
    """(x, hidden, cell, h_prev, output, out_prev), each (units, lanes), then the gate sums (4H, lanes)
    and one accumulator (lanes,): a network's state and scratch for ``lanes`` lanes."""
    I, H, O = spec[S_INPUTS], spec[S_HIDDENS], spec[S_OUTPUTS]
    h1, o1 = max(H, 1), max(O, 1)
    state = (np.zeros((I, lanes)), np.zeros((h1, lanes)), np.zeros((h1, lanes)), np.zeros((h1, lanes)),
             np.zeros((o1, lanes)), np.zeros((o1, lanes)))
    return state, np.zeros((max(4 * H, 1), lanes)), np.zeros(lanes)


@_compile
def reset_lane(state, lane):
    """Zero lane ``lane`` of the network state, as evorobotpy's resetNet does at an episode start."""
    for a in state:
        a[:, lane] = 0.0


@_compile
def move_lane(state, source, target):
    """Copy the network state of lane ``source`` into lane ``target``."""
    for a in state:
        a[:, target] = a[:, source]


@_compile
def set_inputs(spec, observations, norm, x, lanes):
    """x = float64 of the float32 observation, normalised (``normalize = 1``: float32((v - mean) /
    std)) and clipped (``clip = 1``) as :func:`evoseed.policies.compiled.policy_step` does."""
    normalize, clip = spec[S_NORMALIZE], spec[S_CLIP]
    for i in range(spec[S_INPUTS]):
        mean, std = norm[0, i], norm[1, i]
        for l in range(lanes):
            v = observations[i, l]
            v = np.float32((np.float64(v) - mean) / std) if normalize else v
            clipped = -_CLIP if v < -_CLIP else (_CLIP if v > _CLIP else v)
            x[i, l] = np.float64(clipped if clip else v)


@_inline
def _sum_into(acc, has_bias, weights, bias_row, inputs, recurrent, recurrent_inputs, lanes):
    """acc[l] = (bias or 0) + weights[row + j, l] * senders[j, l] for j = 0 .. nsenders - 1, then, if
    ``recurrent``, + weights[row_previous + j, l] * previous[j, l], in that order (the scalar loop's);
    ``inputs`` = :class:`evoseed.policies.compiled.Senders` (senders, nsenders, row) of this receiver,
    ``recurrent_inputs`` = (previous, nprevious, row_previous).

    The sender loops sit inside the lane loop: the callers pass the counts as compile-time constants
    (:func:`policy_step_lanes` takes the network's shape as literals), so LLVM unrolls them and
    vectorises over lanes with the sum in a register, one pass over the lanes per receiver."""
    senders, nsenders, row = inputs.values, inputs.count, inputs.row
    previous, nprevious, row_previous = recurrent_inputs.values, recurrent_inputs.count, recurrent_inputs.row
    for l in range(lanes):
        a = weights[bias_row, l] if has_bias else 0.0
        for j in range(nsenders):
            a += weights[row + j, l] * senders[j, l]
        if recurrent:
            for j in range(nprevious):
                a += weights[row_previous + j, l] * previous[j, l]
        acc[l] = a


@_compile
def _activate(kind, acc, out, r, lanes):
    """out[r, l] = activation of acc[l] (the kind's loop chosen outside the lanes)."""
    if kind == LOGISTIC:
        far = False
        for l in range(lanes):
            far |= acc[l] < -NEAR_LIMIT
        if far:  # rare: a lane needs exp's full range
            for l in range(lanes):
                out[r, l] = _logistic(acc[l])
        else:
            for l in range(lanes):
                out[r, l] = _logistic_near(acc[l])
    elif kind == TANH:
        for l in range(lanes):
            out[r, l] = _evo_tanh(acc[l])
    else:
        for l in range(lanes):
            out[r, l] = acc[l]


@_compile
def _layer(weights, layer, inputs, recurrent, recurrent_inputs, out, acc, lanes):
    """Receiver r = activation(bias + weights over ``inputs`` + weights over ``recurrent_inputs`` if
    ``recurrent``), as :func:`evoseed.policies.compiled._layer` (the same :class:`~evoseed.policies.compiled.Layer`
    and :class:`~evoseed.policies.compiled.Senders`), for every lane."""
    ins, recs = inputs, recurrent_inputs
    for r in range(layer.receivers):
        _sum_into(acc, layer.has_bias, weights, layer.bias_row + r, Senders(ins.values, ins.count, ins.row + r * ins.count),
                  recurrent, Senders(recs.values, recs.count, recs.row + r * recs.count), lanes)
        _activate(layer.kind, acc, out, r, lanes)


@_compile
def _lstm(spec, net, lanes, I, H, O):
    """The LSTM update of :class:`NetLanes` ``net``: every gate sum over [inputs, previous hidden] from 0, then
    the cells."""
    weights, z, acc = net.weights, net.z, net.acc
    x, hidden, cell, _, output, _ = net.state
    nbias, n = ((H + O) if spec[S_BIAS] else 0), I + H
    for q in range(4 * H):  # gate g = q // H of unit t = q % H, its I + H weights at nbias + (4 t + g) n
        base = nbias + (4 * (q % H) + q // H) * n
        _sum_into(z[q], False, weights, 0, Senders(x, I, base), True, Senders(hidden, H, base + I), lanes)
    for t in range(H):  # the gates in place of their sums, then the cell
        f, i, o, g = t, H + t, 2 * H + t, 3 * H + t
        far, small = False, True  # some lane needs exp's full range / every lane's arguments are small
        for l in range(lanes):
            far |= (z[f, l] + 1.0 < -NEAR_LIMIT) | (z[i, l] < -NEAR_LIMIT) | (z[o, l] < -NEAR_LIMIT)
            small &= ((abs(z[f, l] + 1.0) <= SMALL_LIMIT) & (abs(z[i, l]) <= SMALL_LIMIT)
                      & (abs(z[o, l]) <= SMALL_LIMIT) & (abs(z[g, l]) <= 0.5 * SMALL_LIMIT))
        if small:  # the usual case: every e^x from 3 rungs
            for l in range(lanes):
                z[f, l] = _logistic_small(z[f, l] + 1.0)
                z[i, l] = _logistic_small(z[i, l])
                z[o, l] = _logistic_small(z[o, l])
                z[g, l] = _evo_tanh_small(z[g, l])
        elif far:  # rare: a lane's gate needs exp's full range
            for l in range(lanes):
                z[f, l] = _logistic(z[f, l] + 1.0)
                z[i, l] = _logistic(z[i, l])
                z[o, l] = _logistic(z[o, l])
                z[g, l] = _evo_tanh(z[g, l])
        else:
            for l in range(lanes):
                z[f, l] = _logistic_near(z[f, l] + 1.0)
                z[i, l] = _logistic_near(z[i, l])
                z[o, l] = _logistic_near(z[o, l])
                z[g, l] = _evo_tanh(z[g, l])
        small = True
        for l in range(lanes):
            c = cell[t, l] * z[f, l] + z[g, l] * z[i, l]
            cell[t, l] = c
            small &= abs(c) <= 0.5 * SMALL_LIMIT
        if small:
            for l in range(lanes):
                hidden[t, l] = _evo_tanh_small(cell[t, l]) * z[o, l]
        else:
            for l in range(lanes):
                hidden[t, l] = _evo_tanh(cell[t, l]) * z[o, l]
    _layer(weights, Layer(spec[S_BIAS], H, O, spec[S_OUT_TYPE]), Senders(hidden, H, nbias + H * 4 * n), False,
           Senders(output, O, 0), output, acc, lanes)


@_compile
def policy_step_lanes(spec, norm, net, lanes, inputs, hiddens, outputs):
    """One network update of :class:`NetLanes` ``net`` in the first ``lanes`` lanes on their float32
    ``net.observations`` (inputs, lanes); the outputs are ``net.state[4]``. The caller has checked that the
    observations are finite.

    ``inputs``, ``hiddens``, ``outputs`` are the spec's unit counts, taken as compile-time constants:
    numba compiles this step once per network shape, with the sums' sender loops unrolled."""
    I, H, O = literally(inputs), literally(hiddens), literally(outputs)
    weights, acc = net.weights, net.acc
    x, hidden, cell, h_prev, output, out_prev = net.state
    set_inputs(spec, net.observations, norm, x, lanes)
    has_bias = spec[S_BIAS]
    if spec[S_ARCH] == ARCH_LSTM:
        _lstm(spec, net, lanes, I, H, O)
        return
    w_ih = (H + O) if has_bias else 0
    elman = spec[S_ARCH] == ARCH_RECURRENT
    if H == 0:  # feed-forward, inputs straight to outputs
        _layer(weights, Layer(has_bias, 0, O, spec[S_OUT_TYPE]), Senders(x, I, w_ih), False, Senders(out_prev, O, 0),
               output, acc, lanes)
        return
    if elman:  # the previous state, as the scalar step keeps it
        for j in range(H):
            for l in range(lanes):
                h_prev[j, l] = hidden[j, l]
        for j in range(O):
            for l in range(lanes):
                out_prev[j, l] = output[j, l]
    w_hh = w_ih + H * I
    _layer(weights, Layer(has_bias, 0, H, spec[S_AFUNCTION]), Senders(x, I, w_ih), elman, Senders(h_prev, H, w_hh), hidden,
           acc, lanes)
    w_ho = w_hh + H * H if elman else w_hh
    _layer(weights, Layer(has_bias, H, O, spec[S_OUT_TYPE]), Senders(hidden, H, w_ho), elman,
           Senders(out_prev, O, w_ho + O * H), output, acc, lanes)
