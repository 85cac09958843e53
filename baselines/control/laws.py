"""The report's three torque controllers, as pure functions of a model, a state and a reference.

Every function returns joint torques [N m], shape (n,). None keeps state between calls; gains are
arguments. All three include gravity compensation g(q) = rnea(q, 0, 0), so at zero error and zero
velocity each returns exactly g(q).

With `inertia_weighted=True` the joint-space feedback is multiplied by M(q) (and the Cartesian one by
the end effector's inertia Lambda(q)), so gains are bandwidths [1/s] and stiffnesses [1/s^2] that give
every configuration the same loop (`baselines.control.loop_design`); False is the report's constant gains.
"""

from __future__ import annotations

import numpy as np

from baselines.control.linalg import damped_least_squares, null_space_projector
from iiwa_env.robots import RobotModel


def joint_pd(
    model: RobotModel,
    q: np.ndarray,
    dq: np.ndarray,
    q_des: np.ndarray,
    dq_des: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    inertia_weighted: bool = False,
) -> np.ndarray:
    """Joint PD with gravity compensation: g(q) + kp (q_des - q) + kd (dq_des - dq), or with
    `inertia_weighted` g(q) + M(q) (kp (q_des - q) + kd (dq_des - dq)).

    Args:
        q, dq: joint positions [rad] and velocities [rad/s].
        q_des, dq_des: reference positions [rad] and velocities [rad/s].
        kp: stiffness per joint [N m/rad, or 1/s^2]; kd: damping per joint [N m s/rad, or 1/s].
    """
    if not inertia_weighted:
        return model.gravity(q) + kp * (q_des - q) + kd * (dq_des - dq)
    return model.gravity(q) + model.mass_matrix(q) @ (kp * (q_des - q) + kd * (dq_des - dq))


def resolved_rate(
    model: RobotModel,
    q: np.ndarray,
    dq: np.ndarray,
    p_des: np.ndarray,
    pdot_des: np.ndarray,
    task_gain: float,
    kd: np.ndarray,
    pinv_damping_m: float,
    dq_max: np.ndarray | None = None,
    null_velocity: np.ndarray | None = None,
    inertia_weighted: bool = False,
    dq_band: tuple[np.ndarray, np.ndarray] | None = None,
    dq_brake: np.ndarray | None = None,
    speed_gain: np.ndarray | None = None,
) -> np.ndarray:
    """Resolved-rate control: end-effector error mapped to desired joint velocities.

    dq_des = J^+ (task_gain (p_des - p) + pdot_des) + (I - J^+ J) null_velocity with the same
    Tikhonov-damped J^+ in both terms (the exact I - J^# J jumps at a singularity and made the
    posture term chatter there), tracked by g(q) + kd (dq_des - dq) (joint-space P gains zero, as in the
    report), or g(q) + M(q) kd (dq_des - dq) with `inertia_weighted`.

    Args:
        p_des, pdot_des: end-effector reference [m] and [m/s] in the world frame.
        task_gain: end-effector position gain [1/s].
        kd: joint velocity gain per joint [N m s/rad].
        pinv_damping_m: Tikhonov damping of the pseudo-inverse [m].
        dq_max: joint speed limits [rad/s]; dq_des is scaled down (direction kept) so that no
            joint is asked to go faster. None: no scaling.
        null_velocity: joint velocities [rad/s] wanted in the task's null space (a posture or
            joint-limit term), scaled down first when dq_max would be exceeded (the task has
            priority); None: none (the report's law).
        dq_band: (low, high) joint velocities [rad/s] that dq_des is clipped to at the end
            (`velocity_band`: slowing joints near their limits); None: no clipping.
        dq_brake, speed_gain: a `speed_brake` on the joints faster than dq_brake [rad/s] with gains
            speed_gain [N m s/rad, or 1/s with `inertia_weighted`]; None: no brake.
    """
    p, jac = model.fk_and_jacobian(q)
    damping_sq = pinv_damping_m * pinv_damping_m
    dq_des = damped_least_squares(jac, task_gain * (p_des - p) + pdot_des, damping_sq)
    if null_velocity is not None:
        dq_null = null_space_projector(jac, damping_sq) @ null_velocity
        if dq_max is not None:
            dq_null = dq_null * _room_for(dq_des, dq_null, dq_max)
        dq_des = dq_des + dq_null
    if dq_max is not None:
        ratio = float(np.max(np.abs(dq_des) / dq_max))
        if ratio > 1.0:
            dq_des = dq_des / ratio
    if dq_band is not None:
        dq_des = np.clip(dq_des, dq_band[0], dq_band[1])
    feedback = kd * (dq_des - dq)
    brake = speed_brake(dq, dq_brake, speed_gain)
    if brake is not None:
        feedback = feedback - brake
    return model.gravity(q) + (model.mass_matrix(q) @ feedback if inertia_weighted else feedback)


