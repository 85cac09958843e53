"""The catalogue of arms by name: the iiwa 14 (pybullet_data's model and the CAD-inertia variant) and
the arms of example-robot-data, each spec built when it is asked for."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping

import pybullet_data

from iiwa_env.robots.spec import IIWA14, RobotSpec
from iiwa_env.robots.urdf import resolved_urdf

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
        **{name: _example_robot_data_arm(name) for name in ("panda", "ur5", "ur10", "xarm7")},
    }
)
"""The catalogue of arms by name (`robot="iiwa14"` in the env): "iiwa14" (pybullet_data's model,
placeholder inertia, links 1-7 17.5 kg), "iiwa14_cad" (CAD inertia, 22.85 kg), and the arms of
example-robot-data (`iiwa_env.robots.arms`, the `arms` extra): "panda", "ur5", "ur10" (6 joints), "xarm7"."""


def resolve_robot(robot: RobotSpec | str) -> RobotSpec:
    """A `RobotSpec` as it is, or the catalogue's spec of that name; ValueError naming the choices."""
    if isinstance(robot, RobotSpec):
        return robot
    if isinstance(robot, str) and robot in ROBOTS:
        return ROBOTS[robot]
    raise ValueError(f"robot must be a RobotSpec or one of {sorted(ROBOTS)}, got {robot!r}")
