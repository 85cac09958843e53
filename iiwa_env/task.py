"""The reaching task: goals with deadlines, the goal active at each step, and success.

The task is robot-agnostic: it sees the arm only through a `RobotModel` (forward kinematics for
sampling reachable goals and for the reach check) and never through iiwa-specific numbers. Its goals'
checks and draw are in `iiwa_env.goals`, its reward in `iiwa_env.reward`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from iiwa_env import rotations, validation
from iiwa_env.goals import GOAL_SAMPLING_MODES, GOAL_SIZES, GoalRegion, as_deadlines, as_goals, sample_goals
from iiwa_env.reward import Reward, RewardConfig, resolved_reward
from iiwa_env.robots import GOAL_TYPES, RobotModel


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
        n_arms: episodes held at once, one per arm (`rows`; a vector env's arms, 1 for the single env).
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
        n_arms: int = 1,
    ) -> None:
        validation.choice("goal_sampling", goal_sampling, GOAL_SAMPLING_MODES)
        self.goal_type = validation.choice("goal_type", goal_type, GOAL_TYPES)
        self.is_pose = goal_type == "pose"
        self.success_tolerance = validation.real("success_tolerance", success_tolerance, "a distance > 0 m", _positive)
        self.rotation_tolerance = validation.real(
            "rotation_tolerance", rotation_tolerance, "an angle > 0 rad", _positive
        )
        self.reward = resolved_reward(reward if reward is not None else RewardConfig(), goal_type)
        self.reward_function = Reward(self.reward, self.success_tolerance, self.rotation_tolerance, self.is_pose)
        """The reward of a step and `compute_reward` (`iiwa_env.reward.Reward`)."""
        self.model = model
        self.sphere = model.reach_sphere
        self.goal_region = GoalRegion.of(self.sphere)
        self.fixed_goals = as_goals(goals, goal_type)
        self.deadlines = as_deadlines(deadlines, self.fixed_goals.shape[0])
        for i, goal in enumerate(self.fixed_goals[:, :3]):
            if goal_sampling == "fixed" and not self.sphere.within_reach(goal):
                distance = self.sphere.distance_m(goal)
                raise ValueError(
                    f"goal {i} {goal.tolist()} is out of reach: {distance:.3f} m from the shoulder, "
                    f"farther than the arm's reach of {self.sphere.radius_m:.3f} m"
                )
        self.goal_sampling = goal_sampling
        self.rows = GoalRows(self.fixed_goals, n_arms=n_arms, is_pose=self.is_pose)
        """Every arm's goals of its current episode, in the forms a step reads."""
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

    def for_arms(self, n_arms: int) -> ReachTask:
        """A task with the same settings and goals whose `rows` hold the episodes of `n_arms` arms (a vector env's)."""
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
            n_arms=n_arms,
        )
        for arm in range(n_arms):  # the rows start at the fixed goals; this task's may have been drawn
            task.set_goals(self.goals, arm=arm)
        return task

    @property
    def n_goals(self) -> int:
        """Number of goals (and deadlines) per episode."""
        return int(self.deadlines.shape[0])

    def reset(
        self,
        rng: np.random.Generator,
        p_world_start: np.ndarray,
        admits: Callable[[np.ndarray], bool] | None = None,
        *,
        arm: int = 0,
    ) -> np.ndarray:
        """Choose arm `arm`'s episode goals (drawn from `rng` when sampling is "random", from configurations q with
        admits(q) when given: a scene's collision check); returns them (a view of its row)."""
        goals = self.fixed_goals if self.goal_sampling == "fixed" else self.sample_goals(rng, p_world_start, admits)
        self.set_goals(goals, arm=arm)
        return self.rows.goals[arm]

    @property
    def goal_size(self) -> int:
        """Numbers per goal: 3 (position) or 7 (pose)."""
        return GOAL_SIZES[self.goal_type]

    def set_goals(self, goals: np.ndarray, *, arm: int = 0) -> None:
        """Make `goals` (n_goals, 3) [m] or (n_goals, 7) poses arm `arm`'s episode goals (`rows`); for the first
        arm, also the Python lists the single env reads at every step (exact float values)."""
        self.rows.set_row(arm, goals)
        if arm == 0:
            self.p_goals_f32_list = self.rows.p_goals_f32[0].tolist()
            self.p_goals_list = self.rows.p_goals[0].tolist()
            if self.is_pose:
                self.quat_goals_list = self.rows.quat_goals[0].tolist()
                self.quat_goals_f32_list = self.rows.quat_goals_f32[0].tolist()

    def sample_goals(
        self, rng: np.random.Generator, p_world_start: np.ndarray, admits: Callable[[np.ndarray], bool] | None = None
    ) -> np.ndarray:
        """This task's random goals (`goals.sample_goals` in its `GoalRegion`)."""
        return sample_goals(
            self.model,
            self.goal_region,
            rng,
            p_world_start=p_world_start,
            n_goals=self.n_goals,
            goal_type=self.goal_type,
            admits=admits,
        )

    @property
    def goals(self) -> np.ndarray:
        """The first arm's goals (n_goals, 3) [m] or (n_goals, 7) poses (a view of `rows`)."""
        return self.rows.goals[0]

    @property
    def p_goals(self) -> np.ndarray:
        """The first arm's goal positions (n_goals, 3) [m]."""
        return self.rows.p_goals[0]

    def goal_index(self, step: int) -> int:
        """Index of the goal active during control step `step` (from time step*dt to (step+1)*dt):
        the first goal whose deadline is later than the step's start; the last goal afterwards."""
        return self.active_goal(step)[0]

    def active_goal(self, step: int) -> tuple[int, int]:
        """(the goal active during control step `step`, the step of its deadline): `active_goal_rows` of one arm."""
        index, deadline_step = self.active_goal_rows(np.array([step]))
        return int(index[0]), int(deadline_step[0])

    def active_goal_rows(self, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`goal_index` of each arm's step count (N,), and the steps of those goals' deadlines."""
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
        """Per arm of (N, n_goals) errors [m] and, for pose goals, angles [rad]: whether every goal's error at its
        deadline is within the tolerance (and every angle within the rotation tolerance). NaN, a deadline not
        passed, is no success."""
        reached = np.all(deadline_errors_m <= self.success_tolerance, axis=1)
        if self.is_pose:
            reached &= np.all(deadline_rotation_errors_rad <= self.rotation_tolerance, axis=1)
        return reached

    def is_success(
        self, deadline_errors_m: Sequence[float], deadline_rotation_errors_rad: Sequence[float] | None = None
    ) -> bool:
        """`is_success_rows` of one arm's deadline errors [m] (and angles [rad]) so far: False until every
        deadline has passed."""
        errors = np.asarray(deadline_errors_m, dtype=np.float64)
        if errors.shape != (self.n_goals,):
            return False
        angles = None
        if self.is_pose:
            angles = np.asarray(deadline_rotation_errors_rad, dtype=np.float64)
            if angles.shape != (self.n_goals,):
                return False
            angles = angles[None]
        return bool(self.is_success_rows(errors[None], angles)[0])


class GoalRows:
    """The goals of N episodes, one row per arm, in the forms a step reads: `goals` (N, n_goals, 3 or 7),
    `p_goals` [m] and `p_goals_f32` (float32: the values the observation shows); for pose goals `quat_goals`
    (canonical, qw >= 0), `quat_goals_f32` (their float32 values in float64) and `rotation_goals`
    (N, n_goals, 3, 3). Every row starts as `goals` (n_goals, 3 or 7)."""

    def __init__(self, goals: np.ndarray, *, n_arms: int, is_pose: bool) -> None:
        validation.integer("n_arms", n_arms, "a whole number of arms >= 1", lambda n: n >= 1)
        n_goals, size = goals.shape
        self.is_pose = is_pose
        self.goals = np.zeros((n_arms, n_goals, size))
        self.p_goals_f32 = np.zeros((n_arms, n_goals, 3), dtype=np.float32)
        if is_pose:
            self.quat_goals = np.zeros((n_arms, n_goals, 4))
            self.quat_goals_f32 = np.zeros((n_arms, n_goals, 4))
            self.rotation_goals = np.zeros((n_arms, n_goals, 3, 3))
        for arm in range(n_arms):
            self.set_row(arm, goals)

    def set_row(self, arm: int, goals: np.ndarray) -> None:
        """Row `arm` from `goals` (n_goals, 3 or 7): copied, and every derived form with it."""
        goals = np.asarray(goals, dtype=np.float64)
        if goals.shape != self.goals.shape[1:]:
            raise ValueError(f"goals must have shape {self.goals.shape[1:]}, got {goals.shape}")
        self.goals[arm] = goals
        self.p_goals_f32[arm] = goals[:, :3]  # rounded to float32 on assignment, as astype rounds
        if self.is_pose:
            quats = rotations.canonical(goals[:, 3:])
            self.quat_goals[arm] = quats
            self.quat_goals_f32[arm] = quats.astype(np.float32)
            self.rotation_goals[arm] = [rotations.to_matrix(quat) for quat in quats]

    @property
    def p_goals(self) -> np.ndarray:
        """The goals' positions (N, n_goals, 3) [m] (a view of `goals`)."""
        return self.goals[..., :3]


def _positive(x: float) -> bool:
    return x > 0.0
