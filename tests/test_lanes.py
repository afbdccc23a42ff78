"""The lane kernel against the readable reference (environment object + policy object), bit for bit,
and against itself: any lane count, any order of the items, any mix of genotypes gives each item the
same return, steps and observation statistics."""

import zlib

import numpy as np
import pytest

from evoseed.elementary import NEAR_LIMIT
from evoseed.envs import physics
from evoseed.envs.double_pole import DoublePole
from evoseed.envs.physics import CLASSIC, ERDPOLE
from evoseed.policies.codes import LOGISTIC
from evoseed.policies.compiled import network_spec, normalization
from evoseed.policies.lanes import NetLanes, new_lane_buffers, policy_step_lanes
from evoseed.policies import make_network, networks
from evoseed.rollouts.double_pole import DoublePoleRollout
from evoseed.rollouts.lanes import DoublePoleLanes
from evoseed.rollouts.reference import double_pole_resets, run_episodes

from conftest import REFERENCE_DIR
from test_rollouts import NETWORKS, build

VARIANTS = {"ErDpole": (ERDPOLE, False), "DpoleClassic": (CLASSIC, False), "DpoleClassicVel": (CLASSIC, True)}


def reference(net, constants, velocities, params, states, max_steps):
    env = DoublePole(constants=constants, velocities=velocities, max_steps=max_steps)
    return run_episodes(env, net, params, double_pole_resets(states), max_steps)


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("kw", NETWORKS, ids=lambda kw: f"arch{kw['architecture']}-h{kw['nhiddens']}")
def test_lanes_equal_reference_on_random_genotypes(kw, variant):
    """Every architecture on every variant; the genotypes of one call share the lanes."""
    constants, velocities = VARIANTS[variant]
    rng = np.random.default_rng(zlib.crc32(f"{kw} {variant}".encode()))  # hash() of a str varies per process
    net = build(kw, ninputs=6 if velocities else 3, clip=velocities)
    kernel = DoublePoleLanes(net, constants, velocities, max_steps=150, lanes=5)
    params_kn = np.array([net.xavier_init(rng) * scale + rng.normal(0, 0.1 * scale, net.nparams)
                          for scale in (0.3, 1.0, 3.0)])
    states = physics.sample_initial_states(rng, 4)
    if velocities:
        states[2:] *= 3.0  # inputs beyond the clip range
    returns, steps = kernel.batch(params_kn, states)
    for k in range(3):
        ref_r, ref_s = reference(net, constants, velocities, params_kn[k], states, 150)
        np.testing.assert_array_equal(returns[k], ref_r)
        np.testing.assert_array_equal(steps[k], ref_s)
    assert len(set(steps.ravel())) > 2  # the cases are not all alike


def test_lanes_equal_reference_with_normalisation():
    rng = np.random.default_rng(21)
    net = make_network(3, 3, 5, 1, bias=True, afunction=3, out_type=2, clip=True, normalize=True)
    net.set_normalization(rng.normal(0, 0.05, 3), rng.uniform(0.02, 0.2, 3))
    kernel = DoublePoleLanes(net, max_steps=200, lanes=3)
    params = net.xavier_init(rng)
    states = physics.sample_initial_states(rng, 5)
    returns, steps = kernel.episodes(params, states)
    ref_r, ref_s = reference(net, ERDPOLE, False, params, states, 200)
    np.testing.assert_array_equal(returns, ref_r)
    np.testing.assert_array_equal(steps, ref_s)


def test_lanes_equal_reference_on_published_genotypes_over_whole_episodes():
    rng = np.random.default_rng(6)
    net = build(NETWORKS[0])
    kernel = DoublePoleLanes(net)
    params_kn = np.array([np.load(REFERENCE_DIR / f"bestgS{seed}.npy") for seed in (1, 4, 7)])
    states = physics.sample_initial_states(rng, 3)
    returns, steps = kernel.batch(params_kn, states)
    assert steps.max() == 1000  # balanced to the end
    for k in range(3):
        ref_r, ref_s = reference(net, ERDPOLE, False, params_kn[k], states, 1000)
        np.testing.assert_array_equal(returns[k], ref_r)
        np.testing.assert_array_equal(steps[k], ref_s)


