"""evorobotpy2's dialect ([EXP], [ALGO], [POLICY]) and its generation: keys, defaults, one-line errors, the
layers of nhiddens2, evalCenter = 0, symseed and the test-episode normalisation (docs/evorobotpy2.md).

The inis here are written for the tests in evorobotpy2's form (its bin/es.py, bin/openaies.py, bin/sss.py and
bin/policy.py read them); evorobotpy2's own files are not part of the repository."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from evoseed.config import EVOROBOTPY2, parse_config
from evoseed.errors import ConfigError
from evoseed.evaluation import plan

SRC = "x/hopper.ini"

# the shape of evorobotpy2's locomotion inis (xhopper/hopper.ini)
HOPPER2 = """[EXP]
environment = HopperBulletEnv-v5

[ALGO]
maxmsteps = 50
stepsize = 0.01
noiseStdDev = 0.02
sampleSize = 20
wdecay = 1
saveeach = 1

[POLICY]
episodes = 1
pepisodes = 3
maxsteps = 1000
nhiddens = 50
nlayers = 1
bias = 1
out_type = 3
architecture = 0
afunction = 2
winit = 1
action_noise = 1
normalize = 1
clip = 1
"""


def error_of(text: str) -> str:
    with pytest.raises(ConfigError) as info:
        parse_config(text, SRC)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{SRC}: "), message
    return message


def test_an_evorobotpy2_ini_loads_with_its_keys_and_defaults():
    cfg = parse_config(HOPPER2, SRC)
    a, p = cfg.adapt, cfg.policy
    assert cfg.dialect == EVOROBOTPY2 and cfg.evorobotpy2
    assert (a.environment, a.algo, a.maxmsteps, a.sample_size, a.wdecay, a.saveeach) == (
        "HopperBulletEnv-v5", "Salimans", 50, 20, 1, 1)
    assert (p.ntrials, p.nttrials, p.nhiddens, p.clip, p.normalize, p.action_noise) == (1, 3, 50, 1, 1, 1)
    # evorobotpy2's defaults where they are not evorobotpy's: openaies.py's symseed 1, no centroid evaluation,
    # normalisation from the test's episodes
    assert (a.symseed, a.evalcenter, a.normfrom) == (1, 0, "test")


def test_evorobotpy2_policy_defaults():
    """bin/policy.py: nttrials = 1 (evorobotpy: 0); nrobots and heterogeneous live in [POLICY]."""
    cfg = parse_config("[EXP]\nenvironment = ErDpole\n[POLICY]\nnrobots = 1\nheterogeneous = 0\n", SRC)
    assert (cfg.policy.ntrials, cfg.policy.nttrials, cfg.adapt.nrobots) == (1, 1, 1)
    assert parse_config("[ADAPT]\nenvironment = ErDpole\n").policy.nttrials == 0


def test_algo_names_of_evorobotpy2():
    assert parse_config("[EXP]\nenvironment = ErDpole\nalgo = OpenAI-ES\n", SRC).adapt.algo == "Salimans"
    assert "[EXP] algo = 'coevo': not supported by evoseed yet (supported: OpenAI-ES, SSS" in error_of(
        "[EXP]\nenvironment = ErDpole\nalgo = coevo\n")
    assert "[EXP] algo = 'Salimans': expected one of OpenAI-ES, SSS" in error_of(
        "[EXP]\nenvironment = ErDpole\nalgo = Salimans\n")


def test_sss_reads_its_own_keys():
    """bin/sss.py reads maxmsteps, mutation, popsize and saveeach: its population is evoseed's sampleSize."""
    cfg = parse_config("[EXP]\nenvironment = ErDpole\nalgo = SSS\n[ALGO]\npopsize = 12\nmutation = 0.05\n", SRC)
    assert (cfg.adapt.algo, cfg.adapt.sample_size, cfg.adapt.noise_std) == ("SSS", 12, 0.05)
    message = error_of("[EXP]\nenvironment = ErDpole\nalgo = SSS\n[ALGO]\nstepsize = 0.1\n")
    assert message == (f"{SRC}: unknown key [ALGO] stepsize: evorobotpy2's SSS does not read it (known keys with "
                       f"algo = SSS: maxmsteps, mutation, popsize, saveeach, checkpointeach, noise_mode, "
                       f"checksumeach, split, normfrom)")
    assert "unknown key [ALGO] popsize: evorobotpy2's OpenAI-ES does not read it" in error_of(
        "[EXP]\nenvironment = ErDpole\n[ALGO]\npopsize = 12\n")
    assert "sampleSize = 7: not supported by evoseed with algo = SSS" in error_of(
        "[EXP]\nenvironment = ErDpole\nalgo = SSS\n[ALGO]\npopsize = 7\n")


