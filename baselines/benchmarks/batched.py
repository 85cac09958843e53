"""The vector env's figures: N arms in one world against the bare loops of the same world and of one arm, at
1 kHz and at 100 Hz, and both cores in two processes."""

from __future__ import annotations

import contextlib
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pybullet

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines.benchmarks.loops import VEC_CONTROL_HZ, control_dt_s, make_batched, stepper, torque_loop, vector_stepper
from baselines.benchmarks.timing import median_rate, median_rates
from baselines.evaluation.tables import markdown_table
from iiwa_env.engines.bullet import BulletSim
from iiwa_env.robots import IIWA14, RobotModel
from iiwa_env.world import SimWorld

BATCHED_ARM_COUNTS = (1, 4, 16, 64)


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


def batched_rates(calls: int, repeats: int, arm_counts: tuple[int, ...]) -> dict[str, dict[str, float]]:
    """The vector env (N arms in one world) at 1 kHz against the bare torque loop over the same
    N-arm world, the bare single-arm loop and the world's floor loop (`world_floor_loop`, on a
    world of its own), the four measured in alternation; arm-steps per second."""
    out = {}
    single = BulletSim(IIWA14)
    for n_arms in arm_counts:
        world, floor_world = BulletSim(IIWA14, SimWorld(n_arms=n_arms)), BulletSim(IIWA14, SimWorld(n_arms=n_arms))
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
    bare_world = BulletSim(IIWA14, SimWorld(steps_per_call=substeps, n_arms=n_arms))
    bare_single = BulletSim(IIWA14, SimWorld(steps_per_call=substeps))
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
        world = BulletSim(IIWA14, SimWorld(n_arms=n_arms))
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


BATCHED_HEADERS = (
    "vector env, 1 kHz",
    "arm-steps/s",
    "bare loop, same world",
    "bare loop, one arm",
    "floor loop",
    "vs same world",
    "vs one arm",
    "world vs one arm",
    "floor vs same world",
    "floor vs one arm",
)
HUNDRED_HZ_HEADERS = (
    "100 Hz control, simulated s per wall s (one core)",
    "vector env",
    "one env",
    "bare loop, same world",
    "bare loop, one arm",
    "PandaReach-v3",
    "vector / Panda",
    "bare world / Panda",
    "bare one arm / Panda",
)


def batched_markdown(figures: dict) -> list[str]:
    """The 1 kHz table, the 100 Hz table and the two-core line."""
    rates = ("arm_steps_per_s", "bare_world_arm_steps_per_s", "bare_single_arm_steps_per_s", "floor_arm_steps_per_s")
    ratios = ("vs_bare_world", "vs_bare_single_arm", "bare_world_vs_single_arm", "floor_vs_bare_world")
    rows = [
        [
            label,
            *(f"{fig[key]:,.0f}" for key in rates),
            *(f"{fig[key]:.2f}" for key in ratios),
            f"{fig['floor_vs_single_arm']:.2f}",
        ]
        for label, fig in figures["batched"].items()
    ]
    lines = [
        "",
        *markdown_table(BATCHED_HEADERS, rows),
        "",
        *markdown_table(HUNDRED_HZ_HEADERS, _hundred_hz_rows(figures)),
    ]
    return [*lines, "", _two_core_line(figures["two_cores"])]


def _hundred_hz_rows(figures: dict) -> list[list[str]]:
    rows = []
    for label, fig in figures["batched_100hz"].items():
        panda = fig.get("panda_reach_sim_s_per_s")
        ratios = [fig.get(f"{key}_vs_panda_reach") for key in ("vector_env", "bare_world", "bare_single_arm")]
        sims = (
            "vector_env_sim_s_per_s",
            "single_env_sim_s_per_s",
            "bare_world_sim_s_per_s",
            "bare_single_arm_sim_s_per_s",
        )
        rows.append(
            [
                label,
                *(f"{fig[key]:.1f}" for key in sims),
                "not installed" if panda is None else f"{panda:.1f}",
                *("" if ratio is None else f"{ratio:.1f}x" for ratio in ratios),
            ]
        )
    return rows


def _two_core_line(two: dict) -> str:
    return (
        f"Both cores, two processes of {two['arms'] // 2} arms each at 1 kHz: "
        f"{two['arm_steps_per_s']:,.0f} arm-steps/s in total, **{two['ratio']:.2f}x** the bare single-arm loop "
        f"({two['bare_single_arm_steps_per_s']:,.0f}/s); the bare loops in two processes: over worlds of "
        f"{two['arms'] // 2} arms {two['bare_world_arm_steps_per_s']:,.0f}/s ({two['bare_world_ratio']:.2f}x), "
        f"over one arm each {two['two_bare_single_arms_steps_per_s']:,.0f}/s "
        f"({two['two_bare_single_arms_ratio']:.2f}x)."
    )
