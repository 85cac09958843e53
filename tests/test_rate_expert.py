"""The joint-speed expert (baselines.policies.rate_expert.GoalPostureRate): its task command against finite
differences of the forward kinematics, that it reads nothing but the observation, and that it reaches random
pose goals on the training env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest

import iiwa_env  # noqa: F401
from baselines.evaluation.episode import run_episode
from baselines.policies.rate_expert import GoalPostureRate, GoalPostureRateGains
from tests.expert_checks import assert_observation_alone_decides


def _pose_env(**kwargs):
    return gym.make("IiwaReachRL-v0", goal_sampling="random", goal_type="pose", **kwargs)


def test_near_the_goal_the_command_shrinks_the_pose_error_at_the_task_rate():
    """Moving q by dq_cmd dt shrinks the 6-D error by K_x dt, measured with FK and log3 (no Jacobian), to
    the first order in the error (log3's derivative is the identity up to O(|r|): 1 % at these errors)."""
    env = _pose_env()
    expert = GoalPostureRate(env, GoalPostureRateGains(task_damping_sq=0.0))
    model = expert.model
    rng = np.random.default_rng(5)
    dt = 1e-5
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 7) + np.array([0.0, 0.0, 0.0, -0.5, 0.0, 0.5, 0.0])
        p_goal, r_goal = model.fk_pose(q + rng.normal(0.0, 0.002, 7))
        p_ee, r_ee = model.fk_pose(q)
        error = np.concatenate([p_goal - p_ee, pin.log3(r_goal @ r_ee.T)])
        dq = expert.speed_command(q, q_goal=q, task_error=error)
        p_next, r_next = model.fk_pose(q + dt * dq)
        next_error = np.concatenate([p_goal - p_next, pin.log3(r_goal @ r_next.T)])
        expected = error * (1.0 - expert.gains.task_rate_per_s * dt)
        change = np.abs(error).max() * expert.gains.task_rate_per_s * dt
        assert np.abs(next_error - expected).max() < 1e-2 * change
    env.close()


def test_the_action_is_a_function_of_the_observation_alone():
    env = _pose_env(deadlines=[0.5, 1.0], obs_mode="goal_dict", obs_error_scale_m=None)
    driver, fresh = GoalPostureRate(env), GoalPostureRate(env)
    obs, _ = env.reset(seed=4)
    assert_observation_alone_decides(env, driver, fresh, obs, steps=100)
    env.close()


def test_the_expert_reaches_random_pose_goals_within_the_speed_limits_on_the_training_env():
    """Seeds of the 30 probed on IiwaReachRL-v0 with pose goals (29 reached; seed 12's second leg needs
    joint 4 to move 3.9 rad, more than its action range allows in 5 s)."""
    env = _pose_env()
    expert = GoalPostureRate(env)
    for seed in (0, 1, 2):
        result = run_episode(env, expert, seed=seed)
        assert result.success, (seed, result.deadline_errors_m, result.deadline_rotation_errors_rad)
        assert max(result.deadline_errors_m) < 1e-3 and max(result.deadline_rotation_errors_rad) < 1e-3
        assert max(result.peak_speed_fraction) < 1.0
    env.close()


def test_an_env_without_background_damping_is_a_clear_value_error():
    env = gym.make("IiwaPoseReach-v0")
    with pytest.raises(ValueError, match="env must have background damping on every joint"):
        GoalPostureRate(env)
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"speed_fraction": 1.5}, "speed_fraction must be a number in"), ({"near_rad": 0.0}, "near_rad must be")],
)
def test_bad_gains_are_a_clear_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GoalPostureRateGains(**kwargs)
