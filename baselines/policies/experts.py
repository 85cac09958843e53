"""Markov experts for learning from demonstrations: laws whose action is a function of the observation alone.

The report's three baselines follow a plan made at reset (an IK solution, a quintic in time), so their
action depends on what the observation does not show, and a learner cloned from them cannot match
their labels off their own path (docs/agents.md). `GoalImpedance` has no plan: it pulls
the end effector straight at the active goal with a saturated Cartesian spring,

    tau = g(q) + J^T (K sat(e) - D J dq) + P (k_post (q_post - q) - d_post dq + k_limit push(q)),

e the goal-minus-end-effector vector of the observation, sat(e) = e min(1, e_sat / |e|) (a force of at
most K e_sat, so a terminal end-effector speed near K e_sat / D), P = I - J^# J the null-space
projector, and push(q) [rad] how far each joint is inside a `zone` next to its position limits (away
from the limit). It reaches the goal before each deadline and holds it, so it needs neither the time
nor the goal index: what a learner sees is all it uses.

The law is made for IiwaReachRL-v0, the env a learner trains on: its background damping damps every
joint (the wrist's rotation about the end effector is outside the Cartesian damper's reach) and its action
scale bounds each torque. On the report's env, with neither, the free wrist runs past its speed limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.control.laws import limit_avoidance_velocity
from baselines.control.linalg import null_space_projector
from baselines.policies.env_protocol import unwrapped
from baselines.policies.estimates import CompensationEstimate
from baselines.policies.rate_expert import GoalPostureRate
from iiwa_env import validation


@dataclass(frozen=True)
class GoalImpedanceGains:
    """Gains of `GoalImpedance`, set for IiwaReachRL-v0. The stiffness is what a learner's precision rests
    on: a torque error dtau leaves the end effector about dtau / (K r^2) off (docs/agents.md)."""

    stiffness_npm: float = 1500.0
    """K [N/m], isotropic."""
    error_saturation_m: float = 0.02
    """e_sat [m]: the spring's force stops growing past this distance."""
    damping_nspm: float = 60.0
    """D [N s/m] on the end-effector velocity J dq."""
    posture_stiffness_nmprad: float = 20.0
    """k_post [N m/rad] toward `posture_rad` in the null space."""
    posture_damping_nmsprad: float = 5.0
    """d_post [N m s/rad] in the null space."""
    limit_stiffness_nmprad: float = 50.0
    """k_limit [N m/rad] per radian inside the zone next to a position limit (null space)."""
    limit_zone_rad: float = float(np.deg2rad(15.0))
    """Width of that zone [rad]."""

    def __post_init__(self) -> None:
        for name in ("stiffness_npm", "error_saturation_m", "damping_nspm", "limit_zone_rad"):
            validation.real(name, getattr(self, name), "a number > 0", lambda x: x > 0)
        for name in ("posture_stiffness_nmprad", "posture_damping_nmsprad", "limit_stiffness_nmprad"):
            validation.real(name, getattr(self, name), "a number >= 0", lambda x: x >= 0)


class GoalImpedance:
    """The plan-free Cartesian law of the module docstring, as a policy of an IiwaReach env (flat or
    goal-dict observations; its torques become actions through the env's `actuation`); its gains are set
    for IiwaReachRL-v0's background damping and action scale.

    Args:
        env: the env (wrapped or not) whose observations and actions the policy uses.
        gains: `GoalImpedanceGains` (default: its defaults).
        posture_rad: q_post [rad], (n,) (default: q = 0, the start; on an arm whose range excludes it,
            the middle of each joint's range).
    """

    name = "goal_impedance"
    gains_cls = GoalImpedanceGains

    def __init__(self, env: Any, gains: GoalImpedanceGains | None = None, posture_rad: Any = None) -> None:
        base = unwrapped(env)
        self.model = base.model
        self.obs_layout = base.obs_layout
        self.actuation = base.actuation
        self.gains = GoalImpedanceGains() if gains is None else gains
        lower, upper = np.asarray(base.spec_robot.position_limits, dtype=np.float64)
        self.q_lower_rad, self.q_upper_rad = lower, upper
        n = self.model.n_joints
        if posture_rad is None:
            inside = np.all((lower < 0.0) & (upper > 0.0))
            posture_rad = np.zeros(n) if inside else 0.5 * (lower + upper)
        self.posture_rad = validation.per_joint("posture_rad", posture_rad, n, "a finite angle", np.isfinite)

    def reset(self, obs: Any, info: dict) -> None:
        """Nothing to plan: the law reads everything from each observation."""

    def limit_push_rad(self, q: np.ndarray) -> np.ndarray:
        """How far each joint is inside the zone next to its lower (positive) or upper (negative) limit [rad]."""
        limits = (self.q_lower_rad, self.q_upper_rad)
        return limit_avoidance_velocity(q, position_limits=limits, zone_rad=self.gains.limit_zone_rad, gain_per_s=1.0)

    def task_force_n(self, e_world_goal_m: np.ndarray, v_world_ee_mps: np.ndarray) -> np.ndarray:
        """K sat(e) - D v [N]: the saturated spring toward the goal and the damper on the end effector."""
        g = self.gains
        distance_m = float(np.linalg.norm(e_world_goal_m))
        reach = 1.0 if distance_m <= g.error_saturation_m else g.error_saturation_m / distance_m
        return g.stiffness_npm * reach * e_world_goal_m - g.damping_nspm * v_world_ee_mps

    def motion_torques(self, q: np.ndarray, dq: np.ndarray, e_world_goal_m: np.ndarray) -> np.ndarray:
        """The law's torque without g(q) [N m]: the task spring-damper and the null-space terms."""
        g = self.gains
        jac = self.model.jacobian(q)
        null_torque = (
            g.posture_stiffness_nmprad * (self.posture_rad - q)
            - g.posture_damping_nmsprad * dq
            + g.limit_stiffness_nmprad * self.limit_push_rad(q)
        )
        task = jac.T @ self.task_force_n(e_world_goal_m, jac @ dq)
        return task + null_space_projector(jac).T @ null_torque

    def torques(self, q: np.ndarray, dq: np.ndarray, e_world_goal_m: np.ndarray) -> np.ndarray:
        """The applied torque the law wants at (q [rad], dq [rad/s]) with the goal at e [m] from the end effector."""
        return self.model.gravity(q) + self.motion_torques(q, dq, e_world_goal_m)

    def __call__(self, obs: Any) -> np.ndarray:
        parts = self.obs_layout.unpack(obs)
        return self.actuation.action(self.torques(parts.q, parts.dq, parts.e_world_goal), parts.q, parts.dq)


