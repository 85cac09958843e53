"""What DAgger asks of an expert, checked the same way for each: its action is a function of the
observation alone (a fresh expert that never saw the episode answers each observation identically)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def assert_observation_alone_decides(env: gym.Env, driver, fresh, obs, *, steps: int) -> None:
    """Run `driver` from `obs` to the episode's end, asking `fresh` the same observations on the way."""
    actions, done = [], False
    while not done:
        action = driver(obs)
        np.testing.assert_array_equal(fresh(obs), action)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    assert len(actions) == steps and np.abs(actions).max() > 0.1
