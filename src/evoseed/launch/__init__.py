"""``evoseed train -w N``: the launcher. :mod:`.workers` starts N MPI processes on this machine and
passes signals on to them, :mod:`.job_output` sorts what mpiexec prints (evoseed's lines to the user,
the rest to ``evoseed-mpi.log``), :mod:`.job_report` says which rank died and what was kept.
"""