@dataclass(frozen=True)
class RobustGoalImpedanceGains(GoalImpedanceGains):
    """Gains of `RobustGoalImpedance`, set for IiwaReachRL-v0 at 1 kHz with full-range torque actions and no
    background torques (`control_freq=1000, action_scale=1.0, gravity_compensation=False,
    background_damping=0`). The joint damping stands in for the RL env's background damping,
    which that env leaves out; the null-space damping is off, since on the light wrist (joint 7) any
    d_post above about 2 M_77 / dt is unstable at 1 kHz."""

    stiffness_npm: float = 3000.0
    error_saturation_m: float = 0.02
    damping_nspm: float = 100.0
    posture_damping_nmsprad: float = 0.0
    joint_damping_nmsprad: tuple[float, ...] = (6.0, 10.0, 2.0, 6.0, 1.0, 0.7, 0.1)
    """D_j [N m s/rad] per joint on dq: what keeps the wrist within its speed limits."""
    loop_delay_s: float = 0.003
    """The loop delay the compensation estimate designs for [s]: the largest the env may have."""

    def __post_init__(self) -> None:
        super().__post_init__()
        validation.real("loop_delay_s", self.loop_delay_s, "a delay in seconds in [0, 1]", lambda x: 0 <= x <= 1)


class RobustGoalImpedance(GoalImpedance):
    """`GoalImpedance` that holds an unknown payload and friction: its gravity term is the compensation
    estimate's (`baselines.policies.estimates`), and it damps every joint,

        tau = (g_hat(q) - r) + J^T (K sat(e) - D J dq) + P (k_post (q_post - q) + k_limit push(q)) - D_j dq.

    Its action is a function of the observation and of the estimate, which is state of the episode: a learner
    that imitates it is given the estimate (the `robust_terms` feature, which then shares its estimate with
    the expert, `estimate=`).

    Args:
        env: the env (wrapped or not); its actuation must add no background torques.
        gains: `RobustGoalImpedanceGains` (default: its defaults).
        posture_rad: as for `GoalImpedance`.
        estimate: a `CompensationEstimate` someone else updates (`update`, `applied`) at every step; by
            default the expert keeps its own, updated from its observations and its own actions.
    """

    name = "robust_goal_impedance"
    gains_cls = RobustGoalImpedanceGains

    def __init__(
        self,
        env: Any,
        gains: RobustGoalImpedanceGains | None = None,
        posture_rad: Any = None,
        estimate: CompensationEstimate | None = None,
    ) -> None:
        super().__init__(env, RobustGoalImpedanceGains() if gains is None else gains, posture_rad)
        n = self.model.n_joints
        self.joint_damping_nmsprad = validation.per_joint(
            "joint_damping_nmsprad", self.gains.joint_damping_nmsprad, n, ">= 0 N m s/rad", lambda x: x >= 0
        )
        self.owns_estimate = estimate is None
        self.estimate = CompensationEstimate(env, self.gains.loop_delay_s) if estimate is None else estimate

    def reset(self, obs: Any, info: dict) -> None:
        """A new episode: its own estimate starts again (a shared one is reset by its owner)."""
        if self.owns_estimate:
            self.estimate.reset()

    def torques(self, q: np.ndarray, dq: np.ndarray, e_world_goal_m: np.ndarray) -> np.ndarray:
        """The applied torque the law wants [N m], with the estimate's compensation at its last update."""
        return self.estimate.torque_nm + self.motion_torques(q, dq, e_world_goal_m) - self.joint_damping_nmsprad * dq

    def __call__(self, obs: Any) -> np.ndarray:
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
