"""Speed and accuracy of IiwaReach-v0 and its baselines, measured side by side in one process run.

    python scripts/benchmark.py                 # full run (a few minutes)
    python scripts/benchmark.py --quick         # a short run
    python scripts/benchmark.py --json out.json --markdown docs/benchmarks.md

Every rate is the median over --repeats runs. Peers (panda-gym PandaReach-v3, Gymnasium-Robotics
FetchReach-v4) and SB3's SubprocVecEnv are measured when installed (`pip install -e ".[bench]"`,
and the `rl` extra for SB3).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pybullet
from cli_common import fail

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import POLICIES, make_policy
from baselines.control.ik import solve_ik
from baselines.evaluation.episode import run_episode
from iiwa_env import RL_KWARGS
from iiwa_env.engines.bullet import BulletSim
from iiwa_env.robots import IIWA14, ROBOTS, RobotModel, RobotSpec

ROOT = Path(__file__).resolve().parents[1]
REPORT_UNREACHABLE = [0.38339707, -0.95646426, 1.01716708]
VEC_CONTROL_HZ = 100
BATCHED_ARM_COUNTS = (1, 4, 16, 64)
RL_BACKGROUND = ("control_freq", "gravity_compensation", "background_damping")
"""IiwaReachRL-v0's settings that change the cost of a step."""


def median_rates(runs: dict[str, tuple[Callable[[], None], int]], repeats: int) -> dict[str, float]:
    """Median calls per wall second of each (fn, calls) over `repeats` rounds. Each round runs every
    fn in turn, so the slow drifts of a shared machine's speed hit all of them alike."""
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, (fn, calls) in runs.items():
            start = time.perf_counter()
            for _ in range(calls):
                fn()
            rates[name].append(calls / (time.perf_counter() - start))
    return {name: statistics.median(values) for name, values in rates.items()}


def median_rate(fn: Callable[[], None], calls: int, repeats: int) -> float:
    """Median of calls / wall seconds over `repeats` runs of `calls` calls of fn."""
    return median_rates({"fn": (fn, calls)}, repeats)["fn"]


def torque_loop(sim: BulletSim) -> Callable[[], None]:
    """The bare torque loop on sim's body: read the joint states, send the torques, step."""
    cid, body, joints = sim.client_id, sim.robot_id, sim.joint_indices
    zeros = [0.0] * len(joints)

    def loop() -> None:
        pybullet.getJointStates(body, joints, physicsClientId=cid)
        pybullet.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL, forces=zeros, physicsClientId=cid)
        pybullet.stepSimulation(physicsClientId=cid)

    return loop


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


