"""``[ADAPT] environment`` names that are not the compiled double pole, opened as Gymnasium-API envs.

The order (task.py's docstring and docs/custom_envs.md say why): a PyBullet locomotion name
(:mod:`evoseed.envs.bullet`); a Gym id Gymnasium retired (:mod:`evoseed.envs.retired`, with its
notice); ``module:Name`` (a class, else a Gymnasium id the module registers); a Python module name
found beside the config or on the Python path (evorobotpy2's custom modules, class ``customEnv``);
else a registered Gymnasium id. Every refusal is a one-line :class:`evoseed.errors.ConfigError`
starting ``<config>: [ADAPT] environment = '<name>'``.
"""

from __future__ import annotations

import difflib
import functools
from dataclasses import dataclass
from pathlib import Path

from evoseed.envs import bullet, custom
from evoseed.envs.retired import RETIRED_IDS
from evoseed.envs.user_env import UserEnv
from evoseed.errors import ConfigError, one_line


@dataclass
class OpenedEnv:
    """An environment a name resolved to: ``env`` (Gymnasium's API), the ``notices`` to print once
    (rank 0), and ``source``, the user's module file when it came from the config's folder."""

    env: object
    notices: tuple[str, ...] = ()
    source: Path | None = None


def config_folder(config_path: str) -> Path | None:
    """The folder of the config file (where custom modules are looked for first); None for a config
    read from a string."""
    if config_path == "<string>":
        return None
    return Path(config_path).resolve().parent


def open_environment(name: str, config_path: str, max_steps: int, double_pole_names=(),
                     key: str = "[ADAPT] environment") -> OpenedEnv:
    """The env ``name`` means, in the order of the module docstring (``double_pole_names`` only for
    the messages: those names never reach here; ``key``: the config file's spelling of the key)."""
    where = f"{config_path}: {key} = {name!r}"
    try:
        return _open(name, config_folder(config_path), max_steps, double_pole_names)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None


def _open(name: str, folder: Path | None, max_steps: int, double_pole_names) -> OpenedEnv:
    if bullet.is_bullet_id(name):  # evorobotpy passes a linear output on unclipped (its rewards see it)
        try:
            return OpenedEnv(bullet.make_bullet_env(name, max_steps, unbounded_actions=True))
        except bullet.BulletUnavailable as err:
            raise ConfigError(str(err)) from None
    if name in RETIRED_IDS:
        successor = RETIRED_IDS[name]
        return OpenedEnv(_gymnasium_env(successor.gymnasium_id, max_steps, double_pole_names), (successor.notice,))
    module_name, colon, attribute = name.rpartition(":")
    if colon and custom.is_module_name(module_name) and custom.find_module(module_name, folder) is not None:
        module, local = custom.load_module(module_name, folder)
        cls = custom.env_class(module, attribute)
        if cls is not None:
            return _user_env(cls, f"{attribute} of {custom.describe(module, local)}", local)
        return OpenedEnv(_gymnasium_env(name, max_steps, double_pole_names), source=_copyable(local))
    if not colon and custom.is_module_name(name) and custom.find_module(name, folder) is not None:
        module, local = custom.load_module(name, folder)
        cls = getattr(module, custom.CUSTOM_CLASS, None)
        if not callable(cls):
            raise ConfigError(f"module {custom.describe(module, local)} has no class {custom.CUSTOM_CLASS} "
                              f"(evorobotpy2's custom environments define one; for another class name write "
                              f"{name}:ClassName)")
        return _user_env(cls, f"{custom.CUSTOM_CLASS} of {custom.describe(module, local)}", local)
    return OpenedEnv(_gymnasium_env(name, max_steps, double_pole_names))


def _user_env(cls, label: str, local: Path | None) -> OpenedEnv:
    return OpenedEnv(UserEnv(functools.partial(custom.instantiate, cls, label), label), source=_copyable(local))


def _copyable(local: Path | None) -> Path | None:
    """A single-file module beside the config (a package folder is not copied)."""
    return local if local is not None and local.name != "__init__.py" else None


def _gymnasium_env(env_id: str, max_steps: int, double_pole_names):
    from evoseed.rollouts import gym as gym_rollouts

    try:
        gym_rollouts.find_spec(env_id)
    except Exception as err:  # noqa: BLE001 - gymnasium raises several kinds for unknown ids
        raise ConfigError(_unknown_environment(env_id, err, double_pole_names)) from None
    try:
        return gym_rollouts.make_env(env_id, max_steps)
    except Exception as err:  # noqa: BLE001 - missing dependencies, bad kwargs, ...
        raise ConfigError(f"Gymnasium cannot make it: {type(err).__name__}: {one_line(err)}") from None


def _unknown_environment(name: str, err: BaseException, double_pole_names) -> str:
    import gymnasium as gym

    double_pole = ", ".join(double_pole_names)
    if name.startswith("Er"):  # evorobotpy's name for its C++ tasks (ErDiscrim, ErPredprey, ...)
        return (f"evorobotpy's C++ task {name} is not part of evoseed (of evorobotpy's C++ tasks it runs the "
                f"double pole: {double_pole})")
    if "Custom" in name and custom.is_module_name(name):  # evorobotpy2's custom modules are named so
        return (f"no module {name} ({name}.py) beside the config or on the Python path (evorobotpy2's custom "
                f"environments: a module with a class {custom.CUSTOM_CLASS}, docs/custom_envs.md)")
    known = (list(double_pole_names) + list(bullet.BULLET_IDS) + list(bullet.V5_IDS) + list(RETIRED_IDS)
             + list(gym.registry))
    close = difflib.get_close_matches(name, known, n=1)
    hint = f"; did you mean {close[0]}?" if close else ""
    if isinstance(err, ImportError):
        hint += f"; importing its module failed: {one_line(err)}"
    return (f"unknown environment (double pole: {double_pole}; or any Gymnasium id with "
            f"Box observations and Box or Discrete actions, e.g. CartPole-v1, Pendulum-v1, evoseed/ErDpole-v0, "
            f"or module:Id to import the module that registers it, module:Class for an environment class, "
            f"or a module with a class customEnv beside the config{hint})")
