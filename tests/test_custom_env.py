"""Users' own environments (evorobotpy2's custom modules, ``module:Class``): found beside the config
before the Python path, seeded from the keyed episode seed, body parameters at the genotype's end,
one-line refusals, the same run on 1 and 2 workers.

The envs are our own, written beside each test's config. ``envBodyCustom`` (gym 0.23's API) pays
p0 + 10 p1 + a x a step, p its 2 body parameters, a the action, x the observation's first value
(drawn from numpy's global generator at reset), for 4 steps: a network whose parameters are all 0
acts a = 0 (tanh(0) mapped onto [-1, 1]), so its return is 4 (p0 + 10 p1) whatever the start.
"""

import filecmp
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from evoseed import keys
from evoseed.config import ConfigError, load_config
from evoseed.envs.user_env import UserEnv
from evoseed.io.files import GenotypeError, load_genotype
from evoseed.parallel import SerialCommunicator
from evoseed.policies.networks import initial_params
from evoseed import postevaluate
from evoseed.task import GymTask, Task
from evoseed.train import train

BODY_ENV = '''
import numpy as np
from gymnasium import spaces


class customEnv:
    """gym 0.23's API: 2 observations, 1 action in [-1, 1], 2 body parameters; 4 steps. The class
    keeps a log of its instances' calls (evoseed makes one instance per episode)."""
    log = {"body": [], "episode_bodies": [], "seeds": [], "actions": [], "resets": []}

    def __init__(self):
        self.observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.rng = np.random.RandomState(0)
        self.resets = 0

    def getNumParams(self):
        return 2

    def setParams(self, params):
        self.log["body"].append(np.array(params))
        self.body = params

    def seed(self, seed):
        self.log["seeds"].append(seed)
        self.rng = np.random.RandomState(seed)

    def reset(self):
        self.t = 0
        self.resets += 1  # an instance's later resets start elsewhere: its episodes depend on the earlier ones
        self.log["resets"].append(self.resets)
        self.log["episode_bodies"].append(np.array(self.body))
        start = np.random.uniform(-1, 1) + 0.25 * (self.resets - 1)
        self.obs = np.array([start, self.rng.uniform(-1, 1)], dtype=np.float32)
        return self.obs

    def step(self, action):
        self.t += 1
        self.log["actions"].append(float(action[0]))
        reward = self.body[0] + 10.0 * self.body[1] + float(action[0]) * float(self.obs[0])
        return self.obs, reward, self.t >= 4, {}
'''


def log_of(task):
    """The env class's log of calls (BODY_ENV)."""
    log = type(task.env.inner).log
    return log


def clear(log):
    for calls in log.values():
        calls.clear()


# no body; the same env twice, once with gym 0.23's API (customEnv), once Gymnasium's (``:Flat``)
FLAT_ENV = '''
import gymnasium
import numpy as np
from gymnasium import spaces


class customEnv:
    """Reward = the action, {steps} steps; observation always 0."""
    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self):
        self.t = 0
        return np.zeros(2, dtype=np.float32)

    def step(self, action):
        self.t += 1
        return np.zeros(2, dtype=np.float32), float(action[0]) * {scale}, self.t >= {steps}, {{}}


class Flat(gymnasium.Env):
    observation_space = customEnv.observation_space
    action_space = customEnv.action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, dtype=np.float32), {{}}

    def step(self, action):
        self.t += 1
        return np.zeros(2, dtype=np.float32), float(action[0]) * {scale}, self.t >= {steps}, False, {{}}
'''


def ini_text(environment, normalize=0, maxmsteps=0.002, pairs=2, nhiddens=2, action_noise=0):
    return textwrap.dedent(f"""\
        [ADAPT]
        environment = {environment}
        maxmsteps = {maxmsteps}
        sampleSize = {pairs}
        stepsize = 0.05
        noiseStdDev = 0.1
        [POLICY]
        ntrials = 2
        nttrials = 2
        maxsteps = 50
        nhiddens = {nhiddens}
        bias = 1
        out_type = 2
        normalize = {normalize}
        action_noise = {action_noise}
        """)


