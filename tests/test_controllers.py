"""The env-free controllers: a plain PyBullet loop written here (no IiwaReachEnv, no observation, no
action) drives the arm to the report's goals; and `make_policy` is such a controller bound to the env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import CONTROLLERS, make_controller, make_policy
from iiwa_env.robots import IIWA14, REPORT_GOALS_M

DT_S = 1e-3
DEADLINES_S = (5.0, 10.0)


class PlainArm:
    """The iiwa in a PyBullet world of its own, set up by hand: the env's URDF with its file inertia,
    fixed base, gravity, no damping, default motors off, torques re-sent at every 1 ms step."""

    def __init__(self) -> None:
        self.client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.client.setGravity(0.0, 0.0, -9.81)
        self.client.setTimeStep(DT_S)
        self.arm = self.client.loadURDF(IIWA14.urdf_path, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        self.joints = list(range(self.client.getNumJoints(self.arm)))
        for link in [-1, *self.joints]:
            self.client.changeDynamics(self.arm, link, linearDamping=0.0, angularDamping=0.0)
            self.client.changeDynamics(self.arm, link, jointDamping=0.0)
        self.client.setJointMotorControlArray(
            self.arm, self.joints, pybullet.VELOCITY_CONTROL, forces=[0.0] * len(self.joints)
        )

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        states = self.client.getJointStates(self.arm, self.joints)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def gravity_nm(self, q: np.ndarray) -> np.ndarray:
        """PyBullet's own inverse dynamics at rest: what a robot's gravity compensation adds."""
        zeros = [0.0] * len(self.joints)
        return np.array(self.client.calculateInverseDynamics(self.arm, q.tolist(), zeros, zeros))

    def step(self, tau_nm: np.ndarray) -> None:
        self.client.setJointMotorControlArray(self.arm, self.joints, pybullet.TORQUE_CONTROL, forces=tau_nm.tolist())
        self.client.stepSimulation()

    def p_world_ee(self) -> np.ndarray:
        """Origin of the last link's frame, from PyBullet's forward kinematics."""
        return np.array(self.client.getLinkState(self.arm, self.joints[-1], computeForwardKinematics=True)[4])

    def close(self) -> None:
        self.client.disconnect()


PLAIN_LOOP_CASES = [
    *[(name, False, gravity_by_robot) for name in CONTROLLERS for gravity_by_robot in (False, True)],
    # robust under the robot's own gravity compensation: its observer must count that torque as applied
    *[(name, True, True) for name in CONTROLLERS],
]


@pytest.mark.parametrize(("name", "robust", "gravity_by_robot"), PLAIN_LOOP_CASES)
def test_a_controller_drives_a_plain_pybullet_arm_to_both_report_goals(name, robust, gravity_by_robot):
    arm = PlainArm()
    ctrl = make_controller(name, robot="iiwa14", control_freq=1000, robust=robust, gravity_by_robot=gravity_by_robot)
    q, dq = arm.state()
    goals = np.array(REPORT_GOALS_M)
    ctrl.reset(q, goals, DEADLINES_S)
    deadline_steps = {round(d / DT_S): i for i, d in enumerate(DEADLINES_S)}
    errors_m, peak_tau = {}, 0.0
    for k in range(max(deadline_steps)):
        q, dq = arm.state()
        tau_nm = ctrl.torque(k * DT_S, q, dq)
        if gravity_by_robot:
            tau_nm = tau_nm + arm.gravity_nm(q)
        peak_tau = max(peak_tau, float(np.max(np.abs(tau_nm) / IIWA14.torque_limits)))
        arm.step(tau_nm)
        if k + 1 in deadline_steps:
            errors_m[deadline_steps[k + 1]] = float(np.linalg.norm(arm.p_world_ee() - goals[deadline_steps[k + 1]]))
    arm.close()
    assert sorted(errors_m) == [0, 1]
    assert max(errors_m.values()) < 1e-3, errors_m
    assert peak_tau < 1.0  # within the datasheet torques: the loop never asked for more than the arm has


def test_gravity_by_robot_leaves_exactly_g_out():
    """At the same state, the torques with and without the robot's gravity compensation differ by g(q)."""
    rng = np.random.default_rng(7)
    goals = np.array(REPORT_GOALS_M)
    for name in CONTROLLERS:
        full, bare = make_controller(name), make_controller(name, gravity_by_robot=True)
        q0 = np.zeros(7)
        full.reset(q0, goals, DEADLINES_S)
        bare.reset(q0, goals, DEADLINES_S)
        for t_s in (0.3, 2.0, 7.5):
            q = rng.uniform(-0.5, 0.5, 7)
            dq = rng.uniform(-0.2, 0.2, 7)
            difference = full.torque(t_s, q, dq) - bare.torque(t_s, q, dq)
            np.testing.assert_allclose(difference, full.model.gravity(q), atol=1e-9)


@pytest.mark.parametrize("robust", [False, True])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_make_policy_is_the_controller_bound_to_the_env(name, robust):
    """The policy's actions are the controller's torques through the env's actuation, step for step."""
    env = gym.make("IiwaReach-v0", goal_sampling="random", payload_mass=5.0)
    policy = make_policy(name, env, robust=robust)
    ctrl = make_controller(name, robot="iiwa14", control_freq=1000, robust=robust)
    base = env.unwrapped
    obs, info = env.reset(seed=11)
    policy.reset(obs, info)
    q, dq = base.obs_layout.joint_state(obs)
    ctrl.reset(q, info["goals"], info["deadlines"], tau_before_nm=base.actuation.torque(np.zeros(7), q, dq))
    for _ in range(400):
        action = policy(obs)
        q, dq = base.obs_layout.joint_state(obs)
        time_left_s, goal_index = base.obs_layout.clock(obs)  # the time as the observation tells it
        t_s = float(info["deadlines"][goal_index]) - time_left_s
        expected = base.actuation.action(ctrl.command(t_s, q, dq), q, dq)
        ctrl.applied(base.actuation.torque(expected, q, dq))
        np.testing.assert_array_equal(action, expected)
        obs, *_ = env.step(action)
    env.close()


def test_make_controller_rejects_bad_arguments():
    with pytest.raises(ValueError, match="unknown policy 'lqr'"):
        make_controller("lqr")
    with pytest.raises(ValueError, match="control_freq must be a rate > 0 Hz"):
        make_controller("impedance", control_freq=0)
    with pytest.raises(ValueError, match="robot must be a RobotSpec or one of"):
        make_controller("impedance", robot="iiwa7")
    with pytest.raises(ValueError, match="gravity_by_robot must be True or False"):
        make_controller("impedance", gravity_by_robot="yes")
    with pytest.raises(ValueError, match=r"unknown gains \['kp'\]"):
        make_controller("impedance", kp=[1.0] * 7)
    with pytest.raises(ValueError, match="unstable"):
        make_controller("joint_pd_ik", kd=[1e5] * 7)
    with pytest.raises(RuntimeError, match="call reset"):
        make_controller("resolved_rate").torque(0.0, np.zeros(7), np.zeros(7))
