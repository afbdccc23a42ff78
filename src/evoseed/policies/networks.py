"""evorobotpy's policy networks (``lib/evonet.cpp``) in plain Python: the readable reference.

Parameters form one flat float64 vector in evorobotpy's layout (docs/networks.md): with
``bias``, one bias per hidden unit then one per output unit; then the connection blocks, each stored
receiver by receiver, sender by sender. With ``nbins = B > 1`` every action has B output units and
the action is read from them (docs/networks.md section 12). Every weighted sum is accumulated in that same order,
starting from the bias, exactly as evorobotpy's C++ does, so that the compiled kernel
(:mod:`evoseed.policies.compiled`) can be held equal to this code number for number.

These classes are slow (a Python loop per weight) on purpose: they are the definition the fast
path is tested against. The rollouts (:mod:`evoseed.rollouts`) evaluate genotypes in bulk.
"""

from __future__ import annotations

import math

import numpy as np

from evoseed.elementary import exp
from evoseed.policies.codes import (ARCH_FEED_FORWARD, ARCH_FULLY_RECURRENT, ARCH_LSTM, ARCH_RECURRENT, BINARY,
                                    BINS_NOISE, CLIP_VALUE, LINEAR, LOGISTIC, NOISE_EVOLVED, NOISE_FIXED, NOISE_NONE,
                                    TANH)


def logistic(z: float) -> float:
    """1 / (1 + e^-z), with evoseed's own exp (docs/elementary.md) on every path."""
    return 1.0 / (1.0 + exp(-z))


def evo_tanh(z: float) -> float:
    """evorobotpy's tanh: exactly +-1 beyond |z| > 10, else (1 - e^-2z) / (1 + e^-2z); written
    as selects (no branch), so that a compiled loop over lanes vectorises."""
    e = exp(-2.0 * z)
    t = (1.0 - e) / (1.0 + e)
    return 1.0 if z > 10.0 else (-1.0 if z < -10.0 else t)


def binary(z: float) -> float:
    """evorobotpy's binary unit (lib/evonet.cpp ``updateNet``, neuron type 4): +1 if the net input is
    >= 0.5, else -1 (NaN too); the threshold applies to the raw net input."""
    return 1.0 if z >= 0.5 else -1.0


ACTIVATIONS = {LOGISTIC: logistic, TANH: evo_tanh, LINEAR: lambda z: z, BINARY: binary}


def activate(kind: int, z: float) -> float:
    return ACTIVATIONS[kind](z)


def strongest_bin(units, start: int, nbins: int) -> int:
    """The bin an action takes (lib/evonet.cpp ``updateNet``): of ``units[start:start + nbins]`` the first
    with the highest activation, scanned from -9999 with a strict ``>``; -1 if none exceeds -9999."""
    best, index = -9999.0, -1
    for j in range(nbins):
        if units[start + j] > best:
            best, index = units[start + j], j
    return index


def bin_value(index: int, nbins: int, low: float, high: float) -> float:
    """The action of bin ``index`` (lib/evonet.cpp ``updateNet``): 1 / (nbins - 1) * index * (high - low)
    + low, in float64 and in that order."""
    return 1.0 / (nbins - 1.0) * index * (high - low) + low


def weighted_sum(start: float, weights, senders) -> float:
    """start + w0*s0 + w1*s1 + ..., accumulated left to right (evorobotpy's order)."""
    total = start
    for w, s in zip(weights, senders):
        total += w * s
    return total


