"""evorobotpy2's multi-layer feed-forward network (docs/networks.md section 16) and
``evoseed.policies.from_ini``.

The layout is checked against a reading of evorobotpy2's lib/evonet.cpp written here in plain Python
(``evonet_*``: its block list, ``computeParameters`` and ``updateNet`` over one neuron vector), by hand on
a 2-3-2-1 network, and the compiled step against the readable one bit for bit."""

import math

import numpy as np
import pytest

from evoseed.config import AdaptConfig, Config, ConfigError, PolicyConfig, parse_config
from evoseed.envs import physics
from evoseed.envs.double_pole import DoublePole
from evoseed.policies import FeedForward, compiled, from_ini, make_network, policy_from_config
from evoseed.rollouts.double_pole import DoublePoleRollout
from evoseed.rollouts.lanes import DoublePoleLanes
from evoseed.rollouts.reference import double_pole_resets, run_episodes
from evoseed.task import Task

# -- an independent reading of evorobotpy2's lib/evonet.cpp (architecture 0) ---------------------------


def evonet_blocks(I, layers, O):
    """initNetArchitecture: (kind, first neuron, neurons, first sender, senders), kind 0 connection, 1 update;
    neurons are numbered inputs, hidden units (layer by layer), outputs."""
    blocks = [(1, 0, I, 0, 0)]
    first, count = 0, I
    for n in list(layers) + [O]:
        sender, senders = first, count
        first, count = sender + senders, n
        blocks += [(0, first, count, sender, senders), (1, first, count, 0, 0)]
    return blocks


def evonet_nparams(I, layers, O, bias):
    """computeParameters: the biases of every hidden and output unit, then each connection block."""
    return (sum(layers) + O if bias else 0) + sum(b[2] * b[4] for b in evonet_blocks(I, layers, O) if b[0] == 0)


NUMPY_UNITS = {1: lambda z: 1.0 / (1.0 + np.exp(-z)), 2: np.tanh, 3: lambda z: z}


def evonet_update(params, x, I, layers, O, bias, afunction, out_type):
    """updateNet on one neuron vector: biases into the net inputs, then the blocks in order (a connection block
    adds activation * weight receiver by receiver, sender by sender; an update block applies the unit's
    function). Without biases the net inputs start from 0 (evoseed's reading: docs/networks.md section 16)."""
    H = sum(layers)
    N = I + H + O
    act, net = [0.0] * N, [0.0] * N
    p = 0
    if bias:
        for n in range(I, N):
            net[n], p = params[p], p + 1
    for kind, first, count, sender, senders in evonet_blocks(I, layers, O):
        for n in range(first, first + count):
            if kind == 0:
                for s in range(sender, sender + senders):
                    net[n] += act[s] * params[p]
                    p += 1
            else:
                act[n] = float(x[n]) if n < I else float(NUMPY_UNITS[afunction if n < I + H else out_type](net[n]))
    assert p == len(params)
    return act[I:I + H], act[I + H:]


