"""``evoseed bench env``: where an episode's time goes when the environment is the cost.

For a Gymnasium or PyBullet config, on one core, episodes of evorobotpy's published genotypes of
that experiment (their normalisation vectors included; random initial genotypes when none are
bundled) run twice through evoseed's own rollout (:class:`evoseed.rollouts.gym.GymRollout`):

1. **plain**, as training runs them: steps per second;
2. **timed**: the same episodes with a clock around each layer, innermost first:

   - *physics*: pybullet's ``stepSimulation`` (MuJoCo: the env's ``do_simulation``);
   - *environment (Python)*: the rest of the stock env's step (observation, potential, contacts: the
     pybullet queries pybullet_envs makes in Python, gym's TimeLimit);
   - *adapter*: evoseed's Gymnasium adapter and evorobotpy's reward variant
     (:class:`evoseed.envs.bullet.BulletEnv`), i.e. its step minus the stock step;
   - *network*: the compiled policy step with its normalisation and action noise
     (:func:`evoseed.rollouts.gym.act`, numba's call overhead included);
   - *reset*: ``env.reset``;
   - *loop*: what is left of the episode loop (evoseed's bookkeeping).

The timed run is slower than the plain one by the clocks themselves (about 0.1 µs each); both
totals are printed. A *bare* run replays the same episodes' recorded actions straight into the
stock env (same resets, same trajectories, no network, no adapter): the floor of any policy loop
on these episodes, so plain minus bare is all that evoseed adds.
"""

from __future__ import annotations

import time

import numpy as np

from evoseed import keys
from evoseed.config import load_config
from evoseed.errors import EvoseedError
from evoseed.published import find_published_dir
from evoseed.task import Task, episode_seeds

PARTS = ("physics", "environment", "adapter", "network", "reset", "loop")


class _Clock:
    """Seconds spent inside the functions it wraps, by part."""

    def __init__(self):
        self.seconds = dict.fromkeys(PARTS, 0.0)

    def wrap(self, part: str, fn):
        seconds = self.seconds
        clock = time.perf_counter

        def timed(*args, **kwargs):
            start = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                seconds[part] += clock() - start

        return timed


def _genotypes(task: Task, config) -> list[np.ndarray]:
    """evorobotpy's published genotypes of this experiment (``use_genotype`` applies their
    normalisation vectors), else three random initial genotypes."""
    folder = find_published_dir(config.adapt.environment)
    vectors = [np.load(f) for f in sorted(folder.glob("bestgS*.npy"))] if folder is not None else []
    vectors = [v for v in vectors if v.size == task.genotype_size]
    if vectors:
        return [("published", v) for v in vectors]
    identity = [np.zeros(task.ninputs), np.ones(task.ninputs)] if task.network.normalize else []
    return [("initial", np.concatenate([task.initial_params(seed), *identity])) for seed in (1, 2, 3)]


def _run(task: Task, genotypes, seeds) -> tuple[int, float]:
    steps, start = 0, time.perf_counter()
    stats = np.zeros((1, 2 * task.ninputs + 2))
    for (_, vector), seed in zip(genotypes, seeds):
        params = task.use_genotype(vector)
        task.rollout.prepare(params)
        steps += task.rollout.episode(params, int(seed), stats[0])[1]
    return steps, time.perf_counter() - start


def _patch(obj, name, wrapper, undo: list) -> None:
    """Replace ``obj.name`` by ``wrapper(original)``; ``undo`` gets the function that puts it back."""
    original = getattr(obj, name)
    had_own = name in vars(obj)
    setattr(obj, name, wrapper(original))
    undo.append(lambda: setattr(obj, name, original) if had_own else delattr(obj, name))


def _instrument(task: Task, clock: _Clock):
    """Clocks around the layers of ``task``'s env (see the module docstring); returns an undo. For
    PyBullet the ``adapter`` clock holds the whole adapter step until :func:`bench_env` subtracts
    the stock step from it."""
    from evoseed.rollouts import gym as gym_rollouts

    env = task.env
    undo: list = []

    def timed(obj, name, part):
        _patch(obj, name, lambda fn: clock.wrap(part, fn), undo)

    stock = getattr(env, "stock", None)
    if stock is not None:  # PyBullet: BulletEnv over gym's TimeLimit over the stock env
        timed(stock._p, "stepSimulation", "physics")
        timed(env, "_step", "environment")
        timed(env, "step", "adapter")
    else:
        if hasattr(env.unwrapped, "do_simulation"):  # MuJoCo
            timed(env.unwrapped, "do_simulation", "physics")
        timed(env, "step", "environment")
    timed(env, "reset", "reset")
    timed(gym_rollouts, "act", "network")
    return lambda: [u() for u in reversed(undo)]


