"""Arms of example-robot-data (the `arms` extra) as `RobotSpec`s: Franka Panda, UR5, UR10, xArm 7.

The URDFs are read from the installed package (nothing of it is copied into this repository); their
`package://` mesh URIs are resolved and the few edits both engines need are applied in a cached copy
(`iiwa_env.robots.urdf`). The limits are the vendors' datasheet figures, each with its source; the
URDFs' own limits are kept only where they equal them.

Start postures and default goals are the project's choice: a start away from singularities (the
vendors' "ready" or "home" postures) and two goals inside the workspace, reachable within the limits,
which tests/test_arms.py checks for every arm.
"""

from __future__ import annotations

import importlib.metadata
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iiwa_env.robots.spec import RobotSpec, radians
from iiwa_env.robots.urdf import UrdfEdits, resolved_urdf

EXTRA_HINT = 'pip install -e ".[arms]"'
"""How to install example-robot-data (about 130 MB) with this project."""

PI = math.pi


def example_robot_data_share() -> Path:
    """The folder that example-robot-data's `package://example-robot-data/...` URIs are relative to.

    Raises ModuleNotFoundError naming the `arms` extra when the package is not installed."""
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ModuleNotFoundError(
            f"the arms of example-robot-data need its package: {EXTRA_HINT} (or pip install example-robot-data)"
        ) from None
    share = Path(str(distribution.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise ModuleNotFoundError(f"example-robot-data is installed but {share}/example-robot-data/robots is missing")
    return share


@dataclass(frozen=True)
class _Arm:
    """What this module knows of one example-robot-data arm besides its URDF's own content."""

    name: str
    urdf: str  # under example-robot-data/robots
    ee_frame: str
    torque_limits: list[float]
    velocity_limits: np.ndarray
    position_limits: np.ndarray
    q_start: list[float]
    default_goals_m: tuple[tuple[float, float, float], ...]
    default_goal_quats: tuple[tuple[float, float, float, float], ...]  # the rule: RobotSpec's docstring
    rated_payload_kg: float
    max_reach_m: float
    edits: UrdfEdits = field(default_factory=UrdfEdits)


_UR_RANGE = radians([360.0, 360.0, 180.0, 360.0, 360.0, 360.0])
# UR CB3 technical specifications: every joint +-360 deg; the elbow is kept at ur_description's +-180 deg,
# the range in which the forearm cannot pass through the upper arm.
_UR_HOME = [0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0]  # elbow at 90 deg, tool pointing down


def _ur_cb3(
    model: str,
    *,
    torque_limits: list[float],
    velocity_limits: np.ndarray,
    default_goals_m: tuple[tuple[float, float, float], ...],
    default_goal_quats: tuple[tuple[float, float, float, float], ...],
    rated_payload_kg: float,
    max_reach_m: float,
) -> _Arm:
    """A UR CB3 arm of ur_description (`model` "ur5" or "ur10"): tool0 as the end effector, `_UR_RANGE` and
    `_UR_HOME`."""
    return _Arm(
        name=f"Universal Robots {model.upper()} (CB3)",
        urdf=f"ur_description/urdf/{model}_robot.urdf",
        ee_frame="tool0",
        torque_limits=torque_limits,
        velocity_limits=velocity_limits,
        position_limits=np.stack([-_UR_RANGE, _UR_RANGE]),
        q_start=_UR_HOME,
        default_goals_m=default_goals_m,
        default_goal_quats=default_goal_quats,
        rated_payload_kg=rated_payload_kg,
        max_reach_m=max_reach_m,
    )


ARMS: dict[str, _Arm] = {
    "panda": _Arm(
        name="Franka Emika Panda",
        urdf="panda_description/urdf/panda.urdf",
        ee_frame="panda_hand_tcp",
        # Franka Control Interface docs, "Robot and interface specifications" (joint space limits).
        torque_limits=[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
        velocity_limits=np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
        position_limits=np.array(
            [
                [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
                [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
            ]
        ),
        q_start=[0.0, -PI / 4, 0.0, -3 * PI / 4, 0.0, PI / 2, PI / 4],  # Franka's "ready" posture
        default_goals_m=((0.55, 0.15, 0.45), (0.3, 0.4, 0.6)),
        default_goal_quats=((-0.9855, -0.1191, -0.1183, 0.0245), (-0.8996, -0.3697, -0.2248, 0.0598)),
        rated_payload_kg=3.0,  # Franka Emika Panda datasheet
        max_reach_m=0.948,  # measured: largest distance from the reach centre, tests/test_arms.py
        # The gripper's fingers locked: the arm is the 7 joints; the fingers' mass stays on the hand.
        edits=UrdfEdits(fixed_joints=("panda_finger_joint1", "panda_finger_joint2")),
    ),
    "ur5": _ur_cb3(
        "ur5",
        # UR support article "Max. joint torques" (CB3): base, shoulder, elbow 150 N m, wrists 28 N m.
        torque_limits=[150.0, 150.0, 150.0, 28.0, 28.0, 28.0],
        velocity_limits=radians([180.0] * 6),  # UR5 technical specifications: all joints 180 deg/s
        default_goals_m=((0.45, 0.25, 0.35), (0.2, 0.5, 0.55)),
        default_goal_quats=((0.796, -0.5983, -0.072, 0.0578), (-0.942, 0.2828, 0.031, 0.1781)),
        rated_payload_kg=5.0,  # UR5 technical specifications
        max_reach_m=0.950,  # measured: largest distance from the reach centre, tests/test_arms.py
    ),
    "ur10": _ur_cb3(
        "ur10",
        # UR support article "Max. joint torques" (CB3): base, shoulder 330 N m, elbow 150, wrists 54.
        torque_limits=[330.0, 330.0, 150.0, 54.0, 54.0, 54.0],
        # UR10 technical specifications: base and shoulder 120 deg/s, the other joints 180 deg/s.
        velocity_limits=radians([120.0, 120.0, 180.0, 180.0, 180.0, 180.0]),
        default_goals_m=((0.75, 0.3, 0.5), (0.35, 0.8, 0.8)),
        default_goal_quats=((0.7619, -0.6419, -0.0653, 0.0567), (-0.9368, 0.2844, 0.0031, 0.2036)),
        rated_payload_kg=10.0,  # UR10 technical specifications
        max_reach_m=1.345,  # measured: largest distance from the reach centre, tests/test_arms.py
    ),
    "xarm7": _Arm(
        name="UFACTORY xArm 7",
        urdf="xarm_description/urdf/xarm7.urdf",
        ee_frame="link_eef",
        # UFACTORY publishes no joint torques; these are its own xarm_ros description's (as in this URDF).
        torque_limits=[50.0, 50.0, 30.0, 30.0, 30.0, 20.0, 20.0],
        velocity_limits=radians([180.0] * 7),  # xArm 7 user manual: max joint speed 180 deg/s
        # xArm 7 user manual, joint ranges: J1, J3, J5, J7 +-360; J2 -118..120; J4 -11..225; J6 -97..180 deg,
        # as the URDF (and PyBullet) holds them, rounded to 0.5 mrad inside the manual's -118, -11, -97 deg.
        position_limits=np.stack(
            [
                [-2 * PI, -2.059, -2 * PI, -0.19198, -2 * PI, -1.69297, -2 * PI],
                [2 * PI, radians([120.0])[0], 2 * PI, radians([225.0])[0], 2 * PI, PI, 2 * PI],
            ]
        ),
        q_start=[0.0, -0.3, 0.0, 1.2, 0.0, 1.5, 0.0],  # elbow bent, flange pointing down and forward
        default_goals_m=((0.45, 0.15, 0.35), (0.25, 0.4, 0.5)),
        default_goal_quats=((-0.978, -0.1548, 0.14, 0.0), (-0.8835, -0.4651, -0.0306, 0.0456)),
        rated_payload_kg=3.5,  # xArm 7 user manual
        max_reach_m=0.773,  # measured: largest distance from the reach centre, tests/test_arms.py
        # link_eef has no <inertial>: PyBullet would give it 1 kg, Pinocchio 0.
        edits=UrdfEdits(massless_links=("link_eef",)),
    ),
}
"""The example-robot-data arms of the catalogue, by name."""


def example_robot_data_arm(name: str) -> RobotSpec:
    """The `RobotSpec` of the example-robot-data arm `name` (a key of `ARMS`), on a resolved copy of
    its URDF. ModuleNotFoundError naming the `arms` extra when example-robot-data is missing."""
    arm = ARMS[name]
    share = example_robot_data_share()
    urdf_path = resolved_urdf(share / "example-robot-data" / "robots" / arm.urdf, (str(share),), arm.edits)
    return RobotSpec(
        name=arm.name,
        urdf_path=urdf_path,
        ee_frame=arm.ee_frame,
        torque_limits=arm.torque_limits,
        velocity_limits=arm.velocity_limits,
        position_limits=arm.position_limits,
        mesh_dirs=(str(share),),
        q_start=arm.q_start,
        default_goals_m=arm.default_goals_m,
        default_goal_quats=arm.default_goal_quats,
        rated_payload_kg=arm.rated_payload_kg,
        max_reach_m=arm.max_reach_m,
    )
