"""The reaching task: goals with deadlines, the goal active at each step, reward and success.

The task is robot-agnostic: it sees the arm only through a `RobotModel` (forward kinematics for
sampling reachable goals and for the reach check) and never through iiwa-specific numbers.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from iiwa_env.robot import RobotModel

REWARD_TYPES = ("dense", "sparse")
GOAL_SAMPLING_MODES = ("fixed", "random")


@dataclass(frozen=True)
class Workspace:
    """Where goals can be: a shell around the shoulder, above a floor, outside the base column.

    Attributes:
        p_world_shoulder: centre of the reach sphere [m] (origin of the second joint at q = 0).
        max_reach_m: no point farther than this from the shoulder is reachable [m].
        sample_radius_m: (min, max) distance from the shoulder of randomly sampled goals [m].
        sample_min_height_m: sampled goals lie at least this high above the shoulder [m].
        sample_min_axis_distance_m: sampled goals lie at least this far from the base's z axis [m].
        sample_max_angle_rad: largest angle, seen from the shoulder, between consecutive sampled
            goals (and between the start and the first goal), so the straight line between them
            stays clear of the arm's own column.
    """

    p_world_shoulder: np.ndarray
    max_reach_m: float
    sample_radius_m: tuple[float, float]
    sample_min_height_m: float
    sample_min_axis_distance_m: float
    sample_max_angle_rad: float

    @classmethod
    def of(cls, model: RobotModel) -> Workspace:
        """The workspace of `model`'s arm, from its kinematics at q = 0.

        The reach bound is the length of the chain from the second joint's origin to the end
        effector (sum of the distances between consecutive joint origins), which no configuration
        can exceed.
        """
        q_zero = np.zeros(model.n_joints)
        joint_origins = [model.joint_origin(q_zero, j) for j in range(1, model.n_joints)]
        chain = [*joint_origins, model.fk(q_zero)]
        max_reach_m = float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(chain)))
        return cls(
            p_world_shoulder=joint_origins[0],
            max_reach_m=max_reach_m,
            sample_radius_m=(0.5 * max_reach_m, 0.9 * max_reach_m),
            sample_min_height_m=0.0,
            sample_min_axis_distance_m=0.2,
            sample_max_angle_rad=np.deg2rad(90.0),
        )

    def within_reach(self, p_world: np.ndarray) -> bool:
        """True when p_world [m] passes the reach-sphere test (necessary, not sufficient)."""
        return bool(np.linalg.norm(np.asarray(p_world) - self.p_world_shoulder) <= self.max_reach_m)

    def _angle(self, a: np.ndarray, b: np.ndarray) -> float:
        u, v = a - self.p_world_shoulder, b - self.p_world_shoulder
        cos = np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))
        return float(np.arccos(np.clip(cos, -1.0, 1.0)))

    def accepts_sample(self, p_world: np.ndarray, p_world_previous: np.ndarray) -> bool:
        """True when a sampled goal p_world [m] lies in the sampling region after p_world_previous."""
        offset = p_world - self.p_world_shoulder
        radius = float(np.linalg.norm(offset))
        return (
            self.sample_radius_m[0] <= radius <= self.sample_radius_m[1]
            and offset[2] >= self.sample_min_height_m
            and float(np.hypot(p_world[0], p_world[1])) >= self.sample_min_axis_distance_m
            and self._angle(p_world, p_world_previous) <= self.sample_max_angle_rad
        )


def _as_goals(goals: object) -> np.ndarray:
    array = np.asarray(goals, dtype=np.float64)
    if array.ndim == 1 and array.shape == (3,):
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 3 or array.shape[0] < 1:
        raise ValueError(f"goals must have shape (n_goals, 3) in metres, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError("goals must be finite")
    return array


def _as_deadlines(deadlines: object, n_goals: int) -> np.ndarray:
    array = np.atleast_1d(np.asarray(deadlines, dtype=np.float64))
    if array.shape != (n_goals,):
        raise ValueError(f"deadlines must have one entry per goal ({n_goals}), got shape {array.shape}")
    if not np.all(np.isfinite(array)) or array[0] <= 0.0 or np.any(np.diff(array) <= 0.0):
        raise ValueError(f"deadlines must be positive and strictly increasing [s], got {array.tolist()}")
    return array


class ReachTask:
    """Reach goal i by deadline i, for every goal in turn.

    Goal i is active from the previous deadline (0 for the first goal) up to its own deadline; the
    error of goal i is measured at its deadline. After the last deadline the episode ends.

    Args:
        model: the arm's model (used for the reach check and goal sampling).
        goals: (n_goals, 3) goal positions in the world [m]; for "random" sampling, only their
            number matters.
        deadlines: (n_goals,) strictly increasing deadlines [s].
        goal_sampling: "fixed" (always `goals`) or "random" (reachable goals drawn at each reset).
        success_tolerance: largest deadline error that counts as a success [m].
        reward_type: "dense" (minus distance, effort, precision and speed terms) or "sparse" (-1 outside the
            tolerance).
        effort_weight: weight of the effort term of the dense reward, which is
            -effort_weight * mean((tau / tau_max)^2) per step.
        precision_weight: weight of the precision term of the dense reward, which is
            -precision_weight * (1 - exp(-distance / precision_scale_m)) per step: steep within a few
            precision_scale_m of the goal, where -distance alone is nearly flat.
        precision_scale_m: length scale of the precision term [m].
        speed_weight: weight of the speed term of the dense reward, which is
            -speed_weight * sum_j max(0, |dq_j| / dq_max_j - speed_threshold) per step: zero below
            `speed_threshold` of every joint's speed limit, growing linearly above it.
        speed_threshold: fraction of the speed limits where the speed term starts (> 0).
        control_dt_s: control period [s]; deadlines are counted in whole control steps, rounded up
            when a deadline is not a multiple of it.
    """

    def __init__(
        self,
        model: RobotModel,
        goals: object,
        deadlines: object,
        goal_sampling: str = "fixed",
        success_tolerance: float = 0.01,
        reward_type: str = "dense",
        effort_weight: float = 0.0,
        precision_weight: float = 0.0,
        precision_scale_m: float = 0.01,
        speed_weight: float = 0.0,
        speed_threshold: float = 0.8,
        control_dt_s: float = 1e-3,
    ) -> None:
        if goal_sampling not in GOAL_SAMPLING_MODES:
            raise ValueError(f"goal_sampling must be one of {GOAL_SAMPLING_MODES}, got {goal_sampling!r}")
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
        if not (np.isfinite(success_tolerance) and success_tolerance > 0.0):
            raise ValueError(f"success_tolerance must be a positive distance [m], got {success_tolerance!r}")
        if not (np.isfinite(effort_weight) and effort_weight >= 0.0):
            raise ValueError(f"effort_weight must be >= 0, got {effort_weight!r}")
        if not (np.isfinite(precision_weight) and precision_weight >= 0.0):
            raise ValueError(f"precision_weight must be >= 0, got {precision_weight!r}")
        if not (np.isfinite(precision_scale_m) and precision_scale_m > 0.0):
            raise ValueError(f"precision_scale_m must be a positive distance [m], got {precision_scale_m!r}")
        if not (np.isfinite(speed_weight) and speed_weight >= 0.0):
            raise ValueError(f"speed_weight must be >= 0, got {speed_weight!r}")
        if not (np.isfinite(speed_threshold) and speed_threshold > 0.0):
            raise ValueError(f"speed_threshold must be a fraction of the speed limits > 0, got {speed_threshold!r}")
        self.model = model
        self.workspace = Workspace.of(model)
        self.fixed_goals = _as_goals(goals)
        self.deadlines = _as_deadlines(deadlines, self.fixed_goals.shape[0])
        for i, goal in enumerate(self.fixed_goals):
            if goal_sampling == "fixed" and not self.workspace.within_reach(goal):
                distance = np.linalg.norm(goal - self.workspace.p_world_shoulder)
                raise ValueError(
                    f"goal {i} {goal.tolist()} is out of reach: {distance:.3f} m from the shoulder, "
                    f"farther than the arm's reach of {self.workspace.max_reach_m:.3f} m"
                )
        self.goal_sampling = goal_sampling
        self.success_tolerance = float(success_tolerance)
        self.reward_type = reward_type
        self.effort_weight = float(effort_weight)
        self.precision_weight = float(precision_weight)
        self.precision_scale_m = float(precision_scale_m)
        self.speed_weight = float(speed_weight)
        self.speed_threshold = float(speed_threshold)
        self.goals = self.fixed_goals.copy()
        self.goals_f32 = self.goals.astype(np.float32)
        self.goals_f32_list = self.goals_f32.tolist()  # exact float32 values as Python floats
        self.goals_list = self.goals.tolist()
        self.control_dt_s = float(control_dt_s)
        self.deadline_steps = np.ceil(self.deadlines / self.control_dt_s - 1e-9).astype(np.int64)
        self.deadline_steps_list = self.deadline_steps.tolist()
        if np.any(np.diff(self.deadline_steps) <= 0):
            raise ValueError(
                f"deadlines {self.deadlines.tolist()} fall in the same control step of {self.control_dt_s} s"
            )

    @property
    def n_goals(self) -> int:
        """Number of goals (and deadlines) per episode."""
        return int(self.deadlines.shape[0])

    @property
    def horizon_steps(self) -> int:
        """Episode length in control steps: the step of the last deadline."""
        return int(self.deadline_steps[-1])

    def reset(self, rng: np.random.Generator, p_world_start: np.ndarray) -> np.ndarray:
        """Choose this episode's goals (drawn from `rng` when sampling is "random"); returns them."""
        if self.goal_sampling == "fixed":
            self.goals = self.fixed_goals.copy()
        else:
            self.goals = self.sample_goals(rng, p_world_start)
        self.goals_f32 = self.goals.astype(np.float32)
        self.goals_f32_list = self.goals_f32.tolist()  # exact float32 values as Python floats
        self.goals_list = self.goals.tolist()
        return self.goals

    def sample_goals(self, rng: np.random.Generator, p_world_start: np.ndarray) -> np.ndarray:
        """Reachable goals: end-effector positions of uniform random in-limit configurations,
        kept when they fall in the workspace's sampling region."""
        lower, upper = self.model.spec.position_limits
        goals = np.empty((self.n_goals, 3))
        previous = np.asarray(p_world_start, dtype=np.float64)
        for i in range(self.n_goals):
            for _ in range(100_000):
                candidate = self.model.fk(rng.uniform(lower, upper))
                if self.workspace.accepts_sample(candidate, previous):
                    break
            else:
                raise RuntimeError("goal sampling found no goal in the workspace region in 100000 draws")
            goals[i] = previous = candidate
        return goals

    def goal_index(self, step: int) -> int:
        """Index of the goal active during control step `step` (from time step*dt to (step+1)*dt):
        the first goal whose deadline is later than the step's start; the last goal afterwards."""
        return min(bisect.bisect_right(self.deadline_steps_list, step), self.n_goals - 1)

    def time_left_s(self, step: int, goal_index: int) -> float:
        """Time from the start of control step `step` to goal `goal_index`'s deadline [s] (>= 0)."""
        return max(0.0, (self.deadline_steps_list[goal_index] - step) * self.control_dt_s)

    def is_success(self, deadline_errors_m: Sequence[float]) -> bool:
        """True iff every goal's error at its deadline [m] is within the tolerance."""
        errors = np.asarray(deadline_errors_m)
        return errors.shape == (self.n_goals,) and bool(np.all(errors <= self.success_tolerance))

    def reward_terms(
        self, distance_m: float, tau_normalised: np.ndarray, speed_fraction: np.ndarray | None = None
    ) -> dict[str, float]:
        """Reward terms of one step; they sum to the reward.

        Dense: `reward_distance` = -distance [m], `reward_effort` = -effort_weight * mean(tau_n^2),
        `reward_precision` = -precision_weight * (1 - exp(-distance / precision_scale_m)),
        `reward_speed` = -speed_weight * sum(max(0, speed_fraction - speed_threshold)), with
        speed_fraction = |dq| / speed limits after the step (needed only when speed_weight > 0).
        Sparse: `reward_sparse` = -1 while distance > success_tolerance, else 0.
        """
        if self.reward_type == "sparse":
            return {"reward_sparse": -float(distance_m > self.success_tolerance)}
        effort = 0.0
        if self.effort_weight:
            effort = -self.effort_weight * float(tau_normalised.dot(tau_normalised)) / tau_normalised.size
        precision = 0.0
        if self.precision_weight:
            precision = -self.precision_weight * -math.expm1(-distance_m / self.precision_scale_m)
        speed = 0.0
        if self.speed_weight:
            if speed_fraction is None:
                raise ValueError("speed_weight > 0 needs the joint speeds as fractions of their limits")
            excess = np.maximum(speed_fraction - self.speed_threshold, 0.0)
            speed = -self.speed_weight * float(excess.sum())
        return {
            "reward_distance": -float(distance_m),
            "reward_effort": effort,
            "reward_precision": precision,
            "reward_speed": speed,
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Mapping | Sequence | None
    ) -> np.ndarray | float:
        """Reward for achieved vs desired goals of shape (3,) or (batch, 3), for HER relabelling.

        Uses `reward_effort` and `reward_speed` from `info` (a dict, or one dict per batch row) for
        the dense reward: neither depends on the goal.
        """
        distance = goal_distance(achieved_goal, desired_goal)
        if self.reward_type == "sparse":
            return -(distance > self.success_tolerance).astype(np.float64)
        effort = _term_from_info(info, "reward_effort", distance.shape)
        speed = _term_from_info(info, "reward_speed", distance.shape)
        precision = -self.precision_weight * -np.expm1(-distance / self.precision_scale_m)
        # Summed in the order the env sums the step's terms, so the bits agree.
        return -distance + effort + precision + speed


def goal_distance(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] over the last axis, computed in float64.

    The env computes its step reward with this same function on the float32 positions it puts in
    the observation, so `compute_reward` on observations gives back the step reward to the bit.
    """
    diff = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
    # Summed in a fixed order, x^2 + y^2 + z^2, so one row and a batch give the same bits.
    return np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1] + diff[..., 2] * diff[..., 2])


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