class Network:
    """Shared interface: ``nparams``, ``set_params(flat)``, ``reset()``, ``act(obs)``.

    Subclasses list their connection blocks (:meth:`connection_blocks`) as (name, receivers,
    senders, xavier fan-in) tuples, in genotype order; the biases (if any) come before them; and
    update ``hidden`` and ``output`` from the inputs (:meth:`_update`).

    ``noutputs`` (the argument) is the number of actions, ``nactions``; the network has
    ``noutputs = nactions * nbins`` output units, ``nbins`` consecutive ones per action, read as an
    action in ``bins_range`` = (low, high) (lib/evonet.cpp constructor and ``updateNet``).

    ``layers`` gives the sizes of the hidden layers, input side first, summing to ``nhiddens``: by default
    one layer of ``nhiddens`` (none if 0). Only :class:`FeedForward` takes more than one (evorobotpy2's
    multi-layer network, docs/networks.md section 16); ``hidden`` then holds every layer's units in order.
    """

    architecture: int = -1
    multilayer = False  # whether the architecture can have several hidden layers (feed-forward only)

    def __init__(self, ninputs: int, nhiddens: int, noutputs: int, bias: bool = True,
                 afunction: int = TANH, out_type: int = TANH, clip: bool = False, normalize: bool = False,
                 action_noise: int = 0, action_noise_range: float = 0.01, nbins: int = 1,
                 bins_range: tuple[float, float] = (-1.0, 1.0), layers: tuple[int, ...] | None = None):
        self.nbins, self.nactions = int(nbins), int(noutputs)
        if self.nbins < 1:
            raise ValueError(f"nbins must be >= 1, got {nbins}")
        self.ninputs, self.nhiddens, self.noutputs = int(ninputs), int(nhiddens), self.nactions * self.nbins
        self.bins_range = (float(bins_range[0]), float(bins_range[1]))
        self.bias = bool(bias)
        self.afunction, self.out_type = int(afunction), int(out_type)
        self.clip = bool(clip)
        self.normalize = bool(normalize)
        self.action_noise, self.action_noise_range = int(action_noise), float(action_noise_range)
        self.nbiases = (self.nhiddens + self.noutputs) if self.bias else 0
        self.layers = self._hidden_layers(layers)
        self.blocks = self._connection_blocks()
        # action_noise = 2: one evolved log standard deviation per output, after every block
        self.nnoise = self.noutputs if self.action_noise == NOISE_EVOLVED else 0
        self.nparams = self.nbiases + sum(self._block_size(b) for b in self.blocks) + self.nnoise
        self.set_params(np.zeros(self.nparams))
        self.set_normalization(np.zeros(self.ninputs), np.ones(self.ninputs))
        self.reset()

    def set_normalization(self, mean, std) -> None:
        """The observation's running mean and standard deviation (``normalize = 1``, docs/evorobotpy_policy.md
        section 3): each input becomes float32((x - mean) / std) before the clip."""
        self.mean = np.array(mean, dtype=np.float64).reshape(self.ninputs)
        self.std = np.array(std, dtype=np.float64).reshape(self.ninputs)

    @staticmethod
    def connection_blocks(I: int, H: int, O: int) -> list[tuple[str, int, int, int]]:
        """(name, receivers, senders, xavier fan-in) of each connection block, in genotype order."""
        raise NotImplementedError

    def _connection_blocks(self) -> list[tuple[str, int, int, int]]:
        """This network's blocks (:meth:`connection_blocks` of its sizes)."""
        return self.connection_blocks(self.ninputs, self.nhiddens, self.noutputs)

    def _hidden_layers(self, layers) -> tuple[int, ...]:
        """``layers`` checked against ``nhiddens`` (default: one layer of nhiddens units, none if 0)."""
        default = (self.nhiddens,) if self.nhiddens else ()
        if layers is None:
            return default
        layers = tuple(int(n) for n in layers)
        if sum(layers) != self.nhiddens or (layers and min(layers) < 1):
            raise ValueError(f"hidden layers {layers}: expected sizes >= 1 that sum to nhiddens = {self.nhiddens}")
        if len(layers) > 1 and not self.multilayer:
            raise ValueError(f"hidden layers {layers}: a {type(self).__name__} network has one hidden layer at most "
                             f"(lib/evonet.cpp forces nlayers to 1 for every architecture but feed-forward)")
        return layers

    def _block_size(self, block) -> int:
        _, receivers, senders, _ = block
        return receivers * senders

    def set_params(self, flat) -> None:
        flat = np.asarray(flat, dtype=np.float64)
        if flat.shape != (self.nparams,):
            raise ValueError(f"expected {self.nparams} parameters, got shape {flat.shape}")
        self.params = flat.copy()
        self._unpack()

    def _unpack(self) -> None:
        """Split the flat vector into bias lists and per-block nested weight lists."""
        p = self.params.tolist()
        self.hidden_bias = p[: self.nhiddens] if self.bias else [0.0] * self.nhiddens
        self.output_bias = p[self.nhiddens: self.nbiases] if self.bias else [0.0] * self.noutputs
        pos = self.nbiases
        self.weights = {}
        for block in self.blocks:
            name, receivers, senders, _ = block
            size = self._block_size(block)
            flat = p[pos: pos + size]
            per_receiver = size // receivers if receivers else 0
            self.weights[name] = [flat[r * per_receiver:(r + 1) * per_receiver] for r in range(receivers)]
            pos += size

    def reset(self) -> None:
        """Zero the recurrent state, as evorobotpy's resetNet does at each episode start."""
        self.hidden = [0.0] * self.nhiddens
        self.output = [0.0] * self.noutputs

    def _inputs(self, obs) -> list[float]:
        obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        if obs.shape != (self.ninputs,):
            raise ValueError(f"expected {self.ninputs} observations, got shape {obs.shape}")
        if self.normalize:
            obs = ((obs.astype(np.float64) - self.mean) / self.std).astype(np.float32)
        if self.clip:
            obs = np.clip(obs, np.float32(-CLIP_VALUE), np.float32(CLIP_VALUE))
        return [float(v) for v in obs]

    @property
    def noise_draws(self) -> int:
        """N(0, 1) draws the action noise takes a step: one per action; none without noise, and none
        with bins and ``action_noise = 2``, which evorobotpy leaves noise-free (lib/evonet.cpp ``updateNet``)."""
        if self.action_noise == NOISE_NONE or (self.nbins > 1 and self.action_noise == NOISE_EVOLVED):
            return 0
        return self.nactions

    def noisy_action(self, standard_normals) -> np.ndarray:
        """The float32 action of the last :meth:`act` with action noise added (lib/evonet.cpp ``updateNet``):
        to each output's activation ``action_noise_range`` (mode 1) or exp(p_k) (mode 2) times the given
        N(0, 1) draws; with bins, 0.01 times the draw (mode 1 only) added to the action once stored as float32."""
        values = self.action_values()
        if self.nbins > 1:
            if self.action_noise != NOISE_FIXED:
                return np.array(values, dtype=np.float32)
            return np.array([float(np.float32(v)) + float(z) * BINS_NOISE for v, z in zip(values, standard_normals)],
                            dtype=np.float32)
        if self.action_noise == NOISE_FIXED:
            scale = [self.action_noise_range] * self.noutputs
        else:
            scale = [exp(p) for p in self.params[self.nparams - self.nnoise:].tolist()]
        return np.array([o + float(z) * s for o, z, s in zip(values, standard_normals, scale)], dtype=np.float32)

    def act(self, obs) -> np.ndarray:
        """One network update; returns the action vector as float32 (evorobotpy's): the outputs, or with
        ``nbins > 1`` each action's bin value (:meth:`action_values`)."""
        self._update(self._inputs(obs))
        return np.array(self.action_values(), dtype=np.float32)

    def _update(self, x: list[float]) -> None:
        """Compute ``hidden`` and ``output`` for this step's inputs ``x``."""
        raise NotImplementedError

    def action_values(self) -> list[float]:
        """The float64 action values of the current outputs: the output activations, or with bins the value
        of each action's strongest bin (:func:`strongest_bin`, :func:`bin_value`)."""
        if self.nbins == 1:
            return list(self.output)
        low, high = self.bins_range
        B = self.nbins
        return [bin_value(strongest_bin(self.output, k * B, B), B, low, high) for k in range(self.nactions)]

    def _outputs_from(self, hidden: list[float], previous_output: list[float] | None = None) -> None:
        out = []
        for k in range(self.noutputs):
            z = weighted_sum(self.output_bias[k], self.weights["hidden->output"][k], hidden)
            if previous_output is not None:
                z = weighted_sum(z, self.weights["output->output"][k], previous_output)
            out.append(activate(self.out_type, z))
        self.output = out

    def xavier_init(self, rng: np.random.Generator) -> np.ndarray:
        """evorobotpy's ``winit = 0``: biases 0, each block normal with std sqrt(2/(fan_in+fan_out))."""
        parts = [np.zeros(self.nbiases)]
        for block in self.blocks:
            _, receivers, _, fan_in = block
            std = math.sqrt(2.0 / (fan_in + receivers))
            parts.append(rng.standard_normal(self._block_size(block)) * std)
        return np.concatenate(parts + [np.zeros(self.nnoise)])

    def normc_init(self, rng: np.random.Generator) -> np.ndarray:
        """evorobotpy's ``winit = 1`` (the normalised columns of Salimans et al. 2017): biases 0; each
        receiver's incoming weights in a block drawn N(0, 1) and scaled to norm 1, or to 0.01 in the last
        connection block when the outputs are linear (docs/evorobotpy_policy.md section 5)."""
        parts = [np.zeros(self.nbiases)]
        for index, block in enumerate(self.blocks):
            _, receivers, _, _ = block
            w = rng.standard_normal(self._block_size(block)).reshape(receivers, -1)
            norm = 0.01 if (self.out_type == LINEAR and index == len(self.blocks) - 1) else 1.0
            parts.append((w * (norm / np.sqrt(np.square(w).sum(axis=1, keepdims=True)))).reshape(-1))
        return np.concatenate(parts + [np.zeros(self.nnoise)])

    def uniform_init(self, rng: np.random.Generator, wrange: float) -> np.ndarray:
        """evorobotpy's ``winit = 2``: biases 0, every weight uniform in [-wrange, wrange]."""
        weights = rng.uniform(-wrange, wrange, self.nparams - self.nbiases - self.nnoise)
        return np.concatenate([np.zeros(self.nbiases), weights, np.zeros(self.nnoise)])


