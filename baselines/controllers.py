"""The report's three torque controllers, as pure functions of a model, a state and a reference.

Every function returns joint torques [N m], shape (n,). None keeps state between calls; gains are
arguments. All three include gravity compensation g(q) = rnea(q, 0, 0), so at zero error and zero
velocity each returns exactly g(q).
"""

from __future__ import annotations

import numpy as np

from baselines.linalg import damped_least_squares
from iiwa_env.robot import RobotModel


def joint_pd(
    model: RobotModel,
    q: np.ndarray,
    dq: np.ndarray,
    q_des: np.ndarray,
    dq_des: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
) -> np.ndarray:
    """Joint PD with gravity compensation: g(q) + kp (q_des - q) + kd (dq_des - dq).

    Args:
        q, dq: joint positions [rad] and velocities [rad/s].
        q_des, dq_des: reference positions [rad] and velocities [rad/s].
        kp: stiffness per joint [N m/rad]; kd: damping per joint [N m s/rad].
    """
    return model.gravity(q) + kp * (q_des - q) + kd * (dq_des - dq)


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
) -> np.ndarray:
    """Resolved-rate control: end-effector error mapped to desired joint velocities.

    dq_des = J^+ (task_gain (p_des - p) + pdot_des) with a Tikhonov-damped J^+, tracked by
    g(q) + kd (dq_des - dq) (joint-space P gains zero, as in the report).

    Args:
        p_des, pdot_des: end-effector reference [m] and [m/s] in the world frame.
        task_gain: end-effector position gain [1/s].
        kd: joint velocity gain per joint [N m s/rad].
        pinv_damping_m: Tikhonov damping of the pseudo-inverse [m].
        dq_max: joint speed limits [rad/s]; dq_des is scaled down (direction kept) so that no
            joint is asked to go faster. None: no scaling.
    """
    p, jac = model.fk_and_jacobian(q)
    dq_des = damped_least_squares(jac, task_gain * (p_des - p) + pdot_des, pinv_damping_m * pinv_damping_m)
    if dq_max is not None:
        ratio = float(np.max(np.abs(dq_des) / dq_max))
        if ratio > 1.0:
            dq_des = dq_des / ratio
    return model.gravity(q) + kd * (dq_des - dq)


def cartesian_impedance(
    model: RobotModel,
    q: np.ndarray,
    dq: np.ndarray,
    p_des: np.ndarray,
    pdot_des: np.ndarray,
    stiffness: np.ndarray,
    cartesian_damping: np.ndarray,
    joint_damping_gain: float | np.ndarray,
    dq_soft_limit: np.ndarray | None = None,
    speed_gain: np.ndarray | None = None,
) -> np.ndarray:
    """Cartesian impedance with gravity compensation.

    tau = J^T (K (p_des - p) + D (pdot_des - J dq)) + g(q) - joint_damping_gain dq - tau_speed,

    where tau_speed = speed_gain (|dq| - dq_soft_limit)_+ sign(dq) brakes only the joints that
    run faster than dq_soft_limit (zero below it, and zero when either argument is None: the
    report's controller).

    Args:
        stiffness: K, (3,) [N/m] (diagonal); cartesian_damping: D, (3,) [N s/m] (diagonal).
        joint_damping_gain: joint-space damping gain [N m s/rad], scalar or per joint (the report's 0.1).
        dq_soft_limit: joint speeds [rad/s] above which the speed brake acts.
        speed_gain: brake gain per joint [N m s/rad].
    """
    p, jac = model.fk_and_jacobian(q)
    force = stiffness * (p_des - p) + cartesian_damping * (pdot_des - jac @ dq)
    tau = jac.T @ force + model.gravity(q) - joint_damping_gain * dq
    if dq_soft_limit is not None and speed_gain is not None:
        excess = np.abs(dq) - dq_soft_limit
        if np.any(excess > 0.0):
            tau -= speed_gain * np.maximum(excess, 0.0) * np.sign(dq)
    return tau
