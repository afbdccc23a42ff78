"""Serial and MPI runs behind one interface (:class:`~evoseed.parallel.base.Communicator`)."""

from __future__ import annotations

import os

from evoseed.parallel.base import Communicator, SerialCommunicator

# Variables an MPI launcher (MPICH/Hydra, Open MPI, Intel MPI, Slurm's srun with PMI/PMIx) sets.
_LAUNCHER_VARIABLES = ("PMI_SIZE", "PMI_RANK", "PMIX_RANK", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS",
                       "HYDI_CONTROL_FD", "SLURM_STEP_NUM_TASKS")


def launched_by_mpi() -> bool:
    return any(v in os.environ for v in _LAUNCHER_VARIABLES)


def get_communicator() -> Communicator:
    """MPI's COMM_WORLD when started by an MPI launcher with more than one process, else serial."""
    if not launched_by_mpi():
        return SerialCommunicator()
    from evoseed.parallel.mpi import MPICommunicator

    comm = MPICommunicator()
    if comm.size == 1:
        return SerialCommunicator()
    return comm


__all__ = ["Communicator", "SerialCommunicator", "get_communicator", "launched_by_mpi"]
