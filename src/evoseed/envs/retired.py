"""Gym ids that Gymnasium no longer has, run as their successors (evorobotpy's inis still name them).

``Pendulum-v0``: evorobotpy's and evorobotpy2's ``xpendulum/pendulum.ini`` name it; Gym 0.21 renamed
it ``Pendulum-v1`` (openai/gym #2423) and Gymnasium has only v1. Term by term, gym 0.17.3's
``gym/envs/classic_control/pendulum.py`` (v0) against Gymnasium 1.x's (v1):

==================  ============================================  ===============================
term                v0 (gym 0.17)                                 v1 (Gymnasium)
==================  ============================================  ===============================
constants           g 10, m 1, l 1, dt 0.05, max torque 2,        same
                    max speed 8
torque              clip(u, -2, 2)                                same
reward              -(angle_normalize(th)^2 + 0.1 thdot^2         same
                    + 0.001 u^2), of the state before the step
speed update        thdot + (-3g/(2l) sin(th + pi) + 3u/(ml^2))   thdot + (3g/(2l) sin(th)
                    dt                                            + 3u/(ml^2)) dt: the same to
                                                                  rounding
angle update        th + (speed *before* its clip to +-8) dt      th + (speed *after* the clip) dt
episode             200 steps (TimeLimit), never terminates       same
initial state       U(-pi, pi), U(-1, 1) from the env's           same distribution (Gymnasium's
                    RandomState                                   PCG64; evoseed keys its seeds
                                                                  anyway)
observation         [cos th, sin th, thdot], float64              same values, float32 (evorobotpy
                                                                  casts to float32 either way)
spaces              Box(-2, 2, (1,)), Box([-1,-1,-8], [1,1,8])    same
==================  ============================================  ===============================

So the task is the same but for the steps whose speed would exceed 8 rad/s: there v0 moves the angle
further. Measured (docs/results.md, section 3): evorobotpy's ten published genotypes score what their
runs recorded on their own test episodes to the 2 printed decimals, on the v0 step for all ten and on
Gymnasium's v1 for nine (the tenth, -168.28 for -168.03).
"""

from __future__ import annotations

from typing import NamedTuple


class Successor(NamedTuple):
    gymnasium_id: str
    notice: str


#: Retired Gym id -> the Gymnasium id run instead and the one line that says so (printed once by rank 0).
RETIRED_IDS = {
    "Pendulum-v0": Successor(
        "Pendulum-v1",
        "evoseed: Pendulum-v0 runs as Gymnasium's Pendulum-v1 (Gym renamed it in 0.21 and Gymnasium has no "
        "v0): the same pendulum, reward, 200 steps, initial states and observation, except that v1 moves the "
        "angle by the speed after its clip to +-8 rad/s and v0 by the speed before it, so they part only in "
        "steps that reach that speed"),
}
