"""The task's goals: how many numbers a goal is, how given goals and deadlines are checked, and where random
goals are drawn (`GoalRegion`, `sample_goals`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from iiwa_env import rotations, validation
from iiwa_env.robots import ReachSphere, RobotModel

GOAL_SAMPLING_MODES = ("fixed", "random")
GOAL_SIZES = {"position": 3, "pose": 7}
"""Numbers per goal: a position (x, y, z) [m], or a pose (x, y, z, qx, qy, qz, qw) in Pinocchio's XYZQUAT order."""
MAX_GOAL_DRAWS = 100_000
"""Configurations drawn for one goal before the draw gives up (the region holds about a third of them)."""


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


def as_goals(goals: object, goal_type: str) -> np.ndarray:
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


def as_deadlines(deadlines: object, n_goals: int) -> np.ndarray:
    array = np.atleast_1d(validation.real_array("deadlines", deadlines, "one time per goal in seconds"))
    if array.shape != (n_goals,):
        raise ValueError(f"deadlines must have one entry per goal (goals has {n_goals}), got shape {array.shape}")
    if array[0] <= 0.0 or np.any(np.diff(array) <= 0.0):
        raise ValueError(f"deadlines must be positive and strictly increasing [s], got {array.tolist()}")
    return array


def sample_goals(
    model: RobotModel,
    region: GoalRegion,
    rng: np.random.Generator,
    *,
    p_world_start: np.ndarray,
    n_goals: int,
    goal_type: str,
    admits: Callable[[np.ndarray], bool] | None = None,
) -> np.ndarray:
    """Reachable goals: end-effector positions (poses, for pose goals) of uniform random in-limit
    configurations, kept when the position falls in `region` after the previous goal (the first after
    p_world_start [m]) and, with `admits`, when admits(q) holds for the configuration (a scene: q clear of
    every obstacle, so the goal has a collision-free IK solution within the limits). Both goal types draw
    the same configurations, so the positions of a seed's pose goals are its position goals."""
    is_pose = goal_type == "pose"
    lower, upper = model.spec.position_limits
    goals = np.empty((n_goals, GOAL_SIZES[goal_type]))
    previous = np.asarray(p_world_start, dtype=np.float64)
    for i in range(n_goals):
        for _ in range(MAX_GOAL_DRAWS):
            q = rng.uniform(lower, upper)
            if is_pose:
                candidate, rotation = model.fk_pose(q)
            else:
                candidate = model.fk(q)
            if region.accepts(candidate, previous) and (admits is None or admits(q)):
                break
        else:
            if admits is not None:
                raise ValueError(
                    f"the scene leaves no reachable goal {i + 1}: no collision-free configuration in "
                    f"{MAX_GOAL_DRAWS} draws puts the end effector in the goal region"
                )
            raise RuntimeError(f"goal sampling found no goal in the goal region in {MAX_GOAL_DRAWS} draws")
        goals[i, :3] = previous = candidate
        if is_pose:
            goals[i, 3:] = rotations.from_matrix(rotation)
    return goals
