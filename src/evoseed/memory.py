"""The memory a training run needs, checked before anything is written.

A config can ask for more than any machine has (``sampleSize = 100000000000`` is 2 x 10^12 episodes a
generation; CMA-ES on 10^6 parameters a covariance matrix of 8 TB): refused in one line, naming the
key, the need and what the machine has, before the run folder is touched (issue 25).

The estimate counts what grows with the config, on each rank (every rank holds the whole state):

- ``ITEM_BYTES`` a generation's episode (an *item*: a candidate's episode, the centroid's, the test's):
  the chunk tables, the phase's returns, steps and messages; measured with ``evoseed train`` of
  configs/ErDpole.ini at sampleSize 2,000 / 100,000 / 400,000 (peak RSS 195 / 522 / 1,113 MB, 20
  items a pair: about 100 bytes an item);
- the candidate buffer, at most :data:`evoseed.evaluation.plan.CANDIDATE_BYTES`;
- the strategy's vectors (``VECTORS`` of the parameter count) and, for CMA-ES and xNES, their
  ``MATRICES`` parameter-by-parameter matrices, with a population strategy's lambda candidates;
- ``BASE_BYTES`` for Python, numpy and the compiled kernels.

It is an estimate within a factor of about two, there to refuse the impossible, not to plan a cluster.
"""

from __future__ import annotations

import math
import os

from evoseed.errors import ConfigError

BASE_BYTES = 200 * 2**20
ITEM_BYTES = 100
VECTORS = 12


def run_bytes(config, nparams: int) -> int:
    """Bytes one rank of a run of ``config`` (a network of ``nparams`` parameters) needs at most."""
    from evoseed.es.registry import candidates_per_generation, state_floats
    from evoseed.evaluation.plan import CANDIDATE_BYTES

    a, p = config.adapt, config.policy
    candidates = candidates_per_generation(a)
    items = (candidates + 1) * p.ntrials + p.nttrials
    buffer = min(CANDIDATE_BYTES, 8 * nparams * (candidates + 3))
    strategy = 8 * (VECTORS * nparams + state_floats(a, nparams))
    return BASE_BYTES + ITEM_BYTES * items + buffer + strategy


def available_bytes() -> int | None:
    """Memory this machine can give a new process now (Linux's MemAvailable), else its physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def ranks_on_this_machine(size: int) -> int:
    """How many of the job's ranks share this machine: the MPI launcher's local count, else all."""
    for name in ("MPI_LOCALNRANKS", "OMPI_COMM_WORLD_LOCAL_SIZE"):  # MPICH's Hydra, Open MPI
        value = os.environ.get(name, "")
        if value.isdigit() and int(value) > 0:
            return int(value)
    return size


def _size(n: float) -> str:
    """``181.9 TiB``: ``n`` bytes in the largest binary unit below it."""
    units = ("KiB", "MiB", "GiB", "TiB", "PiB")
    if n < 1024:
        return f"{n:.0f} bytes"
    k = min(int(math.log(n, 1024)), len(units))
    return f"{n / 1024 ** k:.1f} {units[k - 1]}"


def check_memory(config, nparams: int, size: int = 1) -> None:
    """Refuse a run whose ranks on this machine would need more memory than it has, in one line."""
    available = available_bytes()
    if available is None:
        return
    ranks = ranks_on_this_machine(size)
    need = run_bytes(config, nparams)
    if ranks * need <= available:
        return
    from evoseed.es.registry import STATE_MATRICES, candidates_per_generation

    a = config.adapt
    matrices = STATE_MATRICES.get(a.algo)
    cause = (f"{config.key('algo')} = {a.algo} keeps {matrices} matrices of {nparams} x {nparams} parameters"
             if matrices and 8 * matrices * nparams ** 2 > need / 2 else
             f"{config.key('sample_size')} = {a.sample_size}: {candidates_per_generation(a) + 1} "
             f"genotypes x {config.policy.ntrials} episodes a generation")
    each = f" on each of {ranks} ranks" if ranks > 1 else ""
    raise ConfigError(f"{config.path}: the run needs about {_size(need)} of memory{each} ({cause}); this machine "
                      f"has {_size(available)} available: reduce it (or, for more ranks, use more machines)")
