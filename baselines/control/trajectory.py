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


def cruise_blend(t_s: float, duration_s: float, ramp_s: float) -> tuple[float, float, float]:
    """A rest-to-rest blend a(t) from 0 to 1 over T = duration_s whose rate rises along the smoothstep
    S(s) = 10 s^3 - 15 s^4 + 6 s^5 over the first ramp_s (tau), cruises at c = 1 / (T - tau) and falls the same
    way over the last tau: a(t) = c tau (5/2 s^4 - 3 s^5 + s^6) with s = t / tau on the ramp. Its peak rate c
    is below the quintic's 15 / (8 T) for tau < 7 T / 15; the acceleration is zero at both ends. Returns
    a, da/dt [1/s] and d2a/dt2 [1/s^2], held at 0 before the start and at 1 after the end."""
    if not 0.0 < ramp_s <= 0.5 * duration_s:
        raise ValueError(f"ramp_s must be in (0, duration_s / 2], got {ramp_s} for duration_s={duration_s}")
    t = min(max(t_s, 0.0), duration_s)
    cruise = 1.0 / (duration_s - ramp_s)
    falling = t > duration_s - ramp_s
    s = ((duration_s - t) if falling else min(t, ramp_s)) / ramp_s
    area = cruise * ramp_s * s**4 * (2.5 - 3.0 * s + s**2)
    rate = cruise * s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    accel = cruise * 30.0 * s**2 * (1.0 - s) ** 2 / ramp_s
    if falling:
        return 1.0 - area, rate, -accel
    return area + cruise * max(t - ramp_s, 0.0), rate, accel


@dataclass(frozen=True)
class WaypointPlan:
    """Rest-to-rest segments through `points` reached at `times_s`: points[0] at times_s[0], and so on; each a
    quintic, or with `ramps_s[k]` > 0 a `cruise_blend` with that ramp (a lower peak speed).

    For the task: points = [start, goal 1, goal 2, ...], times_s = [0, deadline 1, deadline 2, ...].
    After the last time the plan holds the last point at rest.
    """

    times_s: np.ndarray
    points: np.ndarray
    ramps_s: np.ndarray | None = None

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
        if self.ramps_s is not None:
            ramps = np.asarray(self.ramps_s, dtype=np.float64)
            if ramps.shape != (times.shape[0] - 1,) or np.any(ramps < 0.0) or np.any(ramps > 0.5 * np.diff(times)):
                raise ValueError(
                    f"ramps_s must be one value in [0, half the segment] per segment, got {ramps.tolist()}"
                )
            object.__setattr__(self, "ramps_s", ramps)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration at time t_s [s]."""
        times = self._times_list  # Python floats: the same IEEE arithmetic at a fraction of numpy scalars' cost
        k = min(max(bisect.bisect_right(times, t_s) - 1, 0), len(times) - 2)
        t0, t1 = times[k], times[k + 1]
        x0, x1 = self.points[k], self.points[k + 1]
        if self.ramps_s is None or self.ramps_s[k] == 0.0:
            return quintic(t_s - t0, t1 - t0, x0, x1)
        blend, blend_rate, blend_accel = cruise_blend(t_s - t0, t1 - t0, float(self.ramps_s[k]))
        delta = x1 - x0
        return x0 + blend * delta, blend_rate * delta, blend_accel * delta
