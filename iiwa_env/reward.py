"""The reward of the reaching task, written once: its settings (`RewardConfig`) and `Reward`, whose terms take
one arm's numbers or a batch's rows alike, for the env's step, the vector env's and hindsight relabelling.

Every term is defined in `RewardConfig`'s docstring. The goal-independent terms (effort, speed, limit) come
from the step's state; `compute_reward` reads them back from the infos, recomputes the goal terms (distance,
precision, rotation) for the goals it is given and sums every term in the step's order, so on the env's own
observations it gives back the step reward to the bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from iiwa_env import rotations, validation
from iiwa_env.limits import POSITION_LIMIT_MARGIN_RAD, StateLimits

REWARD_TYPES = ("dense", "sparse")
DEFAULT_ROTATION_WEIGHT = 0.2
"""`rotation_weight` of pose goals when not given [m/rad]: the success tolerances' ratio (1 cm per 0.05 rad),
so a goal's position and orientation weigh alike at the edge of success."""
LIMIT_SHAPES = ("linear", "reciprocal")
"""Shapes of the limit term (`RewardConfig`): linear in the depth inside the margin, or a reciprocal barrier."""
STATE_TERMS = ("reward_effort", "reward_speed", "reward_limit", "reward_contact")
"""The dense terms that do not depend on the goal: `compute_reward` reads them from the step's info."""


@dataclass(frozen=True)
class RewardConfig:
    """The reward's settings: one place for their defaults, checks and meaning.

    `reward_type="dense"`: per step, the sum of
    - `reward_distance` = -distance [m] between the end effector after the step and the active goal;
    - `reward_effort` = -effort_weight * mean((tau / tau_max)^2), tau the applied torques;
    - `reward_precision` = -precision_weight * (1 - exp(-distance / precision_scale_m)): steep within a
      few precision_scale_m [m] of the goal, where -distance alone is nearly flat;
    - `reward_speed` = -speed_weight * sum_j max(0, |dq_j| / dq_max_j - speed_threshold): zero below
      `speed_threshold` of every joint's speed limit dq_max, growing linearly above it;
    - `reward_limit` = -limit_weight * sum_j max(0, 1 - c_j / limit_margin_rad), c_j the joint's distance
      to its nearer position limit [rad] after the step: zero farther than `limit_margin_rad` from
      both limits, -limit_weight per joint at a limit. With `limit_shape="reciprocal"` the term is a
      barrier, -limit_weight * sum_j max(0, limit_margin_rad / max(c_j, c_0) - 1), c_0 =
      `POSITION_LIMIT_MARGIN_RAD` (a joint that close counts as at its stop; one past it on an engine's
      soft limit is priced the same): zero beyond the margin, -limit_weight at half of it and about
      -173 limit_weight per joint at a stop, where the linear shape's -limit_weight costs less than
      missing the goal does.

    - `reward_contact` (an env with a scene; needs contact_weight > 0) = -contact_weight while the engine
      reports an arm-obstacle contact after the step, else 0: a learner in a scene pays for touching;
    - `reward_rotation` (pose goals only) = -rotation_weight * angle, the geodesic angle [rad] between
      the end-effector frame after the step and the active goal's orientation; rotation_weight [m/rad]
      (None: `DEFAULT_ROTATION_WEIGHT`; position goals have no such term, and a weight is a ValueError).

    `reward_type="sparse"`: `reward_sparse` = -1 while the distance exceeds the task's success
    tolerance (or, for pose goals, the angle exceeds the rotation tolerance), else 0.

    The env takes these fields as keyword arguments (`gym.make("IiwaReach-v0", effort_weight=0.01)`).
    """

    reward_type: str = "dense"
    effort_weight: float = 0.0
    precision_weight: float = 0.0
    precision_scale_m: float = 0.01
    speed_weight: float = 0.0
    speed_threshold: float = 0.8
    limit_weight: float = 0.0
    limit_margin_rad: float = 0.1745
    limit_shape: str = "linear"
    rotation_weight: float | None = None
    contact_weight: float = 0.0

    def __post_init__(self) -> None:
        checked = {
            "reward_type": validation.choice("reward_type", self.reward_type, REWARD_TYPES),
            "effort_weight": validation.real("effort_weight", self.effort_weight, "a number >= 0", _non_negative),
            "precision_weight": validation.real(
                "precision_weight", self.precision_weight, "a number >= 0", _non_negative
            ),
            "precision_scale_m": validation.real(
                "precision_scale_m", self.precision_scale_m, "a distance > 0 m", _positive
            ),
            "speed_weight": validation.real("speed_weight", self.speed_weight, "a number >= 0", _non_negative),
            "speed_threshold": validation.real(
                "speed_threshold", self.speed_threshold, "a fraction of the speed limits > 0", _positive
            ),
            "limit_weight": validation.real("limit_weight", self.limit_weight, "a number >= 0", _non_negative),
            "limit_margin_rad": validation.real(
                "limit_margin_rad", self.limit_margin_rad, "an angle > 0 rad", _positive
            ),
            "limit_shape": validation.choice("limit_shape", self.limit_shape, LIMIT_SHAPES),
            "contact_weight": validation.real("contact_weight", self.contact_weight, "a number >= 0", _non_negative),
        }
        if self.rotation_weight is not None:
            checked["rotation_weight"] = validation.real(
                "rotation_weight", self.rotation_weight, "None or a number >= 0 [m/rad]", _non_negative
            )
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The settings' names, as the env's keyword arguments."""
        return tuple(f.name for f in fields(cls))


def _non_negative(x: float) -> bool:
    return x >= 0.0


def _positive(x: float) -> bool:
    return x > 0.0


def resolved_reward(reward: RewardConfig, goal_type: str) -> RewardConfig:
    """The reward settings with `rotation_weight` resolved: the default for pose goals; a ValueError when
    one is given for position goals (which have no orientation to weigh)."""
    if goal_type == "position":
        if reward.rotation_weight is not None:
            raise ValueError(f"rotation_weight needs goal_type='pose', got rotation_weight={reward.rotation_weight!r}")
        return reward
    if reward.rotation_weight is None:
        return replace(reward, rotation_weight=DEFAULT_ROTATION_WEIGHT)
    return reward


def _expm1(x: Any) -> Any:
    """math.expm1 of a float, or element by element of an array: numpy's expm1 differs from it by an ulp,
    and the step's reward and `compute_reward` must agree to the bit."""
    if isinstance(x, float):
        return math.expm1(x)
    return np.array([math.expm1(v) for v in np.ravel(x).tolist()], dtype=np.float64).reshape(np.shape(x))


