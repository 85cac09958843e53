"""The planner baseline: OMPL's paths clear of the scene (checked by distances, not the planner's own test),
and planned_joint_pd reaching goals in a scene without contact."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401  (registers the ids)
from baselines import make_controller, make_policy
from baselines.control.clear_ik import DISTINCT_RAD, PUSH_EXTRA_M, collision_free_ik, pushed_clear
from baselines.control.ik import solve_ik
from baselines.control.planned import CRUISE_PEAK_RATE, MAX_PATH_LOAD, PATH_SPEED_FRACTION
from baselines.control.planning import HELD_RAD, RETREAT_CLEARANCE_M, RETREAT_MAX_M, JointPlanner
from baselines.evaluation.episode import run_episode
from iiwa_env.robots import IIWA14, RobotModel
from iiwa_env.robots.collision import ArmCollision
from iiwa_env.scenes import draw_family, scene_from_data

pytest.importorskip("ompl")


def _shelf() -> tuple[RobotModel, ArmCollision, np.ndarray]:
    """The arm, a small bookshelf, and a goal in the middle of its upper cell [m]."""
    model = RobotModel(IIWA14)
    scene = draw_family("bookshelf_small", np.random.default_rng(2), reach_m=0.9, shoulder_z_m=0.36)
    return model, ArmCollision(model, scene), np.array(scene.goal_zones[-1].centre_m)


def test_a_planned_path_keeps_its_margin_everywhere_along_it() -> None:
    model, collision, goal = _shelf()
    margin_rad = float(np.deg2rad(5.0))
    held = np.arange(7) == 6  # the flange's axis passes through the end-effector point
    q_goals = collision_free_ik(
        model,
        collision,
        goal,
        q_init=IIWA14.q_start,
        q_null=IIWA14.q_null,
        margin_m=0.02,
        limit_margin_rad=margin_rad,
        count=4,
        held=held,
    )
    assert len(q_goals) == 4  # distinct solutions, each on the goal, clear, inside the margin, q7 held
    assert min(np.abs(a - b).max() for a, b in itertools.combinations(q_goals, 2)) > DISTINCT_RAD
    for q in q_goals:
        assert np.linalg.norm(model.fk(q) - goal) < 1e-5 and collision.is_free(q, 0.02)
        assert np.min(IIWA14.limit_clearance_rad(q)) >= margin_rad - 1e-9 and q[6] == IIWA14.q_start[6]
    planner = JointPlanner(model, collision, margin_m=0.02, limit_margin_rad=margin_rad)
    path = planner.plan(IIWA14.q_start, q_goals, held=held)
    assert len(path) > 2  # the straight edge is blocked here: OMPL's search found this path
    assert np.array_equal(path[0], IIWA14.q_start) and any(np.allclose(path[-1], q) for q in q_goals)
    assert np.ptp(path[:, 6]) <= HELD_RAD + 1e-12
    lower, upper = IIWA14.position_limits
    worst = np.inf
    for a, b in itertools.pairwise(path):
        for s in np.linspace(0.0, 1.0, max(2, int(np.abs(b - a).max() / 0.005) + 1)):
            q = a + s * (b - a)
            assert np.all(q >= lower + margin_rad - 1e-9) and np.all(q <= upper - margin_rad + 1e-9)
            worst = min(worst, collision.clearance(q).distance_m)
    assert worst > 0.01  # the 2 cm margin, less what an edge can move between its checks
    assert len(planner.planning_times_s) == 1 and planner.planning_times_s[0] > 0.0


def _assert_clear_along(collision: ArmCollision, path: np.ndarray, clearance_m: float) -> None:
    """Every state of every edge, every 0.005 rad, farther than clearance_m from the scene (coal's distances)."""
    for a, b in itertools.pairwise(path):
        for s in np.linspace(0.0, 1.0, max(2, int(np.abs(b - a).max() / 0.005) + 1)):
            assert collision.clearance(a + s * (b - a)).distance_m > clearance_m


def test_a_retreat_leaves_the_cell_on_a_straight_line_toward_the_arm() -> None:
    model, collision, goal = _shelf()
    held = np.arange(7) == 6
    q_cell = collision_free_ik(
        model, collision, goal, q_init=IIWA14.q_start, q_null=IIWA14.q_null, margin_m=0.02, held=held
    )[0]
    assert not collision.is_free(q_cell, RETREAT_CLEARANCE_M)  # in the cell: within 6 cm of a board
    planner = JointPlanner(model, collision, margin_m=0.02)
    way_out = planner.retreat(q_cell)
    assert np.array_equal(way_out[0], q_cell) and len(way_out) >= 2
    p_cell, p_out = model.fk(q_cell), model.fk(way_out[-1])
    toward_axis = -np.array([p_cell[0], p_cell[1], 0.0]) / np.linalg.norm(p_cell[:2])
    along_m = float((p_out - p_cell) @ toward_axis)
    assert 0.0 < along_m <= RETREAT_MAX_M + 1e-9
    assert np.linalg.norm(p_out - p_cell - along_m * toward_axis) < 1e-4  # on the line
    assert collision.clearance(way_out[-1]).distance_m >= RETREAT_CLEARANCE_M  # out in the open
    assert np.abs(way_out[:, 6] - q_cell[6]).max() < 1e-9  # the flange joint does not move the point
    _assert_clear_along(collision, way_out, 0.01)
    path = planner.plan(q_cell, np.array(IIWA14.q_start), held=held, via_retreats=True)
    assert np.array_equal(path[0], q_cell) and np.array_equal(path[1], way_out[-1])
    assert np.array_equal(path[-1], IIWA14.q_start)
    _assert_clear_along(collision, path, 0.01)


def test_a_retreat_blocked_at_its_first_step_stays_where_it_is() -> None:
    """The elbow at its limit, bent toward the base: the way toward the axis bends it further. q alone, not a
    zero-length step (which a path's timing cannot take)."""
    model = RobotModel(IIWA14)
    collision = ArmCollision(
        model, scene_from_data([{"type": "sphere", "centre_m": [-0.6, 0.0, 0.3], "radius_m": 0.05}])
    )
    q = np.array([0.0, 1.0, 0.0, IIWA14.position_limits[0, 3], 0.0, 0.5, 0.0])
    way_out = JointPlanner(model, collision, margin_m=0.02).retreat(q)
    assert way_out.shape == (1, 7) and np.array_equal(way_out[0], q)
    q[3] += 0.3  # off the limit, the same posture retreats
    assert len(JointPlanner(model, collision, margin_m=0.02).retreat(q)) == 2


def _max_norm_length(path: np.ndarray) -> float:
    return float(np.abs(np.diff(path, axis=0)).max(axis=1).sum())


def test_a_shortcut_path_is_shorter_in_its_cost_and_still_clear() -> None:
    """The planned path among the shelf's boards, shortcut in its max-norm length: the same ends and held
    joint, no longer in the cost, and clear along every edge (coal's distances, not the planner's test)."""
    model, collision, goal = _shelf()
    held = np.arange(7) == 6
    q_goals = collision_free_ik(
        model, collision, goal, q_init=IIWA14.q_start, q_null=IIWA14.q_null, margin_m=0.02, count=4, held=held
    )
    planner = JointPlanner(model, collision, margin_m=0.02)
    path = planner.plan(IIWA14.q_start, q_goals, held=held)
    short = planner.shortened(path, _max_norm_length)
    assert np.array_equal(short[0], path[0]) and np.array_equal(short[-1], path[-1])
    assert _max_norm_length(short) <= _max_norm_length(path)
    assert np.ptp(short[:, 6]) <= HELD_RAD + 1e-12
    _assert_clear_along(collision, short, 0.01)
    assert np.array_equal(planner.shortened(path, _max_norm_length), short)  # seeded


def test_a_detour_in_the_open_is_shortcut_to_the_straight_edge() -> None:
    model = RobotModel(IIWA14)
    collision = ArmCollision(
        model, scene_from_data([{"type": "sphere", "centre_m": [-0.8, 0.0, 1.6], "radius_m": 0.05}])
    )
    q_a, q_b = np.array(IIWA14.q_start), np.array(IIWA14.q_start) + np.array([0.6, 0.2, 0.0, -0.3, 0.0, 0.2, 0.0])
    detour = np.array([q_a, q_a + np.array([0.3, -0.4, 0.5, 0.2, 0.1, 0.0, 0.0]), q_b - 0.05, q_b])
    assert all(collision.is_free(q, 0.02) for q in detour)
    length = lambda path: float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())  # noqa: E731
    short = JointPlanner(model, collision, margin_m=0.02).shortened(detour, length)
    assert np.array_equal(short, np.array([q_a, q_b]))
    kept = JointPlanner(model, collision, margin_m=0.02).shortened(detour, lambda path: 0.0)
    assert np.array_equal(kept, detour)  # a shortcut must lower the cost, not tie it


