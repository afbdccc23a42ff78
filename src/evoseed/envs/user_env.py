"""A user's environment class with Gymnasium's API, as evoseed's rollouts drive it.

Its instances are either gym-0.23 style, as evorobotpy2's custom environments are (``reset() -> obs``,
``step(a) -> (obs, reward, done, info)``, ``seed(s)``), or a :class:`gymnasium.Env` (``reset(seed=)
-> (obs, info)``, ``step(a) -> (obs, reward, terminated, truncated, info)``): an instance of a
``gymnasium.Env`` subclass takes the second, anything else the first. Its ``observation_space`` and
``action_space`` may be old gym's ``Box`` and ``Discrete`` (read as Gymnasium's: same bounds, shape and
dtype; same n and start).

**A new instance for every episode.** :meth:`UserEnv.reset` builds the env anew (``make()``, the
user's class called again; the last instance closed), so that no episode depends on the episodes the
same process ran before it, whatever the env keeps between resets. evorobotpy2's
``envBodybrainCustom`` keeps one Box2D world across resets, and its episodes do depend on them: the
first episode of an instance gave -1.34e-08 where the same genotype and seed gave -7.66e-08 on every
later repeat, and beyond the first a run on 2 workers parted from the run on 1 all the same (Box2D
numbers its bodies' proxies from a free list the earlier episodes left in their own order). With a new
instance per episode the run is the same on 1, 2 and 3 workers, at little cost: ``customEnv()`` takes
9.5 ms there for 400 steps of 0.7 ms, and 0.3 ms in ``envSwingupCustom`` for 1000 steps of 0.014 ms.

**Episode starts.** ``reset(seed=s)`` (evoseed's keyed episode seed) seeds numpy's global generator
(``np.random.seed(s)``) and Python's ``random`` with ``s``, builds the instance, hands it the body
parameters, calls its ``seed(s)`` if it has one, then ``reset()`` (a Gymnasium env: ``reset(seed=s)``).
That is evorobotpy2's ``env.seed(seed)`` + ``env.reset()`` made a function of the episode's seed alone:
its ``envSwingupCustom`` draws its initial state from ``np.random``, not from the generator ``seed()``
makes, so without the global seeding its start would depend on what the process drew before, and runs
would differ between worker counts. Module-level state of the user's code (a counter, a cache) is
beyond this: it must not change what an episode does.

**Body parameters** (evorobotpy2's ``bin/policy.py``): an env with ``getNumParams()`` has that many
morphological parameters; they are the genotype's last values, and :meth:`UserEnv.set_body` keeps them
for the genotype's episodes, each instance getting ``setParams`` of a float64 copy before its reset.
They start at zeros, as evorobotpy2 sets the initial centroid's.

Every answer of the env is checked as it comes: a bad one (a step of the wrong arity, an observation
of the wrong size or kind) raises a one-line :class:`evoseed.errors.ConfigError` naming the env.
"""

from __future__ import annotations

import random

import numpy as np
from gymnasium import Env, spaces

from evoseed.errors import ConfigError, one_line


