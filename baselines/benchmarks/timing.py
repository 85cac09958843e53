"""Timing helpers of the benchmarks: medians of rates measured in alternation, and the machine and versions."""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import iiwa_env  # noqa: F401  (registers the env ids)


def policy_and_step_seconds(env, policy, *, seed: list[int] | int, steps: int) -> tuple[list[float], list[float]]:
    """(policy call [s], env step [s]) per arm at each of `steps` steps, timed in turn, from a reset with `seed`
    (one per arm on a vector env, which resets its own arms); a single env whose episode ends is reset with the
    next seed."""
    n_arms = getattr(env, "num_envs", 1)
    obs, info = env.reset(seed=seed)
    policy.reset(obs, info)
    policy_s, step_s = [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        action = policy(obs)
        t1 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        policy_s.append((t1 - t0) / n_arms)
        step_s.append((time.perf_counter() - t1) / n_arms)
        if n_arms == 1 and (terminated or truncated):
            seed += 1
            obs, info = env.reset(seed=seed)
            policy.reset(obs, info)
    return policy_s, step_s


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
