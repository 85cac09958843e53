"""Pose inverse kinematics: the end-effector frame to a target pose, by damped least squares on SE(3).

The error of a configuration q is the 6-vector e = (p_target - p(q), log3(R_target R(q)^T)): the
position error [m] and the rotation vector [rad] that turns R(q) into R_target, both in world axes, so
that e is driven by the world-aligned frame Jacobian J (6 x n): de = -J dq to first order. Each step is
the Levenberg-Marquardt step dq = J^T (J J^T + lambda I)^-1 e with lambda = w |e|^2 + 1e-9 (Sugihara's
error-dependent damping: robust far from the target and at singularities, quadratic near a solution),
solved without the joints it would push past a limit they sit on, limited to `max_step_rad` per joint and
clipped to the limits. A stalled attempt restarts from a uniform in-limit configuration. With `q_null`
(7-joint arms) the solution then moves along the null space of J toward q_null, keeping the pose.

Converged means |p_target - p| <= tol [m] and the geodesic angle |log3(R^T R_target)| <= tol [rad].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from baselines.control.ik_steps import IKResult, Residual, clamped_step, improve_posture, limited_step
from baselines.control.linalg import damped_least_squares
from iiwa_env.robots import RobotModel

LM_DAMPING_WEIGHT = 0.1
"""w in lambda = w |e|^2 + 1e-9 [m^2 or rad^2]: Sugihara's error-dependent damping, scaled down so a step
far from the target is closer to Gauss-Newton's (fewer iterations and restarts: docs/baselines.md)."""
QUATERNION_NORM_TOL = 1e-6
"""A quaternion of a pose target must have a norm within this of 1."""


def as_se3(target: Any, name: str = "target") -> pin.SE3:
    """A `pinocchio.SE3`, or a 7-vector (x, y, z, qx, qy, qz, qw) [m] in Pinocchio's XYZQUAT order with a
    unit quaternion, as a `pinocchio.SE3`; ValueError naming `name` otherwise."""
    if isinstance(target, pin.SE3):
        return target.copy()
    pose = np.asarray(target, dtype=np.float64)
    if pose.shape != (7,) or not np.all(np.isfinite(pose)):
        raise ValueError(
            f"{name} must be a pinocchio.SE3 or a finite 7-vector (x, y, z, qx, qy, qz, qw), got {target!r}"
        )
    norm = float(np.linalg.norm(pose[3:]))
    if abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise ValueError(f"{name}: the quaternion (qx, qy, qz, qw) must have norm 1 within 1e-6, got norm {norm!r}")
    return pin.XYZQUATToSE3(pose)


def pose_error(pose: pin.SE3, target: pin.SE3) -> np.ndarray:
    """e = (p_target - p [m], log3(R_target R^T) [rad]) in world axes, shape (6,)."""
    return np.concatenate((target.translation - pose.translation, pin.log3(target.rotation @ pose.rotation.T)))


