"""Small linear-algebra kernels shared by IK and the controllers (3 x n Jacobians)."""

from __future__ import annotations

import numpy as np


def damped_least_squares(jac: np.ndarray, v: np.ndarray, damping_sq: float) -> np.ndarray:
    """J^T (J J^T + damping_sq I)^-1 v: the Tikhonov-damped pseudo-inverse of J applied to v (a vector,
    or a matrix column by column).

    Solves one m x m system (m = 3 rows here) instead of forming the n x m pseudo-inverse.
    """
    jjt = jac @ jac.T
    jjt.flat[:: jjt.shape[0] + 1] += damping_sq  # add to the diagonal in place
    return jac.T @ np.linalg.solve(jjt, v)


def null_space_projector(jac: np.ndarray, damping_sq: float = 0.0, rank_tol: float = 1e-6) -> np.ndarray:
    """I - J^# J: the projector onto the null space of J.

    damping_sq = 0: the exact pseudo-inverse J^# = J^T (J J^T)^-1 from one small solve when J is
    well conditioned (det(J J^T) > rank_tol^2), else the rank-truncated SVD pseudo-inverse.
    damping_sq > 0 [m^2]: the damped I - J^T (J J^T + damping_sq I)^-1 J, which is smooth through a
    singularity (the exact one jumps there: a direction J loses moves from the task into the null
    space at once) at the price of a residual J P = damping_sq (J J^T + damping_sq I)^-1 J.
    """
    if damping_sq < 0.0:
        raise ValueError(f"damping_sq must be >= 0, got {damping_sq}")
    if damping_sq > 0.0:
        return np.eye(jac.shape[1]) - damped_least_squares(jac, jac, damping_sq)
    jjt = jac @ jac.T
    if np.linalg.det(jjt) > rank_tol * rank_tol:
        return np.eye(jac.shape[1]) - jac.T @ np.linalg.solve(jjt, jac)
    return np.eye(jac.shape[1]) - np.linalg.pinv(jac, rcond=rank_tol) @ jac
