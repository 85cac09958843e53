"""Scripted policies: plan once at reset from the env's task, call a controller at every step.

A policy is a callable `policy(obs) -> action` with actions in [-1, 1]^n (torques over the
datasheet limits), plus `reset(obs, info)` to plan. The time of an observation comes from the
observation itself (deadline of the active goal minus the time left to it), so a policy holds no
clock of its own and works under any wrapper that keeps the observation.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from baselines.control import laws
from baselines.control.cartesian_plan import CartesianPlan
from baselines.control.ik import solve_ik
from baselines.control.linalg import null_space_projector
from baselines.control.loop_design import LoopTiming
from baselines.control.observer import MomentumObserver, PayloadEstimator
from baselines.control.state_filter import JointPositionFilter
from baselines.control.trajectory import WaypointPlan
from baselines.policies.env_protocol import ReachEnv, unwrapped
from iiwa_env import validation
from iiwa_env.robots import RobotModel

IIWA_VELOCITY_GAINS_NMS = (15.0, 250.0, 5.0, 40.0, 2.0, 2.3, 0.27)
"""Joint velocity gains of the iiwa [N m s/rad]: 0.3 / (dt max M^-1_ii) at dt = 1 ms, with the largest
inverse inertia of each joint over the workspace (at the straight-up q = 0, where joints 1, 3, 5, 7
are coaxial and light), so that the spectral radius of dt M^-1 kd stays below 0.6 everywhere:
stable at 1 kHz with margin. Higher damping on the wrist diverges from q = 0 (measured)."""


def _velocity_gains() -> np.ndarray:
    return np.array(IIWA_VELOCITY_GAINS_NMS)


POSTURE_GAIN_PER_S = 5.0
"""How fast the Cartesian laws' null space pulls toward the joint path through the IK solutions of the
goals [1/s]: that path stays inside the joint limits (a straight line between in-limit configurations),
so the task's redundancy no longer drifts a joint into its limit or into a fast self-motion."""

LIMIT_MARGIN_RAD = float(np.deg2rad(5.0))
"""The goals' IK solutions lie this far inside the position limits where they can [rad], and the
Cartesian laws keep every joint this far inside them (less where a goal's IK solution is closer).
Without it, 6 of 500 random-goal plans (seeds 1000-1499) put a joint of the iiwa within 1 deg of its
stop, 4 of them on it (measured with plan_joint_waypoints); joint_pd_ik tracks its plan, and in session 8 it
touched a stop in 3 of those 500 episodes."""

LIMIT_GAIN_PER_S = 2.0
"""Near a limit, a Cartesian law moves a joint toward it at most this rate times the distance left
[1/s]: the joint slows exponentially (time constant 0.5 s) instead of hitting the stop. Measured
without it: the designed impedance drove joint 6 into its 120 deg stop at 1 rad/s, and the robust
variant's observer then took the stop's reaction for a disturbance and pushed into it at 40 N m."""

LIMIT_AVOIDANCE_ZONE_RAD = float(np.deg2rad(20.0))
LIMIT_AVOIDANCE_GAIN_PER_S = 8.0
"""Within LIMIT_AVOIDANCE_ZONE_RAD of a position limit, `resolved_rate`'s null space pushes the joint
back at this rate times its depth in the zone [1/s]: the task then moves the other joints instead of
holding this one at the velocity band's margin, which left 3 of 500 random goals unreached (seeds 1119,
1188, 1461: joint 2 held 5 deg from its stop; 2/s fixed two of them, 8/s all three)."""

POSTURE_SPEED_FRACTION = 0.3
"""The posture velocity stays within this fraction of each joint's speed limit, or within the plan's own
joint velocity where that is faster. Clipping to the fraction alone cut the plan's feedforward where a
segment follows the joint path's image faster than that: the impedance's null space fell behind the plan
(joint 2 at 0.98 rad/s wanted, 0.44 allowed), the task took the motion with joints 3 and 6, and 5 of 500
random goals ended with joint 6 on its 120 deg stop (seeds 1208, 1250, 1392, 1427, 1473; session 12).
Adding an unclipped dq_post to a clipped correction instead ran the wrist over its speed limit leaving
the straight-up start (3 of 500, up to 1.05x). A plan faster than the speed limits (deadlines too short for
the arm) is followed at the limits: uncapped, a 0.3 s reach ran a joint at 2.5x."""

