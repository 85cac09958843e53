"""A goal's IK solutions clear of a scene: restarts, each solution within the margin pushed clear in its null space.

`collision_free_ik` solves a goal's IK from restarts around the path's start until a few distinct solutions clear
the scene by a margin, the nearest first. Deep in a shelf's cell about one converged solution in a hundred clears
2 cm, while many more pass within millimetres of a board, so each solution within the margin is pushed away from
the boards without moving the end effector (`pushed_clear`): the repulsive task of the collision-aware laws, solved
to convergence at one goal instead of tracked.

The push is a two-level least squares over the joints free to move (the held ones stay):

    dq = J^+ e + N (J_d N)^+ (d_want - d - J_d J^+ e),   N = I - J^+ J,

e the goal's error and J its Jacobian (`ik_targets`), d and J_d the distances of the link-obstacle pairs nearer
than d_want = margin + PUSH_EXTRA_M and their rate Jacobian (`ArmCollision.near_pairs`, d_dot = J_d dq), both
pseudo-inverses damped: the goal first, the clearance in what it leaves free. A final IK solve from the pushed
configuration (no restarts) puts the end effector back on the goal to the solver's tolerance.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from baselines.control.ik import moved_inside_limits, solve_ik
from baselines.control.ik_steps import limited_step
from baselines.control.ik_targets import make_target
from baselines.control.linalg import damped_least_squares
from iiwa_env.robots import RobotModel
from iiwa_env.robots.collision import ArmCollision, NearPairs

IK_ATTEMPTS = 200
"""IK restarts tried for a goal before saying no collision-free solution was found."""
RESTART_SPREAD = 0.1
"""The IK restarts' neighbourhood of the path's start grows by this fraction of each joint's range per attempt."""
DISTINCT_RAD = 0.1
"""Two IK solutions closer than this in every joint count as one [rad]."""
PUSH_EXTRA_M = 0.01
"""The push aims this far beyond the margin [m], so the final IK solve's small move keeps the margin."""
PUSH_ITERATIONS = 30
PUSH_STEP_RAD = 0.05
"""The push's largest joint change per iteration [rad]: the distances are linearised at each step."""
PUSH_DAMPING_SQ = 1e-6
"""lambda^2 of the push's two damped pseudo-inverses [m^2, or m^2 and rad^2]."""


def collision_free_ik(
    model: RobotModel,
    collision: ArmCollision,
    goal: np.ndarray,
    *,
    q_init: np.ndarray,
    q_null: np.ndarray,
    margin_m: float,
    limit_margin_rad: float = 0.0,
    count: int = 1,
    held: np.ndarray | None = None,
    push: bool = True,
) -> np.ndarray:
    """Up to `count` IK solutions (k, n) [rad] of `goal` (a position (3,) or pose (7,)) at least limit_margin_rad
    inside the position limits (moved there on their IK branch) that clear the scene by margin_m [m], nearest to
    q_init first: from q_init, then from seeded restarts drawn around q_init over a widening neighbourhood
    (RESTART_SPREAD * attempt of each joint's range, the whole range from 1 / RESTART_SPREAD attempts on), so the
    paths to them are short; solutions within DISTINCT_RAD of one already found count once. With `push`, a
    solution within the margin is pushed clear (`pushed_clear`) instead of dropped. The joints `held` (a mask
    (n,), joints that do not move the goal) keep q_init's values. ValueError when none of IK_ATTEMPTS clears."""
    q_start = np.asarray(q_init, dtype=np.float64)
    settings = {"q_null": q_null, "margin_m": margin_m, "limit_margin_rad": limit_margin_rad, "held": held}
    found: list[np.ndarray] = []
    for q in _clear_solutions(model, collision, goal, q_start=q_start, push=push, **settings):
        if all(np.abs(q - q_found).max() > DISTINCT_RAD for q_found in found):
            found.append(q)
        if len(found) == count:
            break
    if not found:
        raise ValueError(
            f"no collision-free IK solution of goal {np.round(goal, 3).tolist()} in {IK_ATTEMPTS} attempts"
        )
    return np.array(found)


