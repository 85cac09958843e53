"""StateLimits: where a joint state (q, dq) stands against the arm's position and speed limits.

The env and the vector env flag, reward and report limits through one object, on one arm's (2 n,)
state or on a batch's (N, 2 n) rows: the deviation |(q, dq) - (mid-range, 0)| is computed once per
state, and every flag and reward input is read from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from iiwa_env.robots import RobotSpec

POSITION_LIMIT_MARGIN_RAD = 1e-3
"""A joint within this of its range's end counts as at its position limit in info."""


@dataclass(frozen=True)
class StateLimits:
    """The limits of one arm as the state (q, dq) sees them.

    Attributes:
        n_joints: joints of the arm.
        dq_max_radps: speed limits [rad/s], (n,).
        centre: (mid-range q [rad], zero dq), (2 n,).
        half_width: beyond this deviation from the centre a joint is at a position limit (half range
            less `POSITION_LIMIT_MARGIN_RAD`) or over its speed limit, (2 n,).
        half_range_rad: half of each joint's range [rad], (n,).
    """

    n_joints: int
    dq_max_radps: np.ndarray = field(repr=False)
    centre: np.ndarray = field(repr=False)
    half_width: np.ndarray = field(repr=False)
    half_range_rad: np.ndarray = field(repr=False)

    @classmethod
    def of(cls, spec: RobotSpec) -> StateLimits:
        """The limits of `spec`'s arm (its datasheet ranges and speeds)."""
        lower, upper = np.asarray(spec.position_limits[0]), np.asarray(spec.position_limits[1])
        dq_max = np.asarray(spec.velocity_limits)
        n = spec.n_joints
        return cls(
            n_joints=n,
            dq_max_radps=dq_max,
            centre=np.concatenate([(lower + upper) / 2.0, np.zeros(n)]),
            half_width=np.concatenate([(upper - lower) / 2.0 - POSITION_LIMIT_MARGIN_RAD, dq_max]),
            half_range_rad=(upper - lower) / 2.0,
        )

    def deviation(self, state: np.ndarray) -> np.ndarray:
        """|(q, dq) - centre| of a (2 n,) state or (N, 2 n) rows."""
        return np.abs(state - self.centre)

    def flags(self, deviation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joints at a position limit, joints over their speed limit) from one comparison."""
        beyond, n = deviation > self.half_width, self.n_joints
        if beyond.ndim == 1:  # one arm, on the 1 kHz path: a plain slice costs less than one with `...`
            return beyond[:n], beyond[n:]
        return beyond[..., :n], beyond[..., n:]

    def speed_fraction(self, deviation: np.ndarray) -> np.ndarray:
        """|dq| / dq_max per joint."""
        return deviation[..., self.n_joints :] / self.dq_max_radps

    def clearance_rad(self, deviation: np.ndarray) -> np.ndarray:
        """Each joint's distance to its nearer position limit [rad]."""
        return self.half_range_rad - deviation[..., : self.n_joints]
