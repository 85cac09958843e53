"""Markov experts for learning from demonstrations: laws whose action is a function of the observation alone
(and, for the robust one, of its compensation estimate), bound to an IiwaReach env.

The laws are env-free, in `baselines.control.experts` (their maths there); each class here is its law read from
the env's observations and turned into actions by the env's `actuation`: `GoalImpedance` (the saturated
Cartesian spring), `RobustGoalImpedance` (the same on a payload and friction estimate) and, in
`baselines.policies.rate_expert`, `GoalPostureRate` (joint-speed commands toward a goal posture).
"""

from __future__ import annotations

from typing import Any

from baselines.control.experts import (
    GoalImpedanceGains,
    GoalImpedanceLaw,
    RobustGoalImpedanceGains,
    RobustGoalImpedanceLaw,
)
from baselines.policies.env_protocol import unwrapped
from baselines.policies.estimates import CompensationEstimate
from baselines.policies.rate_expert import GoalPostureRate

__all__ = ["EXPERTS", "GoalImpedance", "GoalImpedanceGains", "RobustGoalImpedance", "RobustGoalImpedanceGains"]


class GoalImpedance(GoalImpedanceLaw):
    """`GoalImpedanceLaw` as a policy of an IiwaReach env (flat or goal-dict observations; its torques become
    actions through the env's `actuation`); its gains are set for IiwaReachRL-v0's background damping and
    action scale.

    Args:
        env: the env (wrapped or not) whose observations and actions the policy uses.
        gains: `GoalImpedanceGains` (default: its defaults).
        posture_rad: q_post [rad], (n,) (default: as `GoalImpedanceLaw`'s).
    """

    name = "goal_impedance"

    def __init__(self, env: Any, gains: GoalImpedanceGains | None = None, posture_rad: Any = None) -> None:
        base = unwrapped(env)
        super().__init__(base.model, gains, posture_rad)
        self.obs_layout = base.obs_layout
        self.actuation = base.actuation

    def reset(self, obs: Any, info: dict) -> None:
        """Nothing to plan: the law reads everything from each observation."""

    def __call__(self, obs: Any) -> Any:
        parts = self.obs_layout.unpack(obs)
        return self.actuation.action(self.torques(parts.q, parts.dq, parts.e_world_goal), parts.q, parts.dq)


class RobustGoalImpedance(GoalImpedance, RobustGoalImpedanceLaw):
    """`RobustGoalImpedanceLaw` as a policy, on the compensation estimate of its observations
    (`baselines.policies.estimates`). Its action is a function of the observation and of the estimate, which is
    state of the episode: a learner that imitates it is given the estimate (the `robust_terms` feature, which
    then shares its estimate with the expert, `estimate=`).

    Args:
        env: the env (wrapped or not); its actuation must add no background torques.
        gains: `RobustGoalImpedanceGains` (default: its defaults).
        posture_rad: as for `GoalImpedance`.
        estimate: a `CompensationEstimate` someone else updates (`update`, `applied`) at every step; by
            default the expert keeps its own, updated from its observations and its own actions.
    """

    name = "robust_goal_impedance"

    def __init__(
        self,
        env: Any,
        gains: RobustGoalImpedanceGains | None = None,
        posture_rad: Any = None,
        estimate: CompensationEstimate | None = None,
    ) -> None:
        super().__init__(env, gains, posture_rad)
        self.owns_estimate = estimate is None
        self.estimate = CompensationEstimate(env, self.gains.loop_delay_s) if estimate is None else estimate

    def reset(self, obs: Any, info: dict) -> None:
        """A new episode: its own estimate starts again (a shared one is reset by its owner)."""
        if self.owns_estimate:
            self.estimate.reset()

    def torques(self, q: Any, dq: Any, e_world_goal_m: Any) -> Any:
        """The applied torque the law wants [N m], with the estimate's compensation at its last update."""
        return self.compensated_torques(q, dq, e_world_goal_m, self.estimate.torque_nm)

    def __call__(self, obs: Any) -> Any:
        if self.owns_estimate:
            self.estimate.update(obs)
        action = super().__call__(obs)
        if self.owns_estimate:
            self.estimate.applied(action)
        return action


EXPERTS: dict[str, type] = {
    GoalImpedance.name: GoalImpedance,
    RobustGoalImpedance.name: RobustGoalImpedance,
    GoalPostureRate.name: GoalPostureRate,
}
"""Experts for `baselines.learning.dagger` beside the scripted baselines of `baselines.policies.scripted.POLICIES`."""
