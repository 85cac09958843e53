"""The robot loop: the laws on a simulated robot's own interface (its gravity compensation, q-only samples), and
every check it makes before a torque reaches the robot, each one made to fail."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines import make_controller
from baselines.robot import RobotLoop, RobotSample, SafetyLimits, SafetyStopError, SimulatedRobot, VelocityEstimate
from iiwa_env.robots import IIWA14, RobotModel

GOALS = np.array([[0.7, 0.2, 0.7], [0.3, 0.5, 0.9]])
DEADLINES = [5.0, 10.0]
MODEL = RobotModel(IIWA14)


def deadline_errors_mm(loop: RobotLoop, robot: SimulatedRobot) -> list[float]:
    """Run the loop to each deadline and measure the end effector there from the robot's own state."""
    loop.start(GOALS, DEADLINES)
    errors = []
    for goal, deadline in zip(GOALS, DEADLINES, strict=True):
        while robot.t_s < deadline - 1e-9:
            loop.cycle()
        errors.append(1e3 * float(np.linalg.norm(MODEL.fk(robot.read().q_rad) - goal)))
    robot.stop()
    return errors


@pytest.mark.parametrize(
    ("law", "robust", "reports_velocity"),
    [
        ("joint_pd_ik", False, True),
        ("resolved_rate", True, False),
        ("impedance", False, False),
        ("impedance", True, True),
    ],
)
def test_the_laws_reach_the_report_goals_through_the_loop_on_a_robot_that_compensates_its_gravity(
    law, robust, reports_velocity
):
    robot = SimulatedRobot("iiwa14", reports_velocity=reports_velocity)
    controller = make_controller(law, robot="iiwa14", control_freq=1000, gravity_by_robot=True, robust=robust)
    loop = RobotLoop(controller, robot, SafetyLimits(IIWA14, position_margin_rad=0.01), period_s=1e-3)
    errors = deadline_errors_mm(loop, robot)
    assert max(errors) < 1.0, errors
    summary = loop.timing.summary()
    assert summary["cycles"] == 10_000 and summary["largest_gap_ms"] == pytest.approx(1.0)
    assert 0.0 < summary["compute_median_us"] <= summary["compute_p99_us"]
    robot.close()


def test_without_its_gravity_compensation_the_loop_stops_the_robot_instead_of_letting_it_fall():
    """A controller built with gravity_by_robot on a robot that does not compensate: the arm sags, speeds up,
    and the speed check stops it before a joint reaches its stop."""
    robot = SimulatedRobot("iiwa14", gravity_by_robot=False, q0=np.array([0.0, 0.6, 0.0, -1.0, 0.0, 0.5, 0.0]))
    controller = make_controller("joint_pd_ik", robot="iiwa14", control_freq=1000, gravity_by_robot=True)
    limits = SafetyLimits(IIWA14, speed_fraction=0.2)
    loop = RobotLoop(controller, robot, limits, period_s=1e-3)
    with pytest.raises(SafetyStopError, match="speed limit"):
        loop.run(GOALS, DEADLINES)
    assert robot.stopped
    q, _ = robot.sim.joint_state()
    assert np.all(q > limits.lower_rad) and np.all(q < limits.upper_rad)
    robot.close()


class ScriptedRobot:
    """A robot double: it replays given samples and records every torque written and the stop."""

    def __init__(self, samples: list[RobotSample]) -> None:
        self.samples, self.written, self.stopped = list(samples), [], False

    def read(self) -> RobotSample:
        return self.samples.pop(0)

    def write(self, tau_nm: np.ndarray) -> None:
        assert not self.stopped
        self.written.append(np.array(tau_nm))

    def stop(self) -> None:
        self.stopped = True


class ConstantController:
    """A controller double that asks for the same torque at every cycle."""

    def __init__(self, tau_nm: np.ndarray) -> None:
        self.tau_nm, self.applied_torques = tau_nm, []

    def reset(self, q, goals, deadlines_s) -> None:
        self.q0 = q

    def command(self, t_s, q, dq) -> np.ndarray:
        return self.tau_nm

    def applied(self, tau_nm) -> None:
        self.applied_torques.append(np.array(tau_nm))