def cartesian_impedance(
    model: RobotModel,
    q: np.ndarray,
    dq: np.ndarray,
    p_des: np.ndarray,
    pdot_des: np.ndarray,
    stiffness: np.ndarray,
    cartesian_damping: np.ndarray,
    joint_damping_gain: float | np.ndarray,
    dq_soft_limit: np.ndarray | tuple[np.ndarray, np.ndarray] | None = None,
    speed_gain: np.ndarray | None = None,
    posture: tuple[np.ndarray, np.ndarray] | None = None,
    inertia_weighted: bool = False,
) -> np.ndarray:
    """Cartesian impedance with gravity compensation.

    tau = J^T (K (p_des - p) + D (pdot_des - J dq)) + g(q) - joint_damping_gain dq - tau_speed + tau_post,

    where tau_speed = speed_gain (|dq| - dq_soft_limit)_+ sign(dq) brakes only the joints that
    run faster than dq_soft_limit (zero below it, and zero when either argument is None: the
    report's controller), and tau_post = (I - J^# J)^T kd_post (v_post - dq) drives the task's null
    space at a joint velocity v_post (a posture or joint-limit term), for `posture` = (v_post [rad/s],
    kd_post [N m s/rad]) (None: no posture term, the report's law). With `inertia_weighted` the Cartesian force
    is Lambda(q) (K e + D e_dot), with Lambda = (J M^-1 J^T)^-1 (eigenvalues of J M^-1 J^T floored
    at 1e-3 of the largest, so Lambda stays finite at a singularity), and every joint-space term is
    multiplied by M(q).

    Args:
        stiffness: K, (3,) [N/m] (diagonal); cartesian_damping: D, (3,) [N s/m] (diagonal).
        joint_damping_gain: joint-space damping gain [N m s/rad], scalar or per joint (the report's 0.1).
        dq_soft_limit: joint speeds [rad/s] above which the speed brake acts, or a (low, high)
            band of joint velocities outside which it acts (`velocity_band`).
        speed_gain: brake gain per joint [N m s/rad].
    """
    p, jac = model.fk_and_jacobian(q)
    force = stiffness * (p_des - p) + cartesian_damping * (pdot_des - jac @ dq)
    brake = speed_brake(dq, dq_soft_limit, speed_gain)
    posture_torque = None
    if posture is not None:
        v_post, kd_post = posture
        posture_torque = null_space_projector(jac).T @ (kd_post * (v_post - dq))
    if not inertia_weighted:
        tau = jac.T @ force + model.gravity(q) - joint_damping_gain * dq
        if brake is not None:
            tau -= brake
        if posture_torque is not None:
            tau += posture_torque
        return tau
    mass = model.mass_matrix(q)
    values, vectors = end_effector_mobility(jac, mass)
    force = vectors @ ((vectors.T @ force) / values)
    joint_torque = -joint_damping_gain * dq
    if brake is not None:
        joint_torque = joint_torque - brake
    if posture_torque is not None:
        joint_torque = joint_torque + posture_torque
    return jac.T @ force + model.gravity(q) + mass @ joint_torque


def end_effector_mobility(jac: np.ndarray, mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues [1/kg] (floored at 1e-3 of the largest, so its inverse Lambda stays finite at a
    singularity) and eigenvectors of the end effector's mobility J M^-1 J^T."""
    values, vectors = np.linalg.eigh(jac @ np.linalg.solve(mass, jac.T))
    return np.maximum(values, 1e-3 * values[-1]), vectors


def velocity_band(
    q: np.ndarray,
    position_limits: np.ndarray,
    dq_soft_limit: np.ndarray,
    limit_gain_per_s: float,
    margin_rad: float | np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) joint velocities [rad/s] allowed at q: within +-dq_soft_limit, and toward a
    position limit at most limit_gain_per_s times the distance left to margin_rad before it (a
    velocity damper: a joint slows down exponentially as it nears its limit, and is pushed back
    inside the margin)."""
    lower, upper = position_limits
    high = np.minimum(dq_soft_limit, limit_gain_per_s * (upper - margin_rad - q))
    low = np.maximum(-dq_soft_limit, limit_gain_per_s * (lower + margin_rad - q))
    return low, high


def speed_brake(
    dq: np.ndarray,
    dq_soft_limit: np.ndarray | tuple[np.ndarray, np.ndarray] | None,
    speed_gain: np.ndarray | None,
) -> np.ndarray | None:
    """speed_gain (|dq| - dq_soft_limit)_+ sign(dq) [N m] (or outside a (low, high) band): the torque a
    speed brake subtracts; None when no joint is beyond it or either argument is None (no brake)."""
    if dq_soft_limit is None or speed_gain is None:
        return None
    low, high = _band(dq_soft_limit)
    excess = np.maximum(dq - high, 0.0) - np.maximum(low - dq, 0.0)
    return speed_gain * excess if np.any(excess != 0.0) else None


def limit_avoidance_velocity(
    q: np.ndarray, position_limits: np.ndarray, zone_rad: float | np.ndarray, gain_per_s: float
) -> np.ndarray:
    """Joint velocities [rad/s] away from near position limits: gain_per_s times how deep q is inside
    the zone of width zone_rad before each limit (zero outside the zones), for a law's null space."""
    lower, upper = position_limits
    return gain_per_s * (np.maximum(zone_rad - (q - lower), 0.0) - np.maximum(zone_rad - (upper - q), 0.0))


def _band(dq_soft_limit: np.ndarray | tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(dq_soft_limit, tuple):
        return dq_soft_limit
    return -dq_soft_limit, dq_soft_limit


def _room_for(dq_task: np.ndarray, dq_null: np.ndarray, dq_max: np.ndarray) -> float:
    """Largest s in [0, 1] with |dq_task + s dq_null| <= dq_max wherever dq_task is within it."""
    scale = 1.0
    for task, null, limit in zip(dq_task, dq_null, dq_max, strict=True):
        if abs(task + null) <= limit or abs(task) >= limit or null == 0.0:
            continue
        bound = (limit - task) / null if null > 0.0 else (-limit - task) / null
        scale = min(scale, max(bound, 0.0))
    return scale
