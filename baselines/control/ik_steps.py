"""What the position and the pose IK share: the result, and the damped least-squares step that respects
the joint limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.control.linalg import damped_least_squares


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
