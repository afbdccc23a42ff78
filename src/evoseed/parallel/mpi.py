"""The MPI communicator (mpi4py); the only module of evoseed that imports mpi4py."""

from __future__ import annotations

import os
import sys
import time

import numpy as np


class MPICommunicator:
    """``MPI.COMM_WORLD`` behind :class:`evoseed.parallel.base.Communicator`."""

    name = "mpi"

    def __init__(self):
        # Open MPI's osc/ucx prints an error for every window where UCX has no one-sided transport
        # (open-mpi/ompi#12517); the one window here is a shared-memory one, which osc/sm serves.
        os.environ.setdefault("OMPI_MCA_osc", "^ucx")
        from mpi4py import MPI

        self._MPI = MPI
        self.comm = MPI.COMM_WORLD
        self.rank = self.comm.Get_rank()
        self.size = self.comm.Get_size()
        self._node = None

    def _node_comm(self):
        """The ranks sharing this rank's memory. ``EVOSEED_RANKS_PER_NODE=k`` pretends that each
        block of k consecutive ranks is a node (tests of the multi-node layout on one machine)."""
        if self._node is None:
            fake = os.environ.get("EVOSEED_RANKS_PER_NODE")
            if fake:
                self._node = self.comm.Split(self.rank // int(fake), self.rank)
            else:
                self._node = self.comm.Split_type(self._MPI.COMM_TYPE_SHARED, self.rank)
        return self._node

    def node_groups(self):
        node = self._node_comm()
        lowest = node.allreduce(self.rank, op=self._MPI.MIN)
        colours = self.comm.allgather(lowest)
        return [[r for r, c in enumerate(colours) if c == first] for first in sorted(set(colours))]

    def work_counter(self):
        return _NodeCounter(self._MPI, self._node_comm())

    def allgather_sized(self, local):
        # numpy's C calls only: the Python between two collectives runs on every rank, cold after the kernel
        local = np.ascontiguousarray(local, dtype=np.float64)
        sizes = np.empty(self.size, dtype=np.int64)
        self.comm.Allgather([np.array([local.size], dtype=np.int64), self._MPI.INT64_T], [sizes, self._MPI.INT64_T])
        ends = np.add.accumulate(sizes)
        out = np.empty(int(ends[-1]), dtype=np.float64)
        self.comm.Allgatherv(local, [out, sizes, ends - sizes, self._MPI.DOUBLE])
        return out, sizes

    def allgather_object(self, value):
        return self.comm.allgather(value)

    def allreduce_sum_int64(self, local):
        local = np.ascontiguousarray(local, dtype=np.int64)
        out = np.empty_like(local)
        self.comm.Allreduce(local, out, op=self._MPI.SUM)
        return out

    def abort(self, message, code=1):
        print(message, file=sys.stderr, flush=True)
        sys.stdout.flush()
        # Give the launcher's output forwarding a moment to pass the message on before
        # MPI_Abort tears every process down (Hydra can otherwise drop it).
        time.sleep(0.5)
        self.comm.Abort(code)

    def barrier(self):
        self.comm.Barrier()


class _NodeCounter:
    """One int64 in a shared-memory window (``MPI_Win_allocate_shared``) of the node's ranks, on
    the node's first rank, taken with ``MPI_Fetch_and_op``.

    A shared window is served by the MPI library's shared-memory RMA path (MPICH's, Open MPI's
    osc/sm), so the caller's process does the atomic add itself and the owner need not call MPI:
    measured with MPICH, ~2 us while the owner computes (tests/test_parallel.py). An MPI without
    that path would make a take wait until the owner's next call into MPI (its own next take, at
    the latest its gather): slower, never stuck. The epoch stays open (Lock_all) for the run.
    """

    def __init__(self, MPI, node):
        self._MPI = MPI
        self.window = MPI.Win.Allocate_shared(8 if node.Get_rank() == 0 else 0, 8, comm=node)
        if node.Get_rank() == 0:
            np.frombuffer(self.window.tomemory(), dtype=np.int64)[0] = 0
        node.Barrier()
        self.window.Lock_all()
        self._one = np.ones(1, dtype=np.int64)
        self._before = np.zeros(1, dtype=np.int64)

    def take(self) -> int:
        self.window.Fetch_and_op(self._one, self._before, 0, 0, self._MPI.SUM)
        self.window.Flush(0)
        return int(self._before[0])

    def close(self) -> None:
        """End the epoch and free the window (collective over the node: every rank, together)."""
        if self.window is not None:
            self.window.Unlock_all()
            self.window.Free()
            self.window = None
