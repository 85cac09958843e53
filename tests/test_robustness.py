"""Model-mismatch options against independent references, safety limits, long runs and fuzzing."""

from __future__ import annotations

import bullet_probe
import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import iiwa_env
from iiwa_env.engines.bullet import BulletSim
from iiwa_env.robots import IIWA14

Q_BENT = np.array([0.3, 0.6, -0.4, -1.2, 0.5, 0.8, 0.2])


def test_payload_matches_pinocchio_with_the_same_mass_added(model):
    """PyBullet with a 2 kg payload vs an independently edited Pinocchio model (mass at link 7's COM)."""
    sim = BulletSim(IIWA14)
    sim.set_payload_mass(2.0)
    heavy = pin.buildModelFromUrdf(IIWA14.urdf_path)
    inertia = heavy.inertias[7]
    heavy.inertias[7] = pin.Inertia(inertia.mass + 2.0, inertia.lever, inertia.inertia)
    data = heavy.createData()
    rng = np.random.default_rng(0)
    for _ in range(10):
        q, dq, ddq = rng.uniform(*IIWA14.position_limits), rng.normal(size=7), rng.normal(size=7)
        sim.reset_state(q, dq)
        np.testing.assert_allclose(
            bullet_probe.inverse_dynamics(sim, q, dq, ddq), pin.rnea(heavy, data, q, dq, ddq), atol=1e-9
        )
        assert np.max(np.abs(pin.rnea(heavy, data, q, 0 * q, 0 * q) - model.gravity(q))) > 0.1  # it matters
    sim.close()


def _scaled_pinocchio(urdf_path: str, scale: np.ndarray, payload_kg: float = 0.0) -> tuple:
    """Pinocchio on `urdf_path` with link j's mass and inertia times scale[j] and a point payload at link 7's
    centre of mass: an independent edit of the model, for the simulators' link scaling."""
    edited = pin.buildModelFromUrdf(urdf_path)
    for joint, factor in enumerate(scale, start=1):
        inertia = edited.inertias[joint]
        mass = inertia.mass * factor + (payload_kg if joint == 7 else 0.0)
        edited.inertias[joint] = pin.Inertia(mass, inertia.lever, inertia.inertia * factor)
    return edited, edited.createData()


def _simulated_acceleration(sim, q: np.ndarray, dq: np.ndarray, tau_nm: np.ndarray) -> np.ndarray:
    """ddq [rad/s^2] of one 1 ms physics step from (q, dq) under tau: both engines integrate semi-implicitly,
    dq+ = dq + dt ddq (read through the simulation itself, not an engine's inverse-dynamics routine, which
    PyBullet caches at its first call)."""
    sim.reset_state(q, dq)
    sim.step(tau_nm)
    return (sim.joint_state()[1] - dq) / 1e-3


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
def test_link_mass_scale_matches_pinocchio_with_the_same_links_scaled(model, backend):
    """Each joint's child link scaled by its drawn factor (and a payload on top): one simulated step's
    acceleration at moving states equals Pinocchio's forward dynamics on an independently edited model, and
    differs from the nominal model's; a new draw replaces the last one."""
    env = gym.make("IiwaReach-v0", backend=backend, link_mass_scale=(0.5, 1.5), payload_mass=3.0).unwrapped
    rng = np.random.default_rng(1)
    checked = 0
    for seed in (4, 5):
        _, info = env.reset(seed=seed)
        scale = info["dynamics"]["link_mass_scale"]
        assert scale.shape == (7,) and np.ptp(scale) > 0.2  # drawn per link
        edited, data = _scaled_pinocchio(IIWA14.urdf_path, scale, payload_kg=3.0)
        for _ in range(4):
            q, dq, tau = rng.uniform(*IIWA14.position_limits), rng.normal(size=7), rng.normal(size=7) * 5
            expected = pin.aba(edited, data, q, dq, tau)
            np.testing.assert_allclose(_simulated_acceleration(env.sim, q, dq, tau), expected, rtol=1e-6, atol=1e-5)
            nominal = pin.aba(model.model, model.data, q, dq, tau)
            assert np.max(np.abs(expected - nominal)) > 0.1  # it matters
            checked += 1
    assert checked == 8
    env.close()


