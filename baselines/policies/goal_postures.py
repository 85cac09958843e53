"""The IK solution of an observed goal, memoised: what `goal_posture` (a feature) and `goal_posture_rate` (an
expert) share. q*(goal) comes from `controllers.goal_posture` from the arm's start posture, so it is a
function of the goal alone."""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control.controllers import goal_posture
from iiwa_env.robots import RobotModel, RobotSpec

MEMO_SIZE = 256
"""Goals whose IK solution `GoalPostures` keeps (an episode has two; the memo is emptied when full)."""


class PostureSolver:
    """What solves an arm's goal postures (`controllers.goal_posture`): the base of the two below, both called
    as `solver(goal, time_left_s)` with the observed goal and the time left to its deadline [s], and reset at
    each episode's start.

    Args:
        model: the arm's Pinocchio model.
        spec: its `RobotSpec` (start and null postures).
        law: the name in the error of an unreachable goal.
    """

    def __init__(self, model: RobotModel, spec: RobotSpec, law: str) -> None:
        self.model, self.spec, self.law = model, spec, law

    def reset(self) -> None:
        """A new episode."""

    def __call__(self, goal: np.ndarray, time_left_s: float) -> np.ndarray:
        raise NotImplementedError


class GoalPostures(PostureSolver):
    """q*(goal) [rad] of an arm, memoised per goal (3 position or 7 pose values), each from the start posture: a
    function of the goal alone (the time left is not used, and nothing of an episode is kept)."""

    def __init__(self, model: RobotModel, spec: RobotSpec, law: str) -> None:
        super().__init__(model, spec, law)
        self._postures: dict[bytes, np.ndarray] = {}

    def __call__(self, goal: np.ndarray, time_left_s: float) -> np.ndarray:
        key = goal.tobytes()
        if key not in self._postures:
            if len(self._postures) >= MEMO_SIZE:
                self._postures.clear()
            spec = self.spec
            self._postures[key] = goal_posture(
                self.model, law=self.law, q_from=spec.q_start, goal=goal, index=0, q_null=spec.q_null
            )
        return self._postures[key]


LEG_TRAVEL_SHARE = 0.4
"""Share of a leg's time left that `ChainedGoalPostures` lets the farthest-moving joint take at its speed limit
(`pose_branch.travel_s`): the expert moves at up to 0.48-0.6 of the limits (its speed fraction, and the action
range over the background damping), and the rest of the leg is for starting, stopping and settling."""


class ChainedGoalPostures(PostureSolver):
    """q*(goal) [rad] of each goal of an episode solved from the previous goal's q* (the first from the start
    posture), with a branch whose travel fits `LEG_TRAVEL_SHARE` of the time left when the goal is first seen:
    the IK chain the scripted laws plan. `GoalPostures` solves every goal from the start posture, so a second
    goal's solution can lie on a branch farther from the first's than the leg leaves time to travel.

    A function of the episode's goals and of the time left at each goal's first observation, so it is state of
    the episode: `reset()` at its start.
    """

    def __init__(self, model: RobotModel, spec: RobotSpec, law: str) -> None:
        super().__init__(model, spec, law)
        self._key: bytes | None = None
        self._posture: np.ndarray | None = None
        self._index = 0

    def reset(self) -> None:
        """A new episode: the next goal is solved from the start posture."""
        self._key, self._posture, self._index = None, None, 0

    def __call__(self, goal: np.ndarray, time_left_s: float) -> np.ndarray:
        key = goal.tobytes()
        if key != self._key:
            first = self._posture is None
            q_from = self.spec.q_start if first else self._posture
            max_travel_s = np.inf if first else LEG_TRAVEL_SHARE * max(float(time_left_s), 0.0)
            self._posture = goal_posture(
                self.model,
                law=self.law,
                q_from=q_from,
                goal=goal,
                index=self._index,
                q_null=self.spec.q_null,
                max_travel_s=max_travel_s,
            )
            self._key = key
            self._index += 1
        return self._posture


def observed_goal(parts: Any) -> np.ndarray:
    """The active goal of an unpacked observation as float64: p_world_goal (3), or with its quaternion (7)."""
    if parts.quat_world_goal is None:
        return np.asarray(parts.p_world_goal, dtype=np.float64)
    return np.concatenate([parts.p_world_goal, parts.quat_world_goal]).astype(np.float64)
