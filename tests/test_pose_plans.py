"""Pose plans on random goals that once went wrong on the iiwa: each test names the seed, what the earlier
rule did there and the rule that fixed it (nearer goal postures, restarts off the limits, cruising joint
paths, the robust impedance's brake at the rated payload)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401
from baselines.control import pose_branch
from baselines.control.controllers import JOINT_PATH_SPEED_FRACTION
from baselines.control.trajectory import QUINTIC_PEAK_RATE
from tests.pose_episodes import assert_clean, episode, episode_and_policy


def test_robust_impedance_holds_the_rated_payload_on_pose_goals():
    assert_clean(episode("impedance", robust=True, seed=1, payload_mass=14.0))


def test_robust_impedance_with_the_rated_payload_is_not_braked_below_the_plans_speed():
    """Random pose goal 1104 with 14 kg: with the brake at half the speed limits, below the joint path's
    own speeds, the arm lagged the plan toward a singularity and ran joint 5 to 31x its limit."""
    result, policy = episode_and_policy(
        "impedance", robot="iiwa14", robust=True, seed=1104, deadlines=(5.0, 10.0), payload_mass=14.0
    )
    assert_clean(result)
    assert "straight" not in policy.controller.ee_plan.line_verdicts  # the joint paths were followed


def test_pose_plan_goes_to_a_nearer_goal_posture_when_the_joint_path_would_be_too_fast():
    """Random pose goal 1032: goal 2's first IK solution is 0.89 of a speed limit away along the joint path
    (resolved_rate clipped a torque there); the restarts find one within JOINT_PATH_SPEED_FRACTION."""
    result, policy = episode_and_policy("resolved_rate", robot="iiwa14", seed=1032, deadlines=(5.0, 10.0))
    assert_clean(result)
    controller = policy.controller
    waypoints, goals = controller.ee_plan.joint_waypoints, result_goals(seed=1032)
    margin = np.deg2rad(5.0)
    first = pose_branch.pose_goal_posture(
        controller.model,
        goal=goals[1],
        q_from=waypoints[1],
        q_null=controller.q_null,
        margin_rad=margin,
        conditioned=True,
    )
    peak_fraction = QUINTIC_PEAK_RATE / 5.0  # per second of travel, over the 5 s segment
    assert pose_branch.travel_s(controller.model, waypoints[1], first) * peak_fraction > 0.85
    for k, verdict in enumerate(controller.ee_plan.line_verdicts):
        if verdict != "straight":
            travel = pose_branch.travel_s(controller.model, waypoints[k], waypoints[k + 1])
            assert travel * peak_fraction <= JOINT_PATH_SPEED_FRACTION + 1e-12


def test_pose_branch_restarts_until_a_solution_clears_the_limits():
    """Random pose goal 1364: none of the first 24 restarts found a solution of goal 2 both inside the
    margin and reached without crossing a singularity, and the plan put joint 6 on its limit for 3.3 % of
    the episode; about one restart in nine finds one (the first at restart 34)."""
    result, policy = episode_and_policy("impedance", robot="iiwa14", seed=1364, deadlines=(5.0, 10.0))
    assert_clean(result)
    controller = policy.controller
    clearance = controller.spec_robot.limit_clearance_rad(controller.ee_plan.joint_waypoints[-1])
    assert np.min(clearance) >= np.deg2rad(5.0) - 1e-9


@pytest.mark.parametrize("robust", [False, True])
def test_a_fast_joint_path_cruises_within_the_speed_fraction(robust):
    """Random pose goal 1075: every IK solution of goal 2 reached without crossing a singularity needs joint 3
    at 0.95 of its limit as a quintic, past the laws' 0.8; resolved_rate clipped a torque there, and with 14 kg
    its robust variant ran joint 5 to 5x its limit. The segment cruises at JOINT_PATH_SPEED_FRACTION."""
    env_kwargs = {"payload_mass": 14.0} if robust else {}
    result, policy = episode_and_policy(
        "resolved_rate", robot="iiwa14", robust=robust, seed=1075, deadlines=(5.0, 10.0), **env_kwargs
    )
    assert_clean(result)
    controller = policy.controller
    plan = controller.ee_plan.joint_plan
    assert plan.ramps_s[1] > 0.0
    speeds = [np.abs(plan.sample(t)[1]) / controller.dq_max for t in np.linspace(5.0, 10.0, 501)]
    assert np.max(speeds) <= JOINT_PATH_SPEED_FRACTION + 1e-9
    step = np.abs(np.diff(controller.ee_plan.joint_waypoints[1:], axis=0)[0]) / controller.dq_max
    assert QUINTIC_PEAK_RATE * np.max(step) / 5.0 > 0.9  # the quintic would have been this fast


def result_goals(*, seed: int) -> np.ndarray:
    """The random pose goals of an IiwaPoseReach-v0 episode."""
    env = gym.make("IiwaPoseReach-v0", goal_sampling="random")
    _, info = env.reset(seed=seed)
    env.close()
    return info["goals"]
