"""Which IK solution of a pose goal a plan goes to: inside the joint limits, away from singularities, and
the nearest of those.

A 7-joint arm reaches a pose in a one-dimensional family of configurations, on up to eight branches (the
iiwa's shoulder, elbow and wrist signs); a point leaves it four more dimensions, and the position plans take
the IK solution nearest to where the arm is. For a pose that solution can sit on a position limit, or at a
singularity of the 6-D Jacobian (the iiwa's elbow straight, q4 = 0), or on the other elbow branch, so that the
joint path to it crosses the singularity: a Cartesian law then needs unbounded joint speeds there (random pose
goals ran joint 4 to 1.5x its speed limit, and one stopped 51 mm short on the wrong branch). So the solution
from the previous posture is kept only if it passes both checks; otherwise seeded restarts look for
solutions that do, and the one with the shortest joint motion (in units of the speed limits) is taken.

"Conditioned" is measured by the smallest singular value of the world-aligned 6 x n Jacobian (mixed units:
m/rad over rad/rad; at the iiwa's well-spread postures 0.1-0.3).
"""

from __future__ import annotations

import numpy as np

from baselines.control.ik import moved_inside_limits, solve_ik
from iiwa_env.robots import RobotModel

MIN_SINGULAR_VALUE = 0.05
"""A posture is well conditioned when the 6-D Jacobian's smallest singular value is at least this: below it
a law following a pose reference through it ran a joint past its speed limit."""
BRANCH_RESTARTS = 24
"""Seeded restarts that look for another IK solution of a pose goal when the nearest one fails a check."""
BRANCH_RESTART_BATCHES = 4
"""Batches of `BRANCH_RESTARTS` tried while none has found a solution that passes and the fallback would sit
on a limit (no candidate `FALLBACK_CLEARANCE_FRACTION` of the margin clear): a goal whose passing solutions
are rare (about one restart in nine; the first at restart 34) is otherwise planned onto a limit."""
FALLBACK_CLEARANCE_FRACTION = 0.1
"""The fraction of the margin below which a fallback solution counts as on the limit."""
PATH_SAMPLES = 21
"""Postures along a joint path (ends included) at which its conditioning is checked."""


def smallest_singular_value(model: RobotModel, q: np.ndarray) -> float:
    """The 6-D end-effector Jacobian's smallest singular value at q (0 at a singularity)."""
    return float(np.linalg.svd(model.pose_and_jacobian(q)[1], compute_uv=False)[-1])


def well_conditioned(model: RobotModel, postures: np.ndarray) -> bool:
    """Whether a path through `postures` (first to last) stays clear of singularities: every posture after
    the first at least `MIN_SINGULAR_VALUE` or the first's value where that is lower (a path may leave a
    singular start, as the iiwa's straight-up q = 0), and the last one at least `MIN_SINGULAR_VALUE`."""
    values = [smallest_singular_value(model, q) for q in postures]
    floor = min(MIN_SINGULAR_VALUE, values[0])
    return values[-1] >= MIN_SINGULAR_VALUE and min(values[1:]) >= floor


def pose_goal_posture(
    model: RobotModel,
    *,
    goal: np.ndarray,
    q_from: np.ndarray,
    q_null: np.ndarray,
    margin_rad: float,
    conditioned: bool,
    max_travel_s: float = np.inf,
) -> np.ndarray | None:
    """An IK solution of the pose `goal` (7-vector) for a plan arriving from q_from: margin_rad inside the
    position limits and, with `conditioned` (the Cartesian laws), joined to q_from by a well-conditioned
    joint path; the nearest such solution in max_j |q_j - q_from,j| / dq_max,j [s] (`travel_s`). The
    solution nearest in the IK's own sense is kept when it passes and its travel is within max_travel_s;
    otherwise seeded restarts look for a nearer one (more batches of them while none passes and the fallback
    would sit on a limit). Without any that passes (a pose whose every solution
    lies closer to a limit than the margin): the nearest of those clear of the limits (`_clear_of_limits`);
    None when no IK converged."""
    found = solve_ik(model, goal, q_init=q_from, q_null=q_null)
    if not found.converged:
        return None
    first = _solution(model, goal, found.q, q_from=q_from, q_null=q_null, margin_rad=margin_rad)
    first_passes, first_cost = (
        _acceptable(model, q_from, first, margin_rad, conditioned),
        travel_s(model, q_from, first),
    )
    if first_passes and first_cost <= max_travel_s:
        return first
    lower, upper = model.spec.position_limits
    rng = np.random.default_rng(0)
    best, best_cost = (first, first_cost) if first_passes else (None, np.inf)
    candidates = [first]
    for restart in range(BRANCH_RESTART_BATCHES * BRANCH_RESTARTS):
        result = solve_ik(model, goal, q_init=rng.uniform(lower, upper), q_null=q_null, max_restarts=0)
        if result.converged:
            q = _solution(model, goal, result.q, q_from=q_from, q_null=q_null, margin_rad=margin_rad)
            candidates.append(q)
            cost = travel_s(model, q_from, q)
            if cost < best_cost and _acceptable(model, q_from, q, margin_rad, conditioned):
                best, best_cost = q, cost
        if (restart + 1) % BRANCH_RESTARTS == 0 and (
            best is not None
            or _fallback_clear(model, q_from, candidates, margin_rad=margin_rad, conditioned=conditioned)
        ):
            break  # a batch ended with a solution that passes, or a fallback off the limits
    if best is None:
        return _clear_of_limits(model, q_from, candidates, margin_rad=margin_rad, conditioned=conditioned)
    return best


