"""Observation features a learner may be given beside the env's observation: fixed functions of it (and, for
one, of the episode so far), not learned.

`GoalPostureOffset` appends q*(goal) - q [rad], n numbers: how far each joint is from the IK solution that
`controllers.goal_posture` plans to for the observed goal (from the arm's start posture, so a function of
the goal alone). `goal_posture_rate` moves along exactly that offset far from a pose goal; without it in
its input, a network has to learn the pose IK of the whole workspace, branch changes included
(docs/agents.md). The IK is solved once per goal and memoised (`goal_postures.GoalPostures`).
`ChainedGoalPostureOffset` is the same offset to the IK chain of `goal_postures.ChainedGoalPostures` (each
goal's solution from the previous one's), so it is episodic (`Feature.episodic`).

`JacobianError` appends J(q)^T e_hat and J(q)^T J(q) dq, 2n numbers: the joint-space images of the
saturated goal error and of the end-effector velocity, the two terms a Cartesian spring-damper such as
`goal_impedance` is made of.

`ImpedanceTerms` appends those two and the null-space images P (q_post - q), P dq and P push(q), 5n numbers:
every factor of `goal_impedance`'s torque, its posture and limit terms included (P = I - J^# J, q_post and
push as in `baselines.policies.experts`).

`RobustTerms` appends every factor of `robust_goal_impedance`'s torque, 7n numbers, the last of them the
compensation estimate of the torques the nominal model lacks (payload, friction): state that the episode's
observations and actions build up, so the feature is stateful (`Feature.stateful`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control.experts import GoalImpedanceLaw, RobustGoalImpedanceLaw
from baselines.control.laws import limit_avoidance_velocity
from baselines.control.linalg import null_space_projector
from baselines.policies.env_protocol import unwrapped
from baselines.policies.estimates import CompensationEstimate
from baselines.policies.goal_postures import ChainedGoalPostures, GoalPostures, PostureSolver, observed_goal
from iiwa_env.reward import RewardConfig

OFFSET_BOUND_RAD = 4.0 * np.pi
"""Bound of each appended offset in the observation space [rad] (two joint ranges of +-2 pi)."""
JACOBIAN_ERROR_SCALE_M = 0.002
"""s [m] of `JacobianError`'s saturated goal error e / (|e| + s)."""
LIMIT_DEPTH_MARGIN_RAD = RewardConfig().limit_margin_rad
"""m [rad] of `JacobianLimits`: the width of the dense reward's default limit zone (10 degrees)."""
JACOBIAN_TERM_BOUND = 100.0
"""Bound of each `JacobianError` and `ImpedanceTerms` number in the observation space (above |J^T J dq| and
|P dq| <= |dq| at 10x the iiwa's speed limits, and |P (q_post - q)| <= |q_post - q| over its ranges)."""


