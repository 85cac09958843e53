"""Pose goals (`goal_type="pose"`, IiwaPoseReach-v0): the rotation maths against Pinocchio, the
orientation in the observation against PyBullet, the reward, success, HER and the vector env."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

import iiwa_env
from baselines.control.controllers import plan_joint_waypoints
from baselines.control.ik import solve_ik
from iiwa_env import rotations
from iiwa_env.robots import ROBOTS, RobotModel
from iiwa_env.vector_env import IiwaReachVectorEnv
from tests import bullet_probe


def _random_quats(rng: np.random.Generator, count: int) -> np.ndarray:
    quats = rng.normal(size=(count, 4))
    return quats / np.linalg.norm(quats, axis=1, keepdims=True)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.sampled_from([1.0, 1e-3, 1e-7]))
def test_angle_and_rotation_vector_match_pinocchio(seed, scale):
    """angle_rad(a, b) = |log3(R_a^T R_b)| and rotation_vector_world = log3(R_b R_a^T), for rotations far
    apart and within 1e-3 and 1e-7 rad of each other; q and -q give the same angle."""
    rng = np.random.default_rng(seed)
    quat_a = _random_quats(rng, 1)[0]
    turn = pin.exp3(scale * rng.normal(size=3))
    rotation_a = pin.Quaternion(quat_a).toRotationMatrix()
    rotation_b = rotation_a @ turn
    quat_b = pin.Quaternion(rotation_b).coeffs()
    expected = np.linalg.norm(pin.log3(rotation_a.T @ rotation_b))
    event(f"angle scale {scale}")
    for sign in (1.0, -1.0):
        angle = float(rotations.angle_rad(quat_a, sign * quat_b))
        assert angle == pytest.approx(expected, rel=1e-7, abs=1e-15)
    np.testing.assert_allclose(rotations.to_matrix(quat_a), rotation_a, atol=1e-12)
    vector = rotations.rotation_vector_world(rotation_a, rotation_b)
    np.testing.assert_allclose(vector, pin.log3(rotation_b @ rotation_a.T), atol=1e-12)
    np.testing.assert_allclose(pin.exp3(vector) @ rotation_a, rotation_b, atol=1e-12)
    canonical = rotations.from_matrix(rotation_b)
    assert canonical[3] >= 0.0 and min(np.abs(canonical - quat_b).max(), np.abs(canonical + quat_b).max()) < 1e-12


@pytest.mark.parametrize("arm", ["iiwa14", "panda"])
def test_fk_pose_quat_is_fk_pose_and_its_quaternion_to_the_bit(arm):
    """`fk_pose_quat` (one placement through SE3ToXYZQUAT) gives the position and rotation of the placement that
    `pose_and_jacobian` computes with the Jacobian, and `from_matrix`'s quaternion up to its sign, to the bit,
    over random configurations in the limits."""
    model = RobotModel(ROBOTS[arm])
    seen = {"qw < 0": 0, "qw >= 0": 0}

    @settings(max_examples=200, deadline=None)
    @given(seed=st.integers(0, 2**31 - 1))
    def check(seed):
        q = np.random.default_rng(seed).uniform(model.model.lowerPositionLimit, model.model.upperPositionLimit)
        p_world_ee, rotation_world_ee, quat_world_ee = model.fk_pose_quat(q)
        placement, _ = model.pose_and_jacobian(q)
        p_expected, rotation_expected = placement.translation, placement.rotation
        assert np.array_equal(p_world_ee, p_expected) and np.array_equal(rotation_world_ee, rotation_expected)
        assert np.array_equal(rotations.canonical(quat_world_ee), rotations.from_matrix(rotation_expected))
        seen["qw < 0" if quat_world_ee[3] < 0.0 else "qw >= 0"] += 1

    check()
    assert min(seen.values()) >= 10, seen


def test_angle_of_rows_equals_each_row_to_the_bit():
    rng = np.random.default_rng(3)
    a, b = _random_quats(rng, 50), _random_quats(rng, 50)
    rows = rotations.angle_rad(a, b)
    assert rows.shape == (50,) and rows.min() > 0.0
    assert all(rows[i] == rotations.angle_rad(a[i], b[i]) for i in range(50))


@pytest.mark.parametrize("name", list(ROBOTS))
def test_default_pose_goals_follow_their_rule_and_are_reachable(name):
    """Each arm's default orientation is that of joint_pd_ik's IK solution of the position goal (to its 4
    stored decimals), and a pose IK from a fresh start reaches the pose within the limits."""
    spec = ROBOTS[name]
    model = RobotModel(spec)
    goals = spec.default_pose_goals
    np.testing.assert_array_equal(goals[:, :3], spec.default_goals_m)
    rotations.check_unit("goals", goals[:, 3:])
    waypoints = plan_joint_waypoints(
        model, law="joint_pd_ik", q0=np.array(spec.q_start), goals=spec.default_goals_m, q_null=np.array(spec.q_null)
    )
    for goal, q in zip(goals, waypoints[1:], strict=True):
        quat = rotations.from_matrix(model.fk_pose(q)[1])
        assert float(rotations.angle_rad(quat, goal[3:])) < 2e-4
        result = solve_ik(model, goal, q_init=np.array(spec.q_start))
        assert result.converged and result.error < 1e-6 and result.rotation_error < 1e-6
        assert np.degrees(spec.limit_clearance_rad(result.q).min()) > 1.0


def test_a_quaternion_off_unit_norm_is_a_value_error_naming_goals():
    good = ROBOTS["iiwa14"].default_pose_goals
    bad = good.copy()
    bad[1, 3:] *= 1.0 + 1e-5
    with pytest.raises(ValueError, match="goals: every quaternion"):
        gym.make("IiwaPoseReach-v0", goals=bad)
    with pytest.raises(ValueError, match=r"goals must have shape \(n_goals, 7\)"):
        gym.make("IiwaPoseReach-v0", goals=good[:, :3])
    with pytest.raises(ValueError, match="rotation_weight needs goal_type='pose'"):
        gym.make("IiwaReach-v0", rotation_weight=0.1)
    with pytest.raises(ValueError, match="goal_type must be one of"):
        gym.make("IiwaReach-v0", goal_type="orientation")
    env = gym.make("IiwaPoseReach-v0", goals=good * np.array([1, 1, 1, -1, -1, -1, -1]))  # -q: the same goal
    obs, _ = env.reset()
    parts = env.unwrapped.obs_layout.unpack(obs)
    np.testing.assert_allclose(parts.quat_world_goal, good[0, 3:], atol=1e-7)


def test_random_pose_goals_are_the_position_goals_with_their_configurations_orientation():
    pose = gym.make("IiwaPoseReach-v0", goal_sampling="random")
    position = gym.make("IiwaReach-v0", goal_sampling="random")
    for seed in range(5):
        goals = pose.reset(seed=seed)[1]["goals"]
        assert goals.shape == (2, 7)
        np.testing.assert_array_equal(goals[:, :3], position.reset(seed=seed)[1]["goals"])
        rotations.check_unit("goals", goals[:, 3:])
        assert np.all(goals[:, 6] >= 0.0)


def test_orientation_parts_match_pybullet():
    """The observed end-effector quaternion is PyBullet's link orientation (up to sign), and the rotation
    vector turns it into the goal's, with the angle the info reports."""
    env = gym.make("IiwaPoseReach-v0", goal_sampling="random", gravity_compensation=True, init_qpos_noise=0.5)
    obs, _ = env.reset(seed=7)
    base = env.unwrapped
    layout, rng = base.obs_layout, np.random.default_rng(0)
    for _ in range(30):
        obs, _, _, _, info = env.step(rng.uniform(-0.05, 0.05, 7).astype(np.float32))
        parts = layout.unpack(obs)
        bullet_quat = bullet_probe.ee_pose(base.sim)[3:]
        assert float(rotations.angle_rad(parts.quat_world_ee, bullet_quat)) < 1e-6
        rotation_ee, rotation_goal = rotations.to_matrix(bullet_quat), rotations.to_matrix(parts.quat_world_goal)
        np.testing.assert_allclose(pin.exp3(parts.r_world_goal) @ rotation_ee, rotation_goal, atol=1e-5)
        assert np.linalg.norm(parts.r_world_goal) == pytest.approx(info["rotation_error"], abs=1e-5)
        assert env.observation_space.contains(obs)
    assert info["reward_rotation"] == -0.2 * info["rotation_error"]