def test_the_straight_edge_is_taken_where_it_is_clear() -> None:
    model, collision, goal = _shelf()
    q_goals = collision_free_ik(model, collision, goal, q_init=IIWA14.q_start, q_null=IIWA14.q_null, margin_m=0.02)
    near = q_goals[0] + np.array([0.02, -0.02, 0.0, 0.02, 0.0, -0.02, 0.0])
    assert collision.is_free(near, 0.02)
    path = JointPlanner(model, collision, margin_m=0.02).plan(near, q_goals)
    assert np.array_equal(path, np.array([near, q_goals[0]]))


def test_the_planner_says_why_it_cannot_plan() -> None:
    model, collision, goal = _shelf()
    with pytest.raises(ValueError, match="planner must be one of"):
        JointPlanner(model, collision, planner="PRM")
    inside = collision_free_ik(model, collision, goal, q_init=IIWA14.q_start, q_null=IIWA14.q_null, margin_m=0.0)
    with pytest.raises(ValueError, match=r"q_from is within 0\.5 m of the scene"):
        JointPlanner(model, collision, margin_m=0.5).plan(IIWA14.q_start, inside)
    inside_a_board = np.array(collision.scene.primitives[4].centre_m)  # the middle shelf board
    with pytest.raises(ValueError, match="no collision-free IK solution"):
        collision_free_ik(model, collision, inside_a_board, q_init=IIWA14.q_start, q_null=IIWA14.q_null, margin_m=0.02)


