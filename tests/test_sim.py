"""The PyBullet world: torque mode, no hidden damping, gravity compensation, independent clients."""

from __future__ import annotations

import numpy as np
import pytest

from iiwa_env.engines.bullet import BulletSim
from iiwa_env.robots import IIWA14
from iiwa_env.world import SimWorld

Q_BENT = np.array([0.3, 0.6, -0.4, -1.2, 0.5, 0.8, 0.2])


@pytest.fixture
def sim():
    world = BulletSim(IIWA14)
    yield world
    world.close()


def test_gravity_compensated_arm_holds_still_for_10_s(sim, model):
    sim.reset_state(Q_BENT, np.zeros(7))
    for _ in range(10_000):
        q, _ = sim.joint_state()
        sim.step(model.gravity(q))
    q, dq = sim.joint_state()
    assert np.max(np.abs(q - Q_BENT)) < 1e-6
    assert np.max(np.abs(dq)) < 1e-6


def test_zero_torque_arm_falls_as_pinocchio_aba_predicts(sim, model):
    """Semi-implicit Euler: dq1 = dq0 + dt * aba(q0, dq0, tau) and q1 = q0 + dt * dq1."""
    dt = sim.time_step_s
    q, dq = Q_BENT.copy(), np.zeros(7)
    sim.reset_state(q, dq)
    for _ in range(200):
        dq = dq + dt * model.aba(q, dq, np.zeros(7))
        q = q + dt * dq
        sim.step(np.zeros(7))
        q_sim, dq_sim = sim.joint_state()
        np.testing.assert_allclose(dq_sim, dq, atol=1e-9)
        np.testing.assert_allclose(q_sim, q, atol=1e-9)
    assert np.max(np.abs(q - Q_BENT)) > 1e-2  # it really fell


def test_torque_lasts_one_step_and_motors_are_off(sim, model):
    """No torque: the arm accelerates under gravity alone, with no velocity motor holding it."""
    sim.reset_state(Q_BENT, np.zeros(7))
    sim.step(np.zeros(7))
    _, dq = sim.joint_state()
    np.testing.assert_allclose(dq / sim.time_step_s, model.aba(Q_BENT, np.zeros(7), np.zeros(7)), atol=1e-9)


def test_many_worlds_in_one_process_are_independent(model):
    worlds = [BulletSim(IIWA14) for _ in range(16)]
    try:
        for i, world in enumerate(worlds):
            world.reset_state(Q_BENT * (i / 16), np.zeros(7))
        for _ in range(50):
            for i, world in enumerate(worlds):
                world.step(np.full(7, 0.5) if i % 2 else np.zeros(7))
        alone = BulletSim(IIWA14)
        alone.reset_state(Q_BENT * (5 / 16), np.zeros(7))
        for _ in range(50):
            alone.step(np.full(7, 0.5))
        np.testing.assert_array_equal(alone.joint_state()[0], worlds[5].joint_state()[0])
        alone.close()
    finally:
        for world in worlds:
            world.close()


def test_close_twice_is_harmless_and_use_after_close_is_an_error():
    world = BulletSim(IIWA14)
    world.close()
    world.close()
    with pytest.raises(RuntimeError, match="closed"):
        world.joint_state()


def test_gui_without_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="display"):
        BulletSim(IIWA14, SimWorld(gui=True))


def test_no_hidden_damping_one_step_from_a_moving_state_matches_aba(sim, model):
    """PyBullet adds URDF joint damping and link damping by default; the sim must remove both."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        dq0 = rng.normal(0.0, 1.0, 7)
        sim.reset_state(Q_BENT, dq0)
        sim.step(np.zeros(7))
        _, dq1 = sim.joint_state()
        np.testing.assert_allclose((dq1 - dq0) / sim.time_step_s, model.aba(Q_BENT, dq0, np.zeros(7)), atol=1e-8)


def test_held_steps_inside_pybullet_equal_explicit_steps():
    """steps_per_call=10 (PyBullet's numSubSteps) must equal ten 1 ms steps with the same torque."""
    tau = np.array([5.0, 10.0, 2.0, 3.0, 1.0, 0.5, 0.1])
    explicit, held = BulletSim(IIWA14), BulletSim(IIWA14, SimWorld(steps_per_call=10))
    try:
        for world in (explicit, held):
            world.reset_state(Q_BENT, np.zeros(7))
        for _ in range(50):
            for _ in range(10):
                explicit.step(tau)
            held.step(tau)
        for a, b in zip(explicit.joint_state(), held.joint_state(), strict=True):
            np.testing.assert_array_equal(a, b)
        assert np.max(np.abs(explicit.joint_state()[0] - Q_BENT)) > 1e-2
    finally:
        explicit.close()
        held.close()
