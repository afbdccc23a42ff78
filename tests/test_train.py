"""``evoseed train``: evorobotpy's files, bit-for-bit the same for any number of workers."""

import filecmp
import subprocess
import sys
import time

import numpy as np
import pytest

from evoseed.config import load_config
from evoseed import keys
from evoseed.es import OpenAIES
from evoseed.io.files import load_stats
from evoseed.parallel import SerialCommunicator
from evoseed.task import Task, episode_states
from evoseed.train import train

SMALL = """[ADAPT]
environment = ErDpole
maxmsteps = {maxmsteps}
sampleSize = {pairs}
sameenvcond = {same}
stepsize = 0.01
noiseStdDev = 0.02
wdecay = {wdecay}
checksumeach = 2
noise_mode = {mode}
split = {split}
[POLICY]
ntrials = 3
nttrials = 7
maxsteps = 1000
nhiddens = 10
bias = 1
out_type = 2
architecture = 3
afunction = 3
"""

FILES = ["statS{s}.npy", "centroidS{s}.npy", "bestgS{s}.npy", "bestS{s}.npy"]


def small_config(tmp_path, maxmsteps=0.06, pairs=7, same=1, wdecay=0, name="small.ini", mode="shared", split="auto"):
    path = tmp_path / name
    path.write_text(SMALL.format(maxmsteps=maxmsteps, pairs=pairs, same=same, wdecay=wdecay, mode=mode, split=split))
    return path


def cli(*args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "evoseed", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout)


@pytest.mark.parametrize("same,wdecay,mode,split", [(1, 0, "shared", "auto"), (0, 1, "shared", "auto"),
                                                    (0, 0, "shared", "dynamic"), (1, 0, "reduce", "auto"),
                                                    (0, 0, "reduce", "dynamic")])
def test_files_identical_for_1_2_3_workers(tmp_path, same, wdecay, mode, split):
    """Chunks taken at run time from the node's counter, in both noise modes."""
    config = small_config(tmp_path, same=same, wdecay=wdecay, mode=mode, split=split)  # 7 pairs: not a multiple of 2 or 3
    for w in (1, 2, 3):
        proc = cli("train", "-f", config, "-s", 5, "-d", tmp_path / f"w{w}", "-w", w, "-q")
        assert proc.returncode == 0, proc.stderr
    for name in FILES:
        f = name.format(s=5)
        assert filecmp.cmp(tmp_path / "w1" / f, tmp_path / "w2" / f, shallow=False), f
        assert filecmp.cmp(tmp_path / "w1" / f, tmp_path / "w3" / f, shallow=False), f
    stats = load_stats(tmp_path / "w1" / "statS5.npy")
    assert len(stats) > 5


