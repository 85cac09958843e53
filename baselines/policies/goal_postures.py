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


class GoalPostures:
    """q*(goal) [rad] of an arm, memoised per goal (3 position or 7 pose values, `controllers.goal_posture`).

    Args:
        model: the arm's Pinocchio model.
        spec: its `RobotSpec` (start and null postures).
        law: the name in the error of an unreachable goal.
    """

    def __init__(self, model: RobotModel, spec: RobotSpec, law: str) -> None:
        self.model, self.spec, self.law = model, spec, law
        self._postures: dict[bytes, np.ndarray] = {}

    def __call__(self, goal: np.ndarray) -> np.ndarray:
        key = goal.tobytes()
        if key not in self._postures:
            if len(self._postures) >= MEMO_SIZE:
                self._postures.clear()
            spec = self.spec
            self._postures[key] = goal_posture(
                self.model, law=self.law, q_from=spec.q_start, goal=goal, index=0, q_null=spec.q_null
            )
        return self._postures[key]


def observed_goal(parts: Any) -> np.ndarray:
    """The active goal of an unpacked observation as float64: p_world_goal (3), or with its quaternion (7)."""
    if parts.quat_world_goal is None:
        return np.asarray(parts.p_world_goal, dtype=np.float64)
    return np.concatenate([parts.p_world_goal, parts.quat_world_goal]).astype(np.float64)