def solve_pose_ik(
    model: RobotModel,
    target: Any,
    *,
    q_init: np.ndarray | None = None,
    q_null: np.ndarray | None = None,
    tol: float = 1e-6,
    max_iters: int = 40,
    posture_iters: int = 100,
    max_restarts: int = 50,
    null_gain: float = 0.5,
    max_step_rad: float = 0.5,
    seed: int = 0,
    limit_margin_rad: float = 0.0,
) -> IKResult:
    """Joint positions that put the end-effector frame at `target` (see the module docstring).

    Args:
        model: the arm's Pinocchio model.
        target: a `pinocchio.SE3` or a 7-vector (x, y, z, qx, qy, qz, qw) of the end-effector frame in the
            world frame (a unit quaternion; q and -q are the same target).
        q_init: start configuration [rad] (default zeros), clipped into the limits.
        q_null: preferred posture [rad] for the null-space phase, or None.
        tol: tolerance on the position error [m] and on the rotation angle [rad].
        max_iters: iterations per attempt before a restart.
        posture_iters: iterations of the null-space posture phase at most.
        max_restarts: random restarts at most.
        null_gain: gain of the null-space posture term [1/iteration].
        max_step_rad: largest joint change per iteration [rad].
        seed: seed of the restart generator.
        limit_margin_rad: keep every joint this far inside its limits [rad].

    Returns:
        An `IKResult` with `error` [m] and `rotation_error` [rad]; `converged=False` with the closest
        configuration found (by |e|) when no attempt reached `tol`.
    """
    goal = as_se3(target)
    lower, upper = _bounds(model, limit_margin_rad)
    n = model.n_joints
    q = np.zeros(n) if q_init is None else np.asarray(q_init, dtype=np.float64)
    if q.shape != (n,):
        raise ValueError(f"q_init must have shape ({n},), got {q.shape}")
    if q_null is not None and np.shape(q_null) != (n,):
        raise ValueError(f"q_null must have shape ({n},), got {np.shape(q_null)}")
    q = np.clip(q, lower, upper)
    rng = np.random.default_rng(seed)
    best = (np.inf, q, np.inf, np.inf)
    iterations = restarts = 0
    while True:
        q, used, errors = _reach_pose(model, goal, q, tol, max_iters, max_step_rad, lower, upper)
        iterations += used
        if errors[0] + errors[1] < best[0]:
            best = (errors[0] + errors[1], q, *errors)
        if max(best[2], best[3]) <= tol or restarts >= max_restarts:
            break
        restarts += 1
        q = rng.uniform(lower, upper)
    _, q, error_m, rotation_rad = best
    if q_null is not None and max(error_m, rotation_rad) <= tol:
        q, (error_m, rotation_rad), used = improve_posture(
            _pose_residual(model, goal),
            q,
            np.asarray(q_null, dtype=np.float64),
            tol=tol,
            max_iters=posture_iters,
            null_gain=null_gain,
            max_step_rad=max_step_rad,
            bounds=(lower, upper),
            projector_damping_sq=1e-8,
        )
        iterations += used
    converged = bool(max(error_m, rotation_rad) <= tol)
    return IKResult(q, float(error_m), converged, iterations, restarts, rotation_error=float(rotation_rad))


def _bounds(model: RobotModel, limit_margin_rad: float) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = model.spec.position_limits
    if not 0.0 <= limit_margin_rad < 0.5 * float(np.min(upper - lower)):
        raise ValueError(f"limit_margin_rad must be >= 0 and below half of every joint's range, got {limit_margin_rad}")
    return lower + limit_margin_rad, upper - limit_margin_rad


def _reach_pose(
    model: RobotModel,
    goal: pin.SE3,
    q: np.ndarray,
    tol: float,
    max_iters: int,
    max_step_rad: float,
    lower: np.ndarray,
    upper: np.ndarray,
) -> tuple[np.ndarray, int, tuple[float, float]]:
    """LM iterations from q until within tol or stalled: (q, iterations, (error [m], angle [rad])).
    Scalars go through Python floats and the bound check through one comparison: at 7 joints numpy's
    per-call overhead, not arithmetic, is the cost of an iteration."""
    norms: list[float] = []
    for iteration in range(1, max_iters + 1):
        pose, jac = model.pose_and_jacobian(q)
        err = pose_error(pose, goal)
        ex, ey, ez, wx, wy, wz = err.tolist()
        errors = (math.sqrt(ex * ex + ey * ey + ez * ez), math.sqrt(wx * wx + wy * wy + wz * wz))
        if errors[0] <= tol and errors[1] <= tol:
            return q, iteration, errors
        norms.append(errors[0] + errors[1])
        if len(norms) > 8 and norms[-1] > 0.5 * norms[-9]:
            return q, iteration, errors  # stalled: a joint pinned at a limit, a local minimum
        damping_sq = LM_DAMPING_WEIGHT * (errors[0] * errors[0] + errors[1] * errors[1]) + 1e-9
        if (q <= lower).any() or (q >= upper).any():
            dq = clamped_step(jac, err, damping_sq, q, lower, upper)
        else:
            dq = damped_least_squares(jac, err, damping_sq)
        q = limited_step(q, dq, max_step_rad, lower, upper)
    pose, _ = model.pose_and_jacobian(q)
    err = pose_error(pose, goal)
    return q, max_iters, (float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:])))


def _pose_residual(model: RobotModel, goal: pin.SE3) -> Residual:
    """The pose error (`pose_error`), the 6-D Jacobian, the position and angle norms, damping |e|^2 + 1e-9."""

    def residual(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[float, ...], float]:
        pose, jac = model.pose_and_jacobian(q)
        err = pose_error(pose, goal)
        return err, jac, (float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))), float(err @ err) + 1e-9

    return residual
