"""The planner baseline: OMPL's paths clear of the scene (checked by distances, not the planner's own test),
and planned_joint_pd reaching goals in a scene without contact."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401  (registers the ids)
from baselines import make_policy
from baselines.control.planning import JointPlanner, collision_free_ik
from baselines.evaluation.episode import run_episode
from iiwa_env.robots import IIWA14, RobotModel
from iiwa_env.robots.collision import ArmCollision
from iiwa_env.scenes import draw_family

pytest.importorskip("ompl")


def _shelf() -> tuple[RobotModel, ArmCollision, np.ndarray]:
    """The arm, a small bookshelf, and a goal in the middle of its upper cell [m]."""
    model = RobotModel(IIWA14)
    scene = draw_family("bookshelf_small", np.random.default_rng(2), reach_m=0.9, shoulder_z_m=0.36)
    return model, ArmCollision(model, scene), np.array(scene.goal_zones[-1].centre_m)


def test_a_planned_path_keeps_its_margin_everywhere_along_it() -> None:
    model, collision, goal = _shelf()
    q_goal = collision_free_ik(model, collision, goal, q_init=IIWA14.q_start, q_null=IIWA14.q_null, margin_m=0.02)
    assert np.linalg.norm(model.fk(q_goal) - goal) < 1e-5
    planner = JointPlanner(model, collision, margin_m=0.02)
    path = planner.plan(IIWA14.q_start, q_goal)
    assert np.array_equal(path[0], IIWA14.q_start) and np.allclose(path[-1], q_goal)
    lower, upper = IIWA14.position_limits
    worst = np.inf
    for a, b in itertools.pairwise(path):
        for s in np.linspace(0.0, 1.0, max(2, int(np.abs(b - a).max() / 0.005) + 1)):
            q = a + s * (b - a)
            assert np.all(q >= lower) and np.all(q <= upper)
            worst = min(worst, collision.clearance(q).distance_m)
    assert worst > 0.01  # the 2 cm margin, less what an edge can move between its checks
    assert len(planner.planning_times_s) == 1 and planner.planning_times_s[0] > 0.0


def test_the_planner_says_why_it_cannot_plan() -> None:
    model, collision, goal = _shelf()
    with pytest.raises(ValueError, match="planner must be one of"):
        JointPlanner(model, collision, planner="PRM")
    inside = collision_free_ik(model, collision, goal, q_init=IIWA14.q_start, q_null=IIWA14.q_null, margin_m=0.0)
    with pytest.raises(ValueError, match=r"q_from is within 0\.5 m of the scene"):
        JointPlanner(model, collision, margin_m=0.5).plan(IIWA14.q_start, inside)


@pytest.mark.parametrize("family", ["table", "box"])
def test_planned_joint_pd_reaches_goals_in_a_scene_without_contact(family: str) -> None:
    env = gym.make("IiwaReach-v0", goal_sampling="random", scene=family)
    policy = make_policy("planned_joint_pd", env)
    results = [run_episode(env, policy, seed=seed) for seed in (1, 2)]
    env.close()
    for result in results:
        assert result.success and result.contact_fraction == 0.0
        assert result.min_clearance_m > 0.01
    assert policy.controller.planning_times_s  # it planned
