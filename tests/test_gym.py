"""Gymnasium tasks: the compiled act against ``network.act``, keyed reset seeds, training files,
bit-for-bit runs for any number of workers, one-line errors, the double pole as a Gymnasium id."""

import filecmp
import functools
import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from evoseed.config import ConfigError, parse_config
from evoseed.envs import GYM_IDS, physics, register_gym_ids
from evoseed import keys
from evoseed.io.files import load_stats
from evoseed.policies.compiled import action_constants, network_spec, normalization, pack_lstm, work_size
from evoseed.rollouts.gym import ActionMap, GymRollout, act, make_env
from evoseed.rollouts.reference import run_episodes
from evoseed.parallel import SerialCommunicator
from evoseed.policies import make_network
from evoseed.task import DoublePoleTask, GymTask, Task, episode_seeds, episode_states
from evoseed.train import train

from conftest import CONFIG, REFERENCE_DIR


def config_text(environment, maxmsteps=0.01, pairs=3, same=1, ntrials=2, nttrials=3, maxsteps=1000,
                nhiddens=3, architecture=0, out_type=2, afunction=2, noise_std=0.1, stepsize=0.05):
    return f"""[ADAPT]
environment = {environment}
maxmsteps = {maxmsteps}
sampleSize = {pairs}
sameenvcond = {same}
stepsize = {stepsize}
noiseStdDev = {noise_std}
[POLICY]
ntrials = {ntrials}
nttrials = {nttrials}
maxsteps = {maxsteps}
nhiddens = {nhiddens}
bias = 1
out_type = {out_type}
architecture = {architecture}
afunction = {afunction}
"""


def task_for(environment, **kw):
    return Task(parse_config(config_text(environment, **kw), source="gym.ini"))


# -- small envs with odd spaces or diverging numbers, registered for these tests only ----------

class _Toy(gym.Env):
    """2 observations, reward 1 a step; ``bad`` = 'reward' or 'obs' turns step 3's into NaN."""

    def __init__(self, observation_space=None, action_space=None, bad=None):
        self.observation_space = observation_space or spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = action_space or spaces.Discrete(2)
        self.bad = bad
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.observation_space.sample(), {}

    def step(self, action):
        self.t += 1
        obs = np.zeros(2, dtype=np.float32)
        reward = 1.0
        if self.t == 3 and self.bad == "reward":
            reward = math.nan
        if self.t == 3 and self.bad == "obs":
            obs[1] = np.nan
        return obs, reward, False, False, {}


TOYS = {
    "evoseedtest/DictObs-v0": dict(observation_space=spaces.Dict({"a": spaces.Box(-1, 1, (2,))})),
    "evoseedtest/ImageObs-v0": dict(observation_space=spaces.Box(0, 255, (8, 8, 3), np.uint8)),
    "evoseedtest/MultiDiscrete-v0": dict(action_space=spaces.MultiDiscrete([2, 3])),
    "evoseedtest/NanReward-v0": dict(bad="reward"),
    "evoseedtest/NanObs-v0": dict(bad="obs"),
}
for _id, _kw in TOYS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=functools.partial(_Toy, **_kw), max_episode_steps=20)


NO_STATS = np.zeros(64)  # statistics buffer act() writes only when collecting


# -- the compiled act is network.act -----------------------------------------------------------

