"""`SimulatedRobot`: the robot interface over one of the project's engines, so a robot loop runs without the
robot (the arm's own gravity compensation included, as a torque-controlled arm's firmware adds it).

The robot's clock advances by one control period per `write`; the torque written is held for the period's
physics steps, with the robot's own g(q) (from the arm's Pinocchio model, the robot's model of itself) added at
each step where `gravity_by_robot`. `plant` simulates another arm's URDF than the one the robot's model and the
controller use (a robot whose model is wrong).
"""

from __future__ import annotations

import numpy as np

from baselines.robot.loop import RobotSample
from iiwa_env import validation
from iiwa_env.engines import make_sim
from iiwa_env.robots import RobotModel, RobotSpec, resolve_robot
from iiwa_env.world import PHYSICS_DT_S, PHYSICS_HZ


class SimulatedRobot:
    """A simulated arm behind the `Robot` interface.

    Args:
        robot: the arm (a `RobotSpec` or a name of `iiwa_env.robots.ROBOTS`): its model compensates gravity.
        control_freq: the robot's cycle rate [Hz], a divisor of the physics rate.
        backend: "pybullet" or "mujoco".
        gravity_by_robot: add the robot's own g(q) to every torque written.
        reports_velocity: put dq in each sample (False: q only, as KUKA FRI).
        plant: the arm simulated, when not `robot` (same joints).
        q0: the start posture [rad] (default: the arm's `q_start`).
    """

    def __init__(
        self,
        robot: RobotSpec | str = "iiwa14",
        *,
        control_freq: int = 1000,
        backend: str = "pybullet",
        gravity_by_robot: bool = True,
        reports_velocity: bool = True,
        plant: RobotSpec | str | None = None,
        q0: np.ndarray | None = None,
    ) -> None:
        self.spec = resolve_robot(robot)
        freq = validation.integer(
            "control_freq", control_freq, f"a divisor of {PHYSICS_HZ} Hz", lambda f: f > 0 and PHYSICS_HZ % f == 0
        )
        self.substeps = PHYSICS_HZ // freq
        self.model = RobotModel(self.spec)
        self.gravity_by_robot = validation.flag("gravity_by_robot", gravity_by_robot)
        self.reports_velocity = validation.flag("reports_velocity", reports_velocity)
        plant_spec = self.spec if plant is None else resolve_robot(plant)
        if plant_spec.n_joints != self.spec.n_joints:
            raise ValueError(f"plant must have {self.spec.n_joints} joints like robot, got {plant_spec.n_joints}")
        self.sim = make_sim(backend, plant_spec)
        q_start = np.array(self.spec.q_start if q0 is None else q0, dtype=np.float64)
        self.sim.reset_state(q_start, np.zeros(self.spec.n_joints))
        self.t_s = 0.0
        self.stopped = False
        self.last_tau_nm = np.zeros(self.spec.n_joints)

    def read(self) -> RobotSample:
        """The state now, on the robot's clock."""
        q, dq = self.sim.joint_state()
        return RobotSample(t_s=self.t_s, q_rad=q, dq_radps=dq if self.reports_velocity else None)

    def write(self, tau_nm: np.ndarray) -> None:
        """Hold tau_nm [N m] (plus the robot's g(q) at each physics step) for one control period."""
        if self.stopped:
            raise RuntimeError("the simulated robot was stopped: no torque is taken after stop()")
        tau = np.asarray(tau_nm, dtype=np.float64)
        for _ in range(self.substeps):
            q, _ = self.sim.joint_state()
            self.sim.step(tau + self.model.gravity(q) if self.gravity_by_robot else tau)
        self.last_tau_nm = tau.copy()
        self.t_s += self.substeps * PHYSICS_DT_S

    def stop(self) -> None:
        """End torque control: the arm is held where it is (as a real arm's brakes would)."""
        self.stopped = True

    def close(self) -> None:
        self.sim.close()
