"""The reaching task: goals with deadlines, the goal active at each step, reward and success.

The task is robot-agnostic: it sees the arm only through a `RobotModel` (forward kinematics for
sampling reachable goals and for the reach check) and never through iiwa-specific numbers.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from iiwa_env import rotations, validation
from iiwa_env.limits import StateLimits
from iiwa_env.robots import GOAL_TYPES, ReachSphere, RobotModel

REWARD_TYPES = ("dense", "sparse")
GOAL_SAMPLING_MODES = ("fixed", "random")
GOAL_SIZES = {"position": 3, "pose": 7}
"""Numbers per goal: a position (x, y, z) [m], or a pose (x, y, z, qx, qy, qz, qw) in Pinocchio's XYZQUAT order."""
DEFAULT_ROTATION_WEIGHT = 0.2
"""`rotation_weight` of pose goals when not given [m/rad]: the success tolerances' ratio (1 cm per 0.05 rad),
so a goal's position and orientation weigh alike at the edge of success."""


@dataclass(frozen=True)
class GoalRegion:
    """Where random goals are drawn: a shell inside the arm's reach sphere, above the shoulder, outside
    the base column.

    Attributes:
        sphere: the arm's `ReachSphere` (the shell's centre and the reach bound).
        radius_m: (min, max) distance of sampled goals from the sphere's centre [m].
        min_height_m: sampled goals lie at least this high above the centre [m].
        min_axis_distance_m: sampled goals lie at least this far from the base's z axis [m].
        max_angle_rad: largest angle, seen from the centre, between consecutive sampled goals (and
            between the start and the first goal), so the straight line between them stays clear of
            the arm's own column.
    """

    sphere: ReachSphere
    radius_m: tuple[float, float]
    min_height_m: float
    min_axis_distance_m: float
    max_angle_rad: float

    @classmethod
    def of(cls, sphere: ReachSphere) -> GoalRegion:
        """The task's region on an arm: 0.5-0.9 of its reach, above the shoulder, 0.2 m off the base axis,
        within 90 degrees of the previous goal."""
        return cls(
            sphere=sphere,
            radius_m=(0.5 * sphere.radius_m, 0.9 * sphere.radius_m),
            min_height_m=0.0,
            min_axis_distance_m=0.2,
            max_angle_rad=float(np.deg2rad(90.0)),
        )

    def _angle(self, a: np.ndarray, b: np.ndarray) -> float:
        u, v = a - self.sphere.p_world_centre, b - self.sphere.p_world_centre
        cos = np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))
        return float(np.arccos(np.clip(cos, -1.0, 1.0)))

    def accepts(self, p_world: np.ndarray, p_world_previous: np.ndarray) -> bool:
        """True when a sampled goal p_world [m] lies in the region after p_world_previous."""
        offset = p_world - self.sphere.p_world_centre
        radius = float(np.linalg.norm(offset))
        return (
            self.radius_m[0] <= radius <= self.radius_m[1]
            and offset[2] >= self.min_height_m
            and float(np.hypot(p_world[0], p_world[1])) >= self.min_axis_distance_m
            and self._angle(p_world, p_world_previous) <= self.max_angle_rad
        )


def _as_goals(goals: object, goal_type: str) -> np.ndarray:
    size = GOAL_SIZES[goal_type]
    what = "(n_goals, 3) positions in metres" if size == 3 else "(n_goals, 7) poses (x, y, z [m], qx, qy, qz, qw)"
    array = validation.real_array("goals", goals, what)
    if array.ndim == 1 and array.shape == (size,):
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != size or array.shape[0] < 1:
        raise ValueError(f"goals must have shape {what} for goal_type={goal_type!r}, got shape {array.shape}")
    if size == 7:
        rotations.check_unit("goals", array[:, 3:])
    return array


def _as_deadlines(deadlines: object, n_goals: int) -> np.ndarray:
    array = np.atleast_1d(validation.real_array("deadlines", deadlines, "one time per goal in seconds"))
    if array.shape != (n_goals,):
        raise ValueError(f"deadlines must have one entry per goal (goals has {n_goals}), got shape {array.shape}")
    if array[0] <= 0.0 or np.any(np.diff(array) <= 0.0):
        raise ValueError(f"deadlines must be positive and strictly increasing [s], got {array.tolist()}")
    return array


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
      both limits, -limit_weight per joint at a limit.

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
    rotation_weight: float | None = None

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


