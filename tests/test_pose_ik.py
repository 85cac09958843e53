"""Pose IK (baselines.control.pose_ik through solve_ik): targets from forward kinematics of random in-limit
configurations are reached to the tolerance, checked against PyBullet's forward kinematics of the
solution (an independent source); the 6-D Jacobian against finite differences; the target's checks."""

from __future__ import annotations

import bullet_probe
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.control.ik import solve_ik
from baselines.control.ik_targets import as_se3, pose_error
from iiwa_env.engines.bullet import BulletSim
from iiwa_env.robots import IIWA14, RobotModel

MODEL = RobotModel(IIWA14)
LOWER, UPPER = IIWA14.position_limits


def random_pose(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(q, XYZQUAT pose of the end effector at q) for a uniform in-limit q."""
    q = np.random.default_rng(seed).uniform(LOWER, UPPER)
    pose, _ = MODEL.pose_and_jacobian(q)
    return q, pin.SE3ToXYZQUAT(pose)


def rotation_angle(quat_a: np.ndarray, quat_b: np.ndarray) -> float:
    """Geodesic angle [rad] between two quaternions (x, y, z, w), normalised first (PyBullet's are float32):
    |log3(R_a^T R_b)|, precise at small angles where arccos of their dot product is not."""
    rotations = [pin.Quaternion(*(quat / np.linalg.norm(quat))[[3, 0, 1, 2]]).matrix() for quat in (quat_a, quat_b)]
    return float(np.linalg.norm(pin.log3(rotations[0].T @ rotations[1])))


@pytest.fixture(scope="module")
def sim():
    world = BulletSim(IIWA14)
    yield world
    world.close()


reached: list[int] = []


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_a_pose_from_fk_is_reached_as_pybullet_sees_it(sim, seed):
    _, target = random_pose(seed)
    result = solve_ik(MODEL, target, q_init=0.5 * (LOWER + UPPER), tol=1e-6, seed=seed)
    assert result.converged, (seed, result.error, result.rotation_error, result.restarts)
    assert result.error <= 1e-6 and result.rotation_error <= 1e-6
    assert np.all(result.q >= LOWER) and np.all(result.q <= UPPER)
    sim.reset_state(result.q, np.zeros(7))
    seen = bullet_probe.ee_pose(sim)  # PyBullet's float32 link frames: about 1e-7
    np.testing.assert_allclose(seen[:3], target[:3], atol=2e-6)
    assert rotation_angle(seen[3:], target[3:]) <= 2e-6
    reached.append(seed)


def test_the_property_test_reached_real_poses():
    assert len(set(reached)) >= 50


def test_the_6d_jacobian_is_the_derivative_of_the_pose():
    """Columns of J against central differences of position and of the rotation (log3 of R(q+h) R(q)^T)."""
    q = np.random.default_rng(3).uniform(LOWER, UPPER)
    pose, jac = MODEL.pose_and_jacobian(q)
    h = 1e-6
    for k in range(7):
        step = np.zeros(7)
        step[k] = h
        plus, _ = MODEL.pose_and_jacobian(q + step)
        minus, _ = MODEL.pose_and_jacobian(q - step)
        linear = (plus.translation - minus.translation) / (2 * h)
        angular = pin.log3(plus.rotation @ minus.rotation.T) / (2 * h)
        np.testing.assert_allclose(jac[:3, k], linear, atol=1e-7)
        np.testing.assert_allclose(jac[3:, k], angular, atol=1e-7)
    np.testing.assert_allclose(pose_error(pose, pose), np.zeros(6), atol=1e-15)


def test_q_and_minus_q_are_the_same_target():
    _, target = random_pose(11)
    flipped = np.concatenate((target[:3], -target[3:]))
    first, second = solve_ik(MODEL, target, tol=1e-6, seed=1), solve_ik(MODEL, flipped, tol=1e-6, seed=1)
    assert first.converged and second.converged
    np.testing.assert_array_equal(first.q, second.q)


def test_an_se3_target_and_its_7_vector_give_the_same_solution():
    _, target = random_pose(5)
    from_vector = solve_ik(MODEL, target, tol=1e-6, seed=2)
    from_se3 = solve_ik(MODEL, pin.XYZQUATToSE3(target), tol=1e-6, seed=2)
    np.testing.assert_array_equal(from_vector.q, from_se3.q)
    assert np.isnan(solve_ik(MODEL, target[:3]).rotation_error)  # a position target has no rotation error


def test_null_space_posture_keeps_the_pose_and_moves_toward_the_posture():
    _, target = random_pose(8)
    q_null = np.array([1.0, 1.0, -1.0, -1.0, 1.0, 1.0, 1.0])
    plain = solve_ik(MODEL, target, tol=1e-6, seed=4)
    postured = solve_ik(MODEL, target, tol=1e-6, seed=4, q_null=q_null)
    assert postured.converged
    assert np.linalg.norm(postured.q - q_null) < np.linalg.norm(plain.q - q_null) - 1e-3


def test_an_unreachable_pose_is_reported_not_raised():
    result = solve_ik(MODEL, np.array([2.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0]), max_restarts=3)
    assert not result.converged and result.error > 1.0


@pytest.mark.parametrize(
    ("target", "message"),
    [
        (np.array([0.5, 0.0, 0.5, 0.0, 0.0, 0.0, 1.001]), "norm 1 within 1e-6"),
        (np.array([0.5, 0.0, 0.5, 0.0, 0.0, np.nan, 1.0]), "finite 7-vector"),
        (np.zeros(6), "finite 7-vector"),
    ],
)
def test_a_bad_pose_target_is_a_value_error_naming_it(target, message):
    with pytest.raises(ValueError, match=message):
        as_se3(target, "target")
    if target.shape == (7,):
        with pytest.raises(ValueError, match=message):
            solve_ik(MODEL, target)
