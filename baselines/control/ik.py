"""Inverse kinematics: damped least squares, joint limits, null-space posture, restarts, for a position target
or a pose target (`pinocchio.SE3` or XYZQUAT 7-vector), one solver over the target's residual
(`baselines.control.ik_targets`).

`solve_ik` either reaches the target to `tol` or says it did not (`converged=False`) with the
closest configuration it found; it never raises for an unreachable target.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control.ik_steps import IKResult, clamped_step, improve_posture, limited_step
from baselines.control.ik_targets import IKTarget, Norms, make_target
from baselines.control.linalg import damped_least_squares
from iiwa_env.robots import RobotModel


def solve_ik(
    model: RobotModel,
    p_target: Any,
    q_init: np.ndarray | None = None,
    q_null: np.ndarray | None = None,
    tol: float = 1e-6,
    max_iters: int = 30,
    posture_iters: int = 100,
    max_restarts: int | None = None,
    null_gain: float = 0.5,
    max_step_rad: float = 0.5,
    seed: int = 0,
    limit_margin_rad: float = 0.0,
) -> IKResult:
    """Joint positions that put the end effector at p_target: a (3,) position [m] (world frame), or a pose
    of the end-effector frame, a `pinocchio.SE3` or (x, y, z, qx, qy, qz, qw) (a unit quaternion; q and -q
    are the same target).

    Each iteration takes a damped least-squares step dq = J^T (J J^T + lambda^2 I)^-1 e with the target's
    error-dependent damping (Levenberg-Marquardt in Sugihara's form), solved without the joints it would
    push further past a limit they sit on (the others make up for them), limited to `max_step_rad` per
    joint and clipped to the joint limits. When progress stalls (a joint pinned at a limit, a local
    minimum) the solver restarts from a random in-limit configuration drawn from `seed`, also for a
    position beyond the arm's reach sphere (a singular start, such as the iiwa's straight-up q = 0,
    cannot move toward some directions at all). With `q_null`, the solution then moves along the null
    space of J towards q_null (gain `null_gain`), the report's posture term, keeping the target.

    Args:
        model: the arm's Pinocchio model.
        p_target: the target (see above).
        q_init: start configuration [rad] (default zeros), clipped into the limits.
        q_null: preferred posture [rad] for the null-space phase, or None.
        tol: tolerance on the position error [m] (and on the rotation angle [rad] of a pose).
        max_iters: iterations per attempt before a restart (a converging attempt needs about 10).
        posture_iters: iterations of the null-space posture phase at most.
        max_restarts: random restarts at most (None: the target's default, 20 for a position and 50
            for a pose, `ik_targets`).
        null_gain: gain of the null-space posture term [1/iteration].
        max_step_rad: largest joint change per iteration [rad].
        seed: seed of the restart generator, so results are reproducible.
        limit_margin_rad: keep every joint this far inside its position limits [rad] (the solution
            and every iterate), >= 0 and less than half of every joint's range.

    Returns:
        An `IKResult` (`rotation_error` [rad] for a pose); `converged=False` with the best configuration
        found when the target cannot be reached.
    """
    target = make_target(model, p_target)
    q, q_null, bounds = _checked_start(model, q_init, q_null, limit_margin_rad)
    restarts_allowed = target.max_restarts if max_restarts is None else max_restarts
    attempt = {"tol": tol, "max_iters": max_iters, "max_step_rad": max_step_rad, "bounds": bounds}
    q, norms, iterations, restarts = _reach_with_restarts(
        target, q, attempt=attempt, max_restarts=restarts_allowed, seed=seed
    )
    if q_null is not None and max(norms) <= tol:
        q, norms, used = improve_posture(
            target.posture_residual,
            q,
            q_null,
            tol=tol,
            max_iters=posture_iters,
            null_gain=null_gain,
            max_step_rad=max_step_rad,
            bounds=bounds,
            projector_damping_sq=target.projector_damping_sq,
        )
        iterations += used
    converged = bool(max(norms) <= tol)
    rotation_error = float(norms[1]) if len(norms) > 1 else float("nan")
    return IKResult(q, float(norms[0]), converged, iterations, restarts, rotation_error=rotation_error)


def _checked_start(
    model: RobotModel, q_init: Any, q_null: Any, limit_margin_rad: float
) -> tuple[np.ndarray, np.ndarray | None, tuple[np.ndarray, np.ndarray]]:
    """The start clipped into the limits less the margin, the posture (or None) [rad] and those limits;
    ValueError naming a bad argument."""
    n = model.n_joints
    lower, upper = model.spec.position_limits
    if not 0.0 <= limit_margin_rad < 0.5 * float(np.min(upper - lower)):
        raise ValueError(f"limit_margin_rad must be >= 0 and below half of every joint's range, got {limit_margin_rad}")
    lower, upper = lower + limit_margin_rad, upper - limit_margin_rad
    q = np.zeros(n) if q_init is None else np.asarray(q_init, dtype=np.float64)
    if q.shape != (n,):
        raise ValueError(f"q_init must have shape ({n},), got {q.shape}")
    if q_null is not None:
        q_null = np.asarray(q_null, dtype=np.float64)
        if q_null.shape != (n,):
            raise ValueError(f"q_null must have shape ({n},), got {q_null.shape}")
    return np.clip(q, lower, upper), q_null, (lower, upper)


def _reach_with_restarts(
    target: IKTarget, q: np.ndarray, *, attempt: dict[str, Any], max_restarts: int, seed: int
) -> tuple[np.ndarray, Norms, int, int]:
    """Attempts from q, then from random in-bounds configurations drawn from `seed`, until the best is good
    enough for the target or `max_restarts` are spent: (best q [rad], its norms, iterations, restarts)."""
    rng = np.random.default_rng(seed)
    best_q, best_norms, best_score = q.copy(), (np.inf,), np.inf
    iterations = restarts = 0
    while True:
        q, norms, used = _reach(target, q, **attempt)
        iterations += used
        if target.score(norms) < best_score:
            best_q, best_norms, best_score = q, norms, target.score(norms)
        if target.good_enough(best_norms, attempt["tol"]) or restarts >= max_restarts:
            return best_q, best_norms, iterations, restarts
        restarts += 1
        q = rng.uniform(*attempt["bounds"])


def _reach(
    target: IKTarget,
    q: np.ndarray,
    *,
    tol: float,
    max_iters: int,
    max_step_rad: float,
    bounds: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, Norms, int]:
    """Damped Newton iterations from q until within tol or stalled, inside bounds = (lower, upper) [rad];
    returns (q, its error norms, iterations). The bound check is one comparison: at 7 joints numpy's
    per-call overhead, not arithmetic, is the cost of an iteration."""
    lower, upper = bounds
    scores: list[float] = []
    window = target.stall_window
    for iteration in range(1, max_iters + 1):
        err, jac, norms, damping_sq = target.reach_residual(q)
        if max(norms) <= tol:
            return q, norms, iteration
        scores.append(target.score(norms))
        if len(scores) > window and scores[-1] > target.stall_ratio * scores[-1 - window]:
            return q, norms, iteration  # stalled (a joint pinned at a limit, a local minimum)
        if (q <= lower).any() or (q >= upper).any():
            dq = clamped_step(jac, err, damping_sq, q, lower, upper)
        else:
            dq = damped_least_squares(jac, err, damping_sq)
        q = limited_step(q, dq, max_step_rad, lower, upper)
    return q, target.final_norms(q), max_iters


def moved_inside_limits(
    model: RobotModel, target: Any, q: np.ndarray, *, q_null: np.ndarray | None, margin_rad: float
) -> np.ndarray:
    """An IK solution q of `target` moved margin_rad inside the position limits on its own branch (solved
    from q, no restarts), where the target allows it; q itself when it is already inside or it does not."""
    if np.min(model.spec.limit_clearance_rad(q)) >= margin_rad:
        return q
    inside = solve_ik(model, target, q_init=q, q_null=q_null, limit_margin_rad=margin_rad, max_restarts=0)
    return inside.q if inside.converged else q
