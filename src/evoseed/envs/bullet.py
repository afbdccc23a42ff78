"""evorobotpy's PyBullet locomotion tasks through Gymnasium's API.

pybullet 3.2.7's ``pybullet_envs`` registers ``HopperBulletEnv-v0``, ``Walker2DBulletEnv-v0``,
``HalfCheetahBulletEnv-v0``, ``AntBulletEnv-v0`` and ``HumanoidBulletEnv-v0`` with the *old* ``gym``
package (API before 0.26: ``seed``, ``reset() -> obs``, ``step() -> (obs, reward, done, info)``). This
module makes such an env look like a Gymnasium one (:class:`BulletEnv`) and, by default, replaces
its rewards with those evorobotpy's published runs were trained on (docs/locomotion_rewards.md).

Install: ``pip install -e ".[bullet]"`` (pybullet 3.2.7, gym 0.23.1 and a setuptools that still has
``pkg_resources``, which pybullet_envs imports; gym 0.26 and later break pybullet_envs).

**Choosing the rewards**, in ``[ADAPT] environment``:

- ``HopperBulletEnv-v0`` (and the four others): evorobotpy's rewards and terminations, what its
  users expect of these names;
- ``HopperBulletEnv-v5`` (and the four others, :data:`V5_IDS`): evorobotpy2's rewards and terminations
  (its ``pybullet/gym_locomotion_envs2.py``), over the same stock env (:mod:`evoseed.envs.bullet_v5`);
- ``pybullet_envs:HopperBulletEnv-v0``: pybullet's stock env, unchanged. This is evoseed's usual
  ``module:Id`` spelling: the id exactly as the module ``pybullet_envs`` registers it.

:func:`make_bullet_env` takes the choice from the spelling; its ``rewards`` argument (``"evorobotpy"``,
``"evorobotpy2"`` or ``"stock"``) overrides it. :func:`is_bullet_id` tells these fifteen names from any
other id.

**evorobotpy's variants** (:data:`VARIANTS`) are our own code over the stock env: the stock step
runs unchanged (torques, physics, observation, contacts, TimeLimit) and the wrapper recomputes the
reward, and for HalfCheetah the termination, from the stock env's state (``env.potential`` before and
after the step, ``robot.joints_at_limit``, ``robot.feet_contact``, ``robot.body_rpy``,
``robot.walk_target_theta``, ``robot.initial_z``, the action as passed, unclipped):

===========  ==============================================================  ============================
Hopper       progress                                                         stock (z <= 0.8, abs(pitch) >= 1)
Walker2D     progress                                                         stock (same)
HalfCheetah  progress - 0.1 jal                                               z < 0.3, abs(pitch) > 1, or a
                                                                              shin/thigh contact of the
                                                                              *previous* step (never stock's)
Ant          progress + 0.01 - 0.01 mean(a^2) - 0.1 jal                       stock (z <= 0.26)
Humanoid     clip(progress, +-1 for steps 1..200) + 1 + feet - 0.1 jal        stock (z <= 0.78)
             - 0.1 (walk_target_theta - yaw)^2; feet = -1 (no foot down),
             -0.33 (both), 0 (one), this step's contacts
===========  ==============================================================  ============================

(progress = potential after - potential before, jal = joints at limit.) evorobotpy2's -v5 rules
(:data:`V5_VARIANTS`): Hopper, Walker2D and Ant as above; HalfCheetah progress - 0.1 jal, ending on
abs(pitch) >= 1 or a shin/thigh contact of the previous step (no height test); Humanoid progress + 1
- 10 excess - 0.1 jal - 0.1 angle^2 (excess: how far the joint positions pass +-1), stock
termination. In both the Humanoid's joints start at U(-0.03, 0.03) instead of U(-0.1, 0.1): during the stock reset the robot's generator is replaced
by a proxy that turns its ``uniform(-0.1, 0.1)`` calls into ``uniform(-0.03, 0.03)`` on the same
generator, so the draws are evorobotpy's (same stream, same count, same formula), the observation
and the potential are computed by the stock reset in its own order, and the snapshot pybullet saves
at its first reset holds the +-0.03 pose, as evorobotpy's does. ``info["progress"]`` is the step's
progress.

**Differences from a bare** ``gym.make`` (all for evoseed's reproducibility and clean output):

- the first stock reset of an instance computes its initial potential before the floor joins the
  robot's parts (the parts' mean xy then changes), so the first step of an instance's first episode
  has a different progress than the same episode later; :func:`make_bullet_env` therefore runs one
  reset at construction, and every episode evoseed runs is then the same whatever ran before it;
- every later reset first empties pybullet's contact cache: pybullet's ``restoreState`` (the stock
  reset) puts back positions and velocities, but a contact pair that overlaps both where the last
  episode ended and where the next one starts (the foot on the floor of a hopper that fell where it
  stood) keeps its cached points and their impulses, which warm-start the solver, so an episode's
  return depended on the episode run before it (bullet3 issues #2442, #2982: rebuilding the world is
  deterministic, restoring it is not always). Measured: 1 episode in about 2,000 of a Hopper run
  changed in the 5th digit, so ``-w 1`` and ``-w 2`` parted after about 50 generations.
  :meth:`BulletEnv.reset` moves every body but the floor 1000 m up, at its own spot, and runs
  pybullet's collision detection, which drops those pairs with their caches; the stock reset then
  restores the snapshot. The cost is below the noise of a generation's time;
- ``reset(seed=s)`` calls ``env.seed(s)`` (a new PCG64 generator, shared by env and robot) and then
  ``reset()``; ``reset()`` without a seed continues the stream, as evorobotpy's episodes do;
- pybullet's startup banner, gym's deprecation notice and the "argv[0]=" pybullet prints at each
  connection are swallowed (file descriptors 1 and 2 point elsewhere during the import and the
  first reset; the text is attached to the exception if either fails), and the "~INF~" line the
  stock step prints on a non-finite state goes to stderr instead of stdout (``print`` is rebound in
  the globals of pybullet_envs' ``gym_locomotion_envs`` module, nothing else there changes);
- ``make_bullet_env(..., unbounded_actions=True)`` declares the action space unbounded, so that
  evoseed passes linear network outputs unclipped, as evorobotpy does (the torques are clipped by
  pybullet either way).

``terminated`` is the stock ``done`` (or HalfCheetah's rule) unless only gym's TimeLimit ended the
episode; ``truncated`` is True when the TimeLimit (the registered 1000 steps, or a shorter
``max_steps``) is reached.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile

import numpy as np
from gymnasium import Env, spaces

from evoseed.envs.bullet_v5 import V5_IDS, HalfCheetahV5, HumanoidV5
from evoseed.envs.bullet_variant import Variant

#: The five locomotion ids evorobotpy used, as ``pybullet_envs`` registers them.
BULLET_IDS = ("HopperBulletEnv-v0", "Walker2DBulletEnv-v0", "HalfCheetahBulletEnv-v0",
              "AntBulletEnv-v0", "HumanoidBulletEnv-v0")
#: The prefix that selects pybullet's stock rewards (``pybullet_envs:HopperBulletEnv-v0``).
STOCK_PREFIX = "pybullet_envs:"
REWARDS = ("evorobotpy", "evorobotpy2", "stock")
INSTALL_HINT = 'pip install -e ".[bullet]"'


class BulletUnavailable(ImportError):
    """pybullet, gym (< 0.26) or pkg_resources is missing; the message says how to install them."""


def is_bullet_id(env_id: str) -> bool:
    """Whether ``env_id`` names one of the five locomotion tasks: evorobotpy's, evorobotpy2's (-v5) or
    stock spelling."""
    return parse_bullet_id(env_id) is not None


def parse_bullet_id(env_id: str) -> tuple[str, str] | None:
    """(registered id, ``"evorobotpy"``, ``"evorobotpy2"`` or ``"stock"``) for a bullet name, else None.
    A -v5 name runs over the stock -v0 id (:data:`V5_IDS`)."""
    if env_id in BULLET_IDS:
        return env_id, "evorobotpy"
    if env_id in V5_IDS:
        return V5_IDS[env_id], "evorobotpy2"
    if env_id.startswith(STOCK_PREFIX) and env_id[len(STOCK_PREFIX):] in BULLET_IDS:
        return env_id[len(STOCK_PREFIX):], "stock"
    return None


# ----------------------------------------------------------------------------------- output

def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except Exception:  # noqa: BLE001 - no libc (Windows): nothing buffered to flush
        pass


@contextlib.contextmanager
def _quiet():
    """Send what the block writes to fds 1 and 2 (C or Python) to a temporary file; on an
    exception, attach that text to it as a note."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    _flush_c_stdio()
    python_text = io.StringIO()
    with tempfile.TemporaryFile() as sink:
        saved = []
        try:
            for fd in (1, 2):
                saved.append((fd, os.dup(fd)))
                os.dup2(sink.fileno(), fd)
        except OSError:  # a closed descriptor: nothing to protect
            pass
        try:
            with contextlib.redirect_stdout(python_text), contextlib.redirect_stderr(python_text):
                yield
        except BaseException as err:
            _flush_c_stdio()
            sink.seek(0)
            text = (python_text.getvalue() + sink.read().decode(errors="replace")).strip()
            if text and hasattr(err, "add_note"):
                err.add_note(f"output while it ran: {text[-2000:]}")
            raise
        finally:
            _flush_c_stdio()
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)


