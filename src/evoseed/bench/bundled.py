"""Files the commands default to, bundled as package data (so an installed evoseed, with no clone
around it, finds them too): ``data/evorobotpy/ErDpole.ini`` (evorobotpy's double pole) and
``data/bench/`` (``Hopper-v5.ini``, a copy of the clone's ``configs/Hopper-v5.ini``, and
``scale_ErDpole.npz``, the costs ``bench scale`` reads, docs/scaling.md).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def data_file(*parts: str) -> Path:
    """The path of ``evoseed/data/<parts>`` in the imported package."""
    return Path(str(resources.files("evoseed").joinpath("data", *parts)))


def erdpole_config() -> Path:
    """``bench train``'s default config."""
    return data_file("evorobotpy", "ErDpole.ini")


def hopper_v5_config() -> Path:
    """``bench env``'s default config (needs the mujoco extra)."""
    return data_file("bench", "Hopper-v5.ini")


def scale_costs() -> Path:
    """``bench scale``'s default costs: generations 21-22 of configs/ErDpole.ini, seed 1 (docs/scaling.md)."""
    return data_file("bench", "scale_ErDpole.npz")
