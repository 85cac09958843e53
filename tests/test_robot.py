"""RobotSpec limits and the Pinocchio model against finite differences and against PyBullet."""

from __future__ import annotations

import os
from pathlib import Path

import bullet_probe
import numpy as np
import pybullet_data
import pytest

from iiwa_env.engines.bullet import BulletSim
from iiwa_env.robots import IIWA14, ROBOTS, ROBOTS_DIR, RobotModel, RobotSpec
from iiwa_env.robots.urdf import CACHE_ENV, resolved_urdf


def random_states(n: int, seed: int = 0, spec=IIWA14):
    """Seeded (q, dq, ddq) with q inside `spec`'s position limits (PyBullet enforces them in a step)."""
    rng = np.random.default_rng(seed)
    lower, upper = spec.position_limits
    for _ in range(n):
        yield rng.uniform(lower, upper), rng.normal(0.0, 1.0, spec.n_joints), rng.normal(0.0, 3.0, spec.n_joints)


def test_spec_holds_datasheet_limits_read_only():
    assert IIWA14.n_joints == 7
    np.testing.assert_allclose(IIWA14.torque_limits, [320, 320, 176, 176, 110, 40, 40])
    np.testing.assert_allclose(np.rad2deg(IIWA14.velocity_limits), [85, 85, 100, 75, 130, 135, 135])
    np.testing.assert_allclose(np.rad2deg(IIWA14.position_limits[1]), [170, 120, 170, 120, 170, 120, 175])
    np.testing.assert_allclose(IIWA14.position_limits[0], -IIWA14.position_limits[1])
    with pytest.raises(ValueError, match="read-only"):
        IIWA14.torque_limits[0] = 1.0


def test_spec_rejects_inconsistent_limits():
    with pytest.raises(ValueError, match="position_limits"):
        RobotSpec("x", IIWA14.urdf_path, "lbr_iiwa_link_7", [1.0] * 7, [1.0] * 7, [[0.0] * 7, [0.0] * 7])
    with pytest.raises(ValueError, match="urdf_path"):
        RobotSpec("x", "/nonexistent.urdf", "l", [1.0], [1.0], [[-1.0], [1.0]])


def test_model_rejects_unknown_frame():
    spec = RobotSpec(
        "x", IIWA14.urdf_path, "no_such_link", IIWA14.torque_limits, IIWA14.velocity_limits, IIWA14.position_limits
    )
    with pytest.raises(ValueError, match="no_such_link"):
        RobotModel(spec)


def test_fk_at_zero_is_the_straight_up_arm(model):
    np.testing.assert_allclose(model.fk(np.zeros(7)), [0.0, 0.0, 1.261], atol=1e-9)


def test_jacobian_matches_finite_differences_of_fk(model):
    eps = 1e-6
    for q, _, _ in random_states(20):
        numeric = np.column_stack([(model.fk(q + eps * e) - model.fk(q - eps * e)) / (2 * eps) for e in np.eye(7)])
        np.testing.assert_allclose(model.jacobian(q), numeric, atol=1e-8)
        p, jac = model.fk_and_jacobian(q)
        np.testing.assert_array_equal(p, model.fk(q))
        np.testing.assert_array_equal(jac, model.jacobian(q))


def test_mass_matrix_is_symmetric_positive_and_matches_rnea(model):
    for q, _, _ in random_states(10):
        mass = model.mass_matrix(q)
        np.testing.assert_array_equal(mass, mass.T)
        assert np.all(np.linalg.eigvalsh(mass) > 0)
        for k, e in enumerate(np.eye(7)):
            column = model.rnea(q, np.zeros(7), e) - model.gravity(q)
            np.testing.assert_allclose(mass[:, k], column, atol=1e-10)


