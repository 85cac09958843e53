"""Small linear-algebra kernels shared by IK and the controllers (3 x n or 6 x n Jacobians).

Each takes one matrix or a stack of them (leading axes: one row per arm), so a law is written once for
one arm and for N; on one matrix each is the plain 2-D call, with its bits."""

from __future__ import annotations

import numpy as np

try:  # numpy's own LAPACK gesv kernel behind np.linalg.solve, without its per-call checks
    from numpy.linalg import _umath_linalg
except ImportError:  # pragma: no cover - a numpy without the private module: the public call, same bits
    _umath_linalg = None


def transpose(a: np.ndarray) -> np.ndarray:
    """a^T of a matrix, or of each matrix of a stack (the last two axes swapped)."""
    return a.swapaxes(-1, -2)


def matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """a x: a matrix (m, n) times a vector (n,), or each matrix of a stack (..., m, n) times its vector (..., n)."""
    if a.ndim == 2:
        return a @ x
    return (a @ x[..., None])[..., 0]


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 b for a small non-singular float64 matrix `a` and a vector or matrix `b` (or stacks of them): the
    same LAPACK call and bits as `np.linalg.solve`, at a third of its overhead (most of its cost on 3 x 3)."""
    vector = b.ndim == a.ndim - 1
    if _umath_linalg is None:
        return np.linalg.solve(a, b[..., None])[..., 0] if vector and a.ndim > 2 else np.linalg.solve(a, b)
    kernel = _umath_linalg.solve1 if vector else _umath_linalg.solve
    return kernel(a, b, signature="dd->d")


def damped_least_squares(jac: np.ndarray, v: np.ndarray, damping_sq: float) -> np.ndarray:
    """J^T (J J^T + damping_sq I)^-1 v: the Tikhonov-damped pseudo-inverse of J applied to v (a vector,
    or a matrix column by column).

    Solves one m x m system (m = 3 or 6 rows) instead of forming the n x m pseudo-inverse.
    """
    jac_t = transpose(jac)
    jjt = jac @ jac_t
    diagonal = np.arange(jjt.shape[-1])
    jjt[..., diagonal, diagonal] += damping_sq  # add to the diagonal in place
    x = solve(jjt, v)
    return matvec(jac_t, x) if v.ndim == jac.ndim - 1 else jac_t @ x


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
        return np.eye(jac.shape[-1]) - damped_least_squares(jac, jac, damping_sq)
    if jac.ndim > 2:
        return np.stack([null_space_projector(row, 0.0, rank_tol) for row in jac])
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
