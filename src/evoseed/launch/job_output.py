"""What mpiexec prints under ``evoseed train -w N``, sorted: evoseed's lines go on to the user as
they come, MPI's own text (MPICH's "BAD TERMINATION" banner, ``Abort(...)`` lines, Hydra's
``[mpiexec@host]`` lines, Open MPI's dashed notices) goes to ``evoseed-mpi.log`` in the run folder,
and the facts in it (who died, with what status) are read back for the launcher's one final line.

:class:`LineSorter` and :func:`parse_mpi_text` are pure (tested on recorded samples in
tests/test_job_output.py); :class:`OutputForwarder` runs them on mpiexec's two pipes.
Anything not recognised as MPI's is forwarded: a line the user needs is never hidden.
"""

from __future__ import annotations

import os
import re
import threading
from dataclasses import dataclass, field

OURS, MPI = "ours", "mpi"

#: lines evoseed itself prints (from the ranks): never MPI's, even inside an MPI block
_OURS = re.compile(r"^(gen |seed |evoseed: )")
#: the first line of a rank's traceback (train.py); the lines up to the next blank one are its traceback
_TRACEBACK_START = re.compile(r"^evoseed: rank \d+: unexpected error:\s*$")
#: a rank's own error line (train.py, before MPI_Abort)
RANK_ERROR = re.compile(r"^evoseed: rank (\d+): error: ")
_BANNER_RULE = re.compile(r"^={20,}\s*$")  # MPICH's banner: between two such rules, every line "=   ..."
_DASHED_RULE = re.compile(r"^-{20,}\s*$")  # Open MPI's notices: between two such rules
_MPI_LINES = re.compile(
    r"^(Abort\(\d+\)"                                            # MPICH's MPI_Abort line
    r"|\[(mpiexec|proxy)[^\]]*@[^\]]*\]"                         # Hydra: [mpiexec@vm] ..., [proxy:0:0@vm] ...
    r"|YOUR APPLICATION TERMINATED WITH THE EXIT STRING"         # MPICH's banner, after its last rule
    r"|This typically refers to a problem with your application"
    r"|Please see the FAQ page for debugging suggestions"
    r"|\[[\w.-]+:\d+\] "                                         # Open MPI's per-process lines: [vm:01234] ...
    r"|(prterun|mpirun|mpiexec|orterun|prte) (noticed|has exited|detected|was unable))")


class LineSorter:
    """Sorts one stream's lines, in order, into OURS and MPI.

    :meth:`feed` returns the lines it can decide now, each as (kind, line): a blank line waits for
    the next one (MPICH's banner starts with one), so it goes where its neighbour goes.
    """

    def __init__(self):
        self._block: str | None = None  # "=" or "-" while inside an MPI block
        self._traceback = False
        self._blanks: list[str] = []

    def feed(self, line: str) -> list[tuple[str, str]]:
        text = line.rstrip("\r\n")
        if not text.strip() and not self._block and not self._traceback:
            self._blanks.append(line)
            return []
        kind = self._kind(text)
        out = [(kind, blank) for blank in self._blanks] + [(kind, line)]
        self._blanks = []
        return out

    def close(self) -> list[tuple[str, str]]:
        """The lines still held at the end of the stream (blank ones: ours)."""
        out, self._blanks = [(OURS, blank) for blank in self._blanks], []
        return out

    def _kind(self, text: str) -> str:
        if self._traceback:
            if not text.strip():
                self._traceback = False
            return OURS
        if _OURS.match(text):
            self._traceback = bool(_TRACEBACK_START.match(text))
            return OURS
        if self._block == "=":
            if _BANNER_RULE.match(text):
                self._block = None
                return MPI
            if text.startswith("="):
                return MPI
            self._block = None  # a banner cut short: decide the line on its own
        elif self._block == "-":
            if _DASHED_RULE.match(text):
                self._block = None
            return MPI
        if _BANNER_RULE.match(text):
            self._block = "="
            return MPI
        if _DASHED_RULE.match(text):
            self._block = "-"
            return MPI
        return MPI if _MPI_LINES.match(text) else OURS


def classify(lines: list[str]) -> list[str]:
    """The kind (OURS or MPI) of every line of one stream (for the tests and for reading logs)."""
    sorter = LineSorter()
    kinds = [kind for line in lines for kind, _ in sorter.feed(line)]
    return kinds + [kind for kind, _ in sorter.close()]


_INTERLEAVED = re.compile(r"(?<=.)(?=evoseed: rank \d+: )")


def split_interleaved(line: str) -> list[str]:
    """``line`` cut before every ``evoseed: rank R: `` that does not start it: Hydra passes the ranks'
    output on in chunks, so two ranks' errors printed at once can share a line ("...stoppedevoseed: rank
    1: ..."); the first part gets a line break (the one it lacks comes later, as a blank line)."""
    parts = _INTERLEAVED.split(line)
    return [p if i == len(parts) - 1 else p + "\n" for i, p in enumerate(parts)]


# -- the facts in MPI's text -----------------------------------------------------------------------


@dataclass
class MpiReport:
    """What MPI's text says about the end of the job (None / empty: not said)."""

    banner_pid: int | None = None           # MPICH's banner: "PID P RUNNING AT H" (not always the dead rank)
    banner_host: str | None = None
    exit_string_signal: int | None = None   # MPICH: "EXIT STRING: Killed (signal 9)"
    wait_statuses: list[int] = field(default_factory=list)  # Hydra -print-all-exitcodes, rank order, raw
    dead_rank: int | None = None            # Open MPI: "process rank R with PID P on node H exited on signal N"
    dead_pid: int | None = None
    dead_host: str | None = None
    dead_signal: int | None = None
    aborts: list[tuple[int, int]] = field(default_factory=list)  # (rank, code) of MPI_Abort calls


