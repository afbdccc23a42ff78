"""The classic double pole without velocities (DPNV) as the neuroevolution literature runs it.

The protocol of Gruau, Whitley and Pyeatt (1996), "A comparison between cellular encoding and direct
encoding for genetic neural networks", as Stanley and Miikkulainen (2002, "Evolving neural networks
through augmenting topologies", section 4.2) ran it in NEAT's ``experiments.cpp`` (physics by Gomez, after
Wieland 1991). Sources, and where evoseed departs from them, are in docs/dpnv.md.

| item | value |
| --- | --- |
| physics | :data:`evoseed.envs.physics.DPNV`: long pole 0.5 m / 0.1 kg, short pole 0.05 m / 0.01 kg (half-lengths), cart 1 kg, cart friction 0.0005, hinge friction 0.000002, g = -9.8, RK4 at 0.01 s, 2 sub-steps per network step |
| force | F = (a - 0.5) * 20 N, a = the network's logistic output in [0, 1] (as evoseed's networks give it: float32) |
| observation | x / 4.8, theta1 / 0.52, theta2 / 0.52 as float32 (no velocities; no constant 0.5 input: evoseed's networks have biases) |
| failure | abs(x) > 2.4 m, or abs(theta1) or abs(theta2) > 0.628329 rad |
| start | theta1 = 0.07 rad, the rest 0 (:data:`START_STATE`) |
| trial | up to 1,000 steps; *balanced* = steps that end inside the limits (the failing step is not one) |
| fitness | Gruau's: 0.1 t/1000 + 0.9 * 0.75 / J if t > 100, else 0.1 t/1000; t = balanced steps, J = sum over the last 100 balanced steps of abs(x) + abs(x_dot) + abs(theta1) + abs(theta1_dot), raw state after the step |
| long test | balances 100,000 steps from :data:`START_STATE` |
| generalisation | of the 625 starts of :func:`generalisation_starts`, the number balanced for 1,000 steps; solved at >= 200 |

This module holds the protocol's facts (start, grid, fitness, thresholds). The compiled trials are
:mod:`evoseed.rollouts.dpnv` (with the rollouts: the only modules that step the compiled networks); they
integrate with :func:`evoseed.envs.physics.step_state`, so DPNV is the shared physics with other constants,
not a copy. :mod:`evoseed.reference.dpnv` is a plain-Python implementation of the same protocol that
``tests/test_dpnv.py`` holds equal to the compiled one, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


#: The start of every fitness trial and of the long test (NEAT's ``CartPole::init``): theta1 = 0.07 rad.
START_STATE = np.array([0.0, 0.0, 0.07, 0.0, 0.0, 0.0])
#: Steps of a fitness trial and of a generalisation trial.
TRIAL_STEPS = 1000
#: Steps of the long test a solution must pass first.
LONG_TEST_STEPS = 100_000
#: Gruau's fitness looks at the last this many balanced steps.
JIGGLE_WINDOW = 100
#: A solution balances at least this many of the 625 generalisation starts.
GENERALISATION_PASS = 200
#: The fractions of each range at which the generalisation grid puts a state variable.
GENERALISATION_FRACTIONS = (0.05, 0.25, 0.5, 0.75, 0.95)
#: (width, half-width) of x (m), x_dot (m/s), theta1 (rad: +-3.6 degrees), theta1_dot (rad/s: +-8.6 degrees/s);
#: value = fraction * width - half-width, NEAT's (and ESP's) numbers.
GENERALISATION_RANGES = ((4.32, 2.16), (2.70, 1.35), (0.12566304, 0.06283152), (0.30019504, 0.15009752))


def generalisation_starts() -> np.ndarray:
    """The 625 start states (625, 6) of the generalisation test, x varying slowest, then x_dot, theta1,
    theta1_dot (NEAT's loop order); theta2 = theta2_dot = 0."""
    starts = np.zeros((len(GENERALISATION_FRACTIONS) ** 4, 6))
    row = 0
    for fx in GENERALISATION_FRACTIONS:
        for fxd in GENERALISATION_FRACTIONS:
            for ft in GENERALISATION_FRACTIONS:
                for ftd in GENERALISATION_FRACTIONS:
                    values = [f * width - half for f, (width, half) in zip((fx, fxd, ft, ftd), GENERALISATION_RANGES)]
                    starts[row, :4] = values
                    row += 1
    return starts


@njit(cache=True, error_model="numpy", inline="always")
def gruau_fitness(balanced, jiggle_ring):
    """Gruau et al. (1996)'s fitness of a trial that balanced ``balanced`` steps; ``jiggle_ring`` holds
    abs(x) + abs(x_dot) + abs(theta1) + abs(theta1_dot) of balanced step s at index (s - 1) % 100.

    The sum runs from the oldest of the last 100 to the newest (NEAT's order), and NEAT's brackets are kept.
    """
    f1 = 0.1 * (balanced / 1000.0)
    if balanced <= JIGGLE_WINDOW:
        return f1
    jiggle = 0.0
    for i in range(JIGGLE_WINDOW):
        jiggle += jiggle_ring[(balanced + i) % JIGGLE_WINDOW]
    return f1 + 0.9 * (0.75 / jiggle)


@dataclass(frozen=True)
class SolutionCheck:
    """What the literature's success test found for one network."""

    long_test_steps: int  # steps balanced from the start, out of LONG_TEST_STEPS
    generalisation: int  # starts of the 625 balanced for TRIAL_STEPS (-1: not run, the long test failed)

    @property
    def solved(self) -> bool:
        return self.long_test_steps == LONG_TEST_STEPS and self.generalisation >= GENERALISATION_PASS
