"""The report's three laws as controllers of a `RobotModel` alone: no env, no observation, no action.

    ctrl = make_controller("impedance", robot="iiwa14", control_freq=1000)
    ctrl.reset(q, goals, deadlines)          # plans: IK of the goals, the quintic reference
    tau_nm = ctrl.torque(t_s, q, dq)         # joint torques [N m] at that instant

With `goal_type="pose"` the goals are (n_goals, 7) poses (x, y, z [m], qx, qy, qz, qw): `joint_pd_ik` runs on
their pose IK, and the Cartesian laws on the 6-D error (position, rotation vector) through the 6-D
Jacobian, with gains designed from the mass matrix (the report tuned its gains for points only); a
7-joint arm keeps a one-dimensional null space for the posture, a 6-joint arm has none and gets none.

A controller runs in any loop that reads q [rad] and dq [rad/s] and applies joint torques at
`control_freq`: the env (`baselines.policies.make_policy` binds one to an env's observation layout and
actuation), a plain PyBullet loop, another engine, a real arm. With `gravity_by_robot=True` the torque
leaves g(q) out, as KUKA's FRI torque mode adds the robot's own gravity compensation.

With `scene=` (or `use_scene` between episodes) a law keeps clear of the scene's obstacles: a floor under its
torque on every near link-obstacle distance and every joint's speed (`baselines.control.avoidance`).

The robust variants subtract a momentum observer's estimate of the torques the model does not know
(payload, friction, model error), learn the payload into their own model, and give the law q through a
complementary filter (sensor noise). The observer must know what torque acted: `torque` assumes its
command acted (clipped to the torque limits); a loop that knows better calls `command`, then
`applied(tau_nm)` with the torque it applied.

The constants below set the plans and the null-space terms; why each has its value is in
docs/baselines.md.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any, NamedTuple

import numpy as np

from baselines.control import laws
from baselines.control.avoidance import ObstacleAvoidance
from baselines.control.cartesian_plan import CartesianPlan
from baselines.control.gains import Gains, ImpedanceGains, JointPDGains, ResolvedRateGains, is_stable
from baselines.control.ik import moved_inside_limits, solve_ik
from baselines.control.loop_design import LoopTiming
from baselines.control.observer import MomentumObserver, PayloadEstimator
from baselines.control.pose_branch import pose_goal_posture
from baselines.control.state_filter import JointPositionFilter
from baselines.control.trajectory import QUINTIC_PEAK_RATE, WaypointPlan
from iiwa_env import validation
from iiwa_env.robots import GOAL_TYPES, KinematicState, RobotModel, RobotSpec, resolve_robot
from iiwa_env.scenes import scene_from_data

POSTURE_GAIN_PER_S = 5.0
"""How fast the Cartesian laws' null space pulls toward the plan's joint posture [1/s]."""

LIMIT_MARGIN_RAD = float(np.deg2rad(5.0))
"""The goals' IK solutions lie this far inside the position limits where they can [rad], and the
Cartesian laws keep every joint this far inside them (less where a goal's IK solution is closer)."""

LIMIT_GAIN_PER_S = 2.0
"""Near a limit, a Cartesian law moves a joint toward it at most this rate times the distance left
[1/s]: the joint slows exponentially (time constant 0.5 s) instead of hitting the stop."""

LIMIT_AVOIDANCE_ZONE_RAD = float(np.deg2rad(20.0))
LIMIT_AVOIDANCE_GAIN_PER_S = 8.0
"""Within LIMIT_AVOIDANCE_ZONE_RAD of a position limit, `resolved_rate`'s null space pushes the joint
back at this rate times its depth in the zone [1/s], so the task moves the other joints instead."""

POSTURE_SPEED_FRACTION = 0.3
"""The posture velocity stays within this fraction of each joint's speed limit, or within the plan's own
joint velocity where that is faster, and never past the speed limits."""

LINE_SPEED_FRACTION = 0.5
"""A law that tracks the null-space posture, or has no null space (a pose on a 6-joint arm), follows a
straight segment only where the segment's posture stays within this fraction of every joint's speed limit;
elsewhere the joint path's image."""

JOINT_PATH_SPEED_FRACTION = 0.7
"""A Cartesian law's pose plan goes by a joint path to the goal's IK solution nearest in the IK's sense
only if that path stays within this fraction of every joint's speed limit, else to a nearer solution where
seeded restarts find one; a joint path still faster than that as a quintic cruises at it instead
(`CartesianPlan(joint_path_speed=)`): the laws brake above 0.8 of the limits, and a path past that is not
tracked (a quintic at 0.95 of joint 3's limit clipped joint 2's torque)."""

OBSERVER_TO_VELOCITY_BANDWIDTH = 0.5
"""The momentum observer's bandwidth over the designed velocity-loop bandwidth: fast, since the observer
also sees an unknown payload's inertia as a disturbance, and compensating it through a slow filter is
positive acceleration feedback through a lag."""

IMPEDANCE_OBSERVER_FRACTION = 0.4
"""`impedance`'s observer bandwidth over the velocity-loop bandwidth, below the others' 0.5: on a joint whose
law damps a = dt D / M per period on the model's inertia M, the observer at c = K_O dt keeps the loop stable on
a link rho times lighter while rho (2 (a + c) - a c) < 4 (a pure inertia, Jury's test). The law's null-space
damping gives the iiwa's wrist a = 0.37 (0.27 for the other laws), so c = 0.3 tolerates rho up to 3.25, short of
the CAD-derived model's last link (3.27 times lighter about its axis), and c = 0.24 up to 3.54 (docs/robustness.md)."""

POSITION_FILTER_BANDWIDTH_PER_S = 20.0
"""Bandwidth of the robust laws' complementary filter of q [1/s] (`JointPositionFilter`): position noise
comes out at 0.1 of its std at 1 kHz with no lag on the true motion."""

PAYLOAD_RATE_PER_S = 5.0
"""Bandwidth of the payload estimate [1/s]: settled about a second after the arm leaves its start."""


def goal_posture(
    model: RobotModel,
    *,
    law: str,
    q_from: np.ndarray,
    goal: np.ndarray,
    index: int,
    q_null: np.ndarray,
    conditioned: bool = False,
    max_travel_s: float = np.inf,
) -> np.ndarray:
    """IK of goal `index` solved from q_from with the null posture. A solution closer than
    LIMIT_MARGIN_RAD to a position limit is moved inside that margin from where it is (no restarts, so
    the arm keeps its IK branch), where the goal allows it. A pose goal (7 values) takes the branch
    `pose_branch.pose_goal_posture` chooses (inside the margin, with `conditioned` reached without
    crossing a singularity, and within `max_travel_s` of q_from at the speed limits where one is).

    Raises `ValueError` naming `law` when the goal has no IK solution (out of reach)."""
    if goal.shape == (7,):
        q = pose_goal_posture(
            model,
            goal=goal,
            q_from=q_from,
            q_null=q_null,
            margin_rad=LIMIT_MARGIN_RAD,
            conditioned=conditioned,
            max_travel_s=max_travel_s,
        )
        if q is None:
            raise ValueError(f"{law}: pose goal {index} {goal.tolist()} is unreachable: no IK solution converged")
        return q
    result = solve_ik(model, goal, q_init=q_from, q_null=q_null)
    if not result.converged:
        raise ValueError(
            f"{law}: goal {index} {goal.tolist()} is unreachable: the closest IK solution is {result.error:.4f} m away"
        )
    return moved_inside_limits(model, goal, result.q, q_null=q_null, margin_rad=LIMIT_MARGIN_RAD)


def plan_joint_waypoints(
    model: RobotModel, *, law: str, q0: np.ndarray, goals: np.ndarray, q_null: np.ndarray
) -> np.ndarray:
    """[q0, IK(goal 1), IK(goal 2), ...], each `goal_posture` solved from the previous one."""
    waypoints = [q0]
    for i, goal in enumerate(goals):
        waypoints.append(goal_posture(model, law=law, q_from=waypoints[-1], goal=goal, index=i, q_null=q_null))
    return np.array(waypoints)


class JointReference(NamedTuple):
    """The joint PD law's reference at one instant: the state at q, q_des [rad], dq_des [rad/s]."""

    state: KinematicState
    q_des: np.ndarray
    dq_des: np.ndarray


class TaskReference(NamedTuple):
    """What a Cartesian law reads at one instant: the state at q, the task error e and reference velocity
    xdot_des (3 or 6 values, `laws.task_error`), and the plan's posture q_post [rad], dq_post [rad/s]."""

    state: KinematicState
    task_error: np.ndarray
    xdot_des: np.ndarray
    q_post: np.ndarray
    dq_post: np.ndarray


class Compensation:
    """The robust variants' additions: a momentum observer of the unmodelled torques, the payload estimate
    it feeds into the controller's own `model`, and the complementary filter of q."""

    def __init__(
        self, model: RobotModel, timing: LoopTiming, observer_fraction: float = OBSERVER_TO_VELOCITY_BANDWIDTH
    ) -> None:
        bandwidth = observer_fraction * timing.velocity_bandwidth_per_s
        dt = timing.control_dt_s
        self.observer = MomentumObserver(model, dt, bandwidth, round(timing.delay_steps))
        self.payload = PayloadEstimator(model, dt, bandwidth, PAYLOAD_RATE_PER_S)
        self.q_filter = JointPositionFilter(dt, POSITION_FILTER_BANDWIDTH_PER_S)

    def reset(self, tau_before_nm: np.ndarray) -> None:
        """Forget the episode; `tau_before_nm` acts until the first command arrives (a delay line)."""
        self.payload.reset()
        self.q_filter.reset()
        self.observer.reset(tau_before_nm)

    def update(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q for the law [rad], the estimated unmodelled torque [N m]) at the observed (q, dq)."""
        disturbance_nm = self.observer.update(q, dq)
        self.payload.update(q, dq, self.observer)
        return self.q_filter.update(q, dq), disturbance_nm

    def applied(self, tau_nm: np.ndarray) -> None:
        """The torque that acted on the arm for the last update's state [N m]."""
        self.observer.commanded(tau_nm)


class Controller:
    """Base of the env-free controllers (see the module docstring).

    Args:
        robot: a `RobotSpec` or a name of `iiwa_env.robots.ROBOTS`.
        control_dt_s: the period between torque calls [s].
        gains: an instance of the subclass's `gains_cls`; default: on the iiwa, the report's gains where
            they are stable at this period and `loop_delay_s`, else (and on every other arm) the gains
            `designed` for them.
        robust: add the `Compensation` of unmodelled torques and of sensor noise.
        loop_delay_s: the delay from measured state to applied torque the gains are designed for [s].
        gravity_by_robot: leave g(q) out of the torque (the robot adds its own gravity compensation).
        q_null: the IK's preferred posture [rad] (default: the spec's `q_null`).
        goal_type: "position" (goals (n_goals, 3) [m]) or "pose" (goals (n_goals, 7)).
        scene: obstacles to keep clear of (a `Scene` or its dict, `baselines.control.avoidance`); None:
            free space, the law as written. `use_scene` changes it between episodes.

    Raises `ValueError` when the gains are unstable at this period and delay, or when no design reaches
    the task's bandwidth there (`LoopTiming.check_designable`).
    """

    name = "controller"
    gains_cls: type[Gains] = JointPDGains
    observer_fraction = OBSERVER_TO_VELOCITY_BANDWIDTH
    """The robust variant's observer bandwidth over the designed velocity-loop bandwidth."""

    def __init__(
        self,
        robot: RobotSpec | str,
        *,
        control_dt_s: float,
        gains: Gains | None = None,
        robust: bool = False,
        loop_delay_s: float = 0.0,
        gravity_by_robot: bool = False,
        q_null: Any = None,
        goal_type: str = "position",
        scene: Any = None,
    ) -> None:
        self.pose = validation.choice("goal_type", goal_type, GOAL_TYPES) == "pose"
        self.spec_robot = resolve_robot(robot)
        self.model = RobotModel(self.spec_robot)  # its own: the payload estimate changes it
        self.n_joints = self.model.n_joints
        self.dq_max = np.asarray(self.spec_robot.velocity_limits)
        self.tau_max_nm = np.asarray(self.spec_robot.torque_limits)
        self.position_limits = np.asarray(self.spec_robot.position_limits)
        self.timing = LoopTiming(control_dt_s, loop_delay_s)
        self.gravity_by_robot = validation.flag("gravity_by_robot", gravity_by_robot)
        self.gains = self.gains_for_timing() if gains is None else gains
        self.check_stable(self.gains)
        q_null = self.spec_robot.q_null if q_null is None else q_null
        self.q_null = validation.per_joint("q_null", q_null, self.n_joints, "a finite angle [rad]", np.isfinite)
        robust = validation.flag("robust", robust)
        self.compensation = Compensation(self.model, self.timing, self.observer_fraction) if robust else None
        # What the robot's own gravity compensation adds: the nominal arm's g(q), without the payload estimate.
        self._robot_gravity = RobotModel(self.spec_robot) if self.gravity_by_robot else None
        self._q_measured: np.ndarray | None = None
        self.deadlines_s: np.ndarray | None = None
        self.limit_margin_rad: np.ndarray | None = None  # set by a plan that keeps a margin to the limits
        self.avoidance: ObstacleAvoidance | None = None
        self._avoidance_built: ObstacleAvoidance | None = None  # kept across scene=None episodes
        if scene is not None:
            self.use_scene(scene)

    @property
    def robust(self) -> bool:
        """Whether the law compensates unmodelled torques."""
        return self.compensation is not None

    def gains_for_timing(self) -> Gains:
        """On the arm the report tuned its gains for (`RobotSpec.report_tuned`), those gains if they are
        stable at this timing; otherwise, on every other arm, for a Cartesian law's pose goals and on the arm
        with its rotor inertia, the gains designed for the timing. The report tuned its gains on the arm
        without rotor inertia: with it, the same N m/rad move its joint loops 1.4-34x slower (the iiwa's
        joint 7: 1.6 instead of 55 rad/s) and leave them underdamped (damping ratio down to 0.07)."""
        tuned_plant = self.spec_robot.report_tuned and not self.spec_robot.with_rotor_inertia
        if tuned_plant and not (self.pose and self.gains_cls is not JointPDGains):
            report = self.gains_cls()
            if is_stable(report, self.model, self.timing):
                return report
        self.timing.check_designable(self.name)
        return self.gains_cls.designed(self.n_joints, self.timing, pose=self.pose)

    def check_stable(self, gains: Gains) -> None:
        """ValueError when `gains` are unstable at this timing (`gains.is_stable`)."""
        if not is_stable(gains, self.model, self.timing):
            raise ValueError(
                f"{self.name}: these gains are unstable at control_freq={1.0 / self.timing.control_dt_s:g} Hz with "
                f"loop_delay_s={self.timing.loop_delay_s:g} (worst loop gain over the workspace above "
                f"{self.timing.stability_bound:.3f} per period, or within its margin); leave the gains at their "
                "defaults to get gains designed for this timing"
            )

    def with_gains(self, **overrides: Any) -> None:
        """Replace fields of the gains (arrays or scalars); ValueError naming unknown fields or unstable gains."""
        known = {f.name for f in fields(self.gains_cls)}
        unknown = set(overrides) - known
        if unknown:
            raise ValueError(f"{self.name}: unknown gains {sorted(unknown)}; known gains: {sorted(known)}")
        chosen = replace(self.gains, **{k: _as_gain(v) for k, v in overrides.items()})
        self.check_stable(chosen)
        self.gains = chosen

    def use_scene(self, scene: Any, floor: bool = True) -> None:
        """Keep clear of `scene`'s obstacles from now on (a `Scene`, its dict, or None: free space); with
        `floor=False` the law runs as written among them (what avoidance buys, measured)."""
        if scene is None:
            self.avoidance = None
            return
        if self._avoidance_built is None:
            self._avoidance_built = ObstacleAvoidance(self.model, scene_from_data(scene), self.timing)
        else:
            self._avoidance_built.use_scene(scene)
        self.avoidance = self._avoidance_built if floor else None

    # ------------------------------------------------------------------------------ the loop
    def reset(
        self, q: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray, tau_before_nm: np.ndarray | None = None
    ) -> None:
        """Plan an episode from q [rad] through `goals` (n_goals, 3) [m], or (n_goals, 7) poses for
        `goal_type="pose"`, reached at `deadlines_s` [s]; `tau_before_nm` is what acts until the first
        command arrives (robust variants, delayed loops)."""
        goals = np.asarray(goals, dtype=np.float64)
        size = 7 if self.pose else 3
        if goals.ndim != 2 or goals.shape[1] != size:
            raise ValueError(
                f"{self.name}: goals must have shape (n_goals, {size}) for goal_type="
                f"{'pose' if self.pose else 'position'!r}, got shape {goals.shape}"
            )
        self.deadlines_s = np.asarray(deadlines_s, dtype=np.float64)
        self.plan(np.asarray(q, dtype=np.float64), goals, self.deadlines_s)
        if self.compensation is not None:
            self.compensation.reset(np.zeros(self.n_joints) if tau_before_nm is None else tau_before_nm)

    def command(self, t_s: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The joint torques [N m] the controller wants at time t_s [s] and state (q [rad], dq [rad/s])."""
        reference, q_law, disturbance_nm = self.reference_at(t_s, q, dq)
        terms = self.terms(reference, q_law, dq, limit_margin_rad=self.limit_margin_rad)
        tau_nm = self.law_function(reference.state, dq, **terms)
        if self.avoidance is not None:
            tau_nm = self.avoidance.torque(q_law, dq, tau_nm, mass=reference.state.mass)
        return self.finish(tau_nm, reference.state, disturbance_nm)

    def reference_at(self, t_s: float, q: np.ndarray, dq: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray | None]:
        """What `command` computes of this arm alone at the measured (q, dq): the `reference` at the law's q
        (the filtered q of a robust variant), that q, and the estimated unmodelled torque [N m] (None
        without the compensation)."""
        if self.deadlines_s is None:
            raise RuntimeError(f"{self.name}: call reset(q, goals, deadlines) before the first torque")
        self._q_measured = q
        if self.compensation is None:
            return self.reference(t_s, q), q, None
        q_law, disturbance_nm = self.compensation.update(q, dq)
        return self.reference(t_s, q_law), q_law, disturbance_nm

    def finish(self, tau_nm: np.ndarray, state: KinematicState, disturbance_nm: np.ndarray | None) -> np.ndarray:
        """The law's torque [N m] less the estimated disturbance, and less g(q) where the robot adds its own
        (one arm's (n,) or N arms' (N, n) rows alike)."""
        if disturbance_nm is not None:
            tau_nm = tau_nm - disturbance_nm
        return tau_nm - state.gravity_nm if self.gravity_by_robot else tau_nm

    def applied(self, tau_nm: np.ndarray) -> None:
        """Tell a robust controller the torque [N m] that acted for its last command (a no-op otherwise)."""
        if self.compensation is None:
            return
        if self._robot_gravity is not None:
            tau_nm = tau_nm + self._robot_gravity.gravity(self._q_measured)
        self.compensation.applied(tau_nm)

    def torque(self, t_s: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """`command`, taking it as applied (within the torque limits): joint torques [N m]."""
        tau_nm = self.command(t_s, q, dq)
        self.applied(np.clip(tau_nm, -self.tau_max_nm, self.tau_max_nm))
        return tau_nm

    # ------------------------------------------------------------------------------ per law
    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        raise NotImplementedError

    def reference(self, t_s: float, q: np.ndarray) -> Any:
        """The state at q and the plan's reference at t_s (a tuple whose first field is the state): the part
        of the law that runs per arm (Pinocchio, the plan's sample)."""
        raise NotImplementedError

    def terms(self, reference: Any, q: np.ndarray, dq: np.ndarray, *, limit_margin_rad: Any) -> dict[str, Any]:
        """The keyword arguments of `law_function` from a `reference` and (q, dq), written over rows: one arm's
        arrays or N arms' stacked ones alike (`baselines.control.batched`), with each arm's limit margin."""
        raise NotImplementedError

    law_function = staticmethod(laws.joint_pd)
    """The law of `baselines.control.laws` this controller evaluates."""

    def reference_ee(self, t_s: float) -> np.ndarray | None:
        """Reference end-effector position [m] at t_s, where the controller has one."""
        return None

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Reference joint positions [rad] and velocities [rad/s] at t_s, where the controller has one."""
        return None


class JointPDOnIK(Controller):
    """PD on inverse kinematics: null-space IK of each goal, quintic joint trajectories between.

    Raises `ValueError` at reset when a goal has no IK solution (out of reach).
    """

    name = "joint_pd_ik"
    gains_cls = JointPDGains

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        waypoints = plan_joint_waypoints(self.model, law=self.name, q0=q0, goals=goals, q_null=self.q_null)
        self.joint_plan = WaypointPlan(np.concatenate([[0.0], deadlines_s]), waypoints)

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        q_des, dq_des, _ = self.joint_plan.sample(t_s)
        return q_des, dq_des

    def reference_ee(self, t_s: float) -> np.ndarray:
        return self.model.fk(self.joint_plan.sample(t_s)[0])

    def reference(self, t_s: float, q: np.ndarray) -> JointReference:
        q_des, dq_des, _ = self.joint_plan.sample(t_s)
        return JointReference(self.model.state(q, jacobian=False, mass=self.gains.inertia_weighted), q_des, dq_des)

    def terms(self, reference: Any, q: np.ndarray, dq: np.ndarray, *, limit_margin_rad: Any) -> dict[str, Any]:
        g = self.gains
        return {
            "q_des": reference.q_des,
            "dq_des": reference.dq_des,
            "kp": g.kp,
            "kd": g.kd,
            "inertia_weighted": g.inertia_weighted,
        }


class CartesianController(Controller):
    """Base of the end-effector laws: a `CartesianPlan` through the goals (the report's straight quintic
    where its posture stays clear of the joint limits) and the null-space posture with it.

    Raises `ValueError` at reset when a goal has no IK solution (out of reach).
    """

    def __init__(self, robot: RobotSpec | str, **options: Any) -> None:
        super().__init__(robot, **options)
        self._posture_speed = POSTURE_SPEED_FRACTION * self.dq_max
        self._speed_fractions: dict[float, np.ndarray] = {}

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        # Without a null space (a pose on a 6-joint arm) the line's posture is the arm's own motion.
        checks_speed = self.gains.tracks_posture or not self.has_null_space
        max_speed = LINE_SPEED_FRACTION * self.dq_max if checks_speed else None

        durations_s = np.diff(np.concatenate([[0.0], deadlines_s]))

        def posture_at(q_from: np.ndarray, k: int) -> np.ndarray:
            # A quintic joint path to it peaks at QUINTIC_PEAK_RATE * travel / duration.
            max_travel_s = JOINT_PATH_SPEED_FRACTION * durations_s[k] / QUINTIC_PEAK_RATE
            return goal_posture(
                self.model,
                law=self.name,
                q_from=q_from,
                goal=goals[k],
                index=k,
                q_null=self.q_null,
                conditioned=True,
                max_travel_s=max_travel_s,
            )

        joint_path_speed = JOINT_PATH_SPEED_FRACTION * self.dq_max if self.pose else None
        self.ee_plan = CartesianPlan(
            self.model, q0, goals, deadlines_s, posture_at, self.q_null, max_speed, joint_path_speed=joint_path_speed
        )
        # A goal may need a joint closer to its limit than the margin (the elbow, for a goal next to
        # the shoulder): there the margin shrinks to half the plan's own clearance.
        clearance = self.spec_robot.limit_clearance_rad(self.ee_plan.joint_waypoints).min(axis=0)
        self.limit_margin_rad = np.minimum(LIMIT_MARGIN_RAD, 0.5 * clearance)

    def reference_ee(self, t_s: float) -> np.ndarray:
        return self.ee_plan.sample_position(t_s)

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        _, _, q_post, dq_post = self.ee_plan.sample(t_s)
        return q_post, dq_post

    @property
    def has_null_space(self) -> bool:
        """Whether the task leaves joints free for a posture: not for a pose on a 6-joint arm."""
        return not (self.pose and self.n_joints <= 6)

    def reference(self, t_s: float, q: np.ndarray) -> TaskReference:
        """The state at q (with M for inertia-weighted gains) and the plan's reference at t_s as a task error
        and velocity: 3-D for position goals, 6-D (position, rotation vector) for pose goals (`laws.task_error`)."""
        mass = self.gains.inertia_weighted
        if not self.pose:
            p_des, pdot_des, q_post, dq_post = self.ee_plan.sample(t_s)
            state = self.model.state(q, mass=mass)
            return TaskReference(state, laws.task_error(state, p_des), pdot_des, q_post, dq_post)
        ref = self.ee_plan.sample_pose(t_s)
        state = self.model.state(q, mass=mass, pose=True)
        xdot_des = np.concatenate((ref.pdot_des, ref.omega_des))
        return TaskReference(
            state, laws.task_error(state, ref.p_des, ref.rotation_des), xdot_des, ref.q_post, ref.dq_post
        )

    def task_terms(self, reference: TaskReference) -> dict[str, Any]:
        """The law's keywords every Cartesian law takes: the plan's task error and velocity, and the gains'
        inertia weighting."""
        return {
            "task_error": reference.task_error,
            "xdot_des": reference.xdot_des,
            "inertia_weighted": self.gains.inertia_weighted,
        }

    def velocity_band(self, q: np.ndarray, speed_fraction: float, limit_margin_rad: np.ndarray) -> laws.VelocityBand:
        """The joint velocities [rad/s] the law keeps to at q: speed_fraction of the limits, and slower
        toward a near position limit, keeping `limit_margin_rad` from it (`laws.velocity_band`)."""
        return laws.velocity_band(
            q,
            position_limits=self.position_limits,
            dq_soft_limit=self._speed_fraction(speed_fraction),
            limit_gain_per_s=LIMIT_GAIN_PER_S,
            margin_rad=limit_margin_rad,
        )

    def _speed_fraction(self, fraction: float) -> np.ndarray:
        """fraction * dq_max [rad/s], computed once per fraction (the laws ask for it at every step)."""
        cached = self._speed_fractions.get(fraction)
        if cached is None:
            cached = self._speed_fractions[fraction] = fraction * self.dq_max
        return cached

    def posture_velocity(self, q: np.ndarray, q_post: np.ndarray, dq_post: np.ndarray) -> np.ndarray:
        """Joint velocity [rad/s] toward the posture: dq_post + POSTURE_GAIN_PER_S (q_post - q), within
        POSTURE_SPEED_FRACTION of the speed limits (a far posture is approached, not rushed) or within
        |dq_post| where the plan itself is faster, and never past the speed limits."""
        limit = np.minimum(np.maximum(self._posture_speed, np.abs(dq_post)), self.dq_max)
        return np.minimum(np.maximum(dq_post + POSTURE_GAIN_PER_S * (q_post - q), -limit), limit)


class ResolvedRate(CartesianController):
    """Resolved-rate end-effector control along the Cartesian plan."""

    name = "resolved_rate"
    gains_cls = ResolvedRateGains
    law_function = staticmethod(laws.resolved_rate)

    def terms(self, reference: Any, q: np.ndarray, dq: np.ndarray, *, limit_margin_rad: Any) -> dict[str, Any]:
        g = self.gains
        q_post, dq_post = reference.q_post, reference.dq_post
        null_velocity = None
        if self.has_null_space:
            null_velocity = laws.limit_avoidance_velocity(
                q,
                position_limits=self.position_limits,
                zone_rad=LIMIT_AVOIDANCE_ZONE_RAD,
                gain_per_s=LIMIT_AVOIDANCE_GAIN_PER_S,
            )
            if g.posture:
                null_velocity = null_velocity + self.posture_velocity(q, q_post, dq_post)
            elif not null_velocity.any():
                null_velocity = None  # every arm away from every limit: the report's law
        brake = None
        if g.speed_gain is not None:
            brake = laws.SpeedBrake(laws.VelocityBand.symmetric(self._speed_fraction(g.brake_fraction)), g.speed_gain)
        return {
            **self.task_terms(reference),
            "task_gain": g.task_gain,
            "kd": g.kd,
            "pinv_damping_m": g.pinv_damping_m,
            "dq_max": self._speed_fraction(g.speed_fraction),
            "null_velocity": null_velocity,
            "band": self.velocity_band(q, g.speed_fraction, limit_margin_rad),
            "brake": brake,
        }


class Impedance(CartesianController):
    """Cartesian impedance with RNEA gravity compensation along the Cartesian plan."""

    name = "impedance"
    gains_cls = ImpedanceGains
    observer_fraction = IMPEDANCE_OBSERVER_FRACTION
    law_function = staticmethod(laws.cartesian_impedance)

    def terms(self, reference: Any, q: np.ndarray, dq: np.ndarray, *, limit_margin_rad: Any) -> dict[str, Any]:
        g = self.gains
        q_post, dq_post = reference.q_post, reference.dq_post
        posture = None
        if g.posture_damping is not None and self.has_null_space:
            posture = laws.PostureTerm(
                self.posture_velocity(q, q_post, dq_post), g.posture_damping, g.projector_damping_m
            )
        return {
            **self.task_terms(reference),
            "stiffness": g.stiffness,
            "cartesian_damping": g.cartesian_damping,
            "joint_damping_gain": g.joint_damping_gain,
            "brake": laws.SpeedBrake(self.velocity_band(q, g.speed_fraction, limit_margin_rad), g.speed_gain),
            "posture": posture,
        }


def _as_gain(value: Any) -> Any:
    if value is None or isinstance(value, (bool, np.bool_)):
        return value
    return np.asarray(value, dtype=np.float64) if np.ndim(value) else float(value)