class ReachTask:
    """Reach goal i by deadline i, for every goal in turn.

    Goal i is active from the previous deadline (0 for the first goal) up to its own deadline; the
    error of goal i is measured at its deadline. After the last deadline the episode ends.

    Args:
        model: the arm's model (used for the reach check and goal sampling).
        goals: (n_goals, 3) goal positions in the world [m], or with `goal_type="pose"` (n_goals, 7)
            poses (x, y, z [m], qx, qy, qz, qw: a unit quaternion of the end-effector frame in the
            world); for "random" sampling, only their number matters.
        deadlines: (n_goals,) strictly increasing deadlines [s].
        goal_sampling: "fixed" (always `goals`) or "random" (reachable goals drawn at each reset).
        success_tolerance: largest deadline error that counts as a success [m].
        reward: the reward's settings (`RewardConfig`, whose docstring defines every term).
        control_dt_s: control period [s]; deadlines are counted in whole control steps, rounded up
            when a deadline is not a multiple of it.
        goal_type: "position" or "pose": a pose goal is reached when the position is within
            `success_tolerance` [m] and the orientation within `rotation_tolerance` [rad, geodesic].
        rotation_tolerance: largest deadline angle that counts as a success [rad] (pose goals).
    """

    def __init__(
        self,
        model: RobotModel,
        goals: object,
        deadlines: object,
        goal_sampling: str = "fixed",
        success_tolerance: float = 0.01,
        reward: RewardConfig | None = None,
        control_dt_s: float = 1e-3,
        *,
        goal_type: str = "position",
        rotation_tolerance: float = 0.05,
    ) -> None:
        validation.choice("goal_sampling", goal_sampling, GOAL_SAMPLING_MODES)
        self.goal_type = validation.choice("goal_type", goal_type, GOAL_TYPES)
        self.is_pose = goal_type == "pose"
        self.success_tolerance = validation.real("success_tolerance", success_tolerance, "a distance > 0 m", _positive)
        self.rotation_tolerance = validation.real(
            "rotation_tolerance", rotation_tolerance, "an angle > 0 rad", _positive
        )
        self.reward = _resolved_reward(reward if reward is not None else RewardConfig(), goal_type)
        self.model = model
        self.sphere = model.reach_sphere
        self.goal_region = GoalRegion.of(self.sphere)
        self.fixed_goals = _as_goals(goals, goal_type)
        self.deadlines = _as_deadlines(deadlines, self.fixed_goals.shape[0])
        for i, goal in enumerate(self.fixed_goals[:, :3]):
            if goal_sampling == "fixed" and not self.sphere.within_reach(goal):
                distance = self.sphere.distance_m(goal)
                raise ValueError(
                    f"goal {i} {goal.tolist()} is out of reach: {distance:.3f} m from the shoulder, "
                    f"farther than the arm's reach of {self.sphere.radius_m:.3f} m"
                )
        self.goal_sampling = goal_sampling
        self.set_goals(self.fixed_goals)
        self.control_dt_s = float(control_dt_s)
        self.deadline_steps = np.ceil(self.deadlines / self.control_dt_s - 1e-9).astype(np.int64)
        self.deadline_steps_list = self.deadline_steps.tolist()
        self.horizon_steps: int = self.deadline_steps_list[-1]
        """Episode length in control steps: the step of the last deadline."""
        if np.any(np.diff(self.deadline_steps) <= 0):
            raise ValueError(
                f"deadlines {self.deadlines.tolist()} fall in the same control step of {self.control_dt_s} s"
            )

    def copy(self) -> ReachTask:
        """A task with the same settings and goals, and state of its own (one per arm of a vector env)."""
        task = ReachTask(
            self.model,
            self.fixed_goals,
            self.deadlines,
            self.goal_sampling,
            self.success_tolerance,
            self.reward,
            self.control_dt_s,
            goal_type=self.goal_type,
            rotation_tolerance=self.rotation_tolerance,
        )
        task.set_goals(self.goals)
        return task

    @property
    def n_goals(self) -> int:
        """Number of goals (and deadlines) per episode."""
        return int(self.deadlines.shape[0])

    def reset(self, rng: np.random.Generator, p_world_start: np.ndarray) -> np.ndarray:
        """Choose this episode's goals (drawn from `rng` when sampling is "random"); returns them."""
        goals = self.fixed_goals if self.goal_sampling == "fixed" else self.sample_goals(rng, p_world_start)
        self.set_goals(goals)
        return self.goals

    @property
    def goal_size(self) -> int:
        """Numbers per goal: 3 (position) or 7 (pose)."""
        return GOAL_SIZES[self.goal_type]

    def set_goals(self, goals: np.ndarray) -> None:
        """Make `goals` (n_goals, 3) [m] or (n_goals, 7) poses this episode's goals (a copy is kept), with
        their positions `p_goals` and, for poses, their canonical quaternions and rotation matrices."""
        self.goals = np.array(goals, dtype=np.float64)
        self.p_goals = self.goals[:, :3].copy()
        self.p_goals_f32 = self.p_goals.astype(np.float32)
        self.p_goals_f32_list = self.p_goals_f32.tolist()  # exact float32 values as Python floats
        self.p_goals_list = self.p_goals.tolist()
        if self.is_pose:
            self.quat_goals = rotations.canonical(self.goals[:, 3:])
            self.quat_goals_list = self.quat_goals.tolist()
            self.quat_goals_f32 = self.quat_goals.astype(np.float32).astype(np.float64)  # as observed
            self.rotation_goals = np.stack([rotations.to_matrix(quat) for quat in self.quat_goals])

    def sample_goals(self, rng: np.random.Generator, p_world_start: np.ndarray) -> np.ndarray:
        """Reachable goals: end-effector positions (poses, for pose goals) of uniform random in-limit
        configurations, kept when the position falls in the task's `GoalRegion`. Both goal types draw
        the same configurations, so the positions of a seed's pose goals are its position goals."""
        lower, upper = self.model.spec.position_limits
        goals = np.empty((self.n_goals, self.goal_size))
        previous = np.asarray(p_world_start, dtype=np.float64)
        for i in range(self.n_goals):
            for _ in range(100_000):
                q = rng.uniform(lower, upper)
                if self.is_pose:
                    candidate, rotation = self.model.fk_pose(q)
                else:
                    candidate = self.model.fk(q)
                if self.goal_region.accepts(candidate, previous):
                    break
            else:
                raise RuntimeError("goal sampling found no goal in the goal region in 100000 draws")
            goals[i, :3] = previous = candidate
            if self.is_pose:
                goals[i, 3:] = rotations.from_matrix(rotation)
        return goals

    def goal_index(self, step: int) -> int:
        """Index of the goal active during control step `step` (from time step*dt to (step+1)*dt):
        the first goal whose deadline is later than the step's start; the last goal afterwards."""
        return min(bisect.bisect_right(self.deadline_steps_list, step), self.n_goals - 1)

    def active_goal(self, step: int) -> tuple[int, int]:
        """(the goal active during control step `step`, the step of its deadline)."""
        index = self.goal_index(step)
        return index, self.deadline_steps_list[index]

    def active_goal_rows(self, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`active_goal` of each arm's step count (N,): goal indices and their deadline steps."""
        index = np.minimum(np.searchsorted(self.deadline_steps, steps, side="right"), self.n_goals - 1)
        return index, self.deadline_steps[index]

    def time_left_s(self, step: int | np.ndarray, deadline_step: int | np.ndarray) -> float | np.ndarray:
        """Time [s] from the start of control step `step` to the deadline at step `deadline_step` (0 after it)."""
        if isinstance(step, np.ndarray):
            return np.maximum(0.0, (deadline_step - step) * self.control_dt_s)
        return max(0.0, (deadline_step - step) * self.control_dt_s)

    def record_deadline(self, errors_m: np.ndarray, *, step: int, goal_index: int, distance_m: float) -> np.ndarray:
        """The deadline errors [m] after control step `step`: `errors_m` with `distance_m` appended when the
        step ends at goal `goal_index`'s deadline (read-only: every info until the next deadline holds it)."""
        if step != self.deadline_steps_list[goal_index]:
            return errors_m
        errors = np.append(errors_m, distance_m)
        errors.setflags(write=False)
        return errors

    def record_deadline_rows(
        self,
        errors_m: np.ndarray,
        *,
        steps: np.ndarray,
        goal_index: np.ndarray,
        distance_m: np.ndarray,
        rows: np.ndarray,
    ) -> None:
        """`record_deadline` for a batch, in place: errors_m (N, n_goals) [m], NaN where not yet passed;
        only the arms in `rows` (bool, (N,)) stepped."""
        at_deadline = (steps == self.deadline_steps[goal_index]) & rows
        if at_deadline.any():
            errors_m[at_deadline, goal_index[at_deadline]] = distance_m[at_deadline]

    def is_success_rows(
        self, deadline_errors_m: np.ndarray, deadline_rotation_errors_rad: np.ndarray | None = None
    ) -> np.ndarray:
        """`is_success` per arm of (N, n_goals) errors [m] and, for pose goals, angles [rad] (NaN, a
        deadline not passed, is no success)."""
        reached = np.all(deadline_errors_m <= self.success_tolerance, axis=1)
        if self.is_pose:
            reached &= np.all(deadline_rotation_errors_rad <= self.rotation_tolerance, axis=1)
        return reached

    def is_success(
        self, deadline_errors_m: Sequence[float], deadline_rotation_errors_rad: Sequence[float] | None = None
    ) -> bool:
        """True iff every goal's error at its deadline [m] is within the tolerance and, for pose goals,
        every deadline angle [rad] within the rotation tolerance."""
        errors = np.asarray(deadline_errors_m)
        reached = errors.shape == (self.n_goals,) and bool(np.all(errors <= self.success_tolerance))
        if self.is_pose:
            angles = np.asarray(deadline_rotation_errors_rad)
            reached = reached and angles.shape == (self.n_goals,) and bool(np.all(angles <= self.rotation_tolerance))
        return reached

    def step_reward_terms(
        self,
        distance_m: float,
        *,
        tau_normalised: np.ndarray,
        limits: StateLimits,
        deviation: np.ndarray,
        rotation_rad: float | None = None,
    ) -> dict[str, float]:
        """`reward_terms` of one step, reading the speed and limit inputs from the state's deviation
        (`StateLimits.deviation`) only where their weights ask for them; `rotation_rad` is the angle to
        the goal's orientation (pose goals)."""
        r = self.reward
        speed = limits.speed_fraction(deviation) if r.speed_weight else None
        clearance = limits.clearance_rad(deviation) if r.limit_weight else None
        terms = self.reward_terms(distance_m, tau_normalised, speed, clearance)
        if self.is_pose:
            self._add_rotation_term(terms, distance_m, rotation_rad)
        return terms

    def step_reward_terms_rows(
        self,
        distance_m: np.ndarray,
        *,
        tau_normalised: np.ndarray,
        limits: StateLimits,
        deviation: np.ndarray,
        rotation_rad: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """`step_reward_terms` for a batch of arms (`reward_terms_rows`)."""
        r = self.reward
        speed = limits.speed_fraction(deviation) if r.speed_weight else None
        clearance = limits.clearance_rad(deviation) if r.limit_weight else None
        terms = self.reward_terms_rows(distance_m, tau_normalised, speed, clearance)
        if self.is_pose:
            self._add_rotation_term(terms, distance_m, rotation_rad)
        return terms

    def _add_rotation_term(self, terms: dict, distance_m: Any, rotation_rad: Any) -> None:
        """Pose goals: `reward_rotation` after the other dense terms, or the sparse term's angle test
        (one arm's floats or rows of them, in place)."""
        if self.reward.reward_type == "sparse":
            missed = (np.asarray(distance_m) > self.success_tolerance) | (
                np.asarray(rotation_rad) > self.rotation_tolerance
            )
            terms["reward_sparse"] = -missed.astype(np.float64) if np.ndim(missed) else -float(missed)
            return
        rotation = -self.reward.rotation_weight * rotation_rad
        terms["reward_rotation"] = float(rotation) if np.ndim(rotation) == 0 else rotation

    def reward_terms(
        self,
        distance_m: float,
        tau_normalised: np.ndarray,
        speed_fraction: np.ndarray | None = None,
        limit_clearance_rad: np.ndarray | None = None,
    ) -> dict[str, float]:
        """Reward terms of one step (`RewardConfig` defines them); they sum to the reward.

        tau_normalised: applied torques over their limits; speed_fraction: |dq| over the speed
        limits after the step (needed only when speed_weight > 0); limit_clearance_rad: each joint's
        distance to its nearer position limit after the step (needed only when limit_weight > 0).
        """
        r = self.reward
        if r.reward_type == "sparse":
            return {"reward_sparse": -float(distance_m > self.success_tolerance)}
        effort = 0.0
        if r.effort_weight:
            effort = -r.effort_weight * float(tau_normalised.dot(tau_normalised)) / tau_normalised.size
        precision = 0.0
        if r.precision_weight:
            precision = -r.precision_weight * -math.expm1(-distance_m / r.precision_scale_m)
        terms = {
            "reward_distance": -float(distance_m),
            "reward_effort": effort,
            "reward_precision": precision,
            "reward_speed": float(self._speed_term(speed_fraction)) if r.speed_weight else 0.0,
        }
        if r.limit_weight:
            terms["reward_limit"] = float(self._limit_term(limit_clearance_rad))
        return terms

    def reward_terms_rows(
        self,
        distance_m: np.ndarray,
        tau_normalised: np.ndarray,
        speed_fraction: np.ndarray | None = None,
        limit_clearance_rad: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """`reward_terms` for a batch of arms: distances (batch,), the other arguments (batch, n);
        each term a (batch,) float64 array. Each row equals `reward_terms` of that arm to the bit
        (`np.vecdot` is the row-wise `dot`, `math.expm1` is applied element by element)."""
        r = self.reward
        if r.reward_type == "sparse":
            return {"reward_sparse": -(distance_m > self.success_tolerance).astype(np.float64)}
        shape = distance_m.shape
        effort = np.zeros(shape)
        if r.effort_weight:
            effort = -r.effort_weight * np.vecdot(tau_normalised, tau_normalised) / tau_normalised.shape[-1]
        precision = np.zeros(shape)
        if r.precision_weight:
            expm1 = [math.expm1(x) for x in (-distance_m / r.precision_scale_m).tolist()]
            precision = -r.precision_weight * -np.array(expm1)
        terms = {
            "reward_distance": -distance_m,
            "reward_effort": effort,
            "reward_precision": precision,
            "reward_speed": self._speed_term(speed_fraction) if r.speed_weight else np.zeros(shape),
        }
        if r.limit_weight:
            terms["reward_limit"] = self._limit_term(limit_clearance_rad)
        return terms

    def _speed_term(self, speed_fraction: np.ndarray | None) -> np.ndarray:
        """The speed term over the last axis: one arm's (n,) speed fractions or rows of them."""
        if speed_fraction is None:
            raise ValueError("speed_weight > 0 needs the joint speeds as fractions of their limits")
        r = self.reward
        return -r.speed_weight * np.maximum(speed_fraction - r.speed_threshold, 0.0).sum(axis=-1)

    def _limit_term(self, limit_clearance_rad: np.ndarray | None) -> np.ndarray:
        """The limit term over the last axis: one arm's (n,) clearances [rad] or rows of them."""
        if limit_clearance_rad is None:
            raise ValueError("limit_weight > 0 needs the joints' distances to their position limits")
        r = self.reward
        return -r.limit_weight * np.maximum(1.0 - limit_clearance_rad / r.limit_margin_rad, 0.0).sum(axis=-1)

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Mapping | Sequence | None
    ) -> np.ndarray | float:
        """Reward for achieved vs desired goals of shape (3,) or (batch, 3) (pose goals: 7 and (batch, 7),
        q and -q the same orientation), for HER relabelling.

        Uses `reward_effort`, `reward_speed` and `reward_limit` from `info` (a dict, or one dict per batch
        row) for the dense reward: none depends on the goal. On the env's own observations it gives back
        the step reward to the bit (the same operations in the same order, `math.expm1` included).
        """
        r = self.reward
        achieved, desired = np.asarray(achieved_goal), np.asarray(desired_goal)
        distance = goal_distance(achieved[..., :3], desired[..., :3])
        angle = rotations.angle_rad(achieved[..., 3:], desired[..., 3:]) if self.is_pose else None
        if r.reward_type == "sparse":
            missed = distance > self.success_tolerance
            if angle is not None:
                missed |= angle > self.rotation_tolerance
            return -missed.astype(np.float64)
        effort = _term_from_info(info, "reward_effort", distance.shape)
        speed = _term_from_info(info, "reward_speed", distance.shape)
        # math.expm1 element by element, as the step does: numpy's expm1 differs from it by an ulp.
        scaled = (-distance / r.precision_scale_m).ravel().tolist()
        expm1 = np.array([math.expm1(x) for x in scaled], dtype=np.float64).reshape(distance.shape)
        precision = -r.precision_weight * -expm1
        # Summed in the order the env sums the step's terms, so the bits agree.
        total = -distance + effort + precision + speed
        if r.limit_weight:  # added only when the step has the term, so the other rewards keep their bits
            total = total + _term_from_info(info, "reward_limit", distance.shape)
        if angle is not None:
            total = total + -r.rotation_weight * angle
        return total


def _resolved_reward(reward: RewardConfig, goal_type: str) -> RewardConfig:
    """The reward settings with `rotation_weight` resolved: the default for pose goals; a ValueError when
    one is given for position goals (which have no orientation to weigh)."""
    if goal_type == "position":
        if reward.rotation_weight is not None:
            raise ValueError(f"rotation_weight needs goal_type='pose', got rotation_weight={reward.rotation_weight!r}")
        return reward
    if reward.rotation_weight is None:
        return replace(reward, rotation_weight=DEFAULT_ROTATION_WEIGHT)
    return reward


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
