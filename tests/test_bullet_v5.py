"""evorobotpy2's -v5 PyBullet tasks (evoseed.envs.bullet_v5 over the stock env): the names, each
reward and termination term against an independent computation from pybullet's state on recorded
action sequences, the Humanoid's +-0.03 start, and the stock physics unchanged. The terms come from
evorobotpy2's pybullet/gym_locomotion_envs2.py and robot_locomotors2.py (docs/locomotion_rewards.md
section 5)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("gym")
pytest.importorskip("pybullet_envs")

# envs: test_bullet's fixture, one env a name for the module
from test_bullet import actions, envs, independent_potential, joints_at_limit, run  # noqa: E402,F401

from evoseed.envs.bullet import (STOCK_PREFIX, V5_IDS, HalfCheetahRule, is_bullet_id,  # noqa: E402
                                 make_bullet_env, parse_bullet_id)
from evoseed.envs.bullet_v5 import HalfCheetahV5, HumanoidV5  # noqa: E402

V5_NAMES = ("HopperBulletEnv-v5", "Walker2DBulletEnv-v5", "HalfCheetahBulletEnv-v5", "AntBulletEnv-v5",
            "HumanoidBulletEnv-v5")  # evorobotpy2's pybullet/init.py


def joint_positions(stock):
    """Each ordered joint's position scaled to its limits (-1..1 inside them), from pybullet's joint
    state and info, as float32 and clipped to +-5 like the observation."""
    p = stock._p
    out = []
    for j in stock.robot.ordered_joints:
        body = j.bodies[j.bodyIndex]
        pos = p.getJointState(body, j.jointIndex)[0]
        info = p.getJointInfo(body, j.jointIndex)
        low, high = info[8], info[9]
        out.append(2.0 * (pos - 0.5 * (low + high)) / (high - low))
    return np.clip(np.array(out, dtype=np.float32), -5.0, 5.0)


def torso_yaw_and_parts_xy(stock):
    p = stock._p
    part = stock.robot.robot_body
    body, link = part.bodies[part.bodyIndex], part.bodyPartIndex
    q = p.getBasePositionAndOrientation(body)[1] if link == -1 else p.getLinkState(body, link)[1]
    xy = []
    for part in stock.robot.parts.values():
        body, link = part.bodies[part.bodyIndex], part.bodyPartIndex
        xy.append((p.getBasePositionAndOrientation(body)[0] if link == -1 else p.getLinkState(body, link)[0])[:2])
    x, y = np.mean(np.array(xy), axis=0)
    return p.getEulerFromQuaternion(q)[2], x, y


def test_names():
    for name in V5_NAMES:
        base = name[:-3] + "-v0"
        assert V5_IDS[name] == base
        assert is_bullet_id(name) and parse_bullet_id(name) == (base, "evorobotpy2")
    assert len(V5_IDS) == 5
    for other in ("HopperBulletEnv-v4", "hopperbulletenv-v5", STOCK_PREFIX + "HopperBulletEnv-v5",
                  "Hopper-v5", "HumanoidFlagrunBulletEnv-v5"):
        assert not is_bullet_id(other), other
    with pytest.raises(ValueError, match="HopperBulletEnv-v5"):
        make_bullet_env("HopperBulletEnv-v4", 1000)


def test_the_rule_follows_the_spelling_or_the_argument(envs):
    assert envs("HalfCheetahBulletEnv-v5").rewards == "evorobotpy2"
    assert isinstance(envs("HalfCheetahBulletEnv-v5").variant, HalfCheetahV5)
    assert isinstance(envs("HalfCheetahBulletEnv-v0").variant, HalfCheetahRule)
    env = make_bullet_env("HumanoidBulletEnv-v0", 1000, rewards="evorobotpy2")
    try:
        assert env.rewards == "evorobotpy2" and isinstance(env.variant, HumanoidV5)
    finally:
        env.close()
    assert envs("HopperBulletEnv-v5", rewards="stock").variant is None


@pytest.mark.parametrize("name", V5_NAMES)
def test_same_physics_as_v0(envs, name):
    """The -v5 names change rewards and terminations only: same observations as the -v0 ones (the
    Humanoid starts from +-0.03 in both)."""
    acts = actions(envs(name), 40, seed=2)
    v5, v0 = run(envs(name), 7, acts), run(envs(name[:-3] + "-v0"), 7, acts)
    k = min(len(v5[0]), len(v0[0]))
    assert k > 5 and np.array_equal(v5[0][:k], v0[0][:k])


@pytest.mark.parametrize("name", ["HopperBulletEnv-v5", "Walker2DBulletEnv-v5"])
def test_hopper_walker_reward_is_progress(envs, name):
    env = envs(name)
    for seed in (5, 6):
        env.reset(seed=seed)
        before = start = independent_potential(env.stock)
        total = 0.0
        for a in actions(env, 300, seed=seed):
            obs, r, term, trunc, info = env.step(a)
            after = independent_potential(env.stock)
            assert r == pytest.approx(after - before, abs=1e-7)
            before = after
            total += r
            z, pitch = obs[0] + env.stock.robot.initial_z, obs[7]
            assert term == (not (z > 0.8 and abs(pitch) < 1.0))  # the stock alive test
            if term or trunc:
                break
        assert term and total == pytest.approx(before - start, abs=1e-6)


def test_ant_reward(envs):
    env = envs("AntBulletEnv-v5")
    env.reset(seed=6)
    before = independent_potential(env.stock)
    rng = np.random.default_rng(6)
    acts = rng.normal(0.0, 1.5, size=(150, 8)).astype(np.float32)  # beyond +-1: the term sees them unclipped
    for a in acts:
        obs, r, term, trunc, _ = env.step(a)
        after = independent_potential(env.stock)
        effort = float(np.mean(np.square(a.astype(np.float64))))
        expected = (after - before) + 0.01 - 0.01 * effort - 0.1 * joints_at_limit(obs, 8)
        assert r == pytest.approx(expected, abs=1e-6)
        assert term == (not obs[0] + env.stock.robot.initial_z > 0.26)
        before = after
        if term or trunc:
            break


def test_halfcheetah_reward_and_termination(envs):
    env = envs("HalfCheetahBulletEnv-v5")
    reasons = set()
    for seed in range(8):
        env.reset(seed=seed)
        before = independent_potential(env.stock)
        for t, a in enumerate(actions(env, 300, seed=seed)):
            obs, r, term, trunc, _ = env.step(a)
            after = independent_potential(env.stock)
            assert r == pytest.approx(after - before - 0.1 * joints_at_limit(obs, 6), abs=1e-6)
            before = after
            prev_contacts = obs[-6:]  # the observation's contacts are the previous step's
            tilted = not abs(env.stock.robot.body_rpy[1]) < 1.0
            touching = bool(np.any(prev_contacts[[1, 2, 4, 5]] > 0))
            assert term == (tilted or touching), (seed, t)
            if term:
                reasons |= {k for k, v in (("pitch", tilted), ("contact", touching)) if v}
                break
        assert term, seed
    assert "contact" in reasons


def test_halfcheetah_has_no_height_test():
    """gym_locomotion_envs2.py ends the -v5 HalfCheetah on the stock alive test alone: a low torso
    (z < 0.3) does not end it, as it does evorobotpy's -v0; abs(pitch) = 1 does, as it does not -v0."""
    def robot(z, pitch):
        return SimpleNamespace(joints_at_limit=0, body_rpy=(0.0, pitch, 0.0), initial_z=0.0,
                               feet_contact=np.zeros(6, np.float32))

    obs = np.zeros(26, np.float32)
    for rule, low_ends, tilt_ends in ((HalfCheetahV5(), False, True), (HalfCheetahRule(), True, False)):
        for z, pitch, ends in ((0.2, 0.0, low_ends), (0.5, 1.0, tilt_ends), (0.5, 0.5, False)):
            r = robot(z, pitch)
            obs[0] = z
            pre = rule.before(r)
            assert rule.after(r, obs, None, 0.25, False, pre) == (0.25, ends), (type(rule).__name__, z, pitch)


