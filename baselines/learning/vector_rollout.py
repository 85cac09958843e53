"""DAgger's episodes on N arms at once: one vector env step and one batched actor call per step for every arm.

`rollouts_rows(vec_env, arms, act_rows, beta, rng, seeds)` resets arm i with seeds[i] (the vector env seeds each
arm's own stream, so arm i plays the single env's episode of that seed to the bit) and gives each arm what
`dagger.rollout` gives one episode: what the learner saw at each step, the expert's action there, and the last
info. Each arm keeps its own expert and feature (both may hold the episode's state); the learner's actions for
every arm come from one call on the rows. With beta = 1 (no learner) or beta = 0 an arm's data equal the single
env's to the bit; in between, the mixture draws one number per running arm per step, in arm order, so the draws
differ from those of the same episodes played one at a time.

The vector env must autoreset on the next step (its default): an arm that has ended waits, with zero actions,
for the others, and the rows of the step that resets it are not recorded.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode


@dataclass
class ArmRollout:
    """One arm's expert (`reset(obs, info)`, called on the arm's observation) and the learner's feature for
    that arm (None: the learner sees the observation)."""

    expert: Any
    feature: Any = None

    def seen(self, obs: np.ndarray) -> np.ndarray:
        """What the learner sees of this arm's observation (a stateful feature takes it once per step)."""
        return obs if self.feature is None else self.feature(obs)


@dataclass
class VectorRollouts:
    """A vector env and one `ArmRollout` per arm: where DAgger plays a round's episodes N at a time."""

    vec_env: Any
    arms: list[ArmRollout]


def arm_info(info: dict, arm: int, n_arms: int) -> dict:
    """Arm `arm`'s entries of a vector env's info (the arrays with one row per arm)."""
    return {
        key: value[arm]
        for key, value in info.items()
        if not key.startswith("_") and isinstance(value, np.ndarray) and len(value) == n_arms
    }


def rollouts_rows(
    vec_env: Any,
    arms: Sequence[ArmRollout],
    act_rows: Callable[[np.ndarray], np.ndarray] | None,
    beta: float,
    rng: np.random.Generator,
    seeds: Sequence[int],
) -> list[tuple[np.ndarray, np.ndarray, dict]]:
    """One episode per arm (see the module docstring); `act_rows` maps the rows of what the learner sees to its
    actions (None: the expert drives every step, as in round 0). Returns (seen, labels, last info) per arm."""
    base = vec_env.unwrapped
    n_arms = base.num_envs
    if len(arms) != n_arms or len(seeds) != n_arms:
        raise ValueError(f"arms and seeds must have one entry per arm ({n_arms}), got {len(arms)} and {len(seeds)}")
    if base.autoreset_mode != AutoresetMode.NEXT_STEP:
        raise ValueError(f"the vector env must autoreset on the next step, got autoreset_mode={base.autoreset_mode}")
    obs, info = vec_env.reset(seed=list(seeds))
    for i, arm in enumerate(arms):
        if arm.feature is not None:
            arm.feature.reset()
        arm.expert.reset(obs[i], arm_info(info, i, n_arms))
    seen: list[list[np.ndarray]] = [[] for _ in arms]
    labels: list[list[np.ndarray]] = [[] for _ in arms]
    last_info: list[dict] = [{} for _ in arms]
    running = np.ones(n_arms, dtype=bool)
    action = np.zeros(vec_env.action_space.shape)  # float64, as the single env is given the expert's action
    while running.any():
        rows = np.flatnonzero(running)
        _label_rows(arms, obs, rows, seen, labels)
        learner = None if act_rows is None else act_rows(np.stack([seen[i][-1] for i in rows]))
        action[:] = 0.0
        for k, i in enumerate(rows.tolist()):
            expert_drives = learner is None or rng.random() < beta
            action[i] = labels[i][-1] if expert_drives else learner[k]
            if arms[i].feature is not None:
                arms[i].feature.applied(action[i])
        obs, _, terminated, truncated, info = vec_env.step(action)
        for i in np.flatnonzero(running & (terminated | truncated)).tolist():
            running[i] = False
            last_info[i] = arm_info(info, i, n_arms)
    return [
        (np.asarray(s, dtype=np.float32), np.asarray(a, dtype=np.float32), last)
        for s, a, last in zip(seen, labels, last_info, strict=True)
    ]


def _label_rows(
    arms: Sequence[ArmRollout], obs: np.ndarray, rows: np.ndarray, seen: list[list], labels: list[list]
) -> None:
    """Each running arm's view and its expert's label; the view first, since a stateful feature updates the
    estimate the robust expert shares with it."""
    for i in rows.tolist():
        seen[i].append(arms[i].seen(obs[i]))
        labels[i].append(arms[i].expert(obs[i]))
