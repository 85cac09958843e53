"""`GoalPostureRate`: the joint-speed expert (`baselines.control.experts.GoalPostureRateLaw`, its maths there) as a
policy of an IiwaReach env with background damping on every joint (IiwaReachRL-v0).

Its goal posture q*(goal) is the IK solution `controllers.goal_posture` plans to from the arm's start (5 deg inside
the limits; a function of the goal alone, memoised per goal; with `chained=True` each goal's from the previous
goal's), and its task error the observation's [e; r]; its action is D dq_cmd / action scale, on top of the env's
own g(q) - D dq.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control.experts import GoalPostureRateGains, GoalPostureRateLaw
from baselines.policies.env_protocol import unwrapped
from baselines.policies.goal_postures import ChainedGoalPostures, GoalPostures, observed_goal

__all__ = ["GoalPostureRate", "GoalPostureRateGains"]


class GoalPostureRate(GoalPostureRateLaw):
    """The expert of the module docstring; position or pose goals, flat or goal-dict observations.

    Args:
        env: the env (wrapped or not) whose observations and actions the policy uses.
        gains: `GoalPostureRateGains` (default: its defaults).

    Raises `ValueError` naming `env` when a joint has no background damping.
    """

    name = "goal_posture_rate"

    def __init__(self, env: Any, gains: GoalPostureRateGains | None = None) -> None:
        base = unwrapped(env)
        try:
            super().__init__(base.model, base.actuation.background_damping_nms, gains)
        except ValueError as error:  # the law's check of the damping, said of the env it came from
            raise ValueError(f"env must have background damping on every joint: {error}") from None
        self.obs_layout, self.actuation = base.obs_layout, base.actuation
        self.spec_robot = base.spec_robot
        postures = ChainedGoalPostures if self.gains.chained else GoalPostures
        self.goal_postures = postures(self.model, self.spec_robot, law=self.name)
        """q*(goal) [rad]: the IK solution of the observed goal (`gains.chained`: from the previous goal's)."""

    def reset(self, obs: Any, info: dict) -> None:
        """A new episode: a chain of goal postures starts again; the law reads the rest from each observation."""
        self.goal_postures.reset()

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