def travel_s(model: RobotModel, q_from: np.ndarray, q: np.ndarray) -> float:
    """max_j |q_j - q_from,j| / dq_max,j [s]: the time the farthest-moving joint needs at its speed limit."""
    return float(np.max(np.abs(q - q_from) / model.spec.velocity_limits))


def nearest_turn(model: RobotModel, q: np.ndarray, *, q_ref: np.ndarray, margin_rad: float) -> np.ndarray:
    """q with each joint moved by whole turns (2 pi k, the same end-effector pose) to the value nearest
    q_ref that lies margin_rad inside its limits (or, where none does, inside them): a joint whose range
    spans more than a turn (the UR arms' +-2 pi) otherwise plans a detour of up to 4 pi rad."""
    lower, upper = model.spec.position_limits
    shifted = np.array(q, dtype=np.float64)
    for j in range(len(shifted)):
        turns = (
            np.arange(-2.0, 3.0) * (2.0 * np.pi)
            + shifted[j]
            - 2.0 * np.pi * np.round((shifted[j] - q_ref[j]) / (2.0 * np.pi))
        )
        for slack in (margin_rad, 0.0):
            inside = turns[(turns >= lower[j] + slack) & (turns <= upper[j] - slack)]
            if inside.size:
                shifted[j] = inside[np.argmin(np.abs(inside - q_ref[j]))]
                break
    return shifted


def _solution(
    model: RobotModel, goal: np.ndarray, q: np.ndarray, *, q_from: np.ndarray, q_null: np.ndarray, margin_rad: float
) -> np.ndarray:
    """An IK solution as a plan takes it: the turn nearest q_from of each joint, then moved inside the margin."""
    q = nearest_turn(model, q, q_ref=q_from, margin_rad=margin_rad)
    return moved_inside_limits(model, goal, q, q_null=q_null, margin_rad=margin_rad)


def _clear_of_limits(
    model: RobotModel, q_from: np.ndarray, candidates: list, *, margin_rad: float, conditioned: bool
) -> np.ndarray:
    """The nearest candidate (in units of the speed limits) among those at least half as far from the limits
    as the farthest one (or half the margin), among the well-conditioned ones if any: off the limits without
    a long detour to a far branch."""
    candidates = _fallback_pool(model, q_from, candidates, conditioned=conditioned)
    clearances = [float(np.min(model.spec.limit_clearance_rad(q))) for q in candidates]
    floor = 0.5 * min(margin_rad, max(clearances))
    kept = [q for q, c in zip(candidates, clearances, strict=True) if c >= floor]
    return min(kept, key=lambda q: travel_s(model, q_from, q))


def _fallback_clear(
    model: RobotModel, q_from: np.ndarray, candidates: list, *, margin_rad: float, conditioned: bool
) -> bool:
    """Whether `_clear_of_limits` has a candidate at least `FALLBACK_CLEARANCE_FRACTION` of the margin inside the
    limits (a well-conditioned one, with `conditioned`, where there are any)."""
    floor_rad = FALLBACK_CLEARANCE_FRACTION * margin_rad
    pool = _fallback_pool(model, q_from, candidates, conditioned=conditioned)
    return any(np.min(model.spec.limit_clearance_rad(q)) >= floor_rad for q in pool)


def _fallback_pool(model: RobotModel, q_from: np.ndarray, candidates: list, *, conditioned: bool) -> list:
    """The candidates `_clear_of_limits` chooses among: with `conditioned`, those reached by a well-conditioned
    joint path where there are any; otherwise all."""
    if not conditioned:
        return candidates
    return [q for q in candidates if _acceptable(model, q_from, q, -np.inf, conditioned)] or candidates


def _acceptable(model: RobotModel, q_from: np.ndarray, q: np.ndarray, margin_rad: float, conditioned: bool) -> bool:
    if np.min(model.spec.limit_clearance_rad(q)) < margin_rad - 1e-9:
        return False
    if not conditioned:
        return True
    return well_conditioned(model, q_from + np.linspace(0.0, 1.0, PATH_SAMPLES)[:, None] * (q - q_from))
