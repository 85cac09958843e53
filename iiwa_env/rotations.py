"""Orientations of pose goals: unit quaternions in Pinocchio's (qx, qy, qz, qw) order, their geodesic
angle and the rotation vector between two frames, for one pose or rows of them.

q and -q are the same rotation: `canonical` picks the one with qw >= 0 (what observations show), and
`angle_rad` and `rotation_vector_world` give the same value for either sign.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

QUATERNION_NORM_TOL = 1e-6
"""A goal's or target's quaternion must have a norm within this of 1."""


def check_unit(name: str, quats: np.ndarray) -> None:
    """ValueError naming `name` unless every quaternion (the last axis, 4 values) has norm 1 within
    `QUATERNION_NORM_TOL`."""
    norms = np.linalg.norm(quats, axis=-1)
    bad = np.abs(norms - 1.0) > QUATERNION_NORM_TOL
    if np.any(bad):
        worst = float(np.ravel(norms)[np.argmax(np.ravel(np.abs(norms - 1.0)))])
        raise ValueError(
            f"{name}: every quaternion (qx, qy, qz, qw) must have norm 1 within {QUATERNION_NORM_TOL}, "
            f"got norm {worst!r}"
        )


def canonical(quats: np.ndarray) -> np.ndarray:
    """The same rotations with qw >= 0 (a new float64 array; the last axis holds (qx, qy, qz, qw))."""
    quats = np.array(quats, dtype=np.float64)
    if quats.ndim == 1:  # one quaternion: a test instead of np.where's three arrays (the same values)
        return -quats if quats[3] < 0.0 else quats
    return np.where(quats[..., 3:4] < 0.0, -quats, quats)


def from_matrix(rotation: np.ndarray) -> np.ndarray:
    """The canonical unit quaternion (qx, qy, qz, qw) of a rotation matrix (3, 3)."""
    return canonical(pin.Quaternion(rotation).coeffs())


def to_matrix(quat: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of a unit quaternion (qx, qy, qz, qw)."""
    x, y, z, w = np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def angle_rad(quat_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """Geodesic angle [rad, 0 to pi] between the rotations of quaternions (..., 4), over the last axis.

    With r = conj(a) b: angle = 2 atan2(|r_xyz|, |r_w|), where r_w = a . b. The atan2 form is accurate
    near 0 (2 acos(a . b) loses half the digits there), the absolute value makes q and -q the same
    rotation, and both arguments scale alike, so float32-rounded quaternions need no renormalising.
    """
    a = np.asarray(quat_a, dtype=np.float64)
    b = np.asarray(quat_b, dtype=np.float64)
    if a.ndim == 1 and b.ndim == 1:
        return angle_rad_of_pair(a.tolist(), b.tolist())
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    # r_xyz = a_w b_xyz - b_w a_xyz - a_xyz x b_xyz, the cross product written out (np.cross's own operations,
    # at a third of its cost on one pair)
    rx = aw * bx - bw * ax - (ay * bz - az * by)
    ry = aw * by - bw * ay - (az * bx - ax * bz)
    rz = aw * bz - bw * az - (ax * by - ay * bx)
    r_w = (a * b).sum(axis=-1)
    return 2.0 * np.arctan2(np.sqrt(rx * rx + ry * ry + rz * rz), np.abs(r_w))


def angle_rad_of_pair(a: list[float], b: list[float]) -> float:
    """`angle_rad` of one pair of quaternions given as Python floats (qx, qy, qz, qw): the same operations in
    the same order (atan2 still numpy's, whose results differ from math.atan2's in the last bit), at a fifth
    of the cost of numpy's calls on 0-d views; the single env's pose step makes one per step."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    rx = aw * bx - bw * ax - (ay * bz - az * by)
    ry = aw * by - bw * ay - (az * bx - ax * bz)
    rz = aw * bz - bw * az - (ax * by - ay * bx)
    r_w = ax * bx + ay * by + az * bz + aw * bw
    return 2.0 * float(np.arctan2(math.sqrt(rx * rx + ry * ry + rz * rz), abs(r_w)))


def rotation_vector_world(rotation_world_ee: np.ndarray, rotation_world_goal: np.ndarray) -> np.ndarray:
    """The rotation vector [rad] that turns the end-effector frame into the goal's, in world axes:
    R_ee log3(R_ee^T R_goal) = log3(R_goal R_ee^T), shape (3,); its norm is the geodesic angle. The product
    by `ndarray.dot`: the same BLAS call as `@` (the same bits under every kernel) at a third of its cost on
    3 x 3 operands."""
    return pin.log3(rotation_world_goal.dot(rotation_world_ee.T))


def rotation_vector_world_rows(rotation_world_ee: np.ndarray, rotation_world_goal: np.ndarray) -> np.ndarray:
    """`rotation_vector_world` of rows of rotation matrices (batch, 3, 3) each: (batch, 3) [rad]."""
    out = np.empty((rotation_world_ee.shape[0], 3))
    for row, (rotation_ee, rotation_goal) in enumerate(zip(rotation_world_ee, rotation_world_goal, strict=True)):
        out[row] = rotation_vector_world(rotation_ee, rotation_goal)
    return out
