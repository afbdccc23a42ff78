"""evorobotpy's published pendulum runs, scored again on their own test episodes, on Pendulum-v1 and on v0's step.

    PYTHONPATH=src python tools/pendulum_v0_check.py EVOROBOTPY/xpendulum [--fresh N]

EVOROBOTPY/xpendulum is the folder of a clone of snolfi/evorobotpy (its bestgS1..10.npy and S1..10.fit;
evoseed does not bundle them). evorobotpy's bin/salimans.py tests each generation's best candidate on
``nttrials`` = 5 episodes after ``env.seed(seed + 100000)``; the S<seed>.fit's ``bestgfit`` is the score of
the genotype saved as bestgS<seed>.npy on those 5 episodes. Gym 0.17's Pendulum-v0 made them: its
``seeding.np_random`` (the seed's decimal text hashed with SHA-512, the first 8 bytes as two little-endian
uint32 words seeding a RandomState), then each reset draws uniform(-[pi, 1], [pi, 1]).

The script rebuilds those initial states, runs each genotype from them through evoseed's network and
rollout with Gymnasium's Pendulum-v1 step (what ``environment = Pendulum-v0`` runs) and with v0's step
(the angle advanced by the speed before its clip; src/evoseed/envs/retired.py), and prints both beside
the recorded score. With ``--fresh N`` it also runs each genotype on N fresh episodes (evoseed's keyed
test seeds of run seed 1) with both steps and prints the two means and the steps that reached the speed
limit. Quoted in docs/results.md, section 3.
"""

import hashlib
import struct
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.pendulum import PendulumEnv, angle_normalize

from evoseed.config import load_config
from evoseed.keys import TEST
from evoseed.published import published_root
from evoseed.rollouts.gym import GymRollout
from evoseed.task import Task

TEST_SEED_OFFSET, TEST_EPISODES = 100000, 5


def gym017_generator(seed: int) -> np.random.RandomState:
    """Gym 0.17's ``seeding.np_random(seed)`` for a non-negative int seed below 2**64."""
    words = struct.unpack("<2I", hashlib.sha512(str(seed).encode()).digest()[:8])
    big = words[0] + (words[1] << 32)
    key = []
    while big > 0:
        big, low = divmod(big, 2**32)
        key.append(low)
    rng = np.random.RandomState()
    rng.seed(key or [0])
    return rng


class Pendulum(PendulumEnv):
    """Gymnasium's Pendulum-v1; with ``v0_step`` the step of gym 0.17's v0, counting the steps whose
    speed reached the limit in ``saturated``."""

    v0_step = False
    saturated = 0

    def step(self, u):
        if not self.v0_step:
            return super().step(u)
        th, thdot = self.state
        u = np.clip(u, -self.max_torque, self.max_torque)[0]
        costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * u**2
        speed = thdot + (-3 * self.g / (2 * self.l) * np.sin(th + np.pi) + 3.0 / (self.m * self.l**2) * u) * self.dt
        angle = th + speed * self.dt  # v0: the speed before its clip
        Pendulum.saturated += int(abs(speed) > self.max_speed)
        self.state = np.array([angle, np.clip(speed, -self.max_speed, self.max_speed)])
        return self._get_obs(), -costs, False, False, {}


class FromTable(Pendulum):
    """``reset(seed=i)`` starts from ``STATES[i]``."""

    STATES: dict[int, np.ndarray] = {}

    def reset(self, *, seed=None, options=None):
        self.state = self.STATES[seed].copy()
        self.last_u = None
        return self._get_obs(), {}


def mean_returns(task, cls, genotype, seeds) -> list[float]:
    """The mean return of ``genotype`` from ``seeds`` with v1's step, then with v0's."""
    means = []
    for v0_step in (False, True):
        env = gym.wrappers.TimeLimit(cls(), 200)
        env.unwrapped.v0_step = v0_step
        means.append(GymRollout(env, task.network, task.actions, task.max_steps).episodes(genotype, seeds)[0].mean())
    return means


def main(folder: Path, fresh: int) -> None:
    task = Task(load_config(published_root() / "xpendulum" / "pendulum.ini"))
    for seed in range(1, 11):
        rng = gym017_generator(seed + TEST_SEED_OFFSET)
        keys = np.arange(TEST_EPISODES, dtype=np.uint32) + 100 * seed
        for key in keys:
            FromTable.STATES[int(key)] = rng.uniform(low=-np.array([np.pi, 1.0]), high=np.array([np.pi, 1.0]))
        genotype = np.load(folder / f"bestgS{seed}.npy")
        recorded = float((folder / f"S{seed}.fit").read_text().split()[9])
        v1, v0 = mean_returns(task, FromTable, genotype, keys)
        line = f"seed {seed:2d}: recorded bestgfit {recorded:8.2f}   Pendulum-v1 {v1:9.4f}   v0 step {v0:9.4f}"
        if fresh:
            Pendulum.saturated = 0
            v1, v0 = mean_returns(task, Pendulum, genotype, task.episode_conditions(1, TEST, episodes=fresh))
            line += f"   | {fresh} fresh: v1 {v1:8.2f}  v0 {v0:8.2f}  steps at the limit {Pendulum.saturated}"
        print(line)


if __name__ == "__main__":
    if len(sys.argv) not in (2, 4) or (len(sys.argv) == 4 and sys.argv[2] != "--fresh"):
        sys.exit(__doc__)
    main(Path(sys.argv[1]), int(sys.argv[3]) if len(sys.argv) == 4 else 0)