NETWORKS = [dict(architecture=0, nhiddens=5, afunction=2, out_type=2),
            dict(architecture=0, nhiddens=0, afunction=2, out_type=3),
            dict(architecture=1, nhiddens=4, afunction=2, out_type=1),
            dict(architecture=3, nhiddens=4, afunction=3, out_type=2)]


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1"])
@pytest.mark.parametrize("kw", NETWORKS, ids=lambda kw: f"arch{kw['architecture']}-h{kw['nhiddens']}-o{kw['out_type']}")
def test_compiled_act_equals_network_act(env_id, kw):
    env = make_env(env_id, 1000)
    actions = ActionMap(env.observation_space, env.action_space, kw["out_type"])
    net = make_network(kw["architecture"], actions.ninputs, kw["nhiddens"], actions.noutputs, bias=True,
                       afunction=kw["afunction"], out_type=kw["out_type"])
    rng = np.random.default_rng(7)
    rollout = GymRollout(env, net, actions, 200)
    spec = network_spec(net)
    for scale in (0.5, 2.0):
        params = net.xavier_init(rng) * scale + rng.normal(0, 0.2, net.nparams)
        # step by step on random observations, the recurrent state carried along
        net.set_params(params)
        net.reset()
        rollout.prepare(params)
        work = np.zeros(work_size(spec))
        out = np.zeros(actions.noutputs, dtype=actions.dtype if not actions.discrete else np.float64)
        for obs in rng.normal(0, 2.0, (30, actions.ninputs)).astype(np.float32):
            expected = actions.action(net.act(obs))
            code = act(spec, params, rollout.packed, obs, work, normalization(net), NO_STATS, False,
                       action_constants(net), actions.discrete, actions.bounds, out)
            if actions.discrete:
                assert actions.start + code == expected
            else:
                assert code == 0 and out.dtype == expected.dtype
                np.testing.assert_array_equal(out, expected)
        # whole episodes: the same returns and steps, number for number
        seeds = episode_seeds(3, keys.TEST, episodes=3)
        returns, steps, _ = rollout.items(params[None, :], seeds, np.zeros(3, dtype=np.int64), np.arange(3))
        ref_r, ref_n = run_episodes(env, net, params, [{"seed": int(s)} for s in seeds], 200, action_of=actions.action)
        np.testing.assert_array_equal(returns, ref_r)
        np.testing.assert_array_equal(steps, ref_n)


def test_box_actions_span_the_bounds_and_discrete_ties_take_the_lowest_index():
    pendulum = make_env("Pendulum-v1", 200)
    tanh = ActionMap(pendulum.observation_space, pendulum.action_space, out_type=2)
    assert [float(tanh.action(np.float32([o]))[0]) for o in (-1.0, 0.0, 0.5, 1.0)] == [-2.0, 0.0, 1.0, 2.0]
    linear = ActionMap(pendulum.observation_space, pendulum.action_space, out_type=3)
    assert [float(linear.action(np.float32([o]))[0]) for o in (-7.0, 1.5, 7.0)] == [-2.0, 1.5, 2.0]
    assert tanh.action(np.float32([np.nan])) is None
    # ErDpole's unbounded Box: the raw outputs, as the kernel takes them
    dpole = make_env("evoseed/ErDpole-v0", 1000)
    raw = ActionMap(dpole.observation_space, dpole.action_space, out_type=2)
    assert float(raw.action(np.float32([0.25]))[0]) == 0.25
    # saturated equal outputs: the first index, in the compiled act too
    cartpole = make_env("CartPole-v1", 500)
    discrete = ActionMap(cartpole.observation_space, cartpole.action_space, out_type=2)
    net = make_network(0, 4, 0, 2, bias=True, out_type=2)
    params = np.zeros(net.nparams)
    params[:2] = 20.0  # both output biases: tanh saturates to exactly 1
    spec = network_spec(net)
    code = act(spec, params, np.zeros((1, 1)), np.ones(4, np.float32), np.zeros(work_size(spec)), normalization(net),
               NO_STATS, False, action_constants(net), True, discrete.bounds, np.zeros(1))
    assert code == 0 == discrete.action(np.float32([1.0, 1.0]))


def test_lstm_packing_is_used():
    task = task_for("Pendulum-v1", architecture=3, nhiddens=3, afunction=3)
    params = task.initial_params(1)
    task.rollout.prepare(params)
    expected = np.zeros_like(task.rollout.packed)
    pack_lstm(task.rollout.spec, params, expected)
    np.testing.assert_array_equal(task.rollout.packed, expected)


def test_non_finite_rewards_and_observations_give_nan_without_crashing():
    for env_id, steps in (("evoseedtest/NanReward-v0", 3), ("evoseedtest/NanObs-v0", 3)):
        task = task_for(env_id, maxsteps=20)
        returns, n = task.episodes(task.initial_params(1), task.episode_conditions(1, keys.TEST, episodes=2))
        assert np.all(np.isnan(returns)) and list(n) == [steps, steps], (env_id, returns, n)
    task = task_for("evoseedtest/NanReward-v0", maxsteps=2)
    returns, n = task.episodes(task.initial_params(1), task.episode_conditions(1, keys.TEST, episodes=2))
    assert list(returns) == [2.0, 2.0] and list(n) == [2, 2]


