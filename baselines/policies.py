"""Scripted policies: plan once at reset from the env's task, call a controller at every step.

A policy is a callable `policy(obs) -> action` with actions in [-1, 1]^n (torques over the
datasheet limits), plus `reset(obs, info)` to plan. The time of an observation comes from the
observation itself (deadline of the active goal minus the time left to it), so a policy holds no
clock of its own and works under any wrapper that keeps the observation.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from baselines import controllers
from baselines.env_protocol import ReachEnv, unwrapped
from baselines.ik import solve_ik
from baselines.trajectory import WaypointPlan
from iiwa_env.robot import RobotModel

REPORT_NULL_POSTURE = (1.0, 1.0, -1.0, -1.0, 1.0, 1.0, 1.0)
"""The report's null-space posture q_null [rad] (7 values; the report's text lists 6 by a typo)."""

IIWA_VELOCITY_GAINS_NMS = (15.0, 250.0, 5.0, 40.0, 2.0, 2.3, 0.27)
"""Joint velocity gains of the iiwa [N m s/rad]: 0.3 / (dt max M^-1_ii) at dt = 1 ms, with the largest
inverse inertia of each joint over the workspace (at the straight-up q = 0, where joints 1, 3, 5, 7
are coaxial and light), so that the spectral radius of dt M^-1 kd stays below 0.6 everywhere:
stable at 1 kHz with margin. Higher damping on the wrist diverges from q = 0 (measured)."""


def _velocity_gains() -> np.ndarray:
    return np.array(IIWA_VELOCITY_GAINS_NMS)


@dataclass(frozen=True)
class JointPDGains:
    """Gains of `joint_pd_ik`: stiffness kp [N m/rad] and velocity gain kd [N m s/rad] per joint
    (`IIWA_VELOCITY_GAINS_NMS`). kp gives tens of rad/s of bandwidth."""

    kp: np.ndarray = field(default_factory=lambda: np.array([600.0, 1500.0, 200.0, 500.0, 30.0, 30.0, 3.0]))
    kd: np.ndarray = field(default_factory=_velocity_gains)


@dataclass(frozen=True)
class ResolvedRateGains:
    """Gains of `resolved_rate`: end-effector gain [1/s], joint velocity gains [N m s/rad]
    (`IIWA_VELOCITY_GAINS_NMS`), the pseudo-inverse's Tikhonov damping [m], and the fraction of the
    joint speed limits that the desired joint velocities are scaled to stay within."""

    task_gain: float = 20.0
    kd: np.ndarray = field(default_factory=_velocity_gains)
    pinv_damping_m: float = 0.01
    speed_fraction: float = 0.8


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains of `impedance`: stiffness K [N/m] and Cartesian damping D [N s/m] per axis, the
    report's joint damping gain [N m s/rad], and a joint speed brake: above speed_fraction of a
    joint's speed limit, a torque speed_gain * excess [N m s/rad] opposes the motion (speed_gain = 0
    gives the report's controller). Without the brake the wrist (joint 6, 0.009 kg m^2) takes the
    end effector's first motion out of the singular straight-up start and ran at 1.4x its speed
    limit on the report's goals, 3.5x on random goals; speed_gain is twice the stable velocity gain
    of `IIWA_VELOCITY_GAINS_NMS` (3.5x for joint 6, still under its 1 kHz bound) and acts only above
    the threshold."""

    stiffness: np.ndarray = field(default_factory=lambda: np.full(3, 3000.0))
    cartesian_damping: np.ndarray = field(default_factory=lambda: np.full(3, 300.0))
    joint_damping_gain: float | np.ndarray = 0.1
    speed_fraction: float = 0.5
    speed_gain: np.ndarray = field(default_factory=lambda: np.array([30.0, 500.0, 10.0, 80.0, 4.0, 8.0, 0.54]))


class ScriptedPolicy:
    """Base of the scripted policies: reads observations through the env's `obs_layout` and turns
    its torques into actions through the env's `actuation` (which takes out whatever background
    torques the env adds, so the gains see the bare arm).

    Args:
        env: an `IiwaReachEnv`, wrapped or not.
        gains: an instance of the subclass's `gains_cls` (default: its defaults).
    """

    name = "scripted"
    gains_cls: type = object

    def __init__(self, env: Any, gains: Any = None) -> None:
        self.gains = gains if gains is not None else self.gains_cls()
        base: ReachEnv = unwrapped(env)
        self.model: RobotModel = base.model
        self.n_joints = self.model.n_joints
        self.obs_layout = base.obs_layout
        self.actuation = base.actuation
        self.dq_max = np.asarray(base.spec_robot.velocity_limits)
        self.deadlines_s: np.ndarray | None = None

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
        q, _, _ = self.split(obs)
        self.plan(q, np.asarray(info["goals"], dtype=np.float64), self.deadlines_s)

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
        return self.actuation.action(self.torques(q, dq, t_s), q, dq)