def write_env(folder, environment, module_text, module=None, **ini):
    """``module_text`` as ``<module>.py`` (default: the environment's name) beside ``<folder>/run.ini``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{module or environment.split(':')[0]}.py").write_text(module_text)
    path = folder / "run.ini"
    path.write_text(ini_text(environment, **ini))
    return path


def body_task(tmp_path, **ini) -> GymTask:
    return Task(load_config(write_env(tmp_path, "envBodyCustom", BODY_ENV, **ini)))


# -- body parameters ---------------------------------------------------------------------------

def test_body_parameters_are_the_genotype_last_two_values(tmp_path):
    task = body_task(tmp_path)
    log = log_of(task)
    assert isinstance(task, GymTask) and isinstance(task.env, UserEnv)
    assert task.body_size == 2 and task.nparams == task.network.nparams + 2
    np.testing.assert_array_equal(log["body"][0], [0.0, 0.0])  # set to 0 at construction, as evorobotpy2
    clear(log)
    bodies = np.array([[0.25, 0.5], [-1.5, 0.125], [3.0, -0.75]])
    params_kn = np.hstack([np.zeros((3, task.network.nparams)), bodies])
    seeds = task.episode_conditions(1, keys.TEST, episodes=2)
    returns, steps = task.batch(params_kn, seeds)
    np.testing.assert_array_equal(steps, 4)
    expected = 4 * (bodies[:, 0] + 10 * bodies[:, 1])  # the network acts 0: the body pays alone
    np.testing.assert_allclose(returns, np.repeat(expected[:, None], 2, axis=1), rtol=1e-12)
    np.testing.assert_array_equal(log["episode_bodies"], np.repeat(bodies, 2, axis=0))
    assert set(log["actions"]) == {0.0}


def test_body_parameters_do_not_reach_the_network(tmp_path):
    """Two genotypes alike but for the body act alike; the network reads its own part only (with
    diagonal action noise, whose scales are the network part's last values: evorobotpy2's evonet)."""
    task = body_task(tmp_path, action_noise=2)
    rng = np.random.default_rng(3)
    network = rng.normal(0, 0.5, task.network.nparams)
    params_kn = np.array([np.concatenate([network, [0.0, 0.0]]), np.concatenate([network, [7.0, -9.0]])])
    seeds = task.episode_conditions(2, keys.TEST, episodes=3)
    log = log_of(task)
    clear(log)
    task.episodes(params_kn[0], seeds)
    first = list(log["actions"])
    clear(log)
    returns, _ = task.episodes(params_kn[1], seeds)
    assert first == log["actions"] and len(first) == 12 and len(set(first)) > 1
    bare, _ = task.episodes(params_kn[0], seeds)
    np.testing.assert_allclose(returns - bare, 4 * (7.0 - 90.0), rtol=1e-12)


def test_initial_centroid_has_the_body_at_zero(tmp_path):
    task = body_task(tmp_path)
    centroid = task.initial_params(5)
    assert centroid.shape == (task.network.nparams + 2,)
    np.testing.assert_array_equal(centroid[-2:], 0.0)
    network = initial_params(task.network, task.config.policy, keys.keyed_rng(5, keys.INIT))
    np.testing.assert_array_equal(centroid[:-2], network)
    assert np.any(network != 0)


def test_normalized_genotype_file_is_network_body_means_stds(tmp_path, capsys):
    ini = write_env(tmp_path, "envBodyCustom", BODY_ENV, normalize=1)
    task = Task(load_config(ini))
    n = task.network.nparams
    assert task.genotype_size == n + 2 + 2 * 2
    vector = np.concatenate([np.zeros(n), [0.25, 0.5], [0.1, -0.2], [2.0, 4.0]])
    np.save(tmp_path / "g.npy", vector)
    result = postevaluate.test_genotype(str(ini), str(tmp_path / "g.npy"), episodes=3, out=lambda line: None)
    assert result["mean"] == pytest.approx(4 * (0.25 + 5.0), rel=1e-12) and result["steps"] == 12
    np.save(tmp_path / "short.npy", vector[:-1])
    with pytest.raises(GenotypeError, match=rf"needs {n + 6} values: {n + 2} parameters \({n} of the network, "
                                            r"then 2 of the body\), then the 2 means"):
        load_genotype(tmp_path / "short.npy", task.genotype_size, task.genotype_needs())


# -- episode starts ----------------------------------------------------------------------------

def test_episode_start_is_a_function_of_its_seed(tmp_path):
    """reset(seed=s): numpy's global generator and the env's seed(s), on a new instance, so an
    episode does not depend on the episodes before it (BODY_ENV's instances start further each reset)."""
    task = body_task(tmp_path)
    env, log = task.env, log_of(task)
    for s in (7, 123456789, 2**32 - 1, 7):
        np.random.seed(99)
        obs, _ = env.reset(seed=s)
        expected = [np.random.RandomState(s).uniform(-1, 1), np.random.RandomState(s).uniform(-1, 1)]
        np.testing.assert_array_equal(obs, np.array(expected, dtype=np.float32))
        assert log["seeds"][-1] == s and log["resets"][-1] == 1
    params = np.random.default_rng(4).normal(0, 1, task.nparams)
    seeds = np.array([5, 6, 5], dtype=np.uint32)
    returns, _ = task.episodes(params, seeds)
    assert returns[0] == returns[2] != returns[1]


def test_gymnasium_class_and_customenv_of_one_module(tmp_path):
    """``module:Class`` names a class (here a gymnasium.Env, reset(seed=)); the plain name takes customEnv."""
    text = FLAT_ENV.format(steps=3, scale=1.0)
    old = Task(load_config(write_env(tmp_path / "a", "envFlatCustom", text)))
    new = Task(load_config(write_env(tmp_path / "b", "envFlatCustom:Flat", text)))
    assert not old.env.gymnasium_api and new.env.gymnasium_api and new.body_size == 0
    params = np.full(old.nparams, 0.3)  # observation 0: every unit sees its bias alone
    seeds = old.episode_conditions(1, keys.TEST, episodes=2)
    for task in (old, new):
        returns, steps = task.episodes(params, seeds)
        np.testing.assert_array_equal(steps, 3)
        assert returns[0] == returns[1] and abs(returns[0] - 3 * np.tanh(0.3 + 0.3 * np.tanh(0.3) * 2)) < 1e-5


def test_module_beside_the_ini_comes_before_the_python_path(tmp_path, monkeypatch):
    on_path = tmp_path / "site"
    on_path.mkdir()
    (on_path / "envPickCustom.py").write_text(FLAT_ENV.format(steps=2, scale=-1.0))
    monkeypatch.syspath_prepend(str(on_path))
    beside = Task(load_config(write_env(tmp_path / "beside", "envPickCustom", FLAT_ENV.format(steps=2, scale=1.0))))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "run.ini").write_text(ini_text("envPickCustom"))
    path_task = Task(load_config(elsewhere / "run.ini"))
    params = np.full(beside.nparams, 0.3)
    seeds = beside.episode_conditions(1, keys.TEST, episodes=1)
    ret_beside, _ = beside.episodes(params, seeds)
    ret_path, _ = path_task.episodes(params, seeds)
    assert ret_beside[0] > 0 and ret_path[0] == -ret_beside[0]
    assert beside.env_source == tmp_path / "beside" / "envPickCustom.py" and path_task.env_source is None


