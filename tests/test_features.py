"""Observation features (baselines.policies.features): the goal-posture offset against PyBullet's forward
kinematics, its bounds, its errors, and that a DAgger learner sees it in training and again when scored."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401
from baselines.control.pose_branch import travel_s
from baselines.policies.features import (
    JACOBIAN_ERROR_SCALE_M,
    ChainedGoalPostureOffset,
    GoalPostureOffset,
    ImpedanceTerms,
    JacobianError,
    JacobianLimits,
    make_feature,
)
from baselines.policies.goal_postures import LEG_TRAVEL_SHARE
from iiwa_env import rotations
from tests.bullet_probe import ee_pose, ee_position

POSE_RL = {"goal_sampling": "random", "goal_type": "pose"}


def test_the_offset_leads_to_a_posture_where_pybullet_puts_the_end_effector_on_the_observed_goal():
    env = gym.make("IiwaReachRL-v0", **POSE_RL)
    feature = GoalPostureOffset(env)
    base = env.unwrapped
    checked = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        seen = feature(obs)
        assert seen.shape == (feature.size,) == (base.obs_layout.size + 7,) and seen.dtype == np.float32
        np.testing.assert_array_equal(seen[: base.obs_layout.size], obs)
        parts = base.obs_layout.unpack(obs)
        q_goal = parts.q + seen[base.obs_layout.size :].astype(np.float64)
        base.sim.reset_state(q_goal, np.zeros(7))
        pose = ee_pose(base.sim)
        assert np.linalg.norm(pose[:3] - parts.p_world_goal) < 1e-4
        assert rotations.angle_rad(pose[3:], parts.quat_world_goal) < 1e-3
        assert np.abs(seen[base.obs_layout.size :]).max() > 0.1  # the start is far from the goal's posture
        checked += 1
    assert checked == 3
    env.close()


def pybullet_jacobian_fd(base, q: np.ndarray, step_rad: float = 3e-3) -> np.ndarray:
    """The linear end-effector Jacobian [m/rad] by central differences of PyBullet's forward kinematics (its link
    positions carry float32 rounding, about 6e-8 m, so the step is 3 mrad: error about 1e-5 m/rad)."""
    columns = []
    for j in range(len(q)):
        shift = np.zeros(len(q))
        shift[j] = step_rad
        base.sim.reset_state(q + shift, np.zeros(len(q)))
        ahead = ee_position(base.sim)
        base.sim.reset_state(q - shift, np.zeros(len(q)))
        columns.append((ahead - ee_position(base.sim)) / (2 * step_rad))
    return np.stack(columns, axis=1)


def _second_goal_observation(env, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The first and the first goal-2 observations of seed `seed` with zero actions."""
    first, _ = env.reset(seed=seed)
    obs = first
    while env.unwrapped.obs_layout.unpack(obs).goal_index == 0:
        obs, *_ = env.step(np.zeros(7, dtype=np.float32))
    return first, obs


def test_the_chained_offset_solves_goal_2_from_goal_1s_posture_within_the_legs_travel_budget():
    env = gym.make("IiwaReachRL-v0", **POSE_RL)
    base, layout = env.unwrapped, env.unwrapped.obs_layout
    chained, from_start = ChainedGoalPostureOffset(env), GoalPostureOffset(env)
    # 1117 and 1253: seeds where goal 2's solution from the start posture lies too far from goal 1's.
    for seed in (1117, 1253):
        first, second = _second_goal_observation(env, seed)
        chained.reset()
        q_goal_1 = layout.unpack(first).q + chained.extra(first).astype(np.float64)
        np.testing.assert_allclose(q_goal_1, layout.unpack(first).q + from_start.extra(first), atol=1e-6)
        parts = layout.unpack(second)
        q_goal_2 = parts.q + chained.extra(second).astype(np.float64)
        q_goal_2_from_start = parts.q + from_start.extra(second).astype(np.float64)
        leg_s = travel_s(base.model, q_goal_1, q_goal_2)
        assert leg_s <= LEG_TRAVEL_SHARE * parts.time_left_s < travel_s(base.model, q_goal_1, q_goal_2_from_start)
        base.sim.reset_state(q_goal_2, np.zeros(7))
        pose = ee_pose(base.sim)
        assert np.linalg.norm(pose[:3] - parts.p_world_goal) < 1e-4
        assert rotations.angle_rad(pose[3:], parts.quat_world_goal) < 1e-3
        chained.reset()  # a new episode seen at goal 2 first solves it from the start posture
        np.testing.assert_allclose(chained.extra(second), from_start.extra(second), atol=1e-6)
    env.close()


