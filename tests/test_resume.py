"""Checkpoints: an interrupted run, resumed (with any worker count), ends bit for bit as an
uninterrupted one; a dead rank ends the job fast; an incompatible config is refused by name."""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from evoseed.io.checkpoint import load_checkpoint
from evoseed.io.lock import LOCK_NAME

LOCK_PREFIX = LOCK_NAME.split("{")[0]

from test_train import FILES, small_config

BUDGET = 8.0  # million steps of the small config: ~10 s serial


def start(*args):
    return subprocess.Popen([sys.executable, "-m", "evoseed", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


class Watched:
    """``evoseed ARGS`` started with its stdout read line by line in a thread, so that a test can
    wait for a generation to complete instead of sleeping a guess."""

    def __init__(self, *args, new_session=False):
        self.proc = subprocess.Popen([sys.executable, "-m", "evoseed", *map(str, args)], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, start_new_session=new_session)
        self.lines: list[str] = []
        self._changed = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            with self._changed:
                self.lines.append(line)
                self._changed.notify_all()
        with self._changed:
            self.lines.append(None)
            self._changed.notify_all()

    def generations_done(self) -> int:
        return sum(1 for line in self.lines if line and line.startswith("gen "))

    def wait_for_generation(self, n: int, timeout: float = 120) -> None:
        with self._changed:
            ok = self._changed.wait_for(lambda: self.generations_done() >= n or None in self.lines, timeout)
        assert ok and self.generations_done() >= n, f"generation {n} never came: {self.lines[-3:]}"

    def finish(self, timeout: float = 60) -> tuple[str, str]:
        """(stdout, stderr) once the command has ended."""
        stderr = self.proc.stderr.read()
        self.proc.wait(timeout=timeout)
        with self._changed:
            self._changed.wait_for(lambda: None in self.lines, timeout)
        return "".join(line for line in self.lines if line), stderr


def run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "evoseed", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def processes_mentioning(text: str) -> list[str]:
    """Pids of running processes whose command line contains ``text`` (Linux /proc)."""
    pids = []
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                if text.encode() in f.read():
                    pids.append(entry)
        except (OSError, ValueError):
            continue
    return pids


def outputs_equal(a, b, seed=1):
    for name in FILES:
        f = name.format(s=seed)
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    # the summary line and the log agree but for times
    fit_a, fit_b = ((d / f"S{seed}.fit").read_text().split("runtime")[0] for d in (a, b))
    assert fit_a == fit_b
    log_a, log_b = (np.genfromtxt(d / f"S{seed}.csv", delimiter=",", names=True) for d in (a, b))
    for column in ("generation", "steps", "best_fitness", "best_generalisation", "mean_sample_fitness",
                   "centroid_fitness", "best_sample_fitness", "nan_fitness"):
        np.testing.assert_array_equal(log_a[column], log_b[column])


def assert_stop_lines(stderr: str, repeated: bool = False) -> None:
    """What a stop prints: at once ``stopping after generation G``, then (for every signal after the
    first, at most once: signals that come together may arrive as one) ``already stopping after
    generation G``, and at the end ``stopped as asked after generation G`` with the ``--resume``
    command: the same G."""
    lines = stderr.strip().splitlines()
    assert lines and lines[0].startswith("evoseed: stopping after generation "), stderr
    generation = lines[0].split("generation ")[1].split(";")[0]
    assert lines[-1].startswith(f"evoseed: stopped as asked after generation {generation};"), stderr
    assert "continue with: evoseed train --resume" in lines[-1]
    again = [f"evoseed: already stopping after generation {generation}"]
    assert lines[1:-1] in ([], again) if repeated else lines[1:-1] == [], stderr


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("full")
    config = small_config(tmp)
    proc = run("train", "-f", config, "-d", tmp / "out", "--maxmsteps", BUDGET, "-q")
    assert proc.returncode == 0, proc.stderr
    return config, tmp / "out"


@pytest.mark.parametrize("workers,resume_workers,generation", [(1, 1, 3), (2, 1, 17), (1, 3, 29)])
def test_sigterm_mid_run_then_resume_is_bit_identical(tmp_path, uninterrupted, workers, resume_workers,
                                                        generation):
    config, reference = uninterrupted
    out = tmp_path / "out"
    run_ = Watched("train", "-f", config, "-d", out, "--maxmsteps", BUDGET, "-w", workers)
    run_.wait_for_generation(generation)
    run_.proc.send_signal(signal.SIGTERM)
    _, stderr = run_.finish()
    assert run_.proc.returncode == 128 + signal.SIGTERM, stderr
    assert_stop_lines(stderr)
    meta, _ = load_checkpoint(out / "checkpointS1.npz")
    assert not meta["finished"] and meta["generation"] >= generation
    proc = run("train", "--resume", out, "-q", "-w", resume_workers)
    assert proc.returncode == 0, proc.stderr
    outputs_equal(out, reference)
    assert load_checkpoint(out / "checkpointS1.npz")[0]["finished"]


HYDRA_CHATTER = ("Ctrl-C", "BAD TERMINATION", "demux", "assert", "HYD", "===", "Sending")


@pytest.mark.parametrize("signals,to_group", [((signal.SIGINT, signal.SIGINT), False),
                                              ((signal.SIGINT,) * 3, True),
                                              ((signal.SIGINT, signal.SIGTERM), False),
                                              ((signal.SIGINT, signal.SIGTERM, signal.SIGINT), True)])
def test_repeated_stop_signals_keep_the_run(tmp_path, uninterrupted, signals, to_group):
    """Two or three Ctrl-Cs (or Ctrl-C then SIGTERM) in quick succession, to ``evoseed train -w 2``
    or to its whole process group: the run still stops after one generation with every file and
    the checkpoint of that generation written, prints none of MPICH's messages, and resumes to the
    uninterrupted run's files bit for bit."""
    config, reference = uninterrupted
    out = tmp_path / "out"
    run_ = Watched("train", "-f", config, "-d", out, "--maxmsteps", BUDGET, "-w", 2, new_session=True)
    run_.wait_for_generation(12)
    for sig in signals:
        if to_group:
            os.killpg(run_.proc.pid, sig)
        else:
            run_.proc.send_signal(sig)
        time.sleep(0.05)
    stdout, stderr = run_.finish()
    assert run_.proc.returncode == 128 + signals[0], stderr
    stopped = [line for line in stderr.splitlines() if line.startswith("evoseed: stopped as asked")]
    assert len(stopped) == 1 and f"--resume {out}" in stopped[0], stderr
    assert_stop_lines(stderr, repeated=True)
    mpi_lines = [line for line in (stdout + stderr).splitlines() if not line.startswith("evoseed: ")]  # ours say Ctrl-C
    assert not any(word in line for line in mpi_lines for word in HYDRA_CHATTER), stdout[-500:] + stderr
    generation = run_.generations_done()
    meta, _ = load_checkpoint(out / "checkpointS1.npz")
    assert meta["generation"] == generation and not meta["finished"]  # the last generation printed is kept
    stats = np.load(out / "statS1.npy").reshape(-1, 6)
    assert len(stats) == generation
    for name in ("bestgS1.npy", "centroidS1.npy", "S1.fit", "S1.csv"):
        assert (out / name).is_file(), name
    proc = run("train", "--resume", out, "-q")
    assert proc.returncode == 0, proc.stderr
    outputs_equal(out, reference)


def test_resume_of_a_finished_run_changes_nothing(tmp_path, uninterrupted):
    config, reference = uninterrupted
    out = tmp_path / "out"
    assert run("train", "-f", config, "-d", out, "--maxmsteps", 0.05, "-q").returncode == 0
    results = lambda: {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(LOCK_PREFIX)}  # noqa: E731
    before = results()
    proc = run("train", "--resume", out)
    assert proc.returncode == 0 and "already finished" in proc.stdout
    assert results() == before  # the lock files name their last holder (evoseed.io.lock): no results


def test_periodic_checkpoint_resumes_after_a_crash(tmp_path, uninterrupted):
    """A killed run (no chance to write anything) resumes from its last periodic checkpoint."""
    config, reference = uninterrupted
    out = tmp_path / "out"
    proc = start("train", "-f", config, "-d", out, "--maxmsteps", BUDGET, "-q")
    deadline = time.monotonic() + 60
    while not (out / "checkpointS1.npz").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    proc.kill()
    proc.wait()
    assert load_checkpoint(out / "checkpointS1.npz")[0]["generation"] % 10 == 0  # checkpointeach = 10
    assert run("train", "--resume", out, "-q", "-w", 2).returncode == 0
    outputs_equal(out, reference)


@pytest.mark.parametrize("workers", [1, 2])
def test_failure_before_the_phase_that_writes_the_checkpoint_keeps_it(tmp_path, uninterrupted, workers):
    """Rank 0 writes generation 10's checkpoint in generation 11's phase (while the other ranks take its
    chunks); a failure at the start of generation 11, before that phase, still leaves it (written on the
    way out), and the run resumes from it to the uninterrupted run's files."""
    config, reference = uninterrupted
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "evoseed", "train", "-f", str(config), "-d", str(out), "--maxmsteps",
                           str(BUDGET), "-q", "-w", str(workers)], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, EVOSEED_FAULT="0:11:raise"))
    assert proc.returncode != 0 and "injected fault" in proc.stderr
    assert load_checkpoint(out / "checkpointS1.npz")[0]["generation"] == 10
    assert run("train", "--resume", out, "-q").returncode == 0
    outputs_equal(out, reference)


