"""Environments: the double pole (evorobotpy's ErDpole and the classic variants)."""

from evoseed.envs.double_pole import DoublePole
from evoseed.envs.physics import CLASSIC, ERDPOLE, PoleConstants

__all__ = ["DoublePole", "PoleConstants", "ERDPOLE", "CLASSIC"]