def test_the_jacobian_terms_equal_pybullets_finite_differences_at_moving_states():
    env = gym.make("IiwaReachRL-v0", goal_sampling="random")
    feature, base = JacobianError(env), env.unwrapped
    rng = np.random.default_rng(0)
    n, checked = base.model.n_joints, 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(20):
            obs, *_ = env.step(rng.uniform(-1.0, 1.0, size=n).astype(np.float32))
        seen = feature(obs)
        assert seen.shape == (base.obs_layout.size + 2 * n,) and seen.dtype == np.float32
        np.testing.assert_array_equal(seen[: base.obs_layout.size], obs)
        parts = base.obs_layout.unpack(obs)
        q, dq = parts.q.astype(np.float64), parts.dq.astype(np.float64)
        assert np.abs(dq).max() > 0.05  # a moving state: the velocity term is not zero by construction
        jac = pybullet_jacobian_fd(base, q)
        e_m = parts.e_world_goal.astype(np.float64)
        e_hat = e_m / (np.linalg.norm(e_m) + JACOBIAN_ERROR_SCALE_M)
        np.testing.assert_allclose(seen[base.obs_layout.size : base.obs_layout.size + n], jac.T @ e_hat, atol=2e-4)
        np.testing.assert_allclose(seen[base.obs_layout.size + n :], jac.T @ jac @ dq, atol=2e-4, rtol=1e-3)
        assert env.observation_space.contains(obs)
        checked += 1
    assert checked == 3
    env.close()


def pybullet_limits(base) -> tuple[np.ndarray, np.ndarray]:
    """The arm's position limits [rad] as PyBullet read them from the URDF."""
    import pybullet

    body = base.sim.arms[0]
    info = [pybullet.getJointInfo(body.robot_id, j, physicsClientId=base.sim.client_id) for j in body.joint_indices]
    return np.array([row[8] for row in info]), np.array([row[9] for row in info])


def test_the_null_space_terms_equal_those_of_pybullets_jacobian_and_limits():
    """P x from a finite-difference Jacobian of PyBullet (P = I - pinv(J) J, J P = 0), at moving states and
    at states inside the zone next to a limit of PyBullet's URDF, where push(q) is not zero."""
    env = gym.make("IiwaReachRL-v0", goal_sampling="random")
    feature, base = ImpedanceTerms(env), env.unwrapped
    n, size, rng = base.model.n_joints, base.obs_layout.size, np.random.default_rng(1)
    lower, upper = pybullet_limits(base)
    zone = feature.law.gains.limit_zone_rad
    pushed = 0
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        parts = base.obs_layout.unpack(obs)
        q = rng.uniform(lower + 0.3, upper - 0.3)
        q[seed] = lower[seed] + 0.3 * zone if seed % 2 else upper[seed] - 0.3 * zone  # inside a limit's zone
        dq = rng.uniform(-0.5, 0.5, size=n)
        base.sim.reset_state(q, dq)
        obs = base.obs_layout.pack(
            q.tolist(), dq.tolist(), ee_position(base.sim).tolist(), parts.p_world_goal.tolist(), 1.0, 0
        )
        seen = feature(obs)[size:].astype(np.float64).reshape(5, n)
        seen_parts = base.obs_layout.unpack(obs)
        q32, dq32 = seen_parts.q.astype(np.float64), seen_parts.dq.astype(np.float64)
        jac = pybullet_jacobian_fd(base, q32)
        projector = np.eye(n) - np.linalg.pinv(jac) @ jac
        push = np.maximum(zone - (q32 - lower), 0.0) - np.maximum(zone - (upper - q32), 0.0)
        expected = [projector @ (feature.law.posture_rad - q32), projector @ dq32, projector @ push]
        np.testing.assert_allclose(seen[2:], np.stack(expected), atol=2e-3)
        np.testing.assert_allclose(jac @ seen[2:].T, 0.0, atol=2e-3)  # each lies in J's null space
        assert np.abs(seen[4]).max() > 0.01  # the limit term is exercised, not zero by construction
        pushed += 1
    assert pushed == 4
    env.close()