def locate(k, I, layers, O):
    """What parameter k is in a network with biases: ("bias", neuron) or ("weight", receiver, sender)."""
    H = sum(layers)
    if k < H + O:
        return ("bias", I + k)
    k -= H + O
    sizes = [I, *layers, O]
    start = np.concatenate([[0], np.cumsum(sizes)])
    for l in range(len(sizes) - 1):
        if k < sizes[l] * sizes[l + 1]:
            return ("weight", start[l + 1] + k // sizes[l], start[l] + k % sizes[l])
        k -= sizes[l] * sizes[l + 1]
    raise IndexError(k)


# -- helpers ----------------------------------------------------------------------------------------


def compiled_run(net, params, xs):
    """The compiled step on each observation (from a reset): (hidden, float32 actions) of every step; action
    noise, if any, drawn from RandomState(0)'s normals."""
    compiled.seed_action_noise(0)
    spec = compiled.network_spec(net)
    views, packed = compiled.new_buffers(spec), compiled.packed_weights(spec)
    stats, consts = np.zeros(compiled.stats_size(spec)), compiled.action_constants(net)
    hidden, actions = [], []
    for x in xs:
        assert compiled.policy_step(spec, params, packed, np.asarray(x, dtype=np.float32), views,
                                    compiled.normalization(net), stats, False)
        hidden.append(views[1][:net.nhiddens].copy())
        actions.append([compiled.action_output(spec, params, views[4], k, consts) for k in range(net.nactions)])
    return np.array(hidden), np.array(actions, dtype=np.float32)


def reference_run(net, params, xs, seed=0):
    """The readable network's (last hidden, float32 actions), as :func:`compiled_run`; action noise, if any,
    drawn from RandomState(seed)'s normals."""
    net.set_params(params)
    net.reset()
    draws, actions = np.random.RandomState(seed), []
    for x in xs:
        action = net.act(x)
        if net.action_noise:
            action = net.noisy_action(draws.standard_normal(net.noise_draws))
        actions.append(action)
    return np.array(net.hidden), np.array(actions)


def multilayer(I, layers, O, **kw):
    return make_network(0, I, sum(layers), O, layers=layers, **kw)


# -- layout -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("I, layers, O, bias", [(2, (3, 2), 1, True), (3, (4, 5, 2), 2, True), (3, (4, 5, 2), 2, False),
                                                (11, (130, 30), 3, True), (5, (7,), 2, True), (4, (), 2, True)])
def test_parameter_count_is_evonets(I, layers, O, bias):
    net = multilayer(I, layers, O, bias=bias) if layers else make_network(0, I, 0, O, bias=bias)
    assert net.nparams == evonet_nparams(I, layers, O, bias)
    sizes = [I, *layers, O]
    assert net.nparams == (sum(layers) + O) * bias + sum(a * b for a, b in zip(sizes, sizes[1:]))


def test_2_3_2_1_by_hand():
    """Linear units, integer parameters: biases (hidden 1, hidden 2, output), then the three blocks receiver by
    receiver, sender by sender; x = (1, 2)."""
    net = multilayer(2, (3, 2), 1, bias=True, afunction=3, out_type=3)
    p = np.array([1, 0, -1,  0, 1,  2,      # biases: layer 1, layer 2, output
                  1, 0,  0, 2,  1, -1,      # input->hidden1: h1 = (1 + 1, 0 + 4, -1 + 1 - 2) = (2, 4, -2)
                  1, 0, 0,  0, 1, 1,        # hidden1->hidden2: h2 = (0 + 2, 1 + 4 - 2) = (2, 3)
                  3, -1], dtype=float)      # hidden2->output: y = 2 + 6 - 3 = 5
    assert net.nparams == 20
    hidden, actions = reference_run(net, p, [[1.0, 2.0]])
    assert hidden.tolist() == [2.0, 4.0, -2.0, 2.0, 3.0] and actions.tolist() == [[5.0]]
    compiled_hidden, compiled_actions = compiled_run(net, p, [[1.0, 2.0]])
    assert compiled_hidden.tolist() == [[2.0, 4.0, -2.0, 2.0, 3.0]] and compiled_actions.tolist() == [[5.0]]
    tanh = multilayer(2, (3, 2), 1, bias=True, afunction=2, out_type=2)
    h1 = [math.tanh(2.0), math.tanh(4.0), math.tanh(-2.0)]
    h2 = [math.tanh(0 + h1[0]), math.tanh(1 + h1[1] + h1[2])]
    _, actions = reference_run(tanh, p, [[1.0, 2.0]])
    assert actions[0, 0] == pytest.approx(math.tanh(2 + 3 * h2[0] - h2[1]), abs=1e-6)


