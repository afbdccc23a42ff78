"""Nothing lost (issue 25): a resume never restarts a run, one run per folder and seed at a time, a
config that cannot fit in memory is refused before anything is written, a stop comes after the
generation it announces, and every generation's seconds are its own."""

import hashlib
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from evoseed.config import load_config
from evoseed.io.checkpoint import load_checkpoint

from test_resume import Watched, outputs_equal, run
from test_train import small_config

BUDGET = 1.0  # million steps of the small config: a few seconds serial


def folder_state(path):
    """Every file of a folder (hidden ones included, but the lock files: they name their last holder) and
    its bytes' digest."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(path.iterdir())
            if p.is_file() and not p.name.startswith(".evoseed-lock")}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished run of 2 seeds, and its config."""
    tmp = tmp_path_factory.mktemp("finished")
    config = small_config(tmp)
    proc = run("train", "-f", config, "-d", tmp / "out", "-n", 2, "--maxmsteps", BUDGET, "-q")
    assert proc.returncode == 0, proc.stderr
    return config, tmp / "out"


def copy_of(folder, tmp_path):
    import shutil

    target = tmp_path / "copy"
    shutil.copytree(folder, target)
    return target


@pytest.mark.parametrize("missing_seed", [1, 2])
def test_resume_without_a_checkpoint_refuses_and_changes_nothing(tmp_path, finished, missing_seed):
    """The issue's reproduction: a checkpoint removed, then --resume. Before: exit 0, the run started
    again at generation 1 and replaced statS, bestgS and S.fit."""
    _, reference = finished
    out = copy_of(reference, tmp_path)
    (out / f"checkpointS{missing_seed}.npz").unlink()
    before = folder_state(out)
    generations = np.load(out / f"statS{missing_seed}.npy").size // 6
    proc = run("train", "--resume", out, "--maxmsteps", 2 * BUDGET, "-q")
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert len(line.splitlines()) == 1 and line.startswith("evoseed: error: ")
    assert f"seed {missing_seed} has results" in line and f"no checkpointS{missing_seed}.npz" in line
    assert f"statS{missing_seed}.npy holds {generations} generations" in line
    assert f"-s {missing_seed} -d {out} --overwrite" in line
    assert folder_state(out) == before


def test_resume_of_an_unreadable_checkpoint_changes_nothing(tmp_path, finished):
    _, reference = finished
    out = copy_of(reference, tmp_path)
    (out / "checkpointS2.npz").write_bytes(b"PK\x03\x04 not a zip")
    before = folder_state(out)
    proc = run("train", "--resume", out, "--maxmsteps", 2 * BUDGET, "-q")
    assert proc.returncode == 2 and "checkpointS2.npz: unreadable checkpoint" in proc.stderr
    assert folder_state(out) == before


@pytest.mark.parametrize("with_config", [False, True])
def test_resume_without_the_config_copy_continues_from_the_checkpoint(tmp_path, finished, with_config):
    """The config copy removed: the checkpoint holds the config; the resumed run puts the copy back and
    ends where an uninterrupted run ends (before: a FileNotFoundError traceback with -f)."""
    config, reference = finished
    longer = tmp_path / "longer"
    assert run("train", "-f", config, "-d", longer, "-n", 2, "--maxmsteps", 2 * BUDGET, "-q").returncode == 0
    out = copy_of(reference, tmp_path)
    copy = out / config.name
    original = copy.read_bytes()
    copy.unlink()
    extra = ["-f", config] if with_config else []
    proc = run("train", "--resume", out, *extra, "--maxmsteps", 2 * BUDGET, "-q")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "put back from the run's checkpoint" in proc.stdout
    assert copy.read_bytes() == original
    for seed in (1, 2):
        outputs_equal(out, longer, seed)


def test_resume_without_config_copy_or_checkpoint_refuses(tmp_path, finished):
    config, reference = finished
    out = copy_of(reference, tmp_path)
    for name in (config.name, "checkpointS1.npz", "checkpointS2.npz"):
        (out / name).unlink()
    before = folder_state(out)
    for extra in ([], ["-f", config]):
        proc = run("train", "--resume", out, *extra, "-q")
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert "Traceback" not in proc.stderr and folder_state(out) == before


