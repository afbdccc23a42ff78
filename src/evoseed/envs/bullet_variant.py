"""The interface of a PyBullet reward rule (evorobotpy's -v0 rules in :mod:`evoseed.envs.bullet`,
evorobotpy2's -v5 ones in :mod:`evoseed.envs.bullet_v5`): what :class:`evoseed.envs.bullet.BulletEnv`
calls around each stock step."""

from __future__ import annotations


class Variant:
    """A reward (and termination) rule over the stock step. ``before`` reads what the rule needs
    from the robot before the step; ``after`` returns (reward, terminated)."""

    #: narrowed initial joint range (None: the stock U(-0.1, 0.1))
    init_range: float | None = None

    def reset(self) -> None:
        pass

    def before(self, robot):
        return None

    def after(self, robot, obs, action, progress: float, stock_terminated: bool, pre):
        raise NotImplementedError
