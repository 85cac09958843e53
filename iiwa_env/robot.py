"""Robot description and its Pinocchio model.

`RobotSpec` says which URDF to load, which frame is the end effector and what the datasheet limits
are. `RobotModel` is Pinocchio on that same URDF: the one kinematic and dynamic model that the env,
the task and the controllers share. PyBullet loads the same file in `iiwa_env.sim`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import pybullet_data

from iiwa_env.urdf_paths import resolved_urdf


def _frozen(values: object) -> np.ndarray:
    """A read-only float64 copy, so that a spec shared by many envs cannot be edited by one."""
    array = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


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
        rated_payload_kg: the datasheet's rated payload [kg] (0: not stated).
        max_reach_m: the largest distance of the end effector from the reach centre over the joint
            ranges [m] (`iiwa_env.task.Workspace`), where the chain-length bound is loose (arms with
            offsets between their joints); None: that bound, which is tight on the iiwa.
        report_tuned: whether the report's hand-tuned gains were made for this arm (the iiwa 14);
            every other arm gets the gains designed from its own mass matrix.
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
    rated_payload_kg: float = 0.0
    max_reach_m: float | None = None
    report_tuned: bool = False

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
        if not os.path.isfile(self.urdf_path):
            raise ValueError(f"urdf_path does not exist: {self.urdf_path}")

    @property
    def n_joints(self) -> int:
        """Number of actuated joints."""
        return int(self.torque_limits.shape[0])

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


def _deg(values: list[float]) -> np.ndarray:
    return np.deg2rad(np.asarray(values, dtype=np.float64))


_IIWA14_RANGE_DEG = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]

IIWA14 = RobotSpec(
    name="KUKA LBR iiwa 14 R820",
    urdf_path=os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf"),
    ee_frame="lbr_iiwa_link_7",
    # KUKA LBR iiwa 14 R820 datasheet; the URDF's 300 N m and 10 rad/s are placeholders.
    torque_limits=[320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0],
    velocity_limits=_deg([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0]),
    position_limits=np.stack([-_deg(_IIWA14_RANGE_DEG), _deg(_IIWA14_RANGE_DEG)]),
    q_null=REPORT_NULL_POSTURE,
    rated_payload_kg=14.0,  # datasheet: rated payload 14 kg
    report_tuned=True,
)
"""The KUKA LBR iiwa 14 R820 on pybullet_data's `kuka_iiwa/model.urdf`, with datasheet limits."""


