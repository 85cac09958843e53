"""A robot loop: any env-free controller on a robot's own interface, with the checks a real arm needs.

Each cycle reads a `RobotSample` (time, measured q, dq or nothing, measured torques), checks it, asks the
controller for a torque, limits that torque, and writes it; any failed check stops the loop cleanly
(`Robot.stop`) and raises `SafetyStopError` naming what failed. The robot never receives a torque that has not
passed every check:

- the measured q inside the position limits less `position_margin_rad` (a real iiwa stops at its software
  limits, a Franka arm raises a reflex);
- |dq| within `speed_fraction` of the speed limits;
- the sample on time: no more than `max_late_cycles` periods after the previous one (the watchdog);
- the torque clipped to `torque_fraction` of the torque limits, and its change per cycle to
  `torque_rate_nmps` times the period (a step in the command excites the arm's flexible joints);
- every number finite.

Where the robot reports no velocity (KUKA FRI reports q only), dq is estimated by `VelocityEstimate`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from iiwa_env import validation
from iiwa_env.robots import RobotSpec

LATE_TOLERANCE_PERIODS = 1e-6
"""The watchdog's tolerance on the sample gap, in periods: the gap of two clock readings is a float."""


@dataclass(frozen=True)
class RobotSample:
    """One reading of the robot: its clock t_s [s], q [rad], dq [rad/s] (None where it reports none) and the
    measured joint torques [N m] (None where it reports none)."""

    t_s: float
    q_rad: np.ndarray
    dq_radps: np.ndarray | None = None
    tau_measured_nm: np.ndarray | None = None


class Robot(Protocol):
    """A robot's own interface as the loop sees it."""

    def read(self) -> RobotSample:
        """The newest sample (blocking until the robot's next cycle where it has one)."""
        ...

    def write(self, tau_nm: np.ndarray) -> None:
        """Command joint torques [N m] for the current cycle (on top of the robot's own gravity compensation
        where it has one)."""
        ...

    def stop(self) -> None:
        """End torque control and leave the arm held by the robot itself (brakes or its own position hold)."""
        ...


class SafetyStopError(RuntimeError):
    """A check failed: the loop stopped the robot before writing anything past it."""


@dataclass(frozen=True)
class SafetyLimits:
    """What the loop checks at every cycle (see the module docstring), from an arm's datasheet limits.

    Args:
        spec: the arm (its position, speed and torque limits).
        position_margin_rad: the stop this far inside each position limit [rad].
        speed_fraction: the stop above this fraction of each speed limit.
        torque_fraction: the torque clipped to this fraction of each torque limit.
        torque_rate_nmps: the largest change of each joint's torque per second [N m/s].
        max_late_cycles: the stop when a sample comes more than this many periods after the last.
    """

    spec: RobotSpec
    position_margin_rad: float = 0.05
    speed_fraction: float = 0.95
    torque_fraction: float = 0.9
    torque_rate_nmps: float = 5000.0
    max_late_cycles: float = 3.0
    lower_rad: np.ndarray = field(init=False, repr=False)
    upper_rad: np.ndarray = field(init=False, repr=False)
    dq_max_radps: np.ndarray = field(init=False, repr=False)
    tau_max_nm: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        lower, upper = (np.asarray(x, dtype=np.float64) for x in self.spec.position_limits)
        margin = validation.real(
            "position_margin_rad",
            self.position_margin_rad,
            "an angle >= 0 below half of every range",
            lambda x: 0.0 <= x < 0.5 * float(np.min(upper - lower)),
        )
        checks = {
            "speed_fraction": (self.speed_fraction, "a fraction in (0, 1]", lambda x: 0.0 < x <= 1.0),
            "torque_fraction": (self.torque_fraction, "a fraction in (0, 1]", lambda x: 0.0 < x <= 1.0),
            "torque_rate_nmps": (self.torque_rate_nmps, "a rate > 0 N m/s", lambda x: x > 0.0),
            "max_late_cycles": (self.max_late_cycles, "a number of periods >= 1", lambda x: x >= 1.0),
        }
        for name, (value, what, ok) in checks.items():
            object.__setattr__(self, name, validation.real(name, value, what, ok))
        object.__setattr__(self, "lower_rad", lower + margin)
        object.__setattr__(self, "upper_rad", upper - margin)
        object.__setattr__(self, "dq_max_radps", self.speed_fraction * np.asarray(self.spec.velocity_limits))
        object.__setattr__(self, "tau_max_nm", self.torque_fraction * np.asarray(self.spec.torque_limits))

    def check_state(self, q_rad: np.ndarray, dq_radps: np.ndarray) -> str | None:
        """What is wrong with a measured state (None: nothing)."""
        if not (np.all(np.isfinite(q_rad)) and np.all(np.isfinite(dq_radps))):
            return "the robot reported a non-finite joint state"
        outside = np.flatnonzero((q_rad < self.lower_rad) | (q_rad > self.upper_rad))
        if outside.size:
            j = int(outside[0])
            return (
                f"joint {j + 1} at {math.degrees(q_rad[j]):.2f} deg is within {self.position_margin_rad:g} rad of "
                f"its position limit"
            )
        fast = np.flatnonzero(np.abs(dq_radps) > self.dq_max_radps)
        if fast.size:
            j = int(fast[0])
            return f"joint {j + 1} at {dq_radps[j]:.3f} rad/s is above {self.speed_fraction:g} of its speed limit"
        return None

    def limited_torque(self, tau_nm: np.ndarray, tau_last_nm: np.ndarray, period_s: float) -> np.ndarray:
        """The torque clipped to the limits and its step from the last command to the rate limit [N m]."""
        step = self.torque_rate_nmps * period_s
        tau = np.clip(tau_nm, tau_last_nm - step, tau_last_nm + step)
        return np.clip(tau, -self.tau_max_nm, self.tau_max_nm)