@dataclass(frozen=True)
class Reward:
    """The task's reward (see the module docstring): the settings, resolved for the goal type, and the
    success tolerances the sparse reward tests against.

    Every method takes one arm's step (a float distance, (n,) arrays; its terms are Python floats) or a
    batch's rows ((N,) distances, (N, n) arrays; its terms are (N,) float64 arrays), to the same bits row
    by row.
    """

    config: RewardConfig
    success_tolerance_m: float
    rotation_tolerance_rad: float
    is_pose: bool

    def state_terms(self, tau_normalised: np.ndarray, limits: StateLimits, deviation: np.ndarray) -> dict[str, Any]:
        """The goal-independent terms of a step: effort from the applied torques over their limits, speed and
        limit from the state's deviation (`StateLimits.deviation`), each read only where its weight asks."""
        r, single = self.config, deviation.ndim == 1
        zero = 0.0 if single else np.zeros(deviation.shape[0])
        terms = {"reward_effort": zero, "reward_speed": zero}
        if r.effort_weight:
            effort = -r.effort_weight * np.vecdot(tau_normalised, tau_normalised) / tau_normalised.shape[-1]
            terms["reward_effort"] = float(effort) if single else effort
        if r.speed_weight:
            excess = np.maximum(limits.speed_fraction(deviation) - r.speed_threshold, 0.0)
            speed = -r.speed_weight * excess.sum(axis=-1)
            terms["reward_speed"] = float(speed) if single else speed
        if r.limit_weight:
            clearance = limits.clearance_rad(deviation)
            if r.limit_shape == "linear":
                depth = np.maximum(1.0 - clearance / r.limit_margin_rad, 0.0)
            else:
                depth = np.maximum(r.limit_margin_rad / np.maximum(clearance, POSITION_LIMIT_MARGIN_RAD) - 1.0, 0.0)
            limit = -r.limit_weight * depth.sum(axis=-1)
            terms["reward_limit"] = float(limit) if single else limit
        return terms

    def terms(self, distance_m: Any, rotation_rad: Any, state_terms: Mapping[str, Any]) -> dict[str, Any]:
        """Every term of a step, in the order they are summed, from the distance [m] (a float for one arm),
        the angle to the goal's orientation [rad] (pose goals; None otherwise) and the goal-independent terms."""
        r, single = self.config, isinstance(distance_m, float)
        if r.reward_type == "sparse":
            missed = np.asarray(distance_m) > self.success_tolerance_m
            if self.is_pose:
                missed = missed | (np.asarray(rotation_rad) > self.rotation_tolerance_rad)
            return {"reward_sparse": -float(missed) if single else -missed.astype(np.float64)}
        precision = 0.0 if single else np.zeros(np.shape(distance_m))
        if r.precision_weight:
            precision = -r.precision_weight * -_expm1(-distance_m / r.precision_scale_m)
        terms = {
            "reward_distance": -float(distance_m) if single else -distance_m,
            "reward_effort": state_terms["reward_effort"],
            "reward_precision": precision,
            "reward_speed": state_terms["reward_speed"],
        }
        if r.limit_weight:
            terms["reward_limit"] = state_terms["reward_limit"]
        if self.is_pose:
            rotation = -r.rotation_weight * rotation_rad
            terms["reward_rotation"] = float(rotation) if single else rotation
        if r.contact_weight:
            terms["reward_contact"] = state_terms.get("reward_contact", 0.0)
        return terms

    def step_terms(
        self,
        distance_m: Any,
        *,
        tau_normalised: np.ndarray,
        limits: StateLimits,
        deviation: np.ndarray,
        rotation_rad: Any = None,
        touching: bool = False,
    ) -> dict[str, Any]:
        """The terms of one step of the env (or of every arm of the vector env); they sum to its reward.
        `touching`: the engine reports an arm-obstacle contact after the step (one arm in a scene)."""
        state = {} if self.config.reward_type == "sparse" else self.state_terms(tau_normalised, limits, deviation)
        if touching and self.config.contact_weight:
            state["reward_contact"] = -self.config.contact_weight
        return self.terms(distance_m, rotation_rad, state)

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Mapping | Sequence | None
    ) -> np.ndarray | float:
        """Reward for achieved vs desired goals of shape (3,) or (batch, 3) (pose goals: 7 and (batch, 7),
        q and -q the same orientation), for HER relabelling; the goal-independent terms from `info` (a dict,
        or one dict per batch row; 0 where absent)."""
        achieved, desired = np.asarray(achieved_goal), np.asarray(desired_goal)
        distance = goal_distance(achieved[..., :3], desired[..., :3])
        angle = rotations.angle_rad(achieved[..., 3:], desired[..., 3:]) if self.is_pose else None
        if self.config.reward_type == "sparse":
            missed = distance > self.success_tolerance_m
            if angle is not None:
                missed |= angle > self.rotation_tolerance_rad
            return -missed.astype(np.float64)
        state = {key: _term_from_info(info, key, distance.shape) for key in STATE_TERMS}
        return sum(self.terms(distance, angle, state).values())  # the step's sum, term for term


