"""The engines' and envs' step rates: the bare torque loops, the env at each control rate, the vector envs, and
PyBullet against MuJoCo in alternation."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pybullet

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines.benchmarks.loops import VEC_CONTROL_HZ, make_batched, stepper, torque_loop, vector_stepper
from baselines.benchmarks.timing import cpu_model, median_rate, median_rates
from baselines.evaluation.tables import markdown_table
from iiwa_env import RL_KWARGS
from iiwa_env.engines.bullet import BulletSim
from iiwa_env.robots import IIWA14
from iiwa_env.world import SimWorld

RL_BACKGROUND = ("control_freq", "gravity_compensation", "background_damping")
"""IiwaReachRL-v0's settings that change the cost of a step."""


def bare_loops(calls: int, repeats: int) -> dict[str, float]:
    """The simulator's own limits on the env's body: stepSimulation alone, and the torque loop."""
    sim = BulletSim(IIWA14)
    cid = sim.client_id
    out = median_rates(
        {
            "stepSimulation": (lambda: pybullet.stepSimulation(physicsClientId=cid), calls),
            "bare_torque_loop": (torque_loop(sim), calls),
        },
        repeats,
    )
    sim.close()
    return out


def env_rates(calls: int, repeats: int) -> dict[str, dict[str, float]]:
    """env.step at 1 kHz and 100 Hz, with and without gravity compensation, and resets per second.

    Each configuration is measured in alternation with the bare torque loop (`ratio_to_bare`:
    physics steps per second over the loop's, both from the same rounds)."""
    out = {}
    bare_sim = BulletSim(IIWA14)
    bare = torque_loop(bare_sim)
    for label, kwargs in [
        ("1 kHz", {}),
        ("1 kHz, gravity comp.", {"gravity_compensation": True}),
        ("100 Hz", {"control_freq": 100}),
        ("100 Hz, gravity comp.", {"control_freq": 100, "gravity_compensation": True}),
        ("100 Hz, IiwaReachRL-v0 background (g(q), damping)", {k: RL_KWARGS[k] for k in RL_BACKGROUND}),
    ]:
        env = gym.make("IiwaReach-v0", **kwargs).unwrapped
        env.reset(seed=0)
        control_hz = kwargs.get("control_freq", 1000)
        env_calls = max(calls * control_hz // 1000, 200)
        rates = median_rates({"env": (stepper(env), env_calls), "bare": (bare, calls)}, repeats)
        steps = rates["env"]
        out[label] = {
            "steps_per_s": steps,
            "sim_s_per_s": steps / control_hz,
            "physics_steps_per_s": steps * 1000 / control_hz,
            "paired_bare_torque_loop": rates["bare"],
            "ratio_to_bare": steps * 1000 / control_hz / rates["bare"],
        }
        env.close()
    bare_sim.close()
    env = gym.make("IiwaReach-v0", goal_sampling="random").unwrapped
    out["reset (random goals)"] = {"resets_per_s": median_rate(env.reset, 500, repeats)}
    env.close()
    return out


def vector_rates(calls: int, repeats: int) -> dict[str, dict[str, float]]:
    """Vectorised envs at 100 Hz control: env steps per second summed over the workers."""
    out = {}

    def make() -> gym.Env:
        return gym.make("IiwaReach-v0", control_freq=VEC_CONTROL_HZ)

    makers: list[tuple[str, Callable[[int], object]]] = [
        ("gymnasium SyncVectorEnv", lambda n: gym.vector.SyncVectorEnv([make] * n)),
        ("gymnasium AsyncVectorEnv", lambda n: gym.vector.AsyncVectorEnv([make] * n)),
    ]
    try:
        from stable_baselines3.common.vec_env import SubprocVecEnv

        makers.append(("SB3 SubprocVecEnv", lambda n: SubprocVecEnv([make] * n)))
    except ImportError:
        pass
    vec_calls = max(calls // 20, 100)
    for label, factory in makers:
        for n_envs in (1, 2):
            vec = factory(n_envs)
            vec.reset(seed=0) if label.startswith("gymnasium") else vec.reset()
            single_space = getattr(vec, "single_action_space", vec.action_space)  # gymnasium's, or SB3's
            actions = np.zeros((n_envs, *single_space.shape), dtype=np.float32)
            per_call = median_rate(lambda vec=vec, actions=actions: vec.step(actions), vec_calls, repeats)
            vec.close()
            steps = per_call * n_envs
            out[f"{label} x{n_envs}"] = {"steps_per_s": steps, "sim_s_per_s": steps / VEC_CONTROL_HZ}
    return out


def mujoco_torque_loop(sim) -> Callable[[], None]:
    """MuJoCo's bare torque loop on the env's arm: set the torques, one `mj_step`, copy q and dq out."""
    import mujoco

    model, data = sim.models[0], sim.datas[0]
    zeros = np.zeros(model.nv)

    def loop() -> None:
        data.qfrc_applied[:] = zeros
        mujoco.mj_step(model, data)
        data.qpos.copy(), data.qvel.copy()

    return loop


def engine_rates(calls: int, repeats: int) -> dict[str, dict[str, float]]:
    """PyBullet against MuJoCo, each pair measured in alternation in the same rounds: the bare torque loops,
    the env at 1 kHz (IiwaReach-v0) and at 100 Hz with the RL env's background (IiwaReachRL-v0), and the
    vector env of 16 arms (`vector_engine_rates`)."""
    from iiwa_env.engines.mujoco_sim import MujocoSim

    out = {}
    bullet, muj = BulletSim(IIWA14), MujocoSim(IIWA14)
    rates = median_rates(
        {"pybullet": (torque_loop(bullet), calls), "mujoco": (mujoco_torque_loop(muj), calls)}, repeats
    )
    out["bare torque loop (physics steps/s)"] = {**rates, "ratio": rates["mujoco"] / rates["pybullet"]}
    bullet.close(), muj.close()
    for label, env_id, env_calls in (
        ("IiwaReach-v0, 1 kHz (steps/s)", "IiwaReach-v0", calls),
        ("IiwaReachRL-v0, 100 Hz (steps/s)", "IiwaReachRL-v0", max(calls // 10, 200)),
    ):
        envs = {backend: gym.make(env_id, backend=backend).unwrapped for backend in ("pybullet", "mujoco")}
        for env in envs.values():
            env.reset(seed=0)
        rates = median_rates({name: (stepper(env), env_calls) for name, env in envs.items()}, repeats)
        out[label] = {**rates, "ratio": rates["mujoco"] / rates["pybullet"]}
        for env in envs.values():
            env.close()
    out.update(vector_engine_rates(calls, repeats))
    return out


def vector_engine_rates(calls: int, repeats: int, n_arms: int = 16) -> dict[str, dict[str, float]]:
    """The vector env of `n_arms` arms on IiwaReachRL-v0: PyBullet against MuJoCo's rollout on the calling
    thread and on 2 C threads (`physics_threads`), all three alternating in the same rounds."""
    vecs = {
        "pybullet": make_batched(n_arms, "IiwaReachRL-v0"),
        "mujoco": make_batched(n_arms, "IiwaReachRL-v0", backend="mujoco"),
        "mujoco, 2 threads": make_batched(n_arms, "IiwaReachRL-v0", backend="mujoco", physics_threads=2),
    }
    rates = median_rates({name: (vector_stepper(vec), max(calls // 100, 20)) for name, vec in vecs.items()}, repeats)
    rates = {name: rate * n_arms for name, rate in rates.items()}
    for vec in vecs.values():
        vec.close()
    label = f"vector env, {n_arms} arms, IiwaReachRL-v0 (arm-steps/s)"
    return {
        label: {"pybullet": rates["pybullet"], "mujoco": rates["mujoco"], "ratio": rates["mujoco"] / rates["pybullet"]},
        f"{label}, rollout on 2 threads": {
            "pybullet": rates["pybullet"],
            "mujoco": rates["mujoco, 2 threads"],
            "ratio": rates["mujoco, 2 threads"] / rates["pybullet"],
        },
    }


def rollout_rates(calls: int, repeats: int, n_arms: int = 16) -> dict[str, float]:
    """MuJoCo's physics of one 100 Hz control period of `n_arms` arms with IiwaReachRL-v0's background torques
    (control periods/s): one MjData per arm stepped from Python with `Actuation` adding g(q) and -D dq at each
    of the 10 physics steps (the env's path on PyBullet), against the model's own actuators in one `rollout`
    call on the calling thread and on 2 threads; alternating in the same rounds."""
    from iiwa_env.engines.mujoco_sim import MujocoSim

    env = gym.make("IiwaReachRL-v0", backend="mujoco")
    actuation, spec, substeps = env.unwrapped.actuation, env.unwrapped.spec_robot, env.unwrapped.substeps
    env.close()
    tau_policy_nm = np.zeros((n_arms, spec.n_joints))
    per_arm = MujocoSim(spec, SimWorld(n_arms=n_arms))

    def python_period() -> None:
        n = spec.n_joints
        for _ in range(substeps):
            state = per_arm.joint_states_rows()
            per_arm.step_rows(actuation.applied_torque(tau_policy_nm, state[:, :n], state[:, n:])[0])

    sims = {
        threads: MujocoSim(
            spec, SimWorld(steps_per_call=substeps, n_arms=n_arms), background=actuation.background(), threads=threads
        )
        for threads in (0, 2)
    }
    runs = {"per-arm Python": (python_period, calls)}
    runs.update(
        {
            f"rollout, {t} threads": (lambda sim=sim: sim.step_background_rows(tau_policy_nm), calls)
            for t, sim in sims.items()
        }
    )
    rates = median_rates(runs, repeats)
    per_arm.close()
    for sim in sims.values():
        sim.close()
    return rates


def rollout_markdown(rates: dict[str, float]) -> list[str]:
    """Control periods per second of 16 MuJoCo arms by each way of stepping them, against per-arm Python."""
    base = rates["per-arm Python"]
    rows = [[name, f"{rate:,.0f}", f"{rate / base:.2f}"] for name, rate in rates.items()]
    title = "MuJoCo, one control period of 16 arms with the background torques (periods/s, medians)"
    return ["", title, "", *markdown_table(["stepping", "periods/s", "against per-arm Python"], rows)]


def engine_markdown(figures: dict[str, dict[str, float]]) -> list[str]:
    """Each rate on PyBullet and on MuJoCo and their ratio."""
    rows = [
        [label, f"{fig['pybullet']:,.0f}", f"{fig['mujoco']:,.0f}", f"{fig['ratio']:.2f}"]
        for label, fig in figures.items()
    ]
    title = f"PyBullet against MuJoCo on {cpu_model()}, alternating in one run (medians)"
    return [title, "", *markdown_table(["what", "PyBullet", "MuJoCo", "MuJoCo / PyBullet"], rows)]


GOAL_TYPE_IDS = {"position": "IiwaReach-v0", "pose": "IiwaPoseReach-v0"}
GOAL_TYPE_VECTOR_ARMS = 16


def goal_type_step_us(calls: int, repeats: int) -> dict[str, float]:
    """The 1 kHz env step with zero torques [us, medians measured in alternation] of each goal type on the
    same arm, one env and per arm of a vector env of 16, and the pose step over the position step."""
    n_arms = GOAL_TYPE_VECTOR_ARMS
    envs = {goal_type: gym.make(env_id) for goal_type, env_id in GOAL_TYPE_IDS.items()}
    for env in envs.values():
        env.reset(seed=0)
    vectors = {goal_type: make_batched(n_arms, env_id) for goal_type, env_id in GOAL_TYPE_IDS.items()}
    runs = {goal_type: (stepper(env), calls) for goal_type, env in envs.items()}
    runs |= {
        f"vector_{goal_type}": (vector_stepper(vec), max(calls // n_arms, 1)) for goal_type, vec in vectors.items()
    }
    rates = median_rates(runs, repeats)
    for env in [*envs.values(), *vectors.values()]:
        env.close()
    figures = {f"{goal_type}_step_us": 1e6 / rates[goal_type] for goal_type in GOAL_TYPE_IDS}
    figures |= {
        f"vector_{goal_type}_arm_step_us": 1e6 / (n_arms * rates[f"vector_{goal_type}"]) for goal_type in GOAL_TYPE_IDS
    }
    return {
        **figures,
        "pose_over_position": figures["pose_step_us"] / figures["position_step_us"],
        "vector_pose_over_position": figures["vector_pose_arm_step_us"] / figures["vector_position_arm_step_us"],
    }
