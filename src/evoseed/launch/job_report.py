"""The launcher's last word on an MPI job that ended abnormally: which rank or process died, with
which signal, the last checkpoint, and the ``--resume`` command (docs/exit_codes.md).

Which rank died: every rank appends ``RANK PID HOST`` to the file named by :data:`RANKS_FILE_VARIABLE`
at its start (:func:`register_rank`, from cli.run), and :class:`RankWatcher` watches those processes
(Linux pidfds): the first to end is the one that died, since MPICH then kills the others with
SIGKILL and its banner often names one of those instead. Its signal comes from Hydra's
``-print-all-exitcodes`` line or Open MPI's notice. numpy only: no numba, no MPI here.
"""

from __future__ import annotations

import os
import select
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from evoseed.errors import EvoseedError
from evoseed.launch.job_output import MpiReport

#: exit status of ``evoseed train -w N`` when a rank or mpiexec died (a signal, an exit without a word
#: from evoseed): the run folder and its last checkpoint are usable, ``--resume`` continues.
#: (1: an unexpected error inside evoseed; 2: refused input or our error; 3: ranks diverged;
#: 128 + N: stopped as asked by signal N.)
EXIT_PROCESS_DIED = 4
#: a rank started by ``-w`` appends "RANK PID HOST" to the file this variable names
RANKS_FILE_VARIABLE = "EVOSEED_RANKS_FILE"
_RANK_VARIABLES = ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK")


def register_rank() -> None:
    """In a rank of ``-w`` (cli.run, before anything is imported): say who this process is."""
    path = os.environ.get(RANKS_FILE_VARIABLE)
    rank = next((os.environ[v] for v in _RANK_VARIABLES if os.environ.get(v, "").isdigit()), None)
    if not path or rank is None:
        return
    import socket

    try:
        with open(path, "a") as f:
            f.write(f"{rank} {os.getpid()} {socket.gethostname()}\n")
    except OSError:
        pass  # the report loses a name, the run nothing


@dataclass(frozen=True)
class RankProcess:
    rank: int
    pid: int
    host: str


def read_ranks(path: str) -> list[RankProcess]:
    """The ranks registered in ``path`` so far (lines half written are skipped)."""
    try:
        text = Path(path).read_text()
    except OSError:
        return []
    out = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0].isdigit() and parts[1].isdigit():
            out.append(RankProcess(int(parts[0]), int(parts[1]), parts[2]))
    return out


class RankWatcher:
    """Notes the order in which the ranks of this machine end (a thread polling pidfds; elsewhere
    than Linux, nothing). :attr:`ended` lists the ranks, first to end first. Once every rank is
    registered the ranks file is removed (a launcher killed later leaves nothing in /tmp). The pidfds also let
    the launcher signal the ranks still running (never a process that merely took a dead one's pid)."""

    def __init__(self, ranks_file: str, count: int):
        self.ranks_file, self.count = ranks_file, count
        self.ranks: list[RankProcess] = []  # registered so far
        self.ended: list[RankProcess] = []
        self._alive: dict[int, RankProcess] = {}  # pidfd -> rank
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        if hasattr(os, "pidfd_open"):
            self._thread.start()

    def _watch(self) -> None:
        import socket

        host = socket.gethostname()
        poller, seen = select.poll(), set()
        while not self._done.is_set():
            for r in read_ranks(self.ranks_file) if len(seen) < self.count else ():
                if r in seen or r.host != host:
                    continue
                seen.add(r)
                self.ranks.append(r)
                if len(seen) == self.count:  # every rank is known: the file is not needed any more
                    _unlink(self.ranks_file)
                try:
                    fd = os.pidfd_open(r.pid)
                except OSError:  # already gone
                    self.ended.append(r)
                    continue
                with self._lock:
                    self._alive[fd] = r
                poller.register(fd, select.POLLIN)
            for fd, _ in poller.poll(100):  # ready: that process has ended
                poller.unregister(fd)
                with self._lock:
                    self.ended.append(self._alive.pop(fd))
                    os.close(fd)
        with self._lock:
            for fd in self._alive:
                os.close(fd)
            self._alive.clear()

    def signal_alive(self, signum: int) -> None:
        """Send ``signum`` to every rank still running."""
        with self._lock:
            for fd in self._alive:
                try:
                    signal.pidfd_send_signal(fd, signum)
                except OSError:
                    pass

    def wait_all_ended(self, timeout: float) -> bool:
        """Wait until no registered rank is running, at most ``timeout`` s; whether none is."""
        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                if not self._alive:
                    return True
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)

    def stop(self) -> None:
        """Stop watching (after the last process has ended, or gave up waiting)."""
        self._done.set()
        if self._thread.is_alive():
            self._thread.join(2)


