"""Reaching goals on a robot through the loop, measured from the robot's own end-effector pose.

`reach_goals` runs one episode: the loop from the measured posture, and at each deadline the distance from the
goal to the end effector the robot reports (a Franka arm's O_T_EE: the robot's kinematics, not the model's).
`random_goals` draws an episode's goals as the envs do (`iiwa_env.goals`), from the arm's home posture.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from baselines.robot.loop import Robot, RobotLoop, SafetyLimits
from iiwa_env import rotations
from iiwa_env.goals import GoalRegion, sample_goals
from iiwa_env.robots import RobotModel, RobotSpec

HELD_AFTER_S = 0.5
"""`reach_goals` measures the end effector again this long after the loop stopped [s]: the robot holds it."""


class PoseReportingRobot(Robot, Protocol):
    """A robot that reports its end effector's pose in its base frame, and how many commands arrived."""

    def ee_pose(self) -> np.ndarray:
        """The end effector's pose in the last sample, 4x4."""
        ...

    def control_success_rate(self) -> float:
        """The share of recent commands the robot received in time."""
        ...


@dataclass
class ReachRun:
    """What one episode measured: each deadline's position error [m] (and angle [rad] for pose goals) from the
    robot's own end-effector pose, the loop's timing summary and the robot's command success rate."""

    deadline_errors_m: list[float] = field(default_factory=list)
    deadline_angles_rad: list[float] = field(default_factory=list)
    timing: dict[str, float] = field(default_factory=dict)
    control_success_rate: float = 1.0

    def success(self, tolerance_m: float = 0.01, tolerance_rad: float = 0.05) -> bool:
        """Every deadline within tolerance_m (and tolerance_rad for pose goals)."""
        within = len(self.deadline_errors_m) > 0 and max(self.deadline_errors_m) <= tolerance_m
        return within and all(angle <= tolerance_rad for angle in self.deadline_angles_rad)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def reach_goals(
    robot: PoseReportingRobot,
    controller: Any,
    limits: SafetyLimits,
    *,
    goals: np.ndarray,
    deadlines_s: np.ndarray,
    period_s: float,
) -> ReachRun:
    """One episode on `robot`: the loop to each deadline in turn, the robot's end-effector error there, then
    the robot stopped (holding the last goal). The loop's `SafetyStopError` (and the robot's own errors)
    propagate after the robot is stopped."""
    goals, deadlines_s = np.atleast_2d(np.asarray(goals, dtype=np.float64)), np.asarray(deadlines_s, dtype=np.float64)
    loop = RobotLoop(controller, robot, limits, period_s=period_s)
    run = ReachRun()
    loop.start(goals, deadlines_s)
    try:
        for goal, deadline_s in zip(goals, deadlines_s, strict=True):
            loop.run_until(float(deadline_s))
            pose = robot.ee_pose()
            run.deadline_errors_m.append(float(np.linalg.norm(pose[:3, 3] - goal[:3])))
            if goal.shape[0] == 7:
                angle = rotations.angle_rad(rotations.from_matrix(pose[:3, :3]), goal[3:])
                run.deadline_angles_rad.append(float(angle))
        run.control_success_rate = robot.control_success_rate()
    finally:
        robot.stop()
    run.timing = loop.timing.summary()
    return run


def random_goals(spec: RobotSpec, *, seed: int, n_goals: int = 2, goal_type: str = "position") -> np.ndarray:
    """An episode's goals as the envs draw them for `seed` (`iiwa_env.goals.sample_goals` in the arm's goal
    region), the first after the end effector at the arm's home posture `q_start`."""
    model = RobotModel(spec)
    return sample_goals(
        model,
        GoalRegion.of(model.reach_sphere),
        np.random.default_rng(seed),
        p_world_start=model.fk(np.asarray(spec.q_start)),
        n_goals=n_goals,
        goal_type=goal_type,
    )
