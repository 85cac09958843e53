"""The three laws on pose goals: the 6-D error and reference against Pinocchio and finite differences,
and closed-loop episodes on the iiwa (nominal and robust at its rated payload) and on a 6-joint arm."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest

import iiwa_env  # noqa: F401
from baselines import make_controller, make_policy
from baselines.control import laws, pose_branch
from baselines.control.cartesian_plan import CartesianPlan
from baselines.control.controllers import JOINT_PATH_SPEED_FRACTION, goal_posture
from baselines.control.ik import solve_ik
from baselines.control.trajectory import QUINTIC_PEAK_RATE
from baselines.evaluation.episode import run_episode
from iiwa_env.robots import ROBOTS, RobotModel

DEADLINES_S = (3.0, 6.0)


def test_task_error_is_pinocchio_log6_in_world_axes(model):
    """(p_des - p, log3(R_des R^T)) equals the world-axes form of log6(oMee^-1 oMdes): its angular part
    rotated by R_ee, its linear part the position difference (a pure check of the error's frame)."""
    rng = np.random.default_rng(0)
    lower, upper = model.spec.position_limits
    for _ in range(10):
        q = rng.uniform(lower, upper)
        state = model.state(q, pose=True)
        desired = pin.SE3(pin.exp3(0.3 * rng.normal(size=3)) @ state.rotation_world_ee, rng.normal(size=3))
        error = laws.task_error(state, desired.translation, desired.rotation)
        placement = pin.SE3(state.rotation_world_ee, state.p_world_ee)
        angular_local = pin.log6(placement.inverse() * desired).angular
        np.testing.assert_allclose(error[3:], state.rotation_world_ee @ angular_local, atol=1e-12)
        np.testing.assert_allclose(error[:3], desired.translation - state.p_world_ee, atol=1e-15)
        assert state.jac.shape == (6, 7)


def test_pose_laws_return_gravity_at_zero_error_and_map_a_wrench_through_the_6d_jacobian(model):
    q = np.array([0.3, 0.6, -0.4, -1.2, 0.5, 0.8, 0.2])
    state = model.state(q, pose=True)
    zero6, zero7 = np.zeros(6), np.zeros(7)
    common = {"xdot_des": zero6, "cartesian_damping": np.full(6, 10.0), "joint_damping_gain": 0.0}
    tau = laws.cartesian_impedance(state, zero7, task_error=zero6, stiffness=np.full(6, 100.0), **common)
    np.testing.assert_allclose(tau, model.gravity(q), atol=1e-12)
    offset = np.array([0.0, 0.0, 0.0, 0.02, -0.01, 0.03])  # a pure rotation error [rad]
    stiffness = np.array([1e3, 1e3, 1e3, 50.0, 60.0, 70.0])
    tau = laws.cartesian_impedance(state, zero7, task_error=offset, stiffness=stiffness, **common)
    jac = pin.computeFrameJacobian(
        model.model, model.data, q, model.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    )
    np.testing.assert_allclose(tau - model.gravity(q), jac[3:].T @ (stiffness[3:] * offset[3:]), atol=1e-10)
    rates = laws.resolved_rate(
        state, zero7, task_error=zero6, xdot_des=zero6, task_gain=20.0, kd=np.ones(7), pinv_damping_m=0.01
    )
    np.testing.assert_allclose(rates, model.gravity(q), atol=1e-12)


@pytest.mark.parametrize("goal_sampling", ["fixed", "random"])
def test_pose_plan_reaches_the_goals_and_its_angular_velocity_is_the_derivative_of_its_orientation(goal_sampling):
    """The plan's orientation is the goal's at each deadline, and omega_des equals the finite difference
    log3(R(t + h) R(t - h)^T) / 2h, on straight segments and joint-path ones alike."""
    env = gym.make("IiwaPoseReach-v0", goal_sampling=goal_sampling)
    _, info = env.reset(seed=4)
    goals = info["goals"]
    model = RobotModel(ROBOTS["iiwa14"])
    q0 = np.zeros(7)

    def posture_at(q_from: np.ndarray, k: int) -> np.ndarray:
        return goal_posture(model, law="test", q_from=q_from, goal=goals[k], index=k, q_null=model.spec.q_null)

    plan = CartesianPlan(model, q0, goals, np.array(info["deadlines"]), posture_at, model.spec.q_null)
    for k, deadline in enumerate(info["deadlines"]):
        ref = plan.sample_pose(float(deadline))
        np.testing.assert_allclose(ref.p_des, goals[k, :3], atol=1e-6)  # the IK tolerance
        assert np.linalg.norm(pin.log3(ref.rotation_des.T @ pin.XYZQUATToSE3(goals[k]).rotation)) < 1e-6
    h = 1e-5
    for t_s in np.linspace(0.3, 9.7, 17):
        before, now, after = plan.sample_pose(t_s - h), plan.sample_pose(t_s), plan.sample_pose(t_s + h)
        finite_difference = pin.log3(after.rotation_des @ before.rotation_des.T) / (2 * h)
        np.testing.assert_allclose(now.omega_des, finite_difference, atol=1e-5 * max(1.0, np.abs(now.omega_des).max()))
        np.testing.assert_allclose(now.pdot_des, (after.p_des - before.p_des) / (2 * h), atol=1e-5)
    env.close()


def _episode(name: str, *, robot: str = "iiwa14", robust: bool = False, seed: int | None = None, **env_kwargs):
    return _episode_and_policy(name, robot=robot, robust=robust, seed=seed, **env_kwargs)[0]


def _episode_and_policy(name: str, *, robot: str, robust: bool = False, seed: int | None = None, **env_kwargs):
    env_kwargs.setdefault("deadlines", DEADLINES_S)
    env = gym.make(
        "ArmReach-v0", robot=robot, goal_type="pose", goal_sampling="fixed" if seed is None else "random", **env_kwargs
    )
    policy = make_policy(name, env, robust=robust)
    result = run_episode(env, policy, seed=seed)
    env.close()
    return result, policy


def _assert_clean(result, *, max_error_m: float = 1e-3, max_angle_rad: float = 0.01) -> None:
    assert result.success
    assert max(result.deadline_errors_m) < max_error_m, result.deadline_errors_m
    assert max(result.deadline_rotation_errors_rad) < max_angle_rad, result.deadline_rotation_errors_rad
    assert result.clipped_fraction == 0.0 and max(result.peak_speed_fraction) < 1.0 and result.at_limit_fraction == 0.0


@pytest.mark.parametrize("name", ["joint_pd_ik", "resolved_rate", "impedance"])
def test_each_law_reaches_the_default_pose_goals_on_the_iiwa(name):
    _assert_clean(_episode(name))


@pytest.mark.parametrize("name", ["resolved_rate", "impedance"])
def test_cartesian_laws_reach_pose_goals_on_a_six_joint_arm_without_a_null_space(name):
    controller = make_controller(name, robot="ur5", goal_type="pose")
    assert not controller.has_null_space and controller.gains.tracks_posture is False
    _assert_clean(_episode(name, robot="ur5", seed=2))


def test_six_joint_pose_plans_go_to_the_nearest_turn_of_each_joint():
    """Random pose goal 1035 on the UR5 (default deadlines): its first IK solution has joint 1 at 5.81 rad,
    a detour of 2 pi from -0.47 rad that ran joint 4 to 1.15x its speed limit."""
    result, policy = _episode_and_policy("joint_pd_ik", robot="ur5", seed=1035, deadlines=(5.0, 10.0))
    _assert_clean(result)
    assert np.all(np.abs(np.diff(policy.controller.joint_plan.points, axis=0)) < np.pi + 1e-9)


def test_six_joint_pose_line_needing_joint_speed_takes_the_joint_path():
    """Random pose goal 1024 on the UR5: a straight segment passes near the wrist singularity (joints 4
    and 6 aligned), where the impedance, with no null space to leave it by, ran joint 4 to 1.38x its limit."""
    result, policy = _episode_and_policy("impedance", robot="ur5", seed=1024, deadlines=(5.0, 10.0))
    _assert_clean(result)
    assert "too fast" in policy.controller.ee_plan.line_verdicts


def test_nearest_turn_keeps_the_pose_and_stays_inside_the_limits():
    model = RobotModel(ROBOTS["ur5"])
    lower, upper = model.spec.position_limits
    rng = np.random.default_rng(3)
    margin = np.deg2rad(5.0)
    shifted_joints = 0
    for _ in range(200):
        q, q_ref = rng.uniform(lower, upper), rng.uniform(lower, upper)
        turned = pose_branch.nearest_turn(model, q, q_ref=q_ref, margin_rad=margin)
        shifted_joints += int(np.sum(np.abs(turned - q) > 1.0))
        assert np.allclose(np.round((turned - q) / (2 * np.pi)) * 2 * np.pi, turned - q, atol=1e-12)
        assert np.all(turned >= lower) and np.all(turned <= upper)
        p0, r0 = model.fk_pose(q)
        p1, r1 = model.fk_pose(turned)
        assert np.allclose(p0, p1, atol=1e-12) and np.allclose(r0, r1, atol=1e-12)
        # No other turn inside the margin is nearer to q_ref.
        for k in (-1, 1):
            other = turned + k * 2 * np.pi
            inside = (other >= lower + margin) & (other <= upper - margin)
            assert np.all(~inside | (np.abs(other - q_ref) >= np.abs(turned - q_ref) - 1e-12))
    assert shifted_joints > 100


def test_robust_impedance_holds_the_rated_payload_on_pose_goals():
    _assert_clean(_episode("impedance", robust=True, seed=1, payload_mass=14.0))


def test_robust_impedance_with_the_rated_payload_is_not_braked_below_the_plans_speed():
    """Random pose goal 1104 with 14 kg: with the brake at half the speed limits, below the joint path's
    own speeds, the arm lagged the plan toward a singularity and ran joint 5 to 31x its limit."""
    result, policy = _episode_and_policy(
        "impedance", robot="iiwa14", robust=True, seed=1104, deadlines=(5.0, 10.0), payload_mass=14.0
    )
    _assert_clean(result)
    assert "straight" not in policy.controller.ee_plan.line_verdicts  # the joint paths were followed


def test_pose_plan_goes_to_a_nearer_goal_posture_when_the_joint_path_would_be_too_fast():
    """Random pose goal 1032: goal 2's first IK solution is 0.89 of a speed limit away along the joint path
    (resolved_rate clipped a torque there); the restarts find one within JOINT_PATH_SPEED_FRACTION."""
    result, policy = _episode_and_policy("resolved_rate", robot="iiwa14", seed=1032, deadlines=(5.0, 10.0))
    _assert_clean(result)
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
    result, policy = _episode_and_policy("impedance", robot="iiwa14", seed=1364, deadlines=(5.0, 10.0))
    _assert_clean(result)
    controller = policy.controller
    clearance = controller.spec_robot.limit_clearance_rad(controller.ee_plan.joint_waypoints[-1])
    assert np.min(clearance) >= np.deg2rad(5.0) - 1e-9


@pytest.mark.parametrize("robust", [False, True])
def test_a_fast_joint_path_cruises_within_the_speed_fraction(robust):
    """Random pose goal 1075: every IK solution of goal 2 reached without crossing a singularity needs joint 3
    at 0.95 of its limit as a quintic, past the laws' 0.8; resolved_rate clipped a torque there, and with 14 kg
    its robust variant ran joint 5 to 5x its limit. The segment cruises at JOINT_PATH_SPEED_FRACTION."""
    env_kwargs = {"payload_mass": 14.0} if robust else {}
    result, policy = _episode_and_policy(
        "resolved_rate", robot="iiwa14", robust=robust, seed=1075, deadlines=(5.0, 10.0), **env_kwargs
    )
    _assert_clean(result)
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


def test_pose_controller_rejects_position_goals_by_name():
    controller = make_controller("impedance", goal_type="pose")
    with pytest.raises(ValueError, match=r"goals must have shape \(n_goals, 7\)"):
        controller.reset(np.zeros(7), ROBOTS["iiwa14"].default_goals_m, [5.0, 10.0])
    with pytest.raises(ValueError, match="goal_type must be one of"):
        make_controller("impedance", goal_type="orientation")


def test_pose_branch_avoids_a_goal_posture_across_the_elbow_singularity():
    """Random pose goal 1040: goal 2's IK solution nearest to goal 1's posture is on the other elbow branch
    (q4 changes sign), so the joint path between them crosses q4 = 0, where the 6-D Jacobian is singular;
    the chosen one is reached without crossing, inside the limits."""
    env = gym.make("IiwaPoseReach-v0", goal_sampling="random")
    _, info = env.reset(seed=1040)
    env.close()
    model = RobotModel(ROBOTS["iiwa14"])
    spec, goals = model.spec, info["goals"]
    margin = np.deg2rad(5.0)
    q1 = pose_branch.pose_goal_posture(
        model, goal=goals[0], q_from=np.zeros(7), q_null=spec.q_null, margin_rad=margin, conditioned=True
    )
    nearest = solve_ik(model, goals[1], q_init=q1, q_null=spec.q_null).q
    path = q1 + np.linspace(0.0, 1.0, 21)[:, None] * (nearest - q1)
    assert np.sign(nearest[3]) != np.sign(q1[3]) and not pose_branch.well_conditioned(model, path)
    q2 = pose_branch.pose_goal_posture(
        model, goal=goals[1], q_from=q1, q_null=spec.q_null, margin_rad=margin, conditioned=True
    )
    assert pose_branch.well_conditioned(model, q1 + np.linspace(0.0, 1.0, 21)[:, None] * (q2 - q1))
    assert np.min(spec.limit_clearance_rad(q2)) >= margin - 1e-9
    result = solve_ik(model, goals[1], q_init=q2, q_null=spec.q_null, max_restarts=0)
    assert result.error < 1e-6 and result.rotation_error < 1e-6
