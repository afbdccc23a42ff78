"""Where a lane-step's time goes: the network update and the RK4 step of the lane kernel timed apart.

    taskset -c 0 python tools/lane_profile.py

Times ``policy_step_lanes`` (LSTM 3-10-1, evorobotpy's ten published genotypes spread over 64 lanes, fixed
observations of the size the double pole gives) and the lanes' two RK4 sub-steps on their own, in CPU time,
and prints nanoseconds per lane-step of each (docs/lanes.md section 4). A development tool, not a benchmark
of record: ``evoseed bench rollout`` times whole episodes.
"""

import time

import numpy as np
from numba import njit

import evoseed  # noqa: F401  (numba's settings: cache folder, vector width)
from evoseed.bench.rollout import reference_genotypes
from evoseed.policies.compiled import normalization
from evoseed.policies.lanes import NetLanes, new_lane_buffers, policy_step_lanes
from evoseed.policies.networks import LSTM
from evoseed.rollouts.lanes import DoublePoleLanes, advance_lanes

LANES, STEPS = 64, 20_000


@njit(error_model="numpy")
def _network_steps(spec, weights, observations, norm, state, z, acc, lanes, n):
    for _ in range(n):
        policy_step_lanes(spec, norm, NetLanes(weights, observations, state, z, acc), lanes, 3, 10, 1)


@njit(error_model="numpy")
def _physics_steps(constants, force, positions, lanes, n):
    for _ in range(n):
        advance_lanes(constants, force, positions, lanes)
        for l in range(lanes):  # keep the state near the track's centre
            for i in range(6):
                positions[i, l] *= 0.5


def main() -> None:
    network = LSTM(3, 10, 1)
    kernel = DoublePoleLanes(network, lanes=LANES)
    genotypes = reference_genotypes()
    weights = np.ascontiguousarray(np.resize(genotypes, (LANES, genotypes.shape[1])).T)
    rng = np.random.default_rng(1)
    observations = (rng.normal(size=(3, LANES)) * 0.1).astype(np.float32)
    state, z, acc = new_lane_buffers(kernel.spec, LANES)
    positions, force = rng.normal(size=(6, LANES)) * 0.05, rng.normal(size=LANES)
    norm = normalization(network)
    _network_steps(kernel.spec, weights, observations, norm, state, z, acc, LANES, 10)
    _physics_steps(kernel.constants, force, positions, LANES, 10)
    for _ in range(3):
        start = time.process_time()
        _network_steps(kernel.spec, weights, observations, norm, state, z, acc, LANES, STEPS)
        net = (time.process_time() - start) / (STEPS * LANES)
        start = time.process_time()
        _physics_steps(kernel.constants, force, positions, LANES, STEPS)
        phys = (time.process_time() - start) / (STEPS * LANES)
        print(f"network {net * 1e9:.1f} ns, physics {phys * 1e9:.1f} ns a lane-step "
              f"(together {1e-6 / (net + phys):.2f} M lane-steps/s)")


if __name__ == "__main__":
    main()