@pytest.mark.parametrize("kw", [NETWORKS[0], NETWORKS[2], NETWORKS[5]], ids=["lstm", "feed-forward", "elman"])
def test_any_lane_count_and_order_gives_the_same_items(kw):
    """300 items of 12 genotypes (published and random), shuffled, in 1 to 400 lanes: each item's
    return, steps and statistics are those of the scalar kernel."""
    rng = np.random.default_rng(8)
    net = build(kw)
    params_kn = np.array([net.xavier_init(rng) * s for s in np.linspace(0.5, 4, 12)])
    if kw is NETWORKS[0]:
        params_kn[:4] = [np.load(REFERENCE_DIR / f"bestgS{seed}.npy") for seed in (2, 3, 5, 9)]
    states = physics.sample_initial_states(rng, 40)
    genotype = rng.integers(0, 12, 300)
    state = rng.integers(0, 40, 300)
    collect = rng.random(300) < 0.3
    scalar = DoublePoleRollout(net, max_steps=400).items(params_kn, states, genotype, state, collect)
    assert len(set(scalar[1])) > 10
    for lanes in (1, 3, 16, 64, 400):
        kernel = DoublePoleLanes(net, max_steps=400, lanes=lanes)
        ours = kernel.items(params_kn, states, genotype, state, collect)
        for a, b in zip(ours, scalar):
            np.testing.assert_array_equal(a, b)
        order = rng.permutation(300)
        shuffled = kernel.items(params_kn, states, genotype[order], state[order], collect[order])
        np.testing.assert_array_equal(shuffled[0], scalar[0][order])
        np.testing.assert_array_equal(shuffled[1], scalar[1][order])
        rows = np.cumsum(collect) - 1  # the statistics rows, in the new item order
        np.testing.assert_array_equal(shuffled[2], scalar[2][rows[order][collect[order]]])


@pytest.mark.parametrize("lanes", [1, 7, 64])
def test_items_fed_chunk_by_chunk_keep_the_lanes_running_and_give_the_same_items(lanes):
    """A phase fed in chunks of 1 to 40 items (LaneStream, as the evaluator feeds it): each chunk's
    genotypes in a buffer overwritten after every feed, the lanes running on from chunk to chunk;
    every item's return, steps and statistics are the scalar kernel's."""
    rng = np.random.default_rng(12)
    net = build(NETWORKS[0])
    params_kn = np.array([np.load(REFERENCE_DIR / f"bestgS{seed}.npy") for seed in (1, 4, 6)]
                         + [net.xavier_init(rng) * s for s in (0.5, 1.5, 3.0)])
    states = physics.sample_initial_states(rng, 30)
    genotype, state = rng.integers(0, 6, 260), rng.integers(0, 30, 260)
    collect = rng.random(260) < 0.3
    scalar = DoublePoleRollout(net, max_steps=500).items(params_kn, states, genotype, state, collect)
    assert len(set(scalar[1])) > 10
    kernel = DoublePoleLanes(net, max_steps=500, lanes=lanes)
    stream = kernel.stream(260, collect)

    def feed_all(params_kn):
        lo, busy_between_feeds = 0, []
        while lo < 260:
            hi = min(260, lo + int(rng.integers(1, 41)))
            rows = np.unique(genotype[lo:hi])  # the chunk's own buffer: its genotypes only, in another order
            buffer = params_kn[rows[::-1]].copy()
            row_in_buffer = len(rows) - 1 - np.searchsorted(rows, genotype[lo:hi])
            stream.feed(lo, buffer, states, row_in_buffer, state[lo:hi], item_key=genotype[lo:hi])
            buffer[:] = np.nan  # the lanes hold their own copies of the weights
            busy_between_feeds.append(int(stream.lanes.ints.busy[0]))
            lo = hi
        # episodes ran on across feeds (with one lane, a feed returns only once its lane is free: none)
        assert max(busy_between_feeds) == (0 if lanes == 1 else lanes - 1)
        return stream.finish()

    for a, b in zip(feed_all(params_kn), scalar):
        np.testing.assert_array_equal(a, b)
    # the stream restarted for another phase: the same genotype keys now name other weights, nothing collects
    stream.restart()
    other = params_kn[::-1] * 0.9
    again = DoublePoleRollout(net, max_steps=500).items(other, states, genotype, state)
    for a, b in zip(feed_all(other), again):
        np.testing.assert_array_equal(a, b)


def test_edge_cases_fewer_items_than_lanes_none_and_non_finite_starts():
    net = build(NETWORKS[0])
    kernel = DoublePoleLanes(net, max_steps=300, lanes=16)
    rng = np.random.default_rng(10)
    params = net.xavier_init(rng)
    states = physics.sample_initial_states(rng, 4)
    states[1, 0] = 1e40  # x / 4.8 overflows float32: the observation is not finite
    states[2, 2] = np.nan
    returns, steps = kernel.episodes(params, states)
    ref = DoublePoleRollout(net, max_steps=300).episodes(params, states)
    np.testing.assert_array_equal(returns, ref[0])
    np.testing.assert_array_equal(steps, ref[1])
    assert np.isnan(returns[1]) and steps[1] == 0 and np.isnan(returns[2])
    r, s, stats = kernel.items(params[None, :], states, np.zeros(0, np.int64), np.zeros(0, np.int64))
    assert r.shape == s.shape == (0,) and stats.shape == (0, 7)
    assert DoublePoleLanes(net, max_steps=0).episodes(params, states[:2])[1].tolist() == [0, 0]
    with pytest.raises(ValueError, match="lanes"):
        DoublePoleLanes(net, lanes=0)


