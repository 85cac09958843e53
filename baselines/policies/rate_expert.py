"""A Markov expert for goals whose IK branch matters (pose goals): joint-speed commands through the RL env's
background damping, toward an IK solution of the observed goal and, near it, along the task error.

On IiwaReachRL-v0 the applied torque is g(q) - D dq + (policy torque), D the background damping, so a
policy torque D dq_cmd drives each joint's speed to dq_cmd within its time constant M_jj / D_j (2-80 ms).
`GoalPostureRate` commands

    dq_joint = clip(k (q*(goal) - q), +-s v_max),      k_j = min(k_max, D_j / (4 zeta^2 M_jj(q))),
    dq_task  = clip(J# K_x [e; r] + (I - J# J) k (q* - q), +-s v_max),
    dq_cmd   = (1 - w) dq_joint + w dq_task,            w = clip(2 - max(|e| / near_m, |r| / near_rad), 0, 1),

q*(goal) the IK solution `controllers.goal_posture` plans to from the arm's start (5 deg inside the limits;
a function of the goal alone, memoised per goal), k_j the gain that gives joint j's speed loop the damping
ratio zeta, J# the damped pseudo-inverse of the task Jacobian (6-D for pose goals, 3-D for points), e and
r the observation's position and orientation errors. Far from the goal the arm moves along the straight
joint path to q*, which stays inside the limit box (a Cartesian pull follows the task-space gradient and
ran 17 of 20 random pose goals into a joint limit or past the deadline); within near_m / near_rad the
command follows the task error, which a learner reads directly from its observation. The action is
D dq_cmd / action scale: a function of the observation that does not depend on dq.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.control.linalg import damped_least_squares
from baselines.policies.env_protocol import unwrapped
from baselines.policies.goal_postures import ChainedGoalPostures, GoalPostures, observed_goal
from iiwa_env import validation


@dataclass(frozen=True)
class GoalPostureRateGains:
    """Gains of `GoalPostureRate`, set for IiwaReachRL-v0."""

    speed_fraction: float = 0.6
    """s: the commanded joint speeds stay within this fraction of the limits."""
    damping_ratio: float = 1.0
    """zeta of each joint's speed loop through the background damping."""
    joint_rate_cap_per_s: float = 10.0
    """k_max [1/s]: the joint gain's cap (light wrist joints would otherwise get hundreds)."""
    task_rate_per_s: float = 5.0
    """K_x [1/s]: the task error's decay rate near the goal."""
    near_m: float = 0.05
    """Position error [m] within which the task command takes over (fully at half of it)."""
    near_rad: float = 0.3
    """Orientation error [rad] within which the task command takes over (fully at half of it)."""
    task_damping_sq: float = 1e-4
    """lambda^2 of the damped pseudo-inverse J# = J^T (J J^T + lambda^2 I)^-1."""
    chained: bool = False
    """q*(goal) of each goal solved from the previous goal's (`ChainedGoalPostures`) instead of from the start
    posture (`GoalPostures`), on a branch the leg leaves time to reach."""

    def __post_init__(self) -> None:
        validation.real("speed_fraction", self.speed_fraction, "a number in (0, 1]", lambda x: 0 < x <= 1)
        for name in ("damping_ratio", "joint_rate_cap_per_s", "task_rate_per_s", "near_m", "near_rad"):
            validation.real(name, getattr(self, name), "a number > 0", lambda x: x > 0)
        validation.real("task_damping_sq", self.task_damping_sq, "a number >= 0", lambda x: x >= 0)


class GoalPostureRate:
    """The expert of the module docstring, as a policy of an IiwaReach env with background damping on
    every joint (IiwaReachRL-v0); position or pose goals, flat or goal-dict observations.

    Args:
        env: the env (wrapped or not) whose observations and actions the policy uses.
        gains: `GoalPostureRateGains` (default: its defaults).

    Raises `ValueError` naming `env` when a joint has no background damping.
    """

    name = "goal_posture_rate"
    gains_cls = GoalPostureRateGains

    def __init__(self, env: Any, gains: GoalPostureRateGains | None = None) -> None:
        base = unwrapped(env)
        damping = np.asarray(base.actuation.background_damping_nms, dtype=np.float64) * np.ones(base.model.n_joints)
        if not np.all(damping > 0):
            raise ValueError(f"env must have background damping on every joint, got {damping.tolist()} N m s/rad")
        self.model, self.obs_layout, self.actuation = base.model, base.obs_layout, base.actuation
        self.spec_robot = base.spec_robot
        self.gains = GoalPostureRateGains() if gains is None else gains
        self.background_damping_nms = damping
        self.max_speed_radps = self.gains.speed_fraction * self.spec_robot.velocity_limits
        postures = ChainedGoalPostures if self.gains.chained else GoalPostures
        self.goal_postures = postures(self.model, self.spec_robot, law=self.name)
        """q*(goal) [rad]: the IK solution of the observed goal (`gains.chained`: from the previous goal's)."""

    def reset(self, obs: Any, info: dict) -> None:
        """A new episode: a chain of goal postures starts again; the law reads the rest from each observation."""
        self.goal_postures.reset()

    def speed_command(self, q: np.ndarray, *, q_goal: np.ndarray, task_error: np.ndarray) -> np.ndarray:
        """dq_cmd [rad/s] at q toward q_goal [rad], with the task error [e; r] (m, rad) or e (m)."""
        g = self.gains
        pose = task_error.shape[0] == 6
        state = self.model.state(q, mass=True, pose=pose)  # M(q) and the task Jacobian from one call
        inertia = np.diag(state.mass)
        rate = np.minimum(self.background_damping_nms / (4.0 * g.damping_ratio**2 * inertia), g.joint_rate_cap_per_s)
        toward_goal = rate * (q_goal - q)
        dq_joint = np.clip(toward_goal, -self.max_speed_radps, self.max_speed_radps)
        distance = np.linalg.norm(task_error[:3]) / g.near_m
        if pose:
            distance = max(distance, np.linalg.norm(task_error[3:]) / g.near_rad)
        weight = float(np.clip(2.0 - distance, 0.0, 1.0))
        if weight == 0.0:
            return dq_joint
        jac = state.jac
        task = damped_least_squares(jac, g.task_rate_per_s * task_error, g.task_damping_sq)
        null = toward_goal - damped_least_squares(jac, jac @ toward_goal, g.task_damping_sq)
        dq_task = np.clip(task + null, -self.max_speed_radps, self.max_speed_radps)
        return (1.0 - weight) * dq_joint + weight * dq_task

    def __call__(self, obs: Any) -> np.ndarray:
        parts = self.obs_layout.unpack(obs)
        if parts.quat_world_goal is None:
            task_error = parts.e_world_goal
        else:
            task_error = np.concatenate([parts.e_world_goal, parts.r_world_goal])
        goal = observed_goal(parts)
        q_goal = self.goal_postures(goal, parts.time_left_s)
        dq_cmd = self.speed_command(parts.q, q_goal=q_goal, task_error=np.asarray(task_error, dtype=np.float64))
        # On top of the env's own g(q) - D dq, a policy torque D dq_cmd settles each joint at dq_cmd.
        return self.actuation.policy_action(self.background_damping_nms * dq_cmd)