def test_mpiexec_launch_matches_serial(tmp_path):
    from evoseed.launch.workers import find_mpiexec

    config = small_config(tmp_path, maxmsteps=0.03)
    assert cli("train", "-f", config, "-d", tmp_path / "a", "-q").returncode == 0
    proc = subprocess.run([find_mpiexec(), "-n", "2", sys.executable, "-m", "evoseed", "train", "-f", str(config),
                           "-d", str(tmp_path / "b"), "-q"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in FILES:
        assert filecmp.cmp(tmp_path / "a" / name.format(s=1), tmp_path / "b" / name.format(s=1), shallow=False)


def test_outputs_follow_evorobotpy_layout(tmp_path):
    config = small_config(tmp_path)
    lines = []
    summaries = train(str(config), seed=2, replications=2, outdir=str(tmp_path / "out"), out=lines.append)
    out = tmp_path / "out"
    for seed in (2, 3):
        for name in FILES:
            assert (out / name.format(s=seed)).is_file()
        assert (out / f"S{seed}.fit").read_text().startswith(f"Seed {seed} gen ")
        stats = load_stats(out / f"statS{seed}.npy")
        steps, best, bestg, mean, centroid, bestsam = stats.T
        assert np.all(np.diff(steps) > 0) and steps[-1] >= 60_000 and steps[-2] < 60_000
        assert np.all(np.diff(best) >= 0) and np.all(np.diff(bestg) >= 0)
        assert np.all(bestsam >= mean) and np.all(best >= bestsam) and np.all(best >= centroid)
        assert np.load(out / f"bestS{seed}.npy").shape == (541,)
        assert np.isclose(np.load(out / f"bestgS{seed}.npy").shape[0], 541)
    assert (out / "small.ini").read_text() == config.read_text()
    assert [s.seed for s in summaries] == [2, 3]
    assert any(line.startswith("gen ") and ("Msteps/s" in line or "ksteps/s" in line) for line in lines)


def test_quiet_drops_only_the_generation_lines(tmp_path):
    config = small_config(tmp_path, maxmsteps=0.02)
    lines = []
    train(str(config), seed=1, outdir=str(tmp_path / "out"), out=lines.append, quiet=True)
    assert lines and not any(line.startswith("gen ") for line in lines)
    assert lines[0].startswith("seed 1: ErDpole, 541 parameters")  # the header
    assert any(line.startswith("seed 1: done,") for line in lines)  # the summary
    assert any(line.startswith("seed 1: time on rank 0:") for line in lines)


def test_first_generation_equals_hand_computation(tmp_path):
    """One generation recomputed from the keys alone, without the evaluator or the schedule."""
    config_path = small_config(tmp_path, maxmsteps=1e-6, pairs=4)  # the budget ends after one generation
    train(str(config_path), seed=9, outdir=str(tmp_path / "out"), comm=SerialCommunicator(), quiet=True)
    config = load_config(config_path)
    task = Task(config)
    es = OpenAIES(task.initial_params(9), pairs=4, noise_std=0.02, stepsize=0.01, seed=9)
    states = episode_states(9, keys.EPISODES, 1, episodes=3)
    returns, steps = task.batch(es.ask(), states)
    fitness = returns.mean(axis=1)
    c_returns, c_steps = task.episodes(es.state.centroid, states)
    x_gen = es.generalisation_candidate(fitness, c_returns.mean())
    g_returns, g_steps = task.episodes(x_gen, episode_states(9, keys.GENERALISATION, episodes=7))
    es.tell(fitness, centroid_fitness=c_returns.mean())
    stats = load_stats(tmp_path / "out" / "statS9.npy")
    assert stats.shape == (1, 6)
    expected = [steps.sum() + c_steps.sum() + g_steps.sum(), max(fitness.max(), c_returns.mean()),
                g_returns.mean(), fitness.mean(), c_returns.mean(), fitness.max()]
    np.testing.assert_array_equal(stats[0], expected)
    np.testing.assert_array_equal(np.load(tmp_path / "out" / "centroidS9.npy"), es.state.centroid)
    np.testing.assert_array_equal(np.load(tmp_path / "out" / "bestgS9.npy"), x_gen)


def test_failing_rank_ends_the_job_with_its_message(tmp_path):
    import os

    config = small_config(tmp_path, maxmsteps=1.0)
    env = dict(os.environ, EVOSEED_FAULT="1:3:raise")
    start = time.monotonic()
    proc = cli("train", "-f", config, "-d", tmp_path / "out", "-w", 2, "-q", env=env, timeout=120)
    assert proc.returncode != 0
    assert time.monotonic() - start < 60
    assert "rank 1" in proc.stderr and "injected fault" in proc.stderr


def test_divergent_rank_is_caught_by_checksum(tmp_path):
    import os

    config = small_config(tmp_path, maxmsteps=1.0)
    env = dict(os.environ, EVOSEED_FAULT="1:3:diverge")
    proc = cli("train", "-f", config, "-d", tmp_path / "out", "-w", 2, "-q", env=env, timeout=120)
    assert proc.returncode != 0
    assert "checksum differs across ranks at generation 4" in proc.stderr


def test_bad_config_under_mpi_gives_one_clean_line(tmp_path):
    config = tmp_path / "bad.ini"
    config.write_text(SMALL.format(maxmsteps=0.01, pairs=0, same=1, wdecay=0, mode="auto", split="auto"))
    proc = cli("train", "-f", config, "-d", tmp_path / "out", "-w", 2)
    assert proc.returncode == 2
    assert "sampleSize" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_unwritable_output_folder(tmp_path):
    config = small_config(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = cli("train", "-f", config, "-d", blocker / "sub")
    assert proc.returncode == 2 and "cannot create the output folder" in proc.stderr


def test_reduce_mode_matches_shared_mode_to_quantisation(tmp_path):
    """The reduce mode's exact integer sum differs from the float sum by rounding only (2**-40 a term)."""
    out = {}
    for mode in ("shared", "reduce"):
        config = small_config(tmp_path, maxmsteps=1e-6, pairs=6, mode=mode, name=f"{mode}.ini")
        train(str(config), seed=4, outdir=str(tmp_path / mode), comm=SerialCommunicator(), quiet=True)
        out[mode] = np.load(tmp_path / mode / "centroidS4.npy")
    assert not np.array_equal(out["shared"], out["reduce"])
    np.testing.assert_allclose(out["reduce"], out["shared"], rtol=0, atol=1e-9)


def test_oversubscribed_four_ranks_complete_identically(tmp_path):
    config = small_config(tmp_path, maxmsteps=0.03)
    for w in (1, 4):
        proc = cli("train", "-f", config, "-d", tmp_path / f"w{w}", "-w", w, "-q")
        assert proc.returncode == 0, proc.stderr
    for name in FILES:
        assert filecmp.cmp(tmp_path / "w1" / name.format(s=1), tmp_path / "w4" / name.format(s=1), shallow=False)


@pytest.mark.parametrize("workers,per_node", [(4, 2), (3, 1)])
def test_dynamic_split_over_several_nodes_matches_serial(tmp_path, workers, per_node):
    """EVOSEED_RANKS_PER_NODE makes each block of ranks a node of its own (its own counter, a fixed
    range of the items), as on a cluster; the files are those of the serial run."""
    import os

    config = small_config(tmp_path, maxmsteps=0.03, same=0)
    assert cli("train", "-f", config, "-d", tmp_path / "serial", "-q").returncode == 0
    env = dict(os.environ, EVOSEED_RANKS_PER_NODE=str(per_node))
    proc = cli("train", "-f", config, "-d", tmp_path / "nodes", "-w", workers, "-q", env=env)
    assert proc.returncode == 0, proc.stderr
    for name in FILES:
        assert filecmp.cmp(tmp_path / "serial" / name.format(s=1), tmp_path / "nodes" / name.format(s=1),
                           shallow=False), name


def test_auto_noise_mode_is_reduce_and_a_resumed_run_keeps_its_checkpoints_mode(tmp_path):
    """``auto`` runs the reduce mode; a checkpoint written in the shared mode (an earlier default)
    resumes in the shared mode, and ends as an uninterrupted shared run ends."""
    from evoseed.io.checkpoint import load_checkpoint, save_checkpoint

    auto = small_config(tmp_path, maxmsteps=1.0, mode="auto", name="auto.ini")
    train(str(auto), seed=2, outdir=str(tmp_path / "auto"), comm=SerialCommunicator(), quiet=True, max_generations=1)
    meta, _ = load_checkpoint(tmp_path / "auto" / "checkpointS2.npz")
    assert meta["noise_mode"] == "reduce"

    shared = small_config(tmp_path, maxmsteps=1.0, mode="shared", name="shared.ini")
    train(str(shared), seed=2, outdir=str(tmp_path / "whole"), comm=SerialCommunicator(), quiet=True,
          max_generations=4)
    train(str(shared), seed=2, outdir=str(tmp_path / "part"), comm=SerialCommunicator(), quiet=True,
          max_generations=2)
    path = tmp_path / "part" / "checkpointS2.npz"  # as the shared run would have written it under auto
    meta, arrays = load_checkpoint(path)
    meta["config_ini"] = meta["config_ini"].replace("noise_mode = shared", "noise_mode = auto")
    save_checkpoint(path, meta, arrays)
    (tmp_path / "part" / "shared.ini").write_text(meta["config_ini"])
    train(None, outdir=str(tmp_path / "part"), comm=SerialCommunicator(), quiet=True, max_generations=4,
          resume=True)
    for name in ("statS2.npy", "centroidS2.npy", "bestgS2.npy"):
        assert filecmp.cmp(tmp_path / "whole" / name, tmp_path / "part" / name, shallow=False), name


def test_the_log_array_holds_every_record_as_its_row():
    """The checkpoint's log grows row by row (past its first capacity) and starts again from a
    checkpoint's rows: always the records' own rows, in order, as ``GenerationRecord.from_log_row`` reads them."""
    from dataclasses import fields, replace

    from evoseed.record import GenerationRecord, LogArray

    first = GenerationRecord(*(f.type == "bool" or (1 if f.type == "int" else 0.5) for f in fields(GenerationRecord)))
    records = [replace(first, generation=g, steps=1000 * g, seconds=g / 7, tested=g % 3 == 0) for g in range(1, 200)]
    log = LogArray()
    for r in records[:150]:
        log.append(r)
    resumed = LogArray(log.rows.copy())
    for r in records[150:]:
        resumed.append(r)
    np.testing.assert_array_equal(resumed.rows, [r.log_row() for r in records])
    assert [GenerationRecord.from_log_row(row) for row in resumed.rows] == records


def test_normalised_run_is_the_same_on_the_lanes_and_the_scalar_kernel(tmp_path, monkeypatch):
    """``normalize = 1`` on the double pole: each generation normalises with the statistics of the ones
    before; the lane kernel, whose streams the evaluator keeps from one generation to the next, must use
    each generation's (mean, std) as the scalar kernel does, which reads them at every call."""
    config = tmp_path / "norm.ini"
    config.write_text(SMALL.format(maxmsteps=1, pairs=20, same=1, wdecay=0, mode="reduce", split="auto")
                      .replace("[POLICY]\n", "[POLICY]\nnormalize = 1\n"))
    folders = {}
    for kernel in ("lanes", "scalar"):
        monkeypatch.setenv("EVOSEED_KERNEL", kernel)
        folders[kernel] = tmp_path / kernel
        train(str(config), outdir=str(folders[kernel]), quiet=True, max_generations=8, out=lambda *a: None)
    for name in FILES:
        assert filecmp.cmp(folders["lanes"] / name.format(s=1), folders["scalar"] / name.format(s=1), shallow=False), name
    stats = np.load(folders["lanes"] / "checkpointS1.npz")["obs_stats"]
    assert stats[-1] > 1  # observations were collected: the later generations normalised with them