# -- refusals, one line each -------------------------------------------------------------------

def _refusal(tmp_path, environment, module_text=None, module=None):
    if module_text is None:
        tmp_path.mkdir(parents=True, exist_ok=True)
        ini = tmp_path / "run.ini"
        ini.write_text(ini_text(environment))
    else:
        ini = write_env(tmp_path, environment, module_text, module)
    with pytest.raises(ConfigError) as info:
        Task(load_config(ini))
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{ini}: [ADAPT] environment = {environment!r}: "), message
    return message


def body_count(text: str) -> str:
    """BODY_ENV with getNumParams() returning ``text``."""
    return BODY_ENV.replace("        return 2\n", f"        return {text}\n")


@pytest.mark.parametrize("case,module_text,expected", [
    ("no class", "X = 1\n", "has no class customEnv (evorobotpy2's custom environments define one"),
    ("import fails", "import no_such_dependency_xyz\n",
     "importing module envBadCustom ({path}) failed: No module named 'no_such_dependency_xyz'"),
    ("raises", "raise RuntimeError('broken')\n", "failed: RuntimeError: broken"),
    ("constructor", "class customEnv:\n    def __init__(self):\n        raise ValueError('no')\n",
     "customEnv of envBadCustom ({path}): customEnv() failed: ValueError: no"),
    ("count text", body_count("'3'"), "getNumParams() returned '3': expected a non-negative integer"),
    ("count negative", body_count("-1"), "getNumParams() returned -1"),
    ("count float", body_count("2.0"), "getNumParams() returned 2.0"),
    ("no setParams", BODY_ENV.replace("def setParams", "def other"), "has getNumParams but no setParams(params)"),
    ("no spaces", BODY_ENV.replace("self.action_space =", "self.other ="), "has no action_space"),
    ("bad space", BODY_ENV.replace("spaces.Box(-1.0, 1.0, (2,), np.float32)", "spaces.Discrete(3)"),
     "observation space Discrete(3) is not supported"),
])
def test_bad_custom_module_is_one_line(tmp_path, case, module_text, expected):
    message = _refusal(tmp_path, "envBadCustom", module_text)
    assert expected.format(path=tmp_path / "envBadCustom.py") in message, message


