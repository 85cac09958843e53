"""PyBullet's own answers about a `BulletSim`'s arm, for tests that check Pinocchio against them."""

from __future__ import annotations

import numpy as np
import pybullet

from iiwa_env.engines.bullet import BulletSim


def inverse_dynamics(sim: BulletSim, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """PyBullet's inverse dynamics [N m] of the sim's (first) arm."""
    tau = pybullet.calculateInverseDynamics(
        sim.robot_id, list(map(float, q)), list(map(float, dq)), list(map(float, ddq)), physicsClientId=sim.client_id
    )
    return np.asarray(tau, dtype=np.float64)


def ee_position(sim: BulletSim) -> np.ndarray:
    """The end-effector link's frame origin [m] from PyBullet's forward kinematics."""
    state = pybullet.getLinkState(
        sim.robot_id, sim.ee_link_index, computeForwardKinematics=True, physicsClientId=sim.client_id
    )
    return np.asarray(state[4], dtype=np.float64)


def ee_pose(sim: BulletSim) -> np.ndarray:
    """The end-effector link frame's pose from PyBullet's forward kinematics: (x, y, z) [m] and the
    unit quaternion (qx, qy, qz, qw), Pinocchio's XYZQUAT order."""
    state = pybullet.getLinkState(
        sim.robot_id, sim.ee_link_index, computeForwardKinematics=True, physicsClientId=sim.client_id
    )
    return np.concatenate((np.asarray(state[4], dtype=np.float64), np.asarray(state[5], dtype=np.float64)))
