"""evorobotpy2's ``-v5`` locomotion rules, as our own code over pybullet 3.2.7's stock envs.

evorobotpy2 (snolfi/evorobotpy2, GPL-3) names its Bullet tasks ``HopperBulletEnv-v5``,
``Walker2DBulletEnv-v5``, ``HalfCheetahBulletEnv-v5``, ``AntBulletEnv-v5`` and ``HumanoidBulletEnv-v5``:
its ``pybullet/init.py`` registers them over its ``pybullet/gym_locomotion_envs2.py`` and
``pybullet/robot_locomotors2.py``, which its users copy into pybullet_envs. Those two files keep the
stock scene, robots, observation, actions and 1000-step limit; they change only the rewards, the
HalfCheetah's termination and the Humanoid's initial joint range (docs/locomotion_rewards.md section
5). Hopper, Walker2D and Ant reuse evorobotpy's -v0 rules (:mod:`evoseed.envs.bullet`: the same
terms, added in the same order); the two rules that differ are here.
"""

from __future__ import annotations

from evoseed.envs.bullet_variant import Variant

#: The five names evorobotpy2's experiment files use, and the stock id each runs over.
V5_IDS = {
    "HopperBulletEnv-v5": "HopperBulletEnv-v0",
    "Walker2DBulletEnv-v5": "Walker2DBulletEnv-v0",
    "HalfCheetahBulletEnv-v5": "HalfCheetahBulletEnv-v0",
    "AntBulletEnv-v5": "AntBulletEnv-v0",
    "HumanoidBulletEnv-v5": "HumanoidBulletEnv-v0",
}


class HalfCheetahV5(Variant):
    """progress - 0.1 jal; ends when the stock alive test fails: not (abs(pitch) < 1 and none of
    contacts 1, 2, 4, 5 (fshin, fthigh, bshin, bthigh) as they were *before* the step).

    gym_locomotion_envs2.py's ``HalfCheetahBulletEnv.step`` returns done = ``_alive < 0`` with the
    stock ``HalfCheetah.alive_bonus`` (robot_locomotors2.py, unchanged from stock): despite its
    constructor's print ("terminate also when z < 0.3") there is no height test, and a non-finite
    state does not end the episode (the stock ``done`` is computed, then not returned)."""

    def before(self, robot) -> bool:
        c = robot.feet_contact
        return bool(c[1] or c[2] or c[4] or c[5])

    def after(self, robot, obs, action, progress, stock_terminated, pre):
        reward = progress + float(-0.1 * int(robot.joints_at_limit))
        alive = abs(robot.body_rpy[1]) < 1.0 and not pre
        return reward, not alive


class HumanoidV5(Variant):
    """progress + 1 - 10 excess - 0.1 jal - 0.1 angle^2, added left to right; stock termination
    (z <= 0.78, or a non-finite state); joints start at U(-0.03, 0.03).

    excess (gym_locomotion_envs2.py's ``jexcess``): the sum, over the 17 joints in order, of
    abs(p) - 1 for each normalised joint position p of the observation (``obs[8 + 2i]``, float32,
    clipped to +-5) with abs(p) > 1. angle: ``walk_target_theta - yaw``, not wrapped
    (robot_locomotors2.py's ``angle_to_target``). Unlike evorobotpy's -v0 there is no feet term and no
    clipping of the first 200 steps' progress (both commented out). Computed in float64, as numpy 1
    did for evorobotpy2's expression (numpy 2 rounds its partial sum to float32 on the steps with an
    excess; docs/locomotion_rewards.md section 5.5)."""

    init_range = 0.03
    JOINTS = 17

    def after(self, robot, obs, action, progress, stock_terminated, pre):
        excess = 0.0
        for i in range(self.JOINTS):
            position = abs(float(obs[8 + 2 * i]))
            if position > 1.0:
                excess += position - 1.0
        angle = float(robot.walk_target_theta) - robot.body_rpy[2]
        reward = (((progress + 1.0) + excess * -10.0) + float(-0.1 * int(robot.joints_at_limit))) \
            + (angle * angle) * -0.1
        return reward, stock_terminated
