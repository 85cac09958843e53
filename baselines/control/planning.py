"""Joint-space motion planning among a scene's obstacles (OMPL, extra `plan`), and the goals' collision-free IK.

`JointPlanner.plan(q_from, q_to)` gives a path from a configuration to one of several whose every state keeps
each link `margin_m` from the obstacles (`iiwa_env.robots.collision.ArmCollision`, the hulls the env
measures) and stays `limit_margin_rad` inside the position limits: the straight edge where it is clear, else
OMPL's RRTConnect (or the asymptotically optimal RRT*), simplified by OMPL's shortcutting. Edges are checked
every `resolution_rad` of joint motion, so a link at the arm's reach (0.9 m on the iiwa) moves at most
resolution_rad * 0.9 m between checks: 0.9 cm at 0.01 rad, inside the 2 cm margin. OMPL's random numbers are
seeded before each search (`seed` plus the search's `attempt`), so the same problem gives the same path in any
process, as long as the search ends within its wall-time budget.

Where the search fails between two configurations deep among obstacles (one shelf cell to another: the way out of a
cell is a narrow passage in joint space), `plan(..., via_retreats=True)` searches again between their retreats:
each end effector moved in a straight line toward the arm's vertical axis, out of the cell (a shelf, a box or a
table's underside opens toward the arm), until the arm clears the scene by RETREAT_CLEARANCE_M; the search then
runs in the open, and the path is the way out, the searched path and the way in.

`clear_ik.collision_free_ik` gives a goal's few distinct IK solutions clear of the scene; `plan` takes them all as
goals and ends at whichever it reaches.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from baselines.control.linalg import damped_least_squares
from iiwa_env.robots import RobotModel
from iiwa_env.robots.collision import ArmCollision

INSTALL_HINT = 'the planner needs OMPL: pip install -e ".[plan]"'
PLANNERS = ("RRTConnect", "RRTstar")
HELD_RAD = 1e-3
"""How far a held joint may move along a path [rad] (OMPL's bounds need a width)."""
RETREAT_STEP_M = 0.01
"""A retreat's end-effector step along its line [m] (each solved by RETREAT_IK_ITERATIONS damped
Gauss-Newton steps from the previous configuration, so the arm stays on its branch)."""
RETREAT_MAX_M = 0.3
"""The longest retreat [m]: deeper than the families' cells (0.2-0.3 m)."""
RETREAT_CLEARANCE_M = 0.06
"""A retreat stops where every link clears the scene by this much [m]: out in the open."""
SHORTCUT_ATTEMPTS = 100
"""Random shortcuts tried on a path by `JointPlanner.shortened` (each costs an edge check, a few ms)."""
RETREAT_IK_ITERATIONS = 3
RETREAT_DAMPING_M = 0.01
"""lambda of the retreat's damped least squares dq = J^T (J J^T + lambda^2 I)^-1 e [m]."""


class PathNotFoundError(ValueError):
    """The search ended without a path within its budget (the ends themselves were clear)."""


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
        limit_margin_rad: the distance every state of a path keeps from the position limits, where its ends
            allow [rad].
        planner: "RRTConnect" (the first path found) or "RRTstar" (improves it until the time budget ends).
        time_limit_s: the planner's budget per path [s].
        resolution_rad: the largest joint motion between two checked states of an edge [rad].
        seed: OMPL's random seed (taken at the process's first plan).
    """

    model: RobotModel
    collision: ArmCollision
    margin_m: float = 0.02
    limit_margin_rad: float = 0.0
    planner: str = "RRTConnect"
    time_limit_s: float = 5.0
    resolution_rad: float = 0.01
    seed: int = 0
    planning_times_s: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        check_planner_settings(planner=self.planner, margin_m=self.margin_m, time_limit_s=self.time_limit_s)

    def plan(
        self,
        q_from: np.ndarray,
        q_to: np.ndarray,
        *,
        held: np.ndarray | None = None,
        attempt: int = 0,
        time_limit_s: float | None = None,
        via_retreats: bool = False,
    ) -> np.ndarray:
        """Waypoints (k, n) [rad] from q_from to q_to (both included), every edge clear of the scene; q_to may be
        several configurations (m, n), any one of which ends the path; the joints `held` (a mask (n,)) stay
        within HELD_RAD of q_from (the ends must hold them too); `attempt` > 0 searches again with another seed;
        `time_limit_s` overrides the budget for this search [s]. The straight edge to a goal is taken where it
        is clear. ValueError when an end is in collision, `PathNotFoundError` when no path is found within the
        budget. With `via_retreats` the search runs between the `retreat`s of q_from and of each q_to (see the
        module docstring): the path is q_from's way out, the path between the retreats' ends, and the way in to
        the q_to whose retreat it reached.

        The search runs backwards, from the q_to as start states to q_from as the goal, and the path is
        reversed: OMPL 2.0.0's Python `GoalStates(si)` refuses its SpaceInformation (a missing nanobind
        caster), while several start states are supported, and RRTConnect and RRT* grow their start tree from
        all of them."""
        q_goals = np.atleast_2d(np.asarray(q_to, dtype=np.float64))
        search = {"held": held, "attempt": attempt, "time_limit_s": time_limit_s}
        if via_retreats:
            return self._via_retreats(np.asarray(q_from, dtype=np.float64), q_goals, search)
        for name, q in (("q_from", q_from), *((f"q_to[{i}]", q) for i, q in enumerate(q_goals))):
            if not self.collision.is_free(q, self.margin_m):
                clearance = self.collision.clearance(q)
                raise ValueError(
                    f"{name} is within {self.margin_m} m of the scene ({clearance.link}: {clearance.distance_m:.3f} m)"
                )
        start = time.perf_counter()
        path = self._direct(q_from, q_goals)
        if path is None:
            setup, space = self._setup(np.vstack([q_from, q_goals]), held, attempt)
            budget_s = self.time_limit_s if time_limit_s is None else time_limit_s
            path = self._search(setup, space, q_from, q_goals, budget_s)
        self.planning_times_s.append(time.perf_counter() - start)
        return path

    def _via_retreats(self, q_from: np.ndarray, q_goals: np.ndarray, search: dict[str, Any]) -> np.ndarray:
        """`plan(..., via_retreats=True)`: the way out, the path between the retreats' ends, the way in."""
        way_out = self.retreat(q_from)
        ways_in = [self.retreat(q) for q in q_goals]
        middle = self.plan(way_out[-1], np.array([way[-1] for way in ways_in]), **search)
        reached = int(np.argmin([np.max(np.abs(way[-1] - middle[-1])) for way in ways_in]))
        path = np.vstack([way_out[:-1], middle, ways_in[reached][-2::-1]])
        return without_repeats(path)

    def retreat(self, q: np.ndarray) -> np.ndarray:
        """Configurations (k, n) [rad] from q whose end effector moves RETREAT_STEP_M at a time along the horizontal
        line toward the world's vertical axis (the arm's base), each edge clear and within the limits (less
        limit_margin_rad where q itself is), until every link clears the scene by RETREAT_CLEARANCE_M or RETREAT_MAX_M
        is gone; stopped before a blocked step (q alone, (1, n), where the first is). The straight edge to its last
        configuration where that is clear."""
        q = np.asarray(q, dtype=np.float64)
        lower, upper = self.model.spec.position_limits
        lower, upper = np.minimum(lower + self.limit_margin_rad, q), np.maximum(upper - self.limit_margin_rad, q)
        p_start = self.model.fk(q)
        away = -np.array([p_start[0], p_start[1], 0.0])
        if np.linalg.norm(away) < RETREAT_STEP_M:  # above the axis: no way toward it
            return q[None]
        away /= np.linalg.norm(away)
        path = [q]
        for k in range(1, round(RETREAT_MAX_M / RETREAT_STEP_M) + 1):
            q_next = path[-1]
            for _ in range(RETREAT_IK_ITERATIONS):
                p, jac = self.model.fk_and_jacobian(q_next)
                error_m = p_start + k * RETREAT_STEP_M * away - p
                q_next = q_next + damped_least_squares(jac, error_m, RETREAT_DAMPING_M**2)
            if np.any(q_next < lower) or np.any(q_next > upper) or not self._edge_free(path[-1], q_next):
                break
            path.append(q_next)
            if self.collision.is_free(q_next, RETREAT_CLEARANCE_M):
                break
        if len(path) == 1:  # the first step is blocked: no way out here
            return q[None]
        return np.array([q, path[-1]]) if self._edge_free(q, path[-1]) else np.array(path)

    def shortened(
        self, path: np.ndarray, cost: Callable[[np.ndarray], float], *, attempts: int = SHORTCUT_ATTEMPTS, seed: int = 0
    ) -> np.ndarray:
        """The path (k, n) [rad] shortcut under `cost` (a path's duration [s]; OMPL's simplifier shortens it in
        the joints' Euclidean length): `attempts` times, two points on it are joined by the straight edge where
        that is clear and lowers the cost. The points are, in turn, two drawn uniformly in max-norm arc length
        (cutting corners) and two vertices at least two apart (dropping the waypoints between). The ends, the
        held joints (a straight edge between two states keeps what both keep) and the limits (a box is convex)
        stay; seeded, so the same path gives the same result."""
        rng = np.random.default_rng(seed)
        path, path_cost = np.asarray(path, dtype=np.float64), cost(path)
        for draw in range(attempts):
            if len(path) < 3:
                break
            q_a, q_b, first, last = _shortcut_ends(path, rng, between_vertices=bool(draw % 2))
            if first >= last:
                continue
            candidate = np.vstack([path[: first + 1], q_a, q_b, path[last:]])
            candidate = without_repeats(candidate)
            candidate_cost = cost(candidate)
            if candidate_cost < path_cost and self._edge_free(q_a, q_b):
                path, path_cost = candidate, candidate_cost
        return path

    def _edge_free(self, q_a: np.ndarray, q_b: np.ndarray) -> bool:
        """Whether the straight edge q_a -> q_b clears the scene by margin_m at every resolution_rad of joint motion."""
        checks = int(np.ceil(np.max(np.abs(q_b - q_a)) / self.resolution_rad)) + 1
        return all(self.collision.is_free(q_a + s * (q_b - q_a), self.margin_m) for s in np.linspace(0, 1, checks))

    def _direct(self, q_from: np.ndarray, q_goals: np.ndarray) -> np.ndarray | None:
        """The straight edge to the nearest goal (in time at the speed limits) that is clear, or None."""
        for q in sorted(q_goals, key=lambda q: float(np.max(np.abs(q - q_from) / self.model.spec.velocity_limits))):
            if self._edge_free(q_from, q):
                return np.array([q_from, q])
        return None

    def _search(self, setup: Any, space: Any, q_from: np.ndarray, q_goals: np.ndarray, budget_s: float) -> np.ndarray:
        """OMPL's search and its simplified path, backwards from the goals (see `plan`)."""
        for q in q_goals:
            setup.addStartState(_state(space, q))
        setup.setGoalState(_state(space, q_from))
        solved = setup.solve(budget_s)
        if not setup.haveExactSolutionPath():
            raise PathNotFoundError(f"{self.planner} found no collision-free path in {budget_s:.3g} s ({solved})")
        setup.simplifySolution()
        path = setup.getSolutionPath()
        n = self.model.n_joints
        return np.array([_array(path.getState(i), n) for i in reversed(range(path.getStateCount()))])

    def _setup(self, q_ends: np.ndarray, held: np.ndarray | None, attempt: int) -> tuple[Any, Any]:
        """OMPL's SimpleSetup over the joint box (the limits less limit_margin_rad, widened to hold q_ends; the
        held joints within HELD_RAD of q_ends[0]), this scene's validity check and the edge resolution, with the
        planner; and its state space."""
        ob, og, ou = import_ompl()
        ou.setLogLevel(ou.LOG_NONE)  # a failure is plan's ValueError
        ou.RNG.setSeed(self.seed + 1 + attempt)  # > 0
        n = self.model.n_joints
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        lower, upper = self.model.spec.position_limits
        lower = np.minimum(lower + self.limit_margin_rad, q_ends.min(axis=0))
        upper = np.maximum(upper - self.limit_margin_rad, q_ends.max(axis=0))
        if held is not None:
            lower = np.where(held, q_ends[0] - HELD_RAD, lower)
            upper = np.where(held, q_ends[0] + HELD_RAD, upper)
        for j in range(n):
            bounds.setLow(j, float(lower[j]))
            bounds.setHigh(j, float(upper[j]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(lambda state: self.collision.is_free(_array(state, n), self.margin_m))
        info = setup.getSpaceInformation()
        info.setStateValidityCheckingResolution(self.resolution_rad / space.getMaximumExtent())
        setup.setPlanner(og.RRTConnect(info) if self.planner == "RRTConnect" else og.RRTstar(info))
        return setup, space


def without_repeats(path: np.ndarray) -> np.ndarray:
    """The path without its zero-length steps (a waypoint equal to the one before it)."""
    return path[np.r_[True, np.any(np.diff(path, axis=0) != 0.0, axis=1)]]


def _shortcut_ends(
    path: np.ndarray, rng: np.random.Generator, *, between_vertices: bool
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """A shortcut's two ends on the path and the vertices kept around it (path[: first + 1] before q_a,
    path[last:] after q_b): two vertices at least two apart, or two points drawn uniformly in max-norm arc
    length on different edges (first >= last where they fall on one edge: no shortcut)."""
    if between_vertices:
        i = int(rng.integers(0, len(path) - 2))
        j = int(rng.integers(i + 2, len(path)))
        return path[i], path[j], i, j
    arc = np.concatenate(([0.0], np.cumsum(np.abs(np.diff(path, axis=0)).max(axis=1))))
    ends = np.sort(rng.uniform(0.0, arc[-1], size=2))
    edges = np.clip(np.searchsorted(arc, ends, side="right") - 1, 0, len(path) - 2)
    fractions = (ends - arc[edges]) / np.maximum(arc[edges + 1] - arc[edges], 1e-12)
    q_a, q_b = (path[e] + f * (path[e + 1] - path[e]) for e, f in zip(edges, fractions, strict=True))
    return q_a, q_b, int(edges[0]), int(edges[1]) + (edges[1] > edges[0])


def check_planner_settings(*, planner: str, margin_m: float, time_limit_s: float) -> None:
    """ValueError naming the setting that is out of range."""
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
    if not margin_m >= 0:
        raise ValueError(f"margin_m must be a clearance >= 0 [m], got {margin_m}")
    if not time_limit_s > 0:
        raise ValueError(f"time_limit_s must be > 0, got {time_limit_s}")


def _state(space: Any, q: np.ndarray) -> Any:
    state = space.allocState()
    for j, value in enumerate(np.asarray(q, dtype=np.float64).tolist()):
        state[j] = value
    return state


def _array(state: Any, n: int) -> np.ndarray:
    return np.array([state[j] for j in range(n)])