def test_humanoid_starts_within_003(envs):
    from gym.utils import seeding

    env = envs("HumanoidBulletEnv-v5")
    for seed in (0, 41):
        env.reset(seed=seed)
        rng, _ = seeding.np_random(seed)
        expected = [rng.uniform(-0.03, 0.03) for _ in range(17)]
        got = [env.stock._p.getJointState(j.bodies[j.bodyIndex], j.jointIndex)[0]
               for j in env.stock.robot.ordered_joints]
        assert got == expected


def test_humanoid_reward_terms(envs):
    env = envs("HumanoidBulletEnv-v5")
    robot = env.stock.robot
    steps = with_excess = 0
    feet_seen = set()
    for seed in (4, 5, 6):
        env.reset(seed=seed)
        before = independent_potential(env.stock)
        for a in actions(env, 300, seed=seed):
            obs, r, term, trunc, info = env.step(a)
            after = independent_potential(env.stock)
            progress = after - before
            before = after
            positions = joint_positions(env.stock).astype(np.float64)
            excess = float(np.sum(np.maximum(np.abs(positions) - 1.0, 0.0)))
            jal = int(np.count_nonzero(np.abs(positions) > 0.99))
            yaw, x, y = torso_yaw_and_parts_xy(env.stock)
            angle = math.atan2(0.0 - y, 1000.0 - x) - yaw
            expected = progress + 1.0 - 10.0 * excess - 0.1 * jal - 0.1 * angle ** 2
            assert r == pytest.approx(expected, abs=1e-6)
            assert info["progress"] == pytest.approx(progress, abs=1e-7)
            assert term == (not obs[0] + robot.initial_z > 0.78)
            steps += 1
            with_excess += excess > 0
            feet_seen.add(int(np.count_nonzero(robot.feet_contact > 0)))
            if term or trunc:
                break
        assert term
    # the terms were exercised: joints past their range, and feet states a -v0 feet term would charge
    assert with_excess > 10 and steps > 40 and feet_seen & {0, 2}


