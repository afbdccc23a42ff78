"""``evoseed train -w N`` when the job ends abnormally: MPI's own text is sorted out of the output
into ``evoseed-mpi.log`` (pure classifier, on recorded MPICH and Open MPI samples), and the launcher
says in one line of its own which rank or process died, with its signal, the last checkpoint and
the ``--resume`` command (exit status 4, docs/exit_codes.md); the run then resumes."""

import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from evoseed.io.checkpoint import load_checkpoint, save_checkpoint
from evoseed.launch.job_output import MPI, OURS, classify, parse_mpi_text, split_interleaved
from evoseed.launch.job_report import (EXIT_PROCESS_DIED, MpiReport, RankProcess, checkpoint_phrase, explain_ending,
                                resume_hint, who_died)
from evoseed.record import LOG_FIELDS

from test_resume import Watched, processes_mentioning
from test_train import small_config

# -- recorded samples (MPICH 5.0.2 / Hydra with -print-all-exitcodes; Open MPI 5.0.11, PyPI wheels) ----

MPICH_RANK_KILLED_STDOUT = """\
seed 1: ErDpole, 541 parameters, 7 pairs, budget 200000000 steps, 2 rank(s), noise mode shared

===================================================================================
=   BAD TERMINATION OF ONE OF YOUR APPLICATION PROCESSES
=   PID 5888 RUNNING AT vm
=   EXIT CODE: 9
=   CLEANING UP REMAINING PROCESSES
=   YOU CAN IGNORE THE BELOW CLEANUP MESSAGES
===================================================================================
[mpiexec@vm] Exit codes: [vm] 9,11,9
YOUR APPLICATION TERMINATED WITH THE EXIT STRING: Segmentation fault (signal 11)
This typically refers to a problem with your application.
Please see the FAQ page for debugging suggestions
"""  # rank 1 (pid 5889) segfaulted; the banner names rank 0, which Hydra killed next

MPICH_UNEXPECTED_ERROR_STDERR = """\
evoseed: rank 1: unexpected error:
Traceback (most recent call last):
  File "/src/evoseed/train.py", line 355, in train
    summary = run.run()
              ^^^^^^^^^
RuntimeError: injected fault (EVOSEED_FAULT) at generation 11

Abort(1) on node 1 (rank 1 in comm 0): application called MPI_Abort(MPI_COMM_WORLD, 1) - process 1
"""

HYDRA_BROKEN_PIPE_STDERR = """\
[mpiexec@vm] HYDU_sock_write (/mpich-5.0.2/src/pm/hydra/lib/utils/sock.c:250): write error (Broken pipe)
[mpiexec@vm] stdoe_cb (/mpich-5.0.2/src/pm/hydra/mpiexec/uiu.c:293): unable to write data to stdout/stderr
[proxy:0:0@vm] HYD_pmcd_pmip_control_cmd_cb (proxy/pmip_cb.c:480): assert (!closed) failed
"""

OPEN_MPI_RANK_KILLED_STDERR = """\
--------------------------------------------------------------------------
prterun noticed that process rank 1 with PID 14364 on node vm exited on
signal 9 (Killed).
--------------------------------------------------------------------------
"""

OPEN_MPI_ABORT_STDERR = """\
evoseed: rank 1: error: injected error (EVOSEED_FAULT) at generation 11
--------------------------------------------------------------------------
MPI_ABORT was invoked on rank 1 in communicator MPI_COMM_WORLD
  Proc: [[3391,1],1]
  Errorcode: 2

NOTE: invoking MPI_ABORT causes Open MPI to kill all MPI processes.
You may or may not see output from other processes, depending on
exactly when Open MPI kills them.
--------------------------------------------------------------------------
--------------------------------------------------------------------------
prterun has exited due to process rank 1 with PID 0 on node vm calling
"abort". This may have caused other processes in the application to be
terminated by signals sent by prterun (as reported here).
--------------------------------------------------------------------------
"""

OPEN_MPI_SEGFAULT_STDERR = """\
[vm:01234] *** Process received signal ***
[vm:01234] Signal: Segmentation fault (11)
[vm:01234] *** End of error message ***
"""


def kinds(text):
    return classify(text.splitlines(keepends=True))


def test_mpich_banner_is_mpi_text_and_our_lines_are_ours():
    k = kinds(MPICH_RANK_KILLED_STDOUT)
    assert k[0] == OURS and set(k[1:]) == {MPI}  # the blank line before the banner too


