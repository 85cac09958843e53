"""The IK's result and its steps: the damped least-squares step that respects the joint limits, the limited
step, and the null-space posture phase."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from baselines.control.linalg import damped_least_squares, null_space_projector


@dataclass(frozen=True)
class IKResult:
    """Outcome of `solve_ik`.

    Attributes:
        q: joint positions [rad], within the joint limits.
        error: distance from fk(q) to the target [m].
        converged: True iff error <= tol.
        iterations: Newton iterations over all restarts.
        restarts: random restarts used.
        rotation_error: geodesic angle from the end-effector orientation to the target's [rad] (pose
            targets; NaN for a position target).
    """

    q: np.ndarray
    error: float
    converged: bool
    iterations: int
    restarts: int
    rotation_error: float = float("nan")


def clamped_step(
    jac: np.ndarray, err: np.ndarray, damping_sq: float, q: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """The damped least-squares step toward err, solved again without the joints it would push past a
    bound they already sit on (their columns of J removed), so the free joints make up for them.

    Clipping alone leaves the pinned joint's share of the step undone, and an iterate on a bound then stalls
    short of a target the other joints can reach."""
    dq = damped_least_squares(jac, err, damping_sq)
    free = np.ones(q.shape[0], dtype=bool)
    while True:
        pinned = free & (((q <= lower) & (dq < 0.0)) | ((q >= upper) & (dq > 0.0)))
        if not pinned.any():
            return dq
        free &= ~pinned
        dq = np.zeros_like(dq)
        if free.any():
            dq[free] = damped_least_squares(jac[:, free], err, damping_sq)


def limited_step(
    q: np.ndarray, dq: np.ndarray, max_step_rad: float, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """q + dq, scaled so no joint moves more than max_step_rad, clipped to the joint limits."""
    largest = max(map(abs, dq.tolist()))  # a Python max: a tenth of numpy's call overhead at 7 joints
    if largest > max_step_rad:
        dq = dq * (max_step_rad / largest)
    return np.minimum(np.maximum(q + dq, lower), upper)


Residual = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, tuple[float, ...], float]]
"""q -> (error vector e, its Jacobian J with de = -J dq, the error norms that must be within tol, the
step's damping lambda^2)."""


def improve_posture(
    residual: Residual,
    q: np.ndarray,
    q_null: np.ndarray,
    *,
    tol: float,
    max_iters: int,
    null_gain: float,
    max_step_rad: float,
    bounds: tuple[np.ndarray, np.ndarray],
    projector_damping_sq: float,
    posture_tol_rad: float = 1e-5,
) -> tuple[np.ndarray, tuple[float, ...], int]:
    """From a solution q, move along the null space of J toward q_null while keeping the target.

    Each step is the damped correction of e plus (I - J^# J) null_gain (q_null - q) (the projector damped by
    `projector_damping_sq`, 0: exact). Returns the last configuration within tol (at worst the q it
    started from), its error norms and the iterations."""
    lower, upper = bounds
    best: tuple[np.ndarray, tuple[float, ...]] | None = None
    for iteration in range(1, max_iters + 1):
        err, jac, errors, damping_sq = residual(q)
        posture_step = null_space_projector(jac, projector_damping_sq) @ (null_gain * (q_null - q))
        if max(errors) <= tol or best is None:
            best = (q, errors)
            if max(errors) <= tol and np.max(np.abs(posture_step)) < posture_tol_rad:
                return q, errors, iteration
        dq = damped_least_squares(jac, err, damping_sq) + posture_step
        q = limited_step(q, dq, max_step_rad, lower, upper)
    return best[0], best[1], max_iters
