"""The robust expert (experts.RobustGoalImpedance) and its stateful feature (features.RobustTerms): the payload
PyBullet carries against the estimate, the rated payload held where the nominal spring sags, the action
linear in the feature, one estimate through training and scoring, and clear errors."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401
from baselines.evaluation.episode import run_episode
from baselines.policies.estimates import CompensationEstimate
from baselines.policies.experts import GoalImpedance, RobustGoalImpedance, RobustGoalImpedanceGains
from baselines.policies.features import RobustTerms

ROBUST_RL = {
    "control_freq": 1000,
    "gravity_compensation": False,
    "background_damping": 0.0,
    "action_scale": 1.0,
    "goal_sampling": "random",
}
"""IiwaReachRL-v0 as the robust expert and its learner use it: 1 kHz, full-range torques, no background torques."""
RATED = {"payload_mass": 14.0, "joint_friction": 1.0, "action_delay": 3}


class NominalGravity(RobustGoalImpedance):
    """The same law with the nominal arm's g(q) where the estimate's compensation was."""

    def __call__(self, obs):
        q, _ = self.obs_layout.joint_state(obs)
        self.estimate.torque_nm = self.model.gravity(q)
        return GoalImpedance.__call__(self, obs)


def test_the_expert_holds_the_rated_payload_where_the_nominal_spring_sags():
    """PyBullet carries 14 kg and 1 N m of friction the model lacks, with 3 ms of delay; the estimate finds
    the mass, and the arm ends on the goals, while the same law on the nominal g(q) sags past 1 cm."""
    env = gym.make("IiwaReachRL-v0", **ROBUST_RL, **RATED)
    robust = RobustGoalImpedance(env)
    nominal = NominalGravity(env, estimate=CompensationEstimate(env, loop_delay_s=0.003))
    for seed in (1000, 1001):
        held = run_episode(env, robust, seed=seed)
        assert held.success and max(held.deadline_errors_m) < 1e-3, held.deadline_errors_m
        assert max(held.peak_speed_fraction) < 1.0
        assert robust.estimate.payload_kg == pytest.approx(14.0, abs=0.5)
        sagged = run_episode(env, nominal, seed=seed)
        assert max(sagged.deadline_errors_m) > 0.01, sagged.deadline_errors_m
    env.close()


def test_the_experts_action_is_linear_in_the_feature_joint_by_joint():
    """action_j = [comp_j + K spring_j - D vel_j + k_post post_j + k_limit push_j - D_j dq_j] / tau_max_j, from
    the feature's terms alone, wherever the action is not clipped."""
    env = gym.make("IiwaReachRL-v0", **ROBUST_RL, payload_mass=8.0, joint_friction=0.5)
    feature = RobustTerms(env)
    expert = RobustGoalImpedance(env, estimate=feature.estimate)
    g = expert.gains
    n, size = 7, env.unwrapped.obs_layout.size
    tau_max = np.asarray(env.unwrapped.spec_robot.torque_limits)
    obs, _ = env.reset(seed=3)
    feature.reset()
    checked = 0
    for _ in range(1500):
        terms = feature(obs)[size:].astype(np.float64).reshape(7, n)
        action = expert(obs)
        _, spring, velocity, posture, push, dq, compensation = terms
        torque = g.stiffness_npm * spring - g.damping_nspm * velocity + g.posture_stiffness_nmprad * posture
        torque += g.limit_stiffness_nmprad * push - np.asarray(g.joint_damping_nmsprad) * dq
        predicted = compensation + torque / tau_max
        inside = np.abs(predicted) < 1.0
        np.testing.assert_allclose(action[inside], predicted[inside], atol=2e-5)
        checked += int(inside.sum())
        feature.applied(action)
        obs, *_ = env.step(action)
    assert checked > 1500 * 6  # hardly any clipping: the comparison ran on nearly every joint and step
    assert np.abs(compensation).max() > 0.05  # and with the payload carried, not on a zero term
    env.close()


def test_one_estimate_serves_the_feature_in_an_env_wrapper_and_in_a_bound_agent(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.learning.agents import load_agent
    from baselines.learning.dagger import train_dagger
    from baselines.learning.feature_envs import FeatureObservation
    from tests.dagger_runs import tiny_dagger

    short = {**ROBUST_RL, "deadlines": [0.2, 0.4], "payload_mass": 5.0, "action_delay": 2}
    config, learner = tiny_dagger("robust_goal_impedance", "robust_terms", short, tmp_path)
    scoring = gym.make("IiwaReachRL-v0", **short)
    bound = load_agent(tmp_path).bind(scoring)
    wrapped = FeatureObservation(gym.make("IiwaReachRL-v0", **short), RobustTerms(gym.make("IiwaReachRL-v0", **short)))
    alone = CompensationEstimate(wrapped, loop_delay_s=0.003)  # the wrapper's estimate, run by hand
    size = wrapped.unwrapped.obs_layout.size
    obs, info = scoring.reset(seed=7)
    seen, _ = wrapped.reset(seed=7)
    bound.reset(obs, info)
    learner.reset(obs, info)
    alone.reset()
    for _ in range(300):
        action = bound(obs)
        expected = learner.act(learner.seen(obs))
        learner.feature.applied(action)  # both estimates told the same action, so they stay equal
        # the bound agent acts through the numpy actor, the learner through torch: float32 sums in another
        # order, within 5e-6 of each other (tests/test_agents.py)
        np.testing.assert_allclose(action, expected, atol=5e-6, rtol=0)
        np.testing.assert_allclose(seen[-7:], alone.update(seen[:size]) / alone.actuation.tau_max_nm, atol=1e-6)
        alone.applied(action)
        obs, *_ = scoring.step(action)
        seen, *_ = wrapped.step(action)
    assert alone.payload_kg > 0.5  # the estimate moved: the comparison tracked real state
    slower = {**short, "control_freq": 500}
    train_dagger("IiwaReachRL-v0", slower, replace(config, episodes_per_round=1), tmp_path / "500", log=print)
    with pytest.raises(ValueError, match="must be scored at the 500 Hz it was trained at, env runs at 1000 Hz"):
        load_agent(tmp_path / "500").bind(scoring)
    for env in (scoring, wrapped):
        env.close()


def test_bad_robust_arguments_are_clear_value_errors():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.learning.dagger import make_expert
    from baselines.learning.feature_envs import FeatureVecEnv

    with pytest.raises(ValueError, match="env must have no background torques"):
        RobustGoalImpedance(gym.make("IiwaReachRL-v0"))
    env = gym.make("IiwaReachRL-v0", **ROBUST_RL)
    with pytest.raises(ValueError, match="joint_damping_nmsprad must be"):
        RobustGoalImpedance(env, RobustGoalImpedanceGains(joint_damping_nmsprad=(1.0, 2.0)))
    with pytest.raises(ValueError, match="loop_delay_s must be a delay in seconds"):
        RobustGoalImpedanceGains(loop_delay_s=-0.001)
    with pytest.raises(ValueError, match="obs_feature must be 'robust_terms' for the robust_goal_impedance expert"):
        make_expert("robust_goal_impedance", env, feature=None)
    with pytest.raises(ValueError, match="obs_feature 'robust_terms' tracks each episode"):
        FeatureVecEnv(DummyVecEnv([lambda: gym.make("IiwaReachRL-v0", **ROBUST_RL)]), RobustTerms(env))
    env.close()