def test_missing_module_is_one_line(tmp_path):
    assert "no module envMissingCustom (envMissingCustom.py) beside the config or on the Python path" in \
        _refusal(tmp_path, "envMissingCustom")
    assert "unknown environment" in _refusal(tmp_path / "b", "NoSuchThing")  # not named as evorobotpy2's


def test_missing_box2d_names_the_extra(tmp_path):
    try:
        import Box2D  # noqa: F401
        pytest.skip("Box2D is installed")
    except ImportError:
        pass
    message = _refusal(tmp_path, "envBoxCustom", "import Box2D\n")
    assert "No module named 'Box2D'" in message and 'pip install "evoseed[box2d]"' in message


def test_a_module_imported_already_is_not_shadowed(tmp_path):
    message = _refusal(tmp_path, "random", "class customEnv:\n    pass\n")
    assert "a module named random is imported already" in message and "rename the file" in message


def test_bad_answers_mid_episode_are_one_line(tmp_path):
    five = BODY_ENV.replace("self.t >= 4, {}", "self.t >= 4, False, {}")
    task = Task(load_config(write_env(tmp_path / "a", "envFiveCustom", five)))
    with pytest.raises(ConfigError, match=r"^customEnv of envFiveCustom \(.*\): step\(\) returned \(array"
                                          r".*expected \(observation, reward, done, info\), gym 0.23's API$"):
        task.episodes(np.zeros(task.nparams), np.array([1], dtype=np.uint32))
    short = BODY_ENV.replace("return self.obs\n", "return self.obs[:1]\n")
    task = Task(load_config(write_env(tmp_path / "b", "envShortCustom", short)))
    with pytest.raises(ConfigError, match=r"reset\(\) returned the observation array\(\[.*\], dtype=float32\): expected 2 numbers"):
        task.episodes(np.zeros(task.nparams), np.array([1], dtype=np.uint32))


# -- training ----------------------------------------------------------------------------------

FILES = ["statS1.npy", "centroidS1.npy", "bestgS1.npy", "bestS1.npy"]


def test_training_is_the_same_on_2_workers_and_copies_the_module(tmp_path):
    ini = write_env(tmp_path / "cfg", "envBodyCustom", BODY_ENV, maxmsteps=0.0006, pairs=3)
    summaries = train(str(ini), seed=1, outdir=str(tmp_path / "w1"), comm=SerialCommunicator(), quiet=True)
    assert summaries[0].generations >= 3
    centroid = np.load(tmp_path / "w1" / "centroidS1.npy")
    assert np.any(centroid[-2:] != 0)  # the body evolved
    assert (tmp_path / "w1" / "envBodyCustom.py").read_text() == BODY_ENV  # beside the config's copy,
    copy = Task(load_config(tmp_path / "w1" / "run.ini"))  # where --resume finds it first
    assert copy.env_source == tmp_path / "w1" / "envBodyCustom.py"
    proc = subprocess.run([sys.executable, "-m", "evoseed", "train", "-f", str(ini), "-s", "1", "-d",
                           str(tmp_path / "w2"), "-w", "2", "-q"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in FILES:
        assert filecmp.cmp(tmp_path / "w1" / name, tmp_path / "w2" / name, shallow=False), name