@pytest.mark.parametrize("I, layers, O", [(2, (3, 2), 1), (3, (2, 3, 2), 2)])
def test_each_parameter_set_alone_feeds_the_unit_evonet_says(I, layers, O):
    """Biases b_n = n (every unit active, all distinct), weights 0; then parameter k alone moved by 0.5: only
    its receiver changes, by 0.5 x its sender (a bias: by 0.5). Linear units, x = (10, 20, ...)."""
    net = multilayer(I, layers, O, bias=True, afunction=3, out_type=3)
    H = sum(layers)
    x = [10.0 * (i + 1) for i in range(I)]
    base = np.zeros(net.nparams)
    base[:H + O] = np.arange(I, I + H + O)  # unit n's bias is n
    for k in range(net.nparams):
        p = base.copy()
        p[k] += 0.5
        expected = [float(n) for n in range(I, I + H + O)]  # activations of units I .. I+H+O-1
        where = locate(k, I, layers, O)
        if where[0] == "bias":
            expected[where[1] - I] += 0.5
        else:
            _, receiver, sender = where
            expected[receiver - I] += 0.5 * (x[sender] if sender < I else sender)
        hidden, actions = reference_run(net, p, [x])
        assert hidden.tolist() + actions[0].tolist() == expected, k
        compiled_hidden, compiled_actions = compiled_run(net, p, [x])
        assert compiled_hidden[0].tolist() + compiled_actions[0].tolist() == expected, k


CASES = [dict(layers=(4, 3), bias=True, afunction=2, out_type=2),
         dict(layers=(4, 3), bias=False, afunction=2, out_type=3),
         dict(layers=(5, 2, 3), bias=True, afunction=1, out_type=1, normalize=True, clip=True),
         dict(layers=(5, 2, 3), bias=False, afunction=3, out_type=2, clip=True),
         dict(layers=(3, 6), bias=True, afunction=2, out_type=3, normalize=True)]


def case_id(kw):
    return "-".join(f"{k[:4]}{v}" for k, v in kw.items())


