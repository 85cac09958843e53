"""Each law's compute per step against the 1 kHz env step, one arm at a time and batched over N arms.

For each law and goal type, on random goals: the single env's step and its policy call, timed in turn at every
step, and the vector env's step and its batched policy call over N arms, divided by N; the ratios are each
per-arm compute over the single env's step. The two set-ups alternate episode by episode, so both see the
same machine."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import POLICIES, make_policy
from baselines.evaluation.tables import markdown_table

GOAL_TYPE_IDS = {"position": "IiwaReach-v0", "pose": "IiwaPoseReach-v0"}


def _episode_costs(env, policy, seeds: list[int] | int, steps: int, n_arms: int) -> tuple[list[float], list[float]]:
    """(policy call [s] per arm, env step [s] per arm) over `steps` steps from a reset with `seeds`."""
    obs, info = env.reset(seed=seeds)
    policy.reset(obs, info)
    policy_s, step_s = [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        action = policy(obs)
        t1 = time.perf_counter()
        obs = env.step(action)[0]
        policy_s.append((t1 - t0) / n_arms)
        step_s.append((time.perf_counter() - t1) / n_arms)
    return policy_s, step_s


def law_figures(*, n_arms: int, episodes: int, steps: int) -> dict[str, dict[str, dict[str, float]]]:
    """goal type -> law -> median per-arm costs [us] single and batched, and their ratios to the env step."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for goal_type, env_id in GOAL_TYPE_IDS.items():
        env = gym.make(env_id, goal_sampling="random")
        vec_env = gym.make_vec(env_id, num_envs=n_arms, vectorization_mode="vector_entry_point", goal_sampling="random")
        out[goal_type] = {}
        for name in POLICIES:
            single, batched = make_policy(name, env), make_policy(name, vec_env)
            times: dict[str, list[float]] = {"single": [], "env": [], "batched": [], "vector_env": []}
            for episode in range(episodes):
                policy_s, step_s = _episode_costs(env, single, 1000 + episode, steps, 1)
                times["single"] += policy_s
                times["env"] += step_s
                seeds = list(range(2000 + episode * n_arms, 2000 + (episode + 1) * n_arms))
                policy_s, step_s = _episode_costs(vec_env, batched, seeds, steps, n_arms)
                times["batched"] += policy_s
                times["vector_env"] += step_s
            med = {key: 1e6 * float(np.median(values)) for key, values in times.items()}
            med["single_ratio"] = med["single"] / med["env"]
            med["batched_ratio"] = med["batched"] / med["env"]
            out[goal_type][name] = med
        env.close()
        vec_env.close()
    return out


def law_markdown(figures: dict, *, n_arms: int) -> list[str]:
    """One table: per goal type and law, the single and batched per-arm costs and their ratios."""
    rows = [
        [
            goal_type,
            name,
            f"{f['env']:.1f}",
            f"{f['single']:.1f}",
            f"{f['single_ratio']:.2f}",
            f"{f['vector_env']:.1f}",
            f"{f['batched']:.1f}",
            f"{f['batched_ratio']:.2f}",
        ]
        for goal_type, laws in figures.items()
        for name, f in laws.items()
    ]
    header = [
        "goals",
        "law",
        "env step us",
        "law us",
        "law / env step",
        f"vector env step us per arm ({n_arms})",
        f"batched law us per arm ({n_arms})",
        "batched law / env step",
    ]
    return markdown_table(header, rows)