def samples(n: int, *, q: np.ndarray | None = None, dt_s: float = 1e-3) -> list[RobotSample]:
    q = np.zeros(7) if q is None else q
    return [RobotSample(t_s=k * dt_s, q_rad=q.copy(), dq_radps=np.zeros(7)) for k in range(n)]


def test_a_start_within_the_margin_of_a_limit_writes_nothing():
    q = np.zeros(7)
    q[3] = IIWA14.position_limits[1][3] - 0.01
    robot = ScriptedRobot(samples(3, q=q))
    loop = RobotLoop(
        ConstantController(np.zeros(7)), robot, SafetyLimits(IIWA14, position_margin_rad=0.05), period_s=1e-3
    )
    with pytest.raises(SafetyStopError, match=r"before the start: joint 4 at .* of its position limit"):
        loop.run(GOALS, DEADLINES)
    assert robot.stopped and robot.written == []


def test_a_late_sample_stops_the_loop_before_its_torque_is_written():
    stream = samples(5)
    stream.append(RobotSample(t_s=stream[-1].t_s + 0.005, q_rad=np.zeros(7), dq_radps=np.zeros(7)))
    robot = ScriptedRobot(stream)
    loop = RobotLoop(ConstantController(np.ones(7)), robot, SafetyLimits(IIWA14), period_s=1e-3)
    with pytest.raises(SafetyStopError, match=r"5\.0 ms after the last \(watchdog\)"):
        loop.run(GOALS, DEADLINES)
    assert robot.stopped and len(robot.written) == 4  # the cycles before the late sample


def test_a_gap_of_exactly_max_late_cycles_periods_passes_the_watchdog_despite_float_rounding():
    """A robot's clock in whole milliseconds read as floats: 9e-3 - 6e-3 is 3.000000000000001e-3 s."""
    times_s = [k * 1e-3 for k in (5, 6, 9, 10)]
    stream = [RobotSample(t_s=t, q_rad=np.zeros(7), dq_radps=np.zeros(7)) for t in times_s]
    assert stream[2].t_s - stream[1].t_s > 3e-3  # the rounding the tolerance is for
    robot = ScriptedRobot(stream)
    loop = RobotLoop(ConstantController(np.ones(7)), robot, SafetyLimits(IIWA14), period_s=1e-3)
    loop.start(GOALS, DEADLINES)
    for _ in range(3):
        loop.cycle()
    assert len(robot.written) == 3 and not robot.stopped


class IdleFirstRobot(ScriptedRobot):
    """A robot whose cycles start at its first read (libfranka's torque control): its idle sample comes 40 ms
    before them, the time a Cartesian plan takes."""

    def idle_sample(self) -> RobotSample:
        return RobotSample(t_s=self.samples[0].t_s - 0.04, q_rad=np.zeros(7), dq_radps=np.zeros(7))


def test_a_robot_with_an_idle_sample_is_planned_before_its_cycles_start():
    class ClockController(ConstantController):
        def command(self, t_s, q, dq) -> np.ndarray:
            self.times_s = [*getattr(self, "times_s", []), t_s]
            return self.tau_nm

    robot, controller = IdleFirstRobot(samples(4)), ClockController(np.ones(7))
    loop = RobotLoop(controller, robot, SafetyLimits(IIWA14), period_s=1e-3)
    loop.start(GOALS, DEADLINES)
    assert len(robot.samples) == 4  # planned from the idle sample: no cycle consumed
    for _ in range(3):
        loop.cycle()
    assert len(robot.written) == 3 and not robot.stopped  # the 40 ms of planning are no late cycle
    np.testing.assert_allclose(controller.times_s, [0.0, 1e-3, 2e-3], atol=1e-12)  # the clock starts at cycle 1
    late = ScriptedRobot([*samples(2), RobotSample(t_s=0.04, q_rad=np.zeros(7), dq_radps=np.zeros(7))])
    loop = RobotLoop(ConstantController(np.ones(7)), late, SafetyLimits(IIWA14), period_s=1e-3)
    loop.start(GOALS, DEADLINES)
    loop.cycle()
    with pytest.raises(SafetyStopError, match="watchdog"):  # without one, a gap of the same 40 ms stops it
        loop.cycle()