LINE_SPEED_FRACTION = 0.5
"""A law that tracks the null-space posture follows a straight segment only where the segment's posture
stays within this fraction of every joint's speed limit (`CartesianPlan`'s max_speed; the designed
impedance brakes above it); elsewhere the joint path's image. On 50 random goals the UR arms' lines
needed up to 4.4x (UR5) and 6.0x (UR10) near the shoulder singularity, and there the Cartesian laws
clipped torques and the impedance ran a wrist joint to 7.4x its limit."""

OBSERVER_TO_VELOCITY_BANDWIDTH = 0.5
"""The momentum observer's bandwidth over the designed velocity-loop bandwidth (300/s at 1 kHz, 30/s at
100 Hz). Fast on purpose: the observer also sees an unknown payload's inertia as a disturbance
(-Delta M ddq), and compensating that through a slow filter is positive acceleration feedback through
a lag: at 10/s a 14 kg payload made `joint_pd_ik` unstable, at 150/s it held it to 8 mm."""


POSITION_FILTER_BANDWIDTH_PER_S = 20.0
"""Bandwidth of the robust laws' complementary filter of the observed q [1/s] (`JointPositionFilter`):
position noise comes out at 0.1 of its std at 1 kHz (0.33 at 100 Hz) with no lag on the true motion.
Without it, 0.01 rad of sensor noise on the near-singular straight-up start went through J^+ into the
Cartesian laws' velocity command and ran joint 4 to 1.04-1.10x its speed limit 0.3 s into 3 of 12
random-goal episodes (resolved_rate, seeds 1000-1011; impedance likewise, 1.14x)."""


PAYLOAD_RATE_PER_S = 5.0
"""Bandwidth of the payload estimate [1/s]: settled within about a second of the arm leaving the
straight-up start, long before the first deadline."""


def _diagonal(values: np.ndarray | float, n: int) -> np.ndarray:
    return np.diag(np.broadcast_to(np.asarray(values, dtype=np.float64), (n,)))


def _joint_feedback(model: RobotModel, q: np.ndarray, gains: np.ndarray, inertia_weighted: bool) -> np.ndarray:
    """The joint velocity-feedback matrix [N m s/rad] of per-joint gains at q: diag(gains), times M(q)
    when the gains are per unit inertia."""
    matrix = _diagonal(gains, model.n_joints)
    return model.mass_matrix(q) @ matrix if inertia_weighted else matrix


