"""``evoseed test`` and ``evoseed bench``: results, JSON output and one-line errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from evoseed.cli import main

from conftest import CONFIG, REFERENCE_DIR


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "evoseed", *map(str, args)], capture_output=True, text=True)


def test_test_command_scores_published_genotype_and_prints_json(capsys):
    assert main(["test", "-f", str(CONFIG), "-t", str(REFERENCE_DIR / "bestgS1.npy"), "--episodes", "300",
                 "--seed", "3", "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    result = json.loads(lines[-1])
    assert result["episodes"] == 300 and result["seed"] == 3
    for key in ("mean", "std", "se", "steps"):
        assert key in result
    # evorobotpy scores this genotype 680.5 on 2000 episodes, per-episode sd ~440: 4 se ~ 100 here.
    assert abs(result["mean"] - 680.5) < 4 * 440 / np.sqrt(300)
    assert result["se"] == pytest.approx(result["std"] / np.sqrt(300))
    assert result["steps"] >= result["mean"] * 300
    assert "mean return" in lines[0]


def test_test_command_defaults_to_nttrials_and_is_reproducible(capsys):
    args = ["test", "-f", str(CONFIG), "-t", str(REFERENCE_DIR / "bestgS2.npy"), "--json"]
    main(args)
    first = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    main(args)
    second = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert first["episodes"] == 500
    assert first["mean"] == second["mean"] and first["steps"] == second["steps"]


@pytest.mark.parametrize("make,expected", [
    (lambda d: np.save(d / "g.npy", np.zeros(540)), "540 values); the config's network needs 541"),
    (lambda d: (d / "g.npy").write_text("hello"), "not a numpy .npy file"),
    (lambda d: np.save(d / "g.npy", np.full(541, np.nan)), "NaN or infinite"),
    (lambda d: None, "no such genotype file"),
])
def test_bad_genotypes_get_one_line(tmp_path, make, expected):
    make(tmp_path)
    proc = run_cli("test", "-f", CONFIG, "-t", tmp_path / "g.npy")
    assert proc.returncode == 2
    assert expected in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_missing_config_gets_one_line(tmp_path):
    proc = run_cli("test", "-f", tmp_path / "none.ini", "-t", REFERENCE_DIR / "bestgS1.npy")
    assert proc.returncode == 2 and "no such file" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_bench_rollout_prints_figures():
    proc = run_cli("bench", "rollout", "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["kernel_steps_per_s"] > 0 and result["python_steps_per_s"] > 0
    assert result["kernel_steps_timed"] > 100_000  # long episodes: published genotypes balance


@pytest.mark.parametrize("environment", ["HopperBulletEnv-v0", "CartPole-v1"])
def test_bench_env_times_every_layer(environment):
    """``bench env`` runs the same episodes plain and timed (same steps as ``evoseed test`` would
    take), and splits the timed run into its layers: physics and the stock env always, the
    adapter only for PyBullet."""
    from pathlib import Path

    from evoseed.bench.env import PARTS, bench_env
    if environment.endswith("BulletEnv-v0"):
        pytest.importorskip("pybullet_envs")
        from evoseed.published import published_dir

        config = published_dir(environment) / "hopper.ini"
    else:
        config = Path(__file__).resolve().parents[1] / "configs" / "CartPole-v1.ini"
    result = bench_env(str(config), episodes=4)
    per = result["us_per_step"]
    assert set(per) == set(PARTS) and result["steps"] > 4
    assert per["network"] > 0 and per["environment"] > 0 and per["reset"] > 0
    assert (per["adapter"] > 0) == environment.endswith("BulletEnv-v0")
    assert per["physics"] > 0 or environment == "CartPole-v1"  # CartPole's physics is inline Python
    # the same episodes through the training path (Task.items) take the same number of steps
    from evoseed import keys
    from evoseed.bench.env import _genotypes
    from evoseed.config import load_config
    from evoseed.task import Task, episode_seeds

    task = Task(load_config(config))
    try:
        chosen = _genotypes(task, task.config)
        seeds = episode_seeds(1, keys.TEST, episodes=4)
        steps = 0
        for i in range(4):
            params = task.use_genotype(chosen[i % len(chosen)][1])
            steps += int(task.items(params[None, :], seeds[i:i + 1], np.zeros(1, np.int64), np.zeros(1, np.int64))[1][0])
    finally:
        task.close()
    assert result["steps"] == steps
