"""The one interface the training loop sees, whether it runs serially or over MPI.

As pycma's ``EvalParallel2`` keeps the process pool away from the optimiser, this keeps MPI away
from the algorithm: the loop asks for ``rank``/``size``, gathers float64 vectors, compares
checksums, and ends the job on failure. Only :mod:`evoseed.parallel.mpi` imports mpi4py.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Communicator(Protocol):
    rank: int
    size: int

    def allgather_sized(self, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every rank's float64 vector, concatenated in rank order, and their sizes (int64, (size,)): one
        Allgather of the sizes, one Allgatherv of the values."""

    def allgather_object(self, value):
        """Every rank's picklable value, in rank order (small things: messages, checksums)."""

    def allreduce_sum_int64(self, local: np.ndarray) -> np.ndarray:
        """Element-wise sum over ranks of an int64 vector (exact, so the order does not matter)."""

    def abort(self, message: str, code: int = 1) -> None:
        """Print ``message`` and end the whole job now, every rank, with exit status ``code``."""

    def barrier(self) -> None: ...

    def work_counter(self) -> "WorkCounter":
        """A counter shared by the ranks of this rank's node (collective: every rank calls it)."""

    def node_groups(self) -> list[list[int]]:
        """World ranks grouped by node (shared memory), nodes ordered by their lowest rank."""


class WorkCounter(Protocol):
    def take(self) -> int:
        """Atomically add 1 to the node's counter and return the value before (never waits for
        another rank to call MPI)."""

    def close(self) -> None:
        """Release it (collective: every rank of the node, at the same point of the run)."""


class LocalCounter:
    """The counter of a node with one rank: a plain integer."""

    def __init__(self):
        self.value = 0

    def take(self) -> int:
        self.value += 1
        return self.value - 1

    def close(self) -> None:
        pass


class SerialCommunicator:
    """One process, no MPI: the same interface, trivially."""

    rank = 0
    size = 1
    name = "serial"

    def allgather_sized(self, local):
        local = np.array(local, dtype=np.float64)
        return local, np.array([local.size], dtype=np.int64)

    def allgather_object(self, value):
        return [value]

    def allreduce_sum_int64(self, local):
        return np.array(local, dtype=np.int64)

    def abort(self, message, code=1):
        import sys

        print(message, file=sys.stderr, flush=True)
        raise SystemExit(code)

    def barrier(self):
        pass

    def work_counter(self):
        return LocalCounter()

    def node_groups(self):
        return [[0]]