class VelocityEstimate:
    """dq [rad/s] from q alone: the backward difference (q_k - q_(k-1)) / (t_k - t_(k-1)) through a first-order
    low-pass of cut-off `cutoff_hz` (discretised exactly, alpha = 1 - exp(-2 pi f dt)): a difference of an
    encoder's q at 1 kHz carries its quantisation times 1000, which a 1 kHz loop's damping would feed back."""

    def __init__(self, n_joints: int, cutoff_hz: float = 100.0) -> None:
        self.cutoff_hz = validation.real("cutoff_hz", cutoff_hz, "a frequency > 0 Hz", lambda x: x > 0.0)
        self.n_joints = n_joints
        self.reset()

    def reset(self) -> None:
        self._q_last: np.ndarray | None = None
        self._t_last = 0.0
        self._dq = np.zeros(self.n_joints)

    def update(self, t_s: float, q_rad: np.ndarray) -> np.ndarray:
        """The estimate after the sample (t_s, q_rad); zeros at the first sample."""
        if self._q_last is not None and t_s > self._t_last:
            dt_s = t_s - self._t_last
            alpha = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt_s)
            self._dq = self._dq + alpha * ((q_rad - self._q_last) / dt_s - self._dq)
        self._q_last, self._t_last = np.array(q_rad, dtype=np.float64), float(t_s)
        return self._dq.copy()


@dataclass
class LoopTiming:
    """What a run of the loop measured: its cycles, the compute per cycle [s] (read to write), and the
    largest gap between samples [s]."""

    cycles: int = 0
    compute_s: list[float] = field(default_factory=list)
    largest_gap_s: float = 0.0

    def summary(self) -> dict[str, float]:
        """Cycles, median and 99th-percentile compute per cycle [us], largest sample gap [ms]."""
        compute_us = 1e6 * np.asarray(self.compute_s) if self.compute_s else np.zeros(1)
        return {
            "cycles": self.cycles,
            "compute_median_us": float(np.median(compute_us)),
            "compute_p99_us": float(np.percentile(compute_us, 99)),
            "largest_gap_ms": 1e3 * self.largest_gap_s,
        }