def _mujoco_inverse_dynamics(sim, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """MuJoCo's own inverse dynamics (mj_inverse) of arm 0 at (q, dq, ddq) [N m]."""
    import mujoco

    model, data = sim.models[0], sim.datas[0]
    data.qpos[:], data.qvel[:], data.qacc[:] = q, dq, ddq
    mujoco.mj_inverse(model, data)
    return data.qfrc_inverse.copy()


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
def test_a_plant_the_model_was_not_made_on_is_what_the_simulator_loads(model, backend):
    """plant="iiwa14_cad": the simulator's gravity torques are Pinocchio's on the CAD URDF, while the env's model,
    its limits and the background g(q) of the learning env stay the model's (MuJoCo then adds them per step)."""
    from iiwa_env.robots import ROBOTS, RobotModel

    cad = RobotModel(ROBOTS["iiwa14_cad"])
    env = gym.make("IiwaReachRL-v0", backend=backend, plant="iiwa14_cad").unwrapped
    env.reset(seed=0)
    assert env.model.spec.urdf_path == IIWA14.urdf_path and env.parts.plant.urdf_path == cad.spec.urdf_path
    assert env.parts.native_background is None and not env.sim.applies_background
    zero = np.zeros(7)
    env.sim.reset_state(Q_BENT, zero)
    if backend == "pybullet":
        measured = bullet_probe.inverse_dynamics(env.sim, Q_BENT, zero, zero)
    else:
        measured = _mujoco_inverse_dynamics(env.sim, Q_BENT, zero, zero)
    np.testing.assert_allclose(measured, cad.gravity(Q_BENT), atol=1e-8)
    assert np.max(np.abs(cad.gravity(Q_BENT) - model.gravity(Q_BENT))) > 1.0  # the two iiwa models differ
    env.sim.reset_state(Q_BENT, zero)
    env._set_state(Q_BENT.tolist(), zero.tolist(), step=0)
    info = env.step(np.zeros(7, dtype=np.float32))[4]
    q_after, dq_after = env.qpos, env.qvel  # the last physics step's torque is the model's g(q) - D dq there
    background = env.actuation.background_torque(q_after, dq_after)
    np.testing.assert_allclose(info["tau"], background, atol=0.5)  # one physics step of motion apart
    env.close()


def test_a_plant_with_other_kinematics_or_an_unknown_one_is_a_value_error():
    with pytest.raises(ValueError, match=r"plant .* end effector"):
        iiwa_env.IiwaReachEnv(plant=_shifted_iiwa())
    with pytest.raises(ValueError, match="plant"):
        iiwa_env.IiwaReachEnv(plant="no_such_arm")
    with pytest.raises(ValueError, match="link_mass_scale must lie in"):
        iiwa_env.IiwaReachEnv(link_mass_scale=0.0)


def _shifted_iiwa():
    """The iiwa with its flange frame 1 cm further out: another arm's kinematics on the same joints."""
    import dataclasses
    import tempfile
    from pathlib import Path

    text = Path(IIWA14.urdf_path).read_text()
    folder = Path(tempfile.mkdtemp())
    marker = '<joint name="lbr_iiwa_joint_7" type="revolute">'
    head, tail = text.split(marker)
    tail = tail.replace('xyz="0 0.081 0"/>', 'xyz="0 0.091 0"/>', 1)
    assert tail.count('xyz="0 0.091 0"/>') == 1
    (folder / "model.urdf").write_text(head + marker + tail)
    return dataclasses.replace(IIWA14, name="shifted iiwa", urdf_path=str(folder / "model.urdf"))


def test_joint_damping_option_is_viscous_torque(model):
    env = gym.make("IiwaReach-v0", joint_damping=[0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 0.5]).unwrapped
    env.reset(seed=0)
    dq0 = np.array([0.5, -1.0, 0.3, 0.8, 0.0, 0.2, 1.0])
    env.sim.reset_state(Q_BENT, dq0)
    env.sim.step(np.zeros(7))
    _, dq1 = env.sim.joint_state()
    tau_damping = model.mass_matrix(Q_BENT) @ ((dq1 - dq0) / 1e-3 - model.aba(Q_BENT, dq0, np.zeros(7)))
    np.testing.assert_allclose(tau_damping, -np.array([0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 0.5]) * dq0, atol=1e-6)
    env.close()


def test_joint_friction_holds_below_and_yields_above_its_level(model):
    sim = BulletSim(IIWA14)
    sim.set_joint_friction(np.full(7, 2.0))
    for extra, moves in [(1.0, False), (3.0, True)]:
        sim.reset_state(Q_BENT, np.zeros(7))
        for _ in range(300):
            q, _ = sim.joint_state()
            sim.step(model.gravity(q) + extra)
        drift = np.max(np.abs(sim.joint_state()[0] - Q_BENT))
        assert (drift > 0.05) if moves else (drift < 1e-3), (extra, drift)
    sim.close()


def test_obs_noise_is_on_q_and_dq_only_and_the_reward_uses_the_true_state():
    env = gym.make("IiwaReach-v0", obs_noise_std=0.01, gravity_compensation=True).unwrapped
    obs, _ = env.reset(seed=0)
    errors = []
    for _ in range(200):
        obs, reward, *_ = env.step(np.zeros(7, dtype=np.float32))
        parts = env.obs_layout.unpack(obs)
        errors.append(parts.q - env.qpos)
        np.testing.assert_allclose(parts.p_world_ee, env.model.fk(env.qpos), atol=1e-6)
        assert reward == pytest.approx(-np.linalg.norm(env.model.fk(env.qpos) - [0.7, 0.2, 0.7]), abs=1e-6)
    assert np.std(errors) == pytest.approx(0.01, rel=0.1)
    np.testing.assert_allclose(env.qpos, 0.0, atol=1e-6)  # gravity compensation used the true q
    env.close()


def test_action_delay_applies_the_action_given_k_steps_earlier():
    env = gym.make("IiwaReach-v0", action_delay=3).unwrapped
    env.reset(seed=0)
    actions = [np.full(7, 0.01 * (k + 1), dtype=np.float32) for k in range(6)]
    applied = [env.step(a)[-1]["tau"] for a in actions]
    for k in range(3):
        np.testing.assert_array_equal(applied[k], 0.0)
    for k in range(3, 6):
        np.testing.assert_allclose(applied[k], actions[k - 3] * IIWA14.torque_limits, rtol=1e-6)
    env.close()


def test_ranges_are_drawn_at_reset_from_the_seeded_generator():
    env = gym.make("IiwaReach-v0", payload_mass=(0.0, 5.0), joint_friction=(0.0, 1.0), action_delay=(0, 4)).unwrapped
    draws = [env.reset(seed=s)[1]["dynamics"] for s in (1, 2, 1)]
    assert draws[0]["payload_mass"] == draws[2]["payload_mass"] != draws[1]["payload_mass"]
    assert 0.0 <= draws[0]["payload_mass"] <= 5.0 and 0 <= draws[0]["action_delay"] <= 4
    np.testing.assert_array_equal(draws[0]["joint_friction"], draws[2]["joint_friction"])
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"payload_mass": -1.0}, "payload_mass"),
        ({"joint_damping": (2.0, 1.0)}, "low <= high"),
        ({"joint_friction": [1.0, 2.0, 3.0]}, "joint_friction"),
        ({"action_delay": 1.5}, "whole number"),
        ({"obs_noise_std": float("nan")}, "obs_noise_std"),
        ({"terminate_on_violation": "yes"}, "terminate_on_violation"),
    ],
)
def test_invalid_perturbations_are_value_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        iiwa_env.IiwaReachEnv(**kwargs)


