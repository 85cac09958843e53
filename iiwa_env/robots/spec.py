"""What an arm is: its URDF, end-effector frame, datasheet limits, start posture and goals.

`RobotSpec` is data only; `iiwa_env.robots.model.RobotModel` is Pinocchio on its URDF, and PyBullet
loads the same file in `iiwa_env.engines`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import pybullet_data


def _frozen(values: object) -> np.ndarray:
    """A read-only float64 copy, so that a spec shared by many envs cannot be edited by one."""
    array = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


GOAL_TYPES = ("position", "pose")
"""The kinds of goal of the reaching task: a point (x, y, z) [m], or a pose (x, y, z [m], qx, qy, qz, qw) of
the end-effector frame; an arm's fixed goals of each kind are `RobotSpec.default_goals_m` and
`RobotSpec.default_pose_goals`."""

REPORT_GOALS_M = ((0.7, 0.2, 0.7), (0.3, 0.5, 0.9))
"""The report's two goals [m] in the iiwa's base frame (reached at 5 s and 10 s)."""

REPORT_NULL_POSTURE = (1.0, 1.0, -1.0, -1.0, 1.0, 1.0, 1.0)
"""The report's null-space posture q_null [rad] of the iiwa (7 values; the report's text lists 6 by a typo)."""


@dataclass(frozen=True)
class RobotSpec:
    """What the simulator and the model need to know of one serial arm.

    Attributes:
        name: human-readable name.
        urdf_path: absolute path of the URDF that both PyBullet and Pinocchio load.
        ee_frame: name of the URDF link whose origin is the end effector.
        torque_limits: peak joint torques [N m], shape (n,).
        velocity_limits: joint speed limits [rad/s], shape (n,).
        position_limits: (lower, upper) joint ranges [rad], shape (2, n).
        mesh_dirs: folders that the URDF's mesh paths are relative to (its `package://` roots);
            empty: the URDF's own folder.
        q_start: the episode's start posture [rad], shape (n,), inside the position limits and away
            from singularities (default zeros: the report's straight-up iiwa).
        q_null: the preferred posture of the baselines' IK and null-space terms [rad], shape (n,)
            (default q_start).
        default_goals_m: the fixed goals of the task on this arm [m], shape (n_goals, 3) (default:
            the report's two goals).
        default_goal_quats: the orientations of the fixed pose goals (`goal_type="pose"`), unit
            quaternions (qx, qy, qz, qw) of the end-effector frame in the world, shape (n_goals, 4)
            (normalised here); None: the arm has no default pose goals. The catalogue's arms have the
            orientation of `joint_pd_ik`'s IK solution of each position goal, solved from q_start
            toward q_null at least 5 degrees inside the limits, rounded to 4 decimals: an orientation
            the arm reaches there within its limits, in the posture it already takes for the point.
        rated_payload_kg: the datasheet's rated payload [kg] (0: not stated).
        max_reach_m: the largest distance of the end effector from the reach centre over the joint
            ranges [m] (`iiwa_env.robots.model.ReachSphere`), where the chain-length bound is loose (arms with
            offsets between their joints); None: that bound, which is tight on the iiwa.
        report_tuned: whether the report's hand-tuned gains were made for this arm (the iiwa 14, without
            its rotor inertia); every other arm, and this one `with_rotor_inertia`, gets the gains designed
            from its own mass matrix.
        rotor_inertia_kgm2: each joint's reflected motor rotor inertia (rotor inertia x gear ratio^2)
            [kg m^2], shape (n,); None: not known for this arm.
        with_rotor_inertia: whether the models include `rotor_inertia_kgm2` (Pinocchio's
            `model.armature`, MuJoCo's joint armature; PyBullet has none), so that the controllers' model
            is the plant (`gym.make(..., backend="mujoco", rotor_inertia=True)`).
    """

    name: str
    urdf_path: str
    ee_frame: str
    torque_limits: np.ndarray = field(repr=False)
    velocity_limits: np.ndarray = field(repr=False)
    position_limits: np.ndarray = field(repr=False)
    mesh_dirs: tuple[str, ...] = ()
    q_start: np.ndarray | None = field(default=None, repr=False)
    q_null: np.ndarray | None = field(default=None, repr=False)
    default_goals_m: np.ndarray = field(default=REPORT_GOALS_M, repr=False)
    default_goal_quats: np.ndarray | None = field(default=None, repr=False)
    rated_payload_kg: float = 0.0
    max_reach_m: float | None = None
    report_tuned: bool = False
    rotor_inertia_kgm2: np.ndarray | None = field(default=None, repr=False)
    with_rotor_inertia: bool = False

    def __post_init__(self) -> None:
        if not self.mesh_dirs:
            object.__setattr__(self, "mesh_dirs", (os.path.dirname(self.urdf_path),))
        for attr in ("torque_limits", "velocity_limits", "position_limits", "default_goals_m"):
            object.__setattr__(self, attr, _frozen(getattr(self, attr)))
        n = self.torque_limits.shape[0]
        if self.torque_limits.shape != (n,) or self.velocity_limits.shape != (n,):
            raise ValueError("torque_limits and velocity_limits must both have shape (n_joints,)")
        if self.position_limits.shape != (2, n):
            raise ValueError(f"position_limits must have shape (2, {n}), got {self.position_limits.shape}")
        if np.any(self.position_limits[0] >= self.position_limits[1]):
            raise ValueError("position_limits: every lower limit must be below its upper limit")
        q_start = _frozen(np.zeros(n) if self.q_start is None else self.q_start)
        q_null = _frozen(q_start if self.q_null is None else self.q_null)
        for attr, value in (("q_start", q_start), ("q_null", q_null)):
            if value.shape != (n,):
                raise ValueError(f"{attr} must have shape ({n},) in rad, got {value.shape}")
            if np.any(value < self.position_limits[0]) or np.any(value > self.position_limits[1]):
                raise ValueError(f"{attr} must lie within position_limits, got {value.tolist()}")
            object.__setattr__(self, attr, value)
        if self.default_goals_m.ndim != 2 or self.default_goals_m.shape[1] != 3 or len(self.default_goals_m) < 1:
            raise ValueError(f"default_goals_m must have shape (n_goals, 3) in m, got {self.default_goals_m.shape}")
        if self.default_goal_quats is not None:
            quats = _frozen(self.default_goal_quats)
            if quats.shape != (len(self.default_goals_m), 4) or np.any(np.linalg.norm(quats, axis=1) < 0.5):
                raise ValueError(
                    f"default_goal_quats must have shape ({len(self.default_goals_m)}, 4), one near-unit quaternion "
                    f"(qx, qy, qz, qw) per default goal, got {self.default_goal_quats!r}"
                )
            object.__setattr__(self, "default_goal_quats", _frozen(quats / np.linalg.norm(quats, axis=1)[:, None]))
        if self.rotor_inertia_kgm2 is not None:
            rotor = _frozen(self.rotor_inertia_kgm2)
            if rotor.shape != (n,) or np.any(rotor < 0) or not np.all(np.isfinite(rotor)):
                raise ValueError(
                    f"rotor_inertia_kgm2 must be ({n},) values >= 0 [kg m^2], got {self.rotor_inertia_kgm2!r}"
                )
            object.__setattr__(self, "rotor_inertia_kgm2", rotor)
        if self.with_rotor_inertia and self.rotor_inertia_kgm2 is None:
            raise ValueError(f"with_rotor_inertia needs rotor_inertia_kgm2, which {self.name} does not have")
        if not os.path.isfile(self.urdf_path):
            raise ValueError(f"urdf_path does not exist: {self.urdf_path}")

    @property
    def armature_kgm2(self) -> np.ndarray:
        """The joint armature the models include [kg m^2], (n,): `rotor_inertia_kgm2` with
        `with_rotor_inertia`, else zeros."""
        if self.with_rotor_inertia:
            return self.rotor_inertia_kgm2
        return np.zeros(self.n_joints)

    @property
    def n_joints(self) -> int:
        """Number of actuated joints."""
        return int(self.torque_limits.shape[0])

    @property
    def default_pose_goals(self) -> np.ndarray | None:
        """The fixed pose goals (n_goals, 7): `default_goals_m` and `default_goal_quats` side by side
        (x, y, z [m], qx, qy, qz, qw); None without `default_goal_quats`."""
        if self.default_goal_quats is None:
            return None
        return np.hstack([self.default_goals_m, self.default_goal_quats])

    def limit_clearance_rad(self, q: np.ndarray) -> np.ndarray:
        """Each joint's distance [rad] to its nearer position limit, for q of shape (..., n)."""
        lower, upper = self.position_limits
        return np.minimum(q - lower, upper - q)

    def start_configuration(self, rng: np.random.Generator, noise_rad: float) -> np.ndarray:
        """An episode's start q [rad]: q_start plus uniform noise in [-noise_rad, noise_rad] per joint
        drawn from rng, kept within the position limits. The noise is drawn also when noise_rad is 0, so
        the generator's stream (the random goals drawn after it) does not depend on it."""
        noise = rng.uniform(-noise_rad, noise_rad, size=self.n_joints)
        if noise_rad <= 0.0:
            return np.array(self.q_start)
        return np.clip(self.q_start + noise, self.position_limits[0], self.position_limits[1])


def radians(values_deg: list[float]) -> np.ndarray:
    """Datasheet angles [deg] as a float64 array [rad]."""
    return np.deg2rad(np.asarray(values_deg, dtype=np.float64))


IIWA14_GOAL_QUATS = ((0.4504, 0.7502, 0.3181, 0.3648), (0.0955, 0.8288, 0.5484, 0.0562))
"""The orientations (qx, qy, qz, qw) of the iiwa's default pose goals (`RobotSpec.default_goal_quats`)."""

_IIWA14_RANGE_DEG = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]

IIWA14_ROTOR_INERTIA_KGM2 = (3.38176, 3.38176, 3.38176, 3.38176, 1.321, 1.16224, 1.16224)
"""The iiwa 14's reflected rotor inertia per joint [kg m^2]: rotor inertia x gear ratio^2 (1.321e-4 kg m^2 x
160^2 on joints 1-4, x 100^2 on joint 5; 4.54e-5 kg m^2 x 160^2 on joints 6-7), Drake's estimate from the
DLR LWR III's motors and gears (RobotLocomotion/drake, merged as 4d4949aa)."""

IIWA14 = RobotSpec(
    name="KUKA LBR iiwa 14 R820",
    urdf_path=os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf"),
    ee_frame="lbr_iiwa_link_7",
    # KUKA LBR iiwa 14 R820 datasheet; the URDF's 300 N m and 10 rad/s are placeholders.
    torque_limits=[320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0],
    velocity_limits=radians([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0]),
    position_limits=np.stack([-radians(_IIWA14_RANGE_DEG), radians(_IIWA14_RANGE_DEG)]),
    q_null=REPORT_NULL_POSTURE,
    default_goal_quats=IIWA14_GOAL_QUATS,
    rated_payload_kg=14.0,  # datasheet: rated payload 14 kg
    report_tuned=True,
    rotor_inertia_kgm2=IIWA14_ROTOR_INERTIA_KGM2,
)
"""The KUKA LBR iiwa 14 R820 on pybullet_data's `kuka_iiwa/model.urdf`, with datasheet limits."""