def goal_distance(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] over the last axis, computed in float64.

    The env computes its step reward with this same function on the float32 positions it puts in
    the observation, so `compute_reward` on observations gives back the step reward to the bit.
    """
    diff = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
    # numpy sums 3 values in order, (x^2 + y^2) + z^2, as `goal_distance_scalar` does, so one row,
    # a batch and the scalar form give the same bits (tested).
    return np.sqrt((diff * diff).sum(axis=-1))


def goal_distance_scalar(achieved_goal: Sequence[float], desired_goal: Sequence[float]) -> float:
    """`goal_distance` of one pair of 3-sequences [m] (e.g. float32 values as Python floats), to
    the same bits, without numpy overhead."""
    ax, ay, az = achieved_goal
    dx, dy, dz = desired_goal
    ex, ey, ez = ax - dx, ay - dy, az - dz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


def _term_from_info(info: Mapping | Sequence | None, key: str, shape: tuple[int, ...]) -> np.ndarray | float:
    """A goal-independent reward term `key` from one info dict or one per batch row (0 if absent)."""
    if info is None:
        return np.zeros(shape) if shape else 0.0
    if isinstance(info, Mapping):
        return float(info.get(key, 0.0)) if not shape else np.full(shape, info.get(key, 0.0))
    return np.asarray([float(i.get(key, 0.0)) for i in info], dtype=np.float64).reshape(shape)
