"""Envs whose observations carry a feature of `baselines.policies.features` (needs the `rl` extra).

What a learner's model and normaliser are built on, so that their input sizes are the extended ones:
`FeatureObservation` for one Gymnasium env (DAgger's learner), `FeatureVecEnv` for an SB3 VecEnv of any
kind, the batched vector env included (`scripts/train.py --obs-feature`). The agent's config.json names the
feature, and `load_agent(...).bind(env)` appends it again on the scoring env.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper


def extended_space(space: gym.spaces.Box, feature: Any) -> gym.spaces.Box:
    """The Box of the observation extended by `feature`, from the env's own Box."""
    low, high = feature.bounds(space.low, space.high)
    return gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


class FeatureObservation(gym.ObservationWrapper):
    """One env whose observations are `feature(obs)`."""

    def __init__(self, env: gym.Env, feature: Any) -> None:
        super().__init__(env)
        self.observation_space = extended_space(env.observation_space, feature)
        self.feature = feature

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        self.feature.reset()
        return super().reset(**kwargs)

    def step(self, action: Any) -> tuple:
        self.feature.applied(action)  # a stateful feature tracks the actions taken
        return super().step(action)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.feature(observation)


class FeatureVecEnv(VecEnvWrapper):
    """A VecEnv whose observations are `feature(obs)` row by row, the terminal observations SB3 keeps in
    `info["terminal_observation"]` included (PPO and SAC bootstrap from them at a truncation)."""

    def __init__(self, venv: VecEnv, feature: Any) -> None:
        if feature.episodic:
            raise ValueError(
                f"obs_feature {feature.name!r} tracks each episode, which a VecEnv of many arms does not give it "
                "one arm at a time; train with it on one env (scripts/clone.py)"
            )
        super().__init__(venv, observation_space=extended_space(venv.observation_space, feature))
        self.feature = feature

    def _extend(self, obs: np.ndarray) -> np.ndarray:
        return np.stack([self.feature(row) for row in obs])

    def reset(self) -> np.ndarray:
        return self._extend(self.venv.reset())

    def step_wait(self) -> tuple:
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self.feature(info["terminal_observation"])
        return self._extend(obs), rewards, dones, infos
