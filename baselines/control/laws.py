"""The report's three torque laws, as pure functions of a `KinematicState` and a reference.

`joint_pd`, `resolved_rate` and `cartesian_impedance` return joint torques [N m], shape (n), that
include gravity compensation g(q) = rnea(q, 0, 0): at zero error and zero velocity each returns
exactly g(q). `velocity_band`, `speed_brake` and `limit_avoidance_velocity` are the terms they are
built from; `rate_floor` is the term any of them gets among a scene's obstacles. None
keeps state between calls; gains are keyword arguments, and the laws with several optional parts take
them as small term objects (`VelocityBand`, `SpeedBrake`, `PostureTerm`, `FloorRows`).

Each law is written once for one arm and for N: a state whose arrays have a leading axis of arms
(q (N, n), J (N, m, n), M (N, n, n)) and references of the same leading axis give torques (N, n), each
row the arm's own law (`baselines.control.batched`); the gains broadcast over the rows.

The Cartesian laws act on a task error e and reference velocity xdot_des with the state's Jacobian J
of the same rows (`task_error`): a position task, e = p_des - p [m] with the 3-row J, or a pose task,
e = (p_des - p [m], log3(R_des R^T) [rad]) with the 6-row J, whose reference velocity stacks the linear
[m/s] over the angular [rad/s], all in world axes.

With `inertia_weighted=True` the joint-space feedback is multiplied by M(q) (and the Cartesian one by
the end effector's inertia Lambda(q)), so gains are bandwidths [1/s] and stiffnesses [1/s^2] that give
every configuration the same loop (`baselines.control.loop_design`); False is the report's constant gains.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from baselines.control.linalg import damped_least_squares, matvec, null_space_projector, solve, transpose
from iiwa_env.robots import KinematicState


class VelocityBand(NamedTuple):
    """Joint velocities [rad/s] a law keeps to: low <= dq <= high per joint."""

    low: np.ndarray
    high: np.ndarray

    @classmethod
    def symmetric(cls, dq_max: np.ndarray) -> VelocityBand:
        """-dq_max <= dq <= dq_max."""
        return cls(-dq_max, dq_max)


class SpeedBrake(NamedTuple):
    """A torque gain * excess opposing the motion of every joint outside `band`; gain [N m s/rad, or
    1/s with `inertia_weighted`] per joint."""

    band: VelocityBand
    gain: np.ndarray


class PostureTerm(NamedTuple):
    """Drive the task's null space at joint velocity `velocity_radps` through the velocity gain
    `damping` [N m s/rad] (per joint), projected by the damped I - J^T (J J^T + lambda^2 I)^-1 J with
    lambda = `projector_damping_m` [m] (> 0: smooth through a singularity, where the exact projector
    switches to a rank-truncated SVD whose null-space basis rounding decides)."""

    velocity_radps: np.ndarray
    damping: np.ndarray
    projector_damping_m: float


def joint_pd(
    state: KinematicState,
    dq: np.ndarray,
    *,
    q_des: np.ndarray,
    dq_des: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    inertia_weighted: bool = False,
) -> np.ndarray:
    """Joint PD with gravity compensation: g(q) + kp (q_des - q) + kd (dq_des - dq), or with
    `inertia_weighted` g(q) + M(q) (kp (q_des - q) + kd (dq_des - dq)) (the state needs M).

    Args:
        state: the state at q [rad].
        dq: joint velocities [rad/s].
        q_des: reference positions [rad].
        dq_des: reference velocities [rad/s].
        kp: stiffness per joint [N m/rad, or 1/s^2].
        kd: damping per joint [N m s/rad, or 1/s].
        inertia_weighted: multiply the feedback by M(q).
    """
    q = state.q
    if not inertia_weighted:
        return state.gravity_nm + kp * (q_des - q) + kd * (dq_des - dq)
    return state.gravity_nm + matvec(state.mass, kp * (q_des - q) + kd * (dq_des - dq))


def resolved_rate(
    state: KinematicState,
    dq: np.ndarray,
    *,
    task_error: np.ndarray,
    xdot_des: np.ndarray,
    task_gain: float,
    kd: np.ndarray,
    pinv_damping_m: float,
    dq_max: np.ndarray | None = None,
    null_velocity: np.ndarray | None = None,
    band: VelocityBand | None = None,
    brake: SpeedBrake | None = None,
    inertia_weighted: bool = False,
) -> np.ndarray:
    """Resolved-rate control: the end-effector error mapped to desired joint velocities,

        dq_des = J^+ (task_gain e + xdot_des) + (I - J^+ J) null_velocity,

    with the same Tikhonov-damped J^+ in both terms (the exact I - J^# J jumps at a singularity),
    tracked by g(q) + kd (dq_des - dq) - brake (joint-space P gains zero, as in the report), or
    g(q) + M(q) (kd (dq_des - dq) - brake) with `inertia_weighted`.

    Args:
        state: the state at q with FK and J (and M with `inertia_weighted`).
        dq: joint velocities [rad/s].
        task_error: e, the reference minus the end effector (`task_error`), 3 or 6 values.
        xdot_des: the reference's velocity [m/s; rad/s], as many values.
        task_gain: end-effector error gain [1/s].
        kd: joint velocity gain [N m s/rad, or 1/s].
        pinv_damping_m: Tikhonov damping of the pseudo-inverse [m].
        dq_max: joint speed limits [rad/s]: dq_des is scaled down (direction kept) so that no joint is
            asked to go faster, the null velocity first (the task has priority). None: no scaling.
        null_velocity: joint velocities [rad/s] wanted in the task's null space; None: none (the report's law).
        band: dq_des is clipped to it at the end (`velocity_band`); None: no clipping.
        brake: a `SpeedBrake` on the measured dq; None: no brake.
        inertia_weighted: multiply the joint feedback by M(q).
    """
    damping_sq = pinv_damping_m * pinv_damping_m
    jac = state.jac
    dq_des = damped_least_squares(jac, task_gain * task_error + xdot_des, damping_sq)
    if null_velocity is not None:
        dq_null = matvec(null_space_projector(jac, damping_sq), null_velocity)
        if dq_max is not None:
            dq_null = dq_null * _room_for(dq_des, dq_null, dq_max)
        dq_des = dq_des + dq_null
    if dq_max is not None:
        ratio = (np.abs(dq_des) / dq_max).max(axis=-1, keepdims=True)
        if (ratio > 1.0).any():  # dividing by 1.0 where no joint is too fast leaves those rows' bits
            dq_des = dq_des / np.maximum(ratio, 1.0)
    if band is not None:
        dq_des = np.minimum(np.maximum(dq_des, band.low), band.high)
    feedback = kd * (dq_des - dq)
    braking = speed_brake(dq, brake)
    if braking is not None:
        feedback = feedback - braking
    return state.gravity_nm + (matvec(state.mass, feedback) if inertia_weighted else feedback)


def cartesian_impedance(
    state: KinematicState,
    dq: np.ndarray,
    *,
    task_error: np.ndarray,
    xdot_des: np.ndarray,
    stiffness: np.ndarray,
    cartesian_damping: np.ndarray,
    joint_damping_gain: float | np.ndarray,
    brake: SpeedBrake | None = None,
    posture: PostureTerm | None = None,
    inertia_weighted: bool = False,
) -> np.ndarray:
    """Cartesian impedance with gravity compensation,

        tau = J^T (K e + D (xdot_des - J dq)) + g(q) - joint_damping_gain dq - tau_brake + tau_post,

    tau_brake the `speed_brake` (zero inside its band) and tau_post = (I - J^# J)^T kd_post (v_post - dq)
    the `PostureTerm` in the task's null space. With `inertia_weighted` the Cartesian force is
    Lambda(q) (K e + D e_dot), Lambda = (J M^-1 J^T)^-1 (`end_effector_mobility`), and every joint-space
    term is multiplied by M(q). brake = posture = None and joint_damping_gain = 0.1 is the report's law.

    Args:
        state: the state at q with FK and J (and M with `inertia_weighted`).
        dq: joint velocities [rad/s].
        task_error: e, the reference minus the end effector (`task_error`), 3 or 6 values.
        xdot_des: the reference's velocity [m/s; rad/s], as many values.
        stiffness: K, (3,) [N/m] or (6,) [N/m; N m/rad] (diagonal).
        cartesian_damping: D, (3,) [N s/m] or (6,) [N s/m; N m s/rad] (diagonal).
        joint_damping_gain: joint-space damping gain [N m s/rad], scalar or per joint.
        brake: a `SpeedBrake` on the measured dq; None: no brake.
        posture: a `PostureTerm` in the task's null space; None: none.
        inertia_weighted: Lambda-weight the Cartesian force and M-weight the joint terms.
    """
    jac = state.jac
    force = stiffness * task_error + cartesian_damping * (xdot_des - matvec(jac, dq))
    braking = speed_brake(dq, brake)
    posture_torque = None
    if posture is not None:
        projector = null_space_projector(jac, posture.projector_damping_m * posture.projector_damping_m)
        posture_torque = matvec(transpose(projector), posture.damping * (posture.velocity_radps - dq))
    jac_t = transpose(jac)
    if not inertia_weighted:
        tau = matvec(jac_t, force) + state.gravity_nm - joint_damping_gain * dq
        if braking is not None:
            tau -= braking
        if posture_torque is not None:
            tau += posture_torque
        return tau
    mass = state.mass
    values, vectors = end_effector_mobility(jac, mass)
    force = matvec(vectors, matvec(transpose(vectors), force) / values)
    joint_torque = -joint_damping_gain * dq
    if braking is not None:
        joint_torque = joint_torque - braking
    if posture_torque is not None:
        joint_torque = joint_torque + posture_torque
    return matvec(jac_t, force) + state.gravity_nm + matvec(mass, joint_torque)


def task_error(state: KinematicState, p_des: np.ndarray, rotation_des: np.ndarray | None = None) -> np.ndarray:
    """e = p_des - p [m] (3,), or with `rotation_des` (e_p, log3(R_des R^T) [rad]) (6,), world axes: the
    rotation vector turning the end-effector frame into the reference's (the state needs `pose`)."""
    position_error = p_des - state.p_world_ee
    if rotation_des is None:
        return position_error
    return np.concatenate((position_error, pin.log3(rotation_des @ state.rotation_world_ee.T)))


def end_effector_mobility(jac: np.ndarray, mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues [1/kg] (floored at 1e-3 of the largest, so its inverse Lambda stays finite at a
    singularity) and eigenvectors of the end effector's mobility J M^-1 J^T."""
    values, vectors = np.linalg.eigh(jac @ solve(mass, transpose(jac)))
    return np.maximum(values, 1e-3 * values[..., -1:]), vectors


def velocity_band(
    q: np.ndarray,
    *,
    position_limits: np.ndarray,
    dq_soft_limit: np.ndarray,
    limit_gain_per_s: float,
    margin_rad: float | np.ndarray,
) -> VelocityBand:
    """The joint velocities [rad/s] allowed at q: within +-dq_soft_limit, and toward a position limit at
    most limit_gain_per_s times the distance left to margin_rad before it (a velocity damper: a joint
    slows down exponentially as it nears its limit, and is pushed back inside the margin)."""
    lower, upper = position_limits
    high = np.minimum(dq_soft_limit, limit_gain_per_s * (upper - margin_rad - q))
    low = np.maximum(-dq_soft_limit, limit_gain_per_s * (lower + margin_rad - q))
    return VelocityBand(low, high)


def speed_brake(dq: np.ndarray, brake: SpeedBrake | None) -> np.ndarray | None:
    """gain (dq - high)_+ - gain (low - dq)_+ [N m]: the torque a `SpeedBrake` subtracts; None when no
    joint is outside its band or there is no brake."""
    if brake is None:
        return None
    low, high = brake.band
    if not ((dq > high) | (dq < low)).any():  # inside the band: no excess (the common case, checked cheaply)
        return None
    excess = np.maximum(dq - high, 0.0) - np.maximum(low - dq, 0.0)
    return brake.gain * excess


def limit_avoidance_velocity(
    q: np.ndarray, *, position_limits: np.ndarray, zone_rad: float | np.ndarray, gain_per_s: float
) -> np.ndarray:
    """Joint velocities [rad/s] away from near position limits: gain_per_s times how deep q is inside
    the zone of width zone_rad before each limit (zero outside the zones), for a law's null space."""
    lower, upper = position_limits
    return gain_per_s * (np.maximum(zone_rad - (q - lower), 0.0) - np.maximum(zone_rad - (upper - q), 0.0))


class FloorRows(NamedTuple):
    """k rates r = J dq that `rate_floor` keeps at or above r_min: J (k, n) [m/rad or rad/rad] and r_min (k,)
    [m/s or rad/s] (an obstacle's distance, a joint's speed limit)."""

    jac: np.ndarray
    rate_min: np.ndarray


def rate_floor(
    tau_nm: np.ndarray,
    dq: np.ndarray,
    *,
    rows: FloorRows,
    mass: np.ndarray,
    bias_nm: np.ndarray,
    bandwidth_per_s: float,
    sweeps: int = 10,
) -> np.ndarray:
    """tau + J^T f [N m]: each rate r = J dq tracks r_min at bandwidth w [1/s] wherever it would fall below it,
    by flooring its acceleration under the law's torque:

        J M^-1 (tau + J^T f - b) >= w (r_min - J dq),   b = C(q, dq) dq + g(q) (`bias_nm`),

    J-dot dq left out (second order in the speed). The forces f >= 0 are the least that lift every row to its
    floor, f_i = 0 on a row above it: the linear complementarity problem of A = J M^-1 J^T, solved by projected
    Gauss-Seidel (`sweeps` passes) over the rows below their floor, growing the set while a row falls below.
    A state with every row above its floor gets `tau_nm` itself back: the law unchanged.
    """
    jac = rows.jac
    if not len(jac):
        return tau_nm
    minv_jt = solve(mass, jac.T)
    need = bandwidth_per_s * (rows.rate_min - jac @ dq) - (tau_nm - bias_nm) @ minv_jt
    if not (need > 0.0).any():
        return tau_nm
    coupling = jac @ minv_jt
    movable = np.diagonal(coupling) > 0.0  # a row the joints cannot move gets no force
    tolerance = 1e-9 * (1.0 + np.abs(need).max())
    active, force = (need > 0.0) & movable, np.zeros(len(need))
    for _ in range(len(need)):
        for _ in range(sweeps):
            for i in np.flatnonzero(active):
                force[i] = max(0.0, force[i] + (need[i] - coupling[i] @ force) / coupling[i, i])
        below = (coupling @ force - need < -tolerance) & movable & ~active
        if not below.any():
            break
        active |= below
    return tau_nm + jac.T @ force


def _room_for(dq_task: np.ndarray, dq_null: np.ndarray, dq_max: np.ndarray) -> np.ndarray:
    """Largest s in [0, 1] with |dq_task + s dq_null| <= dq_max wherever dq_task is within it, per row
    (shape (1,) for one arm, (N, 1) for N)."""
    total = dq_task + dq_null
    binding = (np.abs(total) > dq_max) & (np.abs(dq_task) < dq_max) & (dq_null != 0.0)
    if not binding.any():
        return np.ones((*dq_task.shape[:-1], 1))
    edge = np.where(dq_null > 0.0, dq_max - dq_task, -dq_max - dq_task)
    bound = np.where(binding, np.maximum(edge / np.where(binding, dq_null, 1.0), 0.0), 1.0)
    return np.minimum(bound.min(axis=-1, keepdims=True), 1.0)