def test_a_solution_near_a_board_is_pushed_clear_without_leaving_the_goal() -> None:
    """The shelf's lower cell, 5 degrees inside the limits: IK solutions from random starts that pass within
    the 2 cm margin of a board, each pushed in the goal's null space. Those it returns are on the goal, clear by
    the margin (coal's distance), inside the limits' margin, the held joint unmoved; and it clears some. The
    goal's plain restarts find no clear solution; with the push, `collision_free_ik` does."""
    model, collision, _ = _shelf()
    goal = np.array(collision.scene.goal_zones[0].centre_m)
    held, margin_rad = np.arange(7) == 6, float(np.deg2rad(5.0))
    lower, upper = IIWA14.position_limits
    rng = np.random.default_rng(0)
    near_board, pushed = 0, []
    for seed in range(40):
        result = solve_ik(model, goal, q_init=rng.uniform(lower, upper), seed=seed, max_restarts=0)
        clearance_m = collision.clearance(result.q).distance_m
        if not result.converged or not 0.0 < clearance_m < 0.02:
            continue
        near_board += 1
        q = pushed_clear(model, collision, goal, result.q, margin_m=0.02, held=held, limit_margin_rad=margin_rad)
        if q is not None:
            pushed.append(q)
            assert q[6] == result.q[6] and np.linalg.norm(model.fk(q) - goal) < 1e-5
            assert collision.clearance(q).distance_m >= 0.02
            assert np.min(IIWA14.limit_clearance_rad(q)) >= margin_rad - 1e-9
    assert near_board >= 5 and len(pushed) >= 2, (near_board, len(pushed))
    assert max(collision.clearance(q).distance_m for q in pushed) >= 0.02 + 0.5 * PUSH_EXTRA_M
    settings = {"q_null": IIWA14.q_null, "margin_m": 0.02, "limit_margin_rad": margin_rad, "held": held}
    with pytest.raises(ValueError, match="no collision-free IK solution"):  # none of the plain restarts clears it
        collision_free_ik(model, collision, goal, q_init=IIWA14.q_start, push=False, **settings)
    q_goals = collision_free_ik(model, collision, goal, q_init=IIWA14.q_start, count=4, **settings)
    assert len(q_goals) >= 1
    for q in q_goals:
        assert np.linalg.norm(model.fk(q) - goal) < 1e-5 and collision.clearance(q).distance_m >= 0.02
        assert np.min(IIWA14.limit_clearance_rad(q)) >= margin_rad - 1e-9 and q[6] == IIWA14.q_start[6]


