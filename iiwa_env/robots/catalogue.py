"""The catalogue of arms by name: the iiwa 14 (pybullet_data's model and the CAD-inertia variant) and
the arms of example-robot-data, each spec built when it is asked for."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping

import numpy as np
import pybullet_data

from iiwa_env.robots.spec import IIWA14, RobotSpec
from iiwa_env.robots.urdf import UrdfEdits, resolved_urdf

ROBOTS_DIR = os.path.dirname(os.path.abspath(__file__))
"""The project's own URDFs."""


def iiwa14_cad() -> RobotSpec:
    """The iiwa 14 R820 with CAD-derived link inertia (`robots/iiwa14_cad.urdf`: lbr-stack's numbers,
    MIT licence, on pybullet_data's kinematics, frames and end effector), with `IIWA14`'s datasheet
    limits. Its meshes are pybullet_data's, referenced as package:// URIs and resolved into a cached
    copy (`iiwa_env.robots.urdf`)."""
    data = pybullet_data.getDataPath()
    return RobotSpec(
        name="KUKA LBR iiwa 14 R820 (CAD inertia)",
        urdf_path=resolved_urdf(os.path.join(ROBOTS_DIR, "iiwa14_cad.urdf"), (data,)),
        ee_frame=IIWA14.ee_frame,
        torque_limits=IIWA14.torque_limits,
        velocity_limits=IIWA14.velocity_limits,
        position_limits=IIWA14.position_limits,
        mesh_dirs=(data,),
        q_null=IIWA14.q_null,
        default_goal_quats=IIWA14.default_goal_quats,
        rated_payload_kg=IIWA14.rated_payload_kg,
        report_tuned=True,
        rotor_inertia_kgm2=IIWA14.rotor_inertia_kgm2,
    )


FR3_FRAME_LINKS = (
    "base",
    *(f"link{k}_accelerometer_{side}" for k in range(6) for side in ("top", "bottom")),
    "link8",
)
"""The FR3 URDF's frame-only links (its root, its accelerometers and the flange), which carry no <inertial>."""


def fr3() -> RobotSpec:
    """The Franka Research 3 arm without a hand (`robots/fr3.urdf`: franka_description's URDF as franka-sim
    serves it to libfranka, Apache 2.0), its end effector the flange (`link8`, libfranka's O_T_EE with no
    end effector configured). Limits are the URDF's, which are Franka's datasheet values: 87 N m on joints
    1-4 and 12 on 5-7, 2.62 rad/s on 1-4 and 5.26 / 4.18 / 5.26 on 5-7. Its frame-only links get a massless
    inertial (PyBullet would give each 1 kg)."""
    edits = UrdfEdits(massless_links=FR3_FRAME_LINKS)
    quarter = np.pi / 4
    return RobotSpec(
        name="Franka Research 3",
        urdf_path=resolved_urdf(os.path.join(ROBOTS_DIR, "fr3.urdf"), (ROBOTS_DIR,), edits),
        ee_frame="link8",
        torque_limits=[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
        velocity_limits=[2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26],
        position_limits=[
            [-2.7501, -1.7918, -2.9065, -3.0481, -2.8101, 0.54092, -3.0196],
            [2.7501, 1.7918, 2.9065, -0.1458, 2.8101, 4.5205, 3.0196],
        ],
        mesh_dirs=(ROBOTS_DIR,),
        q_start=[0.0, -quarter, 0.0, -3 * quarter, 0.0, np.pi / 2, quarter],  # Franka's "ready" posture
        default_goals_m=((0.55, 0.15, 0.45), (0.3, 0.4, 0.6)),
        # the flange's orientation in joint_pd_ik's IK solution of each position goal (tests/test_pose_env.py)
        default_goal_quats=((0.9653, -0.2598, -0.0257, 0.001), (-0.9946, -0.0267, -0.0886, 0.047)),
        rated_payload_kg=3.0,  # FR3 datasheet
        max_reach_m=0.858,  # measured: largest distance of the flange from the reach centre, tests/test_arms.py
    )


class RobotCatalogue(Mapping):
    """Read-only name -> `RobotSpec`, each spec built when it is asked for (so an arm whose package or
    cached URDF is missing costs nothing until it is used)."""

    def __init__(self, factories: dict[str, Callable[[], RobotSpec]]) -> None:
        self._factories = dict(factories)

    def __getitem__(self, name: str) -> RobotSpec:
        return self._factories[name]()

    def __contains__(self, name: object) -> bool:
        """Whether the catalogue has an arm of that name (without building its spec)."""
        return name in self._factories

    def __iter__(self) -> Iterator[str]:
        return iter(self._factories)

    def __len__(self) -> int:
        return len(self._factories)


def _example_robot_data_arm(name: str) -> Callable[[], RobotSpec]:
    def build() -> RobotSpec:
        from iiwa_env.robots.arms import example_robot_data_arm  # imports this module: built on demand

        return example_robot_data_arm(name)

    return build


ROBOTS = RobotCatalogue(
    {
        "iiwa14": lambda: IIWA14,
        "iiwa14_cad": iiwa14_cad,
        "fr3": fr3,
        **{name: _example_robot_data_arm(name) for name in ("panda", "ur5", "ur10", "xarm7")},
    }
)
"""The catalogue of arms by name (`robot="iiwa14"` in the env): "iiwa14" (pybullet_data's model,
placeholder inertia, links 1-7 17.5 kg), "iiwa14_cad" (CAD inertia, 22.85 kg), "fr3" (the Franka Research 3
that libfranka and franka-sim serve, `baselines.robot.franka`), and the arms of
example-robot-data (`iiwa_env.robots.arms`, the `arms` extra): "panda", "ur5", "ur10" (6 joints), "xarm7"."""


def resolve_robot(robot: RobotSpec | str) -> RobotSpec:
    """A `RobotSpec` as it is, or the catalogue's spec of that name; ValueError naming the choices."""
    if isinstance(robot, RobotSpec):
        return robot
    if isinstance(robot, str) and robot in ROBOTS:
        return ROBOTS[robot]
    raise ValueError(f"robot must be a RobotSpec or one of {sorted(ROBOTS)}, got {robot!r}")