def test_pinocchio_matches_pybullet_on_the_simulated_body(model):
    """Independent sources: Pinocchio's RNEA and FK against PyBullet's on the env's own body."""
    sim = BulletSim(IIWA14)
    try:
        for q, dq, ddq in random_states(50, seed=1):
            sim.reset_state(q, dq)
            np.testing.assert_allclose(
                model.rnea(q, dq, ddq), bullet_probe.inverse_dynamics(sim, q, dq, ddq), atol=1e-9
            )
            np.testing.assert_allclose(model.gravity(q), bullet_probe.inverse_dynamics(sim, q, 0 * q, 0 * q), atol=1e-9)
            # PyBullet reports link frames through float32 internals: ~1e-7 m.
            np.testing.assert_allclose(model.fk(q), bullet_probe.ee_position(sim), atol=1e-6)
    finally:
        sim.close()


CATALOGUE = sorted(ROBOTS)


def test_catalogue_names_and_the_cad_arm_keeps_the_iiwa_kinematics_and_limits():
    assert {"iiwa14", "iiwa14_cad"} <= set(CATALOGUE)
    cad, plain = RobotModel(ROBOTS["iiwa14_cad"]), RobotModel(IIWA14)
    for q, _, _ in random_states(200, seed=4):
        np.testing.assert_allclose(cad.fk(q), plain.fk(q), atol=1e-9)
        np.testing.assert_allclose(cad.jacobian(q), plain.jacobian(q), atol=1e-9)
    for attr in ("torque_limits", "velocity_limits", "position_limits"):
        np.testing.assert_array_equal(getattr(ROBOTS["iiwa14_cad"], attr), getattr(IIWA14, attr))
    masses = lambda m: [m.model.inertias[j].mass for j in range(1, 8)]  # noqa: E731
    # lbr-stack's CAD values (22.85 kg for links 1-7) against pybullet_data's placeholders (17.5 kg)
    assert sum(masses(cad)) == pytest.approx(22.8496, abs=1e-3)
    assert sum(masses(plain)) == pytest.approx(17.5)
    # and the dynamics really differ: the CAD arm's shoulder carries more at the bent posture
    q = np.array([0.3, 0.9, -0.2, -1.1, 0.4, 0.7, 0.1])
    assert abs(cad.gravity(q)[1]) > 1.1 * abs(plain.gravity(q)[1])


@pytest.mark.parametrize("name", CATALOGUE)
def test_pinocchio_matches_pybullet_on_every_catalogue_arm(name):
    """Independent sources per arm: RNEA against PyBullet's inverse dynamics, and one PyBullet step
    from a moving state against Pinocchio's forward dynamics (ABA)."""
    spec = ROBOTS[name]
    model, sim = RobotModel(spec), BulletSim(spec)
    try:
        for q, dq, ddq in random_states(30, seed=5, spec=spec):
            sim.reset_state(q, dq)
            np.testing.assert_allclose(
                model.rnea(q, dq, ddq), bullet_probe.inverse_dynamics(sim, q, dq, ddq), atol=1e-9
            )
            tau = 0.1 * spec.torque_limits * np.sin(np.arange(spec.n_joints) + q[0])
            sim.step(tau)
            _, dq1 = sim.joint_state()
            np.testing.assert_allclose((dq1 - dq) / sim.time_step_s, model.aba(q, dq, tau), rtol=1e-7, atol=1e-6)
    finally:
        sim.close()


def test_resolved_urdf_has_absolute_mesh_paths_and_names_a_missing_package(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    source = os.path.join(ROBOTS_DIR, "iiwa14_cad.urdf")
    assert 'filename="package://' in Path(source).read_text()
    path = resolved_urdf(source, (pybullet_data.getDataPath(),))
    assert path.startswith(str(tmp_path / "cache"))
    text = Path(path).read_text()
    assert 'filename="package://' not in text
    assert text.count(pybullet_data.getDataPath()) == 16  # 8 links x (visual, collision)
    assert resolved_urdf(source, (pybullet_data.getDataPath(),)) == path  # written once per content
    with pytest.raises(ValueError, match=r"package://kuka_iiwa/meshes/link_0\.obj"):
        resolved_urdf(source, (str(tmp_path),))
    blocked = tmp_path / "file"  # a cache path that cannot be a folder: the temporary folder is used
    blocked.write_text("")
    monkeypatch.setenv(CACHE_ENV, str(blocked))
    fallback = resolved_urdf(source, (pybullet_data.getDataPath(),))
    assert Path(fallback).read_text() == text and not fallback.startswith(str(blocked))