def _print_to_stderr(*args, **kwargs):
    kwargs["file"] = sys.stderr
    print(*args, **kwargs)


# ----------------------------------------------------------------------------------- loading

_gym = None


def _load_gym():
    """Import gym and pybullet_envs (once, quietly); :class:`BulletUnavailable` if they cannot be."""
    global _gym
    if _gym is not None:
        return _gym
    try:
        with _quiet():
            import gym
            import pybullet  # noqa: F401
            import pybullet_envs  # noqa: F401 - registers the Bullet ids with gym
    except ImportError as err:
        missing = getattr(err, "name", None) or str(err)
        extra = " (pkg_resources: setuptools < 82)" if missing == "pkg_resources" else ""
        raise BulletUnavailable(f"PyBullet environments need pybullet 3.2.7 and gym 0.23.1{extra}: "
                                f"{INSTALL_HINT} (missing: {missing})") from None
    except AttributeError as err:  # gym >= 0.26: pybullet_envs' registration fails
        raise BulletUnavailable(f"PyBullet environments need gym < 0.26 (0.23.1), "
                                f"this is gym {_version_of('gym')}: {INSTALL_HINT} ({err})") from None
    version = tuple(int(p) for p in gym.__version__.split(".")[:2] if p.isdigit())
    if version >= (0, 26):
        raise BulletUnavailable(f"PyBullet environments need gym < 0.26 (0.23.1), this is gym "
                                f"{gym.__version__}: {INSTALL_HINT}")
    _gym = gym
    return gym