class UserEnv(Env):
    """A user's env class with Gymnasium's API: ``make()`` builds an instance (one at construction, to
    read its spaces and body size, then one per episode); ``label`` names it in messages, e.g.
    ``"customEnv of envSwingupCustom (/path/envSwingupCustom.py)"``. ``inner``: the current instance;
    ``body_size``: its number of body parameters (0 without ``getNumParams``)."""

    metadata = {"render_modes": []}

    def __init__(self, make, label: str):
        self.make = make
        self.inner = inner = make()
        self.label = label
        self.gymnasium_api = isinstance(inner, Env)
        self.observation_space = gymnasium_space(_attribute(inner, "observation_space", label), label)
        self.action_space = gymnasium_space(_attribute(inner, "action_space", label), label)
        self.ninputs = int(np.prod(getattr(self.observation_space, "shape", ()) or (1,), dtype=np.int64))
        self.body_size = body_size(inner, label)
        self._arity = 5 if self.gymnasium_api else 4
        self.body = np.zeros(self.body_size)
        if self.body_size:
            inner.setParams(self.body.copy())

    def set_body(self, values: np.ndarray) -> None:
        """The body parameters of the next episodes (a float64 copy of ``values``)."""
        self.body = np.array(values, dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            seed = int(seed)
            np.random.seed(seed)
            random.seed(seed)
        self.close()
        self.inner = inner = self.make()
        if self.body_size:
            inner.setParams(self.body.copy())
        if self.gymnasium_api:
            answer = inner.reset(seed=seed)
            if not (isinstance(answer, tuple) and len(answer) == 2):
                raise ConfigError(f"{self.label}: reset(seed=...) returned {_describe(answer)}: expected "
                                  f"(observation, info), Gymnasium's API")
            return self._observation(answer[0], "reset()"), answer[1]
        if seed is not None and callable(getattr(inner, "seed", None)):
            inner.seed(seed)
        return self._observation(inner.reset(), "reset()"), {}

    def step(self, action):
        answer = self.inner.step(action)
        if not (isinstance(answer, tuple) and len(answer) == self._arity):
            expected = ("(observation, reward, terminated, truncated, info), Gymnasium's API" if self.gymnasium_api
                        else "(observation, reward, done, info), gym 0.23's API")
            raise ConfigError(f"{self.label}: step() returned {_describe(answer)}: expected {expected}")
        if self.gymnasium_api:
            obs, reward, terminated, truncated, info = answer
        else:
            (obs, reward, terminated, info), truncated = answer, False
        return self._observation(obs, "step()"), reward, bool(terminated), bool(truncated), info

    def _observation(self, obs, where: str) -> np.ndarray:
        """``obs`` as a flat numeric array of the observation space's size (the network reads exactly that many)."""
        array = np.asarray(obs)
        if array.dtype.kind not in "fiub" or array.size != self.ninputs:
            raise ConfigError(f"{self.label}: {where} returned the observation {_describe(obs)}: expected "
                              f"{self.ninputs} numbers (its observation_space {_space_text(self.observation_space)})")
        if array.dtype.kind != "f":
            array = array.astype(np.float64)
        return array.reshape(-1) if array.ndim != 1 else array

    def close(self):
        close = getattr(self.inner, "close", None)
        if callable(close):
            close()

    def __repr__(self):
        return f"<UserEnv {self.label}>"


def gymnasium_space(space, label: str):
    """Old gym's ``Box`` / ``Discrete`` as Gymnasium's (read by their attributes); Gymnasium's spaces
    and anything else as they are (:class:`evoseed.rollouts.gym.ActionMap` refuses what it cannot drive)."""
    if isinstance(space, spaces.Space):
        return space
    kind = type(space).__name__
    try:
        if kind == "Box":
            dtype = np.dtype(space.dtype)
            return spaces.Box(low=np.asarray(space.low, dtype=dtype), high=np.asarray(space.high, dtype=dtype),
                              shape=tuple(space.shape), dtype=dtype)
        if kind == "Discrete":
            return spaces.Discrete(int(space.n), start=int(getattr(space, "start", 0)))
    except (AttributeError, TypeError, ValueError) as err:
        raise ConfigError(f"{label}: its {kind} {_describe(space)} cannot be read as Gymnasium's "
                          f"({type(err).__name__}: {one_line(err)})") from None
    return space


def body_size(env, label: str) -> int:
    """``env.getNumParams()``, checked (a non-negative integer, with a ``setParams`` beside it); 0 without it."""
    get = getattr(env, "getNumParams", None)
    if get is None:
        return 0
    if not callable(get) or not callable(getattr(env, "setParams", None)):
        raise ConfigError(f"{label}: has getNumParams but no setParams(params) method (evorobotpy2's body "
                          f"parameters need both: getNumParams() -> N, setParams(the genotype's last N values))")
    n = get()
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ConfigError(f"{label}: getNumParams() returned {_describe(n)}: expected a non-negative integer "
                          f"(the number of body parameters)")
    return int(n)


def _attribute(env, name: str, label: str):
    try:
        return getattr(env, name)
    except AttributeError:
        raise ConfigError(f"{label}: has no {name} (evoseed needs a Box observation_space and a Box or "
                          f"Discrete action_space)") from None


def _space_text(space) -> str:
    return " ".join(repr(space).split())[:120]


def _describe(value) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= 80 else text[:77] + "..."
