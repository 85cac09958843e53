"""DAgger's episodes, played as rows: one step of every running arm and one actor call for all of them per step.

`rollouts_rows(arms_env, arms, act_rows, beta, rng, seeds)` resets arm i with seeds[i] and gives each arm one
episode: what the learner saw at each step, the expert's action there, and the last info. `arms_env` is a
single env as one arm (`OneArm`) or N arms of the native vector env (`VectorArms`, which seeds each
arm's own stream, so arm i plays the single env's episode of that seed to the bit). Each arm keeps its own
expert and feature (both may hold the episode's state); the learner's actions for every arm come from one call
on the rows where it drives. Each step draws one number per running arm, in arm order, when the learner may drive
(the expert's action with probability `beta`): on one arm, the draws of a plain episode loop.

On the vector env an arm that has ended waits, with zero actions, for the others (it must autoreset on the next
step, its default), and the rows of the step that resets it are not recorded.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from gymnasium.vector import AutoresetMode


class ArmsEnv(Protocol):
    """Arms stepped together: observations as rows (num_envs, obs_dim), each arm's info its own dict."""

    num_envs: int
    action_shape: tuple[int, ...]
    """One arm's action shape."""

    def reset_arms(self, seeds: Sequence[int]) -> tuple[np.ndarray, list[dict]]: ...

    def step_arms(self, actions: np.ndarray) -> tuple[np.ndarray, list[bool]]:
        """Observation rows after the step, and which arms' episodes ended (terminated or truncated)."""
        ...

    def last_info(self, arm: int) -> dict: ...

    def close(self) -> None: ...


class OneArm:
    """A single env (wrapped or not) as a one-arm `ArmsEnv`; its info is passed on as it is (a scene included)."""

    num_envs = 1

    def __init__(self, env: Any) -> None:
        self.env = env
        self.action_shape = env.action_space.shape
        self._info: dict = {}

    def reset_arms(self, seeds: Sequence[int]) -> tuple[np.ndarray, list[dict]]:
        (seed,) = seeds
        obs, self._info = self.env.reset(seed=seed)
        return obs[None], [self._info]

    def step_arms(self, actions: np.ndarray) -> tuple[np.ndarray, list[bool]]:
        obs, _, terminated, truncated, self._info = self.env.step(actions[0])
        return obs[None], [terminated or truncated]

    def last_info(self, arm: int) -> dict:
        return self._info

    def close(self) -> None:
        """Nothing: the env is its owner's to close."""


class VectorArms:
    """N arms of a vector env as an `ArmsEnv`: arm i's info is the i-th row of each per-arm entry (`arm_info`)."""

    def __init__(self, vec_env: Any) -> None:
        base = vec_env.unwrapped
        if base.autoreset_mode != AutoresetMode.NEXT_STEP:
            raise ValueError(
                f"the vector env must autoreset on the next step, got autoreset_mode={base.autoreset_mode}"
            )
        self.vec_env = vec_env
        self.num_envs = base.num_envs
        self.action_shape = vec_env.single_action_space.shape
        self._info: dict = {}

    def reset_arms(self, seeds: Sequence[int]) -> tuple[np.ndarray, list[dict]]:
        obs, self._info = self.vec_env.reset(seed=list(seeds))
        return obs, [self.last_info(i) for i in range(self.num_envs)]

    def step_arms(self, actions: np.ndarray) -> tuple[np.ndarray, list[bool]]:
        obs, _, terminated, truncated, self._info = self.vec_env.step(actions)
        return obs, (terminated | truncated).tolist()

    def last_info(self, arm: int) -> dict:
        return arm_info(self._info, arm, self.num_envs)

    def close(self) -> None:
        self.vec_env.close()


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
    """Arms stepped together and one `ArmRollout` per arm: where DAgger plays a round's episodes."""

    arms_env: ArmsEnv
    arms: list[ArmRollout]


def arm_info(info: dict, arm: int, n_arms: int) -> dict:
    """Arm `arm`'s entries of a vector env's info (the arrays with one row per arm)."""
    return {
        key: value[arm]
        for key, value in info.items()
        if not key.startswith("_") and isinstance(value, np.ndarray) and len(value) == n_arms
    }


def rollouts_rows(
    arms_env: ArmsEnv,
    arms: Sequence[ArmRollout],
    act_rows: Callable[[np.ndarray], np.ndarray] | None,
    beta: float,
    rng: np.random.Generator,
    seeds: Sequence[int],
) -> list[tuple[np.ndarray, np.ndarray, dict]]:
    """One episode per arm (see the module docstring); `act_rows` maps the rows of what the learner sees to its
    actions (None: the expert drives every step, as in round 0). Returns (seen, labels, last info) per arm."""
    n_arms = arms_env.num_envs
    if len(arms) != n_arms or len(seeds) != n_arms:
        raise ValueError(f"arms and seeds must have one entry per arm ({n_arms}), got {len(arms)} and {len(seeds)}")
    obs, infos = arms_env.reset_arms(seeds)
    for i, arm in enumerate(arms):
        if arm.feature is not None:
            arm.feature.reset()
        arm.expert.reset(obs[i], infos[i])
    seen: list[list[np.ndarray]] = [[] for _ in arms]
    labels: list[list[np.ndarray]] = [[] for _ in arms]
    last_info: list[dict] = [{} for _ in arms]
    running = list(range(n_arms))
    action = np.zeros((n_arms, *arms_env.action_shape))  # float64, as the expert's action
    while running:
        _label_rows(arms, obs, running, seen, labels)
        driven = [] if act_rows is None else [i for i in running if not rng.random() < beta]
        action[:] = 0.0
        for i in running:
            action[i] = labels[i][-1]
        if driven:  # the learner's actions only where it drives: one actor call for those rows
            action[driven] = act_rows(np.array([seen[i][-1] for i in driven]))
        for i in running:
            if arms[i].feature is not None:
                arms[i].feature.applied(action[i])
        obs, done = arms_env.step_arms(action)
        for i in [i for i in running if done[i]]:
            running.remove(i)
            last_info[i] = arms_env.last_info(i)
    return [
        (np.asarray(s, dtype=np.float32), np.asarray(a, dtype=np.float32), last)
        for s, a, last in zip(seen, labels, last_info, strict=True)
    ]


def _label_rows(
    arms: Sequence[ArmRollout], obs: np.ndarray, rows: list[int], seen: list[list], labels: list[list]
) -> None:
    """Each running arm's view and its expert's label; the view first, since a stateful feature updates the
    estimate the robust expert shares with it."""
    for i in rows:
        seen[i].append(arms[i].seen(obs[i]))
        labels[i].append(arms[i].expert(obs[i]))
