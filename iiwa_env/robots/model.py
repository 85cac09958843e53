"""Pinocchio on a `RobotSpec`'s URDF: the one kinematic and dynamic model that the env, the task and
the controllers share, and the arm's reach sphere."""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from iiwa_env.robots.spec import RobotSpec


class KinematicState(NamedTuple):
    """What the laws read at one joint configuration q, computed once (`RobotModel.state`).

    Attributes:
        q: joint positions [rad], (n,).
        p_world_ee: end-effector position [m], (3,), or None when not asked for.
        jac: linear end-effector Jacobian, world-aligned [m/rad], (3, n), or None when not asked for;
            with `pose`, the 6-D Jacobian (6, n): linear rows over angular rows [rad/rad].
        gravity_nm: g(q) = rnea(q, 0, 0) [N m], (n,).
        mass: M(q) [kg m^2], (n, n), or None when not asked for.
        rotation_world_ee: end-effector orientation R_world_ee, (3, 3), with `pose`; else None.
    """

    q: np.ndarray
    p_world_ee: np.ndarray | None
    jac: np.ndarray | None
    gravity_nm: np.ndarray
    mass: np.ndarray | None
    rotation_world_ee: np.ndarray | None = None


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
        # Reflected rotor inertia, where the spec includes it: in crba, rnea and aba alike.
        self.model.armature[:] = spec.armature_kgm2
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
        # A frame at the payload's point, the end-effector link's centre of mass (no effect on the dynamics).
        payload_point = pin.SE3(np.eye(3), self._ee_body_inertia.lever)
        parent_frame = self.model.frames[self.ee_frame_id].parentFrame
        self._payload_frame_id = self.model.addFrame(
            pin.Frame("payload_point", self._ee_joint, parent_frame, payload_point, pin.FrameType.OP_FRAME)
        )
        self.data = self.model.createData()

    @functools.cached_property
    def reach_sphere(self) -> ReachSphere:
        """The arm's `ReachSphere` (computed once)."""
        return ReachSphere.of(self)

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
        return np.array([self.fk(q_row) for q_row in q]).reshape(len(q), 3)

    def fk_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position p_world_ee [m], (3,), and orientation R_world_ee, (3, 3), at q [rad]."""
        p_world_ee, rotation_world_ee, _ = self.fk_pose_quat(q)
        return p_world_ee, rotation_world_ee

    def fk_pose_quat(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`fk_pose` and the orientation as a unit quaternion (qx, qy, qz, qw) of either sign, all from one
        placement: Pinocchio's SE3ToXYZQUAT (the placement's translation, and the same Eigen conversion as
        `pin.Quaternion(R)` at a tenth of its cost from Python)."""
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, self.ee_frame_id)
        xyz_quat = pin.SE3ToXYZQUAT(placement)
        return xyz_quat[:3], placement.rotation.copy(), xyz_quat[3:]

    def fk_pose_quat_rows(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`fk_pose_quat` of each row of q (batch, n) [rad]: positions (batch, 3) [m], rotations (batch, 3, 3),
        quaternions (batch, 4)."""
        poses = [self.fk_pose_quat(q_row) for q_row in q]
        p_world_ee = np.array([p for p, _, _ in poses]).reshape(len(q), 3)
        rotation_world_ee = np.array([rotation for _, rotation, _ in poses]).reshape(len(q), 3, 3)
        return p_world_ee, rotation_world_ee, np.array([quat for _, _, quat in poses]).reshape(len(q), 4)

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

    def pose_and_jacobian(self, q: np.ndarray) -> tuple[pin.SE3, np.ndarray]:
        """The end-effector frame's pose in the world (`pinocchio.SE3`) and its 6-D Jacobian (6, n),
        linear rows [m/rad] over angular rows [rad/rad], world-aligned, from one kinematics pass."""
        jac = pin.computeFrameJacobian(
            self.model, self.data, q, self.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).copy(), jac.copy()

    def state(self, q: np.ndarray, *, jacobian: bool = True, mass: bool = False, pose: bool = False) -> KinematicState:
        """Everything a law reads at q in one call: FK and J from one kinematics pass (when `jacobian`;
        with `pose` the orientation and the 6-D J), g(q), and M(q) when `mass`."""
        if pose:
            placement, jac = self.pose_and_jacobian(q)
            gravity_nm = self.gravity(q)
            mass_matrix = self.mass_matrix(q) if mass else None
            return KinematicState(q, placement.translation, jac, gravity_nm, mass_matrix, placement.rotation)
        p_world_ee, jac = self.fk_and_jacobian(q) if jacobian else (None, None)
        return KinematicState(q, p_world_ee, jac, self.gravity(q), self.mass_matrix(q) if mass else None)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques g(q) [N m] = rnea(q, 0, 0), shape (n,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def gravity_rows(self, q: np.ndarray) -> np.ndarray:
        """`gravity` of each row of q (batch, n) [rad]: g (batch, n) [N m]."""
        return np.array([self.gravity(q_row) for q_row in q]).reshape(q.shape)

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

    def payload_jacobians(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J_c, dJ_c/dt), each (3, n): the world-aligned linear Jacobian of the payload's point (the
        end-effector link's centre of mass, where `set_payload_kg` puts it) at (q, dq) [m/rad], and its time
        derivative [m/(rad s)], from one pass of Pinocchio's Jacobian time variation."""
        model, data, frame = self.model, self.data, self._payload_frame_id
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        pin.updateFramePlacement(model, data, frame)
        jac = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        djac = pin.getFrameJacobianTimeVariation(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        return jac.copy(), djac.copy()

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


def worst_loop_gain(model: RobotModel, damping_nms: Callable[[np.ndarray], np.ndarray], *, dt_s: float) -> float:
    """max over `workspace_configurations` of dt * max Re eig(M(q)^-1 D(q)): the loop gain per period of a
    velocity feedback -D(q) dq [N m s/rad, symmetric positive semi-definite] applied once every dt [s]. The
    explicit-Euler bound is 2 (the env's damping checks); a law's design keeps a margin below its own bound
    (`baselines.control.loop_design`). inf when D is too large to form M^-1 D in floating point."""
    worst = 0.0
    for q in workspace_configurations(model):
        m_inv_d = np.linalg.inv(model.mass_matrix(q)) @ damping_nms(q)
        if not np.all(np.isfinite(m_inv_d)):
            return float("inf")
        worst = max(worst, float(np.max(np.linalg.eigvals(m_inv_d).real)))
    return dt_s * worst


@dataclass(frozen=True)
class ReachSphere:
    """No point farther than `radius_m` from `p_world_centre` is reachable by the arm's end effector.

    Attributes:
        p_world_centre: centre of the sphere [m]: the point of the first joint's axis nearest the second
            joint's origin at the start posture (the iiwa's shoulder itself).
        radius_m: the length of the chain from the second joint's origin to the end effector (sum of
            the distances between consecutive joint origins), plus the second joint's offset from the
            first axis (the shoulder circles that axis, as on the UR arms); or the spec's `max_reach_m`
            where that is tighter (arms with offsets between their joints reach less than their chain).
    """

    p_world_centre: np.ndarray
    radius_m: float

    @classmethod
    def of(cls, model: RobotModel) -> ReachSphere:
        """The reach sphere of `model`'s arm, from its kinematics at its start posture."""
        q_start = np.array(model.spec.q_start)
        joint_origins = [model.joint_origin(q_start, j) for j in range(1, model.n_joints)]
        chain = [*joint_origins, model.fk(q_start)]
        q_turned = q_start.copy()
        q_turned[0] += math.pi  # the shoulder half a turn about the first axis: the circle's far side
        p_world_centre = 0.5 * (joint_origins[0] + model.joint_origin(q_turned, 1))
        offset_m = float(np.linalg.norm(joint_origins[0] - p_world_centre))
        radius_m = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(chain))) + offset_m
        if model.spec.max_reach_m is not None:
            radius_m = min(radius_m, float(model.spec.max_reach_m))
        return cls(p_world_centre=p_world_centre, radius_m=radius_m)

    def distance_m(self, p_world: np.ndarray) -> float:
        """Distance of p_world [m] from the centre [m]."""
        return float(np.linalg.norm(np.asarray(p_world) - self.p_world_centre))

    def beyond_m(self, p_world: np.ndarray) -> float:
        """How far p_world [m] lies outside the sphere [m] (0 inside): the least error any configuration has."""
        return max(0.0, self.distance_m(p_world) - self.radius_m)

    def within_reach(self, p_world: np.ndarray) -> bool:
        """True when p_world [m] passes the reach-sphere test (necessary, not sufficient)."""
        return self.distance_m(p_world) <= self.radius_m