class RobotModel:
    """Pinocchio kinematics and dynamics of a `RobotSpec`'s URDF (fixed base, world frame = base).

    All positions are in metres in the world frame, torques in N m, joint quantities in rad, rad/s,
    rad/s^2. The Jacobian is the linear part of the end-effector frame Jacobian expressed in axes
    aligned with the world frame (`LOCAL_WORLD_ALIGNED`), so `p_dot = J(q) @ dq`.

    Each instance owns its Pinocchio data, so one model per thread or env.
    """

    def __init__(self, spec: RobotSpec) -> None:
        self.spec = spec
        self.model = pin.buildModelFromUrdf(spec.urdf_path)
        self.data = self.model.createData()
        if self.model.nq != spec.n_joints or self.model.nv != spec.n_joints:
            raise ValueError(
                f"{spec.urdf_path} has nq={self.model.nq}, nv={self.model.nv}; "
                f"the spec says {spec.n_joints} revolute joints"
            )
        if not self.model.existFrame(spec.ee_frame):
            raise ValueError(f"frame {spec.ee_frame!r} is not in {spec.urdf_path}")
        self.ee_frame_id = self.model.getFrameId(spec.ee_frame)
        self._lower_triangle = np.tril_indices(spec.n_joints, -1)
        self._ee_joint = self.model.frames[self.ee_frame_id].parentJoint
        self._ee_body_inertia = self.model.inertias[self._ee_joint].copy()
        self.payload_kg = 0.0

    def set_payload_kg(self, payload_kg: float) -> None:
        """Model a point mass [kg] at the end-effector link's centre of mass (as the env's
        `payload_mass` places it; 0 restores the URDF). Changes this instance only: give a model
        whose payload changes its own `RobotModel`."""
        body = self._ee_body_inertia
        self.model.inertias[self._ee_joint] = pin.Inertia(body.mass + payload_kg, body.lever, body.inertia)
        self.payload_kg = float(payload_kg)

    @property
    def n_joints(self) -> int:
        """Number of joints (nq = nv for this arm)."""
        return self.spec.n_joints

    def fk(self, q: np.ndarray) -> np.ndarray:
        """End-effector position p_world_ee [m], shape (3,), at joint positions q [rad]."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).translation.copy()

    def fk_rows(self, q: np.ndarray) -> np.ndarray:
        """`fk` of each row of q (batch, n) [rad]: end-effector positions (batch, 3) [m]."""
        model, data, frame = self.model, self.data, self.ee_frame_id
        p_world_ee = np.empty((q.shape[0], 3))
        for row, q_row in enumerate(q):
            pin.forwardKinematics(model, data, q_row)
            p_world_ee[row] = pin.updateFramePlacement(model, data, frame).translation
        return p_world_ee

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Linear end-effector Jacobian, world-aligned, shape (3, n) [m/rad]."""
        jac = pin.computeFrameJacobian(
            self.model, self.data, q, self.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return jac[:3].copy()

    def fk_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`fk(q)` and `jacobian(q)` from one kinematics pass."""
        jac = pin.computeFrameJacobian(
            self.model, self.data, q, self.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        p_world_ee = pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).translation
        return p_world_ee.copy(), jac[:3].copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques g(q) [N m] = rnea(q, 0, 0), shape (n,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def gravity_rows(self, q: np.ndarray) -> np.ndarray:
        """`gravity` of each row of q (batch, n) [rad]: g (batch, n) [N m]."""
        model, data = self.model, self.data
        g_nm = np.empty(q.shape)
        for row, q_row in enumerate(q):
            g_nm[row] = pin.computeGeneralizedGravity(model, data, q_row)  # a view of data.g: copied here
        return g_nm

    def rnea(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Inverse dynamics M(q) ddq + C(q, dq) dq + g(q) [N m], shape (n,)."""
        return pin.rnea(self.model, self.data, q, dq, ddq).copy()

    def aba(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics: joint accelerations [rad/s^2] under torques tau [N m]."""
        return pin.aba(self.model, self.data, q, dq, tau).copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix M(q) [kg m^2], symmetric, shape (n, n)."""
        # crba fills the upper triangle; mirroring it through precomputed indices costs a fifth of
        # np.triu's (which builds masks at every call: 30 % of a robust policy's step, profiled).
        mass = pin.crba(self.model, self.data, q).copy()
        mass[self._lower_triangle] = mass.T[self._lower_triangle]
        return mass

    def payload_gravity_per_kg(self, q: np.ndarray) -> np.ndarray:
        """d g(q) / d payload_kg [N m/kg]: the gravity torque of 1 kg at the end-effector link's centre
        of mass, J_c(q)^T (0, 0, 9.81) with J_c the linear Jacobian of that point."""
        pin.computeJointJacobians(self.model, self.data, q)
        jac_world = pin.getJointJacobian(self.model, self.data, self._ee_joint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        lever_world = self.data.oMi[self._ee_joint].rotation @ self._ee_body_inertia.lever
        # v_c = v_o + w x r = v_o - r x w: the point's linear Jacobian in world-aligned axes.
        skew = np.array(
            [
                [0.0, -lever_world[2], lever_world[1]],
                [lever_world[2], 0.0, -lever_world[0]],
                [-lever_world[1], lever_world[0], 0.0],
            ]
        )
        jac_point = jac_world[:3] - skew @ jac_world[3:]
        return -jac_point.T @ self.model.gravity.linear

    def coriolis_matrix(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis matrix C(q, dq) [N m s/rad], shape (n, n), with C dq the Coriolis and centrifugal
        torques and M_dot - 2 C skew-symmetric (Pinocchio's choice)."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, dq).copy()

    def joint_origin(self, q: np.ndarray, joint: int) -> np.ndarray:
        """World position [m] of the origin of joint `joint` (0-based) at q; e.g. the shoulder."""
        pin.forwardKinematics(self.model, self.data, q)
        return self.data.oMi[joint + 1].translation.copy()


def workspace_configurations(model: RobotModel, count: int = 32) -> list[np.ndarray]:
    """The start posture (the iiwa's q = 0, where its coaxial joints are lightest) and `count` seeded
    in-limit configurations: the sample over which loop gains are bounded (the env's damping check, the
    baselines' gain design)."""
    lower, upper = model.spec.position_limits
    rng = np.random.default_rng(0)
    return [np.array(model.spec.q_start), *(rng.uniform(lower, upper) for _ in range(count))]


ROBOTS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "robots")
"""The project's own URDFs."""


def iiwa14_cad() -> RobotSpec:
    """The iiwa 14 R820 with CAD-derived link inertia (`robots/iiwa14_cad.urdf`: lbr-stack's numbers,
    MIT licence, on pybullet_data's kinematics, frames and end effector), with `IIWA14`'s datasheet
    limits. Its meshes are pybullet_data's, referenced as package:// URIs and resolved into a cached
    copy (`iiwa_env.urdf_paths`)."""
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
        rated_payload_kg=IIWA14.rated_payload_kg,
        report_tuned=True,
    )


class RobotCatalogue(Mapping):
    """Read-only name -> `RobotSpec`, each spec built when it is asked for (so an arm whose package or
    cached URDF is missing costs nothing until it is used)."""

    def __init__(self, factories: dict[str, Callable[[], RobotSpec]]) -> None:
        self._factories = dict(factories)

    def __getitem__(self, name: str) -> RobotSpec:
        return self._factories[name]()

    def __iter__(self) -> Iterator[str]:
        return iter(self._factories)

    def __len__(self) -> int:
        return len(self._factories)


def _example_robot_data_arm(name: str) -> Callable[[], RobotSpec]:
    def build() -> RobotSpec:
        from iiwa_env.arms import example_robot_data_arm  # imports this module: built on demand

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
example-robot-data (`iiwa_env.arms`, the `arms` extra): "panda", "ur5", "ur10" (6 joints), "xarm7"."""


def resolve_robot(robot: RobotSpec | str) -> RobotSpec:
    """A `RobotSpec` as it is, or the catalogue's spec of that name; ValueError naming the choices."""
    if isinstance(robot, RobotSpec):
        return robot
    if isinstance(robot, str) and robot in ROBOTS:
        return ROBOTS[robot]
    raise ValueError(f"robot must be a RobotSpec or one of {sorted(ROBOTS)}, got {robot!r}")