class FeedForward(Network):
    """``architecture = 0``: inputs -> hidden layers (afunction) -> outputs (out_type), each layer over the
    one before; no hidden layer if nhiddens = 0. Several layers are evorobotpy2's (lib/evonet.cpp
    ``initNetArchitecture``): one connection block per layer, in order, the output block last."""

    architecture = ARCH_FEED_FORWARD
    multilayer = True

    @staticmethod
    def connection_blocks(I, H, O):
        return FeedForward.layered_blocks(I, (H,) if H else (), O)

    @staticmethod
    def layered_blocks(I: int, layers: tuple[int, ...], O: int) -> list[tuple[str, int, int, int]]:
        """The blocks of a chain input -> layers -> output (the neighbours of a feed-forward connection block
        are update blocks, so xavier's fan-in is the block's senders)."""
        hidden = ["hidden"] if len(layers) == 1 else [f"hidden{l + 1}" for l in range(len(layers))]
        names, sizes = ["input", *hidden, "output"], [I, *layers, O]
        return [(f"{names[l]}->{names[l + 1]}", sizes[l + 1], sizes[l], sizes[l]) for l in range(len(sizes) - 1)]

    def _connection_blocks(self):
        return self.layered_blocks(self.ninputs, self.layers, self.noutputs)

    def _update(self, x):
        senders, hidden = x, []
        for name, receivers, _, _ in self.blocks[:-1]:
            first, w = len(hidden), self.weights[name]
            senders = [activate(self.afunction, weighted_sum(self.hidden_bias[first + t], w[t], senders))
                       for t in range(receivers)]
            hidden += senders
        self.hidden = hidden
        w = self.weights[self.blocks[-1][0]]
        self.output = [activate(self.out_type, weighted_sum(b, w[k], senders)) for k, b in enumerate(self.output_bias)]