def _record_actions(task: Task, genotypes, seeds) -> list[list]:
    """The actions each episode took (one list per episode), from a run with the env's step wrapped."""
    episodes: list[list] = []

    def recording(step):
        def record(action):
            episodes[-1].append(action.copy() if isinstance(action, np.ndarray) else action)
            return step(action)
        return record

    undo: list = []
    _patch(task.env, "step", recording, undo)
    try:
        for pair, seed in zip(genotypes, seeds):
            episodes.append([])
            _run(task, [pair], [seed])
    finally:
        undo[0]()
    return episodes


def _bare_seconds(task: Task, seeds, episodes: list[list]) -> float:
    """Seconds taken by the same episodes with no policy and no adapter: each reset as
    evoseed makes it, then the stock env's step on the recorded actions (same trajectories)."""
    stock_step = getattr(task.env, "_step", task.env.step)  # PyBullet: gym's TimeLimit + the stock env
    start = time.perf_counter()
    for seed, actions in zip(seeds, episodes):
        task.env.reset(seed=int(seed))
        for action in actions:
            stock_step(action)
    return time.perf_counter() - start


def check_environment(config: str, cfg) -> None:
    """Refuse a config of evoseed's compiled double pole: it has no environment object to time."""
    from evoseed.task import DOUBLE_POLE_TASKS

    name = cfg.adapt.environment
    if name in DOUBLE_POLE_TASKS:
        raise EvoseedError(f"-f {config}: bench env measures Gymnasium, PyBullet and MuJoCo environments, and "
                           f"{name} is evoseed's compiled double pole; time its kernels with evoseed bench rollout "
                           f"(or whole runs with evoseed bench train -f {config})")


def bench_env(config: str, episodes: int = 30, rounds: int = 3) -> dict:
    """Plain and timed runs of ``episodes`` episodes (genotypes in turn, keyed test seeds); the
    plain and bare runs alternate ``rounds`` times and the fastest of each counts, so that a burst
    of load from a neighbour does not decide their difference."""
    cfg = load_config(config)
    check_environment(config, cfg)
    task = Task(cfg)
    try:
        genotypes = _genotypes(task, cfg)
        chosen = [genotypes[i % len(genotypes)] for i in range(episodes)]
        seeds = episode_seeds(1, keys.TEST, episodes=episodes)
        _run(task, chosen[:1], seeds[:1])  # compile / load numba's cache outside the timings
        actions = _record_actions(task, chosen, seeds)
        plain, bare = [], []
        for _ in range(rounds):
            steps, seconds = _run(task, chosen, seeds)
            plain.append(seconds)
            bare.append(_bare_seconds(task, seeds, actions))
        plain, bare = min(plain), min(bare)
        clock = _Clock()
        undo = _instrument(task, clock)
        try:
            timed_steps, timed = _run(task, chosen, seeds)
        finally:
            undo()
        assert timed_steps == steps, (timed_steps, steps)
        s = clock.seconds
        if s["adapter"]:  # PyBullet: the adapter is its step minus the stock step
            s["adapter"] -= s["environment"]
        s["environment"] -= s["physics"]
        s["loop"] = timed - sum(s[p] for p in PARTS if p != "loop")
        return {"config": config, "environment": cfg.adapt.environment, "genotypes": chosen[0][0],
                "episodes": episodes, "steps": int(steps), "plain_s": plain, "timed_s": timed,
                "steps_per_s": steps / plain, "bare_steps_per_s": steps / bare, "rounds": rounds,
                "us_per_step": {p: 1e6 * s[p] / steps for p in PARTS}}
    finally:
        task.close()


def print_env(result: dict, out) -> None:
    out(f"{result['environment']} ({result['config']}): {result['episodes']} episodes of {result['genotypes']} "
        f"genotypes, {result['steps']} steps, one core")
    out(f"  fastest of {result['rounds']} alternating rounds each:")
    out(f"  as trained: {result['steps_per_s']:8.0f} steps/s ({1e6 / result['steps_per_s']:.1f} us a step); "
        f"same actions replayed into the stock env: {result['bare_steps_per_s']:.0f} steps/s "
        f"(evoseed adds {1e6 / result['steps_per_s'] - 1e6 / result['bare_steps_per_s']:.1f} us a step)")
    per = result["us_per_step"]
    total = sum(per.values())
    out(f"  timed run, us a step (total {total:.1f}; plain run {1e6 * result['plain_s'] / result['steps']:.1f}):")
    for part in PARTS:
        out(f"    {part:12s} {per[part]:8.1f}  {100 * per[part] / total:5.1f}%")