@pytest.mark.parametrize("text, expected", [
    ("[EXP]\nenvironment = ErDpole\n[ALGO]\nepisodes = 3\n", "unknown key [ALGO] episodes: it belongs in [POLICY]"),
    ("[EXP]\nenvironment = ErDpole\n[POLICY]\nntrials = 3\n", "unknown key [POLICY] ntrials"),
    ("[EXP]\nenvironment = ErDpole\n[EXP]\n", "duplicate section [EXP]"),
    ("[EXP]\nenvironment = ErDpole\nmaxmsteps = 3\n", "unknown key [EXP] maxmsteps: it belongs in [ALGO]"),
    ("[EXP]\nenvironment = ErDpole\n[ALGO]\nsameenvcond = 1\n", "unknown key [ALGO] sameenvcond"),
    ("[EXP]\nenvironment = ErDpole\n[ALGO]\nsampleSize = 2.5\n", "[ALGO] sampleSize = '2.5': expected an integer"),
    ("[EXP]\nenvironment = ErDpole\n[ALGO]\nsymseed = 2\n", "[ALGO] symseed = '2': expected 0 or 1"),
    ("[EXP]\nenvironment = ErDpole\n[POLICY]\nnrobots = 2\n", "[POLICY] nrobots = '2': not supported by evoseed"),
    ("[EXP]\n[ALGO]\n", "missing key [EXP] environment"),
    ("[ALGO]\nmaxmsteps = 1\n", "unknown section [ALGO] (expected [ADAPT] and [POLICY]; [ALGO] belongs to "
                                "evorobotpy2's files)"),
    ("[EXP]\nenvironment = ErDpole\n[ADAPT]\n", "both [ADAPT]"),
    ("[EXP]\nenvironment = ErDpole\n[EVAL]\n", "unknown section [EVAL] (expected [EXP], [ALGO] and [POLICY])"),
])
def test_evorobotpy2_errors_are_one_line(text, expected):
    assert expected in error_of(text)


def test_to_ini_round_trip_in_the_dialect():
    for text in (HOPPER2, "[EXP]\nenvironment = ErDpole\nalgo = SSS\n[ALGO]\npopsize = 12\nnoise_mode = shared\n"):
        cfg = parse_config(text, SRC)
        copy = cfg.to_ini()
        assert "[EXP]" in copy and "[ADAPT]" not in copy and "evalCenter" not in copy
        assert dataclasses.replace(parse_config(copy, SRC), path=cfg.path) == cfg


def test_keys_evorobotpy2_does_not_read_keep_its_values():
    cfg = parse_config(HOPPER2, SRC)
    with pytest.raises(ConfigError, match="evalCenter = 1: not a key of evorobotpy2's files"):
        dataclasses.replace(cfg, adapt=dataclasses.replace(cfg.adapt, evalcenter=1))


@pytest.mark.parametrize("policy, layers", [
    ("nhiddens = 80\nnhiddens2 = 30\nnlayers = 2\narchitecture = 0", (130, 30)),  # evorobotpy2's xswingup
    ("nhiddens = 50\nnlayers = 3\narchitecture = 0", (50, 50, 50)),
    ("nhiddens = 50\nnhiddens2 = 30\nnlayers = 3\narchitecture = 0", (50, 50, 50)),  # nhiddens2 only with 2 layers
    ("nhiddens = 10\nnhiddens2 = 5\nnlayers = 2\narchitecture = 3", (20,)),  # evonet: one layer when recurrent
    ("nhiddens = 0\nnlayers = 2\narchitecture = 0", ()),
    ("nhiddens = 50\narchitecture = 0", (50,)),
])
def test_hidden_layers_as_evonet_builds_them(policy, layers):
    """lib/evonet.cpp of evorobotpy2 gets nhiddens x nlayers units: the layers split them, the first taking
    what nhiddens2 leaves with nlayers = 2."""
    assert parse_config(f"[EXP]\nenvironment = ErDpole\n[POLICY]\n{policy}\n", SRC).policy.hidden_layers == layers


