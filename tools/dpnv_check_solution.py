"""Run a DPNV solution through both implementations of the protocol, in full, and compare.

    PYTHONPATH=src python tools/dpnv_check_solution.py [GENOTYPE.npy]   (default tests/data/dpnv_solution.npy)

The compiled kernel (evoseed.rollouts.dpnv) and the plain-Python reference (evoseed.reference.dpnv) each run
the 100,000-step test and all 625 generalisation trials; the script prints both step counts and both
scores and exits 1 if any trial differs. tests/test_dpnv.py runs the long test and a sample of 25 starts;
this is the whole check (about half a minute in Python), quoted in docs/dpnv.md.
"""

import sys
import time
from pathlib import Path

import numpy as np

from evoseed.bench.dpnv import make_network
from evoseed.reference import dpnv as reference
from evoseed.envs.dpnv import LONG_TEST_STEPS, START_STATE, TRIAL_STEPS
from evoseed.rollouts.dpnv import DPNV


def main(path: str) -> int:
    genotype = np.load(path)
    network = make_network()
    task = DPNV(network)
    kernel_long, kernel_steps = task.long_test(genotype), task.generalisation_balanced(genotype)
    start = time.perf_counter()
    reference_long = reference.trial(network, genotype, START_STATE, LONG_TEST_STEPS)[0]
    reference_steps = np.array(reference.generalisation_balanced(network, genotype))
    seconds = time.perf_counter() - start
    print(f"long test: kernel {kernel_long}, reference {reference_long} steps of {LONG_TEST_STEPS}")
    print(f"generalisation: kernel {int(np.sum(kernel_steps == TRIAL_STEPS))}, reference "
          f"{int(np.sum(reference_steps == TRIAL_STEPS))} of 625; trials with different step counts: "
          f"{int(np.sum(kernel_steps != reference_steps))}; reference took {seconds:.1f} s")
    return 0 if kernel_long == reference_long and np.array_equal(kernel_steps, reference_steps) else 1


if __name__ == "__main__":
    default = Path(__file__).resolve().parent.parent / "tests" / "data" / "dpnv_solution.npy"
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else str(default)))
