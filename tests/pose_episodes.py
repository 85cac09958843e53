"""Closed-loop pose-goal episodes for the tests: a law on `ArmReach-v0` with pose goals, and the bar a clean
episode meets (within 1 mm and 10 mrad by default, no clipped torque, within the speed limits, off the
position limits)."""

from __future__ import annotations

import gymnasium as gym

import iiwa_env  # noqa: F401
from baselines import make_policy
from baselines.evaluation.episode import run_episode

DEADLINES_S = (3.0, 6.0)


def episode(name: str, *, robot: str = "iiwa14", robust: bool = False, seed: int | None = None, **env_kwargs):
    return episode_and_policy(name, robot=robot, robust=robust, seed=seed, **env_kwargs)[0]


def episode_and_policy(name: str, *, robot: str, robust: bool = False, seed: int | None = None, **env_kwargs):
    env_kwargs.setdefault("deadlines", DEADLINES_S)
    env = gym.make(
        "ArmReach-v0", robot=robot, goal_type="pose", goal_sampling="fixed" if seed is None else "random", **env_kwargs
    )
    policy = make_policy(name, env, robust=robust)
    result = run_episode(env, policy, seed=seed)
    env.close()
    return result, policy


def assert_clean(result, *, max_error_m: float = 1e-3, max_angle_rad: float = 0.01) -> None:
    assert result.success
    assert max(result.deadline_errors_m) < max_error_m, result.deadline_errors_m
    assert max(result.deadline_rotation_errors_rad) < max_angle_rad, result.deadline_rotation_errors_rad
    assert result.clipped_fraction == 0.0 and max(result.peak_speed_fraction) < 1.0 and result.at_limit_fraction == 0.0