def _unlink(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def end_orphans(watcher: RankWatcher, stop_signal: int, grace: float = 30) -> None:
    """After mpiexec died: the ranks it leaves running (Open MPI's live on) are asked to stop
    (``stop_signal``: they finish the generation and write its checkpoint), then killed after
    ``grace`` seconds, so that no process is left behind and the checkpoint named is the last one."""
    if watcher.wait_all_ended(2):  # MPICH's proxies end them at once
        return
    watcher.signal_alive(stop_signal)
    if not watcher.wait_all_ended(grace):
        watcher.signal_alive(signal.SIGKILL)
        watcher.wait_all_ended(5)


# -- the checkpoint ---------------------------------------------------------------------------------


def checkpoint_phrase(outdir: str) -> str | None:
    """What a ``--resume`` of ``outdir`` starts from, in words: "the last checkpoint is seed 1's
    generation 37", "the run has no checkpoint yet: --resume starts it from generation 1", ...;
    None if ``outdir`` holds no run to resume (no manifest)."""
    from evoseed.io.checkpoint import load_checkpoint
    from evoseed.io.run_folder import RunFolder

    folder = RunFolder(outdir)
    try:
        manifest = folder.read_manifest()
    except EvoseedError:
        return None
    seeds = range(manifest["seed"], manifest["seed"] + manifest["replications"])
    finished = []
    for s in seeds:
        path = folder.checkpoint_path(s)
        if not path.exists():
            break
        try:
            meta, _ = load_checkpoint(path)
        except EvoseedError as err:
            return f"seed {s}'s checkpoint is unreadable ({err})"
        if not meta["finished"]:
            return f"the last checkpoint is seed {s}'s generation {meta['generation']}"
        finished.append(s)
    if len(finished) == len(seeds):
        return "every seed of the run is finished"
    start = seeds[len(finished)]
    if not finished:
        return f"the run has no checkpoint yet: --resume starts seed {start} from generation 1"
    return (f"seed {finished[-1]} is finished and seed {start} has no checkpoint yet: --resume starts it from "
            f"generation 1")


def resume_hint(outdir: str) -> str | None:
    """"CHECKPOINT; continue with: evoseed train --resume DIR", or, if ``outdir`` holds no run yet (the
    job died while starting), that the same command starts it again."""
    phrase = checkpoint_phrase(outdir)
    if phrase is None:
        return f"{Path(outdir)} holds no run yet (no evoseed-run.json): the same command starts it again"
    return f"{phrase}; continue with: evoseed train --resume {Path(outdir)}"


# -- the last line ----------------------------------------------------------------------------------


def signal_text(signum: int) -> str:
    """``9 (SIGKILL)``."""
    try:
        return f"{signum} ({signal.Signals(signum).name})"
    except ValueError:
        return str(signum)


def _status_text(status: int) -> str:
    """A raw wait status in words: "was killed by signal 9 (SIGKILL)", "exited with status 5"."""
    if os.WIFSIGNALED(status):
        return f"was killed by signal {signal_text(os.WTERMSIG(status))}"
    return f"exited with status {os.WEXITSTATUS(status)}"


def who_died(report: MpiReport, ended: list[RankProcess], ranks: list[RankProcess]) -> str | None:
    """"rank 1 (pid 2566) was killed by signal 9 (SIGKILL)", from what MPI said and the order the
    ranks ended in; None if nothing says that a rank died."""
    if report.dead_rank is not None:  # Open MPI names it
        pid = report.dead_pid or next((r.pid for r in ranks if r.rank == report.dead_rank), None)
        return f"rank {report.dead_rank}{f' (pid {pid})' if pid else ''} was killed by signal " \
               f"{signal_text(report.dead_signal)}"
    statuses = report.wait_statuses
    status = (lambda r: statuses[r] if 0 <= r < len(statuses) else None)
    dead = ended[0] if ended and status(ended[0].rank) != 0 else None  # the first to end, unless it ended well
    if dead is None:  # no order seen: the one rank not ended by MPICH's clean-up SIGKILL, else the banner's
        failed = [i for i, s in enumerate(statuses) if s]
        odd = [i for i in failed if statuses[i] != signal.SIGKILL]
        pick = odd if len(odd) == 1 else failed if len(failed) == 1 else []
        by_pid = {r.pid: r for r in ranks}
        if pick:
            dead = next((r for r in ranks if r.rank == pick[0]), RankProcess(pick[0], 0, ""))
        elif report.banner_pid is not None:
            dead = by_pid.get(report.banner_pid, RankProcess(-1, report.banner_pid, report.banner_host or ""))
        else:
            return None
    name = f"rank {dead.rank}" if dead.rank >= 0 else "a rank"
    at = f" (pid {dead.pid})" if dead.pid else ""
    if status(dead.rank):
        return f"{name}{at} {_status_text(status(dead.rank))}"
    if report.exit_string_signal is not None:
        return f"{name}{at} was killed by signal {signal_text(report.exit_string_signal)}"
    return f"{name}{at} ended abnormally"


@dataclass
class Ending:
    """What the launcher prints last (``lines``, on stderr) and exits with."""

    lines: list[str]
    code: int
    abnormal: bool  # whether MPI's text is worth the log


def explain_ending(code: int, mpiexec_pid: int, said: bool, held: list[str], traceback: bool, report: MpiReport,
                   ended: list[RankProcess], ranks: list[RankProcess], hint: str | None) -> Ending:
    """The end of a job whose mpiexec returned ``code`` (Popen's: negative for a signal): one line
    naming the process that died, or a rank's own error line kept (with the resume hint), or nothing
    to add. ``said``: a rank printed an ``evoseed: ...`` line on stderr; ``held``: the ranks' one-line
    errors, not printed yet; ``traceback``: a rank printed an unexpected error's traceback."""
    resume = f"; {hint}" if hint else ""
    if code < 0:
        return Ending([f"evoseed: error: mpiexec (pid {mpiexec_pid}) was killed by signal "
                       f"{signal_text(-code)}{resume}"], EXIT_PROCESS_DIED, True)
    if code == 0:
        return Ending([], 0, False)
    died = who_died(report, ended, ranks) if report.banner_pid is not None or report.dead_rank is not None \
        or not (said or held) else None
    if died is not None:
        return Ending([f"evoseed: error: {died}{resume}"], EXIT_PROCESS_DIED, True)
    if held:  # a rank's own error (MPI_Abort): the line, its code, the hint if it lacks one
        last = held[-1] if "--resume" in held[-1] else held[-1] + resume
        return Ending([*held[:-1], last], code, True)
    if traceback:  # printed already; the hint on a line of its own
        return Ending([f"evoseed: {hint}"] if hint else [], code, True)
    if said:  # evoseed said why (a refused set-up, a stop): nothing to add
        return Ending([], code, bool(report.aborts))
    return Ending([f"evoseed: error: the MPI job ended with exit status {code} and no word from evoseed "
                   f"(MPI's output, if any, is in evoseed-mpi.log){resume}"], EXIT_PROCESS_DIED, True)