class JointPDOnIK(ScriptedPolicy):
    """PD on inverse kinematics: null-space IK of each goal, quintic joint trajectories between.

    Raises `ValueError` at reset when a goal has no IK solution (out of reach).
    """

    name = "joint_pd_ik"
    gains_cls = JointPDGains

    def __init__(self, env: Any, gains: JointPDGains | None = None, q_null: Any = REPORT_NULL_POSTURE) -> None:
        super().__init__(env, gains)
        self.q_null = np.asarray(q_null, dtype=np.float64)
        self.joint_plan: WaypointPlan | None = None

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        waypoints = [q0]
        for i, goal in enumerate(goals):
            result = solve_ik(self.model, goal, q_init=waypoints[-1], q_null=self.q_null)
            if not result.converged:
                raise ValueError(
                    f"{self.name}: goal {i} {goal.tolist()} is unreachable: the closest IK solution "
                    f"is {result.error:.4f} m away"
                )
            waypoints.append(result.q)
        self.joint_plan = WaypointPlan(np.concatenate([[0.0], deadlines_s]), np.array(waypoints))

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        q_des, dq_des, _ = self.joint_plan.sample(t_s)
        return q_des, dq_des

    def reference_ee(self, t_s: float) -> np.ndarray:
        return self.model.fk(self.joint_plan.sample(t_s)[0])

    def torques(self, q: np.ndarray, dq: np.ndarray, t_s: float) -> np.ndarray:
        q_des, dq_des, _ = self.joint_plan.sample(t_s)
        return controllers.joint_pd(self.model, q, dq, q_des, dq_des, self.gains.kp, self.gains.kd)


class CartesianPolicy(ScriptedPolicy):
    """Base of the end-effector policies: a quintic in Cartesian space through the goals."""

    def __init__(self, env: Any, gains: Any = None) -> None:
        super().__init__(env, gains)
        self.ee_plan: WaypointPlan | None = None

    def plan(self, q0: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray) -> None:
        points = np.vstack([self.model.fk(q0), goals])
        self.ee_plan = WaypointPlan(np.concatenate([[0.0], deadlines_s]), points)

    def reference_ee(self, t_s: float) -> np.ndarray:
        return self.ee_plan.sample(t_s)[0]


class ResolvedRate(CartesianPolicy):
    """Resolved-rate end-effector control along the Cartesian quintic."""

    name = "resolved_rate"
    gains_cls = ResolvedRateGains

    def torques(self, q: np.ndarray, dq: np.ndarray, t_s: float) -> np.ndarray:
        p_des, pdot_des, _ = self.ee_plan.sample(t_s)
        g = self.gains
        return controllers.resolved_rate(
            self.model, q, dq, p_des, pdot_des, g.task_gain, g.kd, g.pinv_damping_m, g.speed_fraction * self.dq_max
        )


class Impedance(CartesianPolicy):
    """Cartesian impedance control with RNEA gravity compensation along the Cartesian quintic."""

    name = "impedance"
    gains_cls = ImpedanceGains

    def torques(self, q: np.ndarray, dq: np.ndarray, t_s: float) -> np.ndarray:
        p_des, pdot_des, _ = self.ee_plan.sample(t_s)
        g = self.gains
        return controllers.cartesian_impedance(
            self.model,
            q,
            dq,
            p_des,
            pdot_des,
            g.stiffness,
            g.cartesian_damping,
            g.joint_damping_gain,
            g.speed_fraction * self.dq_max,
            g.speed_gain,
        )


POLICIES: dict[str, type[ScriptedPolicy]] = {cls.name: cls for cls in (JointPDOnIK, ResolvedRate, Impedance)}


def make_policy(name: str, env: Any, **gains: Any) -> ScriptedPolicy:
    """A scripted policy by name ("joint_pd_ik", "resolved_rate", "impedance"), with optional
    gains overriding the defaults of its gains class (e.g. `kp=[...]`, `stiffness=[...]`)."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; known policies: {', '.join(POLICIES)}")
    policy_cls = POLICIES[name]
    gains_cls = policy_cls.gains_cls
    known = {f.name for f in fields(gains_cls)}
    unknown = set(gains) - known
    if unknown:
        raise ValueError(f"{name}: unknown gains {sorted(unknown)}; known gains: {sorted(known)}")
    converted = {k: np.asarray(v, dtype=np.float64) if np.ndim(v) else float(v) for k, v in gains.items()}
    return policy_cls(env, gains=gains_cls(**converted))