def test_a_lock_is_exclusive_and_names_its_holder(tmp_path):
    import socket

    from evoseed.io.lock import FolderInUse, RunLock

    held = RunLock(tmp_path, range(1, 3)).acquire()
    try:
        with pytest.raises(FolderInUse, match=f"seed 2 is being run there now by evoseed \\(pid {os.getpid()} on "
                                              f"host {socket.gethostname()}\\)"):
            RunLock(tmp_path, range(2, 4)).acquire()
        RunLock(tmp_path, range(3, 4)).acquire().release()  # another seed: free
    finally:
        held.release()
    RunLock(tmp_path, range(1, 3)).acquire().release()  # released: free again


def test_two_runs_started_together_one_is_refused(tmp_path):
    """Two ``evoseed train`` of the same seed into one folder, started at the same instant (before: both
    ran, both exited 0, and the later one's files replaced the other's)."""
    config = small_config(tmp_path)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "evoseed", "train", "-f", str(config), "-d", str(out), "--maxmsteps",
               str(2 * BUDGET), "-q"]
    procs = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], results
    winner = next(p for p in procs if p.returncode == 0)
    refused = next(r for p, r in zip(procs, results) if p.returncode == 2)[1].strip()
    assert len(refused.splitlines()) == 1
    assert (f"-d {out}: seed 1 is being run there now by evoseed (pid {winner.pid} on host" in refused
            or "already holds a run of this seed" in refused), refused  # the winner may have ended first


def test_a_killed_run_leaves_no_stale_lock(tmp_path):
    config = small_config(tmp_path)
    out = tmp_path / "out"
    watched = Watched("train", "-f", config, "-d", out, "--maxmsteps", 50)
    watched.wait_for_generation(3)
    refused = run("train", "--resume", out, "-q")
    assert refused.returncode == 2 and f"(pid {watched.proc.pid} on host" in refused.stderr
    watched.proc.kill()
    watched.finish()
    assert run("train", "--resume", out, "--max-generations", 6, "-q").returncode == 0


def test_temporary_files_of_a_killed_write_are_removed_by_the_resume(tmp_path, finished):
    _, reference = finished
    out = copy_of(reference, tmp_path)
    left = [".checkpointS1.ab_cd123.npz", ".statS2.Zz09_abc.npy", ".S1.abcdefgh.csv", ".S2G10m.abcdefgh.npy"]
    kept = [".statS12.abcdefgh.npy", ".other.abcdefgh.npy", ".statS1.short.npy"]  # not seed 1 or 2's, not ours
    for name in left + kept:
        (out / name).write_bytes(b"half")
    assert run("train", "--resume", out, "-q").returncode == 0  # finished: nothing to run, the files go
    names = {p.name for p in out.iterdir()}
    assert not names & set(left) and set(kept) <= names


def test_a_run_that_cannot_fit_in_memory_is_refused_before_anything_is_written(tmp_path):
    """Before: numpy's ArrayMemoryError traceback, with evoseed-run.json and the ini copy left in -d."""
    config = small_config(tmp_path, pairs=100_000_000_000)
    out = tmp_path / "out"
    proc = run("train", "-f", config, "-d", out, "-q")
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "[ADAPT] sampleSize = 100000000000" in line and "TiB of memory" in line and "available" in line
    assert not out.exists()


def test_the_memory_estimate_follows_the_population_and_the_matrices(tmp_path):
    """The estimate grows with the episodes a generation (about 100 bytes each, measured) and, for
    CMA-ES, with the square of the parameter count."""
    from evoseed.memory import run_bytes

    small = load_config(small_config(tmp_path, pairs=1_000_000))  # both at the candidate buffer's cap
    large = load_config(small_config(tmp_path, pairs=2_000_000, name="large.ini"))
    per_item = (run_bytes(large, 100) - run_bytes(small, 100)) / (2 * 1_000_000 * large.policy.ntrials)
    assert 90 < per_item < 110
    cma = small_config(tmp_path, pairs=8, name="cma.ini")
    cma.write_text(cma.read_text().replace("[ADAPT]\n", "[ADAPT]\nalgo = CMAES\n"))
    cma = load_config(cma)
    assert run_bytes(cma, 100_000) > 4 * 8 * 100_000**2 > run_bytes(small, 100_000)


