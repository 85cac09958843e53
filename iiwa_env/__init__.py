"""iiwa_env: a Gymnasium environment of a torque-controlled KUKA LBR iiwa 14 in PyBullet.

Importing the package registers the environment ids with Gymnasium::

    import gymnasium as gym
    import iiwa_env  # noqa: F401

    env = gym.make("IiwaReach-v0")
"""

from gymnasium.envs.registration import register, registry

from iiwa_env.env import IiwaReachEnv
from iiwa_env.robot import IIWA14, RobotModel, RobotSpec
from iiwa_env.task import ReachTask

__all__ = ["ENV_IDS", "IIWA14", "IiwaReachEnv", "ReachTask", "RobotModel", "RobotSpec"]

ENV_IDS = ("IiwaReach-v0",)
"""Every id this package registers: the report's task with the env's defaults."""

if "IiwaReach-v0" not in registry:
    register(
        id="IiwaReach-v0",
        entry_point="iiwa_env.env:IiwaReachEnv",
        max_episode_steps=10_000,  # 10 s at 1 kHz: the defaults' horizon
    )
