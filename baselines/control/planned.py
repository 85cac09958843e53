"""The planner baseline: joint PD along a collision-free joint path through the goals (`planned_joint_pd`).

At each reset, a few collision-free IK solutions of every goal are found, the nearest first, those within the
margin pushed clear (`clear_ik.collision_free_ik`), OMPL plans a path from the previous goal's to whichever it
reaches (`planning.JointPlanner`), shortcut in its flying time, and the path's waypoint-to-waypoint steps are
timed so that each asks the same fraction of its speed budget (PATH_SPEED_FRACTION of the limits) and its
acceleration budget (from PATH_LAG_RAD and the tracker's gains; each step a `cruise_blend`, which cruises between
short ramps) and the segment arrives at its deadline, or later where that would ask for more than MAX_PATH_LOAD
times the budget. The joint PD law
tracks the result, with critically damped inertia-weighted gains (`gains_for_timing`). Without a scene it is
`joint_pd_ik`'s plan with those gains. Where the search finds no path, it searches again between the ends' retreats
(`JointPlanner.plan(..., via_retreats=True)`: out of a shelf's cell toward the arm, across in the open, in to the
goal). Where a goal has no collision-free IK solution or no path is found in the budget, the arm holds its posture
through that segment (`fallbacks` says why). The scene comes with `use_scene` (the scripted policy passes the
reset's `info["scene"]`) or the `scene=` keyword.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from baselines.control.clear_ik import collision_free_ik
from baselines.control.controllers import LIMIT_MARGIN_RAD, JointPDOnIK
from baselines.control.gains import JointPDGains
from baselines.control.planning import JointPlanner, PathNotFoundError, check_planner_settings
from baselines.control.trajectory import QUINTIC_PEAK_RATE, WaypointPlan
from iiwa_env.robots import RobotSpec
from iiwa_env.scenes import Scene, scene_from_data

PATH_SPEED_FRACTION = 0.5
"""The planned path's joints are timed for at most this fraction of their speed limits where the deadline allows."""
GOAL_CANDIDATES = 4
"""Collision-free IK solutions of a goal the planner may end at (the one it reaches first ends the path)."""
MAX_PATH_LOAD = 0.8 / PATH_SPEED_FRACTION
"""The planned path's joints never ask for more than 0.8 of their speed limits (under the floor's 0.9): a path
that would need more arrives after its deadline."""
TIGHT_MARGIN_M = 0.012
TIGHT_LIMIT_MARGIN_RAD = float(np.deg2rad(1.0))
"""Where a goal has no path at the planner's margins, the clearance and the limit margin tried next [m, rad]: the
shelves' lower cells pass only within 2 cm of a board; 1.2 cm stays outside the floor's 1 cm."""
REPLANS = 3
"""Searches a goal's path may take again while the path found is too long for its deadline."""
GOAL_BUDGET_FACTOR = 4.0
"""A goal's IK and searches, at every margin, stop after this many times the per-search budget (at each of the
two margins a search, then one via the retreats)."""
TRACKING_BANDWIDTH_FRACTION = 0.25
"""The tracker's bandwidth as a fraction of the one designed for the loop's timing (`gains_for_timing`)."""
CRUISE_RAMP_FRACTION = 0.25
"""Each waypoint step is a `cruise_blend` whose ramps take this fraction of its time at each end: it peaks at
CRUISE_PEAK_RATE |step| / T in speed, against a quintic's 1.875, and at CRUISE_PEAK_ACCEL |step| / T^2."""
CRUISE_PEAK_RATE = 1.0 / (1.0 - CRUISE_RAMP_FRACTION)
CRUISE_PEAK_ACCEL = QUINTIC_PEAK_RATE * CRUISE_PEAK_RATE / CRUISE_RAMP_FRACTION
PATH_LAG_RAD = 0.01
"""The quasi-static lag M_jj a_j / kp_j of the joint PD that a waypoint step's peak acceleration a_j may ask for,
M_jj the larger of the step's two ends [rad]; where the deadline allows."""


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
        self.planners: tuple[JointPlanner, ...] = ()  # the margins tried in turn
        self.scene: Scene | None = None
        self.fallbacks: list[str] = []  # why a goal's segment holds the arm, in the last plan
        self._free_joints: np.ndarray | None = None
        self.use_scene(scene)

    def use_scene(self, scene: Any, floor: bool = True) -> None:
        """Plan among `scene`'s obstacles from the next reset on, and with `floor` keep clear of them as
        every law does (a `Scene`, its dict, or None: free space)."""
        self.scene = None if scene is None else scene_from_data(scene)
        super().use_scene(self.scene, floor)
        if self.scene is not None and not self.planners:  # the floor's collision model, pointed at each scene
            collision, times_s = self._avoidance_built.collision, []
            self.planners = tuple(
                JointPlanner(
                    self.model,
                    collision,
                    **{**self._planner_settings, "margin_m": margin_m},
                    limit_margin_rad=limit_margin_rad,
                    planning_times_s=times_s,
                )
                for margin_m, limit_margin_rad in (
                    (self._planner_settings["margin_m"], LIMIT_MARGIN_RAD),
                    (min(TIGHT_MARGIN_M, self._planner_settings["margin_m"]), TIGHT_LIMIT_MARGIN_RAD),
                )
            )

    @property
    def planning_times_s(self) -> list[float]:
        """Every path's planning time so far [s]."""
        return self.planners[0].planning_times_s if self.planners else []

    def gains_for_timing(self) -> JointPDGains:
        """Inertia-weighted, critically damped joint PD (kd = w, kp = w^2 / 4) at TRACKING_BANDWIDTH_FRACTION of
        the bandwidth designed for this timing: the report's joint gains leave joint 3 at a damping ratio of
        0.2-0.3, which rings by centimetres after a detour's fast steps; the designed bandwidth itself asks for
        more torque than the limits near an obstacle."""
        self.timing.check_designable(self.name)
        w = TRACKING_BANDWIDTH_FRACTION * self.timing.velocity_bandwidth_per_s
        return JointPDGains(kp=np.full(self.n_joints, w * w / 4.0), kd=np.full(self.n_joints, w), inertia_weighted=True)

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        if self.scene is None:
            super().plan(q0, goals, deadlines_s)
            return
        times, points, ramps, q_from, t_from = [0.0], [q0], [], q0, 0.0
        self.fallbacks = []
        for k, goal in enumerate(goals):
            path = self._path(q_from, goal, k, deadlines_s[k] - t_from)
            steps_s = self._step_durations_s(path, deadlines_s[k] - t_from)
            times += (t_from + np.cumsum(steps_s)).tolist()
            ramps += (CRUISE_RAMP_FRACTION * steps_s).tolist()
            points += list(path[1:])
            q_from, t_from = path[-1], times[-1]
        self.joint_plan = WaypointPlan(np.array(times), np.array(points), np.array(ramps))

    def _step_durations_s(self, path: np.ndarray, duration_s: float) -> np.ndarray:
        """The waypoint steps' durations [s] (cruise blends), filling duration_s where the limits allow, with every step
        loaded alike. With s_k and a_k the least durations within the speed budget (PATH_SPEED_FRACTION of the
        limits) and the acceleration budget (kp_j PATH_LAG_RAD / M_jj, or kp_j PATH_LAG_RAD for inertia-weighted
        gains, whose kp is in 1/s^2): T_k = max(s_k / r, a_k / sqrt(r)) at the one load r (peak speed over its
        budget) where the T_k fill duration_s, or at MAX_PATH_LOAD where that is not enough: the path then
        arrives after its deadline instead of asking for speeds the floor would cap. Speed scales as 1/T and
        acceleration as 1/T^2, so scaling every step alike would overload the short ones."""
        steps = np.abs(np.diff(path, axis=0))
        if not np.any(steps):  # a path that stays put: the arm holds its posture for the segment
            return np.full(len(steps), max(duration_s, self.timing.control_dt_s) / len(steps))
        speed_s = (CRUISE_PEAK_RATE * steps / (PATH_SPEED_FRACTION * self.dq_max)).max(axis=1)
        accel_budget = PATH_LAG_RAD * self.gains.kp
        if not self.gains.inertia_weighted:
            inertia = np.array([np.diag(self.model.state(q, jacobian=False, mass=True).mass) for q in path])
            accel_budget = accel_budget / np.maximum(inertia[:-1], inertia[1:])
        accel_s = np.sqrt(CRUISE_PEAK_ACCEL * steps / accel_budget).max(axis=1)

        def durations_at(load: float) -> np.ndarray:
            return np.maximum(speed_s / load, accel_s / np.sqrt(load))

        if duration_s <= 0.0 or durations_at(MAX_PATH_LOAD).sum() >= duration_s:
            return durations_at(MAX_PATH_LOAD)
        low, high = -20.0, float(np.log(MAX_PATH_LOAD))  # log of the load; the sum falls as the load grows
        for _ in range(60):
            middle = 0.5 * (low + high)
            low, high = (middle, high) if durations_at(np.exp(middle)).sum() > duration_s else (low, middle)
        durations_s = durations_at(np.exp(high))
        return durations_s * (duration_s / durations_s.sum())

    def _quickest_path(
        self,
        planner: JointPlanner,
        q_from: np.ndarray,
        q_goals: np.ndarray,
        *,
        held: Any,
        duration_s: float,
        until_s: float,
    ) -> np.ndarray:
        """The quickest path of up to 1 + REPLANS searches, another only while the quickest cannot be flown in
        duration_s within MAX_PATH_LOAD and the goal's budget (until the perf_counter time until_s) lasts;
        the first search's ValueError when it finds none."""
        best = self._shortened(
            planner, planner.plan(q_from, q_goals, held=held, time_limit_s=_budget_s(planner, until_s))
        )
        best_s = self._path_duration_s(best)
        for attempt in range(1, REPLANS + 1):
            if best_s <= duration_s or until_s - time.perf_counter() <= 0.0:
                break
            try:
                path = planner.plan(
                    q_from, q_goals, held=held, attempt=attempt, time_limit_s=_budget_s(planner, until_s)
                )
            except ValueError:
                break
            path = self._shortened(planner, path, seed=attempt)
            path_s = self._path_duration_s(path)
            best, best_s = (path, path_s) if path_s < best_s else (best, best_s)
        return best

    def _path_duration_s(self, path: np.ndarray) -> float:
        """The least time the path can be flown in within MAX_PATH_LOAD [s]."""
        return float(self._step_durations_s(path, 0.0).sum())

    def _shortened(self, planner: JointPlanner, path: np.ndarray, seed: int = 0) -> np.ndarray:
        """The path shortcut in its flying time (`JointPlanner.shortened`): OMPL shortens in joint length,
        while a waypoint costs a stop and a joint's time is its step over its speed limit."""
        return planner.shortened(path, self._path_duration_s, seed=seed)

    def _held_joints(self, goal: np.ndarray) -> np.ndarray | None:
        """The joints a position goal leaves free, which the path then holds: those whose axis passes through
        the end-effector point (a zero column of the position Jacobian in three random postures; a random
        value of the iiwa's joint 7 alone can ask for seconds of rotation). None for a pose goal."""
        if goal.shape != (3,):
            return None
        if self._free_joints is None:
            postures = np.random.default_rng(0).uniform(*self.model.spec.position_limits, size=(3, self.n_joints))
            columns = np.array([np.linalg.norm(self.model.jacobian(q), axis=0) for q in postures])
            self._free_joints = np.all(columns < 1e-9, axis=0)
        return self._free_joints

    def _path(self, q_from: np.ndarray, goal: np.ndarray, index: int, duration_s: float) -> np.ndarray:
        """Waypoints from q_from to a collision-free IK solution of `goal`, at the planners' margins in turn
        (`_paths_at`): the first path that can be flown in duration_s [s] within MAX_PATH_LOAD, else the quickest
        found. Where none is found, the arm holds q_from (the deadline is missed clear of the scene; driving the
        blocked straight path into the floor pushed links to within millimetres and over the speed limits), with
        the reasons kept in `fallbacks`."""
        held = self._held_joints(goal)
        reasons, until_s = [], time.perf_counter() + GOAL_BUDGET_FACTOR * self._planner_settings["time_limit_s"]
        best, best_s = None, np.inf
        for planner in self.planners:
            if until_s - time.perf_counter() <= 0.0:
                reasons.append("the goal's planning budget is spent")
                break
            for path in self._paths_at(
                planner, q_from, goal, held=held, duration_s=duration_s, until_s=until_s, reasons=reasons
            ):
                path_s = self._path_duration_s(path)
                best, best_s = (path, path_s) if path_s < best_s else (best, best_s)
            if best_s <= duration_s:
                break
        if best is not None:
            return best
        self.fallbacks.append(f"goal {index}: " + "; ".join(reasons))
        return np.array([q_from, q_from])

    def _paths_at(
        self,
        planner: JointPlanner,
        q_from: np.ndarray,
        goal: np.ndarray,
        *,
        held: Any,
        duration_s: float,
        until_s: float,
        reasons: list[str],
    ) -> Iterator[np.ndarray]:
        """The path found at one planner's margins: the quickest of its searches (`_quickest_path`), or where they
        find none and the budget lasts, the search between the retreats; why each failed goes to `reasons`."""
        try:
            q_goals = collision_free_ik(
                self.model,
                planner.collision,
                goal,
                q_init=q_from,
                q_null=self.q_null,
                margin_m=planner.margin_m,
                limit_margin_rad=planner.limit_margin_rad,
                count=GOAL_CANDIDATES,
                held=held,
            )
            yield self._quickest_path(planner, q_from, q_goals, held=held, duration_s=duration_s, until_s=until_s)
            return
        except ValueError as error:
            reasons.append(f"at {planner.margin_m} m: {error}")
            if not isinstance(error, PathNotFoundError) or until_s - time.perf_counter() <= 0.0:
                return  # no IK solution, an end within the margin, or no budget left
        try:
            path = planner.plan(q_from, q_goals, held=held, time_limit_s=_budget_s(planner, until_s), via_retreats=True)
            yield self._shortened(planner, path)
        except ValueError as error:
            reasons.append(f"at {planner.margin_m} m via the retreats: {error}")


def _budget_s(planner: JointPlanner, until_s: float) -> float:
    """The search budget [s]: the planner's own, cut to what is left until the perf_counter time until_s."""
    return max(min(planner.time_limit_s, until_s - time.perf_counter()), 1e-3)