def test_speed_limit_violation_is_flagged_and_can_terminate():
    wrist_full = np.array([0, 0, 0, 0, 0, 0, 1.0], dtype=np.float32)
    env = gym.make("IiwaReach-v0").unwrapped
    env.reset(seed=0)
    flagged = False
    for _ in range(100):
        *_, terminated, truncated, info = env.step(wrist_full)
        flagged |= bool(info["joints_over_speed_limit"][6])
        assert not terminated
    assert flagged
    stopping = gym.make("IiwaReach-v0", terminate_on_violation=True).unwrapped
    stopping.reset(seed=0)
    steps = 0
    for steps in range(1, 101):  # noqa: B007 - the count is what is checked
        *_, terminated, truncated, info = stopping.step(wrist_full)
        if terminated:
            break
    assert terminated and not truncated and steps < 100
    assert info["joints_over_speed_limit"][6] and info["is_success"] is False
    env.close()
    stopping.close()


def test_arm_driven_into_its_limits_at_full_torque_stays_finite():
    env = gym.make("IiwaReach-v0", control_freq=100).unwrapped
    env.reset(seed=0)
    at_limit = np.zeros(7, dtype=bool)
    for _ in range(500):  # 5 s at full torque on every joint
        obs, reward, *_, info = env.step(np.ones(7, dtype=np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        at_limit |= info["joints_at_position_limit"]
    assert at_limit.any()
    lower, upper = IIWA14.position_limits
    # PyBullet's joint limits are soft constraints: at full torque joint 5 (110 N m on light links)
    # overshoots its 170 degree limit by about 0.1 rad, measured; it stays bounded.
    assert np.all(env.qpos >= lower - 0.15) and np.all(env.qpos <= upper + 0.15)
    env.close()


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(action=arrays(np.float32, 7, elements=finite_or_not))
def test_any_action_either_steps_to_a_finite_state_or_is_a_value_error(action):
    env = gym.make("IiwaReach-v0", control_freq=100).unwrapped
    env.reset(seed=0)
    q_before = env.qpos
    if np.all(np.isfinite(action)):
        obs, reward, *_ = env.step(action)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    else:
        with pytest.raises(ValueError, match="NaN or inf"):
            env.step(action)
        np.testing.assert_array_equal(env.qpos, q_before)
    env.close()


def test_any_task_kwargs_either_construct_a_working_env_or_are_a_value_error():
    """Over drawn goals, deadlines and control rates: a working env or a ValueError, and both
    outcomes occur often (a test where every example raised would prove nothing)."""
    outcomes = {"built": 0, "rejected": 0}

    @settings(max_examples=60, deadline=None)
    @given(
        # Around the shoulder (z = 0.36 m), most inside the 0.9 m reach; deadlines often valid.
        goals=arrays(np.float64, (2, 3), elements=st.floats(-0.6, 0.6)).map(lambda g: g + np.array([0.0, 0.0, 0.36])),
        deadlines=st.lists(st.floats(-1.0, 20.0) | st.just(float("nan")), min_size=1, max_size=3)
        | st.lists(st.floats(0.01, 0.3), min_size=2, max_size=2).map(lambda d: [d[0], d[0] + d[1]]),
        control_freq=st.sampled_from([100, 250, 1000]) | st.sampled_from([1, 3, 7, 2000, 0, -10]),
    )
    def check(goals, deadlines, control_freq):
        try:
            env = iiwa_env.IiwaReachEnv(goals=goals, deadlines=deadlines, control_freq=control_freq)
        except ValueError:
            outcomes["rejected"] += 1
            return
        obs, _ = env.reset(seed=0)
        obs, *_ = env.step(np.zeros(7, dtype=np.float32))
        assert np.all(np.isfinite(obs))
        env.close()
        outcomes["built"] += 1

    check()
    assert outcomes["built"] >= 5 and outcomes["rejected"] >= 5, outcomes


def resident_memory_mb() -> float:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * 4096 / 2**20


def test_thousands_of_resets_grow_neither_bodies_nor_memory():
    env = gym.make("IiwaReach-v0", goal_sampling="random", render_mode="rgb_array", payload_mass=(0.0, 1.0)).unwrapped
    for seed in range(200):  # warm-up
        env.reset(seed=seed)
    bodies, memory = env.sim.count_bodies(), resident_memory_mb()
    for seed in range(3000):
        env.reset(seed=seed)
        env.step(np.zeros(7, dtype=np.float32))
    assert env.sim.count_bodies() == bodies == 3
    assert resident_memory_mb() - memory < 5.0
    env.close()


def rollout(vec, steps: int) -> np.ndarray:
    actions = np.random.default_rng(0).uniform(-0.1, 0.1, (steps, 2, 7)).astype(np.float32)
    trace = []
    for action in actions:
        out = vec.step(action)
        trace.append(out[0])
    return np.array(trace)


def test_two_worker_async_vector_env_is_reproducible_and_workers_independent():
    def make():
        return gym.make("IiwaReach-v0", control_freq=100, goal_sampling="random")

    traces = []
    for _ in range(2):
        vec = gym.vector.AsyncVectorEnv([make, make])
        vec.reset(seed=[5, 6])
        traces.append(rollout(vec, 50))
        vec.close()
    np.testing.assert_array_equal(traces[0], traces[1])
    assert not np.array_equal(traces[0][:, 0], traces[0][:, 1])


def test_two_worker_sb3_subproc_vec_env_is_reproducible():
    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")

    def make():
        return gym.make("iiwa_env:IiwaReach-v0", control_freq=100, goal_sampling="random")

    traces = []
    for _ in range(2):
        vec = vec_env.SubprocVecEnv([make, make])  # workers import iiwa_env through the "iiwa_env:" id
        vec.seed(5)
        vec.reset()
        traces.append(rollout(vec, 50))
        vec.close()
    np.testing.assert_array_equal(traces[0], traces[1])