def test_a_ranks_traceback_stays_ours_and_the_abort_line_is_mpi():
    k = kinds(MPICH_UNEXPECTED_ERROR_STDERR)
    assert k[:-1] == [OURS] * (len(k) - 1) and k[-1] == MPI
    # a traceback line that looks like a rule is still the traceback's
    assert kinds("evoseed: rank 0: unexpected error:\nValueError:\n" + "=" * 40 + "\n\n") == [OURS] * 4


@pytest.mark.parametrize("text", [HYDRA_BROKEN_PIPE_STDERR, OPEN_MPI_RANK_KILLED_STDERR, OPEN_MPI_SEGFAULT_STDERR])
def test_hydra_and_open_mpi_text_is_mpi(text):
    assert set(kinds(text)) == {MPI}


def test_open_mpi_blocks_around_our_error_line():
    k = kinds(OPEN_MPI_ABORT_STDERR)
    assert k[0] == OURS and set(k[1:]) == {MPI}  # the blank line inside a block too


@pytest.mark.parametrize("line", ["gen 12 steps 1000 ...\n", "seed 1: done, 40 generations\n", "\n",
                                  "evoseed: stopped as asked after generation 3; ...\n",
                                  "/x/numba/core.py:1: NumbaWarning: something\n", "Killed\n",
                                  "[1, 2, 3]\n"])
def test_anything_else_is_passed_on(line):
    assert kinds(line) == [OURS]


def test_two_ranks_errors_on_one_line_are_split():
    line = "evoseed: rank 0: error: checksum differs; the run is stoppedevoseed: rank 1: error: checksum differs\n"
    assert split_interleaved(line) == ["evoseed: rank 0: error: checksum differs; the run is stopped\n",
                                       "evoseed: rank 1: error: checksum differs\n"]
    assert split_interleaved("gen 1\n") == ["gen 1\n"]


def test_facts_of_mpich_text():
    report = parse_mpi_text(MPICH_RANK_KILLED_STDOUT.splitlines() + MPICH_UNEXPECTED_ERROR_STDERR.splitlines())
    assert (report.banner_pid, report.banner_host, report.exit_string_signal) == (5888, "vm", 11)
    assert report.wait_statuses == [9, 11, 9] and report.aborts == [(1, 1)]


def test_facts_of_open_mpi_text():
    report = parse_mpi_text(OPEN_MPI_RANK_KILLED_STDERR.splitlines())
    assert (report.dead_rank, report.dead_pid, report.dead_host, report.dead_signal) == (1, 14364, "vm", 9)
    assert parse_mpi_text(OPEN_MPI_ABORT_STDERR.splitlines()).aborts == [(1, 2)]


RANKS = [RankProcess(0, 5888, "vm"), RankProcess(1, 5889, "vm"), RankProcess(2, 5890, "vm")]


def test_the_rank_that_died_is_the_first_to_end_not_the_banners():
    report = MpiReport(banner_pid=5888, wait_statuses=[9, 9, 9], exit_string_signal=9)
    assert who_died(report, [RANKS[1], RANKS[0], RANKS[2]], RANKS) == \
        "rank 1 (pid 5889) was killed by signal 9 (SIGKILL)"


def test_without_the_order_the_rank_not_killed_by_the_clean_up():
    report = parse_mpi_text(MPICH_RANK_KILLED_STDOUT.splitlines())
    assert who_died(report, [], RANKS) == "rank 1 (pid 5889) was killed by signal 11 (SIGSEGV)"
    # all SIGKILLed and no order seen: the banner's process
    assert who_died(MpiReport(banner_pid=5888, wait_statuses=[9, 9, 9]), [], RANKS).startswith("rank 0 (pid 5888)")
    # an exit without a word, no banner (Hydra's statuses are raw wait statuses)
    assert who_died(MpiReport(wait_statuses=[0, 5 << 8]), [RANKS[1]], RANKS) == "rank 1 (pid 5889) exited with status 5"


def test_open_mpi_names_the_rank():
    report = parse_mpi_text(OPEN_MPI_RANK_KILLED_STDERR.splitlines())
    assert who_died(report, [], []) == "rank 1 (pid 14364) was killed by signal 9 (SIGKILL)"


HINT = "the last checkpoint is seed 1's generation 10; continue with: evoseed train --resume out"


