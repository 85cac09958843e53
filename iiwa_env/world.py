"""The world every engine simulates: its rate, gravity, speed clamp, the bound of damping applied once per
physics step, and the layout of several arms.

One place for these constants, so the engines, the env's parts and the evaluation read the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from iiwa_env.robots import RobotModel, worst_loop_gain

PHYSICS_HZ = 1000
"""Physics steps per second [Hz]: every env steps its engine at this rate, whatever its control rate."""
PHYSICS_DT_S = 1.0 / PHYSICS_HZ
"""One physics step [s]."""
GRAVITY_MPS2 = -9.81
"""Gravity along the world's z axis [m/s^2]."""
MAX_JOINT_SPEED_RADPS = 100.0
"""The engines clamp every joint's speed to this (PyBullet's own default, set explicitly) [rad/s]."""
ARM_SPACING_M = 3.0
"""Distance between neighbouring arms' bases in a world of several [m] (the iiwa reaches 1.3 m)."""
GOAL_COLOURS_RGBA = (
    (1.0, 0.41, 0.71, 0.8),  # goal 1: pink, as in the report
    (1.0, 0.85, 0.0, 0.8),  # goal 2: yellow
    (0.2, 0.8, 0.9, 0.8),
    (0.5, 0.9, 0.3, 0.8),
)
"""Marker colours of goals 1, 2, ... (cycled) in the engine's window and the replay pages."""

DAMPING_STABILITY_BOUND = 2.0
"""The explicit damping term -D dq, applied once per physics step of dt, is stable only while
dt * max eig(M(q)^-1 D) < 2 (the explicit-Euler bound); past it, more damping makes the arm faster."""


def damping_stability_margin(model: RobotModel, damping_nms: np.ndarray, dt_s: float = PHYSICS_DT_S) -> float:
    """dt * max eig(M(q)^-1 D) for a diagonal damping D [N m s/rad] applied explicitly once per physics step
    (`worst_loop_gain` over the workspace sample); stable below `DAMPING_STABILITY_BOUND`."""
    d = np.diag(np.asarray(damping_nms, dtype=np.float64))
    return worst_loop_gain(model, lambda q: d, dt_s=dt_s)


@dataclass(frozen=True)
class SimWorld:
    """What a simulator is built with besides the arm, the same for every engine: its physics step [s], a
    window (`gui`, PyBullet's only), the physics steps per `step` call (the torque held over them), and the
    arms in it. ValueError naming the field when one is out of range."""

    time_step_s: float = PHYSICS_DT_S
    gui: bool = False
    steps_per_call: int = 1
    n_arms: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_step_s) and self.time_step_s > 0):
            raise ValueError(f"time_step_s must be a finite number > 0, got {self.time_step_s!r}")
        if self.steps_per_call < 1:
            raise ValueError(f"steps_per_call must be >= 1, got {self.steps_per_call}")
        if not isinstance(self.n_arms, int) or self.n_arms < 1:
            raise ValueError(f"n_arms must be a whole number >= 1, got {self.n_arms!r}")


DEFAULT_WORLD = SimWorld()
"""One arm at `PHYSICS_HZ`, headless, one physics step per `step` call (a frozen value, shared safely)."""


def arm_base_positions(n_arms: int, spacing_m: float = ARM_SPACING_M) -> list[tuple[float, float, float]]:
    """Base positions [m] of `n_arms` arms on a square grid in the z = 0 plane, arm 0 at the origin."""
    columns = max(1, math.ceil(math.sqrt(n_arms)))
    return [(spacing_m * (i % columns), spacing_m * (i // columns), 0.0) for i in range(n_arms)]