def _version_of(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "?"


def _box(space) -> spaces.Box:
    """An old-gym Box as a Gymnasium Box (same bounds, shape and dtype)."""
    return spaces.Box(low=np.asarray(space.low), high=np.asarray(space.high), shape=space.shape,
                      dtype=space.dtype)


# ----------------------------------------------------------------------------------- rewards

class Progress(Variant):
    """Hopper, Walker2D: the progress alone; stock termination."""

    def after(self, robot, obs, action, progress, stock_terminated, pre):
        return progress, stock_terminated


class HalfCheetahRule(Variant):
    """progress - 0.1 jal; ends on z < 0.3, abs(pitch) > 1 or a shin/thigh contact (contacts 1, 2,
    4, 5: fshin, fthigh, bshin, bthigh) as they were *before* the step."""

    def before(self, robot):
        c = robot.feet_contact.tolist()
        return c[1] > 0 or c[2] > 0 or c[4] > 0 or c[5] > 0

    def after(self, robot, obs, action, progress, stock_terminated, pre):
        reward = progress + (-0.1 * int(robot.joints_at_limit))
        z = obs[0] + robot.initial_z  # the stock expression (float32 observation + initial z)
        terminated = bool(z < 0.3) or abs(robot.body_rpy[1]) > 1.0 or pre
        return reward, terminated


class AntRule(Variant):
    """progress + 0.01 - 0.01 mean(a^2) - 0.1 jal (a: the action as passed); stock termination."""

    def after(self, robot, obs, action, progress, stock_terminated, pre):
        effort = float(np.square(action).mean())
        reward = ((progress + 0.01) + (-0.01 * effort)) + (-0.1 * int(robot.joints_at_limit))
        return reward, stock_terminated


class HumanoidRule(Variant):
    """clip200(progress) + 1 + feet - 0.1 jal - 0.1 angle^2; stock termination; joints start at
    U(-0.03, 0.03)."""

    init_range = 0.03
    CLIPPED_STEPS = 200

    def __init__(self):
        self.steps = 0

    def reset(self):
        self.steps = 0

    def after(self, robot, obs, action, progress, stock_terminated, pre):
        p = progress
        if self.steps < self.CLIPPED_STEPS:
            p = min(max(p, -1.0), 1.0)
        self.steps += 1
        right, left = robot.feet_contact.tolist()
        down = (right > 0) + (left > 0)
        feet = -1.0 if down == 0 else (-0.33 if down == 2 else 0.0)
        angle = float(robot.walk_target_theta) - robot.body_rpy[2]  # not wrapped, as evorobotpy
        reward = (((p + 1.0) + feet) + (-0.1 * int(robot.joints_at_limit))) + (-0.1 * (angle * angle))
        return reward, stock_terminated


#: evorobotpy's rule of each env (a class; one instance per env).
VARIANTS = {
    "HopperBulletEnv-v0": Progress,
    "Walker2DBulletEnv-v0": Progress,
    "HalfCheetahBulletEnv-v0": HalfCheetahRule,
    "AntBulletEnv-v0": AntRule,
    "HumanoidBulletEnv-v0": HumanoidRule,
}

#: evorobotpy2's -v5 rule of each stock env (gym_locomotion_envs2.py: Hopper, Walker2D and Ant
#: compute evorobotpy's -v0 terms in the same order).
V5_VARIANTS = {
    "HopperBulletEnv-v0": Progress,
    "Walker2DBulletEnv-v0": Progress,
    "HalfCheetahBulletEnv-v0": HalfCheetahV5,
    "AntBulletEnv-v0": AntRule,
    "HumanoidBulletEnv-v0": HumanoidV5,
}

#: the rule tables, by ``rewards`` name (``"stock"``: no rule)
RULES = {"evorobotpy": VARIANTS, "evorobotpy2": V5_VARIANTS}


class _NarrowUniform:
    """Stands in for the robot's generator during a reset: ``uniform(-0.1, 0.1)`` (the stock joint
    draw) becomes ``uniform(-r, r)`` on the same generator; everything else passes through."""

    def __init__(self, rng, r: float):
        self._rng = rng
        self._r = r

    def uniform(self, low=0.0, high=1.0, size=None):
        if low == -0.1 and high == 0.1:
            low, high = -self._r, self._r
        return self._rng.uniform(low, high, size)

    def __getattr__(self, name):
        return getattr(self._rng, name)


# ----------------------------------------------------------------------------------- the env

class BulletEnv(Env):
    """An old-gym pybullet env (``gym.make`` result: TimeLimit over the stock env) with Gymnasium's
    API and, with a :class:`Variant`, evorobotpy's (or evorobotpy2's) rewards. ``old`` is the gym env,
    ``stock`` its unwrapped ``*BulletEnv``, ``rewards`` the name of the rule (:data:`REWARDS`)."""

    metadata = {"render_modes": []}

    def __init__(self, old, variant: Variant | None, env_id: str, rewards: str | None = None):
        self.old = old
        self.stock = old.unwrapped
        self.variant = variant
        self.rewards = rewards or ("stock" if variant is None else "evorobotpy")
        self.env_id = env_id
        self.observation_space = _box(old.observation_space)
        self.action_space = _box(old.action_space)
        self.max_episode_steps = getattr(old, "_max_episode_steps", None)
        self._step = old.step
        # the stock step's print on a non-finite state: stderr, not stdout
        type(self.stock).step.__globals__["print"] = _print_to_stderr

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.old.seed(int(seed))
        stock = self.stock
        quiet = _quiet() if stock.physicsClientId < 0 else contextlib.nullcontext()  # connects
        variant = self.variant
        with quiet:
            if stock.stateId >= 0:
                self._forget_contacts()
            if variant is not None and variant.init_range is not None:
                robot = stock.robot
                rng = robot.np_random
                robot.np_random = _NarrowUniform(rng, variant.init_range)
                try:
                    obs = self.old.reset()
                finally:
                    robot.np_random = rng
            else:
                obs = self.old.reset()
        if variant is not None:
            variant.reset()
        return obs, {}

    def _forget_contacts(self) -> None:
        """Drop pybullet's cached contacts (module docstring): every body but the floor far up and
        apart, then a collision detection pass; the stock reset's ``restoreState`` follows."""
        p = self.stock._p
        floor = set(self.stock.stadium_scene.ground_plane_mjcf)
        for index in range(p.getNumBodies()):
            body = p.getBodyUniqueId(index)
            if body not in floor:
                p.resetBasePositionAndOrientation(body, [100.0 * index, 0.0, 1000.0], [0.0, 0.0, 0.0, 1.0])
        p.performCollisionDetection()

    def step(self, action):
        stock = self.stock
        variant = self.variant
        if variant is None:
            obs, reward, done, info = self._step(action)
            limit = "TimeLimit.truncated" in info
            return obs, reward, bool(done and not (limit and info["TimeLimit.truncated"])), limit, info
        robot = stock.robot
        potential_before = stock.potential
        pre = variant.before(robot)
        obs, _, done, info = self._step(action)
        limit = "TimeLimit.truncated" in info
        stock_terminated = bool(done and not (limit and info["TimeLimit.truncated"]))
        progress = float(stock.potential - potential_before)
        reward, terminated = variant.after(robot, obs, action, progress, stock_terminated, pre)
        info["progress"] = progress
        return obs, reward, terminated, limit, info

    def close(self):
        self.old.close()

    def __repr__(self):
        return f"<BulletEnv {self.env_id} rewards={self.rewards}>"


def make_bullet_env(env_id: str, max_steps: int, rewards: str | None = None,
                    unbounded_actions: bool = False) -> BulletEnv:
    """The Gymnasium-API env of a bullet name (:func:`is_bullet_id`): ``gym.make`` of the registered
    id (a -v5 name: the stock -v0 id), its TimeLimit shortened to ``max_steps`` if that is below the
    registered 1000, with evorobotpy's, evorobotpy2's or the stock rewards (``rewards``; default: from
    the spelling, see the module docstring), reset once already (see the module docstring).

    ``unbounded_actions``: declare the action space Box(-inf, inf) instead of the stock [-1, 1], so
    that :class:`evoseed.rollouts.gym.ActionMap` passes the network's outputs unclipped, as
    evorobotpy does (pybullet clips the torques itself; only terms that read the action, Ant's
    mean(a^2) and the stock electricity costs, see the difference)."""
    parsed = parse_bullet_id(env_id)
    if parsed is None:
        raise ValueError(f"{env_id!r} is not a PyBullet locomotion task (known: {', '.join(BULLET_IDS)}, "
                         f"evorobotpy2's {', '.join(V5_IDS)}, or {STOCK_PREFIX}<id> for pybullet's stock "
                         f"rewards)")
    base, spelled = parsed
    rewards = spelled if rewards is None else rewards
    if rewards not in REWARDS:
        raise ValueError(f"rewards = {rewards!r}: expected one of {', '.join(REWARDS)}")
    if int(max_steps) < 1:
        raise ValueError(f"max_steps = {max_steps}: must be at least 1")
    gym = _load_gym()
    with _quiet():
        old = gym.make(base)
        if int(max_steps) < old._max_episode_steps:
            old = gym.wrappers.TimeLimit(old.env, max_episode_steps=int(max_steps))
    env = BulletEnv(old, None if rewards == "stock" else RULES[rewards][base](), env_id, rewards)
    if unbounded_actions:
        space = env.action_space
        env.action_space = spaces.Box(-np.inf, np.inf, shape=space.shape, dtype=space.dtype)
    env.reset()  # the first stock reset differs (module docstring); episodes start from the second
    return env