def test_a_stop_is_acknowledged_at_once_and_comes_after_that_generation(tmp_path):
    """Before: no word until the run ended, one generation after the one running when asked."""
    config = small_config(tmp_path)
    out = tmp_path / "out"
    watched = Watched("train", "-f", config, "-d", out, "--maxmsteps", 50)
    watched.wait_for_generation(4)
    watched.proc.send_signal(signal.SIGINT)
    time.sleep(0.2)  # two signals at once may arrive as one
    watched.proc.send_signal(signal.SIGINT)
    stdout, stderr = watched.finish()
    assert watched.proc.returncode == 128 + signal.SIGINT, stderr
    lines = stderr.strip().splitlines()
    assert lines[0].startswith("evoseed: stopping after generation ") and "Ctrl-C again changes nothing" in lines[0]
    announced = int(lines[0].split("generation ")[1].split(";")[0])
    assert lines[-1].startswith(f"evoseed: stopped as asked after generation {announced};")
    # the second Ctrl-C, if it came before the run ended, is answered once; it changes nothing
    assert lines[1:-1] in ([], [f"evoseed: already stopping after generation {announced}"]), lines
    checkpointed = load_checkpoint(out / "checkpointS1.npz")[0]["generation"]
    assert np.load(out / "statS1.npy").size // 6 == announced == checkpointed
    assert sum(1 for line in stdout.splitlines() if line.startswith("gen ")) == announced


def test_every_generation_counts_its_own_seconds(tmp_path):
    """A phase runs one generation's test with the next one's samples; its time is shared out by steps.
    Before: the generation after the last such phase showed its steps in almost no time (0.01 s,
    30.8 Msteps/s where the others showed about 3)."""
    config = small_config(tmp_path, pairs=200)  # the samples' steps many times the test's
    out = tmp_path / "out"
    assert run("train", "-f", config, "-d", out, "--maxmsteps", 0.8, "-q").returncode == 0
    log = np.genfromtxt(out / "S1.csv", delimiter=",", names=True)
    rate = np.diff(log["steps"], prepend=0) / log["seconds"]
    assert np.all(log["seconds"] > 0)
    assert rate.max() < 5 * np.median(rate), rate[-5:]


@pytest.mark.parametrize("key,value,words", [("action_noise", "1", ["[POLICY] action_noise = 1", "double pole"]),
                                             ("winit", "1", ["[POLICY] winit = 1", "LSTM"]),
                                             ("winit", "2", ["[POLICY] winit = 2", "LSTM"])])
def test_keys_the_double_pole_lstm_does_not_take_are_refused(tmp_path, capsys, key, value, words):
    from evoseed.cli import main

    config = small_config(tmp_path)
    config.write_text(config.read_text().replace("[POLICY]\n", f"[POLICY]\n{key} = {value}\n"))
    assert main(["train", "-f", str(config), "-d", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not (tmp_path / "out").exists()


def test_a_genotype_without_its_normalisation_is_refused_naming_what_it_needs(tmp_path, capsys):
    """With ``normalize = 1`` a genotype file holds the parameters, then the observation's means and
    standard deviations (evorobotpy's layout): a file of the parameters alone is refused, saying so."""
    from evoseed.cli import main
    from evoseed.config import load_config
    from evoseed.task import Task

    config = small_config(tmp_path)
    config.write_text(config.read_text().replace("[POLICY]\n", "[POLICY]\nnormalize = 1\n"))
    task = Task(load_config(config))
    genotype = tmp_path / "g.npy"
    np.save(genotype, np.zeros(task.nparams))
    assert main(["test", "-f", str(config), "-t", str(genotype)]) == 2
    err = capsys.readouterr().err
    n = task.ninputs
    assert len(err.splitlines()) == 1 and f"genotype has shape ({task.nparams},)" in err
    assert (f"needs {task.nparams + 2 * n} values: {task.nparams} parameters, then the {n} means and {n} standard "
            f"deviations of the observation (normalize = 1)") in err
