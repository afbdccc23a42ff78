"""The MPI layer's node counter: atomic, shared by the node, and never waiting on its owner."""

import subprocess
import sys
import textwrap

from evoseed.launch.workers import find_mpiexec

SCRIPT = textwrap.dedent("""
    import json, sys, time
    from evoseed.parallel.mpi import MPICommunicator

    comm = MPICommunicator()
    counter = comm.work_counter()
    comm.barrier()
    taken, latency = [], []
    if comm.rank == 0:
        start = time.perf_counter()
        while time.perf_counter() - start < 1.0:  # the window's owner computes, calling no MPI
            pass
        taken.append(counter.take())
    else:
        time.sleep(0.1)
        for _ in range(200):
            t = time.perf_counter()
            taken.append(counter.take())
            latency.append(time.perf_counter() - t)
    everything = comm.allgather_object(taken)
    lat = comm.allgather_object(latency)
    counter.close()
    if comm.rank == 0:
        print(json.dumps({"taken": everything, "latency": lat}))
""")


def test_counter_hands_out_each_value_once_without_its_owner_calling_mpi(tmp_path):
    script = tmp_path / "counter.py"
    script.write_text(SCRIPT)
    proc = subprocess.run([find_mpiexec(), "-n", "3", sys.executable, str(script)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    import json

    result = json.loads(proc.stdout.strip().splitlines()[-1])
    values = sorted(v for per_rank in result["taken"] for v in per_rank)
    assert values == list(range(401))  # 1 + 200 + 200 takes: each value exactly once
    # ranks 1 and 2 took theirs while rank 0 (the owner) computed for a second without calling MPI
    slowest = max(max(per_rank) for per_rank in result["latency"][1:])
    assert slowest < 0.5, slowest
    assert result["taken"][0] == [400]  # rank 0 came last: the others did not wait for it