def test_a_non_finite_torque_or_state_is_never_written():
    robot = ScriptedRobot(samples(4))
    loop = RobotLoop(ConstantController(np.full(7, np.nan)), robot, SafetyLimits(IIWA14), period_s=1e-3)
    with pytest.raises(SafetyStopError, match="non-finite torque"):
        loop.run(GOALS, DEADLINES)
    assert robot.written == []
    stream = samples(3)
    stream[2] = RobotSample(t_s=2e-3, q_rad=np.full(7, np.inf), dq_radps=np.zeros(7))
    robot = ScriptedRobot(stream)
    loop = RobotLoop(ConstantController(np.zeros(7)), robot, SafetyLimits(IIWA14), period_s=1e-3)
    with pytest.raises(SafetyStopError, match="non-finite joint state"):
        loop.run(GOALS, DEADLINES)
    assert len(robot.written) == 1


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.floats(-2000.0, 2000.0, allow_nan=False), min_size=7, max_size=7), min_size=2, max_size=30))
def test_every_written_torque_is_within_the_limits_and_the_rate_whatever_the_controller_asks(requests):
    """Against any sequence of requested torques: |tau| <= torque_fraction tau_max and |tau_k - tau_(k-1)| <=
    rate dt on every joint; the controller is told what was written."""
    limits = SafetyLimits(IIWA14, torque_fraction=0.5, torque_rate_nmps=20_000.0)
    stream = samples(len(requests) + 1)
    robot = ScriptedRobot(stream)
    controller = ConstantController(np.zeros(7))
    loop = RobotLoop(controller, robot, limits, period_s=1e-3)
    loop.start(GOALS, DEADLINES)
    for request in requests:
        controller.tau_nm = np.array(request)
        loop.cycle()
    written = np.array(robot.written)
    assert written.shape == (len(requests), 7)
    assert np.all(np.abs(written) <= limits.tau_max_nm + 1e-12)
    steps = np.diff(np.vstack([np.zeros(7), written]), axis=0)
    assert np.all(np.abs(steps) <= 20.0 + 1e-9)
    np.testing.assert_array_equal(np.array(controller.applied_torques), written)
    asked = np.array(requests)
    assert np.any(np.abs(asked) > limits.tau_max_nm) or np.any(np.abs(np.diff(asked, axis=0)) > 20) or len(asked) < 3


def test_the_velocity_estimate_follows_a_ramp_and_filters_quantisation():
    """q = v t + a square wave of one encoder count at 1 kHz: the estimate settles on v within a few time
    constants, and the count's alternation is attenuated by the filter (an unfiltered difference shows 2 counts
    per ms)."""
    estimate = VelocityEstimate(1, cutoff_hz=50.0)
    v, count = 0.3, 1e-5
    out = []
    for k in range(400):
        t = k * 1e-3
        out.append(estimate.update(t, np.array([v * t + (count if k % 2 else 0.0)]))[0])
    tail = np.array(out[200:])
    assert abs(tail.mean() - v) < 1e-3
    raw_swing = 2 * count / 1e-3  # 0.02 rad/s
    assert np.ptp(tail) < 0.5 * raw_swing
    alpha = 1.0 - math.exp(-2.0 * math.pi * 50.0 * 1e-3)
    assert out[1] == pytest.approx(alpha * (v * 1e-3 + count) / 1e-3)  # the first update, by hand


def test_bad_limits_are_value_errors_naming_the_argument():
    for kwargs, name in [
        ({"position_margin_rad": -0.1}, "position_margin_rad"),
        ({"speed_fraction": 1.5}, "speed_fraction"),
        ({"torque_fraction": 0.0}, "torque_fraction"),
        ({"torque_rate_nmps": -1.0}, "torque_rate_nmps"),
        ({"max_late_cycles": 0.5}, "max_late_cycles"),
    ]:
        with pytest.raises(ValueError, match=name):
            SafetyLimits(IIWA14, **kwargs)
