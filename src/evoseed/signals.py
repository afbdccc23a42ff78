"""Stop requests: SIGINT, SIGTERM and SIGUSR1 become a flag the training loop reads between generations.

A signal never interrupts a step: every rank finishes its generation, the ranks agree on the stop,
and the files and checkpoint of that generation are written. Any number of signals means the same
one stop, so a second Ctrl-C cannot lose the run.

``evoseed train -w N`` forwards every stop signal it gets to ``mpiexec`` as :data:`FORWARDED`
(SIGUSR1): MPICH's Hydra and Open MPI's mpirun both pass SIGUSR1 on to every rank silently, whereas
they take a second SIGINT or SIGTERM as "abort now" and print their own messages.
"""

from __future__ import annotations

import os
import signal

#: What ``-w``'s launcher sends mpiexec for any stop signal it receives.
FORWARDED = signal.SIGUSR1
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, FORWARDED)

_received: list[int] = []  # stop signals this process got before a StopRequest took over


def _record(signum, _frame) -> None:
    _received.append(signum)


def catch_early() -> None:
    """Record stop signals from the first moment of ``evoseed train`` (before numba and MPI load),
    so that a stop sent during start-up is honoured, not fatal (SIGUSR1's default action kills)."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, _record)


def ignore_stops() -> None:
    """From now on stop signals do nothing (the process has finished its work and is exiting)."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


def received_early() -> int | None:
    """The first stop signal recorded by :func:`catch_early`, if any."""
    return _received[0] if _received else None


class StopRequest:
    """While active, stop signals set :attr:`signum` (the first one wins) and nothing else.

    The run keeps :attr:`after` up to date (:meth:`read`): the generation that a stop asked now ends
    after. The ranks agree on a stop at the end of a phase, each with the flag as its work ended, so a
    stop asked during generation g ends the run after g, unless it comes after g's last phase has read
    the flag (then after g + 1). With ``announce`` (rank 0), the first signal is acknowledged at once,
    on stderr: ``evoseed: stopping after generation G; Ctrl-C again changes nothing``.
    """

    def __init__(self, announce: bool = False):
        self.signum: int | None = received_early()
        self.after: int | None = None  # None: the run's next generation, not yet known
        self.announce = announce
        self._signals = 1 if self.signum is not None else 0
        self._previous = {}

    def _handle(self, signum, _frame):
        self._signals += 1
        if self.signum is None:
            self.signum = signum
        if self._signals <= 2:
            self._acknowledge()

    def _acknowledge(self) -> None:
        if not self.announce:
            return
        when = "the next generation" if self.after is None else f"generation {self.after}"
        line = (f"evoseed: stopping after {when}; Ctrl-C again changes nothing\n" if self._signals == 1 else
                f"evoseed: already stopping after {when}\n")
        try:
            os.write(2, line.encode())  # not print: the handler may interrupt a write to sys.stderr
        except OSError:
            pass

    def read(self, then: int) -> bool:
        """Whether a stop was asked, for a phase's report; if not, a stop asked from now on ends the run
        after generation ``then`` (the phase was the last of its generation: the one after it)."""
        if self.signum is None:
            self.after = then
        return self.signum is not None

    def __enter__(self):
        for sig in STOP_SIGNALS:
            try:
                self._previous[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread: leave signals alone
                pass
        if self.signum is not None:  # received while starting: acknowledged now
            self._acknowledge()
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        return False

    @property
    def pending(self) -> bool:
        return self.signum is not None