def test_the_path_is_timed_within_its_budgets() -> None:
    """Every waypoint step asks the same share of its speed budget where speed binds, the steps fill the
    segment where the limits allow, and a path too long for its segment arrives late instead of speeding."""
    env = gym.make("IiwaReach-v0", goal_sampling="random", scene="table")
    controller = make_policy("planned_joint_pd", env).controller
    env.close()
    path = np.array([[0.0] * 7, [1.0, 0.2, 0, 0, 0, 0, 0], [1.0, 0.2, 0.9, 0, 0, 0, 0], [1.005, 0.2, 0.9, 0, 0, 0, 0]])
    speed_share = (CRUISE_PEAK_RATE * np.abs(np.diff(path, axis=0)) / controller.dq_max).max(axis=1)
    for duration_s in (3.0, 6.0):
        steps_s = controller._step_durations_s(path, duration_s)
        assert np.isclose(steps_s.sum(), duration_s)
        loads = speed_share / steps_s
        assert np.allclose(loads[:2], loads[0]) and loads[2] < loads[0]  # the short step is acceleration-bound
    late_s = controller._step_durations_s(path, 0.5)
    assert late_s.sum() > 0.5
    assert np.max(speed_share / late_s) <= MAX_PATH_LOAD * PATH_SPEED_FRACTION + 1e-9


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


def test_a_goal_without_a_clear_solution_holds_the_arm_where_it_is() -> None:
    """A goal inside an obstacle has no collision-free IK solution: its segment holds the previous posture (no
    drive into the obstacle), and the next goal is planned from there."""
    goal_1, goal_2 = np.array([0.55, 0.0, 0.6]), np.array([0.3, 0.4, 0.6])
    scene = [{"type": "sphere", "centre_m": goal_1.tolist(), "radius_m": 0.12}]
    controller = make_controller("planned_joint_pd", robot="iiwa14", scene=scene)
    controller.reset(IIWA14.q_start, np.array([goal_1, goal_2]), np.array([5.0, 10.0]))
    assert len(controller.fallbacks) == 1 and controller.fallbacks[0].startswith("goal 0:")
    assert "no collision-free IK solution" in controller.fallbacks[0]
    for t_s in (0.0, 2.5, 5.0):
        q_ref, dq_ref = controller.reference_joints(t_s)
        np.testing.assert_array_equal(q_ref, IIWA14.q_start)
        assert not dq_ref.any()
    assert np.linalg.norm(controller.reference_ee(10.0) - goal_2) < 1e-5
    controller.reset(IIWA14.q_start, np.array([goal_2, goal_2]), np.array([5.0, 10.0]))
    assert controller.fallbacks == []  # each episode's own reasons
