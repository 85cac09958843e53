"""The gains of the three laws: the report's hand-tuned iiwa gains as defaults, the gains `designed` for
any arm and timing from its mass matrix, and the one stability check every gains class answers to.

Every gains class follows `Gains`: `designed(n_joints, timing, pose=...)` (`pose`: for 6-D pose goals),
`damping(model, q)` (the linear velocity feedback), `brake_damping(model, q)` (the speed brake's, None
without one) and `tracks_posture` (whether the law follows the plan's null-space posture). `is_stable` is the check.
Where each default comes from: docs/baselines.md, "Gains".
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np

from baselines.control.laws import end_effector_mobility
from baselines.control.linalg import null_space_projector
from baselines.control.loop_design import LoopTiming
from iiwa_env.robots import RobotModel

IIWA_VELOCITY_GAINS_NMS = (15.0, 250.0, 5.0, 40.0, 2.0, 2.3, 0.27)
"""Joint velocity gains of the iiwa [N m s/rad]: 0.3 / (dt max M^-1_ii) at dt = 1 ms, with the largest
inverse inertia of each joint over the workspace (at the straight-up q = 0, where joints 1, 3, 5, 7 are
coaxial and light), so that the spectral radius of dt M^-1 kd stays below 0.6 everywhere."""


POSE_PINV_DAMPING = 0.03
"""`resolved_rate`'s Tikhonov damping for pose goals [m, rad]: some random pose goals lie at the 6-D
Jacobian's singularity (the iiwa's elbow straight in every IK solution), where less damping lets the arm
change elbow branch (docs/baselines.md, "Pose goals")."""

POSE_PROJECTOR_DAMPING = 0.05
"""`impedance`'s null-space projector damping for pose goals [m, rad]: where a singular value of the 6-D
Jacobian is below it the posture (whose image is the reference) takes that direction over, so the arm
leaves such a goal within its speed limits (docs/baselines.md, "Pose goals")."""

POSE_BRAKE_FRACTION = 0.8
"""`impedance`'s speed brake threshold for pose goals, as a fraction of each joint's speed limit: a pose
plan's joint-path segments need up to about 0.7 of a limit, and a brake below that fights the task force
(docs/baselines.md, "Pose goals")."""


def iiwa_velocity_gains() -> np.ndarray:
    """`IIWA_VELOCITY_GAINS_NMS` as a new array [N m s/rad]."""
    return np.array(IIWA_VELOCITY_GAINS_NMS)


def _twice_iiwa_velocity_gains() -> np.ndarray:
    return 2.0 * iiwa_velocity_gains()


def _report_joint_stiffness() -> np.ndarray:
    return np.array([600.0, 1500.0, 200.0, 500.0, 30.0, 30.0, 3.0])


def _impedance_speed_gains() -> np.ndarray:
    return np.array([30.0, 500.0, 10.0, 80.0, 4.0, 8.0, 0.54])


def _isotropic(value: float) -> np.ndarray:
    return np.full(3, value)


def _diagonal(values: np.ndarray | float, n: int) -> np.ndarray:
    return np.diag(np.broadcast_to(np.asarray(values, dtype=np.float64), (n,)))


def joint_feedback(model: RobotModel, q: np.ndarray, gains: np.ndarray, inertia_weighted: bool) -> np.ndarray:
    """The joint velocity-feedback matrix [N m s/rad] of per-joint gains at q: diag(gains), times M(q)
    when the gains are per unit inertia."""
    matrix = _diagonal(gains, model.n_joints)
    return model.mass_matrix(q) @ matrix if inertia_weighted else matrix


class Gains(Protocol):
    """What every law's gains answer (see the module docstring)."""

    inertia_weighted: bool

    @classmethod
    def designed(cls, n_joints: int, timing: LoopTiming, *, pose: bool = False) -> Gains: ...

    def damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray: ...

    def brake_damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray | None: ...

    @property
    def tracks_posture(self) -> bool: ...


