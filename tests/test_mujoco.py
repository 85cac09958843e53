"""The MuJoCo backend: its compiled arms against Pinocchio on the same URDF (inverse dynamics, one integration
step), the env on it against the env on PyBullet, and its clear errors."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest

import iiwa_env  # noqa: F401
from baselines import make_policy
from baselines.evaluation.episode import run_episode
from iiwa_env.engines.mujoco_model import compile_arm, import_mujoco
from iiwa_env.engines.mujoco_sim import MujocoSim
from iiwa_env.robots import ROBOTS, RobotModel
from iiwa_env.world import SimWorld

mujoco = import_mujoco()


def _states(spec, rng: np.random.Generator, count: int):
    """Random (q, dq, ddq or tau) inside the limits (no limit constraint active) and the torque range."""
    lower, upper = spec.position_limits
    inside_lower, inside_upper = np.maximum(lower, -3.0) + 0.05, np.minimum(upper, 3.0) - 0.05
    n = spec.n_joints
    for _ in range(count):
        yield rng.uniform(inside_lower, inside_upper), rng.uniform(-1.5, 1.5, n), rng.uniform(-3.0, 3.0, n)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_mujoco_inverse_dynamics_is_pinocchio_rnea(name):
    spec = ROBOTS[name]
    model, pin_model = compile_arm(spec, 1e-3), RobotModel(spec).model
    data, pin_data = mujoco.MjData(model), pin_model.createData()
    worst = 0.0
    for q, dq, ddq in _states(spec, np.random.default_rng(1), 25):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, dq, ddq
        mujoco.mj_inverse(model, data)
        worst = max(worst, float(np.abs(data.qfrc_inverse - pin.rnea(pin_model, pin_data, q, dq, ddq)).max()))
    assert worst <= 1e-9, worst


@pytest.mark.parametrize("name", list(ROBOTS))
def test_one_mujoco_step_is_semi_implicit_euler_on_pinocchio_aba(name):
    """v+ = v + dt aba(q, v, tau), q+ = q + dt v+: the integrator PyBullet steps with too."""
    spec, dt = ROBOTS[name], 1e-3
    sim = MujocoSim(spec, SimWorld(time_step_s=dt))
    pin_model = RobotModel(spec).model
    pin_data = pin_model.createData()
    worst_dq = worst_q = 0.0
    for q, dq, tau in _states(spec, np.random.default_rng(2), 25):
        sim.reset_state(q, dq)
        sim.step(tau)
        q_next, dq_next = sim.joint_state()
        dq_expected = dq + dt * pin.aba(pin_model, pin_data, q, dq, tau)
        worst_dq = max(worst_dq, float(np.abs(dq_next - dq_expected).max()))
        worst_q = max(worst_q, float(np.abs(q_next - (q + dt * dq_expected)).max()))
    sim.close()
    assert worst_dq <= 1e-9 and worst_q <= 1e-12, (worst_dq, worst_q)


def test_the_payload_is_a_point_mass_at_the_end_effector_bodys_centre_of_mass():
    """14 kg in MuJoCo's payload body against Pinocchio with the same point mass at the flange body's centre
    of mass."""
    spec = ROBOTS["iiwa14"]
    sim = MujocoSim(spec)
    sim.set_payload_mass(14.0)
    model, data = sim.models[0], sim.datas[0]
    robot = RobotModel(spec)
    pin_model = robot.model.copy()
    frame = pin_model.frames[pin_model.getFrameId(spec.ee_frame)]
    # The end-effector body's centre of mass in its own frame (MuJoCo's body_ipos), moved into its joint's frame.
    com_in_joint = frame.placement.act(model.body_ipos[sim.ee_body])
    pin_model.inertias[frame.parentJoint] += pin.Inertia(14.0, com_in_joint, np.zeros((3, 3)))
    pin_data = pin_model.createData()
    for q, dq, ddq in _states(spec, np.random.default_rng(3), 10):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, dq, ddq
        mujoco.mj_inverse(model, data)
        np.testing.assert_allclose(data.qfrc_inverse, pin.rnea(pin_model, pin_data, q, dq, ddq), atol=1e-9)
    sim.set_payload_mass(0.0)
    assert model.body_mass[sim.payload_body] == 0.0
    assert model.body_mass[sim.ee_body] == pytest.approx(robot.model.inertias[frame.parentJoint].mass, abs=1e-12)
    sim.close()


@pytest.mark.parametrize("name", ["joint_pd_ik", "impedance"])
def test_the_laws_reach_the_report_goals_on_mujoco_as_on_pybullet(name):
    """The same rigid-body model and integration rule: the deadline errors agree to 1 um."""
    errors = {}
    for backend in ("pybullet", "mujoco"):
        env = gym.make("IiwaReach-v0", backend=backend)
        result = run_episode(env, make_policy(name, env))
        env.close()
        assert result.success and result.clipped_fraction == 0.0 and max(result.peak_speed_fraction) < 1.0
        errors[backend] = np.array(result.deadline_errors_m)
    np.testing.assert_allclose(errors["mujoco"], errors["pybullet"], atol=1e-6)


def test_the_vector_env_on_mujoco_steps_each_arm_as_the_single_env():
    single = gym.make("IiwaReachRL-v0", backend="mujoco", goal_sampling="random")
    vector = gym.make_vec(
        "IiwaReachRL-v0", num_envs=2, vectorization_mode="vector_entry_point", backend="mujoco", goal_sampling="random"
    )
    rows, _ = vector.reset(seed=[5, 6])
    obs, _ = single.reset(seed=6)
    np.testing.assert_array_equal(rows[1], obs)
    rng = np.random.default_rng(0)
    for _ in range(50):
        actions = rng.uniform(-0.5, 0.5, (2, 7)).astype(np.float32)
        rows, *_ = vector.step(actions)
        obs, *_ = single.step(actions[1])
        np.testing.assert_array_equal(rows[1], obs)
    single.close()
    vector.close()


def test_with_rotor_inertia_mujoco_and_the_controllers_model_are_pinocchio_with_that_armature():
    """MuJoCo's armature against a Pinocchio model of the URDF given the datasheet-derived rotor inertia
    here, and the policy's own model the same: the controllers' model is still the plant."""
    env = gym.make("IiwaReach-v0", backend="mujoco", rotor_inertia=True)
    sim = env.unwrapped.sim
    reference = pin.buildModelFromUrdf(ROBOTS["iiwa14"].urdf_path)
    reference.armature[:] = [3.38176, 3.38176, 3.38176, 3.38176, 1.321, 1.16224, 1.16224]
    reference_data = reference.createData()
    policy = make_policy("impedance", env)
    np.testing.assert_array_equal(policy.controller.model.model.armature, reference.armature)
    model, data = sim.models[0], sim.datas[0]
    for q, dq, ddq in _states(env.unwrapped.spec_robot, np.random.default_rng(4), 10):
        data.qpos[:], data.qvel[:], data.qacc[:] = q, dq, ddq
        mujoco.mj_inverse(model, data)
        np.testing.assert_allclose(data.qfrc_inverse, pin.rnea(reference, reference_data, q, dq, ddq), atol=1e-9)
    result = run_episode(env, policy)
    env.close()
    assert result.success and result.clipped_fraction == 0.0 and max(result.peak_speed_fraction) < 1.0


def test_rotor_inertia_on_pybullet_or_on_an_arm_without_the_data_is_a_clear_value_error():
    with pytest.raises(ValueError, match="rotor_inertia needs backend='mujoco'"):
        gym.make("IiwaReach-v0", rotor_inertia=True)
    with pytest.raises(ValueError, match=r"rotor_inertia: .* has no rotor inertia data"):
        gym.make("ArmReach-v0", robot="ur5", backend="mujoco", rotor_inertia=True)


def test_bad_backend_and_rendering_on_mujoco_are_clear_value_errors():
    with pytest.raises(ValueError, match="backend must be one of"):
        gym.make("IiwaReach-v0", backend="bullet")
    with pytest.raises(ValueError, match="render_mode='rgb_array' needs backend='pybullet'"):
        gym.make("IiwaReach-v0", backend="mujoco", render_mode="rgb_array")


def test_a_pickled_mujoco_env_continues_the_episode_bit_for_bit():
    env = gym.make("IiwaReachRL-v0", backend="mujoco", rotor_inertia=True, goal_sampling="random")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step(rng.uniform(-1, 1, 7).astype(np.float32))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped.parts.backend == "mujoco" and clone.unwrapped.spec_robot.with_rotor_inertia
    for _ in range(30):
        action = rng.uniform(-1, 1, 7).astype(np.float32)
        np.testing.assert_array_equal(clone.step(action)[0], env.step(action)[0])
    env.close()
    clone.close()


def _reference_control_period(sim, actuation, tau_policy_nm, substeps):
    """One control period the way the env adds the background on PyBullet: Pinocchio's g(q) and -D dq at each
    physics step through `Actuation.applied_torque`, the sum clipped, one `mj_step` per arm."""
    clipped = np.zeros(tau_policy_nm.shape, dtype=bool)
    n = tau_policy_nm.shape[1]
    for _ in range(substeps):
        state = sim.joint_states_rows()
        tau_nm, clipped_now = actuation.applied_torque(tau_policy_nm, state[:, :n], state[:, n:])
        clipped |= clipped_now
        sim.step_rows(tau_nm)
    return tau_nm, clipped


@pytest.mark.parametrize("name", list(ROBOTS))
def test_mujocos_actuators_apply_the_background_torques_as_actuation_does(name):
    """g(q) by MuJoCo's gravity compensation, -D dq by velocity actuators, the clip by the joints' actuator
    force range, against Pinocchio's g(q) in `Actuation`: the states after a control period, the last torques
    and the clip flags, with a 5 kg payload that neither gravity compensation may know."""
    env = gym.make(
        "ArmReach-v0", robot=name, backend="mujoco", control_freq=100, gravity_compensation=True, background_damping=0.1
    )
    actuation, spec = env.unwrapped.actuation, env.unwrapped.spec_robot
    native = MujocoSim(spec, SimWorld(steps_per_call=10, n_arms=4), background=actuation.background())
    reference = MujocoSim(spec, SimWorld(n_arms=4))
    rng, worst, clipped_joints = np.random.default_rng(5), 0.0, 0
    for _ in range(10):
        states = list(_states(spec, rng, 4))
        for arm, (q, dq, _) in enumerate(states):
            for sim in (native, reference):
                sim.reset_state(q, dq, arm=arm)
                sim.set_payload_mass(5.0, arm=arm)
        tau_policy_nm = rng.uniform(-1.3, 1.3, (4, spec.n_joints)) * actuation.tau_max_nm
        tau_native, clipped_native = native.step_background_rows(tau_policy_nm)
        tau_reference, clipped_reference = _reference_control_period(reference, actuation, tau_policy_nm, 10)
        np.testing.assert_array_equal(clipped_native, clipped_reference)
        clipped_joints += int(clipped_native.sum())
        worst = max(worst, float(np.abs(native.joint_states_rows() - reference.joint_states_rows()).max()))
        worst = max(worst, float(np.abs(tau_native - tau_reference).max()))
    env.close(), native.close(), reference.close()
    assert worst <= 1e-9, worst
    assert clipped_joints > 0  # the clip was exercised


def test_the_rollouts_threads_change_no_bit_of_the_vector_env():
    rows = {}
    for threads in (0, 2):
        vector = gym.make_vec(
            "IiwaReachRL-v0",
            num_envs=4,
            vectorization_mode="vector_entry_point",
            backend="mujoco",
            goal_sampling="random",
            physics_threads=threads,
        )
        observations, _ = vector.reset(seed=[1, 2, 3, 4])
        rng, trace = np.random.default_rng(0), [observations]
        for _ in range(30):
            trace.append(vector.step(rng.uniform(-1, 1, (4, 7)).astype(np.float32))[0])
        vector.close()
        rows[threads] = np.array(trace)
    np.testing.assert_array_equal(rows[2], rows[0])


def test_physics_threads_and_stepping_a_background_sim_by_torque_are_clear_errors():
    with pytest.raises(ValueError, match="physics_threads needs backend='mujoco'"):
        gym.make("IiwaReachRL-v0", physics_threads=2)
    for bad in (-1, 1.5, "2", True):
        with pytest.raises(ValueError, match="physics_threads must be an integer >= 0"):
            gym.make("IiwaReachRL-v0", backend="mujoco", physics_threads=bad)
    env = gym.make("IiwaReachRL-v0", backend="mujoco")
    sim = env.unwrapped.sim
    assert sim.applies_background
    with pytest.raises(RuntimeError, match="step it with step_background_rows"):
        sim.step(np.zeros(7))
    env.close()
    plain = MujocoSim(ROBOTS["iiwa14"])
    with pytest.raises(RuntimeError, match="step it with step_rows"):
        plain.step_background_rows(np.zeros((1, 7)))
    plain.close()


def test_with_rotor_inertia_every_law_designs_its_gains_and_resolved_rate_reaches_seed_1008():
    """The report tuned its gains on the arm without rotor inertia; with it, resolved_rate on those gains ends
    goal 2 of random-goal seed 1008 30.8 mm away (velocity loops of 0.2-3 rad/s). Designed from the mass
    matrix, which holds the armature, every gain is per unit inertia and the goal is reached."""
    env = gym.make("IiwaReach-v0", backend="mujoco", rotor_inertia=True, goal_sampling="random")
    for name in ("joint_pd_ik", "resolved_rate", "impedance"):
        assert make_policy(name, env).controller.gains.inertia_weighted, name
    result = run_episode(env, make_policy("resolved_rate", env), seed=1008)
    env.close()
    assert result.success and max(result.deadline_errors_m) < 1e-4, result.deadline_errors_m
    assert result.clipped_fraction == 0.0 and max(result.peak_speed_fraction) < 1.0


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
def test_both_engines_are_simulators_that_refuse_calls_once_closed(backend):
    from iiwa_env.engines import Simulator, make_sim

    sim = make_sim(backend, ROBOTS["iiwa14"], SimWorld(n_arms=2))
    assert isinstance(sim, Simulator) and sim.n_arms == 2 and sim.is_open and not sim.applies_background
    sim.check_open()
    sim.step_rows(np.zeros((2, 7)))
    assert sim.joint_states_rows().shape == (2, 14)
    with pytest.raises(RuntimeError, match="no background torques"):
        sim.step_background_rows(np.zeros((2, 7)))
    sim.close()
    assert not sim.is_open
    for call in (
        sim.check_open,
        lambda: sim.step_rows(np.zeros((2, 7))),
        lambda: sim.reset_state(np.zeros(7), np.zeros(7)),
    ):
        with pytest.raises(RuntimeError, match="closed"):
            call()
    sim.close()  # idempotent