@pytest.mark.parametrize("kw", CASES, ids=case_id)
def test_reference_is_evonets_reading_and_compiled_is_reference_bit_for_bit(kw):
    kw = dict(kw)
    layers = kw.pop("layers")
    I, O = 3, 2
    net = multilayer(I, layers, O, **kw)
    rng = np.random.default_rng(sum(map(ord, case_id(kw))) + len(layers))
    mean, std = rng.normal(0, 1, I), rng.uniform(0.3, 2.0, I)
    net.set_normalization(mean, std)
    for scale in (0.3, 1.0, 4.0):
        params = rng.normal(0, scale, net.nparams)
        xs = rng.normal(0, 3.0, (6, I))
        hidden, actions = reference_run(net, params, xs)
        compiled_hidden, compiled_actions = compiled_run(net, params, xs)
        np.testing.assert_array_equal(compiled_actions, actions)
        np.testing.assert_array_equal(compiled_hidden[-1], hidden)
        # the last step through the reading of evonet.cpp (inputs as the network took them)
        x = np.float32(xs[-1])
        if net.normalize:
            x = np.float32((x.astype(np.float64) - mean) / std)
        if net.clip:
            x = np.clip(x, np.float32(-5), np.float32(5))
        evonet_hidden, evonet_outputs = evonet_update(params, x, I, layers, O, kw["bias"], kw["afunction"],
                                                      kw["out_type"])
        np.testing.assert_allclose(hidden, evonet_hidden, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(actions[-1], np.float32(evonet_outputs), rtol=1e-6, atol=1e-7)


def test_binary_outputs_bins_and_evolved_noise_over_several_layers():
    for kw in (dict(out_type=4), dict(out_type=2, nbins=3), dict(out_type=3, action_noise=2)):
        net = multilayer(3, (4, 3), 2, bias=True, afunction=2, **kw)
        assert net.nparams == evonet_nparams(3, (4, 3), 2 * net.nbins, True) + 2 * (kw.get("action_noise") == 2)
        rng = np.random.default_rng(net.nparams)
        params = rng.normal(0, 1.0, net.nparams)
        xs = rng.normal(0, 2.0, (8, 3))
        np.testing.assert_array_equal(compiled_run(net, params, xs)[1], reference_run(net, params, xs)[1])


# -- nhiddens2 and the config -------------------------------------------------------------------------


def test_nhiddens2_gives_the_second_layer_and_the_first_is_the_difference():
    """bin/policy.py passes nhiddens x nlayers = 160 units to evonet; the second layer has nhiddens2 = 30, the
    first the other 130."""
    cfg = PolicyConfig(nhiddens=80, nhiddens2=30, nlayers=2, architecture=0, bias=1)
    net = policy_from_config(cfg, 11, 3)
    assert net.layers == (80 * 2 - 30, 30) and net.nhiddens == 160
    assert net.nparams == evonet_nparams(11, (130, 30), 3, True) == (160 + 3) + 11 * 130 + 130 * 30 + 30 * 3
    three = policy_from_config(PolicyConfig(nhiddens=5, nhiddens2=2, nlayers=3, bias=1), 4, 1)
    assert three.layers == (5, 5, 5)  # nhiddens2 counts only with nlayers = 2
    recurrent = policy_from_config(PolicyConfig(nhiddens=5, nlayers=2, architecture=1, bias=1), 4, 1)
    assert recurrent.layers == (10,)  # evonet forces nlayers to 1 but for feed-forward networks


def test_other_architectures_and_bad_layers_are_refused():
    with pytest.raises(ValueError, match="one hidden layer at most"):
        make_network(1, 3, 6, 1, layers=(3, 3))
    with pytest.raises(ValueError, match="sum to nhiddens = 5"):
        FeedForward(3, 5, 1, layers=(3, 3))
    with pytest.raises(ValueError, match="sizes >= 1"):
        FeedForward(3, 5, 1, layers=(5, 0))


# -- initialisation ------------------------------------------------------------------------------------


def blocks_of(net, params):
    """Each connection block's weights, (receivers, senders), after the biases."""
    pos, out = net.nbiases, []
    for b in evonet_blocks(net.ninputs, net.layers, net.noutputs):
        if b[0] == 0:
            out.append(params[pos:pos + b[2] * b[4]].reshape(b[2], b[4]))
            pos += b[2] * b[4]
    assert pos == net.nparams
    return out


def test_xavier_std_is_each_blocks_own():
    """initWeights, winit 0: each block N(0, 2 / (senders + receivers)): a feed-forward block's neighbours are
    update blocks, so nothing is added to the fan-in. evoseed draws block by block in genotype order."""
    net = multilayer(6, (8, 5), 2, bias=True)
    params = net.xavier_init(np.random.default_rng(3))
    normals = np.random.default_rng(3).standard_normal(net.nparams - net.nbiases)
    assert not params[:net.nbiases].any()
    pos = 0
    for block, (receivers, senders) in zip(blocks_of(net, params), [(8, 6), (5, 8), (2, 5)]):
        drawn = normals[pos:pos + receivers * senders].reshape(receivers, senders)
        np.testing.assert_allclose(block / drawn, math.sqrt(2.0 / (senders + receivers)), rtol=1e-14)
        pos += receivers * senders


@pytest.mark.parametrize("out_type, last_norm", [(3, 0.01), (2, 1.0)])
def test_normc_scales_every_receivers_row_and_the_last_block_for_linear_outputs(out_type, last_norm):
    """winit 1: each receiver's incoming weights in a block have norm 1; the block before the last update block
    (b == nblocks - 2: hidden 2 -> output) has 0.01 when the outputs are linear."""
    net = multilayer(6, (8, 5), 2, bias=True, out_type=out_type)
    params = net.normc_init(np.random.default_rng(4))
    assert not params[:net.nbiases].any()
    norms = [np.sqrt(np.square(block).sum(axis=1)) for block in blocks_of(net, params)]
    np.testing.assert_allclose(np.concatenate(norms[:-1]), 1.0, rtol=1e-12)
    np.testing.assert_allclose(norms[-1], last_norm, rtol=1e-12)


def test_uniform_init_fills_every_block_within_wrange():
    net = multilayer(6, (8, 5), 2, bias=True, action_noise=2)
    params = net.uniform_init(np.random.default_rng(5), 0.5)
    weights = params[net.nbiases:net.nparams - net.nnoise]
    assert not params[:net.nbiases].any() and not params[net.nparams - net.nnoise:].any()
    assert np.abs(weights).max() <= 0.5 and np.abs(weights).max() > 0.45 and weights.size == 6 * 8 + 8 * 5 + 5 * 2


# -- the double pole: the scalar kernel runs it, the lanes refuse it -------------------------------------


def test_double_pole_runs_a_multilayer_network_on_the_scalar_kernel():
    # an evorobotpy2 file: evorobotpy's refuse these layers (its evonet builds no connections for them)
    task = Task(parse_config("[EXP]\nenvironment = ErDpole\n[POLICY]\nnhiddens = 4\nnhiddens2 = 3\nnlayers = 2\n"
                             "bias = 1\nmaxsteps = 300\n"))
    assert task.network.layers == (5, 3) and type(task.rollout) is DoublePoleRollout
    with pytest.raises(ValueError, match="one hidden layer at most"):
        DoublePoleLanes(task.network)
    rng = np.random.default_rng(6)
    lengths = []
    for scale in (0.5, 2.0):
        params = task.initial_params(int(scale * 10)) * scale + rng.normal(0, 0.2, task.nparams)
        states = physics.sample_initial_states(rng, 4)
        returns, steps = task.episodes(params, states)
        ref_returns, ref_steps = run_episodes(DoublePole(max_steps=300), task.network, params,
                                              double_pole_resets(states), 300)
        np.testing.assert_array_equal(returns, ref_returns)
        np.testing.assert_array_equal(steps, ref_steps)
        lengths.extend(steps)
    assert len(set(lengths)) > 1


# -- from_ini -------------------------------------------------------------------------------------------


ADAPT_INI = """[ADAPT]
environment = ErDpole
[POLICY]
nhiddens = 4
bias = 1
out_type = 3
afunction = 2
normalize = {normalize}
clip = 1
action_noise = {noise}
action_noise_range = 0.1
"""


def ini_file(tmp_path, normalize=1, noise=0):
    path = tmp_path / "policy.ini"
    path.write_text(ADAPT_INI.format(normalize=normalize, noise=noise))
    return path


def reference_network(policy, **kw):
    net = make_network(0, 3, 4, 2, bias=True, afunction=2, out_type=3, clip=True, **kw)
    assert net.nparams == policy.nparams == (4 + 2) + 3 * 4 + 4 * 2
    return net


def test_from_ini_acts_as_the_network_of_its_file(tmp_path):
    policy = from_ini(ini_file(tmp_path), 3, 2)
    net = reference_network(policy, normalize=True)
    rng = np.random.default_rng(7)
    params, mean, std = rng.normal(0, 1, policy.nparams), rng.normal(0, 1, 3), rng.uniform(0.5, 2, 3)
    policy.set_params(np.concatenate([params, mean, std]))  # a genotype file with normalize = 1
    net.set_normalization(mean, std)
    xs = rng.normal(0, 3, (10, 3))
    for episode in range(2):
        policy.reset()
        ours = np.array([policy.act(x) for x in xs])
        assert ours.dtype == np.float32 and ours.shape == (10, 2)
        np.testing.assert_array_equal(ours, reference_run(net, params, xs)[1])
    policy.set_params(params)  # the parameters alone: the normalisation stays
    policy.reset()
    np.testing.assert_array_equal(policy.act(xs[0]), reference_run(net, params, xs[:1])[1][0])


def test_from_ini_refuses_bad_genotypes_and_observations_in_one_line(tmp_path):
    policy = from_ini(ini_file(tmp_path), 3, 2)
    with pytest.raises(ValueError, match=r"expected 26 parameters, or 32: the parameters, then the 3 means"):
        policy.set_params(np.zeros(27))
    plain = from_ini(ini_file(tmp_path, normalize=0), 3, 2)
    with pytest.raises(ValueError, match=r"genotype of shape \(32,\): expected 26 parameters$"):
        plain.set_params(np.zeros(32))
    with pytest.raises(ValueError, match="expected 3 values"):
        plain.act(np.zeros(4))
    with pytest.raises(ValueError, match="not finite"):
        plain.act([0.0, math.nan, 1.0])
    with pytest.raises(ValueError, match="n_outputs = 0: expected an integer >= 1"):
        from_ini(ini_file(tmp_path), 3, 0)
    with pytest.raises(ConfigError, match="no such file"):
        from_ini(tmp_path / "missing.ini", 3, 2)


def test_from_ini_action_noise_is_seeded_by_reset(tmp_path):
    """action_noise = 1: each action gets 0.1 x one N(0, 1) draw a step from RandomState(seed) (reset(seed))."""
    policy = from_ini(ini_file(tmp_path, normalize=0, noise=1), 3, 2)
    net = reference_network(policy, action_noise=1, action_noise_range=0.1)
    rng = np.random.default_rng(8)
    params, xs = rng.normal(0, 1, policy.nparams), rng.normal(0, 1, (5, 3))
    policy.set_params(params)
    expected = reference_run(net, params, xs, seed=11)[1]
    assert expected.tolist() != reference_run(net, params, xs, seed=12)[1].tolist()  # the noise shows
    for _ in range(2):
        policy.reset(seed=11)
        np.testing.assert_array_equal(np.array([policy.act(x) for x in xs]), expected)
    policy.reset()
    assert policy.act(xs[0]).tolist() != expected[0].tolist()  # the draws go on: not the first step's again


def test_from_ini_builds_a_multilayer_network(tmp_path):
    """A multi-layer evorobotpy2 file (an [ADAPT] file refuses nlayers > 1 for architecture 0), logistic outputs,
    clipped inputs."""
    (tmp_path / "any.ini").write_text("[EXP]\nenvironment = X\n[POLICY]\nnhiddens = 4\nnhiddens2 = 3\nnlayers = 2\n"
                                      "bias = 1\nout_type = 1\nafunction = 2\nclip = 1\n")
    policy = from_ini(tmp_path / "any.ini", 3, 2)
    net = multilayer(3, (5, 3), 2, bias=True, out_type=1, afunction=2, clip=True)
    assert policy.nparams == net.nparams == evonet_nparams(3, (5, 3), 2, True)
    rng = np.random.default_rng(9)
    params, xs = rng.normal(0, 1, policy.nparams), rng.normal(0, 3, (6, 3))
    policy.set_params(params)
    policy.reset()
    np.testing.assert_array_equal(np.array([policy.act(x) for x in xs]), reference_run(net, params, xs)[1])


EVOROBOTPY2_INI = """[EXP]
environment = ErDpole

[ALGO]
maxmsteps = 1
stepsize = 0.01
noiseStdDev = 0.02
sampleSize = 20

[POLICY]
episodes = 1
maxsteps = 1000
nhiddens = 4
nhiddens2 = 3
nlayers = 2
bias = 1
out_type = 2
architecture = 0
afunction = 2
"""


def test_from_ini_reads_an_evorobotpy2_multilayer_file(tmp_path):
    path = tmp_path / "ErDpole2.ini"
    path.write_text(EVOROBOTPY2_INI)
    policy = from_ini(path, 3, 1)
    net = multilayer(3, (5, 3), 1, bias=True, afunction=2, out_type=2)
    assert policy.network.layers == (5, 3) and policy.nparams == net.nparams == evonet_nparams(3, (5, 3), 1, True)
    rng = np.random.default_rng(10)
    params, xs = rng.normal(0, 1, policy.nparams), rng.normal(0, 1, (4, 3))
    policy.set_params(params)
    policy.reset()
    np.testing.assert_array_equal(np.array([policy.act(x) for x in xs]), reference_run(net, params, xs)[1])
