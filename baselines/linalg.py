"""Small linear-algebra kernels shared by IK and the controllers (3 x n Jacobians)."""

from __future__ import annotations

import numpy as np


def damped_least_squares(jac: np.ndarray, v: np.ndarray, damping_sq: float) -> np.ndarray:
    """J^T (J J^T + damping_sq I)^-1 v: the Tikhonov-damped pseudo-inverse of J applied to v.

    Solves one m x m system (m = 3 rows here) instead of forming the n x m pseudo-inverse.
    """
    jjt = jac @ jac.T
    jjt.flat[:: jjt.shape[0] + 1] += damping_sq  # add to the diagonal in place
    return jac.T @ np.linalg.solve(jjt, v)


def null_space_projector(jac: np.ndarray, rank_tol: float = 1e-6) -> np.ndarray:
    """I - J^# J with the exact (undamped) pseudo-inverse J^#.

    For a well-conditioned J (det(J J^T) > rank_tol^2) J^# = J^T (J J^T)^-1 from one small solve;
    otherwise the rank-truncated SVD pseudo-inverse.
    """
    jjt = jac @ jac.T
    if np.linalg.det(jjt) > rank_tol * rank_tol:
        return np.eye(jac.shape[1]) - jac.T @ np.linalg.solve(jjt, jac)
    return np.eye(jac.shape[1]) - np.linalg.pinv(jac, rcond=rank_tol) @ jac
