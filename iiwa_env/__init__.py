"""iiwa_env: Gymnasium environments of torque-controlled arms in PyBullet, the KUKA LBR iiwa 14 first.

Importing the package registers the environment ids with Gymnasium::

    import gymnasium as gym
    import iiwa_env  # noqa: F401

    env = gym.make("IiwaReach-v0")
    env = gym.make("ArmReach-v0", robot="panda")  # the arms of iiwa_env.robots.ROBOTS
"""

from types import MappingProxyType

from gymnasium.envs.registration import register, registry

from iiwa_env.actuation import Actuation
from iiwa_env.env import IiwaReachEnv
from iiwa_env.limits import StateLimits
from iiwa_env.observation import ObsLayout, ObsParts
from iiwa_env.parts import EnvParts, make_parts
from iiwa_env.reward import RewardConfig
from iiwa_env.robots import IIWA14, ROBOTS, RobotModel, RobotSpec
from iiwa_env.task import ReachTask

__all__ = [
    "ENV_IDS",
    "IIWA14",
    "POSE_KWARGS",
    "RL_KWARGS",
    "ROBOTS",
    "Actuation",
    "EnvParts",
    "IiwaReachEnv",
    "ObsLayout",
    "ObsParts",
    "ReachTask",
    "RewardConfig",
    "RobotModel",
    "RobotSpec",
    "StateLimits",
    "make_parts",
]

RL_KWARGS = MappingProxyType(
    {
        "control_freq": 100,
        "gravity_compensation": True,
        # Per joint [N m s/rad]: with g(q) compensated, a held torque tau settles to a joint speed of
        # about tau / D within 2-80 ms, so the agent's torques act like speed commands, as in KUKA's FRI
        # torque mode (commanded torque on top of joint damping). dt * max eig(M^-1 D) = 0.79 over the
        # workspace at 1 kHz, so the explicit damping term is stable without oscillation.
        "background_damping": (24.0, 40.0, 8.0, 24.0, 2.0, 0.7, 0.17),
        # Per joint, roughly by inertia: an action of 1 settles at 0.5-0.8 of each joint's speed limit
        # (32 N m at the shoulder down to 0.2 N m on joint 7, which never moves the end-effector point).
        "action_scale": (0.1, 0.1, 0.05, 0.1, 0.02, 0.02, 0.005),
        "init_qpos_noise": 0.02,
        "effort_weight": 0.01,
        # -(1 - exp(-d / 1 cm)) per step: a steep term within a few cm of the goal, where -d is flat.
        "precision_weight": 1.0,
        "precision_scale_m": 0.01,
        # e / (|e| + 1 cm) appended to the observation: after normalisation, the goal error itself is
        # about 0.03 at 1 cm, too flat for a network to hold a goal to millimetres.
        "obs_error_scale_m": 0.01,
        # -5 per step per unit of speed above 0.8 of a joint's limit: without it, TQC agents peaked at
        # 1.00-1.14 of the limits (a safety stop on the real arm); with it, at 0.76-0.88, as precise.
        "speed_weight": 5.0,
        "speed_threshold": 0.8,
    }
)
"""IiwaReachRL-v0: the report's goals and deadlines, configured for learning with torque actions.

100 Hz control (1000 decisions per episode instead of 10000), the report's background gravity
compensation plus a background joint damping (a zero action holds the arm still, and a held
torque gives a steady joint speed instead of an acceleration), actions of +-1 mapped to per-joint
fractions of the torque limits, a little start noise so agents do not learn one open-loop
trajectory, a dense reward with a precision term for the last centimetre and a speed term above
0.8 of the joints' speed limits, and the goal error saturated at 1 cm as three more observations.
The actions are still joint torques: a linear law a = J^T K e / torque_per_action reaches both
report goals to 0.03 mm here. Agents trained here are scored on IiwaReach-v0 itself through
`baselines.learning.agents.AgentPolicy.bind`, which adds the same g(q) and damping at every 1 kHz step.
"""

POSE_KWARGS = MappingProxyType({"goal_type": "pose"})
"""IiwaPoseReach-v0: the report's task with 6-D pose goals (position and orientation at each deadline)."""

ENV_IDS = ("IiwaReach-v0", "IiwaReachRL-v0", "ArmReach-v0", "IiwaPoseReach-v0")
"""Every id this package registers: the report's task with the env's defaults, its RL setup, the same
task on any arm (`gym.make("ArmReach-v0", robot="panda")`: a name of `iiwa_env.robots.ROBOTS` or a
`RobotSpec`; the iiwa 14 by default, where it is IiwaReach-v0), and the report's task with pose goals
(`goal_type="pose"`, a keyword of every id). On each arm the episode starts at its `RobotSpec.q_start`
and the fixed goals are its `default_goals_m` (`default_pose_goals` for poses)."""

_REGISTRATIONS = (
    ("IiwaReach-v0", {}),
    ("IiwaReachRL-v0", RL_KWARGS),
    ("ArmReach-v0", {"robot": "iiwa14"}),
    ("IiwaPoseReach-v0", POSE_KWARGS),
)
for _env_id, _kwargs in _REGISTRATIONS:
    if _env_id not in registry:
        # No max_episode_steps: the env truncates itself at its last deadline, whatever the deadlines
        # and control_freq (a TimeLimit of the defaults' horizon would cut longer tasks short).
        # A plain dict: gymnasium deep-copies the kwargs at every make, which a mappingproxy refuses.
        register(
            id=_env_id,
            entry_point="iiwa_env.env:IiwaReachEnv",
            vector_entry_point="iiwa_env.vector_env:IiwaReachVectorEnv",
            kwargs=dict(_kwargs),
        )