def test_endings():
    none = MpiReport()
    killed = explain_ending(-9, 77, False, [], False, none, [], [], HINT)
    assert killed.lines == [f"evoseed: error: mpiexec (pid 77) was killed by signal 9 (SIGKILL); {HINT}"]
    assert killed.code == EXIT_PROCESS_DIED == 4
    assert explain_ending(0, 77, False, [], False, none, [], [], None).lines == []
    held = explain_ending(2, 77, True, ["evoseed: rank 1: error: disk full"], False, none, [], [], HINT)
    assert held.lines == [f"evoseed: rank 1: error: disk full; {HINT}"] and held.code == 2
    traceback = explain_ending(1, 77, True, [], True, none, [], [], HINT)
    assert traceback.lines == [f"evoseed: {HINT}"] and traceback.code == 1
    refused = explain_ending(2, 77, True, [], False, none, [], [], HINT)  # the ranks said why: nothing to add
    assert refused.lines == [] and refused.code == 2
    silent = explain_ending(5, 77, False, [], False, none, [], [], HINT)
    assert len(silent.lines) == 1 and "exit status 5" in silent.lines[0] and silent.code == 4


def _checkpoint(folder, seed, generation, finished):
    meta = dict(seed=seed, generation=generation, steps=1, best_fitness=0.0, best_gen_fitness=0.0,
                finished=finished, config_ini="")
    arrays = dict(centroid=np.zeros(3), m=np.zeros(3), v=np.zeros(3), log=np.zeros((generation, len(LOG_FIELDS))))
    save_checkpoint(folder / f"checkpointS{seed}.npz", meta, arrays)


def test_checkpoint_phrase(tmp_path):
    assert checkpoint_phrase(str(tmp_path)) is None  # no run there: nothing to resume
    assert resume_hint(str(tmp_path)) == f"{tmp_path} holds no run yet (no evoseed-run.json): the same command " \
                                         f"starts it again"
    (tmp_path / "evoseed-run.json").write_text('{"config": "a.ini", "seed": 3, "replications": 2}')
    assert checkpoint_phrase(str(tmp_path)) == "the run has no checkpoint yet: --resume starts seed 3 from generation 1"
    _checkpoint(tmp_path, 3, 40, True)
    assert checkpoint_phrase(str(tmp_path)) == ("seed 3 is finished and seed 4 has no checkpoint yet: --resume "
                                                "starts it from generation 1")
    _checkpoint(tmp_path, 4, 20, False)
    assert checkpoint_phrase(str(tmp_path)) == "the last checkpoint is seed 4's generation 20"
    (tmp_path / "checkpointS4.npz").write_bytes(b"junk")
    assert checkpoint_phrase(str(tmp_path)).startswith("seed 4's checkpoint is unreadable")


# -- real runs: evoseed train -w 2 -------------------------------------------------------------------

LINE = re.compile(r"evoseed: error: (?P<who>.+) was killed by signal 9 \(SIGKILL\); the last checkpoint is "
                  r"seed 1's generation (?P<generation>\d+); continue with: evoseed train --resume (?P<dir>\S+)\n")


BUDGET = 3.0  # million steps: the first checkpoint (generation 10) comes after a few seconds, the end ~10 s later


