"""The cost of one compiled policy step (compiled.policy_step, no environment), in us a step.

    python tools/policy_step_time.py LABEL [--inputs 11] [--layers 50] [--outputs 3]

``--layers`` lists the hidden layers' sizes (``50``; ``130,30`` for two layers, if the tree has them). The
network is feed-forward, tanh hidden units and linear outputs with biases, normalize and clip on (Hopper-v5's
settings, configs/Hopper-v5.ini); a compiled loop runs 20,000 steps on fixed random observations, best of 7.
"""
import argparse
import time

import numpy as np
from numba import njit

from evoseed.policies import compiled, make_network


@njit(cache=True)
def _steps(spec, params, packed, obs_ti, views, norm, stats):
    total = 0.0
    for t in range(obs_ti.shape[0]):
        compiled.policy_step(spec, params, packed, obs_ti[t], views, norm, stats, False)
        total += views[4][0]
    return total


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("label")
    parser.add_argument("--inputs", type=int, default=11)
    parser.add_argument("--layers", default="50")
    parser.add_argument("--outputs", type=int, default=3)
    args = parser.parse_args()
    layers = tuple(int(v) for v in args.layers.split(","))
    options = dict(bias=True, afunction=2, out_type=3, clip=True, normalize=True)
    if len(layers) > 1:
        options["layers"] = layers
    net = make_network(0, args.inputs, sum(layers), args.outputs, **options)
    rng = np.random.default_rng(0)
    params = rng.normal(0.0, 0.3, net.nparams)
    spec = compiled.network_spec(net)
    views, packed = compiled.new_buffers(spec), compiled.packed_weights(spec)
    norm = compiled.normalization(net)
    stats = np.zeros(compiled.stats_size(spec))
    obs_ti = rng.normal(0.0, 2.0, (20000, args.inputs)).astype(np.float32)
    _steps(spec, params, packed, obs_ti[:10], views, norm, stats)
    best = 1e9
    for _ in range(7):
        t0 = time.perf_counter()
        _steps(spec, params, packed, obs_ti, views, norm, stats)
        best = min(best, (time.perf_counter() - t0) / obs_ti.shape[0])
    shape = "-".join(map(str, (args.inputs, *layers, args.outputs)))
    print(f"{args.label}: {shape} policy_step {1e6 * best:.3f} us a step")


if __name__ == "__main__":
    main()
