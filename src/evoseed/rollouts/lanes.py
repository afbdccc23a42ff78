"""Double-pole episodes in SIMD lanes: L episodes advance together, one per lane (docs/lanes.md).

Each lane runs one work item (genotype, start state) at a time; when its episode ends, the result
is written and the next item is loaded into that lane; once the items run out, the last busy lane
moves into the freed one, so the lanes in use stay the first ones and a tail of few episodes costs
what few lanes cost. A step of all lanes is: observe (float32), check the observations are finite,
collect them (``normalize = 1``), one network update (:mod:`evoseed.policies.lanes`), the force,
the RK4 sub-steps of :func:`evoseed.envs.physics.rk4_substep`, the failure test. The per-lane work
is the scalar kernel's (:mod:`evoseed.rollouts.double_pole`) operation for operation, with
evoseed's own sin, cos and exp, so an episode's return and steps depend on its genotype and start
state alone: not on its lane, the lane count, the other items or their order.
``tests/test_lanes.py`` holds them equal to the readable reference.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numba import literally, njit

from evoseed.envs import physics
from evoseed.envs.physics import C_ACTION_OFFSET, C_FORCE_SCALE, C_SUBSTEPS, C_TAU
from evoseed.policies.codes import ARCH_FEED_FORWARD, ARCH_LSTM, ARCH_RECURRENT, LINEAR, LOGISTIC, TANH
from evoseed.policies.compiled import S_HIDDENS, S_INPUTS, S_OUTPUTS, collect_observation, normalization
from evoseed.policies.lanes import NetLanes, move_lane, new_lane_buffers, policy_step_lanes, reset_lane
from evoseed.rollouts import ItemStream
from evoseed.rollouts.double_pole import DoublePoleRollout, Results  # noqa: F401 (Results: the lanes' too)

#: Lanes per kernel call, chosen by measurement (docs/lanes.md section 3).
LANES = 64

_compile = njit(cache=True, error_model="numpy")


class LaneTask(NamedTuple):
    """What every episode of a stream shares: the physics constants, the observed rows of the state and
    their scales, the network spec, the step limit, the normalisation (mean, std) rows."""
    constants: np.ndarray
    obs_index: np.ndarray
    obs_scale: np.ndarray
    spec: np.ndarray
    max_steps: int
    norm: tuple


class Feed(NamedTuple):
    """The items of one feed: item i is item ``item_id[i]`` of the phase, genotype row ``item_genotype[i]``
    of ``params_kn`` (``item_key[i]`` names that genotype across feeds), start state row ``item_state[i]``
    of ``states_s6``, statistics row ``item_row[i]`` (-1: none)."""
    params_kn: np.ndarray
    states_s6: np.ndarray
    item_id: np.ndarray
    item_key: np.ndarray
    item_genotype: np.ndarray
    item_state: np.ndarray
    item_row: np.ndarray


class LaneBuffers(NamedTuple):
    """The lanes' float buffers, one column a lane: weights (p, L), positions (6, L), observations (I, L)
    float32, force (L,), the network's gate sums and accumulator (:func:`new_lane_buffers`)."""
    weights: np.ndarray
    positions: np.ndarray
    observations: np.ndarray
    force: np.ndarray
    z: np.ndarray
    acc: np.ndarray


class LaneInts(NamedTuple):
    """Each lane's item, genotype key, statistics row and steps so far; ``busy`` (1,): lanes 0 .. busy - 1
    run an episode."""
    item: np.ndarray
    key: np.ndarray
    row: np.ndarray
    steps: np.ndarray
    busy: np.ndarray


class Lanes(NamedTuple):
    """A stream's lanes: their buffers, network state (:func:`new_lane_buffers`) and integers."""
    buffers: LaneBuffers
    net_state: tuple
    ints: LaneInts


