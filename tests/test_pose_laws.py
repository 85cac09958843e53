"""The three laws on pose goals: the 6-D error and reference against Pinocchio and finite differences,
closed-loop episodes on the iiwa's default goals and on a 6-joint arm, and the pose IK branch (the plans of
particular random goals: tests/test_pose_plans.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest

import iiwa_env  # noqa: F401
from baselines import make_controller
from baselines.control import laws, pose_branch
from baselines.control.cartesian_plan import CartesianPlan
from baselines.control.controllers import goal_posture
from baselines.control.ik import solve_ik
from iiwa_env.robots import ROBOTS, RobotModel
from tests.pose_episodes import assert_clean, episode, episode_and_policy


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


@pytest.mark.parametrize("name", ["joint_pd_ik", "resolved_rate", "impedance"])
def test_each_law_reaches_the_default_pose_goals_on_the_iiwa(name):
    assert_clean(episode(name))


@pytest.mark.parametrize("name", ["resolved_rate", "impedance"])
def test_cartesian_laws_reach_pose_goals_on_a_six_joint_arm_without_a_null_space(name):
    controller = make_controller(name, robot="ur5", goal_type="pose")
    assert not controller.has_null_space and controller.gains.tracks_posture is False
    assert_clean(episode(name, robot="ur5", seed=2))


def test_six_joint_pose_plans_go_to_the_nearest_turn_of_each_joint():
    """Random pose goal 1035 on the UR5 (default deadlines): its first IK solution has joint 1 at 5.81 rad,
    a detour of 2 pi from -0.47 rad that ran joint 4 to 1.15x its speed limit."""
    result, policy = episode_and_policy("joint_pd_ik", robot="ur5", seed=1035, deadlines=(5.0, 10.0))
    assert_clean(result)
    assert np.all(np.abs(np.diff(policy.controller.joint_plan.points, axis=0)) < np.pi + 1e-9)


def test_six_joint_pose_line_needing_joint_speed_takes_the_joint_path():
    """Random pose goal 1024 on the UR5: a straight segment passes near the wrist singularity (joints 4
    and 6 aligned), where the impedance, with no null space to leave it by, ran joint 4 to 1.38x its limit."""
    result, policy = episode_and_policy("impedance", robot="ur5", seed=1024, deadlines=(5.0, 10.0))
    assert_clean(result)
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
