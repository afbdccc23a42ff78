"""A stated network model for the collectives of one generation (docs/scaling.md section 3).

Point to point, a message of m bytes costs ``alpha + m * beta`` (Hockney 1994, "The communication
challenge for MPP: Intel Paragon and Meiko CS-2", Parallel Computing 20(3)); a *link* is such an
(alpha, beta) pair. Two links matter: the shared memory within a node and the interconnect between
nodes.

Figures (one-way MPI latency for small messages, MPI-level bandwidth):

- InfiniBand HDR (200 Gb/s, NVIDIA/Mellanox ConnectX-6): the adapter's line rate is 200 Gb/s = 25 GB/s
  and its product brief states sub-0.6 us port-to-port latency; through MPI the OSU micro-benchmarks
  (``osu_latency``, ``osu_bw``) published for MVAPICH2 on HDR report about 1.1 us and 24 GB/s
  (mvapich.cse.ohio-state.edu/performance/pt_to_pt). We take 1.1 us and 24 GB/s.
- Shared memory within a node: the same benchmarks between two cores of one socket report about
  0.3 us and, for messages of tens of kB as here, about 10 GB/s. We take 0.3 us and 10 GB/s.

Collective algorithms (Thakur, Rabenseifner and Gropp 2005, "Optimization of collective
communication operations in MPICH", Int. J. High Performance Computing Applications 19(1) 49-66):
an Allgather of n bytes in total over p processes by recursive doubling (p a power of two) or
Bruck's algorithm (any p), the ones MPICH uses for the short messages of a generation, costs
``ceil(lg p) * alpha + (p - 1) / p * n * beta``. Over nodes of C ranks we model the two-level
scheme of today's MPI libraries (Open MPI's HAN, MVAPICH2's node-leader collectives): an Allgather
within each node over shared memory, one among the node leaders over the interconnect (each leader
sends its node's block), then the other nodes' blocks copied to the node's ranks over shared
memory. An Allreduce of n bytes (reduce noise mode only) by Rabenseifner's algorithm costs
``2 ceil(lg p) alpha + 2 (p - 1) / p n beta`` (+ the additions, left out), in the same two levels.

Each collective also pays ``call_s`` once (mpi4py and the MPI library's own software overhead),
and each take of a chunk ``take_s`` (an MPI_Fetch_and_op on one int64 of a shared-memory window,
an atomic add on one cache line that the node's ranks contend for). Both are stated assumptions.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Link:
    """Hockney's point-to-point cost ``latency_s + bytes / bandwidth_Bps``."""

    latency_s: float
    bandwidth_Bps: float

    def message(self, nbytes: float) -> float:
        return self.latency_s + nbytes / self.bandwidth_Bps


#: InfiniBand HDR through MPI (OSU micro-benchmarks' published MVAPICH2 figures; see the module docstring)
INFINIBAND_HDR = Link(latency_s=1.1e-6, bandwidth_Bps=24e9)
#: MPI over shared memory between two cores of a node (same source)
SHARED_MEMORY = Link(latency_s=0.3e-6, bandwidth_Bps=10e9)


def _lg(p: int) -> int:
    return math.ceil(math.log2(p)) if p > 1 else 0


def flat_allgather(p: int, total_bytes: float, link: Link) -> float:
    """Recursive doubling / Bruck (Thakur et al. 2005, section 4.1): ceil(lg p) alpha + (p-1)/p n beta."""
    if p <= 1:
        return 0.0
    return _lg(p) * link.latency_s + (p - 1) / p * total_bytes / link.bandwidth_Bps


def flat_allreduce(p: int, nbytes: float, link: Link) -> float:
    """Rabenseifner's reduce-scatter + allgather (Thakur et al. 2005, section 4.4), additions left out:
    2 ceil(lg p) alpha + 2 (p-1)/p n beta."""
    if p <= 1:
        return 0.0
    return 2 * _lg(p) * link.latency_s + 2 * (p - 1) / p * nbytes / link.bandwidth_Bps


@dataclass(frozen=True)
class Network:
    """Nodes of ``cores_per_node`` ranks; shared memory within a node, ``inter`` between nodes."""

    cores_per_node: int = 64
    intra: Link = SHARED_MEMORY
    inter: Link = INFINIBAND_HDR
    call_s: float = 5e-6  # software overhead of one collective call through mpi4py (assumed)
    take_s: float = 1e-6  # one take from the node's shared counter (assumed)

    def layout(self, ranks: int) -> tuple[int, int]:
        """(ranks per node, nodes) of ``ranks`` ranks packed into full nodes."""
        per_node = min(ranks, self.cores_per_node)
        return per_node, -(-ranks // self.cores_per_node)

    def allgatherv(self, ranks: int, bytes_per_rank: float) -> float:
        """Seconds of one Allgatherv of ``bytes_per_rank`` from each of ``ranks`` ranks (two levels)."""
        if ranks <= 1:
            return 0.0
        per_node, nodes = self.layout(ranks)
        t = flat_allgather(per_node, per_node * bytes_per_rank, self.intra)
        if nodes > 1:
            node_bytes = per_node * bytes_per_rank
            t += flat_allgather(nodes, nodes * node_bytes, self.inter)
            # the other nodes' blocks, from the leader to its node's ranks through shared memory
            t += _lg(per_node) * self.intra.latency_s + (nodes - 1) * node_bytes / self.intra.bandwidth_Bps
        return t + self.call_s

    def allreduce(self, ranks: int, nbytes: float) -> float:
        """Seconds of one Allreduce of ``nbytes`` (reduce within nodes, across leaders, broadcast back)."""
        if ranks <= 1:
            return 0.0
        per_node, nodes = self.layout(ranks)
        t = flat_allreduce(per_node, nbytes, self.intra)
        if nodes > 1:
            t += flat_allreduce(nodes, nbytes, self.inter)
        return t + self.call_s

    def describe(self) -> dict:
        return asdict(self)