@_compile
def _load(lane, item, feed, lanes):
    """Start item ``item`` of this feed in lane ``lane``: its genotype's weights (unless that genotype,
    by key, is already there), start state, a zeroed network."""
    weights, positions, params_kn, lane_ints = lanes.buffers.weights, lanes.buffers.positions, feed.params_kn, lanes.ints
    key = feed.item_key[item]
    if lane_ints.key[lane] != key:
        g = feed.item_genotype[item]
        for p in range(params_kn.shape[1]):
            weights[p, lane] = params_kn[g, p]
        lane_ints.key[lane] = key
    for i in range(6):
        positions[i, lane] = feed.states_s6[feed.item_state[item], i]
    reset_lane(lanes.net_state, lane)
    lane_ints.item[lane] = feed.item_id[item]
    lane_ints.row[lane] = feed.item_row[item]
    lane_ints.steps[lane] = 0


@_compile
def _move(source, target, lanes):
    """Lane ``source``'s episode, mid-way, into lane ``target``."""
    weights, positions, lane_ints = lanes.buffers.weights, lanes.buffers.positions, lanes.ints
    lane_key = lane_ints.key
    if lane_key[target] != lane_key[source]:
        for p in range(weights.shape[0]):
            weights[p, target] = weights[p, source]
        lane_key[target] = lane_key[source]
    for i in range(6):
        positions[i, target] = positions[i, source]
    move_lane(lanes.net_state, source, target)
    lane_ints.item[target] = lane_ints.item[source]
    lane_ints.row[target] = lane_ints.row[source]
    lane_ints.steps[target] = lane_ints.steps[source]


@_compile
def advance_lanes(constants, force, positions, lanes):
    """One environment step of the first ``lanes`` lanes: ``substeps`` RK4 sub-steps with each lane's
    force held (compiled once, whatever the network: the kernel is compiled per network shape)."""
    tau = constants[C_TAU]
    for _ in range(int(constants[C_SUBSTEPS])):
        for l in range(lanes):
            (positions[0, l], positions[1, l], positions[2, l], positions[3, l], positions[4, l],
             positions[5, l]) = physics.rk4_substep(constants, force[l], tau, physics.PoleState(
                 positions[0, l], positions[1, l], positions[2, l], positions[3, l], positions[4, l], positions[5, l]))


@_compile
def _next(lane, busy, next_item, feed, lanes):
    """Lane ``lane``'s episode has ended: load the feed's next item into it, or, with none left, move
    the last busy lane into it. Returns (busy lanes, next item)."""
    if next_item < feed.item_id.shape[0]:
        _load(lane, next_item, feed, lanes)
        return busy, next_item + 1
    last = busy - 1
    if lane != last:
        _move(last, lane, lanes)
    return last, next_item


