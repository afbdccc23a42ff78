"""The MPI communicator (mpi4py); the only module of evoseed that imports mpi4py."""

from __future__ import annotations

import sys
import time

import numpy as np


class MPICommunicator:
    """``MPI.COMM_WORLD`` behind :class:`evoseed.parallel.base.Communicator`."""

    name = "mpi"

    def __init__(self):
        from mpi4py import MPI

        self._MPI = MPI
        self.comm = MPI.COMM_WORLD
        self.rank = self.comm.Get_rank()
        self.size = self.comm.Get_size()

    def allgather_vectors(self, local, counts):
        local = np.ascontiguousarray(local, dtype=np.float64)
        counts = np.asarray(counts, dtype=np.int64)
        assert local.shape == (counts[self.rank],), (local.shape, counts, self.rank)
        displacements = np.concatenate([[0], np.cumsum(counts)[:-1]])
        out = np.empty(int(counts.sum()), dtype=np.float64)
        self.comm.Allgatherv(local, [out, counts.tolist(), displacements.tolist(), self._MPI.DOUBLE])
        return out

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
