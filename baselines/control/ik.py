"""Inverse kinematics: damped least squares, joint limits, null-space posture, restarts; a position target
here, a pose target (`pinocchio.SE3` or XYZQUAT 7-vector) through `baselines.control.pose_ik`.

`solve_ik` either reaches the target to `tol` or says it did not (`converged=False`) with the
closest configuration it found; it never raises for an unreachable target.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from baselines.control.ik_steps import IKResult, Residual, clamped_step, improve_posture, limited_step
from baselines.control.pose_ik import solve_pose_ik
from iiwa_env.robots import RobotModel

POSITION_MAX_RESTARTS = 20
POSE_MAX_RESTARTS = 50
"""Random restarts at most by default: a pose pins more joints at their limits than a position does (on TRAC-IK's
protocol 7 of 10,000 Panda poses needed 23-81 restarts)."""
OUT_OF_REACH_SLACK_M = 0.005
"""For a target beyond the reach sphere, restarts stop once the error is within this of the distance
from the target to the sphere [m] (the least error any configuration can have)."""


def solve_ik(
    model: RobotModel,
    p_target: np.ndarray,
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
    """Joint positions that put the end effector at p_target [m] (world frame).

    Each iteration takes a damped least-squares step with the error-dependent damping
    lambda = |e|^2 + 1e-9 (Levenberg-Marquardt in Sugihara's form: robust far away, quadratic
    convergence near the solution), solved without the joints it would push further past a limit they
    sit on (the others make up for them), limited to `max_step_rad` per joint and clipped to the joint
    limits. With `q_null`, the step also moves along the exact null space of J towards q_null
    (gain `null_gain`), the report's posture term; the position error still reaches `tol`.
    When progress stalls (a joint pinned at a limit, a local minimum) the solver restarts from a
    random in-limit configuration drawn from `seed`, also for a target beyond the arm's reach sphere
    (a singular start, such as the iiwa's straight-up q = 0, cannot move toward some directions at
    all), until the error is within `OUT_OF_REACH_SLACK_M` of the target's distance beyond the sphere.

    Args:
        model: the arm's Pinocchio model.
        p_target: (3,) target position [m].
        q_init: start configuration [rad] (default zeros).
        q_null: preferred posture [rad] for the null-space term, or None.
        tol: position tolerance [m].
        max_iters: iterations per attempt before a restart (a converging attempt needs about 10).
        posture_iters: iterations of the null-space posture phase at most.
        max_restarts: random restarts at most (None: `POSITION_MAX_RESTARTS` for a position target,
            `POSE_MAX_RESTARTS` for a pose).
        null_gain: gain of the null-space posture term [1/iteration].
        max_step_rad: largest joint change per iteration [rad].
        seed: seed of the restart generator, so results are reproducible.
        limit_margin_rad: keep every joint this far inside its position limits [rad] (the solution
            and every iterate; q_init is clipped into that range), >= 0 and less than half of
            every joint's range.

    Returns:
        An `IKResult`; `converged=False` with the best configuration found when the target
        cannot be reached.
    """
    if isinstance(p_target, pin.SE3) or np.shape(p_target) == (7,):
        return solve_pose_ik(
            model,
            p_target,
            q_init=q_init,
            q_null=q_null,
            tol=tol,
            max_iters=max_iters,
            posture_iters=posture_iters,
            max_restarts=POSE_MAX_RESTARTS if max_restarts is None else max_restarts,
            null_gain=null_gain,
            max_step_rad=max_step_rad,
            seed=seed,
            limit_margin_rad=limit_margin_rad,
        )
    max_restarts = POSITION_MAX_RESTARTS if max_restarts is None else max_restarts
    p_target, q, q_null, (lower, upper) = _position_ik_inputs(model, p_target, q_init, q_null, limit_margin_rad)
    best_q, best_error, iterations, restarts = _reach_with_restarts(
        model,
        p_target,
        q,
        tol=tol,
        max_iters=max_iters,
        max_step_rad=max_step_rad,
        bounds=(lower, upper),
        max_restarts=max_restarts,
        seed=seed,
    )
    if q_null is not None and best_error <= tol:
        best_q, (best_error,), used = improve_posture(
            _position_residual(model, p_target),
            best_q,
            q_null,
            tol=tol,
            max_iters=posture_iters,
            null_gain=null_gain,
            max_step_rad=max_step_rad,
            bounds=(lower, upper),
            projector_damping_sq=0.0,
        )
        iterations += used
    return IKResult(best_q, float(best_error), bool(best_error <= tol), iterations, restarts)


def _position_ik_inputs(
    model: RobotModel, p_target: Any, q_init: Any, q_null: Any, limit_margin_rad: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, tuple[np.ndarray, np.ndarray]]:
    """`solve_ik`'s checked position inputs: the target [m], the start clipped into the limits less the
    margin, the posture (or None) [rad] and those limits; ValueError naming a bad argument."""
    p_target = np.asarray(p_target, dtype=np.float64)
    if p_target.shape != (3,) or not np.all(np.isfinite(p_target)):
        raise ValueError(f"p_target must be a finite (3,) position in metres, got {p_target!r}")
    n = model.n_joints
    lower, upper = model.spec.position_limits
    if not 0.0 <= limit_margin_rad < 0.5 * float(np.min(upper - lower)):
        raise ValueError(f"limit_margin_rad must be >= 0 and below half of every joint's range, got {limit_margin_rad}")
    lower, upper = lower + limit_margin_rad, upper - limit_margin_rad
    q = np.zeros(n) if q_init is None else np.clip(np.asarray(q_init, dtype=np.float64), lower, upper)
    if q.shape != (n,):
        raise ValueError(f"q_init must have shape ({n},), got {q.shape}")
    if q_null is not None:
        q_null = np.asarray(q_null, dtype=np.float64)
        if q_null.shape != (n,):
            raise ValueError(f"q_null must have shape ({n},), got {q_null.shape}")
    return p_target, q, q_null, (lower, upper)


def _reach_with_restarts(
    model: RobotModel,
    p_target: np.ndarray,
    q: np.ndarray,
    *,
    tol: float,
    max_iters: int,
    max_step_rad: float,
    bounds: tuple[np.ndarray, np.ndarray],
    max_restarts: int,
    seed: int,
) -> tuple[np.ndarray, float, int, int]:
    """Attempts from q, then from random in-bounds configurations drawn from `seed`, until one is good
    enough or `max_restarts` are spent: (best q [rad], its error [m], iterations, restarts)."""
    # No configuration comes closer than the target's distance beyond the reach sphere: once an attempt
    # is within OUT_OF_REACH_SLACK_M of that floor, restarts cannot improve it much.
    floor_m = model.reach_sphere.beyond_m(p_target)
    good_enough_m = tol if floor_m == 0.0 else floor_m + OUT_OF_REACH_SLACK_M
    rng = np.random.default_rng(seed)
    best_q, best_error = q.copy(), np.inf
    iterations = restarts = 0
    while True:
        q, error, used = _reach(
            model, p_target, q, tol=tol, max_iters=max_iters, max_step_rad=max_step_rad, bounds=bounds
        )
        iterations += used
        if error < best_error:
            best_q, best_error = q, error
        if best_error <= good_enough_m or restarts >= max_restarts:
            return best_q, best_error, iterations, restarts
        restarts += 1
        q = rng.uniform(*bounds)


def moved_inside_limits(
    model: RobotModel, target: np.ndarray, q: np.ndarray, *, q_null: np.ndarray | None, margin_rad: float
) -> np.ndarray:
    """An IK solution q of `target` moved margin_rad inside the position limits on its own branch (solved
    from q, no restarts), where the target allows it; q itself when it is already inside or it does not."""
    if np.min(model.spec.limit_clearance_rad(q)) >= margin_rad:
        return q
    inside = solve_ik(model, target, q_init=q, q_null=q_null, limit_margin_rad=margin_rad, max_restarts=0)
    return inside.q if inside.converged else q


def _reach(
    model: RobotModel,
    p_target: np.ndarray,
    q: np.ndarray,
    *,
    tol: float,
    max_iters: int,
    max_step_rad: float,
    bounds: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, float, int]:
    """Damped Newton iterations from q until within tol or stalled, inside bounds = (lower, upper) [rad];
    returns (q, error [m], iterations)."""
    lower, upper = bounds
    errors: list[float] = []
    for iteration in range(1, max_iters + 1):
        p, jac = model.fk_and_jacobian(q)
        err = p_target - p
        error = float(np.sqrt(err @ err))
        errors.append(error)
        if error <= tol:
            return q, error, iteration
        if len(errors) > 10 and error > 0.9 * errors[-11]:
            return q, error, iteration  # stalled (a joint pinned at a limit, a local minimum)
        q = limited_step(q, clamped_step(jac, err, error * error + 1e-9, q, lower, upper), max_step_rad, lower, upper)
    return q, float(np.linalg.norm(p_target - model.fk(q))), max_iters


def _position_residual(model: RobotModel, p_target: np.ndarray) -> Residual:
    """The position error p_target - p(q) [m], its Jacobian, its norm and the damping |e|^2 + 1e-9."""

    def residual(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[float, ...], float]:
        p, jac = model.fk_and_jacobian(q)
        err = p_target - p
        error = float(np.sqrt(err @ err))
        return err, jac, (error,), error * error + 1e-9

    return residual
