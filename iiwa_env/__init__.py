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

__all__ = ["ENV_IDS", "IIWA14", "RL_KWARGS", "IiwaReachEnv", "ReachTask", "RobotModel", "RobotSpec"]

RL_KWARGS = {
    "control_freq": 100,
    "gravity_compensation": True,
    # per joint, roughly by inertia: the wrist (0.001-0.01 kg m^2) gets 0.2-2 N m, the shoulder 32 N m;
    # joint 7 never moves the end-effector point, so it gets almost nothing.
    "action_scale": [0.1, 0.1, 0.1, 0.1, 0.02, 0.02, 0.005],
    "init_qpos_noise": 0.02,
    "effort_weight": 0.01,
}
"""IiwaReachRL-v0: the report's goals and deadlines, configured for learning with torque actions.

100 Hz control (1000 decisions per episode instead of 10000), the report's background gravity
compensation (a zero action holds the arm still), actions of +-1 mapped to per-joint fractions of
the torque limits (32 N m at the shoulder down to 0.8 N m on joint 6, so that exploration noise does
not spin the 0.001-0.01 kg m^2 wrist at its speed clamp), a little start noise so agents do not
learn one open-loop trajectory, and a small effort term in the dense reward. Agents trained here
are scored on IiwaReach-v0 itself through `baselines.evaluate.SB3Policy` (see its docstring).
"""

ENV_IDS = ("IiwaReach-v0", "IiwaReachRL-v0")
"""Every id this package registers: the report's task with the env's defaults, and its RL setup."""

if "IiwaReach-v0" not in registry:
    register(
        id="IiwaReach-v0",
        entry_point="iiwa_env.env:IiwaReachEnv",
        max_episode_steps=10_000,  # 10 s at 1 kHz: the defaults' horizon
    )
if "IiwaReachRL-v0" not in registry:
    register(
        id="IiwaReachRL-v0",
        entry_point="iiwa_env.env:IiwaReachEnv",
        max_episode_steps=1_000,  # 10 s at 100 Hz
        kwargs=RL_KWARGS,
    )
