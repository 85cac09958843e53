"""The robustness study: every law, as the report wrote it and robust, on a model that is wrong.

Each sweep varies one thing the controllers' Pinocchio model does not know (payload, friction, sensor
noise, loop delay, the links' masses, the simulated arm itself: `plant`) or the control rate over seeded
random-goal episodes of IiwaReach-v0; the combined
point draws every mismatch at each reset from a range. The delay sweeps tell the laws the delay they
face (`make_policy(..., loop_delay_s=...)`), as a user who measured the loop would.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines.evaluation.episode import CLIPPING_WARNING_FRACTION, run_episode
from baselines.evaluation.parallel import run_jobs
from baselines.policies.scripted import make_policy

SWEEPS = {
    "payload_mass": ("payload at the flange [kg]", [0.0, 2.0, 5.0, 8.0, 11.0, 14.0]),
    "joint_friction": ("Coulomb friction on every joint [N m]", [0.0, 0.5, 1.0, 2.0, 5.0]),
    "obs_noise_std": ("noise on observed q [rad] and dq [rad/s]", [0.0, 1e-4, 1e-3, 3e-3, 1e-2]),
    "loop_delay_ms": ("loop delay at 1 kHz [ms], known to the laws", [0, 1, 2, 3, 5, 8]),
    "control_freq": ("control rate [Hz]", [100, 200, 500, 1000]),
    "link_mass_scale": ("every link's mass and inertia times", [0.7, 0.8, 0.9, 1.1, 1.2, 1.3]),
    "plant": ("the simulated arm (the laws keep iiwa14's model)", ["iiwa14", "iiwa14_cad"]),
}
QUICK_SWEEPS = {name: (label, values[:: max(len(values) // 3, 1)]) for name, (label, values) in SWEEPS.items()}

COMBINED = "combined"
COMBINED_KWARGS = {
    "payload_mass": (0.0, 14.0),
    "joint_friction": (0.0, 1.0),
    "obs_noise_std": 0.001,
    "action_delay": (0, 3),
}
"""The combined sweep's env: each mismatch drawn at every reset (delay in 1 kHz steps, 0-3 ms)."""
COMBINED_LOOP_DELAY_S = 0.003
"""The delay the laws design for in the combined sweep: the largest they may face."""

VARIANTS = {"off": (False,), "on": (True,), "both": (False, True)}


def point_settings(option: str, value: float) -> tuple[dict, float]:
    """(env keyword arguments, the loop delay the laws design for [s]) of one sweep point."""
    if option == COMBINED:
        return dict(COMBINED_KWARGS), COMBINED_LOOP_DELAY_S
    if option == "loop_delay_ms":
        return {"action_delay": int(value)}, value / 1000.0
    if option == "control_freq":
        return {"control_freq": int(value)}, 0.0
    return {option: value}, 0.0


def sweep_point(
    option: str,
    value: float,
    name: str,
    robust: bool,
    episodes: int,
    first_seed: int,
    agent: Callable[[Any], Any] | None = None,
) -> dict:
    """`episodes` seeded random-goal episodes of policy `name` (robust or not) at one sweep point; `agent`
    (a trained agent's `bind`, named `name`) is scored in its place on the same env and seeds."""
    env_kwargs, loop_delay_s = point_settings(option, value)
    env = gym.make("IiwaReach-v0", goal_sampling="random", **env_kwargs)
    if agent is not None:
        policy, label = agent(env), name
    else:
        policy = make_policy(name, env, robust=robust, loop_delay_s=loop_delay_s)
        label = f"{name}+robust" if robust else name
    results = [run_episode(env, policy, seed=seed, name=label) for seed in range(first_seed, first_seed + episodes)]
    env.close()
    errors_mm = np.array([r.deadline_errors_m for r in results]) * 1e3
    worst = int(np.argmax(errors_mm.max(axis=1)))
    over_speed = [max(r.peak_speed_fraction) > 1.0 for r in results]
    clipping = [r.clipped_fraction > CLIPPING_WARNING_FRACTION for r in results]
    return {
        "option": option,
        "value": value,
        "policy": label,
        "episodes": episodes,
        "success_rate": float(np.mean([r.success for r in results])),
        "clean_success_rate": float(
            np.mean([r.success and not s and not c for r, s, c in zip(results, over_speed, clipping, strict=True)])
        ),
        "median_error_mm": float(np.median(errors_mm.max(axis=1))),
        "max_error_mm": float(errors_mm.max()),
        "worst_seed": results[worst].seed,
        "torque_sq_integral": float(np.mean([r.torque_sq_integral for r in results])),
        "clipped_fraction": float(np.mean([r.clipped_fraction for r in results])),
        "episodes_clipping": int(sum(clipping)),
        "episodes_over_speed": int(sum(over_speed)),
        "peak_speed_fraction": float(np.max([max(r.peak_speed_fraction) for r in results])),
    }


def point_key(option: str, value: float, name: str, robust: bool) -> str:
    """The name of one sweep point's job, e.g. "payload_mass/14.0/impedance+robust" (a journal key)."""
    shown = repr(value) if isinstance(value, str) else repr(float(value))
    return f"{option}/{shown}/{name}{'+robust' if robust else ''}"


def run_sweeps(
    sweeps: dict,
    episodes: int,
    policies: list[str],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    variants: tuple[bool, ...] = (False,),
    first_seed: int = 1000,
    combined_episodes: int = 0,
    done: Mapping[str, dict] | None = None,
    on_result: Callable[[str, dict], None] | None = None,
    agents: Mapping[str, Callable[[Any], Any]] | None = None,
) -> list[dict]:
    """Every sweep point (and the combined one with `combined_episodes` > 0), one job each (Ray tasks
    with `workers` > 1 or a `ray_address`), in order. `done` holds rows of an earlier run by `point_key`,
    which are not run again; `on_result(key, row)` is called as each new point finishes (to save it).
    `agents`: name -> a trained agent's `bind` (picklable), scored at every point after the laws."""
    done = done or {}
    points = [(option, value, episodes) for option, (_, values) in sweeps.items() for value in values]
    if combined_episodes:
        points.append((COMBINED, 0.0, combined_episodes))
    jobs = []
    for option, value, n in points:
        jobs += [(option, value, name, robust, n, first_seed) for name in policies for robust in variants]
        jobs += [(option, value, name, False, n, first_seed, bind) for name, bind in (agents or {}).items()]
    todo = [job for job in jobs if point_key(*job[:4]) not in done]
    progress = lambda finished: tqdm(finished, total=len(todo), desc="robustness", file=sys.stderr)  # noqa: E731
    report = None if on_result is None else lambda index, row: on_result(point_key(*todo[index][:4]), row)
    rows = run_jobs(sweep_point, todo, workers, ray_address, progress, on_result=report)
    fresh = {point_key(*job[:4]): row for job, row in zip(todo, rows, strict=True)}
    return [done[key] if key in done else fresh[key] for key in (point_key(*job[:4]) for job in jobs)]
