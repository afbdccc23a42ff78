"""One run per folder and seed at a time: an OS file lock held for the run's whole life.

``evoseed train`` (rank 0) takes an exclusive ``flock`` on ``.evoseed-lockS<seed>`` in the run folder
for each seed it will run, before it writes anything there, and holds it until the process ends. The
operating system releases a lock when its process dies, however it dies, so a killed run never leaves
a stale lock; the lock file itself stays (a hidden file of a few bytes: removing it while another
process waits on it would let two runs hold "the" lock on two different files).

Who holds a lock is written into its file (``pid host``), so that a refused run can name it.

On a local disk ``flock`` is exact. On NFS, Linux's client turns ``flock`` into an NFS byte-range lock
(NLM for NFSv3, part of the protocol in NFSv4), which excludes runs on other machines too as long as
the server's lock service runs; a file system that refuses locks makes the run go on unlocked, with a
one-line warning saying so (docs/reliability.md).
"""

from __future__ import annotations

import errno
import os
import socket
import sys
import time
from pathlib import Path

from evoseed.errors import EvoseedError

LOCK_NAME = ".evoseed-lockS{s}"


class FolderInUse(EvoseedError):
    """Another evoseed run holds the lock of this folder and seed."""


def _holder(path: Path) -> str:
    """``pid P on host H`` as the lock's holder wrote it (it writes just after it locks: a moment's
    wait for it), or a plain description if it has not."""
    for _ in range(20):
        try:
            words = path.read_text().split()
        except OSError:
            words = []
        if len(words) >= 2 and words[0].isdigit():
            return f"pid {words[0]} on host {words[1]}"
        time.sleep(0.01)
    return "another process (it has not written its pid)"


class RunLock:
    """Exclusive locks on a run folder's seeds, held until :meth:`release` or the process's end."""

    def __init__(self, folder: str | os.PathLike, seeds: range):
        self.folder = Path(folder)
        self.seeds = seeds
        self._files: list[int] = []

    def acquire(self) -> RunLock:
        """Take every seed's lock, or none: a :class:`FolderInUse` names the run that holds one."""
        import fcntl

        try:
            for seed in self.seeds:
                path = self.folder / LOCK_NAME.format(s=seed)
                try:
                    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
                except OSError as err:
                    raise EvoseedError(f"{path}: cannot create the run's lock file ({err.strerror or err})") from None
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError as err:
                    os.close(fd)
                    if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                        raise FolderInUse(
                            f"-d {self.folder}: seed {seed} is being run there now by evoseed ({_holder(path)}); "
                            f"wait for it to end, or use another folder with -d") from None
                    print(f"evoseed: warning: {path}: the file system refuses locks ({err.strerror or err}); "
                          f"nothing stops a second run of seed {seed} into this folder", file=sys.stderr, flush=True)
                    continue
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
                self._files.append(fd)
        except BaseException:
            self.release()
            raise
        return self

    def release(self) -> None:
        for fd in self._files:
            os.close(fd)  # closing the last descriptor releases the flock
        self._files = []
