"""What `solve_ik` solves for: a position target or a pose target, each a residual and its rules.

A target gives, at a configuration q, its error vector e, the Jacobian J with de = -J dq to first order,
the error norms that must be within the tolerance, and the step's damping lambda^2 (Sugihara's
error-dependent damping, robust far from the target and at singularities, quadratic near a solution).
It also says when an attempt has stalled, which of two attempts is better and when restarts may stop.

Pose: e = (p_target - p(q), log3(R_target R(q)^T)), the position error [m] and the rotation vector [rad]
that turns R(q) into R_target, both in world axes, driven by the world-aligned 6-D frame Jacobian;
converged means |p_target - p| <= tol [m] and the geodesic angle <= tol [rad].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from iiwa_env.robots import RobotModel

POSITION_MAX_RESTARTS = 20
POSE_MAX_RESTARTS = 50
"""Random restarts at most by default: a pose pins more joints at their limits than a position does (on TRAC-IK's
protocol 7 of 10,000 Panda poses needed 23-81 restarts)."""
OUT_OF_REACH_SLACK_M = 0.005
"""For a target beyond the reach sphere, restarts stop once the error is within this of the distance
from the target to the sphere [m] (the least error any configuration can have)."""
LM_DAMPING_WEIGHT = 0.1
"""w in lambda = w |e|^2 + 1e-9 [m^2 or rad^2] of a pose target: Sugihara's error-dependent damping, scaled
down so a step far from the target is closer to Gauss-Newton's (fewer iterations and restarts:
docs/baselines.md)."""
QUATERNION_NORM_TOL = 1e-6
"""A quaternion of a pose target must have a norm within this of 1."""

Norms = tuple[float, ...]
Residual = tuple[np.ndarray, np.ndarray, Norms, float]
"""(error vector e, its Jacobian J, the error norms that must be within tol, the step's damping lambda^2)."""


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


class PositionTarget:
    """The end effector at p_target [m]: e = p_target - p(q), lambda^2 = |e|^2 + 1e-9; an attempt has stalled
    when its error is above 0.9 of the error 10 iterations before; restarts may stop within tol, or for a
    target beyond the reach sphere within `OUT_OF_REACH_SLACK_M` of its distance beyond it."""

    stall_window = 10
    stall_ratio = 0.9
    max_restarts = POSITION_MAX_RESTARTS
    projector_damping_sq = 0.0
    """The posture phase's null-space projector is exact: a 3-row Jacobian keeps its rank in the workspace."""

    def __init__(self, model: RobotModel, p_target: Any) -> None:
        p = np.asarray(p_target, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"p_target must be a finite (3,) position in metres, got {p_target!r}")
        self.model, self.p_target = model, p
        self.floor_m = model.reach_sphere.beyond_m(p)
        """No configuration comes closer than the target's distance beyond the reach sphere [m]."""

    def reach_residual(self, q: np.ndarray) -> Residual:
        p, jac = self.model.fk_and_jacobian(q)
        err = self.p_target - p
        error = float(np.sqrt(err @ err))
        return err, jac, (error,), error * error + 1e-9

    posture_residual = reach_residual

    def final_norms(self, q: np.ndarray) -> Norms:
        return (float(np.linalg.norm(self.p_target - self.model.fk(q))),)

    def score(self, norms: Norms) -> float:
        """What an attempt is ranked by, and what its stall test follows: the error [m]."""
        return norms[0]

    def good_enough(self, norms: Norms, tol: float) -> bool:
        return norms[0] <= (tol if self.floor_m == 0.0 else self.floor_m + OUT_OF_REACH_SLACK_M)


class PoseTarget:
    """The end-effector frame at a pose (`as_se3`; see the module docstring): lambda^2 = w (|e_p|^2 + |e_r|^2)
    + 1e-9 (w = `LM_DAMPING_WEIGHT`); an attempt has stalled when |e_p| + |e_r| is above half its value 8
    iterations before; restarts stop once both norms are within tol."""

    stall_window = 8
    stall_ratio = 0.5
    max_restarts = POSE_MAX_RESTARTS
    projector_damping_sq = 1e-8
    """The posture phase's projector is damped: a 6-row Jacobian of a 7-joint arm loses rank at its singularities."""

    def __init__(self, model: RobotModel, target: Any) -> None:
        self.model, self.goal = model, as_se3(target)

    def reach_residual(self, q: np.ndarray) -> Residual:
        """The iteration's residual, its scalars through Python floats: at 7 joints numpy's per-call overhead,
        not arithmetic, is the cost of an iteration."""
        pose, jac = self.model.pose_and_jacobian(q)
        err = pose_error(pose, self.goal)
        ex, ey, ez, wx, wy, wz = err.tolist()
        norms = (math.sqrt(ex * ex + ey * ey + ez * ez), math.sqrt(wx * wx + wy * wy + wz * wz))
        return err, jac, norms, LM_DAMPING_WEIGHT * (norms[0] * norms[0] + norms[1] * norms[1]) + 1e-9

    def posture_residual(self, q: np.ndarray) -> Residual:
        """The posture phase's residual, with the undamped |e|^2 + 1e-9: near a solution the step is Gauss-Newton's."""
        pose, jac = self.model.pose_and_jacobian(q)
        err = pose_error(pose, self.goal)
        return err, jac, (float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))), float(err @ err) + 1e-9

    def final_norms(self, q: np.ndarray) -> Norms:
        return self.posture_residual(q)[2]

    def score(self, norms: Norms) -> float:
        """What an attempt is ranked by, and what its stall test follows: |e_p| [m] + |e_r| [rad]."""
        return norms[0] + norms[1]

    def good_enough(self, norms: Norms, tol: float) -> bool:
        return max(norms) <= tol


IKTarget = PositionTarget | PoseTarget


def make_target(model: RobotModel, target: Any) -> IKTarget:
    """A `PoseTarget` for a `pinocchio.SE3` or a 7-vector, else a `PositionTarget` (ValueError on bad input)."""
    if isinstance(target, pin.SE3) or np.shape(target) == (7,):
        return PoseTarget(model, target)
    return PositionTarget(model, target)