def _start(config, out, env=None):
    return subprocess.Popen([sys.executable, "-m", "evoseed", "train", "-f", str(config), "-d", str(out),
                             "--maxmsteps", str(BUDGET), "-q", "-w", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _wait_for(path, timeout=60):
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never came"
        time.sleep(0.1)


def _rank_pid(out, rank: int) -> int:
    """The pid of rank ``rank`` of the job writing to ``out``, from its environment (MPICH or Open MPI)."""
    for pid in processes_mentioning(str(out)):
        try:
            environ = open(f"/proc/{pid}/environ", "rb").read().split(b"\0")
        except OSError:
            continue
        if f"PMI_RANK={rank}".encode() in environ or f"OMPI_COMM_WORLD_RANK={rank}".encode() in environ:
            return int(pid)
    raise AssertionError(f"no rank {rank} found")


def _child_pid(parent: int) -> int:
    for entry in os.listdir("/proc"):
        try:
            stat = open(f"/proc/{entry}/stat").read()
        except OSError:
            continue
        if entry.isdigit() and int(stat.rsplit(")", 1)[1].split()[1]) == parent:
            return int(entry)
    raise AssertionError(f"no child of {parent}")


def _check_the_end(proc, out, who: str):
    """One line naming ``who``, the checkpoint's generation and --resume; no MPI text shown; exit 4;
    no process left; then a plain --resume finishes the run."""
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == EXIT_PROCESS_DIED, stderr
    m = LINE.fullmatch(stderr)
    assert m, stderr
    assert re.fullmatch(who, m["who"]), m["who"]
    assert int(m["generation"]) == load_checkpoint(out / "checkpointS1.npz")[0]["generation"] and m["dir"] == str(out)
    assert "BAD TERMINATION" not in stdout and "====" not in stdout and "-----" not in stdout + stderr
    deadline = time.monotonic() + 10
    while processes_mentioning(str(out)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not processes_mentioning(str(out)), "processes left behind"
    resumed = subprocess.run([sys.executable, "-m", "evoseed", "train", "--resume", str(out), "-q"],
                             capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert load_checkpoint(out / "checkpointS1.npz")[0]["finished"]
    return stdout


@pytest.mark.parametrize("rank", [1, 0])
def test_sigkilled_rank_is_named_in_one_line(tmp_path, rank):
    config, out = small_config(tmp_path), tmp_path / "out"
    proc = _start(config, out)
    _wait_for(out / "checkpointS1.npz")
    pid = _rank_pid(out, rank)
    os.kill(pid, signal.SIGKILL)
    _check_the_end(proc, out, rf"rank {rank} \(pid {pid}\)")
    log = (out / "evoseed-mpi.log").read_text()
    assert log.startswith("# ") and ("BAD TERMINATION" in log or "exited on" in log)  # MPICH / Open MPI


def test_sigkilled_mpiexec_is_named_in_one_line(tmp_path):
    config, out = small_config(tmp_path), tmp_path / "out"
    proc = _start(config, out)
    _wait_for(out / "checkpointS1.npz")
    mpiexec = _child_pid(proc.pid)
    os.kill(mpiexec, signal.SIGKILL)
    _check_the_end(proc, out, rf"mpiexec \(pid {mpiexec}\)")


@pytest.mark.parametrize("kind,code", [("error", 2), ("raise", 1)])
def test_a_ranks_own_error_is_kept_with_the_resume_hint(tmp_path, kind, code):
    """A rank's EvoseedError (one line) or unexpected error (its traceback), then MPI_Abort: our text and
    exit status, the resume hint added, MPI's Abort text in the log only."""
    config, out = small_config(tmp_path), tmp_path / "out"
    proc = _start(config, out, env=dict(os.environ, EVOSEED_FAULT=f"1:11:{kind}"))
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr
    hint = f"the last checkpoint is seed 1's generation 10; continue with: evoseed train --resume {out}"
    if kind == "error":
        assert stderr == f"evoseed: rank 1: error: injected error (EVOSEED_FAULT) at generation 11; {hint}\n"
    else:
        assert stderr.startswith("evoseed: rank 1: unexpected error:\nTraceback (most recent call last):\n")
        assert stderr.endswith(f"RuntimeError: injected fault (EVOSEED_FAULT) at generation 11\n\nevoseed: {hint}\n")
    assert "Abort" not in stdout + stderr and "MPI_ABORT" not in stderr
    assert "Abort" in (out / "evoseed-mpi.log").read_text() or "MPI_ABORT" in (out / "evoseed-mpi.log").read_text()


def test_a_run_that_ends_well_leaves_no_mpi_log(tmp_path):
    config, out = small_config(tmp_path), tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "evoseed", "train", "-f", str(config), "-d", str(out), "-q",
                           "-w", "2"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert not (out / "evoseed-mpi.log").exists()


def test_killed_launcher_still_lets_the_ranks_stop_with_their_files(tmp_path):
    """SIGKILL of the launcher while the ranks print a line a generation: mpiexec keeps writing into
    its pipes (it holds their read ends too), so Hydra does not abort on a broken pipe, and the
    parent-death stop still writes the files and checkpoint of the generation after the last printed."""
    config, out = small_config(tmp_path), tmp_path / "out"
    run_ = Watched("train", "-f", config, "-d", out, "--maxmsteps", BUDGET, "-w", 2)
    run_.wait_for_generation(10)
    run_.proc.kill()
    run_.finish(timeout=30)
    deadline = time.monotonic() + 30
    while processes_mentioning(str(out)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not processes_mentioning(str(out)), "processes left behind"
    meta, _ = load_checkpoint(out / "checkpointS1.npz")
    assert meta["generation"] > 10 and not meta["finished"]  # the stop's, not generation 10's periodic one
    assert len(np.load(out / "statS1.npy").reshape(-1, 6)) == meta["generation"]