# -- keyed conditions ------------------------------------------------------------------------

def test_episode_conditions_are_pure_functions_of_keys():
    gym_task = task_for("CartPole-v1")
    a = gym_task.episode_conditions(5, keys.EPISODES, 3, 1, 0, episodes=6)
    assert a.dtype == np.uint32 and a.shape == (6,)
    np.testing.assert_array_equal(a, task_for("CartPole-v1").episode_conditions(5, keys.EPISODES, 3, 1, 0, episodes=6))
    np.testing.assert_array_equal(
        a, keys.keyed_rng(5, keys.EPISODES, 3, 1, 0).integers(0, 2**32, size=6, dtype=np.uint32))
    assert not np.array_equal(a, gym_task.episode_conditions(5, keys.EPISODES, 3, 1, 1, episodes=6))
    assert not np.array_equal(a, gym_task.episode_conditions(6, keys.EPISODES, 3, 1, 0, episodes=6))
    # the same seeds give the same episodes, whatever ran before on the env instance
    params = gym_task.initial_params(2) * 3
    first, _ = gym_task.episodes(params, a)
    gym_task.episodes(params * -1, a[::-1])
    again, _ = gym_task.episodes(params, a)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(gym_task.batch(params[None], a)[0][0], first)
    # the double pole keeps its states
    dpole = task_for("ErDpole")
    np.testing.assert_array_equal(dpole.episode_conditions(5, keys.EPISODES, 3, episodes=4),
                                  episode_states(5, keys.EPISODES, 3, episodes=4))


# -- the double pole as a Gymnasium id ------------------------------------------------------------

def test_double_pole_gymnasium_ids():
    register_gym_ids()  # again: a no-op
    for env_id in GYM_IDS:
        env = gym.make(env_id)
        assert env.spec.max_episode_steps == 1000
        obs, _ = env.reset(seed=1)
        assert obs.shape == ((6,) if "Vel" in env_id else (3,))
    assert isinstance(task_for("ErDpole"), DoublePoleTask)
    assert isinstance(task_for("evoseed/ErDpole-v0"), GymTask)


def test_erdpole_through_gymnasium_equals_the_kernel():
    """evorobotpy's published LSTM on ErDpole: Gym path (reset seeds) = kernel (the states they draw)."""
    config = parse_config(CONFIG.read_text().replace("ErDpole", "evoseed/ErDpole-v0"), source="gym.ini")
    gym_task = Task(config)
    kernel_task = Task(parse_config(CONFIG.read_text(), source="k.ini"))
    genotype = np.load(REFERENCE_DIR / "bestgS1.npy")
    seeds = gym_task.episode_conditions(1, keys.TEST, episodes=3)
    states = np.stack([physics.sample_initial_states(np.random.default_rng(int(s)), 1)[0] for s in seeds])
    returns, steps = gym_task.episodes(genotype, seeds)
    k_returns, k_steps = kernel_task.episodes(genotype, states)
    np.testing.assert_array_equal(returns, k_returns)
    np.testing.assert_array_equal(steps, k_steps)
    assert steps.sum() > 1000


def test_erdpole_gym_id_trains_through_the_gym_path(tmp_path):
    path = tmp_path / "gdpole.ini"
    path.write_text(config_text("evoseed/ErDpole-v0", pairs=2, ntrials=1, nttrials=1, maxsteps=100,
                                architecture=3, nhiddens=3, afunction=3))
    lines = []
    train(str(path), seed=1, outdir=str(tmp_path / "out"), comm=SerialCommunicator(), out=lines.append,
          max_generations=2)
    assert lines[0].startswith("seed 1: evoseed/ErDpole-v0,")
    assert load_stats(tmp_path / "out" / "statS1.npy").shape == (2, 6)


# -- training ---------------------------------------------------------------------------------

FILES = ["statS{s}.npy", "centroidS{s}.npy", "bestgS{s}.npy", "bestS{s}.npy"]