def test_humanoid_progress_not_clipped():
    """No clipping of the first 200 steps' progress in -v5 (commented out in gym_locomotion_envs2.py)."""
    obs = np.zeros(44, np.float32)
    robot = SimpleNamespace(joints_at_limit=0, walk_target_theta=0.0, body_rpy=(0.0, 0.0, 0.0))
    rule = HumanoidV5()
    rule.reset()
    assert rule.after(robot, obs, None, 3.5, False, None) == (4.5, False)
    obs[8], obs[10] = -1.25, 1.5  # two joints past their range: excess 0.25 + 0.5
    assert rule.after(robot, obs, None, 0.0, True, None) == (pytest.approx(1.0 - 7.5, abs=1e-12), True)


def test_task_layer_runs_v5(tmp_path):
    """``[ADAPT] environment = HopperBulletEnv-v5`` builds a task whose episodes use the -v5 rule."""
    from evoseed.config import load_config
    from evoseed.task import Task

    ini = tmp_path / "hopper5.ini"
    ini.write_text("[ADAPT]\nenvironment = HopperBulletEnv-v5\nmaxmsteps = 1\n\n[POLICY]\nntrials = 1\n"
                   "maxsteps = 1000\nnhiddens = 5\nout_type = 3\nwinit = 1\n")
    task = Task(load_config(ini))
    try:
        assert task.env.rewards == "evorobotpy2" and task.env.env_id == "HopperBulletEnv-v5"
        returns, steps = task.episodes(np.zeros(task.nparams), np.array([3], dtype=np.uint32))
    finally:
        task.close()
    # zero weights, zero torques: the hopper falls where it stands, and its return is the distance
    # its parts' mean moved towards the target over DT
    env = make_bullet_env("HopperBulletEnv-v5", 1000)
    try:
        env.reset(seed=3)
        start = independent_potential(env.stock)
        n, term = 0, False
        while not term:
            term = env.step(np.zeros(3, np.float32))[2]
            n += 1
        distance = independent_potential(env.stock) - start
    finally:
        env.close()
    assert steps[0] == n and returns[0] == pytest.approx(distance, abs=1e-6)
