"""What an arm is: its spec (URDF, frames, datasheet limits), its Pinocchio model and reach sphere,
and the catalogue of arms by name.

`RobotSpec` (`spec`) is data; `RobotModel` (`model`) is Pinocchio on the spec's URDF, the one model of
kinematics and dynamics; `ROBOTS` (`catalogue`) names the arms; `arms` adapts example-robot-data's and
`urdf` resolves `package://` mesh paths.
"""

from iiwa_env.robots.catalogue import ROBOTS, ROBOTS_DIR, RobotCatalogue, iiwa14_cad, resolve_robot
from iiwa_env.robots.model import (
    KinematicState,
    ReachSphere,
    RobotModel,
    workspace_configurations,
    worst_loop_gain,
)
from iiwa_env.robots.spec import GOAL_TYPES, IIWA14, REPORT_GOALS_M, REPORT_NULL_POSTURE, RobotSpec

__all__ = [
    "GOAL_TYPES",
    "IIWA14",
    "REPORT_GOALS_M",
    "REPORT_NULL_POSTURE",
    "ROBOTS",
    "ROBOTS_DIR",
    "KinematicState",
    "ReachSphere",
    "RobotCatalogue",
    "RobotModel",
    "RobotSpec",
    "iiwa14_cad",
    "resolve_robot",
    "workspace_configurations",
    "worst_loop_gain",
]