class Feature:
    """A flat observation with `extra(obs)` appended (float32): the base of the features below.

    Args:
        env: the env (wrapped or not) whose flat observations it extends.

    Raises `ValueError` naming `env` when its observations are goal dicts.
    """

    name = ""
    bound = 0.0
    """Bound of each appended number in the extended observation space (its units)."""
    episodic = False
    """Whether `extra` depends on the episode's earlier observations: then `reset()` starts each episode, and
    one feature object serves one arm."""
    stateful = False
    """Whether `extra` tracks every step (episodic, and at the rate trained at): `extra(obs)` is called exactly
    once per step and `applied(action)` after it with the action given to the env."""

    def __init__(self, env: Any, n_extra: int) -> None:
        base = unwrapped(env)
        if base.obs_layout.mode != "flat":
            raise ValueError(f"env must have obs_mode='flat' for the {self.name} feature, got {base.obs_layout.mode!r}")
        self.obs_layout = base.obs_layout
        self.size = self.obs_layout.size + n_extra

    def bounds(self, space_low: np.ndarray, space_high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The bounds of the extended observation from those of the env's."""
        extra = np.full(self.size - self.obs_layout.size, self.bound)
        return np.concatenate([space_low, -extra]), np.concatenate([space_high, extra])

    def extra(self, obs: np.ndarray) -> np.ndarray:
        """What the feature appends to `obs`, as float32."""
        raise NotImplementedError

    def reset(self) -> None:
        """A new episode (nothing to forget for a function of the observation)."""

    def applied(self, action: Any) -> None:
        """The action given to the env at the last `extra`'s observation (unused by a function of it)."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32), self.extra(obs)])


class GoalPostureOffset(Feature):
    """The flat observation with q*(goal) - q [rad] appended (n more numbers), q*(goal) from `GoalPostures`."""

    name = "goal_posture"
    bound = OFFSET_BOUND_RAD
    solver_cls: type[PostureSolver] = GoalPostures

    def __init__(self, env: Any) -> None:
        base = unwrapped(env)
        super().__init__(env, base.model.n_joints)
        self.postures = self.solver_cls(base.model, base.spec_robot, law=self.name)

    def reset(self) -> None:
        self.postures.reset()

    def extra(self, obs: np.ndarray) -> np.ndarray:
        """q*(goal) - q [rad]."""
        parts = self.obs_layout.unpack(obs)
        return (self.postures(observed_goal(parts), parts.time_left_s) - parts.q).astype(np.float32)


class ChainedGoalPostureOffset(GoalPostureOffset):
    """`GoalPostureOffset` to the IK chain of `ChainedGoalPostures`: each goal's solution from the previous goal's,
    what `goal_posture_rate` with `chained=True` moves to. It depends on the episode's earlier goals, so it is
    episodic."""

    name = "chained_goal_posture"
    episodic = True
    solver_cls = ChainedGoalPostures


def jacobian_terms(dq: np.ndarray, e_m: np.ndarray, jac: np.ndarray) -> list[np.ndarray]:
    """[J^T e_hat, J^T J dq] for dq [rad/s], the goal at e [m] from the end effector and the linear Jacobian J."""
    e_hat = e_m / (float(np.linalg.norm(e_m)) + JACOBIAN_ERROR_SCALE_M)
    return [jac.T @ e_hat, jac.T @ (jac @ dq)]


class JacobianError(Feature):
    """The flat observation with J(q)^T e_hat [m] and J(q)^T J(q) dq [m^2/s] appended (2n more numbers).

    e_hat = e / (|e| + s), s = `JACOBIAN_ERROR_SCALE_M`, is the goal error saturated to a unit vector far
    from the goal and linear (e / s) within a few s of it; J is the linear end-effector Jacobian. A
    Cartesian spring-damper's joint torque is J^T (K sat(e) - D J dq): with these two terms in its input, a
    network fits that law near the goal as a near-linear map instead of a product of q and e, which is
    where its fit error lies (docs/agents.md).
    """

    name = "jacobian_error"
    bound = JACOBIAN_TERM_BOUND
    n_terms = 2

    def __init__(self, env: Any) -> None:
        base = unwrapped(env)
        super().__init__(env, self.n_terms * base.model.n_joints)
        self.model = base.model

    def terms(self, q: np.ndarray, dq: np.ndarray, e_m: np.ndarray, jac: np.ndarray) -> list[np.ndarray]:
        """`jacobian_terms` at (q [rad], dq [rad/s]) with the goal at e [m] and J = J(q)."""
        return jacobian_terms(dq, e_m, jac)

    def extra(self, obs: np.ndarray) -> np.ndarray:
        """The terms, concatenated, from one Jacobian per observation."""
        parts = self.obs_layout.unpack(obs)
        q, dq = np.asarray(parts.q, dtype=np.float64), np.asarray(parts.dq, dtype=np.float64)
        e_m = np.asarray(parts.e_world_goal, dtype=np.float64)
        return np.concatenate(self.terms(q, dq, e_m, self.model.jacobian(q))).astype(np.float32)


class JacobianLimits(JacobianError):  # noqa: N818  (a feature, not an exception: it extends JacobianError's terms)
    """`JacobianError`'s two terms and each joint's signed depth inside the zone next to a position limit
    appended (3n more numbers): (max(0, 1 - (q - q_lower) / m) - max(0, 1 - (q_upper - q) / m)), m =
    `LIMIT_DEPTH_MARGIN_RAD`; zero farther than m from both limits, +1 at the lower and -1 at the upper one.
    It is the dense reward's default limit zone per joint with the direction away from the limit as its sign,
    so a learner penalised near a stop sees how deep it is and which way out is; a fixed function of the
    observation, the same on every env it is bound to.
    """

    name = "jacobian_limits"
    n_terms = 3

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        base = unwrapped(env)
        self.q_lower_rad, self.q_upper_rad = (np.asarray(x, dtype=np.float64) for x in base.spec_robot.position_limits)
        self.margin_rad = LIMIT_DEPTH_MARGIN_RAD

    def terms(self, q: np.ndarray, dq: np.ndarray, e_m: np.ndarray, jac: np.ndarray) -> list[np.ndarray]:
        """`jacobian_terms`, then the signed limit depth [1]."""
        limits = (self.q_lower_rad, self.q_upper_rad)
        depth = limit_avoidance_velocity(q, position_limits=limits, zone_rad=self.margin_rad, gain_per_s=1.0)
        return [*jacobian_terms(dq, e_m, jac), depth / self.margin_rad]


class ImpedanceTerms(JacobianError):  # noqa: N818  (a feature, not an exception: it extends JacobianError's terms)
    """`JacobianError`'s two terms and P (q_post - q) [rad], P dq [rad/s] and P push(q) [rad] appended (5n
    more numbers): P = I - J^# J the null-space projector of the linear Jacobian, q_post and push(q) those
    of `GoalImpedanceLaw` on the env's arm (its posture, and how far each joint is inside the zone next to a
    position limit). With every factor of that law's torque in its input, a network's fit of the null-space
    torque is linear too; near the goal that torque is all that moves the arm.
    """

    name = "impedance_terms"
    n_terms = 5

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.law = GoalImpedanceLaw(unwrapped(env).model)

    def terms(self, q: np.ndarray, dq: np.ndarray, e_m: np.ndarray, jac: np.ndarray) -> list[np.ndarray]:
        """`jacobian_terms`, then [P (q_post - q), P dq, P push(q)]."""
        projector = null_space_projector(jac)
        null = [self.law.posture_rad - q, dq, self.law.limit_push_rad(q)]
        return jacobian_terms(dq, e_m, jac) + [projector @ term for term in null]


class RobustTerms(Feature):
    """The factors of `RobustGoalImpedanceLaw`'s torque, 7n more numbers: J^T e_hat [m] and J^T sat(e) [m] (sat with
    the expert's e_sat), J^T J dq [m^2/s], P (q_post - q) [rad], P push(q) [rad], dq [rad/s] and the
    compensation estimate over the torque limits, (g_hat(q) - r) / tau_max. The action of the expert is linear
    in them; the last is state of the episode (`baselines.policies.estimates`), so this feature is stateful:
    `reset()` at each episode's start, `extra(obs)` once per step, `applied(action)` with the action given."""

    name = "robust_terms"
    bound = JACOBIAN_TERM_BOUND
    episodic = True
    stateful = True

    def __init__(self, env: Any) -> None:
        base = unwrapped(env)
        super().__init__(env, 7 * base.model.n_joints)
        self.model = base.model
        self.law = RobustGoalImpedanceLaw(self.model)
        self.estimate = CompensationEstimate(env, self.law.gains.loop_delay_s)
        self.tau_max_nm = np.asarray(base.spec_robot.torque_limits, dtype=np.float64)

    def reset(self) -> None:
        self.estimate.reset()

    def applied(self, action: Any) -> None:
        self.estimate.applied(action)

    def extra(self, obs: np.ndarray) -> np.ndarray:
        """The terms, from one Jacobian per observation; updates the estimate."""
        compensation_nm = self.estimate.update(obs)
        parts = self.obs_layout.unpack(obs)
        q, dq = np.asarray(parts.q, dtype=np.float64), np.asarray(parts.dq, dtype=np.float64)
        e_m = np.asarray(parts.e_world_goal, dtype=np.float64)
        jac = self.model.jacobian(q)
        e_hat, velocity = jacobian_terms(dq, e_m, jac)
        spring = jac.T @ (self.law.task_force_n(e_m, np.zeros(3)) / self.law.gains.stiffness_npm)
        projector = null_space_projector(jac)
        null = [projector @ (self.law.posture_rad - q), projector @ self.law.limit_push_rad(q)]
        terms = [e_hat, spring, velocity, *null, dq, compensation_nm / self.tau_max_nm]
        return np.concatenate(terms).astype(np.float32)


FEATURES: dict[str, type] = {
    GoalPostureOffset.name: GoalPostureOffset,
    ChainedGoalPostureOffset.name: ChainedGoalPostureOffset,
    JacobianError.name: JacobianError,
    JacobianLimits.name: JacobianLimits,
    ImpedanceTerms.name: ImpedanceTerms,
    RobustTerms.name: RobustTerms,
}
"""Features by name, for `DaggerConfig.obs_feature` and an agent's config.json."""


def check_feature_name(name: str | None) -> None:
    """ValueError naming `obs_feature` unless `name` is None or a key of `FEATURES`."""
    if name is not None and name not in FEATURES:
        raise ValueError(f"obs_feature must be None or one of {sorted(FEATURES)}, got {name!r}")


def make_feature(name: str | None, env: Any) -> Feature | None:
    """The feature `name` on `env`, or None for None (`check_feature_name` for anything else)."""
    check_feature_name(name)
    return None if name is None else FEATURES[name](env)