def test_nhiddens2_must_leave_a_first_layer():
    assert "expected nhiddens2 < 20" in error_of("[EXP]\nenvironment = ErDpole\n[POLICY]\nnhiddens = 10\n"
                                                 "nhiddens2 = 20\nnlayers = 2\n")


def test_multilayer_feed_forward_is_refused_only_in_evorobotpy_files():
    text = "environment = ErDpole\n[POLICY]\nnhiddens = 8\nnlayers = 2\n"
    assert parse_config(f"[EXP]\n{text}", SRC).policy.hidden_layers == (8, 8)
    assert "[POLICY] nlayers = 2: not supported by evoseed" in error_of(f"[ADAPT]\n{text}")


def test_test_episode_quota_as_openaies_counts_it():
    """bin/openaies.py: the allowance grows by 2 sampleSize episodes / 100 a generation (a float sum), and the
    test's episodes collect while fewer than it were collected. 20 pairs, 1 episode: 0.4 a generation; the
    sums 0.4, 0.8, 1.2000000000000002, 1.6, 2.0, 2.4, 2.8, 3.1999999999999997, 3.5999999999999996,
    3.9999999999999996, 4.3999999999999995 let 1, 0, 1, 0, 0, 1, 0, 1, 0, 0, 1 episodes collect."""
    counts = [plan.test_collecting_count(g, 0.4, 3) for g in range(1, 12)]
    assert counts == [1, 0, 1, 0, 0, 1, 0, 1, 0, 0, 1]
    assert [plan.test_collecting_count(g, 50.0, 500) for g in (1, 2, 7)] == [50, 50, 50]
    assert plan.test_collecting_count(1, 5.0, 3) == 3  # at most the test's episodes
    assert plan.test_collecting_count(2, 5.0, 3) == 3
    flags = plan.collecting(True, 1, 3, 1, 3, source="test", quota=0.4)
    assert flags.tolist() == [True, False, False]
    assert not plan.collecting(True, 1, 3, 0, 41, source="test", quota=0.4).any()  # never the samples


def test_symseed_gives_a_pair_one_set_of_episodes():
    from evoseed.task import Task

    task = Task(parse_config("[EXP]\nenvironment = Pendulum-v1\n[POLICY]\nepisodes = 2\nnhiddens = 3\n", SRC))
    chunk = plan.sample_plan(0, 8, 2, 2, same_conditions=False)
    centroid = plan.centroid_starts(task, 1, 1, 2)
    shared = plan.chunk_starts(task, 1, 1, chunk, 2, 2, False, centroid, pair_conditions=True)
    own = plan.chunk_starts(task, 1, 1, chunk, 2, 2, False, centroid, pair_conditions=False)
    assert np.array_equal(shared[0:2], shared[2:4]) and np.array_equal(shared[4:6], shared[6:8])
    assert not np.array_equal(own[0:2], own[2:4])
    assert not np.array_equal(shared[0:2], shared[4:6])


PENDULUM = """[{head}]
environment = Pendulum-v1
{algo}maxmsteps = 0.01
sampleSize = 2

[POLICY]
{episodes} = 1
{tests} = 1
maxsteps = 200
nhiddens = 3
"""