@pytest.mark.parametrize("reward_type", ["dense", "sparse"])
def test_compute_reward_gives_back_the_step_reward_and_treats_q_and_minus_q_alike(reward_type):
    env = gym.make(
        "IiwaPoseReach-v0", obs_mode="goal_dict", goal_sampling="random", reward_type=reward_type, effort_weight=0.1
    )
    base = env.unwrapped
    obs, _ = env.reset(seed=3)
    achieved, desired, infos, rewards = [], [], [], []
    for _ in range(5):
        obs, reward, _, _, info = env.step(np.full(7, 0.01, dtype=np.float32))
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(reward)
        assert base.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == reward
    achieved, desired = np.stack(achieved), np.stack(desired)
    batch = base.compute_reward(achieved, desired, infos)
    np.testing.assert_array_equal(batch, rewards)
    flipped = desired.copy()
    flipped[:, 3:] *= -1.0
    np.testing.assert_array_equal(base.compute_reward(achieved, flipped, infos), rewards)
    relabelled = base.compute_reward(achieved, achieved, infos)  # hindsight: the goal it reached
    expected = [i.get("reward_effort", 0.0) for i in infos] if reward_type == "dense" else np.zeros(5)
    np.testing.assert_allclose(relabelled, expected, atol=1e-12)


