"""Each law's compute per step against the 1 kHz env step, one arm at a time and batched over N arms.

For each law and goal type, on random goals: the single env's step and its policy call, timed in turn at every
step, and the vector env's step and its batched policy call over N arms, divided by N; the ratios are each
per-arm compute over the single env's step. The two set-ups alternate episode by episode, so both see the
same machine."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import POLICIES, make_policy
from baselines.benchmarks.timing import policy_and_step_seconds
from baselines.evaluation.tables import markdown_table

GOAL_TYPE_IDS = {"position": "IiwaReach-v0", "pose": "IiwaPoseReach-v0"}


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
                policy_s, step_s = policy_and_step_seconds(env, single, seed=1000 + episode, steps=steps)
                times["single"] += policy_s
                times["env"] += step_s
                seeds = list(range(2000 + episode * n_arms, 2000 + (episode + 1) * n_arms))
                policy_s, step_s = policy_and_step_seconds(vec_env, batched, seed=seeds, steps=steps)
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