_BANNER_PID = re.compile(r"^=\s+PID (\d+) RUNNING AT (\S+)")
_EXIT_STRING = re.compile(r"EXIT STRING: .*\(signal (\d+)\)")
_EXIT_CODES = re.compile(r"^\[mpiexec@[^\]]*\] Exit codes: (.*)$")
_OPEN_MPI_DEATH = re.compile(r"process rank (\d+) with PID (\d+) on node (\S+) exited on signal (\d+)")
_MPICH_ABORT = re.compile(r"^Abort\((\d+)\) on node \d+ \(rank (\d+) ")
_OPEN_MPI_ABORT = re.compile(r"MPI_ABORT was invoked on rank (\d+) in communicator \S+.*?Errorcode: (\d+)")


def parse_mpi_text(lines: list[str]) -> MpiReport:
    """The facts in the MPI lines of both streams (MPICH/Hydra and Open MPI wordings)."""
    report = MpiReport()
    for line in lines:
        text = line.strip()
        if (m := _BANNER_PID.match(text)) and report.banner_pid is None:
            report.banner_pid, report.banner_host = int(m[1]), m[2]
        elif (m := _EXIT_STRING.search(text)) and report.exit_string_signal is None:
            report.exit_string_signal = int(m[1])
        elif m := _EXIT_CODES.match(text):  # "[vm] 9,11,9" (one host: -w); ranks in order, host by host
            report.wait_statuses = [int(s) for s in re.findall(r"\d+", re.sub(r"\[[^\]]*\]", " ", m[1]))]
        elif m := _MPICH_ABORT.match(text):
            report.aborts.append((int(m[2]), int(m[1])))
    joined = " ".join(" ".join(lines).split())  # Open MPI wraps its notices at 80 columns
    if m := _OPEN_MPI_DEATH.search(joined):
        report.dead_rank, report.dead_pid, report.dead_host, report.dead_signal = int(m[1]), int(m[2]), m[3], int(m[4])
    report.aborts += [(int(m[1]), int(m[2])) for m in _OPEN_MPI_ABORT.finditer(joined)]
    return report


# -- the pipes -------------------------------------------------------------------------------------


#: MPI lines kept for the log and the facts (the first ones; the rest are dropped)
MAX_MPI_LINES = 10_000


class OutputForwarder:
    """Reads mpiexec's stdout and stderr (binary files) in two threads: our lines go to ``stdout`` / ``stderr``
    as they come (unchanged, flushed), MPI's are kept in :attr:`mpi_lines`. A rank's one-line error
    (``evoseed: rank R: error: ...``) is held in :attr:`held` for the launcher to print at the end,
    with the resume hint if it lacks one; :attr:`said` tells whether a rank printed any line of
    ours on stderr (an error, a stop), :attr:`traceback` whether a rank printed an unexpected error's."""

    def __init__(self, job_stdout, job_stderr, stdout, stderr):
        self.mpi_lines: list[str] = []
        self.held: list[str] = []
        self.said = False
        self.traceback = False
        self._closed: set = set()
        self._lock = threading.Lock()
        self._threads = [threading.Thread(target=self._pump, args=(pipe, out, is_stderr), daemon=True)
                         for pipe, out, is_stderr in ((job_stdout, stdout, False), (job_stderr, stderr, True))]
        for thread in self._threads:
            thread.start()

    def _pump(self, pipe, out, is_stderr: bool) -> None:
        sorter = LineSorter()
        for raw in iter(pipe.readline, b""):
            raw = raw.replace(b"\0", b"")  # Open MPI ends some notices with their C string's NUL
            for line in split_interleaved(raw.decode(errors="replace")) if raw else ():
                self._take(sorter.feed(line), out, is_stderr)
        self._take(sorter.close(), out, is_stderr)
        pipe.close()

    def _take(self, sorted_lines, out, is_stderr: bool) -> None:
        for kind, line in sorted_lines:
            if kind == MPI:
                with self._lock:
                    if len(self.mpi_lines) < MAX_MPI_LINES:
                        self.mpi_lines.append(line.rstrip("\r\n"))
                continue
            if is_stderr and line.startswith("evoseed: "):
                self.said = True
                self.traceback = self.traceback or bool(_TRACEBACK_START.match(line))
                if RANK_ERROR.match(line):
                    with self._lock:
                        self.held.append(line.rstrip("\r\n"))
                    continue
            if out not in self._closed:
                try:
                    out.write(line)
                    out.flush()
                except (OSError, ValueError):  # our own output closed (| head): go on reading, so the job runs on
                    self._closed.add(out)

    def join(self, timeout: float) -> None:
        """Wait until both pipes are closed (every process writing to them has ended), at most ``timeout`` s."""
        for thread in self._threads:
            thread.join(timeout)


def append_log(path, header: str, lines: list[str]) -> None:
    """Append MPI's text of one job to ``path`` (created then), under a header line; nothing if the
    folder does not exist."""
    if not lines or not os.path.isdir(os.path.dirname(path) or "."):
        return
    with open(path, "a") as f:
        f.write(f"{header}\n" + "".join(f"{line}\n" for line in lines))