def test_cartpole_training_writes_evorobotpy_files_and_is_the_same_on_2_workers(tmp_path):
    path = tmp_path / "cartpole.ini"
    path.write_text(config_text("CartPole-v1", maxmsteps=0.004, pairs=5, same=0, ntrials=2, nttrials=3))
    summaries = train(str(path), seed=4, outdir=str(tmp_path / "w1"), comm=SerialCommunicator(), quiet=True)
    out = tmp_path / "w1"
    for name in FILES:
        assert (out / name.format(s=4)).is_file(), name
    assert (out / "S4.fit").read_text().startswith("Seed 4 gen ")
    stats = load_stats(out / "statS4.npy")
    assert len(stats) == summaries[0].generations >= 2 and stats[-1, 0] >= 4000
    assert np.load(out / "bestgS4.npy").shape == (Task(parse_config(path.read_text())).nparams,)
    proc = subprocess.run([sys.executable, "-m", "evoseed", "train", "-f", str(path), "-s", "4", "-d",
                           str(tmp_path / "w2"), "-w", "2", "-q"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for name in FILES:
        f = name.format(s=4)
        assert filecmp.cmp(out / f, tmp_path / "w2" / f, shallow=False), f


# -- errors ------------------------------------------------------------------------------------

def _error(environment) -> str:
    with pytest.raises(ConfigError) as info:
        task_for(environment)
    message = str(info.value)
    assert "\n" not in message and message.startswith("gym.ini: [ADAPT] environment = ")
    return message


def test_unknown_environment_is_one_line():
    message = _error("CartPol-v1")
    assert "unknown environment" in message and "ErDpole" in message and "Gymnasium id with Box observations" in message
    assert "did you mean CartPole-v1" in message
    assert "evorobotpy's C++ task ErDiscrim is not part of evoseed" in _error("ErDiscrim")
    assert "importing its module failed: No module named 'no_such_module'" in _error("no_such_module:Thing-v0")
    assert "did you mean CartPole-v1" in _error("CartPole")  # versions are not guessed
    assert isinstance(task_for("evoseed.envs:evoseed/ErDpole-v0"), GymTask)  # module:Id imports the module


@pytest.mark.parametrize("env_id,space", [("evoseedtest/DictObs-v0", "observation space Dict("),
                                          ("evoseedtest/ImageObs-v0", "(8, 8, 3)"),
                                          ("evoseedtest/MultiDiscrete-v0", "action space MultiDiscrete(")])
def test_unsupported_spaces_are_one_line(env_id, space):
    message = _error(env_id)
    assert env_id in message and space in message and "not supported" in message


def test_missing_dependency_is_one_line():
    try:
        import Box2D  # noqa: F401
        pytest.skip("Box2D is installed")
    except ImportError:
        pass
    assert "Gymnasium cannot make it: DependencyNotInstalled" in _error("LunarLander-v3")


def test_cli_unknown_environment(tmp_path):
    path = tmp_path / "bad.ini"
    path.write_text(config_text("NoSuchEnv-v0"))
    proc = subprocess.run([sys.executable, "-m", "evoseed", "train", "-f", str(path), "-d", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "[ADAPT] environment = 'NoSuchEnv-v0'" in lines[0], proc.stderr


# -- Gym ids Gymnasium retired -----------------------------------------------------------------

def test_pendulum_v0_runs_pendulum_v1_with_one_notice(capsys, tmp_path):
    from evoseed.envs.retired import RETIRED_IDS

    task = task_for("Pendulum-v0")
    assert isinstance(task, GymTask) and task.env.spec.id == "Pendulum-v1" and task.name == "Pendulum-v0"
    notice = RETIRED_IDS["Pendulum-v0"].notice
    assert task.notices == (notice,) and "\n" not in notice
    assert "runs as Gymnasium's Pendulum-v1" in notice and "speed after its clip to +-8" in notice
    assert task_for("Pendulum-v1").notices == ()
    v1 = task_for("Pendulum-v1")
    genotype = np.random.default_rng(2).normal(0, 0.5, task.nparams)
    seeds = task.episode_conditions(1, keys.TEST, episodes=2)
    np.testing.assert_array_equal(task.episodes(genotype, seeds)[0], v1.episodes(genotype, seeds)[0])
    capsys.readouterr()
    bundled = REFERENCE_DIR / "xpendulum" / "pendulum.ini"  # evorobotpy's own, Pendulum-v0
    proc = subprocess.run([sys.executable, "-m", "evoseed", "train", "-f", str(bundled), "-d", str(tmp_path / "w2"),
                           "-w", "2", "-q", "--max-generations", "1"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines().count(notice) == 1, proc.stderr  # rank 0 alone, once
