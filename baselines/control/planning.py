"""Joint-space motion planning among a scene's obstacles (OMPL, extra `plan`), and the goals' collision-free IK.

`JointPlanner.plan(q_from, q_to)` asks OMPL for a path between two configurations whose every state keeps
each link `margin_m` from the obstacles (`iiwa_env.robots.collision.ArmCollision`, the hulls the env
measures) and stays within the position limits, with RRTConnect (or the asymptotically optimal RRT*),
simplified by OMPL's shortcutting. Edges are checked every `resolution_rad` of joint motion, so a link at
the arm's reach (0.9 m on the iiwa) moves at most resolution_rad * 0.9 m between checks: 0.9 cm at 0.01
rad, inside the 2 cm margin. OMPL's random numbers take their seed once per process, before the first sample: a
process that plans the same episodes in the same order plans the same paths (a resumed or parallel run may not).

`collision_free_ik` solves a goal's IK from restarts until the solution clears the scene too.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from baselines.control.ik import solve_ik
from iiwa_env.robots import RobotModel
from iiwa_env.robots.collision import ArmCollision

INSTALL_HINT = 'the planner needs OMPL: pip install -e ".[plan]"'
PLANNERS = ("RRTConnect", "RRTstar")
IK_ATTEMPTS = 200
"""IK restarts tried for a goal before saying no collision-free solution was found."""


def import_ompl() -> tuple[Any, Any, Any]:
    """(ompl.base, ompl.geometric, ompl.util), or an ImportError naming the extra."""
    try:
        import ompl.base as ob
        import ompl.geometric as og
        import ompl.util as ou
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error
    return ob, og, ou


@dataclass
class JointPlanner:
    """Paths between configurations of `model`'s arm clear of `collision`'s scene (see the module docstring).

    Args:
        margin_m: the clearance every state of a path keeps [m].
        planner: "RRTConnect" (the first path found) or "RRTstar" (improves it until the time budget ends).
        time_limit_s: the planner's budget per path [s].
        resolution_rad: the largest joint motion between two checked states of an edge [rad].
        seed: OMPL's random seed (taken at the process's first plan).
    """

    model: RobotModel
    collision: ArmCollision
    margin_m: float = 0.02
    planner: str = "RRTConnect"
    time_limit_s: float = 5.0
    resolution_rad: float = 0.01
    seed: int = 0
    planning_times_s: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        check_planner_settings(planner=self.planner, margin_m=self.margin_m, time_limit_s=self.time_limit_s)

    def plan(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """Waypoints (k, n) [rad] from q_from to q_to (both included), every edge clear of the scene; ValueError
        when an end is in collision or no path is found within the budget."""
        for name, q in (("q_from", q_from), ("q_to", q_to)):
            if not self.collision.is_free(q, self.margin_m):
                clearance = self.collision.clearance(q)
                raise ValueError(
                    f"{name} is within {self.margin_m} m of the scene ({clearance.link}: {clearance.distance_m:.3f} m)"
                )
        ob, og, ou = import_ompl()
        ou.setLogLevel(ou.LOG_NONE)  # a failure is this method's ValueError
        ou.RNG.setSeed(self.seed + 1)  # > 0; OMPL takes it once per process, before its first sample
        n = self.model.n_joints
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        lower, upper = self.model.spec.position_limits
        for j in range(n):
            bounds.setLow(j, float(lower[j]))
            bounds.setHigh(j, float(upper[j]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(lambda state: self.collision.is_free(_array(state, n), self.margin_m))
        info = setup.getSpaceInformation()
        info.setStateValidityCheckingResolution(self.resolution_rad / space.getMaximumExtent())
        setup.setStartAndGoalStates(_state(space, q_from), _state(space, q_to))
        setup.setPlanner(og.RRTConnect(info) if self.planner == "RRTConnect" else og.RRTstar(info))
        start = time.perf_counter()
        solved = setup.solve(self.time_limit_s)
        if not setup.haveExactSolutionPath():
            raise ValueError(f"{self.planner} found no collision-free path in {self.time_limit_s} s ({solved})")
        setup.simplifySolution()
        self.planning_times_s.append(time.perf_counter() - start)
        path = setup.getSolutionPath()
        return np.array([_array(path.getState(i), n) for i in range(path.getStateCount())])


def check_planner_settings(*, planner: str, margin_m: float, time_limit_s: float) -> None:
    """ValueError naming the setting that is out of range."""
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
    if not margin_m >= 0:
        raise ValueError(f"margin_m must be a clearance >= 0 [m], got {margin_m}")
    if not time_limit_s > 0:
        raise ValueError(f"time_limit_s must be > 0, got {time_limit_s}")


def collision_free_ik(
    model: RobotModel,
    collision: ArmCollision,
    goal: np.ndarray,
    *,
    q_init: np.ndarray,
    q_null: np.ndarray,
    margin_m: float,
) -> np.ndarray:
    """An IK solution of `goal` (a position (3,) or pose (7,)) within the limits that clears the scene by margin_m
    [m]: from q_init first, then from seeded random restarts; ValueError when none of IK_ATTEMPTS does."""
    for attempt in range(IK_ATTEMPTS):  # the posture term only first: it pulls every restart to one posture
        result = solve_ik(model, goal, q_init=q_init, q_null=None if attempt else q_null, seed=attempt, max_restarts=0)
        if result.converged and collision.is_free(result.q, margin_m):
            return result.q
        q_init = np.random.default_rng(attempt).uniform(*model.spec.position_limits)
    raise ValueError(f"no collision-free IK solution of goal {np.round(goal, 3).tolist()} in {IK_ATTEMPTS} attempts")


def _state(space: Any, q: np.ndarray) -> Any:
    state = space.allocState()
    for j, value in enumerate(np.asarray(q, dtype=np.float64).tolist()):
        state[j] = value
    return state


def _array(state: Any, n: int) -> np.ndarray:
    return np.array([state[j] for j in range(n)])
