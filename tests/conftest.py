"""Shared fixtures: one Pinocchio model and fresh envs, closed after each test."""

from __future__ import annotations

import os

import gymnasium as gym
import pytest
from hypothesis import settings

import iiwa_env
from iiwa_env.robots import IIWA14, RobotModel

# Under CI the property-based tests draw the same examples every run (a red CI must mean a regression,
# not a new random draw); on a developer's machine they keep exploring new ones.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="session")
def model() -> RobotModel:
    return RobotModel(IIWA14)


@pytest.fixture
def make_env():
    """`make_env(**kwargs)` -> unwrapped IiwaReachEnv; every env made is closed at teardown."""
    envs = []

    def _make(**kwargs) -> iiwa_env.IiwaReachEnv:
        env = gym.make("IiwaReach-v0", **kwargs)
        envs.append(env)
        return env.unwrapped

    yield _make
    for env in envs:
        env.close()
