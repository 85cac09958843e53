"""The Markov expert (baselines.policies.experts.GoalImpedance): its torques against finite differences of the
kinematics, its equilibrium, that it reads nothing but the observation, and that it reaches random goals."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401
from baselines.evaluation.episode import run_episode
from baselines.policies.env_protocol import unwrapped
from baselines.policies.experts import GoalImpedance, GoalImpedanceGains
from tests.expert_checks import assert_observation_alone_decides

SPRING_ONLY = GoalImpedanceGains(posture_stiffness_nmprad=0.0, posture_damping_nmsprad=0.0, limit_stiffness_nmprad=0.0)


def _configurations(model, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    lower, upper = np.asarray(model.spec.position_limits)
    return [rng.uniform(0.7 * lower, 0.7 * upper) for _ in range(count)]


def _potential_gradient(model, q: np.ndarray, p_goal: np.ndarray, potential, h: float = 1e-6) -> np.ndarray:
    """Central differences of potential(|p_goal - fk(q)|) over q: no Jacobian involved."""
    grad = np.empty(len(q))
    for j in range(len(q)):
        step = np.zeros(len(q))
        step[j] = h
        up = potential(np.linalg.norm(p_goal - model.fk(q + step)))
        down = potential(np.linalg.norm(p_goal - model.fk(q - step)))
        grad[j] = (up - down) / (2 * h)
    return grad


@pytest.mark.parametrize("distance_m", [0.02, 0.3])
def test_the_task_torque_is_minus_the_gradient_of_the_springs_potential(distance_m):
    """Inside the saturation radius the spring's potential is K d^2 / 2, past it K e_sat (d - e_sat / 2)."""
    env = gym.make("IiwaReach-v0")
    expert = GoalImpedance(env, gains=SPRING_ONLY)
    model, k, e_sat = expert.model, SPRING_ONLY.stiffness_npm, SPRING_ONLY.error_saturation_m
    potential = (lambda d: 0.5 * k * d * d) if distance_m <= e_sat else (lambda d: k * e_sat * (d - 0.5 * e_sat))
    rng = np.random.default_rng(3)
    checked = 0
    for q in _configurations(model, rng, 12):
        direction = rng.normal(size=3)
        p_goal = model.fk(q) + distance_m * direction / np.linalg.norm(direction)
        tau_task = expert.torques(q, np.zeros(7), p_goal - model.fk(q)) - model.gravity(q)
        expected = -_potential_gradient(model, q, p_goal, potential)
        np.testing.assert_allclose(tau_task, expected, atol=1e-5 * max(1.0, np.abs(expected).max()))
        checked += np.abs(expected).max() > 1.0  # a real torque, not a trivially zero one
    assert checked >= 10


def test_at_the_goal_at_rest_in_its_posture_the_law_applies_gravity_only_and_pulls_back_otherwise():
    env = gym.make("IiwaReach-v0")
    expert = GoalImpedance(env, posture_rad=[0.3, 0.5, -0.2, -1.0, 0.1, 0.6, 0.0])
    q, dq = expert.posture_rad.copy(), np.zeros(7)
    np.testing.assert_allclose(expert.torques(q, dq, np.zeros(3)), expert.model.gravity(q), atol=1e-12)
    # joint 4 within the zone of its upper limit: the null-space torque pushes it away from the limit
    q_near = q.copy()
    q_near[3] = expert.q_upper_rad[3] - 0.05
    push = expert.limit_push_rad(q_near)
    assert push[3] == pytest.approx(-(expert.gains.limit_zone_rad - 0.05)) and np.count_nonzero(push) == 1


def test_the_action_is_a_function_of_the_observation_alone():
    """What DAgger needs: an expert that never saw the episode's reset answers every observation as
    the one that ran it, on flat and goal-dict observations alike."""
    for obs_mode in ("flat", "goal_dict"):
        env = gym.make(
            "IiwaReachRL-v0",
            goal_sampling="random",
            obs_mode=obs_mode,
            deadlines=[0.5, 1.0],
            obs_error_scale_m=0.01 if obs_mode == "flat" else None,
        )
        driver, fresh = GoalImpedance(env), GoalImpedance(env)
        obs, info = env.reset(seed=4)
        driver.reset(obs, info)
        assert_observation_alone_decides(env, driver, fresh, obs, steps=100)
        env.close()


def test_the_expert_reaches_random_goals_within_the_speed_limits_on_the_training_env():
    """Seeds of the 100 measured on IiwaReachRL-v0 (1000-1099: all reached, peak speed 0.91 of the limits)."""
    env = gym.make("IiwaReachRL-v0", goal_sampling="random")
    expert = GoalImpedance(env)
    assert unwrapped(env).actuation.has_background_torques
    for seed in (1000, 1001, 1002):
        result = run_episode(env, expert, seed=seed)
        assert result.success, (seed, result.deadline_errors_m)
        assert max(result.deadline_errors_m) < 5e-3
        assert max(result.peak_speed_fraction) < 1.0 and result.clipped_fraction == 0.0
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"stiffness_npm": 0.0}, "stiffness_npm must be a number > 0"),
        ({"posture_damping_nmsprad": -1.0}, "posture_damping_nmsprad must be a number >= 0"),
        ({"limit_zone_rad": float("nan")}, "limit_zone_rad"),
    ],
)
def test_bad_gains_are_a_clear_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GoalImpedanceGains(**kwargs)


def test_a_bad_posture_is_a_clear_value_error():
    env = gym.make("IiwaReach-v0")
    with pytest.raises(ValueError, match="posture_rad"):
        GoalImpedance(env, posture_rad=[0.0] * 6)