def test_killed_rank_ends_the_job_within_30_seconds(tmp_path):
    config = small_config(tmp_path)
    out = tmp_path / "out"
    proc = start("train", "-f", config, "-d", out, "--maxmsteps", 200, "-q", "-w", 2)
    deadline = time.monotonic() + 60
    while not (out / "checkpointS1.npz").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    ranks = subprocess.run(["pgrep", "-f", f"evoseed train -f {config} -d {out}"], capture_output=True, text=True)
    children = [int(p) for p in ranks.stdout.split() if int(p) != proc.pid]
    assert len(children) >= 2, ranks.stdout  # the two ranks (the launcher's command line differs)
    os.kill(children[-1], signal.SIGKILL)
    killed = time.monotonic()
    proc.communicate(timeout=60)
    assert time.monotonic() - killed < 30
    assert proc.returncode != 0
    time.sleep(0.5)
    left = subprocess.run(["pgrep", "-f", f"-d {out}"], capture_output=True, text=True).stdout.split()
    assert left == [], "processes left behind"
    meta, _ = load_checkpoint(out / "checkpointS1.npz")
    assert not meta["finished"]


def test_incompatible_config_is_refused_naming_the_key(tmp_path):
    config = small_config(tmp_path)
    out = tmp_path / "out"
    assert run("train", "-f", config, "-d", out, "--maxmsteps", 0.05, "-q").returncode == 0
    other = small_config(tmp_path, pairs=9, name="other.ini")
    proc = run("train", "--resume", out, "-f", other)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"evoseed: error: {other}: would change the run in {out}")  # the -f file named
    assert "[ADAPT] sampleSize: 7 -> 9" in proc.stderr
    assert "maxmsteps, saveeach, saveeachg, checkpointeach, checksumeach may change" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    # the budget may change: a longer budget continues the finished run
    longer = run("train", "--resume", out, "--maxmsteps", 0.1, "-q")
    assert longer.returncode == 0, longer.stderr
    assert load_checkpoint(out / "checkpointS1.npz")[0]["steps"] >= 100_000