def _held_start_pose_env(turn_rad: float, **kwargs) -> gym.Env:
    """A pose env whose two goals are the start pose, the orientation turned by `turn_rad` about x."""
    model = RobotModel(ROBOTS["iiwa14"])
    p, rotation = model.fk_pose(np.zeros(7))
    quat = rotations.from_matrix(rotation @ pin.exp3(np.array([turn_rad, 0.0, 0.0])))
    goal = np.concatenate([p - np.array([0.0, 0.0, 0.001]), quat])
    return gym.make(
        "IiwaPoseReach-v0",
        goals=[goal, goal],
        deadlines=(0.05, 0.1),
        gravity_compensation=True,
        background_damping=iiwa_env.RL_KWARGS["background_damping"],
        **kwargs,
    )


@pytest.mark.parametrize(
    ("turn_rad", "tolerance_rad", "reached"), [(0.03, 0.05, True), (0.06, 0.05, False), (0.06, 0.1, True)]
)
def test_success_needs_the_orientation_within_the_rotation_tolerance(turn_rad, tolerance_rad, reached):
    env = _held_start_pose_env(turn_rad, rotation_tolerance=tolerance_rad)
    env.reset(seed=0)
    truncated = False
    while not truncated:
        _, _, _, truncated, info = env.step(np.zeros(7, dtype=np.float32))
    np.testing.assert_allclose(info["deadline_errors"], 0.001, atol=2e-5)
    np.testing.assert_allclose(info["deadline_rotation_errors"], turn_rad, atol=1e-5)
    assert info["is_success"] is reached


def test_vector_env_rows_equal_single_pose_envs_to_the_bit():
    kwargs = {"goal_type": "pose", "goal_sampling": "random", "control_freq": 100, "gravity_compensation": True}
    vec = IiwaReachVectorEnv(num_envs=3, **kwargs)
    singles = [gym.make("IiwaReach-v0", **kwargs) for _ in range(3)]
    obs, info = vec.reset(seed=11)
    assert info["goals"].shape == (3, 2, 7)
    np.testing.assert_array_equal(obs, np.stack([env.reset(seed=11 + i)[0] for i, env in enumerate(singles)]))
    rng = np.random.default_rng(1)
    for _ in range(1000):
        actions = rng.uniform(-0.3, 0.3, (3, 7)).astype(np.float32)
        obs, reward, _, truncated, info = vec.step(actions)
        steps = [env.step(actions[i]) for i, env in enumerate(singles)]
        if truncated.any():
            break
        np.testing.assert_array_equal(obs, np.stack([s[0] for s in steps]))
        np.testing.assert_array_equal(reward, [s[1] for s in steps])
        np.testing.assert_array_equal(info["rotation_error"], [s[4]["rotation_error"] for s in steps])
    final = [s[4] for s in steps]
    np.testing.assert_array_equal(info["deadline_rotation_errors"], [i["deadline_rotation_errors"] for i in final])
    np.testing.assert_array_equal(info["is_success"], [i["is_success"] for i in final])
    assert np.all(np.isfinite(info["deadline_rotation_errors"]))


def test_a_copy_continues_the_pose_episode_step_for_step():
    env = gym.make("IiwaPoseReach-v0", goal_sampling="random", control_freq=100).unwrapped
    env.reset(seed=2)
    for _ in range(499):
        env.step(np.full(7, 0.002, dtype=np.float32))
    twins = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for _ in range(3):
        action = np.full(7, -0.002, dtype=np.float32)
        out = env.step(action)
        for twin in twins:
            again = twin.step(action)
            np.testing.assert_array_equal(again[0], out[0])
            assert again[1] == out[1]
            np.testing.assert_array_equal(again[4]["deadline_rotation_errors"], out[4]["deadline_rotation_errors"])