def is_stable(gains: Gains, model: RobotModel, timing: LoopTiming) -> bool:
    """Whether the linear feedback keeps the loop design's margin over the workspace at this timing, and
    the linear feedback plus the speed brake (where there is one) stays under the stability bound."""
    if not timing.accepts(model, functools.partial(gains.damping, model)):
        return False
    return timing.loop_gain(model, functools.partial(_linear_and_brake, gains, model)) <= timing.stability_bound


def _linear_and_brake(gains: Gains, model: RobotModel, q: np.ndarray) -> np.ndarray:
    """The linear velocity feedback plus the speed brake's (none for a law without one) at q [N m s/rad]."""
    linear = gains.damping(model, q)
    brake = gains.brake_damping(model, q)
    return linear if brake is None else linear + brake


@dataclass(frozen=True)
class JointPDGains:
    """Gains of `joint_pd`: stiffness kp [N m/rad] and velocity gain kd [N m s/rad] per joint; with
    `inertia_weighted` both multiply M(q) and are in 1/s^2 and 1/s (`designed`)."""

    kp: np.ndarray = field(default_factory=_report_joint_stiffness)
    kd: np.ndarray = field(default_factory=iiwa_velocity_gains)
    inertia_weighted: bool = False
    tracks_posture: ClassVar[bool] = False

    @classmethod
    def designed(cls, n_joints: int, timing: LoopTiming, *, pose: bool = False) -> JointPDGains:
        """Inertia-weighted gains for a timing: kd = the designed bandwidth, kp = kd^2 / 4 (critical); the
        same for pose goals (the joint law never sees the task)."""
        w = timing.velocity_bandwidth_per_s
        return cls(kp=np.full(n_joints, w * w / 4.0), kd=np.full(n_joints, w), inertia_weighted=True)

    def damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The velocity-feedback matrix [N m s/rad] at q."""
        return joint_feedback(model, q, self.kd, self.inertia_weighted)

    def brake_damping(self, model: RobotModel, q: np.ndarray) -> None:
        """The joint PD law has no speed brake."""
        return None


@dataclass(frozen=True)
class ResolvedRateGains:
    """Gains of `resolved_rate`: end-effector gain [1/s], joint velocity gains kd [N m s/rad] (1/s with
    `inertia_weighted`), the pseudo-inverse's Tikhonov damping [m], the fraction of the speed limits the
    desired joint velocities stay within, whether the null space follows the plan's posture (False: the
    report's law; True in `designed`), and a speed brake: above brake_fraction of a joint's limit,
    speed_gain * excess opposes the motion (None: no brake)."""

    task_gain: float = 20.0
    kd: np.ndarray = field(default_factory=iiwa_velocity_gains)
    pinv_damping_m: float = 0.01
    speed_fraction: float = 0.8
    posture: bool = False
    inertia_weighted: bool = False
    brake_fraction: float = 0.9
    speed_gain: np.ndarray | None = field(default_factory=_twice_iiwa_velocity_gains)

    @classmethod
    def designed(cls, n_joints: int, timing: LoopTiming, *, pose: bool = False) -> ResolvedRateGains:
        """Inertia-weighted velocity loop at the designed bandwidth; task gain at most the position bandwidth
        (on the rotation vector too, for pose goals); the posture where the task leaves a null space. Pose
        goals damp the pseudo-inverse with POSE_PINV_DAMPING."""
        w = timing.velocity_bandwidth_per_s
        return cls(
            task_gain=min(cls.task_gain, timing.position_bandwidth_per_s),
            kd=np.full(n_joints, w),
            pinv_damping_m=POSE_PINV_DAMPING if pose else cls.pinv_damping_m,
            posture=not (pose and n_joints <= 6),
            inertia_weighted=True,
            speed_gain=np.full(n_joints, w),
        )

    @property
    def tracks_posture(self) -> bool:
        """Whether the law follows the plan's null-space posture."""
        return self.posture

    def damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The velocity-feedback matrix [N m s/rad] at q."""
        return joint_feedback(model, q, self.kd, self.inertia_weighted)

    def brake_damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The speed brake's gain as a matrix at q (zeros without a brake; it acts only above brake_fraction)."""
        gains = np.zeros(model.n_joints) if self.speed_gain is None else self.speed_gain
        return joint_feedback(model, q, gains, self.inertia_weighted)


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains of `cartesian_impedance`: stiffness K [N/m] and Cartesian damping D [N s/m] per axis (6 values
    for pose goals: the translation's, then the rotation's [N m/rad, N m s/rad] about each world axis), the
    report's joint damping gain [N m s/rad], a joint speed brake (above speed_fraction of a joint's
    limit, speed_gain * excess [N m s/rad] opposes the motion) and a null-space posture term through the
    velocity gain posture_damping [N m s/rad] (None: none). speed_gain = 0 and posture_damping = None
    give the report's law; with `inertia_weighted` every gain is per unit inertia (1/s^2, 1/s: `designed`)."""

    stiffness: np.ndarray = field(default_factory=functools.partial(_isotropic, 3000.0))
    cartesian_damping: np.ndarray = field(default_factory=functools.partial(_isotropic, 300.0))
    joint_damping_gain: float | np.ndarray = 0.1
    speed_fraction: float = 0.5
    speed_gain: np.ndarray = field(default_factory=_impedance_speed_gains)
    posture_damping: np.ndarray | None = field(default_factory=iiwa_velocity_gains)
    projector_damping_m: float = 0.01
    """lambda [m] of the posture term's damped null-space projector (`laws.PostureTerm`): the arm starts
    straight up, where J loses a rank and the exact projector depends on rounding (docs/baselines.md)."""
    inertia_weighted: bool = False

    @classmethod
    def designed(cls, n_joints: int, timing: LoopTiming, *, pose: bool = False) -> ImpedanceGains:
        """Per-unit-inertia gains for a timing: Cartesian damping at the designed bandwidth, stiffness
        critical with it (for pose goals on all 6 axes: Lambda-weighted, rotation and translation get the
        same loop), the posture velocity loop at half that bandwidth where the task leaves a null space,
        the brake at the bandwidth (above `POSE_BRAKE_FRACTION` of the limits for pose goals)."""
        w = timing.velocity_bandwidth_per_s
        axes = 6 if pose else 3
        return cls(
            stiffness=np.full(axes, w * w / 4.0),
            cartesian_damping=np.full(axes, w),
            joint_damping_gain=0.0,
            speed_fraction=POSE_BRAKE_FRACTION if pose else cls.speed_fraction,
            speed_gain=np.full(n_joints, w),
            posture_damping=None if pose and n_joints <= 6 else np.full(n_joints, 0.5 * w),
            projector_damping_m=POSE_PROJECTOR_DAMPING if pose else cls.projector_damping_m,
            inertia_weighted=True,
        )

    @property
    def tracks_posture(self) -> bool:
        """Whether the law follows the plan's null-space posture."""
        return self.posture_damping is not None

    def damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The linear velocity feedback at q: J^T D J (Lambda-weighted), joint damping and posture damping."""
        n = model.n_joints
        jac = model.pose_and_jacobian(q)[1] if len(self.cartesian_damping) == 6 else model.jacobian(q)
        joint = _diagonal(self.joint_damping_gain, n)
        if self.posture_damping is not None:
            projector = null_space_projector(jac, self.projector_damping_m * self.projector_damping_m)
            joint = joint + projector.T @ _diagonal(self.posture_damping, n)
        if not self.inertia_weighted:
            return jac.T @ np.diag(self.cartesian_damping) @ jac + joint
        mass = model.mass_matrix(q)
        values, vectors = end_effector_mobility(jac, mass)
        inertia_ee = vectors @ np.diag(1.0 / values) @ vectors.T
        return jac.T @ inertia_ee @ np.diag(self.cartesian_damping) @ jac + mass @ joint

    def brake_damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The speed brake's gain as a matrix at q (acting only above the speed threshold)."""
        return joint_feedback(model, q, self.speed_gain, self.inertia_weighted)