def stepper(env: gym.Env) -> Callable[[], None]:
    """One zero-action step of env, resetting at the end of an episode."""
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    return step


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
    per_arm = MujocoSim(spec, n_arms=n_arms)

    def python_period() -> None:
        n = spec.n_joints
        for _ in range(substeps):
            state = per_arm.joint_states_rows()
            per_arm.step_rows(actuation.applied_torque(tau_policy_nm, state[:, :n], state[:, n:])[0])

    sims = {
        threads: MujocoSim(
            spec, steps_per_call=substeps, n_arms=n_arms, background=actuation.background(), threads=threads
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
    base = rates["per-arm Python"]
    lines = ["", "MuJoCo, one control period of 16 arms with the background torques (periods/s, medians)", ""]
    lines += ["| stepping | periods/s | against per-arm Python |", "|---|---|---|"]
    lines += [f"| {name} | {rate:,.0f} | {rate / base:.2f} |" for name, rate in rates.items()]
    return lines


def engine_markdown(figures: dict[str, dict[str, float]]) -> list[str]:
    lines = [
        f"PyBullet against MuJoCo on {cpu_model()}, alternating in one run (medians)",
        "",
        "| what | PyBullet | MuJoCo | MuJoCo / PyBullet |",
        "|---|---|---|---|",
    ]
    for label, fig in figures.items():
        lines.append(f"| {label} | {fig['pybullet']:,.0f} | {fig['mujoco']:,.0f} | {fig['ratio']:.2f} |")
    return lines


def world_torque_loop(sim: BulletSim) -> Callable[[], None]:
    """The bare torque loop over every arm of sim's world: send each arm's torques, one
    `stepSimulation`, read each arm's joint states."""
    cid = sim.client_id
    bodies = [(arm.robot_id, arm.joint_indices) for arm in sim.arms]
    zeros = [0.0] * sim.spec.n_joints

    def loop() -> None:
        for body, joints in bodies:
            pybullet.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL, forces=zeros, physicsClientId=cid)
        pybullet.stepSimulation(physicsClientId=cid)
        for body, joints in bodies:
            pybullet.getJointStates(body, joints, physicsClientId=cid)

    return loop


def world_floor_loop(sim: BulletSim) -> Callable[[], None]:
    """The least that any env step over sim's world adds to the bare loop, done the env's way: the
    torques sent from an (N, n) array, the joint states read into one, and each end effector from
    Pinocchio's forward kinematics (the observation needs it, and only Pinocchio gives kinematics)."""
    model = RobotModel(sim.spec)
    n_joints = sim.spec.n_joints
    tau_nm = np.zeros((sim.n_arms, n_joints))

    def loop() -> None:
        sim.step_rows(tau_nm)
        model.fk_rows(sim.joint_states_rows()[:, :n_joints])

    return loop


def vector_stepper(vec: gym.vector.VectorEnv) -> Callable[[], None]:
    """One zero-action step of every arm of a vector env (it resets ended arms itself)."""
    actions = np.zeros(vec.action_space.shape, dtype=np.float32)
    return lambda: vec.step(actions)


def make_batched(n_arms: int, env_id: str = "IiwaReach-v0", **kwargs) -> gym.vector.VectorEnv:
    vec = gym.make_vec(env_id, num_envs=n_arms, vectorization_mode="vector_entry_point", **kwargs)
    vec.reset(seed=0)
    return vec


def batched_rates(calls: int, repeats: int, arm_counts: tuple[int, ...]) -> dict[str, dict[str, float]]:
    """The vector env (N arms in one world) at 1 kHz against the bare torque loop over the same
    N-arm world, the bare single-arm loop and the world's floor loop (`world_floor_loop`, on a
    world of its own), the four measured in alternation; arm-steps per second."""
    out = {}
    single = BulletSim(IIWA14)
    for n_arms in arm_counts:
        world, floor_world = BulletSim(IIWA14, n_arms=n_arms), BulletSim(IIWA14, n_arms=n_arms)
        vec = make_batched(n_arms)
        world_calls = max(calls // n_arms, 50)
        rates = median_rates(
            {
                "vector env": (vector_stepper(vec), world_calls),
                "bare world": (world_torque_loop(world), world_calls),
                "bare single arm": (torque_loop(single), calls),
                "floor": (world_floor_loop(floor_world), world_calls),
            },
            repeats,
        )
        vec_rate, world_rate, single_rate, floor_rate = (
            rates["vector env"] * n_arms,
            rates["bare world"] * n_arms,
            rates["bare single arm"],
            rates["floor"] * n_arms,
        )
        out[f"N = {n_arms}"] = {
            "arm_steps_per_s": vec_rate,
            "bare_world_arm_steps_per_s": world_rate,
            "bare_single_arm_steps_per_s": single_rate,
            "floor_arm_steps_per_s": floor_rate,
            "vs_bare_world": vec_rate / world_rate,
            "vs_bare_single_arm": vec_rate / single_rate,
            "bare_world_vs_single_arm": world_rate / single_rate,
            "floor_vs_bare_world": floor_rate / world_rate,
            "floor_vs_single_arm": floor_rate / single_rate,
        }
        vec.close()
        world.close()
        floor_world.close()
    single.close()
    return out


def batched_100hz_rates(calls: int, repeats: int, n_arms: int) -> dict[str, dict[str, float]]:
    """Simulated seconds per wall second at 100 Hz control: the vector env of n_arms, one env, the
    bare torque loops at 100 Hz (torques held for 10 physics steps of 1 ms) over an n_arms world and
    one arm, and PandaReach-v3 when installed, in alternation; the same for IiwaReachRL-v0's
    background torques (the bare loops are its physics too)."""
    out: dict[str, dict[str, float]] = {}
    substeps = 1000 // VEC_CONTROL_HZ
    bare_world = BulletSim(IIWA14, steps_per_call=substeps, n_arms=n_arms)
    bare_single = BulletSim(IIWA14, steps_per_call=substeps)
    peer = None
    with contextlib.suppress(Exception):  # a missing peer is reported by peer_rates
        import panda_gym  # noqa: F401

        peer = gym.make("PandaReach-v3")
        peer.reset(seed=0)
    for label, env_id, kwargs in [
        ("IiwaReach-v0, 100 Hz", "IiwaReach-v0", {"control_freq": VEC_CONTROL_HZ}),
        ("IiwaReachRL-v0 (100 Hz, g(q) and damping at 1 kHz)", "IiwaReachRL-v0", {}),
    ]:
        vec = make_batched(n_arms, env_id, **kwargs)
        env = gym.make(env_id, **kwargs)
        env.reset(seed=0)
        runs = {
            "vector env": (vector_stepper(vec), max(calls // (10 * n_arms), 20)),
            "single env": (stepper(env), max(calls // 10, 100)),
            "bare world": (world_torque_loop(bare_world), max(calls // (10 * n_arms), 20)),
            "bare single arm": (torque_loop(bare_single), max(calls // 10, 100)),
        }
        if peer is not None:
            runs["PandaReach-v3"] = (stepper(peer), max(calls // 40, 100))
        rates = median_rates(runs, repeats)
        fig = {
            "vector_env_sim_s_per_s": rates["vector env"] * n_arms / VEC_CONTROL_HZ,
            "single_env_sim_s_per_s": rates["single env"] / VEC_CONTROL_HZ,
            "bare_world_sim_s_per_s": rates["bare world"] * n_arms / VEC_CONTROL_HZ,
            "bare_single_arm_sim_s_per_s": rates["bare single arm"] / VEC_CONTROL_HZ,
        }
        if peer is not None:
            panda = fig["panda_reach_sim_s_per_s"] = rates["PandaReach-v3"] * control_dt_s(peer)
            fig["vector_env_vs_panda_reach"] = fig["vector_env_sim_s_per_s"] / panda
            fig["bare_world_vs_panda_reach"] = fig["bare_world_sim_s_per_s"] / panda
            fig["bare_single_arm_vs_panda_reach"] = fig["bare_single_arm_sim_s_per_s"] / panda
        out[f"{label}, N = {n_arms}"] = fig
        vec.close()
        env.close()
    bare_world.close()
    bare_single.close()
    if peer is not None:
        peer.close()
    return out


def _two_core_worker(args: tuple[str, int, int, object]) -> float:
    """One process of the two-core figures: a vector env (kind "vector env") or the bare torque loop
    over a world (kind "bare world") of n_arms at 1 kHz, stepped `calls` times after the barrier;
    returns its wall seconds."""
    kind, n_arms, calls, barrier = args
    if kind == "vector env":
        vec = make_batched(n_arms)
        step, close = vector_stepper(vec), vec.close
    else:
        world = BulletSim(IIWA14, n_arms=n_arms)
        step, close = world_torque_loop(world), world.close
    step()
    barrier.wait()
    start = time.perf_counter()
    for _ in range(calls):
        step()
    elapsed = time.perf_counter() - start
    close()
    return elapsed


def two_core_rates(calls: int, repeats: int, n_arms: int) -> dict[str, float]:
    """Two processes started together at 1 kHz: vector envs of n_arms / 2 arms each, the bare loops
    over worlds of n_arms / 2 arms and the bare single-arm loops (what two processes get on this
    machine); physics arm-steps per second in total, against the bare single-arm loop measured just
    before and after in this process."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    half = n_arms // 2
    half_calls = max(calls // half, 50)
    runs = {"vector env": (half, half_calls), "bare world": (half, half_calls), "bare single arm": (1, calls)}
    totals: dict[str, list[float]] = {kind: [] for kind in runs}
    singles = []
    single = BulletSim(IIWA14)
    with context.Manager() as manager, context.Pool(2) as pool:
        for _ in range(repeats):
            for kind, (arms, worker_calls) in runs.items():
                singles.append(median_rate(torque_loop(single), calls, 1))
                barrier = manager.Barrier(2)
                elapsed = pool.map(_two_core_worker, [(kind, arms, worker_calls, barrier)] * 2)
                totals[kind].append(2 * arms * worker_calls / max(elapsed))
            singles.append(median_rate(torque_loop(single), calls, 1))
    single.close()
    single_rate = statistics.median(singles)
    total = {kind: statistics.median(rates) for kind, rates in totals.items()}
    return {
        "arms": 2 * half,
        "arm_steps_per_s": total["vector env"],
        "bare_single_arm_steps_per_s": single_rate,
        "ratio": total["vector env"] / single_rate,
        "bare_world_arm_steps_per_s": total["bare world"],
        "bare_world_ratio": total["bare world"] / single_rate,
        "two_bare_single_arms_steps_per_s": total["bare single arm"],
        "two_bare_single_arms_ratio": total["bare single arm"] / single_rate,
    }


def batched_figures(calls: int, repeats: int) -> dict[str, object]:
    """Every figure of the vector env: 1 kHz against the bare loops, 100 Hz against one env and
    PandaReach-v3, and both cores."""
    return {
        "batched": batched_rates(calls, repeats, BATCHED_ARM_COUNTS),
        "batched_100hz": batched_100hz_rates(calls, repeats, 16),
        "two_cores": two_core_rates(calls, repeats, 16),
    }


def batched_markdown(figures: dict) -> list[str]:
    lines = [
        "",
        "| vector env, 1 kHz | arm-steps/s | bare loop, same world | bare loop, one arm | floor loop | vs same world "
        "| vs one arm | world vs one arm | floor vs same world | floor vs one arm |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, fig in figures["batched"].items():
        lines.append(
            f"| {label} | {fig['arm_steps_per_s']:,.0f} | {fig['bare_world_arm_steps_per_s']:,.0f} | "
            f"{fig['bare_single_arm_steps_per_s']:,.0f} | {fig['floor_arm_steps_per_s']:,.0f} | "
            f"{fig['vs_bare_world']:.2f} | {fig['vs_bare_single_arm']:.2f} | {fig['bare_world_vs_single_arm']:.2f} | "
            f"{fig['floor_vs_bare_world']:.2f} | {fig['floor_vs_single_arm']:.2f} |"
        )
    lines += [
        "",
        "| 100 Hz control, simulated s per wall s (one core) | vector env | one env | bare loop, same world "
        "| bare loop, one arm | PandaReach-v3 | vector / Panda | bare world / Panda | bare one arm / Panda |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, fig in figures["batched_100hz"].items():
        panda = fig.get("panda_reach_sim_s_per_s")
        ratios = [fig.get(f"{key}_vs_panda_reach") for key in ("vector_env", "bare_world", "bare_single_arm")]
        lines.append(
            f"| {label} | {fig['vector_env_sim_s_per_s']:.1f} | {fig['single_env_sim_s_per_s']:.1f} | "
            f"{fig['bare_world_sim_s_per_s']:.1f} | {fig['bare_single_arm_sim_s_per_s']:.1f} | "
            f"{'not installed' if panda is None else f'{panda:.1f}'} | "
            + " | ".join("" if ratio is None else f"{ratio:.1f}x" for ratio in ratios)
            + " |"
        )
    two = figures["two_cores"]
    lines += [
        "",
        f"Both cores, two processes of {two['arms'] // 2} arms each at 1 kHz: "
        f"{two['arm_steps_per_s']:,.0f} arm-steps/s in total, **{two['ratio']:.2f}x** the bare single-arm loop "
        f"({two['bare_single_arm_steps_per_s']:,.0f}/s); the bare loops in two processes: over worlds of "
        f"{two['arms'] // 2} arms {two['bare_world_arm_steps_per_s']:,.0f}/s ({two['bare_world_ratio']:.2f}x), "
        f"over one arm each {two['two_bare_single_arms_steps_per_s']:,.0f}/s "
        f"({two['two_bare_single_arms_ratio']:.2f}x).",
    ]
    return lines


def policy_figures(repeats: int) -> dict[str, dict[str, float]]:
    """Per scripted policy: median compute time per step and wall time of a whole 10 s episode."""
    out = {}
    for name in POLICIES:
        env = gym.make("IiwaReach-v0")
        policy = make_policy(name, env)
        results = [run_episode(env, policy, seed=0) for _ in range(repeats)]
        env.close()
        wall = statistics.median(r.wall_time_s for r in results)
        out[name] = {
            "compute_us": statistics.median(r.median_compute_us for r in results),
            "episode_wall_s": wall,
            "real_time_factor": statistics.median(r.sim_time_s for r in results) / wall,
        }
    return out


def agent_action_figures(calls: int, name: str = "iiwa14-reach-precise") -> dict[str, float]:
    """Median cost of one deterministic action of a shipped PPO agent [us]: SB3's `predict` and the actor's layers
    alone (`agents.deterministic_action`), timed in turn on each of `calls` normalised observations (the cost
    does not depend on their values), with the ratio."""
    from baselines.learning.agents import deterministic_action, load_agent

    model = load_agent(name).model
    observations = np.random.default_rng(0).normal(size=(calls, model.observation_space.shape[0]))
    predict_s, layers_s = [], []
    for obs in observations.astype(np.float32):
        t0 = time.perf_counter()
        model.predict(obs, deterministic=True)
        t1 = time.perf_counter()
        deterministic_action(model, obs)
        layers_s.append(time.perf_counter() - t1)
        predict_s.append(t1 - t0)
    predict_us, layers_us = 1e6 * float(np.median(predict_s)), 1e6 * float(np.median(layers_s))
    return {"agent": name, "predict_us": predict_us, "layers_us": layers_us, "ratio": predict_us / layers_us}


POLICY_STEP_PROBE = """
import json, sys, time
import gymnasium as gym, numpy as np
import iiwa_env
from baselines import make_policy
seeds, steps = json.loads(sys.argv[1]), int(sys.argv[2])
out = {}
env = gym.make("IiwaReach-v0", goal_sampling="random")
for name in ("joint_pd_ik", "resolved_rate", "impedance"):
    policy = make_policy(name, env)
    policy_s, step_s = [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        policy.reset(obs, info)
        for _ in range(steps):
            t0 = time.perf_counter()
            action = policy(obs)
            t1 = time.perf_counter()
            obs = env.step(action)[0]
            policy_s.append(t1 - t0)
            step_s.append(time.perf_counter() - t1)
    out[name] = {"policy_us": 1e6 * float(np.median(policy_s)), "env_step_us": 1e6 * float(np.median(step_s))}
env.close()
print(json.dumps(out))
"""
"""Per law on random goals: the median cost of a policy call and of the `env.step` that follows it, each
step timing both in turn (so both see the same machine state). Run in a subprocess so that another
commit's tree can be measured by the same code."""


def policy_step_figures(tree: Path, seeds: list[int], steps: int) -> dict[str, dict[str, float]]:
    """`POLICY_STEP_PROBE` in the code of `tree` (a checkout of this repository)."""
    done = subprocess.run(
        [sys.executable, "-c", POLICY_STEP_PROBE, json.dumps(seeds), str(steps)],
        cwd=tree,
        env={**os.environ, "PYTHONPATH": str(tree)},
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


TIME_COLUMNS = ("compute us/step", "real-time factor")
"""The main job's table columns that are times (they change with the machine's load)."""


def evaluate_run(tree: Path) -> tuple[float, list[list[str]]]:
    """Wall time [s] of the main job, `python scripts/evaluate.py`, in the code of `tree`, and the rows of
    the tables it printed without their time columns."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "scripts/evaluate.py", "--out", out],
            cwd=tree,
            env={**os.environ, "PYTHONPATH": str(tree)},
            capture_output=True,
            text=True,
            check=True,
        )
        return time.perf_counter() - start, table_rows_without_times(done.stdout)


def table_rows_without_times(text: str) -> list[list[str]]:
    """The cells of every Markdown table row in `text`, the `TIME_COLUMNS` left out."""
    rows, keep = [], None
    for line in text.splitlines():
        if not line.startswith("|"):
            keep = None
            continue
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if keep is None:  # a header row
            keep = [i for i, cell in enumerate(cells) if cell not in TIME_COLUMNS]
        rows.append([cells[i] for i in keep if i < len(cells)])
    return rows


@contextlib.contextmanager
def checkout(rev: str) -> Iterator[Path]:
    """A temporary git worktree of `rev` of this repository."""
    with tempfile.TemporaryDirectory() as parent:
        tree = Path(parent) / "tree"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(tree), rev], cwd=ROOT, capture_output=True, check=True
        )
        try:
            yield tree
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)


def against_figures(rev: str, repeats: int, *, evaluate: bool, steps: int) -> dict[str, object]:
    """Policy and env-step costs, and with `evaluate` the main job's wall time, of `rev` and of this
    tree, run alternately `repeats` times; medians and new / old ratios."""
    runs: dict[str, list] = {"old": [], "new": []}
    walls: dict[str, list[float]] = {"old": [], "new": []}
    tables: dict[str, list] = {}
    with checkout(rev) as old_tree:
        for _ in range(repeats):
            for label, tree in (("old", old_tree), ("new", ROOT)):
                runs[label].append(policy_step_figures(tree, [1000, 1001], steps))
                if evaluate:
                    wall_s, tables[label] = evaluate_run(tree)
                    walls[label].append(wall_s)
    figures: dict[str, object] = {"rev": rev, "repeats": repeats}
    if evaluate:
        figures["tables_equal_but_times"] = tables["old"] == tables["new"]
    for label, samples in runs.items():
        figures[label] = {
            name: {key: statistics.median(run[name][key] for run in samples) for key in samples[0][name]}
            for name in samples[0]
        }
        if evaluate:
            figures[f"{label}_evaluate_wall_s"] = statistics.median(walls[label])
    return figures


def against_markdown(fig: dict) -> list[str]:
    """The policy costs of both commits and their ratios to the env step, and the main job's wall times."""
    lines = [
        f"| law | policy us/step, {fig['rev']} | env.step us | policy / env.step | policy us/step, this tree "
        "| env.step us | policy / env.step | new / old policy |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, new in fig["new"].items():
        old = fig["old"][name]
        cells = [
            f"{f['policy_us']:.1f} | {f['env_step_us']:.1f} | {f['policy_us'] / f['env_step_us']:.2f}"
            for f in (old, new)
        ]
        lines.append(f"| {name} | {cells[0]} | {cells[1]} | {new['policy_us'] / old['policy_us']:.2f} |")
    if "new_evaluate_wall_s" in fig:
        old_s, new_s = fig["old_evaluate_wall_s"], fig["new_evaluate_wall_s"]
        lines += [
            "",
            f"`python scripts/evaluate.py`: {old_s:.0f} s on {fig['rev']}, {new_s:.0f} s on this tree "
            f"({new_s / old_s:.2f} of the old wall time; medians of {fig['repeats']} alternating runs); its tables "
            + ("equal" if fig["tables_equal_but_times"] else "DIFFER")
            + f" in every column but {' and '.join(TIME_COLUMNS)}.",
        ]
    return lines


def ik_figures(n_targets: int, spec: RobotSpec = IIWA14) -> dict[str, float]:
    """IK from the arm's start posture on FK of uniform in-limit configurations, plain and with the arm's
    null-space posture, and one unreachable target (the report's on the iiwa, else one beyond the sphere)."""
    model = RobotModel(spec)
    rng = np.random.default_rng(0)
    lower, upper = spec.position_limits
    q_start = np.array(spec.q_start)
    out: dict[str, float] = {"targets": n_targets}
    targets = [model.fk(rng.uniform(lower, upper)) for _ in range(n_targets)]
    for label, q_null in (("", None), ("posture_", np.array(spec.q_null))):
        times, errors, ok = [], [], 0
        for target in targets:
            start = time.perf_counter()
            result = solve_ik(model, target, q_init=q_start, q_null=q_null)
            times.append(time.perf_counter() - start)
            errors.append(result.error)
            ok += bool(result.converged and np.all(result.q >= lower) and np.all(result.q <= upper))
        out[f"{label}success_rate"] = ok / n_targets
        out[f"{label}median_ms"] = 1e3 * float(np.median(times))
        out[f"{label}p99_ms"] = 1e3 * float(np.percentile(times, 99))
        out[f"{label}median_error_m"] = float(np.median(errors))
    sphere = model.reach_sphere
    beyond = sphere.p_world_centre + np.array([0.0, sphere.radius_m + 0.05, 0.0])
    unreachable_target = np.array(REPORT_UNREACHABLE) if spec is IIWA14 else beyond
    start = time.perf_counter()
    unreachable = solve_ik(model, unreachable_target, q_init=q_start)
    out["unreachable_ms"] = 1e3 * (time.perf_counter() - start)
    out["unreachable_converged"] = unreachable.converged
    return out


def ik_per_arm(n_targets: int) -> dict[str, dict[str, float]]:
    """`ik_figures` on every arm of the catalogue that can be built here (example-robot-data's need the
    `arms` extra)."""
    out = {}
    for name in ROBOTS:
        try:
            spec = ROBOTS[name]
        except ModuleNotFoundError:
            continue
        out[name] = ik_figures(n_targets, spec)
    return out


def ik_markdown(per_arm: dict[str, dict[str, float]]) -> list[str]:
    """One row per arm: IK success, times and the unreachable target's answer."""
    lines = [
        "| IK from the start posture, per arm | targets | converged to 1e-6 m in limits | median / p99 ms | "
        "with the null-space posture: converged, median / p99 ms | an unreachable target |",
        "|---|---|---|---|---|---|",
    ]
    for name, ik in per_arm.items():
        lines.append(
            f"| {name} | {ik['targets']} | {100 * ik['success_rate']:.2f} % | "
            f"{ik['median_ms']:.2f} / {ik['p99_ms']:.2f} | "
            f"{100 * ik['posture_success_rate']:.2f} %, {ik['posture_median_ms']:.2f} / {ik['posture_p99_ms']:.2f} | "
            f"{ik['unreachable_ms']:.1f} ms (converged={ik['unreachable_converged']}) |"
        )
    return lines


TRAC_IK_PUBLISHED = {"iiwa14": (99.92, 0.28, 38.0), "panda": (99.88, 0.37, 62.0)}
"""TRAC-IK's README table: (TRAC-IK success %, its mean ms per solved pose, KDL's success %) on 10,000 poses."""


def pose_ik_figures(n_poses: int, spec: RobotSpec = IIWA14, tol: float = 1e-5) -> dict[str, float]:
    """Pose IK on TRAC-IK's benchmark protocol (trac_ik_examples/src/ik_tests.cpp): targets are the poses
    of uniform random in-limit configurations, every solve starts from the configuration midway between
    the limits, success is the position [m] and rotation [rad] errors within `tol`, in the limits."""
    model = RobotModel(spec)
    rng = np.random.default_rng(1)
    lower, upper = spec.position_limits
    nominal = 0.5 * (lower + upper)
    targets = [model.pose_and_jacobian(rng.uniform(lower, upper))[0] for _ in range(n_poses)]
    times, solved_times, failures = [], [], []
    timeout_s = 0.005  # TRAC-IK's benchmark gives each solve 5 ms
    for index, target in enumerate(targets):
        start = time.perf_counter()
        result = solve_ik(model, target, q_init=nominal, tol=tol, seed=index)
        elapsed = time.perf_counter() - start
        times.append(elapsed)
        if result.converged and np.all(result.q >= lower) and np.all(result.q <= upper):
            solved_times.append(elapsed)
        else:
            failures.append(index)
    return {
        "poses": n_poses,
        "success_rate": len(solved_times) / n_poses,
        "within_timeout_rate": sum(t <= timeout_s for t in solved_times) / n_poses,
        "mean_solved_ms": 1e3 * float(np.mean(solved_times)),
        "median_ms": 1e3 * float(np.median(times)),
        "p99_ms": 1e3 * float(np.percentile(times, 99)),
        "max_ms": 1e3 * float(np.max(times)),
        "failures": failures[:10],
    }


def pose_ik_markdown(per_arm: dict[str, dict[str, float]]) -> list[str]:
    """Pose IK beside TRAC-IK's and KDL's published figures."""
    lines = [
        "| arm | poses | solved (tol 1e-5) | solved within 5 ms | mean ms per solved pose | median / p99 / max ms | "
        "failures (pose index) | TRAC-IK (5 ms): solved, mean ms | KDL: solved |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, ik in per_arm.items():
        trac = TRAC_IK_PUBLISHED.get(name)
        published = f"{trac[0]:.2f} %, {trac[1]:.2f} | {trac[2]:.0f} %" if trac else "- | -"
        lines.append(
            f"| {name} | {ik['poses']:,} | {100 * ik['success_rate']:.2f} % | "
            f"{100 * ik['within_timeout_rate']:.2f} % | {ik['mean_solved_ms']:.3f} | "
            f"{ik['median_ms']:.3f} / {ik['p99_ms']:.2f} / {ik['max_ms']:.1f} | {ik['failures'] or '-'} | {published} |"
        )
    return lines


def control_dt_s(env: gym.Env) -> float:
    """A peer env's control period [s]: its `dt`, or its simulation's (panda-gym keeps it there)."""
    return float(getattr(env.unwrapped, "dt", None) or env.unwrapped.sim.dt)


def peer_rates(calls: int, repeats: int) -> dict[str, dict[str, float]]:
    """PandaReach-v3 and FetchReach-v4 with zero actions, when their packages are installed."""
    out = {}
    peers = [("PandaReach-v3", "panda_gym", None), ("FetchReach-v4", "gymnasium_robotics", "register_envs")]
    for env_id, module_name, register in peers:
        try:
            module = __import__(module_name)
            if register:
                gym.register_envs(module)
            env = gym.make(env_id)
        except Exception as error:  # a missing or broken peer is reported, not fatal
            out[env_id] = {"error": f"{type(error).__name__}: {error}"[:200]}
            continue
        env.reset(seed=0)
        dt = control_dt_s(env)
        steps = median_rate(stepper(env), max(calls // 20, 200), repeats)
        out[env_id] = {"steps_per_s": steps, "sim_s_per_s": steps * dt, "control_dt_s": dt}
        env.close()
    return out


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else what `platform` knows: rates differ
    between machines, and so do ratios (Python overhead and the C++ simulator scale differently)."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def versions() -> dict[str, str]:
    out = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "cpus": str(len(os.sched_getaffinity(0))),
    }
    for dist in (
        "pybullet",
        "pin",
        "gymnasium",
        "numpy",
        "stable-baselines3",
        "panda-gym",
        "gymnasium-robotics",
        "mujoco",
    ):
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            out[dist] = importlib.metadata.version(dist)
    return out


def ray_figures(episodes: int) -> dict[str, float]:
    """scripts/robustness.py's quick sweep (every point, `episodes` episodes each) serially and as Ray
    tasks on 2 local workers, in the same run: episodes per second of each, the Ray figure with and
    without starting the Ray instance."""
    import ray

    from baselines.evaluation.robustness import QUICK_SWEEPS, run_sweeps

    start = time.perf_counter()
    rows = run_sweeps(QUICK_SWEEPS, episodes, list(POLICIES))
    serial_s = time.perf_counter() - start
    n = sum(r["episodes"] for r in rows)
    start = time.perf_counter()
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    started_s = time.perf_counter() - start
    parallel = run_sweeps(QUICK_SWEEPS, episodes, list(POLICIES), workers=2)
    parallel_s = time.perf_counter() - start
    ray.shutdown()
    if parallel != rows:
        raise RuntimeError("the Ray sweep's results differ from the serial sweep's")
    return {
        "episodes": n,
        "serial_episodes_per_s": n / serial_s,
        "ray2_episodes_per_s": n / parallel_s,
        "ray2_episodes_per_s_after_start": n / (parallel_s - started_s),
        "ray_start_s": started_s,
    }


def ray_markdown(fig: dict[str, float]) -> list[str]:
    serial = fig["serial_episodes_per_s"]
    return [
        "",
        f"| robustness.py quick sweep, {fig['episodes']} episodes | episodes/s | vs serial |",
        "|---|---|---|",
        f"| serial | {serial:.2f} | 1.00 |",
        f"| Ray, 2 local workers (incl. {fig['ray_start_s']:.1f} s to start Ray) | "
        f"{fig['ray2_episodes_per_s']:.2f} | {fig['ray2_episodes_per_s'] / serial:.2f} |",
        f"| Ray, 2 local workers, Ray already running | {fig['ray2_episodes_per_s_after_start']:.2f} | "
        f"{fig['ray2_episodes_per_s_after_start'] / serial:.2f} |",
    ]


def markdown(figures: dict) -> str:
    """All figures as Markdown tables."""
    bare = figures["bare"]["bare_torque_loop"]
    lines = [
        "| what | steps/s | simulated s per wall s | physics steps / bare torque loop (measured in alternation) |",
        "|---|---|---|---|",
    ]
    lines.append(
        f"| `stepSimulation` alone | {figures['bare']['stepSimulation']:,.0f} | "
        f"{figures['bare']['stepSimulation'] / 1000:.1f} | {figures['bare']['stepSimulation'] / bare:.2f} |"
    )
    lines.append(
        f"| bare torque loop (read {IIWA14.n_joints} states, send {IIWA14.n_joints} torques, step) | "
        f"{bare:,.0f} | {bare / 1000:.1f} | 1.00 |"
    )
    for label, fig in figures["env"].items():
        if "steps_per_s" in fig:
            lines.append(
                f"| IiwaReach-v0 `env.step`, {label} | {fig['steps_per_s']:,.0f} | {fig['sim_s_per_s']:.1f} | "
                f"{fig['ratio_to_bare']:.2f} (loop {fig['paired_bare_torque_loop']:,.0f}/s) |"
            )
    for label, fig in figures["vector"].items():
        lines.append(f"| {label}, {VEC_CONTROL_HZ} Hz | {fig['steps_per_s']:,.0f} | {fig['sim_s_per_s']:.1f} | |")
    for label, fig in figures["peers"].items():
        if "error" in fig:
            lines.append(f"| {label} | not measured: {fig['error']} | | |")
        else:
            lines.append(
                f"| {label} ({fig['control_dt_s'] * 1e3:.0f} ms per step) | {fig['steps_per_s']:,.0f} | "
                f"{fig['sim_s_per_s']:.1f} | |"
            )
    resets = figures["env"]["reset (random goals)"]["resets_per_s"]
    lines += ["", f"`reset` with random goals: {resets:,.0f} per second.", ""]
    lines += ["| policy | compute us/step (median) | 10 s episode wall s | real-time factor |", "|---|---|---|---|"]
    for name, fig in figures["policies"].items():
        lines.append(
            f"| {name} | {fig['compute_us']:.0f} | {fig['episode_wall_s']:.2f} | {fig['real_time_factor']:.1f} |"
        )
    lines += ["", *ik_markdown(figures["ik"])]
    lines += ["", "Versions: " + ", ".join(f"{k} {v}" for k, v in figures["versions"].items())]
    return "\n".join(lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, repeats and IK targets")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--ik-targets", type=int, default=None, help="IK targets (default 2,000; 10,000 with --ik)")
    parser.add_argument("--json", default=None, help="write the figures to this JSON file")
    parser.add_argument("--markdown", default=None, help="write the tables to this Markdown file")
    parser.add_argument(
        "--ray-episodes", type=int, default=0, help="also time robustness.py's quick sweep on Ray (episodes per point)"
    )
    parser.add_argument("--ray-only", action="store_true", help="only the Ray figure")
    parser.add_argument("--ik-only", action="store_true", help="only the IK figures, on every arm of the catalogue")
    parser.add_argument(
        "--ik",
        nargs="*",
        metavar="ARM",
        default=None,
        help="only pose IK on TRAC-IK's protocol (--ik-targets poses, default 10,000) for these arms "
        "(default: iiwa14 panda)",
    )
    parser.add_argument(
        "--batched-only", action="store_true", help="only the vector env's figures (N arms in one world)"
    )
    parser.add_argument("--policies-only", action="store_true", help="only each law's cost per step against env.step's")
    parser.add_argument(
        "--agent-only", action="store_true", help="only an agent's action: SB3's predict against its actor's layers"
    )
    parser.add_argument(
        "--engines-only", action="store_true", help="only PyBullet against MuJoCo (the mujoco extra), alternating"
    )
    parser.add_argument(
        "--against",
        default=None,
        metavar="REV",
        help="with --policies-only: the same figures for commit REV too, alternating (git worktree)",
    )
    parser.add_argument(
        "--evaluate", action="store_true", help="with --against: also time the main job (scripts/evaluate.py) on both"
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.ik_targets is None:
        args.ik_targets = 10_000 if args.ik is not None else 2000
    if args.repeats < 1 or args.ik_targets < 1:
        fail("benchmark.py", "--repeats and --ik-targets must be >= 1")
    calls = 2000 if args.quick else 20000
    repeats = 3 if args.quick else args.repeats
    if args.ray_only:
        text = "\n".join(ray_markdown(ray_figures(max(args.ray_episodes, 1)))[1:])
        print(text)
        return 0

    if args.ik_only:
        print("\n".join(ik_markdown(ik_per_arm(args.ik_targets))))
        return 0
    if args.ik is not None:
        return pose_ik_only(args)

    if args.policies_only:
        return policies_only(args, repeats)

    if args.agent_only:
        return agent_only(args)

    if args.engines_only:
        try:
            figures = engine_rates(calls, repeats)
            periods = rollout_rates(max(calls // 10, 200), repeats)
        except ImportError as error:
            fail("benchmark.py", str(error))
        print("\n".join(engine_markdown(figures) + rollout_markdown(periods)))
        figures["rollout"] = periods
        if args.json:
            Path(args.json).write_text(json.dumps(figures, indent=1))
        return 0

    if args.batched_only:
        figures = batched_figures(calls, repeats)
        print("\n".join(batched_markdown(figures)[1:]))
        if args.json:
            Path(args.json).write_text(json.dumps(figures, indent=1))
        return 0

    figures = {
        "versions": versions(),
        "bare": bare_loops(calls, repeats),
        "env": env_rates(calls, repeats),
        "vector": vector_rates(calls, repeats),
        "peers": peer_rates(calls, repeats),
        "policies": policy_figures(1 if args.quick else 3),
        "ik": ik_per_arm(200 if args.quick else args.ik_targets),
    }
    figures.update(batched_figures(calls, repeats))
    text = markdown(figures) + "\n" + "\n".join(batched_markdown(figures))
    if args.ray_episodes:
        figures["ray"] = ray_figures(args.ray_episodes)
        text += "\n" + "\n".join(ray_markdown(figures["ray"]))
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
    return 0


def pose_ik_only(args: argparse.Namespace) -> int:
    """`--ik`: pose IK on TRAC-IK's protocol for the named arms."""
    arms = args.ik or ["iiwa14", "panda"]
    unknown = [arm for arm in arms if arm not in ROBOTS]
    if unknown:
        fail("benchmark.py", f"unknown arm {unknown[0]!r}; known: {', '.join(ROBOTS)}")
    try:
        per_arm = {arm: pose_ik_figures(args.ik_targets, ROBOTS[arm]) for arm in arms}
    except ImportError as error:
        fail("benchmark.py", str(error))
    print(f"pose IK on {cpu_model()}, one core")
    print("\n".join(pose_ik_markdown(per_arm)))
    if args.json:
        Path(args.json).write_text(json.dumps(per_arm, indent=1))
    return 0


def agent_only(args: argparse.Namespace) -> int:
    """`--agent-only`: a shipped agent's action through SB3's predict and through its actor's layers."""
    try:
        fig = agent_action_figures(500 if args.quick else 5000)
    except ImportError as error:
        fail("benchmark.py", f"{error}: the agent needs the rl extra")
    print(
        f"{fig['agent']}: predict {fig['predict_us']:.0f} us, actor layers {fig['layers_us']:.0f} us, "
        f"ratio {fig['ratio']:.1f}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(fig, indent=1))
    return 0


def policies_only(args: argparse.Namespace, repeats: int) -> int:
    """`--policies-only`: this tree's per-step costs, or with `--against` both commits' in alternation."""
    steps = 500 if args.quick else 4000
    if args.against is None:
        figures = policy_step_figures(ROOT, [1000, 1001], steps)
        for name, fig in figures.items():
            ratio = fig["policy_us"] / fig["env_step_us"]
            print(f"{name}: policy {fig['policy_us']:.1f} us, env.step {fig['env_step_us']:.1f} us, ratio {ratio:.2f}")
        return 0
    try:
        figures = against_figures(args.against, repeats, evaluate=args.evaluate, steps=steps)
    except subprocess.CalledProcessError as error:
        fail(
            "benchmark.py",
            f"measuring {args.against} failed: {' '.join(map(str, error.cmd[:3]))} exited {error.returncode}",
        )
    print("\n".join(against_markdown(figures)))
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
