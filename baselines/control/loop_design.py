"""Feedback gains for a control period and a loop delay, from the arm's mass matrix.

A joint velocity loop tau = M(q) w (dq_des - dq) held for one control period dt over a pure inertia
is the discrete loop v[k+1] = v[k] - a v[k-n], a = w dt, where n = loop delay / dt (the torque acts
n periods after the state it was computed from). It is stable for a < 2 sin(pi / (2 (2n + 1)))
(`delay_stability_bound`): 2 without delay, 1 at one period, about pi / (2n + 1) for long delays.

The report's laws use constant diagonal gains sized for the lightest configuration of each joint at
1 kHz (`IIWA_VELOCITY_GAINS_NMS`). Scaled down for a slower loop they are far too weak where the arm is
heavy (the iiwa's joint 1 inertia ranges 0.05-3.4 kg m^2 over its workspace; docs/baselines.md). The design
here therefore weights the feedback by M(q) itself: every configuration then sees the same loop a = w dt,
which is placed at a fixed fraction of the bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from iiwa_env import validation
from iiwa_env.robots import RobotModel, worst_loop_gain

LOOP_GAIN_FRACTION = 0.3
"""Designed loop gain w dt as a fraction of `delay_stability_bound`: 0.6 per period at 1 kHz without
delay, the damping of the report's velocity gains at the iiwa's lightest configuration."""

MARGIN_FRACTION = 0.5
"""A gain set is accepted for a timing when its worst loop gain over the workspace is at most this
fraction of the bound (a gain margin of 2, 6 dB)."""

POSITION_TO_VELOCITY_BANDWIDTH = 0.25
"""Position-loop bandwidth over velocity-loop bandwidth: 1/4 places both poles of
s^2 + w s + w w_p at -w/2 (critically damped)."""

MIN_POSITION_BANDWIDTH_PER_S = 10.0
"""A design whose position loop is slower than 10 rad/s (a 0.1 s time constant, 2 % of the report's
5 s segments) is refused: the reference would arrive at a deadline with the arm still settling."""


def delay_stability_bound(delay_steps: float) -> float:
    """Largest stable a = w dt of v[k+1] = v[k] - a v[k-n] for a delay of n >= 0 control periods."""
    return 2.0 * math.sin(math.pi / (2.0 * (2.0 * delay_steps + 1.0)))


@dataclass(frozen=True)
class LoopTiming:
    """The control period and the expected loop delay a law is designed for.

    Args:
        control_dt_s: the env's control period [s] (1 / control_freq).
        loop_delay_s: expected delay from observation to applied torque [s], >= 0.
    """

    control_dt_s: float
    loop_delay_s: float = 0.0

    def __post_init__(self) -> None:
        dt = validation.real("control_dt_s", self.control_dt_s, "a positive period in seconds", lambda x: x > 0.0)
        delay = validation.real(
            "loop_delay_s", self.loop_delay_s, "a delay in seconds in [0, 1]", lambda x: 0.0 <= x <= 1.0
        )
        object.__setattr__(self, "control_dt_s", dt)
        object.__setattr__(self, "loop_delay_s", delay)

    @property
    def delay_steps(self) -> float:
        """The delay in control periods (fractional)."""
        return self.loop_delay_s / self.control_dt_s

    @property
    def stability_bound(self) -> float:
        """`delay_stability_bound` at this delay: the largest stable loop gain per period."""
        return delay_stability_bound(self.delay_steps)

    @property
    def velocity_bandwidth_per_s(self) -> float:
        """Designed velocity-loop bandwidth w [rad/s] = LOOP_GAIN_FRACTION * bound / dt."""
        return LOOP_GAIN_FRACTION * self.stability_bound / self.control_dt_s

    @property
    def position_bandwidth_per_s(self) -> float:
        """Designed position-loop bandwidth [rad/s] (critically damped with the velocity loop)."""
        return POSITION_TO_VELOCITY_BANDWIDTH * self.velocity_bandwidth_per_s

    def check_designable(self, law: str) -> None:
        """ValueError when the position loop this timing allows is too slow for the task."""
        if self.position_bandwidth_per_s < MIN_POSITION_BANDWIDTH_PER_S:
            raise ValueError(
                f"{law}: loop_delay_s={self.loop_delay_s:g} at a control period of {self.control_dt_s:g} s "
                f"allows a position loop of only {self.position_bandwidth_per_s:.1f} rad/s (stable loop gain "
                f"{self.stability_bound:.3f} per period); at least {MIN_POSITION_BANDWIDTH_PER_S:g} rad/s is "
                "needed: use a faster control_freq or a shorter delay"
            )

    def loop_gain(self, model: RobotModel, damping: Callable[[np.ndarray], np.ndarray]) -> float:
        """Worst dt * max eig(M(q)^-1 D(q)) over `workspace_configurations`, where `damping(q)` is the
        law's velocity-feedback matrix [N m s/rad] (symmetric positive semi-definite)."""
        return worst_loop_gain(model, damping, dt_s=self.control_dt_s)

    def accepts(self, model: RobotModel, damping: Callable[[np.ndarray], np.ndarray]) -> bool:
        """Whether the velocity feedback `damping(q)` keeps MARGIN_FRACTION of the bound everywhere."""
        return self.loop_gain(model, damping) <= MARGIN_FRACTION * self.stability_bound