class Recurrent(Network):
    """``architecture = 1`` (Elman): hidden units also see the previous hidden state, outputs
    also see the previous outputs (evorobotpy's output->output block)."""

    architecture = ARCH_RECURRENT

    @staticmethod
    def connection_blocks(I, H, O):
        # evorobotpy adds the sender count of a neighbouring block with the same receivers to fan-in.
        return [("input->hidden", H, I, I + H), ("hidden->hidden", H, H, H + I),
                ("hidden->output", O, H, H + O), ("output->output", O, O, O + H)]

    def _update(self, x):
        previous_hidden, previous_output = self.hidden, self.output
        hidden = []
        for t in range(self.nhiddens):
            z = weighted_sum(self.hidden_bias[t], self.weights["input->hidden"][t], x)
            z = weighted_sum(z, self.weights["hidden->hidden"][t], previous_hidden)
            hidden.append(activate(self.afunction, z))
        self.hidden = hidden
        self._outputs_from(hidden, previous_output)


class FullyRecurrent(Network):
    """``architecture = 2`` (lib/evonet.cpp ``initNetArchitecture``, netType 2): one connection block in
    which every hidden and output unit receives every unit, [inputs (this step), hidden, outputs (the
    previous step)], self-connections included; then hidden (``afunction``) and output (``out_type``)
    units are updated together. nhiddens = 0 leaves outputs that see the inputs and the previous outputs."""

    architecture = ARCH_FULLY_RECURRENT

    @staticmethod
    def connection_blocks(I, H, O):
        return [("all->hidden+output", H + O, I + H + O, I + H + O)]

    def _update(self, x):
        senders = x + self.hidden + self.output
        weights = self.weights["all->hidden+output"]
        z = [weighted_sum(b, w, senders) for b, w in zip(self.hidden_bias + self.output_bias, weights)]
        self.hidden = [activate(self.afunction, v) for v in z[:self.nhiddens]]
        self.output = [activate(self.out_type, v) for v in z[self.nhiddens:]]


