"""DAgger's rollouts, one arm at a time against N arms on the vector env: wall time per episode of a round, for
the expert driving (round 0) and the learner driving (the mixture's other end), measured in alternation."""

from __future__ import annotations

import statistics
import time

import gymnasium as gym
import numpy as np

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines.evaluation.tables import markdown_table
from baselines.learning.dagger import DaggerConfig, make_learner, make_vector_rollouts, round_episodes

ENV_ID = "IiwaReachRL-v0"
ENV_KWARGS = {"goal_sampling": "random"}
"""The env of the shipped goal-impedance clone (100 Hz, 300 decisions an episode)."""
EXPERT = "goal_impedance"


def _round_seconds(learner, vector, *, driven: bool, seeds: list[int]) -> float:
    """Wall seconds per episode of one round's episodes on `seeds`."""
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    round_episodes(vector, learner, driven=driven, beta=0.0, rng=rng, seeds=seeds)
    return (time.perf_counter() - start) / len(seeds)


def dagger_rollout_figures(episodes: int, repeats: int, arm_counts: tuple[int, ...] = (1, 4, 8)) -> dict:
    """Median seconds per episode for each arm count and driver; every repeat plays each count in turn on the
    same seeds (`episodes`, a multiple of every count). The caller sets torch's threads (scripts/benchmark.py: 1,
    as scripts/clone.py by default)."""
    if any(episodes % n for n in arm_counts):
        raise ValueError(f"episodes must be a multiple of every arm count {arm_counts}, got {episodes}")
    env = gym.make(ENV_ID, **ENV_KWARGS)
    learner = make_learner(ENV_ID, ENV_KWARGS, DaggerConfig(expert=EXPERT))
    vectors = {
        n: make_vector_rollouts(
            env,
            env_id=ENV_ID,
            env_kwargs=ENV_KWARGS,
            config=DaggerConfig(expert=EXPERT, episodes_per_round=episodes, num_envs=n),
        )
        for n in arm_counts
    }
    seeds = list(range(episodes))
    samples: dict[str, list[float]] = {}
    for _ in range(repeats):
        for driven in (False, True):
            for n, vector in vectors.items():
                key = f"{'learner' if driven else 'expert'}@{n}"
                samples.setdefault(key, []).append(_round_seconds(learner, vector, driven=driven, seeds=seeds))
    for vector in vectors.values():
        vector.arms_env.close()
    env.close()
    medians = {key: statistics.median(values) for key, values in samples.items()}
    return {"episodes": episodes, "repeats": repeats, "arm_counts": list(arm_counts), "s_per_episode": medians}


def dagger_rollout_markdown(figures: dict) -> list[str]:
    """One row per driver: seconds per episode at each arm count, and the speed-up over one arm."""
    counts, medians = figures["arm_counts"], figures["s_per_episode"]
    headers = ["DAgger rollouts, driver", *(f"{n} arm{'s' if n > 1 else ''}: ms / episode" for n in counts)]
    headers += [f"speed-up at {n} arms" for n in counts[1:]]
    rows = []
    for driver in ("expert", "learner"):
        one = medians[f"{driver}@{counts[0]}"]
        cells = [f"{1e3 * medians[f'{driver}@{n}']:.1f}" for n in counts]
        cells += [f"{one / medians[f'{driver}@{n}']:.2f}x" for n in counts[1:]]
        rows.append([driver, *cells])
    return markdown_table(headers, rows)