@_compile
def stream_lanes(task, feed, drain, lanes, results, inputs, hiddens, outputs):
    """Feed items to lanes that keep their episodes between calls, and step them.

    ``task`` (:class:`LaneTask`) is what the episodes share, ``feed`` (:class:`Feed`) this call's items: a lane
    that holds an item's genotype (by key) keeps its weights. Results (:class:`Results`) go to the returns and
    steps at the phase's item index, as
    :func:`evoseed.rollouts.double_pole.rollout_items` writes them. The items go into free lanes,
    then the lanes step; a lane whose episode ends takes the next item. Once every item of the feed
    is in a lane, the call returns as soon as a lane is free (``drain`` false: the caller feeds the
    next chunk, so lanes never wait for a whole chunk to end), or runs every busy lane to its end
    (``drain`` true). ``lanes``: :class:`Lanes`; ``inputs``, ``hiddens``, ``outputs``: the spec's unit
    counts, compile-time constants (:func:`evoseed.policies.lanes.policy_step_lanes`). Returns how many items
    it loaded (always all of the feed's)."""
    I, H, O = literally(inputs), literally(hiddens), literally(outputs)
    constants, obs_index, obs_scale, max_steps = task.constants, task.obs_index, task.obs_scale, task.max_steps
    buffers, net_state, lane_ints = lanes.buffers, lanes.net_state, lanes.ints
    weights, positions, observations, force = buffers.weights, buffers.positions, buffers.observations, buffers.force
    lane_item, lane_row, lane_steps = lane_ints.item, lane_ints.row, lane_ints.steps
    returns_out, steps_out, stats_out, item_id = results.returns, results.steps, results.stats, feed.item_id
    width = weights.shape[1]
    items = item_id.shape[0]
    if max_steps <= 0:
        for i in range(items):
            returns_out[item_id[i]] = 0.0
            steps_out[item_id[i]] = 0
        return items
    busy = lane_ints.busy[0]  # lanes 0 .. busy - 1 run an episode
    next_item = 0
    while busy < width and next_item < items:
        _load(busy, next_item, feed, lanes)
        busy += 1
        next_item += 1
    net = NetLanes(weights, observations, net_state, buffers.z, buffers.acc)
    force_scale = constants[C_FORCE_SCALE]
    action_offset = constants[C_ACTION_OFFSET]  # 0 but on DPNV's constants: a - 0 is a, bit for bit
    while busy > 0 and (drain or busy == width):
        # observe; an episode whose observation is not finite ends here with return nan
        ended = True
        while ended and busy > 0:
            for j in range(I):
                row, scale = obs_index[j], obs_scale[j]
                for l in range(busy):
                    observations[j, l] = physics.observed(positions[row, l], scale)
            ended = False
            for lane in range(busy - 1, -1, -1):
                finite = True
                for j in range(I):
                    finite = finite and math.isfinite(observations[j, lane])
                if not finite:
                    ended = True
                    returns_out[lane_item[lane]] = np.nan
                    steps_out[lane_item[lane]] = lane_steps[lane]
                    busy, next_item = _next(lane, busy, next_item, feed, lanes)
        if busy == 0:
            break
        for lane in range(busy):
            if lane_row[lane] >= 0:
                collect_observation(I, observations[:, lane], stats_out[lane_row[lane]])
        policy_step_lanes(task.spec, task.norm, net, busy, I, H, O)
        output = net_state[4]
        for l in range(busy):
            force[l] = (np.float64(np.float32(output[0, l])) - action_offset) * force_scale
        advance_lanes(constants, force, positions, busy)
        for lane in range(busy - 1, -1, -1):
            t = lane_steps[lane] + 1
            lane_steps[lane] = t
            fell = physics.outside(constants, positions[0, lane], positions[2, lane], positions[4, lane])
            if fell or t >= max_steps:
                returns_out[lane_item[lane]] = float(t - 1 if fell else t)
                steps_out[lane_item[lane]] = t
                busy, next_item = _next(lane, busy, next_item, feed, lanes)
    lane_ints.busy[0] = busy
    return next_item


class LaneStream(ItemStream):
    """A phase's items fed to :func:`stream_lanes` chunk by chunk: the lanes keep their episodes
    between chunks, so they run full until the phase's last items (a chunk that ends does not wait
    for its longest episode) and are drained once, by :meth:`finish`."""

    def __init__(self, kernel: DoublePoleLanes, items: int, item_collect=None):
        self.kernel = kernel
        lanes, nparams = kernel.lanes, kernel.nparams
        net_state, z, acc = new_lane_buffers(kernel.spec, lanes)
        buffers = LaneBuffers(np.zeros((nparams, lanes)), np.zeros((6, lanes)),
                                   np.zeros((len(kernel.obs_index), lanes), dtype=np.float32), np.zeros(lanes), z, acc)
        ints = LaneInts(np.zeros(lanes, np.int64), np.full(lanes, -1, np.int64), np.zeros(lanes, np.int64),
                        np.zeros(lanes, np.int64), np.zeros(1, np.int64))
        self.lanes = Lanes(buffers, net_state, ints)
        spec = kernel.spec
        self._run = _rollout_for_shape(int(spec[S_INPUTS]), int(spec[S_HIDDENS]), int(spec[S_OUTPUTS]))
        super().__init__(kernel, items, item_collect)  # after the lanes' buffers: it restarts them

    def _call(self, lo, params_kn, states_s6, item_genotype, item_state, item_key, drain):
        k = self.kernel
        ids = np.arange(lo, lo + item_genotype.shape[0], dtype=np.int64)
        task = LaneTask(k.constants, k.obs_index, k.obs_scale, k.spec, k.max_steps, self._norm)
        feed = Feed(params_kn, states_s6, ids, item_key, item_genotype, item_state, self.rows[lo:lo + ids.size])
        loaded = self._run(task, feed, drain, self.lanes, Results(self.returns, self.steps, self.stats))
        assert loaded == ids.size, (loaded, ids.size)  # the caller may reuse params_kn at once

    def feed(self, lo, params_kn, conditions, item_genotype, item_condition, item_key=None):
        params_kn, states_s6, item_genotype, item_state = self.kernel.checked(params_kn, conditions, item_genotype,
                                                                            item_condition)
        item_key = item_genotype if item_key is None else np.ascontiguousarray(item_key, dtype=np.int64)
        self._call(lo, params_kn, states_s6, item_genotype, item_state, item_key, drain=False)

    def restart(self, item_collect=None) -> None:
        super().restart(item_collect)
        self.lanes.ints.key.fill(-1)  # genotype keys are a phase's: every lane reloads its weights
        self.lanes.ints.busy[0] = 0
        # normalize = 1: this generation's (mean, std), stacked again only when set_normalization has set new
        # arrays (those stacked are held, so that a new one is never taken for them)
        network, held = self.kernel.network, getattr(self, "_norm_of", (None, None))
        if network.mean is not held[0] or network.std is not held[1]:
            self._norm, self._norm_of = normalization(network), (network.mean, network.std)

    def finish(self):
        none = np.zeros(0, np.int64)
        self._call(0, np.zeros((1, self.kernel.nparams)), np.zeros((1, 6)), none, none, none, drain=True)
        return super().finish()


