"""The Markov experts' laws, env-free: torques and joint-speed commands as functions of the arm's state and the
task error, on a `RobotModel` (`baselines.policies.experts` binds them to an env's observations and actions).

**GoalImpedanceLaw.** The report's three baselines follow a plan made at reset (an IK solution, a quintic in
time), so their action depends on what an observation does not show, and a learner cloned from them cannot match
their labels off their own path (docs/agents.md). This law has no plan: it pulls the end effector straight at the
goal with a saturated Cartesian spring,

    tau = g(q) + J^T (K sat(e) - D J dq) + P (k_post (q_post - q) - d_post dq + k_limit push(q)),

e the goal-minus-end-effector vector [m], sat(e) = e min(1, e_sat / |e|) (a force of at most K e_sat, so a
terminal end-effector speed near K e_sat / D), P = I - J^# J the null-space projector, and push(q) [rad] how far
each joint is inside a `zone` next to its position limits (away from the limit). It reaches the goal before each
deadline and holds it, so it needs neither the time nor the goal index. Its gains are made for IiwaReachRL-v0,
whose background damping damps every joint (the wrist's rotation about the end effector is outside the Cartesian
damper's reach) and whose action scale bounds each torque; on the report's env, with neither, the free wrist runs
past its speed limits.

**RobustGoalImpedanceLaw** holds an unknown payload and friction: its gravity term is a compensation estimate
tau_comp = g_hat(q) - r given at each call (`baselines.policies.estimates`), and it damps every joint,

    tau = tau_comp + J^T (K sat(e) - D J dq) + P (k_post (q_post - q) + k_limit push(q)) - D_j dq.

**GoalPostureRateLaw** is for goals whose IK branch matters (pose goals): joint-speed commands through the RL
env's background damping D. There the applied torque is g(q) - D dq + (policy torque), so a policy torque
D dq_cmd drives each joint's speed to dq_cmd within its time constant M_jj / D_j (2-80 ms). It commands

    dq_joint = clip(k (q* - q), +-s v_max),           k_j = min(k_max, D_j / (4 zeta^2 M_jj(q))),
    dq_task  = clip(J# K_x [e; r] + (I - J# J) k (q* - q), +-s v_max),
    dq_cmd   = (1 - w) dq_joint + w dq_task,          w = clip(2 - max(|e| / near_m, |r| / near_rad), 0, 1),

q* an IK solution of the goal (the binding's), k_j the gain that gives joint j's speed loop the damping ratio zeta,
J# the damped pseudo-inverse of the task Jacobian (6-D for pose goals, 3-D for points), e and r the position and
orientation errors. Far from the goal the arm moves along the straight joint path to q*, which stays inside the
limit box (a Cartesian pull follows the task-space gradient and ran 17 of 20 random pose goals into a joint limit
or past the deadline); within near_m / near_rad the command follows the task error. It does not depend on dq.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.control.laws import limit_avoidance_velocity
from baselines.control.linalg import damped_least_squares, null_space_projector
from iiwa_env import validation
from iiwa_env.robots import RobotModel


@dataclass(frozen=True)
class GoalImpedanceGains:
    """Gains of `GoalImpedanceLaw`, set for IiwaReachRL-v0. The stiffness is what a learner's precision rests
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


class GoalImpedanceLaw:
    """The saturated spring of the module docstring on `model`'s arm.

    Args:
        model: the arm's model.
        gains: `GoalImpedanceGains` (default: its defaults).
        posture_rad: q_post [rad], (n,) (default: q = 0, the start; on an arm whose range excludes it, the
            middle of each joint's range).
    """

    gains_cls: type = GoalImpedanceGains

    def __init__(self, model: RobotModel, gains: GoalImpedanceGains | None = None, posture_rad: object = None) -> None:
        self.model = model
        self.gains = self.gains_cls() if gains is None else gains
        lower, upper = np.asarray(model.spec.position_limits, dtype=np.float64)
        self.q_lower_rad, self.q_upper_rad = lower, upper
        n = model.n_joints
        if posture_rad is None:
            inside = np.all((lower < 0.0) & (upper > 0.0))
            posture_rad = np.zeros(n) if inside else 0.5 * (lower + upper)
        self.posture_rad = validation.per_joint("posture_rad", posture_rad, n, "a finite angle", np.isfinite)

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


@dataclass(frozen=True)
class RobustGoalImpedanceGains(GoalImpedanceGains):
    """Gains of `RobustGoalImpedanceLaw`, set for IiwaReachRL-v0 at 1 kHz with full-range torque actions and no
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


class RobustGoalImpedanceLaw(GoalImpedanceLaw):
    """The robust law of the module docstring: `GoalImpedanceLaw` on a given compensation, with joint damping.

    Args: as for `GoalImpedanceLaw`, with `RobustGoalImpedanceGains` (ValueError naming `joint_damping_nmsprad`
    unless it has one damping >= 0 per joint).
    """

    gains_cls: type = RobustGoalImpedanceGains

    def __init__(
        self, model: RobotModel, gains: RobustGoalImpedanceGains | None = None, posture_rad: object = None
    ) -> None:
        super().__init__(model, gains, posture_rad)
        damping = self.gains.joint_damping_nmsprad
        self.joint_damping_nmsprad = validation.per_joint(
            "joint_damping_nmsprad", damping, model.n_joints, ">= 0 N m s/rad", lambda x: x >= 0
        )

    def compensated_torques(
        self, q: np.ndarray, dq: np.ndarray, e_world_goal_m: np.ndarray, compensation_nm: np.ndarray
    ) -> np.ndarray:
        """The applied torque [N m] with `compensation_nm` (tau_comp) in place of g(q)."""
        return compensation_nm + self.motion_torques(q, dq, e_world_goal_m) - self.joint_damping_nmsprad * dq


@dataclass(frozen=True)
class GoalPostureRateGains:
    """Gains of `GoalPostureRateLaw`, set for IiwaReachRL-v0."""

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


class GoalPostureRateLaw:
    """The joint-speed command of the module docstring on `model`'s arm, through a background damping.

    Args:
        model: the arm's model.
        background_damping_nms: D [N m s/rad], one per joint (or one for all), each > 0.
        gains: `GoalPostureRateGains` (default: its defaults).

    Raises `ValueError` naming `background_damping_nms` when a joint has none.
    """

    gains_cls: type = GoalPostureRateGains

    def __init__(
        self, model: RobotModel, background_damping_nms: object, gains: GoalPostureRateGains | None = None
    ) -> None:
        damping = np.asarray(background_damping_nms, dtype=np.float64) * np.ones(model.n_joints)
        if not np.all(damping > 0):
            raise ValueError(
                f"background_damping_nms must be > 0 on every joint (the env's background damping), "
                f"got {damping.tolist()} N m s/rad"
            )
        self.model = model
        self.gains = self.gains_cls() if gains is None else gains
        self.background_damping_nms = damping
        self.max_speed_radps = self.gains.speed_fraction * model.spec.velocity_limits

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