def _clear_solutions(
    model: RobotModel,
    collision: ArmCollision,
    goal: np.ndarray,
    *,
    q_start: np.ndarray,
    push: bool,
    **settings: Any,
) -> Iterator[np.ndarray]:
    """The restarts' solutions (see `collision_free_ik`) that clear the scene, with `push` each pushed clear."""
    rng = np.random.default_rng(0)
    lower, upper = model.spec.position_limits
    margin_m, limit_margin_rad, held = settings["margin_m"], settings["limit_margin_rad"], settings["held"]
    push_settings = {"margin_m": margin_m, "held": held, "limit_margin_rad": limit_margin_rad}
    q_init = q_start
    for attempt in range(IK_ATTEMPTS):  # the posture term only first: it pulls every restart to one posture
        q_null = None if attempt else settings["q_null"]
        result = solve_ik(model, goal, q_init=q_init, q_null=q_null, seed=attempt, max_restarts=0)
        q = _clear_solution(model, goal, result, held=held, q_start=q_start, limit_margin_rad=limit_margin_rad)
        if q is not None and not collision.is_free(q, margin_m):
            q = pushed_clear(model, collision, goal, q, **push_settings) if push else None
        if q is not None:
            yield q
        spread = min(RESTART_SPREAD * (attempt + 1), 1.0) * (upper - lower)
        q_init = np.clip(q_start + rng.uniform(-spread, spread), lower + limit_margin_rad, upper - limit_margin_rad)


def pushed_clear(
    model: RobotModel,
    collision: ArmCollision,
    goal: np.ndarray,
    q: np.ndarray,
    *,
    margin_m: float,
    held: np.ndarray | None = None,
    limit_margin_rad: float = 0.0,
) -> np.ndarray | None:
    """An IK solution q [rad] of `goal` moved in the goal's null space until every link clears the scene by
    margin_m + PUSH_EXTRA_M [m] or PUSH_ITERATIONS are spent (the module docstring's two-level step, at most
    PUSH_STEP_RAD per joint, inside the limits less limit_margin_rad; the `held` joints stay), then put back on
    the goal by IK from there; None where that does not converge, leaves the limits' margin or is not clear by
    margin_m."""
    target = make_target(model, goal)
    free = np.ones(model.n_joints, dtype=bool) if held is None else ~np.asarray(held, dtype=bool)
    lower, upper = model.spec.position_limits
    lower, upper = lower + limit_margin_rad, upper - limit_margin_rad
    want_m, q = margin_m + PUSH_EXTRA_M, np.array(q, dtype=np.float64)
    for _ in range(PUSH_ITERATIONS):
        near = collision.near_pairs(q, want_m)
        if not near.distance_m.size:
            break
        err, jac, _, _ = target.posture_residual(q)
        dq = clearing_step(jac, err, near, want_m=want_m, free=free)
        q = np.where(free, limited_step(q, dq, PUSH_STEP_RAD, lower, upper), q)
    result = solve_ik(model, goal, q_init=q, q_null=None, seed=0, max_restarts=0)
    q = _clear_solution(model, goal, result, held=held, q_start=q, limit_margin_rad=limit_margin_rad)
    return q if q is not None and collision.is_free(q, margin_m) else None


def clearing_step(jac: np.ndarray, err: np.ndarray, near: NearPairs, *, want_m: float, free: np.ndarray) -> np.ndarray:
    """The module docstring's two-level step dq (n,) [rad] over the joints `free` (a mask; zero on the others):
    the task's error err with its Jacobian jac (jac dq = err to first order) first, then, in what it leaves free,
    the near pairs' distances raised toward want_m [m]."""
    jac, jac_distance = jac[:, free], near.jac_distance[:, free]
    null = np.eye(int(free.sum())) - damped_least_squares(jac, jac, PUSH_DAMPING_SQ)
    dq_task = damped_least_squares(jac, err, PUSH_DAMPING_SQ)
    shortfall_m = want_m - near.distance_m - jac_distance @ dq_task
    dq = np.zeros(len(free))
    dq[free] = dq_task + null @ damped_least_squares(jac_distance @ null, shortfall_m, PUSH_DAMPING_SQ)
    return dq


def _clear_solution(
    model: RobotModel,
    goal: np.ndarray,
    result: Any,
    *,
    held: np.ndarray | None,
    q_start: np.ndarray,
    limit_margin_rad: float,
) -> np.ndarray | None:
    """A converged IK result moved limit_margin_rad inside the limits on its branch, the held joints at q_start's
    values; None where it did not converge or cannot be moved inside."""
    if not result.converged:
        return None
    q = moved_inside_limits(model, goal, result.q, q_null=None, margin_rad=limit_margin_rad)
    if held is not None:
        q = np.where(held, q_start, q)
    return q if np.min(model.spec.limit_clearance_rad(q)) >= limit_margin_rad - 1e-9 else None