def test_resume_of_a_folder_without_a_run(tmp_path):
    proc = run("train", "--resume", tmp_path)
    assert proc.returncode == 2 and "evoseed-run.json" in proc.stderr


def test_sigint_to_the_whole_process_group_stops_cleanly(tmp_path, uninterrupted):
    """Ctrl-C in a terminal, ``kill -INT -- -PGID`` or a job manager signal every process of the
    command's group: the ranks still stop together, once, with the one-line message."""
    config, _ = uninterrupted
    out = tmp_path / "out"
    run_ = Watched("train", "-f", config, "-d", out, "--maxmsteps", BUDGET, "-w", 2, new_session=True)
    run_.wait_for_generation(5)
    os.killpg(run_.proc.pid, signal.SIGINT)
    _, stderr = run_.finish()
    assert run_.proc.returncode == 128 + signal.SIGINT, stderr
    assert_stop_lines(stderr)
    assert (out / "statS1.npy").exists() and not load_checkpoint(out / "checkpointS1.npz")[0]["finished"]


def test_fresh_run_does_not_replace_an_earlier_run_of_the_same_seed(tmp_path, uninterrupted):
    config, reference = uninterrupted
    out = tmp_path / "out"
    assert run("train", "-f", config, "-d", out, "--maxmsteps", 0.02, "-q").returncode == 0
    before = (out / "statS1.npy").read_bytes()
    proc = run("train", "-f", config, "-d", out, "--maxmsteps", 0.04, "-q")
    assert proc.returncode == 2
    assert "already holds a run" in proc.stderr and "--resume" in proc.stderr and "--overwrite" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert (out / "statS1.npy").read_bytes() == before
    assert run("train", "-f", config, "-d", out, "-s", 2, "--maxmsteps", 0.02, "-q").returncode == 0  # other seed
    assert run("train", "-f", config, "-d", out, "--maxmsteps", 0.04, "-q", "--overwrite").returncode == 0
    assert (out / "statS1.npy").read_bytes() != before


