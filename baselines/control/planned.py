"""The planner baseline: joint PD along a collision-free joint path through the goals (`planned_joint_pd`).

At each reset, every goal's IK solution is found clear of the scene (`planning.collision_free_ik`), OMPL plans a
path to it from the previous one (`planning.JointPlanner`), and the path's waypoints are timed so the segment
arrives at its deadline: each waypoint-to-waypoint quintic gets a share of the segment's time proportional to
its least duration within PATH_SPEED_FRACTION of the speed limits. The joint PD law of `joint_pd_ik` tracks
the result. Without a scene it is `joint_pd_ik` itself; a goal with no collision-free IK solution or no
path found in the budget falls back to joint_pd_ik's straight segment (`fallbacks` says why). The scene
comes with `use_scene` (the scripted policy passes the reset's `info["scene"]`) or the `scene=` keyword.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control.controllers import JointPDOnIK, goal_posture
from baselines.control.planning import JointPlanner, check_planner_settings, collision_free_ik
from baselines.control.trajectory import QUINTIC_PEAK_RATE, WaypointPlan
from iiwa_env.robots import RobotSpec
from iiwa_env.scenes import Scene, scene_from_data

PATH_SPEED_FRACTION = 0.5
"""The planned path's joints are timed for at most this fraction of their speed limits where the deadline allows."""


class PlannedJointPD(JointPDOnIK):
    """Joint PD along OMPL's collision-free path (see the module docstring).

    Args:
        scene: the obstacles (a `Scene` or its dict); None until `use_scene`.
        planner: "RRTConnect" or "RRTstar".
        margin_m: the clearance the path's every state keeps [m].
        time_limit_s: the planner's budget per path [s].
        options: `JointPDOnIK`'s keywords.
    """

    name = "planned_joint_pd"

    def __init__(
        self,
        robot: RobotSpec | str,
        *,
        scene: Any = None,
        planner: str = "RRTConnect",
        margin_m: float = 0.02,
        time_limit_s: float = 5.0,
        **options: Any,
    ) -> None:
        super().__init__(robot, **options)
        self._planner_settings = {"planner": planner, "margin_m": margin_m, "time_limit_s": time_limit_s}
        check_planner_settings(**self._planner_settings)
        self.planner: JointPlanner | None = None
        self.scene: Scene | None = None
        self.fallbacks: list[str] = []  # why a segment fell back to the straight path
        self.use_scene(scene)

    def use_scene(self, scene: Any, floor: bool = True) -> None:
        """Plan among `scene`'s obstacles from the next reset on, and with `floor` keep clear of them as
        every law does (a `Scene`, its dict, or None: free space)."""
        self.scene = None if scene is None else scene_from_data(scene)
        super().use_scene(self.scene, floor)
        if self.scene is not None and self.planner is None:  # the floor's collision model, pointed at each scene
            self.planner = JointPlanner(self.model, self._avoidance_built.collision, **self._planner_settings)

    @property
    def planning_times_s(self) -> list[float]:
        """Every path's planning time so far [s]."""
        return [] if self.planner is None else self.planner.planning_times_s

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        if self.scene is None:
            super().plan(q0, goals, deadlines_s)
            return
        times, points, q_from, t_from = [0.0], [q0], q0, 0.0
        for k, goal in enumerate(goals):
            path = self._path(q_from, goal, k)
            q_goal = path[-1]
            steps = np.abs(np.diff(path, axis=0)) / (PATH_SPEED_FRACTION * self.dq_max)
            least_s = QUINTIC_PEAK_RATE * steps.max(axis=1)
            shares = least_s / least_s.sum()
            times += (t_from + np.cumsum(shares) * (deadlines_s[k] - t_from)).tolist()
            points += list(path[1:])
            q_from, t_from = q_goal, float(deadlines_s[k])
        self.joint_plan = WaypointPlan(np.array(times), np.array(points))

    def _path(self, q_from: np.ndarray, goal: np.ndarray, index: int) -> np.ndarray:
        """Waypoints from q_from to a collision-free IK solution of `goal`; where there is none or no path is
        found, the straight joint path to `joint_pd_ik`'s solution (the episode then shows the contact), with
        the reason kept in `fallbacks`."""
        margin = self._planner_settings["margin_m"]
        try:
            q_goal = collision_free_ik(
                self.model, self.planner.collision, goal, q_init=q_from, q_null=self.q_null, margin_m=margin
            )
            return self.planner.plan(q_from, q_goal)
        except ValueError as error:
            self.fallbacks.append(str(error))
        q_goal = goal_posture(self.model, law=self.name, q_from=q_from, goal=goal, index=index, q_null=self.q_null)
        return np.array([q_from, q_goal])
