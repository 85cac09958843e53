"""Speed and accuracy figures of IiwaReach-v0 and its baselines, measured side by side in one run.

    python scripts/benchmark.py           # full run
    python scripts/benchmark.py --quick   # a short run

Prints a Markdown table and writes JSON (--json). Figures are medians over --repeats.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time

import gymnasium as gym
import numpy as np
import pybullet

import iiwa_env  # noqa: F401
from baselines import make_policy
from baselines.evaluate import run_episode
from baselines.ik import solve_ik
from iiwa_env.robot import IIWA14, RobotModel
from iiwa_env.sim import BulletSim

REPORT_UNREACHABLE = [0.38339707, -0.95646426, 1.01716708]


def rate(fn, n: int, repeats: int) -> float:
    """Median calls per second of fn over `repeats` runs of n calls."""
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        rates.append(n / (time.perf_counter() - start))
    return statistics.median(rates)


def bare_loops(n: int, repeats: int) -> dict[str, float]:
    sim = BulletSim(IIWA14)
    cid, body, joints = sim.client_id, sim.robot_id, sim.joint_indices
    zeros = [0.0] * len(joints)

    def torque_loop() -> None:
        pybullet.getJointStates(body, joints, physicsClientId=cid)
        pybullet.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL, forces=zeros, physicsClientId=cid)
        pybullet.stepSimulation(physicsClientId=cid)

    out = {
        "stepSimulation": rate(lambda: pybullet.stepSimulation(physicsClientId=cid), n, repeats),
        "bare_torque_loop": rate(torque_loop, n, repeats),
    }
    sim.close()
    return out


def env_rate(n: int, repeats: int, **kwargs) -> float:
    env = gym.make("IiwaReach-v0", **kwargs).unwrapped
    env.reset(seed=0)
    action = np.zeros(7, dtype=np.float32)

    def step() -> None:
        if env.step(action)[3]:
            env.reset()

    value = rate(step, n, repeats)
    env.close()
    return value


def policy_figures(repeats: int) -> dict[str, dict[str, float]]:
    """Per scripted policy: median compute time per step and wall time of a whole 10 s episode."""
    out = {}
    for name in ("joint_pd_ik", "resolved_rate", "impedance"):
        env = gym.make("IiwaReach-v0")
        policy = make_policy(name, env)
        results = [run_episode(env, policy, seed=0) for _ in range(repeats)]
        env.close()
        out[name] = {
            "compute_us": statistics.median(r.median_compute_us for r in results),
            "episode_wall_s": statistics.median(r.wall_time_s for r in results),
        }
    return out


def ik_figures(n_targets: int) -> dict[str, float]:
    model = RobotModel(IIWA14)
    rng = np.random.default_rng(0)
    lower, upper = IIWA14.position_limits
    times, errors, ok = [], [], 0
    for _ in range(n_targets):
        target = model.fk(rng.uniform(lower, upper))
        start = time.perf_counter()
        result = solve_ik(model, target)
        times.append(time.perf_counter() - start)
        errors.append(result.error)
        in_limits = np.all(result.q >= lower) and np.all(result.q <= upper)
        ok += bool(result.converged and in_limits)
    start = time.perf_counter()
    unreachable = solve_ik(model, np.array(REPORT_UNREACHABLE))
    unreachable_ms = 1e3 * (time.perf_counter() - start)
    return {
        "targets": n_targets,
        "success_rate": ok / n_targets,
        "median_ms": 1e3 * float(np.median(times)),
        "p99_ms": 1e3 * float(np.percentile(times, 99)),
        "median_error_m": float(np.median(errors)),
        "unreachable_ms": unreachable_ms,
        "unreachable_converged": unreachable.converged,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and targets")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", default=None, help="write the figures to this JSON file")
    args = parser.parse_args(argv)
    n = 2000 if args.quick else 20000
    repeats = 3 if args.quick else args.repeats

    bare = bare_loops(n, repeats)
    env_1khz = env_rate(n, repeats)
    env_1khz_gc = env_rate(n, repeats, gravity_compensation=True)
    env_100hz = env_rate(n // 10, repeats, control_freq=100)
    env_100hz_gc = env_rate(n // 10, repeats, control_freq=100, gravity_compensation=True)
    policies = policy_figures(1 if args.quick else 3)
    ik = ik_figures(200 if args.quick else 2000)

    figures = {
        "machine": {
            "python": platform.python_version(),
            "pybullet": pybullet.__version__ if hasattr(pybullet, "__version__") else "3.2.x",
            "platform": platform.platform(),
        },
        "bare": bare,
        "env_steps_per_s": {
            "1kHz": env_1khz,
            "1kHz_gravity_comp": env_1khz_gc,
            "100Hz": env_100hz,
            "100Hz_gravity_comp": env_100hz_gc,
        },
        "policies": policies,
        "ik": ik,
    }
    lines = [
        "| what | steps/s | simulated s per wall s | ratio to bare torque loop |",
        "|---|---|---|---|",
        f"| stepSimulation alone | {bare['stepSimulation']:,.0f} | {bare['stepSimulation'] / 1000:.1f} | "
        f"{bare['stepSimulation'] / bare['bare_torque_loop']:.2f} |",
        f"| bare torque loop (read 7 states, send 7 torques, step) | {bare['bare_torque_loop']:,.0f} | "
        f"{bare['bare_torque_loop'] / 1000:.1f} | 1.00 |",
    ]
    for label, steps, control_hz in [
        ("env.step, 1 kHz", env_1khz, 1000),
        ("env.step, 1 kHz, gravity comp.", env_1khz_gc, 1000),
        ("env.step, 100 Hz", env_100hz, 100),
        ("env.step, 100 Hz, gravity comp.", env_100hz_gc, 100),
    ]:
        physics_steps = steps * 1000 / control_hz
        lines.append(
            f"| {label} | {steps:,.0f} | {steps / control_hz:.1f} | {physics_steps / bare['bare_torque_loop']:.2f} |"
        )
    lines += ["", "| policy | compute us/step (median) | 10 s episode wall s | real-time factor |", "|---|---|---|---|"]
    for name, fig in policies.items():
        lines.append(
            f"| {name} | {fig['compute_us']:.0f} | {fig['episode_wall_s']:.2f} | {10 / fig['episode_wall_s']:.1f} |"
        )
    lines += ["", "| IK (from q = 0) | value |", "|---|---|"]
    lines += [
        f"| targets | {ik['targets']} |",
        f"| converged to 1e-6 m, in limits | {100 * ik['success_rate']:.2f} % |",
        f"| median solve | {ik['median_ms']:.2f} ms |",
        f"| p99 solve | {ik['p99_ms']:.2f} ms |",
        f"| median error | {ik['median_error_m']:.1e} m |",
        f"| unreachable target answered in | {ik['unreachable_ms']:.2f} ms (converged={ik['unreachable_converged']}) |",
    ]
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(figures, handle, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