def test_the_limit_depths_follow_pybullets_limits_and_price_the_reward_limit_term():
    """Near a stop, each depth is 1 - clearance / margin toward PyBullet's URDF limit (+ at the lower, - at the
    upper), and the reward's limit term is -limit_weight times the sum of their sizes."""
    env = gym.make("IiwaReachRL-v0", goal_sampling="random", limit_weight=2.0)
    feature, base = JacobianLimits(env), env.unwrapped
    lower, upper = pybullet_limits(base)
    rng = np.random.default_rng(3)
    n, inside = base.model.n_joints, 0
    for seed in range(4):
        env.reset(seed=seed)
        q = rng.uniform(lower + 0.3, upper - 0.3)
        near = rng.random(n) < 0.5
        at_lower = rng.random(n) < 0.5
        gap = rng.uniform(0.01, 0.15, n)
        q = np.where(near & at_lower, lower + gap, np.where(near, upper - gap, q))
        base.sim.reset_state(q, np.zeros(n))
        base._set_state(q.tolist(), [0.0] * n, step=1)
        obs, _, _, _, info = env.step(np.zeros(n, dtype=np.float32))
        depth = feature(obs)[base.obs_layout.size + 2 * n :].astype(np.float64)
        q_after = base.obs_layout.unpack(obs).q.astype(np.float64)
        m = 0.1745  # the reward's default zone
        expected = np.maximum(0.0, 1.0 - (q_after - lower) / m) - np.maximum(0.0, 1.0 - (upper - q_after) / m)
        np.testing.assert_allclose(depth, expected, atol=1e-5)
        assert np.all(depth[near & at_lower] > 0) and np.all(depth[near & ~at_lower] < 0)
        assert np.all(depth[~near] == 0.0)
        np.testing.assert_allclose(info["reward_limit"], -2.0 * np.abs(depth).sum(), atol=1e-4)
        inside += int(near.sum())
    assert inside >= 8  # enough joints were put inside a zone to test the sign and the price
    env.close()


def test_the_extended_space_holds_the_extended_observation():
    from baselines.learning.feature_envs import FeatureObservation

    env = FeatureObservation(
        gym.make("IiwaReachRL-v0", **POSE_RL), GoalPostureOffset(gym.make("IiwaReachRL-v0", **POSE_RL))
    )
    obs, _ = env.reset(seed=4)
    assert env.observation_space.shape == obs.shape == (env.feature.size,)
    assert env.observation_space.contains(obs)
    env.close()


def test_bad_feature_arguments_are_clear_value_errors():
    env = gym.make("IiwaReachRL-v0", goal_sampling="random", obs_mode="goal_dict", obs_error_scale_m=None)
    with pytest.raises(ValueError, match="env must have obs_mode='flat'"):
        GoalPostureOffset(env)
    with pytest.raises(ValueError, match="env must have obs_mode='flat' for the jacobian_error"):
        JacobianError(env)
    with pytest.raises(
        ValueError,
        match=r"obs_feature must be None or one of "
        r"\['chained_goal_posture', 'goal_posture', 'impedance_terms', 'jacobian_error', 'jacobian_limits', "
        r"'robust_terms'\]",
    ):
        make_feature("ik", env)
    assert make_feature(None, env) is None
    env.close()


def test_a_learner_with_the_feature_acts_on_the_same_input_when_scored(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.learning.agents import load_agent
    from tests.dagger_runs import tiny_dagger

    short = {**POSE_RL, "deadlines": [0.3, 0.6]}
    _, learner = tiny_dagger("goal_posture_rate", "goal_posture", short, tmp_path)
    agent = load_agent(tmp_path)
    assert agent.interface["obs_feature"] == "goal_posture"
    env = gym.make("IiwaReachRL-v0", **short)
    bound = agent.bind(env)
    obs, info = env.reset(seed=7)
    bound.reset(obs, info)
    for _ in range(5):
        # numpy actor against torch's: float32 sums in another order, within 5e-6 (tests/test_agents.py)
        np.testing.assert_allclose(bound(obs), learner(obs), atol=5e-6, rtol=0)
        obs, *_ = env.step(learner(obs))
    with pytest.raises(ValueError, match="broadcast"):  # the saved normaliser is the extended observation's
        agent.vec_normalize.normalize_obs(obs)
    env.close()
    with pytest.raises(ValueError, match="trained on goal_type='pose' goals, env has 'position'"):
        agent.bind(gym.make("IiwaReach-v0"))