class LSTM(Network):
    """``architecture = 3``: one LSTM layer (Hochreiter and Schmidhuber 1997) as evorobotpy has it.

    Per hidden unit, four gates in the order forget, input, output, cell, each with I + H weights
    over [inputs, previous h]; forget = logistic(z + 1) (a fixed forget bias of 1), the hidden
    biases are unused; c = forget * c_prev + cand * input; h = tanh(c) * output.
    """

    architecture = ARCH_LSTM
    GATES = 4

    @staticmethod
    def connection_blocks(I, H, O):
        return [("lstm", H, I + H, I + H), ("hidden->output", O, H, H)]

    def _block_size(self, block):
        name, receivers, senders, _ = block
        return receivers * senders * (self.GATES if name == "lstm" else 1)

    def reset(self):
        super().reset()
        self.cell = [0.0] * self.nhiddens

    def _update(self, x):
        senders = x + self.hidden
        n = len(senders)
        hidden, cell = [], []
        for t in range(self.nhiddens):
            w = self.weights["lstm"][t]
            z = [weighted_sum(0.0, w[g * n:(g + 1) * n], senders) for g in range(self.GATES)]
            forget = logistic(z[0] + 1.0)
            input_gate = logistic(z[1])
            output_gate = logistic(z[2])
            candidate = evo_tanh(z[3])
            c = self.cell[t] * forget + candidate * input_gate
            cell.append(c)
            hidden.append(evo_tanh(c) * output_gate)
        self.cell, self.hidden = cell, hidden
        self._outputs_from(hidden)


#: The one registry of architectures, by evorobotpy's ``architecture`` code.
ARCHITECTURES: dict[int, type[Network]] = {ARCH_FEED_FORWARD: FeedForward, ARCH_RECURRENT: Recurrent,
                                           ARCH_FULLY_RECURRENT: FullyRecurrent, ARCH_LSTM: LSTM}


def make_network(architecture: int, ninputs: int, nhiddens: int, noutputs: int, bias=True,
                 afunction=TANH, out_type=TANH, clip=False, **options) -> Network:
    """A network of the registry; ``options``: ``normalize``, ``action_noise``, ``action_noise_range``,
    ``nbins``, ``bins_range``, ``layers`` (the hidden layers' sizes, feed-forward only)."""
    if architecture not in ARCHITECTURES:
        raise ValueError(f"architecture {architecture} is not supported (supported: {sorted(ARCHITECTURES)})")
    return ARCHITECTURES[architecture](ninputs, nhiddens, noutputs, bias=bias, afunction=afunction,
                                      out_type=out_type, clip=clip, **options)


def policy_from_config(policy_cfg, ninputs: int, noutputs: int, bins_range: tuple[float, float] = (-1.0, 1.0)
                       ) -> Network:
    """Build the network a config's ``[POLICY]`` section describes, for the given task sizes (``noutputs``
    actions; ``bins_range``, the task's action (low, high), for ``nbins > 1``). Its hidden units are
    nhiddens x nlayers, as evorobotpy's bin/policy.py passes them (``PolicyConfig.hidden_units``), in the
    layers ``PolicyConfig.hidden_layers`` gives (several for a feed-forward network: evorobotpy2's rule)."""
    return make_network(policy_cfg.architecture, ninputs, policy_cfg.hidden_units, noutputs,
                        layers=policy_cfg.hidden_layers,
                        bias=bool(policy_cfg.bias), afunction=policy_cfg.afunction,
                        out_type=policy_cfg.out_type, clip=bool(policy_cfg.clip),
                        normalize=bool(policy_cfg.normalize), action_noise=policy_cfg.action_noise,
                        action_noise_range=policy_cfg.action_noise_range, nbins=policy_cfg.nbins,
                        bins_range=bins_range)


def initial_params(network: Network, policy_cfg, rng: np.random.Generator) -> np.ndarray:
    """The initial genotype ``[POLICY] winit`` asks for (0 Xavier, 1 normc, 2 uniform in +-wrange)."""
    if policy_cfg.winit == 1:
        return network.normc_init(rng)
    if policy_cfg.winit == 2:
        return network.uniform_init(rng, policy_cfg.wrange)
    return network.xavier_init(rng)