def test_plain_resume_runs_on_as_many_workers_as_before(tmp_path, uninterrupted):
    import json

    config, reference = uninterrupted
    out = tmp_path / "out"
    run_ = Watched("train", "-f", config, "-d", out, "--maxmsteps", BUDGET, "-w", 2)
    run_.wait_for_generation(10)
    run_.proc.send_signal(signal.SIGTERM)
    run_.finish()
    assert json.loads((out / "evoseed-run.json").read_text())["workers"] == 2
    proc = run("train", "--resume", out)
    assert proc.returncode == 0, proc.stderr
    assert "2 rank(s)" in proc.stdout
    outputs_equal(out, reference)
    # the summary's speed is of the resumed part only: its steps over its own time
    done = next(line for line in proc.stdout.splitlines() if ": done," in line)
    total = int(done.split(" generations, ")[1].split(" steps")[0])
    since = int(done.split(" (")[1].split(" since the resume")[0])
    seconds = float(done.split(", ")[-2].removesuffix(" s"))
    value, unit = done.split(", ")[-1].split()  # "2.94 Msteps/s", or "61.4 ksteps/s" on a loaded machine
    rate = float(value) * {"Msteps/s": 1e6, "ksteps/s": 1e3}[unit]
    assert since < total
    assert rate == pytest.approx(since / seconds, rel=0.05, abs=0.01e6 if unit == "Msteps/s" else 0.1e3)
    proc = run("train", "--resume", out)  # finished: nothing to do, and MPI's resources are released cleanly
    assert proc.returncode == 0 and "already finished" in proc.stdout
    assert proc.stderr == "", proc.stderr


def test_plain_resume_says_when_it_runs_on_fewer_workers(tmp_path, uninterrupted, capsys):
    """A run started on more workers than this machine has cores resumes on the cores, saying so."""
    from evoseed.launch.workers import resume_workers

    config, _ = uninterrupted
    out = tmp_path / "out"
    assert run("train", "-f", config, "-d", out, "--maxmsteps", 0.02, "-q").returncode == 0
    manifest = out / "evoseed-run.json"
    import json

    manifest.write_text(json.dumps(dict(json.loads(manifest.read_text()), workers=os.cpu_count() + 3)))
    assert resume_workers(str(out)) == os.cpu_count()
    said = capsys.readouterr().out
    assert said.count("\n") == 1 and f"not the {os.cpu_count() + 3} of before" in said


def test_killed_launcher_takes_its_ranks_down_with_a_checkpoint(tmp_path, uninterrupted):
    """SIGKILL of ``evoseed train -w 2`` itself (nothing can be passed on): Linux's parent-death
    signal sends mpiexec SIGTERM, so the ranks stop after their generation, write the checkpoint
    and leave no process behind."""
    config, _ = uninterrupted
    out = tmp_path / "out"
    run_ = Watched("train", "-f", config, "-d", out, "--maxmsteps", BUDGET, "-w", 2)
    run_.wait_for_generation(10)
    run_.proc.kill()
    run_.finish(timeout=30)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        left = processes_mentioning(str(out))
        if not left:
            break
        time.sleep(0.5)
    assert not left, "ranks left running"
    meta, _ = load_checkpoint(out / "checkpointS1.npz")
    assert not meta["finished"] and meta["generation"] > 0
