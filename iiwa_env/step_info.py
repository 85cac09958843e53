"""What an env step reports in `info`: one place for its keys, for one arm's step (the env) or every arm's rows
(the vector env, which adds a `_key` mask per key). The keys are documented in `IiwaReachEnv`'s docstring."""

from __future__ import annotations

from typing import Any

import numpy as np

from iiwa_env.limits import StateLimits


def step_info(
    *,
    distance_m: Any,
    goal_index: Any,
    p_world_ee: np.ndarray,
    tau_nm: np.ndarray,
    torque_clipped: np.ndarray,
    deadline_errors: np.ndarray,
    time_s: Any,
    limits: StateLimits,
    deviation: np.ndarray,
    terms: dict[str, Any],
) -> dict[str, Any]:
    """The info of a step: distance [m] to the active goal, its index, the end-effector position [m], the torques
    applied at the last physics step [N m] and their clip flags, the deadline errors so far [m], the time after
    the step [s], the speed-limit and position-limit flags (`StateLimits.flags` of the state's deviation), and
    the reward terms."""
    at_limit, over_speed = limits.flags(deviation)
    return {
        "distance": distance_m,
        "goal_index": goal_index,
        "ee_pos": p_world_ee,
        "tau": tau_nm,
        "torque_clipped": torque_clipped,
        "deadline_errors": deadline_errors,
        "time_s": time_s,
        "joints_over_speed_limit": over_speed,
        "joints_at_position_limit": at_limit,
        **terms,
    }
