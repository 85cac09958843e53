"""Soak test: a million env steps with random actions and 10,000 resets, watching for NaN, leaks.

    python scripts/soak.py                 # 1,000,000 steps, 10,000 resets
    python scripts/soak.py --steps 100000 --resets 1000

Prints what it measured; exits 1 if any observation or reward was not finite, the body count
grew, or resident memory grew by more than --max-growth-mb.
"""

from __future__ import annotations

import argparse
import sys
import time

import gymnasium as gym
import numpy as np
from cli_common import fail

import iiwa_env  # noqa: F401  (registers the env ids)


def resident_mb() -> float:
    """Resident set size of this process [MiB] (Linux /proc)."""
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * 4096 / 2**20


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--resets", type=int, default=10_000)
    parser.add_argument("--episode-steps", type=int, default=1000, help="random-action steps between resets")
    parser.add_argument("--max-growth-mb", type=float, default=20.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if min(args.steps, args.resets, args.episode_steps) < 1:
        fail("soak.py", "--steps, --resets and --episode-steps must be >= 1")

    rng = np.random.default_rng(args.seed)
    env = gym.make("IiwaReach-v0", goal_sampling="random", init_qpos_noise=0.1).unwrapped
    env.reset(seed=args.seed)
    n_joints, layout = env.model.n_joints, env.obs_layout
    for _ in range(2000):  # warm up allocators before the baseline is read
        env.step(rng.uniform(-1, 1, n_joints).astype(np.float32))
    memory_start, bodies_start = resident_mb(), env.sim.count_bodies()
    bad, episodes, max_speed = 0, 0, 0.0
    start = time.perf_counter()
    for step in range(args.steps):
        if step % args.episode_steps == 0:
            env.reset(seed=int(rng.integers(2**31)))
            episodes += 1
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, n_joints).astype(np.float32))
        if not (np.all(np.isfinite(obs)) and np.isfinite(reward)):
            bad += 1
        max_speed = max(max_speed, float(np.max(np.abs(layout.unpack(obs).dq))))
        if terminated or truncated:
            env.reset()
    steps_s = time.perf_counter() - start
    memory_after_steps = resident_mb()
    start = time.perf_counter()
    for k in range(args.resets):
        env.reset(seed=k)
    resets_s = time.perf_counter() - start
    memory_end, bodies_end = resident_mb(), env.sim.count_bodies()
    env.close()

    growth = memory_end - memory_start
    print(
        f"steps: {args.steps:,} random-action steps in {episodes:,} episodes, {steps_s:.0f} s "
        f"({args.steps / steps_s:,.0f} steps/s); non-finite observations or rewards: {bad}"
    )
    print(f"largest joint speed seen: {max_speed:.1f} rad/s (PyBullet clamp: 100)")
    print(f"resets: {args.resets:,} in {resets_s:.1f} s; PyBullet bodies {bodies_start} -> {bodies_end}")
    print(
        f"resident memory: {memory_start:.1f} MiB -> {memory_after_steps:.1f} after the steps -> "
        f"{memory_end:.1f} after the resets (growth {growth:+.1f} MiB, limit {args.max_growth_mb})"
    )
    ok = bad == 0 and bodies_end == bodies_start and growth <= args.max_growth_mb
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