class DoublePoleLanes(DoublePoleRollout):
    """:class:`evoseed.rollouts.double_pole.DoublePoleRollout`'s episodes, ``lanes`` at a time."""

    def __init__(self, network, constants: physics.PoleConstants = physics.ERDPOLE, velocities: bool = False,
                 max_steps: int = 1000, lanes: int = LANES):
        if not self.runs_on_lanes(network):
            raise ValueError("the lane kernel runs feed-forward (one hidden layer at most), recurrent and LSTM "
                             "networks of logistic, tanh or linear units without bins; use DoublePoleRollout")
        super().__init__(network, constants, velocities, max_steps)
        if lanes < 1:
            raise ValueError(f"lanes must be at least 1, got {lanes}")
        self.lanes = int(lanes)

    @staticmethod
    def runs_on_lanes(network) -> bool:
        """Whether the lane kernel runs this network: feed-forward (one hidden layer at most), recurrent or
        LSTM with logistic, tanh or linear units and one output unit per action. Others (evorobotpy's fully
        recurrent network, evorobotpy2's multi-layer feed-forward network, binary units, binned outputs) run on
        the scalar kernel (:class:`evoseed.task.DoublePoleTask` chooses), the same numbers slower."""
        return (network.architecture in (ARCH_FEED_FORWARD, ARCH_RECURRENT, ARCH_LSTM) and network.nbins == 1
                and len(network.layers) <= 1
                and network.afunction in (LOGISTIC, TANH, LINEAR) and network.out_type in (LOGISTIC, TANH, LINEAR))

    def stream(self, items: int, item_collect=None) -> LaneStream:
        """A phase's items, fed chunk by chunk into lanes that keep running between chunks."""
        return LaneStream(self, items, item_collect)

    def run_items(self, params_kn, states_s6, item_genotype, item_state, collect, returns, steps, stats):
        stream = LaneStream(self, item_genotype.shape[0], collect)
        stream.feed(0, params_kn, states_s6, item_genotype, item_state)
        out_returns, out_steps, out_stats = stream.finish()
        returns[:], steps[:], stats[:-1] = out_returns, out_steps, out_stats


@functools.cache
def _rollout_for_shape(inputs: int, hiddens: int, outputs: int):
    """:func:`stream_lanes` for networks of this shape, the counts compiled in as constants (one
    compiled entry per shape, cached on disk like every kernel): called from Python with the shape
    as plain ints, numba would retry the call's typing with literals on every call."""

    @_compile
    def rollout(task, feed, drain, lanes, results):
        return stream_lanes(task, feed, drain, lanes, results, inputs, hiddens, outputs)

    return rollout
