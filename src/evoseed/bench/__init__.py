"""``evoseed bench``: figures that docs/results.md quotes, measured, never asserted in tests. Only the
command line imports this package; it uses the training through its public steps.

:mod:`.rollout` (kernel steps per second), :mod:`.train` (whole trainings at several rank counts),
:mod:`.large` (wide policies, the noise modes), :mod:`.env` (the layers of a Gymnasium step),
:mod:`.dpnv` (the double pole without velocities, solved or not), :mod:`.scale` (a model of a
generation past this machine); :mod:`.bundled` names the files they default to.
"""

from __future__ import annotations

import json


def run_bench(what: str, as_json: bool = False, out=print, config: str | None = None, ranks=(1, 2, 4, 8),
              maxmsteps: float = 20.0, repeat: int = 1, kernels=("scalar", "lanes")) -> dict:
    """``evoseed bench WHAT`` for rollout, train, large and env: run it, print its table (and its JSON)."""
    from evoseed.bench import bundled, env, large, rollout, train

    if what == "large":
        result = large.bench_large(ranks=max(ranks) if ranks != (1, 2, 4, 8) else 2)
        large.print_large(result, out)
    elif what == "train":
        result = train.bench_train(config or str(bundled.erdpole_config()), ranks=ranks, maxmsteps=maxmsteps,
                                   repeat=repeat)
        train.print_train(result, out)
    elif what == "env":
        result = env.bench_env(config or str(bundled.hopper_v5_config()))
        env.print_env(result, out)
    elif what == "rollout":
        result = rollout.bench_rollout(kernels)
        rollout.print_rollout(result, kernels, out)
    else:  # argparse restricts the choices
        raise ValueError(what)
    if as_json:
        out(json.dumps(result))
    return result