@dataclass(frozen=True)
class JointPDGains:
    """Gains of `joint_pd_ik`: stiffness kp [N m/rad] and velocity gain kd [N m s/rad] per joint
    (`IIWA_VELOCITY_GAINS_NMS`). kp gives tens of rad/s of bandwidth. With `inertia_weighted`
    both multiply M(q) and are in 1/s^2 and 1/s (`designed`)."""

    kp: np.ndarray = field(default_factory=lambda: np.array([600.0, 1500.0, 200.0, 500.0, 30.0, 30.0, 3.0]))
    kd: np.ndarray = field(default_factory=_velocity_gains)
    inertia_weighted: bool = False

    @classmethod
    def designed(cls, n_joints: int, timing: LoopTiming) -> JointPDGains:
        """Inertia-weighted gains for a timing: kd = the designed bandwidth, kp = kd^2 / 4 (critical)."""
        w = timing.velocity_bandwidth_per_s
        return cls(kp=np.full(n_joints, w * w / 4.0), kd=np.full(n_joints, w), inertia_weighted=True)

    def damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The velocity-feedback matrix [N m s/rad] at q (for the stability check)."""
        return _joint_feedback(model, q, self.kd, self.inertia_weighted)


@dataclass(frozen=True)
class ResolvedRateGains:
    """Gains of `resolved_rate`: end-effector gain [1/s], joint velocity gains [N m s/rad]
    (`IIWA_VELOCITY_GAINS_NMS`; 1/s with `inertia_weighted`), the pseudo-inverse's Tikhonov damping
    [m], the fraction of the joint speed limits that the desired joint velocities are scaled to stay
    within, and whether the null space follows `CartesianPolicy.posture_velocity`.

    posture is False with the report's gains (its law, no null-space term) and True in `designed`.
    Measured on 500 random-goal episodes at 1 kHz (seeds 1000-1499): with the posture term the report's
    gains missed 7 (the elbow flipped out of the singular straight-up start and the posture pull then
    held a joint at its 5 deg band), without it 3 (and none with the null-space limit avoidance).

    The brake: above brake_fraction of a joint's speed limit, speed_gain * excess opposes the motion
    (`laws.speed_brake`; speed_gain None: none). The desired velocities stay within 0.8 of the
    limits, but the report's weak velocity gain on joint 3 (5 N m s/rad) let coupling torques from
    joints 1-2 carry it to 1.04x its limit in 1 of 500 random goals (seed 1408); twice the velocity
    gains above 0.9 of the limits hold it at 0.97x, within the 1 kHz stability bound."""

    task_gain: float = 20.0
    kd: np.ndarray = field(default_factory=_velocity_gains)
    pinv_damping_m: float = 0.01
    speed_fraction: float = 0.8
    posture: bool = False
    inertia_weighted: bool = False
    brake_fraction: float = 0.9
    speed_gain: np.ndarray | None = field(default_factory=lambda: 2.0 * _velocity_gains())

    @classmethod
    def designed(cls, n_joints: int, timing: LoopTiming) -> ResolvedRateGains:
        """Inertia-weighted velocity loop at the designed bandwidth; task gain at most the position bandwidth."""
        w = timing.velocity_bandwidth_per_s
        task_gain = min(cls.task_gain, timing.position_bandwidth_per_s)
        return cls(
            task_gain=task_gain,
            kd=np.full(n_joints, w),
            posture=True,
            inertia_weighted=True,
            speed_gain=np.full(n_joints, w),
        )

    @property
    def tracks_posture(self) -> bool:
        """Whether the law follows the plan's null-space posture."""
        return self.posture

    def brake_damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The speed brake's gain as a matrix at q (acting only above brake_fraction of the limits)."""
        gains = np.zeros(model.n_joints) if self.speed_gain is None else self.speed_gain
        return _joint_feedback(model, q, gains, self.inertia_weighted)

    def damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        return _joint_feedback(model, q, self.kd, self.inertia_weighted)


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains of `impedance`: stiffness K [N/m] and Cartesian damping D [N s/m] per axis, the
    report's joint damping gain [N m s/rad], a joint speed brake, and a null-space posture term.

    The brake: above speed_fraction of a joint's speed limit, a torque speed_gain * excess
    [N m s/rad] opposes the motion (speed_gain = 0 and posture_damping = None give the report's law). Without the brake
    the wrist (joint 6, 0.009 kg m^2) takes the end effector's first motion out of the singular
    straight-up start and ran at 1.4x its speed limit on the report's goals, 3.5x on random goals;
    speed_gain is twice the stable velocity gain of `IIWA_VELOCITY_GAINS_NMS` (3.5x for joint 6, still
    under its 1 kHz bound) and acts only above the threshold. The posture term drives the null space
    at `CartesianPolicy.posture_velocity` through the velocity gain posture_damping [N m s/rad] (None:
    no posture term, the report's law). Without it the null space drifts: on 500 random goals (seeds
    1000-1499) the report's law put joint 3 on its 170 deg stop in 7 episodes, 150 deg from the plan's
    posture, and ran joint 1 at 1.16x its limit in one. The report's velocity gains drive it, and the
    plan keeps a straight line only where its posture is within LINE_SPEED_FRACTION of the speed limits
    (an earlier posture term without that check ran the wrist at 1.3-2.5x in 3 of 12). resolved_rate's
    null-space joint-limit avoidance does not carry over: driven through the report's velocity gains
    inside the 20 deg zones it ran the wrist (joint 6) at up to 3.05x its speed limit in 39 of 500
    random-goal episodes and put a joint on a stop in 65 (seeds 1000-1499, session 9), against 1 and 7
    without it. With `inertia_weighted` every gain is per unit inertia
    (1/s^2, 1/s: `designed`)."""

    stiffness: np.ndarray = field(default_factory=lambda: np.full(3, 3000.0))
    cartesian_damping: np.ndarray = field(default_factory=lambda: np.full(3, 300.0))
    joint_damping_gain: float | np.ndarray = 0.1
    speed_fraction: float = 0.5
    speed_gain: np.ndarray = field(default_factory=lambda: np.array([30.0, 500.0, 10.0, 80.0, 4.0, 8.0, 0.54]))
    posture_damping: np.ndarray | None = field(default_factory=_velocity_gains)
    inertia_weighted: bool = False

    @classmethod
    def designed(cls, n_joints: int, timing: LoopTiming) -> ImpedanceGains:
        """Per-unit-inertia gains for a timing: Cartesian damping at the designed bandwidth, stiffness
        critical with it, the posture velocity loop at half that bandwidth, the brake at the bandwidth."""
        w = timing.velocity_bandwidth_per_s
        w_post = 0.5 * w
        return cls(
            stiffness=np.full(3, w * w / 4.0),
            cartesian_damping=np.full(3, w),
            joint_damping_gain=0.0,
            speed_gain=np.full(n_joints, w),
            posture_damping=np.full(n_joints, w_post),
            inertia_weighted=True,
        )

    def damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The linear velocity feedback at q: J^T D J (Lambda-weighted), joint damping and posture damping."""
        n = model.n_joints
        jac = model.jacobian(q)
        joint = _diagonal(self.joint_damping_gain, n)
        if self.posture_damping is not None:
            joint = joint + null_space_projector(jac).T @ _diagonal(self.posture_damping, n)
        if not self.inertia_weighted:
            return jac.T @ np.diag(self.cartesian_damping) @ jac + joint
        mass = model.mass_matrix(q)
        values, vectors = laws.end_effector_mobility(jac, mass)
        inertia_ee = vectors @ np.diag(1.0 / values) @ vectors.T
        return jac.T @ inertia_ee @ np.diag(self.cartesian_damping) @ jac + mass @ joint

    @property
    def tracks_posture(self) -> bool:
        """Whether the law follows the plan's null-space posture."""
        return self.posture_damping is not None

    def brake_damping(self, model: RobotModel, q: np.ndarray) -> np.ndarray:
        """The speed brake's gain as a matrix at q (acting only above the speed threshold)."""
        return _joint_feedback(model, q, self.speed_gain, self.inertia_weighted)


def goal_posture(
    model: RobotModel, name: str, q_from: np.ndarray, goal: np.ndarray, index: int, q_null: np.ndarray
) -> np.ndarray:
    """IK of goal `index` solved from q_from with the null posture. A solution closer than
    LIMIT_MARGIN_RAD to a position limit is moved inside that margin from where it is (no restarts, so
    the arm keeps its branch: restarting there flipped the iiwa's elbow by 220 deg and ran joint 4 at
    1.1x its speed limit), where the goal allows it.

    Raises `ValueError` when the goal has no IK solution (out of reach)."""
    result = solve_ik(model, goal, q_init=q_from, q_null=q_null)
    if result.converged and np.min(model.spec.limit_clearance_rad(result.q)) < LIMIT_MARGIN_RAD:
        inside = solve_ik(
            model, goal, q_init=result.q, q_null=q_null, limit_margin_rad=LIMIT_MARGIN_RAD, max_restarts=0
        )
        result = inside if inside.converged else result
    if not result.converged:
        raise ValueError(
            f"{name}: goal {index} {goal.tolist()} is unreachable: the closest IK solution is {result.error:.4f} m away"
        )
    return result.q


def plan_joint_waypoints(
    model: RobotModel, name: str, q0: np.ndarray, goals: np.ndarray, q_null: np.ndarray
) -> np.ndarray:
    """[q0, IK(goal 1), IK(goal 2), ...], each `goal_posture` solved from the previous one.

    Raises `ValueError` when a goal has no IK solution (out of reach)."""
    waypoints = [q0]
    for i, goal in enumerate(goals):
        waypoints.append(goal_posture(model, name, waypoints[-1], goal, i, q_null))
    return np.array(waypoints)


class ScriptedPolicy:
    """Base of the scripted policies: reads observations through the env's `obs_layout` and turns
    its torques into actions through the env's `actuation` (which takes out whatever background
    torques the env adds, so the gains see the bare arm).

    Args:
        env: an `IiwaReachEnv`, wrapped or not.
        gains: an instance of the subclass's `gains_cls`; default: on the iiwa, the report's gains where
            they are stable at the env's control period and `loop_delay_s`, else (and on every other arm)
            the gains `designed` for them.
        robust: subtract a momentum observer's estimate of the torques the model does not know
            (payload, friction, model error) from the law's torques, and give the law the observed q
            through a `JointPositionFilter` (sensor noise).
        loop_delay_s: the delay from observation to applied torque the gains are designed for [s].

    Raises `ValueError` when the gains are unstable at the env's control period and the delay, or
    when no design reaches the task's bandwidth there (`LoopTiming.check_designable`).
    """

    name = "scripted"
    gains_cls: type = object

    def __init__(self, env: Any, gains: Any = None, robust: bool = False, loop_delay_s: float = 0.0) -> None:
        base: ReachEnv = unwrapped(env)
        self.model: RobotModel = base.model
        self.n_joints = self.model.n_joints
        self.obs_layout = base.obs_layout
        self.actuation = base.actuation
        self.spec_robot = base.spec_robot
        self.dq_max = np.asarray(base.spec_robot.velocity_limits)
        self.position_limits = np.asarray(base.spec_robot.position_limits)
        self.timing = LoopTiming(base.dt, loop_delay_s)
        self.gains = self.gains_for_timing() if gains is None else gains
        self.check_stable(self.gains)
        self.observer: MomentumObserver | None = None
        self.payload: PayloadEstimator | None = None
        self.q_filter: JointPositionFilter | None = None
        if robust:
            # A model of its own: the payload estimate changes it.
            self.model = RobotModel(base.spec_robot)
            bandwidth = OBSERVER_TO_VELOCITY_BANDWIDTH * self.timing.velocity_bandwidth_per_s
            delay_steps = round(self.timing.delay_steps)
            self.observer = MomentumObserver(self.model, self.timing.control_dt_s, bandwidth, delay_steps)
            self.payload = PayloadEstimator(self.model, self.timing.control_dt_s, bandwidth, PAYLOAD_RATE_PER_S)
            self.q_filter = JointPositionFilter(self.timing.control_dt_s, POSITION_FILTER_BANDWIDTH_PER_S)
        self.deadlines_s: np.ndarray | None = None

    @property
    def robust(self) -> bool:
        """Whether the law compensates unmodelled torques (it has an observer)."""
        return self.observer is not None

    def gains_for_timing(self) -> Any:
        """On the arm the report tuned its gains for (`RobotSpec.report_tuned`, the iiwa 14), those gains
        if they are stable at this timing; otherwise, and on every other arm, the gains designed for the
        timing from the arm's own mass matrix."""
        if self.spec_robot.report_tuned:
            report = self.gains_cls()
            if self.stable(report):
                return report
        self.timing.check_designable(self.name)
        return self.gains_cls.designed(self.n_joints, self.timing)

    def stable(self, gains: Any) -> bool:
        """Whether the linear feedback keeps the loop design's margin and the brake (if any) stays
        under the stability bound, over the workspace, at this timing."""
        linear = lambda q: gains.damping(self.model, q)  # noqa: E731
        if not self.timing.accepts(self.model, linear):
            return False
        brake = getattr(gains, "brake_damping", None)
        if brake is None:
            return True
        total = lambda q: linear(q) + brake(self.model, q)  # noqa: E731
        return self.timing.loop_gain(self.model, total) <= self.timing.stability_bound

    def check_stable(self, gains: Any) -> None:
        if not self.stable(gains):
            raise ValueError(
                f"{self.name}: these gains are unstable at control_freq={1.0 / self.timing.control_dt_s:g} Hz with "
                f"loop_delay_s={self.timing.loop_delay_s:g} (worst loop gain over the workspace above "
                f"{self.timing.stability_bound:.3f} per period, or within its margin); leave the gains at their "
                "defaults to get gains designed for this timing"
            )

    def split(self, obs: Any) -> tuple[np.ndarray, np.ndarray, float]:
        """(q [rad], dq [rad/s], t [s]) of an observation; t = active deadline - time left."""
        if self.deadlines_s is None:
            raise RuntimeError(f"{self.name}: call reset(obs, info) before the first action")
        q, dq = self.obs_layout.joint_state(obs)
        time_left_s, goal_index = self.obs_layout.clock(obs)
        return q, dq, float(self.deadlines_s[goal_index]) - time_left_s

    def reset(self, obs: Any, info: dict) -> None:
        """Plan the episode from the reset observation and info (`goals`, `deadlines`)."""
        self.deadlines_s = np.asarray(info["deadlines"], dtype=np.float64)
        q, dq, _ = self.split(obs)
        self.plan(q, np.asarray(info["goals"], dtype=np.float64), self.deadlines_s)
        if self.observer is not None:
            self.payload.reset()
            self.q_filter.reset()
            # An env with a delay line applies zero actions until the first command arrives.
            self.observer.reset(self.actuation.torque(np.zeros(self.n_joints), q, dq))

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        raise NotImplementedError

    def torques(self, q: np.ndarray, dq: np.ndarray, t_s: float) -> np.ndarray:
        raise NotImplementedError

    def reference_ee(self, t_s: float) -> np.ndarray | None:
        """Reference end-effector position [m] at t_s, where the policy has one."""
        return None

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Reference joint positions [rad] and velocities [rad/s] at t_s, where the policy has one."""
        return None

    def __call__(self, obs: Any) -> np.ndarray:
        q, dq, t_s = self.split(obs)
        if self.observer is None:
            return self.actuation.action(self.torques(q, dq, t_s), q, dq)
        disturbance_nm = self.observer.update(q, dq)
        self.payload.update(q, dq, self.observer)
        q_law = self.q_filter.update(q, dq)
        action = self.actuation.action(self.torques(q_law, dq, t_s) - disturbance_nm, q, dq)
        self.observer.commanded(self.actuation.torque(action, q, dq))
        return action


class JointPDOnIK(ScriptedPolicy):
    """PD on inverse kinematics: null-space IK of each goal, quintic joint trajectories between.

    Raises `ValueError` at reset when a goal has no IK solution (out of reach).
    """

    name = "joint_pd_ik"
    gains_cls = JointPDGains

    def __init__(self, env: Any, gains: JointPDGains | None = None, q_null: Any = None, **options: Any) -> None:
        super().__init__(env, gains, **options)
        self.q_null = np.array(self.spec_robot.q_null if q_null is None else q_null, dtype=np.float64)
        self.joint_plan: WaypointPlan | None = None

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        waypoints = plan_joint_waypoints(self.model, self.name, q0, goals, self.q_null)
        self.joint_plan = WaypointPlan(np.concatenate([[0.0], deadlines_s]), waypoints)

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        q_des, dq_des, _ = self.joint_plan.sample(t_s)
        return q_des, dq_des

    def reference_ee(self, t_s: float) -> np.ndarray:
        return self.model.fk(self.joint_plan.sample(t_s)[0])

    def torques(self, q: np.ndarray, dq: np.ndarray, t_s: float) -> np.ndarray:
        q_des, dq_des, _ = self.joint_plan.sample(t_s)
        g = self.gains
        return laws.joint_pd(self.model, q, dq, q_des, dq_des, g.kp, g.kd, g.inertia_weighted)


class CartesianPolicy(ScriptedPolicy):
    """Base of the end-effector policies: a `CartesianPlan` through the goals (the report's straight
    quintic where its posture stays clear of the joint limits) and the null-space posture with it.

    Raises `ValueError` at reset when a goal has no IK solution (out of reach).
    """

    def __init__(self, env: Any, gains: Any = None, q_null: Any = None, **options: Any) -> None:
        super().__init__(env, gains, **options)
        self.q_null = np.array(self.spec_robot.q_null if q_null is None else q_null, dtype=np.float64)
        self.ee_plan: CartesianPlan | None = None
        self.limit_margin_rad = np.full(self.n_joints, LIMIT_MARGIN_RAD)

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        max_speed = LINE_SPEED_FRACTION * self.dq_max if self.gains.tracks_posture else None
        self.ee_plan = CartesianPlan(
            self.model,
            q0,
            goals,
            deadlines_s,
            lambda q_from, k: goal_posture(self.model, self.name, q_from, goals[k], k, self.q_null),
            self.q_null,
            max_speed,
        )
        # A goal may need a joint closer to its limit than the margin (the elbow, for a goal next to
        # the shoulder): there the margin shrinks to half the plan's own clearance.
        clearance = self.spec_robot.limit_clearance_rad(self.ee_plan.joint_waypoints).min(axis=0)
        self.limit_margin_rad = np.minimum(LIMIT_MARGIN_RAD, 0.5 * clearance)

    def reference_ee(self, t_s: float) -> np.ndarray:
        return self.ee_plan.sample(t_s)[0]

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        _, _, q_post, dq_post = self.ee_plan.sample(t_s)
        return q_post, dq_post

    def velocity_band(self, q: np.ndarray, speed_fraction: float) -> tuple[np.ndarray, np.ndarray]:
        """The joint velocities [rad/s] the law keeps to at q: speed_fraction of the limits, and
        slower toward a near position limit (`laws.velocity_band`)."""
        return laws.velocity_band(
            q, self.position_limits, speed_fraction * self.dq_max, LIMIT_GAIN_PER_S, self.limit_margin_rad
        )

    def posture_velocity(self, q: np.ndarray, q_post: np.ndarray, dq_post: np.ndarray) -> np.ndarray:
        """Joint velocity [rad/s] toward the posture: dq_post + POSTURE_GAIN_PER_S (q_post - q), within
        POSTURE_SPEED_FRACTION of the speed limits (a far posture is approached, not rushed) or within
        |dq_post| where the plan itself is faster, and never past the speed limits."""
        limit = np.minimum(np.maximum(POSTURE_SPEED_FRACTION * self.dq_max, np.abs(dq_post)), self.dq_max)
        return np.clip(dq_post + POSTURE_GAIN_PER_S * (q_post - q), -limit, limit)


class ResolvedRate(CartesianPolicy):
    """Resolved-rate end-effector control along the Cartesian quintic."""

    name = "resolved_rate"
    gains_cls = ResolvedRateGains

    def torques(self, q: np.ndarray, dq: np.ndarray, t_s: float) -> np.ndarray:
        p_des, pdot_des, q_post, dq_post = self.ee_plan.sample(t_s)
        g = self.gains
        null_velocity = laws.limit_avoidance_velocity(
            q, self.position_limits, LIMIT_AVOIDANCE_ZONE_RAD, LIMIT_AVOIDANCE_GAIN_PER_S
        )
        if g.posture:
            null_velocity = null_velocity + self.posture_velocity(q, q_post, dq_post)
        elif not null_velocity.any():
            null_velocity = None  # away from every limit: the report's law
        return laws.resolved_rate(
            self.model,
            q,
            dq,
            p_des,
            pdot_des,
            g.task_gain,
            g.kd,
            g.pinv_damping_m,
            g.speed_fraction * self.dq_max,
            null_velocity,
            g.inertia_weighted,
            self.velocity_band(q, g.speed_fraction),
            g.brake_fraction * self.dq_max,
            g.speed_gain,
        )


class Impedance(CartesianPolicy):
    """Cartesian impedance control with RNEA gravity compensation along the Cartesian quintic."""

    name = "impedance"
    gains_cls = ImpedanceGains

    def torques(self, q: np.ndarray, dq: np.ndarray, t_s: float) -> np.ndarray:
        p_des, pdot_des, q_post, dq_post = self.ee_plan.sample(t_s)
        g = self.gains
        posture = None
        if g.posture_damping is not None:
            posture = (self.posture_velocity(q, q_post, dq_post), g.posture_damping)
        return laws.cartesian_impedance(
            self.model,
            q,
            dq,
            p_des,
            pdot_des,
            g.stiffness,
            g.cartesian_damping,
            g.joint_damping_gain,
            self.velocity_band(q, g.speed_fraction),
            g.speed_gain,
            posture,
            g.inertia_weighted,
        )


POLICIES: dict[str, type[ScriptedPolicy]] = {cls.name: cls for cls in (JointPDOnIK, ResolvedRate, Impedance)}


def make_policy(name: str, env: Any, robust: bool = False, loop_delay_s: float = 0.0, **gains: Any) -> ScriptedPolicy:
    """A scripted policy by name ("joint_pd_ik", "resolved_rate", "impedance").

    Args:
        robust: add the momentum-observer compensation of unmodelled torques and the filter of q.
        loop_delay_s: expected loop delay [s] the gains are designed for (with the env's control period).
        gains: fields of the policy's gains class overriding the ones chosen for the timing
            (e.g. `kp=[...]`, `stiffness=[...]`); the result must still be stable there.
    """
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; known policies: {', '.join(POLICIES)}")
    policy_cls = POLICIES[name]
    gains_cls = policy_cls.gains_cls
    known = {f.name for f in fields(gains_cls)}
    unknown = set(gains) - known
    if unknown:
        raise ValueError(f"{name}: unknown gains {sorted(unknown)}; known gains: {sorted(known)}")
    policy = policy_cls(env, robust=validation.flag("robust", robust), loop_delay_s=loop_delay_s)
    if gains:
        converted = {k: _as_gain(v) for k, v in gains.items()}
        chosen = replace(policy.gains, **converted)
        policy.check_stable(chosen)
        policy.gains = chosen
    return policy


def _as_gain(value: Any) -> Any:
    if value is None or isinstance(value, (bool, np.bool_)):
        return value
    return np.asarray(value, dtype=np.float64) if np.ndim(value) else float(value)
