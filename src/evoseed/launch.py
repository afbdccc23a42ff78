"""``evoseed train -w N``: start N MPI processes on this machine, and pass signals on to them.

Kept apart from :mod:`evoseed.train` so that the launching process imports neither numba nor MPI
(it starts in 0.1 s; the ranks do the work).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from evoseed.errors import EvoseedError


#: ``-w`` starts processes on this machine only: at most this many per core (oversubscribed).
MAX_WORKERS_PER_CORE = 8


def check_worker_count(workers: int) -> None:
    """Refuse a ``-w`` the local launch cannot honour: beyond a Slurm allocation, or far beyond the cores."""
    slurm_tasks = os.environ.get("SLURM_NTASKS")
    if slurm_tasks and slurm_tasks.isdigit() and workers > int(slurm_tasks):
        raise EvoseedError(f"-w {workers}: the Slurm allocation has {slurm_tasks} tasks; ask for more "
                           f"(sbatch -n {workers}) or use -w {slurm_tasks}")
    cores = os.cpu_count() or 1
    if workers > MAX_WORKERS_PER_CORE * cores:
        raise EvoseedError(f"-w {workers}: this machine has {cores} cores and -w starts processes here only "
                           f"(at most {MAX_WORKERS_PER_CORE * cores}); for more, launch on many machines with "
                           f"mpiexec -f HOSTFILE -n {workers} evoseed train ... or srun")


def find_mpiexec() -> str:
    """The ``mpiexec`` installed next to this Python (PyPI's mpich wheel), else the one on PATH."""
    here = Path(sys.executable).parent / "mpiexec"
    if here.exists():
        return str(here)
    found = shutil.which("mpiexec")
    if found is None:
        raise EvoseedError("-w: no mpiexec found; install MPI with 'pip install mpich' (or your cluster's MPI)")
    return found


def workers_before(outdir: str) -> int | None:
    """The worker count the run in ``outdir`` last ran on (its manifest), at most this machine's
    cores, so that a plain ``--resume`` continues at the same speed (the run is the same on any
    count); None if unknown (train then reports what is wrong with the folder)."""
    from evoseed.io.checkpoint import read_manifest

    try:
        workers = read_manifest(Path(outdir)).get("workers")
    except EvoseedError:
        return None
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        return None
    return min(workers, os.cpu_count() or 1)


def launch_workers(args, argv: list[str]) -> int:
    """Re-run this same command under ``mpiexec -n N`` (checked here first, once).

    SIGINT/SIGTERM sent to this process are passed on to the launcher, which passes them to every
    rank; the ranks then stop together after the current generation and write a checkpoint.
    mpiexec runs in a process group of its own, so that a signal sent to this command's group
    (Ctrl-C in a terminal, ``kill -- -PGID``, a job manager) reaches it once, through us: Hydra
    takes a second SIGINT as "abort now". It gets no stdin (it would stop in a background group)
    and, on Linux, SIGTERM should this process die without passing anything on.
    """
    import signal
    import subprocess

    from evoseed.config import load_config, override_budget
    from evoseed.io.files import ensure_output_dir

    check_worker_count(args.workers)
    if args.resume is None:  # the config here (cheap: no numba); the ranks check the task, in one line
        override_budget(load_config(args.config), args.maxmsteps)
        ensure_output_dir(args.outdir)
    child_argv = []
    skip = False
    for a in argv:
        if skip:
            skip = False
            continue
        if a in ("-w", "--workers"):
            skip = True
            continue
        if a.startswith("--workers=") or (a.startswith("-w") and a[2:].isdigit()):
            continue
        child_argv.append(a)
    command = [find_mpiexec(), "-n", str(args.workers), sys.executable, "-m", "evoseed", *child_argv]
    child = subprocess.Popen(command, stdin=subprocess.DEVNULL, process_group=0, preexec_fn=_terminate_with_parent)

    def forward(signum, _frame):
        child.send_signal(signum)

    previous = {sig: signal.signal(sig, forward) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return child.wait()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _terminate_with_parent() -> None:
    """In the child, before exec: ask Linux for SIGTERM when the parent dies (prctl
    PR_SET_PDEATHSIG); elsewhere, nothing."""
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