@pytest.mark.parametrize("kw", [dict(architecture=2, nhiddens=4, afunction=2, out_type=2),
                                dict(architecture=0, nhiddens=5, afunction=4, out_type=2),
                                dict(architecture=1, nhiddens=4, afunction=2, out_type=4),
                                dict(architecture=0, nhiddens=5, afunction=2, out_type=2, nbins=3)],
                         ids=["fully-recurrent", "binary-hidden", "binary-out", "bins"])
def test_networks_the_lanes_do_not_run_take_the_scalar_kernel(kw):
    """evorobotpy's fully recurrent network, binary units and binned outputs: the lane kernel refuses
    them, the training task gives them the scalar kernel, which equals the reference."""
    from evoseed.config import parse_config
    from evoseed.task import Task

    policy = "".join(f"{k} = {v}\n" for k, v in dict(kw, bias=1).items())
    task = Task(parse_config(f"[ADAPT]\nenvironment = ErDpole\n[POLICY]\nmaxsteps = 150\n{policy}"))
    net = task.network
    assert not DoublePoleLanes.runs_on_lanes(net)
    with pytest.raises(ValueError, match="lane kernel"):
        DoublePoleLanes(net, ERDPOLE, False, max_steps=150)
    assert type(task.rollout) is DoublePoleRollout
    rng = np.random.default_rng(11)
    params_kn = np.array([net.xavier_init(rng) * s for s in (0.5, 2.0)])
    states = physics.sample_initial_states(rng, 3)
    returns, steps = task.rollout.batch(params_kn, states)
    for k in range(2):
        ref_r, ref_s = reference(net, ERDPOLE, False, params_kn[k], states, 150)
        np.testing.assert_array_equal(returns[k], ref_r)
        np.testing.assert_array_equal(steps[k], ref_s)


def test_the_usual_networks_run_on_lanes():
    for kw in NETWORKS:
        assert DoublePoleLanes.runs_on_lanes(build(kw, ninputs=3, clip=False)), kw


def test_lane_activations_give_the_reference_doubles_for_every_sum():
    """The lane network step's logistic and tanh (exp_near, the full exp once a sum is below -44) give
    the reference's doubles on sums of every size: an LSTM, a logistic Elman and a logistic
    feed-forward network with weights large enough that some sums pass -44 and 44 (the reference's
    own sums, recorded, show they do), their float64 outputs and hidden units compared step by step."""
    rng = np.random.default_rng(44)
    lanes, steps = 5, 30
    for kw in (dict(architecture=3, nhiddens=4, bias=True, afunction=3, out_type=2),
               dict(architecture=1, nhiddens=5, bias=True, afunction=1, out_type=1),
               dict(architecture=0, nhiddens=3, bias=True, afunction=1, out_type=1)):
        net = build(kw)
        params_ln = rng.normal(0, 40.0, (lanes, net.nparams))
        observations_tin = rng.uniform(-1, 1, (steps, net.ninputs, lanes)).astype(np.float32)
        spec = network_spec(net)
        state, z, acc = new_lane_buffers(spec, lanes)
        weights = np.ascontiguousarray(params_ln.T)
        seen = []
        with pytest.MonkeyPatch.context() as patch:  # the reference's logistic, recording its sums
            spy = lambda z, logistic=networks.logistic: seen.append(z) or logistic(z)  # noqa: E731
            patch.setattr(networks, "logistic", spy)
            patch.setitem(networks.ACTIVATIONS, LOGISTIC, spy)
            expected_tl = np.empty((steps, lanes))
            hidden_thl = np.empty((steps, net.nhiddens, lanes))
            for l in range(lanes):
                net.set_params(params_ln[l])
                net.reset()
                for t in range(steps):
                    net.act(observations_tin[t, :, l])
                    expected_tl[t, l] = net.action_values()[0]
                    hidden_thl[t, :, l] = net.hidden
        assert min(seen) < -NEAR_LIMIT and max(seen) > NEAR_LIMIT and np.mean(np.abs(seen) < NEAR_LIMIT) > 0.2
        for t in range(steps):
            policy_step_lanes(spec, normalization(net), NetLanes(weights, observations_tin[t], state, z, acc), lanes,
                              net.ninputs, net.nhiddens, net.noutputs)
            np.testing.assert_array_equal(state[4][0], expected_tl[t], err_msg=f"{kw} step {t}")
            np.testing.assert_array_equal(state[1], hidden_thl[t], err_msg=f"{kw} step {t}")
