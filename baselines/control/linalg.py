"""Small linear-algebra kernels shared by IK and the controllers (3 x n Jacobians)."""

from __future__ import annotations

import numpy as np

try:  # numpy's own LAPACK gesv kernel behind np.linalg.solve, without its per-call checks
    from numpy.linalg import _umath_linalg
except ImportError:  # pragma: no cover - a numpy without the private module: the public call, same bits
    _umath_linalg = None


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for a small non-singular float64 matrix `a` and a vector or matrix `b`: the same LAPACK call
    and bits as `np.linalg.solve`, at a third of its overhead (which is most of its cost on 3 x 3)."""
    if _umath_linalg is None:
        return np.linalg.solve(a, b)
    kernel = _umath_linalg.solve1 if b.ndim == 1 else _umath_linalg.solve
    return kernel(a, b, signature="dd->d")


def damped_least_squares(jac: np.ndarray, v: np.ndarray, damping_sq: float) -> np.ndarray:
    """J^T (J J^T + damping_sq I)^-1 v: the Tikhonov-damped pseudo-inverse of J applied to v (a vector,
    or a matrix column by column).

    Solves one m x m system (m = 3 rows here) instead of forming the n x m pseudo-inverse.
    """
    jjt = jac @ jac.T
    jjt.flat[:: jjt.shape[0] + 1] += damping_sq  # add to the diagonal in place
    return jac.T @ solve(jjt, v)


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
    if _det(jjt) > rank_tol * rank_tol:
        return np.eye(jac.shape[1]) - jac.T @ solve(jjt, jac)
    return np.eye(jac.shape[1]) - np.linalg.pinv(jac, rcond=rank_tol) @ jac


def _det(matrix: np.ndarray) -> float:
    """det(matrix): by the rule of Sarrus for 3 x 3 (a twentieth of LAPACK's call overhead), else LAPACK."""
    if matrix.shape != (3, 3):
        return float(np.linalg.det(matrix))
    (a, b, c), (d, e, f), (g, h, i) = matrix.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