class RobotLoop:
    """`controller` (an env-free controller of `baselines.control`, built for this period and with
    `gravity_by_robot` where the robot compensates its own gravity) on `robot`, checked by `limits`.

    `run(goals, deadlines_s)` starts at the robot's measured posture, cycles until the last deadline (or
    `duration_s`), then stops the robot; any failed check stops it at once and raises `SafetyStopError`.
    """

    def __init__(
        self,
        controller: Any,
        robot: Robot,
        limits: SafetyLimits,
        *,
        period_s: float,
        velocity_cutoff_hz: float = 100.0,
    ) -> None:
        self.controller, self.robot, self.limits = controller, robot, limits
        self.period_s = validation.real("period_s", period_s, "a period > 0 s", lambda x: x > 0.0)
        n = limits.spec.n_joints
        self.velocity = VelocityEstimate(n, velocity_cutoff_hz)
        self.timing = LoopTiming()
        self._tau_last_nm = np.zeros(n)
        self._t0_s = self._t_last_s = 0.0
        self._clock_pending = False

    def run(self, goals: Any, deadlines_s: Any, duration_s: float | None = None) -> LoopTiming:
        """Plan from the measured posture, cycle until `duration_s` after the start (default: the last
        deadline), stop the robot; the loop's timing."""
        self.start(goals, deadlines_s)
        try:
            self.run_until(float(np.max(deadlines_s)) if duration_s is None else float(duration_s))
        finally:
            self.robot.stop()
        return self.timing

    @property
    def elapsed_s(self) -> float:
        """The robot's time since the start's sample [s]."""
        return self._t_last_s - self._t0_s

    def run_until(self, t_s: float) -> None:
        """Cycle until the robot's clock is t_s [s] past the start (after `start`; the robot keeps running)."""
        while self.elapsed_s < t_s:
            self.cycle()

    def start(self, goals: Any, deadlines_s: Any) -> RobotSample:
        """Read the first sample, check it, and plan the controller's episode from its q. A robot whose cycles
        start with its first `read` and then run on their own clock (libfranka's torque control) offers
        `idle_sample()`, a reading before them: planning takes tens of milliseconds, which inside the cycles
        would be lost cycles. Its episode's clock then starts at its first cycle's sample."""
        idle_sample = getattr(self.robot, "idle_sample", None)
        sample = self.robot.read() if idle_sample is None else idle_sample()
        q = np.asarray(sample.q_rad, dtype=np.float64)
        problem = self.limits.check_state(q, np.zeros_like(q) if sample.dq_radps is None else sample.dq_radps)
        if problem is not None:
            self._stop(f"before the start: {problem}")
        self.velocity.reset()
        self.velocity.update(sample.t_s, q)
        try:
            self.controller.reset(q, goals=goals, deadlines_s=deadlines_s)
        except Exception:
            self.robot.stop()  # nothing was written: the robot ends its cycle untouched
            raise
        self._t0_s = self._t_last_s = float(sample.t_s)
        self._clock_pending = idle_sample is not None
        self._tau_last_nm = np.zeros_like(q)
        self.timing = LoopTiming()
        return sample

    def cycle(self) -> np.ndarray:
        """One cycle: read, check, compute, limit, write; the torque written [N m]."""
        sample = self.robot.read()
        started = time.perf_counter()
        if self._clock_pending:  # the first cycle after an idle sample: the cycles' clock starts here
            self._t0_s = self._t_last_s = float(sample.t_s)
            self._clock_pending = False
        gap_s = float(sample.t_s) - self._t_last_s
        # a robot's clock counts whole periods: 3.0 ms is 3 periods, not "more than 3" by a rounding error
        if gap_s > (self.limits.max_late_cycles + LATE_TOLERANCE_PERIODS) * self.period_s:
            self._stop(f"the robot's sample came {1e3 * gap_s:.1f} ms after the last (watchdog)")
        q = np.asarray(sample.q_rad, dtype=np.float64)
        estimate = self.velocity.update(sample.t_s, q)
        dq = estimate if sample.dq_radps is None else np.asarray(sample.dq_radps, dtype=np.float64)
        problem = self.limits.check_state(q, dq)
        if problem is not None:
            self._stop(problem)
        tau_nm = self.controller.command(float(sample.t_s) - self._t0_s, q, dq)
        if not np.all(np.isfinite(tau_nm)):
            self._stop("the controller returned a non-finite torque")
        tau_nm = self.limits.limited_torque(tau_nm, self._tau_last_nm, self.period_s)
        self.controller.applied(tau_nm)
        self.robot.write(tau_nm)
        self._tau_last_nm, self._t_last_s = tau_nm, float(sample.t_s)
        self.timing.cycles += 1
        self.timing.compute_s.append(time.perf_counter() - started)
        self.timing.largest_gap_s = max(self.timing.largest_gap_s, gap_s)
        return tau_nm

    def _stop(self, reason: str) -> None:
        self.robot.stop()
        raise SafetyStopError(reason)
