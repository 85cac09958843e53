"""Quintic point-to-point motion and multi-segment plans through timed waypoints.

Works for any vector: joint positions [rad] or Cartesian points [m] alike.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

QUINTIC_PEAK_RATE = 15.0 / 8.0
"""The quintic blend's largest rate da/ds (at s = 1/2): a quintic over T moving |x1 - x0| peaks at
15/8 |x1 - x0| / T."""


def quintic(t_s: float, duration_s: float, x0: np.ndarray, x1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration at time t_s of the rest-to-rest quintic from x0 to x1
    (float arrays of one shape).

    With s = t / T: x = x0 + (10 s^3 - 15 s^4 + 6 s^5)(x1 - x0), so velocity and acceleration are
    zero at both ends. Before 0 the motion is at x0, after T at x1 (both at rest).
    """
    blend, blend_rate, blend_accel = quintic_blend(t_s, duration_s)
    delta = x1 - x0
    return x0 + blend * delta, blend_rate * delta, blend_accel * delta


def quintic_blend(t_s: float, duration_s: float) -> tuple[float, float, float]:
    """The quintic's blend a(s) = 10 s^3 - 15 s^4 + 6 s^5 at s = t_s / duration_s (held at 0 before the
    start and at 1 after the end), and its first and second time derivatives [1/s, 1/s^2]."""
    if duration_s <= 0.0:
        raise ValueError(f"duration_s must be positive, got {duration_s}")
    s = min(max(t_s / duration_s, 0.0), 1.0)
    blend = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    blend_rate = 30.0 * s**2 * (1.0 - s) ** 2 / duration_s
    blend_accel = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / duration_s**2
    return blend, blend_rate, blend_accel


@dataclass(frozen=True)
class WaypointPlan:
    """Quintic segments through `points` reached at `times_s`: points[0] at times_s[0], and so on.

    For the task: points = [start, goal 1, goal 2, ...], times_s = [0, deadline 1, deadline 2, ...].
    After the last time the plan holds the last point at rest.
    """

    times_s: np.ndarray
    points: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=np.float64)
        points = np.asarray(self.points, dtype=np.float64)
        if times.ndim != 1 or points.ndim != 2 or points.shape[0] != times.shape[0] or times.shape[0] < 2:
            raise ValueError(f"need k >= 2 times (k,) and points (k, d); got {times.shape} and {points.shape}")
        if np.any(np.diff(times) <= 0.0):
            raise ValueError(f"times_s must be strictly increasing, got {times.tolist()}")
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "_times_list", times.tolist())  # for bisect, once

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration at time t_s [s]."""
        k = min(max(bisect.bisect_right(self._times_list, t_s) - 1, 0), len(self.times_s) - 2)
        t0, t1 = self.times_s[k], self.times_s[k + 1]
        return quintic(t_s - t0, t1 - t0, self.points[k], self.points[k + 1])