@pytest.mark.parametrize("head, algo, episodes, tests, per_generation", [
    ("ADAPT", "", "ntrials", "nttrials", 1200),  # evorobotpy: 4 samples, the centroid, a test
    ("EXP", "[ALGO]\n", "episodes", "pepisodes", 1000),  # evorobotpy2: no centroid
])
def test_the_centroid_is_evaluated_only_in_evorobotpy(tmp_path, head, algo, episodes, tests, per_generation):
    """Pendulum's episodes always last 200 steps: a generation's steps count its episodes."""
    ini = tmp_path / "p.ini"
    ini.write_text(PENDULUM.format(head=head, algo=algo, episodes=episodes, tests=tests))
    done = subprocess.run([sys.executable, "-m", "evoseed", "train", "-f", str(ini), "-d", str(tmp_path / "run"),
                           "--max-generations", "2", "-q"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    stat = np.load(tmp_path / "run" / "statS1.npy").reshape(-1, 6)
    assert stat[:, 0].tolist() == [per_generation, 2 * per_generation]
    if head != "ADAPT":  # evorobotpy2's statS row: steps, bestfit, bestgfit, bfit, avgfit, avecenter
        assert stat[0, 1] == stat[0, 3]  # the best so far is the best sample: no centroid
        fit = (tmp_path / "run" / "S1.fit").read_text()
        assert fit.startswith("Seed 1 (20.0%) gen 2 msteps 0 bestfit ") and "paramsize" in fit


def test_the_documented_key_table_is_the_code_s():
    from pathlib import Path

    from evoseed.config import key_table

    doc = (Path(__file__).parents[1] / "docs" / "config_keys.md").read_text()
    assert key_table() in doc, "docs/config_keys.md: paste evoseed.config.key_table() between its markers"


def evoseed_es(*args, cwd):
    return subprocess.run([sys.executable, "-m", "evoseed", "es", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_es_runs_in_the_experiment_folder_with_evorobotpy2s_flags(tmp_path):
    """``python ../bin/es.py -f X.ini -s 2`` becomes ``evoseed es -f X.ini -s 2``: its files in the folder (-o),
    the same on 1 and 2 workers; ``-p -g bestgS2.npy`` post-evaluates the folder's file."""
    # normalize = 1: generation 1's test episode feeds the statistics (normfrom = test), generation 2's samples use them
    (tmp_path / "p.ini").write_text(PENDULUM.format(head="EXP", algo="[ALGO]\n", episodes="episodes",
                                                    tests="pepisodes") + "normalize = 1\n")
    one = evoseed_es("-f", "p.ini", "-s", "2", "--max-generations", "2", "-q", cwd=tmp_path)
    assert one.returncode == 0, one.stderr
    assert {"bestS2.npy", "bestgS2.npy", "statS2.npy", "S2.fit"} <= {p.name for p in tmp_path.iterdir()}
    (tmp_path / "w2").mkdir()
    two = evoseed_es("-f", "p.ini", "-s", "2", "-w", "2", "-o", "w2", "--max-generations", "2", "-q", cwd=tmp_path)
    assert two.returncode == 0, two.stderr
    for name in ("statS2.npy", "bestgS2.npy", "bestS2.npy", "centroidS2.npy"):
        assert (tmp_path / name).read_bytes() == (tmp_path / "w2" / name).read_bytes(), name
    means, stds = np.load(tmp_path / "centroidS2.npy")[-6:].reshape(2, 3)  # generation 2's normalisation
    assert np.all(means != 0) and np.all(stds != 1)
    test = evoseed_es("-f", "p.ini", "-p", "-g", "bestgS2.npy", "-o", "w2", cwd=tmp_path)
    assert test.returncode == 0, test.stderr
    assert "mean" in test.stdout


@pytest.mark.parametrize("args, message", [
    (["-s", "1"], "evoseed: error: es: give the .ini file with -f FILE"),
    (["-f", "p.ini", "-s", "0"], "evoseed: error: es -s 0: evorobotpy2's es.py evolves nothing with seed 0"),
    (["-f", "p.ini", "-p"], "evoseed: error: es -p: give the genotype with -g FILE"),
    (["-f", "p.ini", "-g", "bestgS1.npy"], "evoseed: error: es: -g goes with -p"),
])
def test_es_refusals_are_one_line(tmp_path, args, message):
    (tmp_path / "p.ini").write_text("[EXP]\nenvironment = Pendulum-v1\n")
    done = evoseed_es(*args, cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.startswith(message) and done.stderr.count("\n") == 1, done.stderr


def test_binned_actions_span_minus_one_to_one_in_evorobotpy2():
    """evorobotpy2's bin/policy.py gives evonet low = -1, high = 1; evorobotpy passes the env's bounds (Pendulum:
    +-2)."""
    from evoseed.task import Task

    policy = "[POLICY]\nnbins = 3\nnhiddens = 2\n"
    assert Task(parse_config(f"[EXP]\nenvironment = Pendulum-v1\n{policy}", SRC)).network.bins_range == (-1.0, 1.0)
    assert Task(parse_config(f"[ADAPT]\nenvironment = Pendulum-v1\n{policy}", SRC)).network.bins_range == (-2.0, 2.0)
