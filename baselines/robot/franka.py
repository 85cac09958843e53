"""A Franka arm over libfranka (`pylibfranka`, the `franka` extra) behind the loop's `Robot` interface.

`FrankaRobot(host)` connects to the robot's Franka Control Interface (or to a server that speaks its protocol,
such as franka-sim), checks that the robot is idle, and gives the loop one cycle per `read` / `write` pair over
`start_torque_control()`: `readOnce()` is the sample (the robot's clock, q, dq, the measured torques tau_J) and
`writeOnce(Torques)` the command, on top of the robot's own gravity compensation (so the controller is built
with `gravity_by_robot=True`). libfranka's errors become `FrankaError`s whose message names what the robot
reported (its reflexes, `current_errors`, `last_motion_errors`).

libfranka limits the commanded torque's rate to 1000 N m/s per joint (`FRANKA_TORQUE_RATE_NMPS`); the loop's
`SafetyLimits` for a Franka arm come from `franka_limits` with that rate.

The controller's end effector is the model's flange; `align_end_effector` sets the robot's end-effector frame
(`set_EE`) so that the robot's own O_T_EE reports that point, and the deadline errors measured from O_T_EE
compare the robot's kinematics with the goals, not the model's.
"""

from __future__ import annotations

import importlib
import math
import socket
import subprocess
import sys
from typing import Any

import numpy as np

from baselines.robot.loop import RobotSample, SafetyLimits
from iiwa_env.robots import RobotModel, RobotSpec

FCI_COMMAND_PORT = 1337
"""The TCP port of the Franka Control Interface's command connection."""
CONNECT_TIMEOUT_S = 3.0
"""How long a TCP connection to the robot may take before the host counts as unreachable [s]."""
HANDSHAKE_TIMEOUT_S = 15.0
"""How long libfranka's connection handshake may take before the host counts as not a robot [s]."""
FRANKA_TORQUE_RATE_LIMIT_NMPS = 1000.0
"""The largest rate of change of a commanded joint torque the robot accepts [N m/s] (Franka's "Robot and
interface specifications"); at it, the robot stops the motion (controller_torque_discontinuity)."""
FRANKA_TORQUE_RATE_NMPS = 0.9 * FRANKA_TORQUE_RATE_LIMIT_NMPS
"""The loop's torque-rate limit on a Franka arm [N m/s]: 10 % inside the robot's own."""
FRANKA_LATE_CYCLES = 10.0
"""The loop's watchdog on a Franka arm [periods]: half the 20 consecutive lost commands after which the robot
itself stops (communication_constraints_violation), which it rides out by holding the last command."""
EE_ALIGN_TOLERANCE_M = 1e-4
"""The robot's O_T_EE must lie within this of the model's flange after `align_end_effector` [m]."""
EE_ALIGN_READS = 100
"""States `align_end_effector` reads (one per robot cycle, 1 ms) for the new frame to show in O_T_EE."""
SETTLE_READS = 10
"""States read before an idle sample is taken: a new connection's first states can be older than the arm."""
HOME_SPEED_FRACTION = 0.2
"""`move_to` moves the farthest joint at this fraction of its speed limit at the profile's peak."""


class FrankaError(RuntimeError):
    """libfranka refused, lost the connection, or the robot stopped with a reflex: the message says which."""


def import_pylibfranka() -> Any:
    """The `pylibfranka` module; ImportError naming the extra when it is not installed."""
    try:
        return importlib.import_module("pylibfranka")
    except ImportError as error:
        raise ImportError(
            "pylibfranka is not installed: pip install 'iiwa-reach[franka]' (libfranka's Python bindings)"
        ) from error


def franka_limits(spec: RobotSpec) -> SafetyLimits:
    """The loop's checks for a Franka arm: the defaults, with libfranka's torque-rate limit and a watchdog inside
    the robot's own (`FRANKA_LATE_CYCLES`)."""
    return SafetyLimits(spec, torque_rate_nmps=FRANKA_TORQUE_RATE_NMPS, max_late_cycles=FRANKA_LATE_CYCLES)


def check_reachable(host: str, port: int = FCI_COMMAND_PORT, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """FrankaError unless a TCP connection to host:port opens within timeout_s (libfranka's own connect
    waits for the operating system's timeout, minutes on an unreachable host)."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as error:
        reason = (
            f"no answer within {timeout_s:g} s" if isinstance(error, TimeoutError) else error.strerror or str(error)
        )
        raise FrankaError(f"cannot reach a robot at {host}:{port}: {reason}") from None


def check_answers(host: str, timeout_s: float = HANDSHAKE_TIMEOUT_S) -> None:
    """FrankaError unless libfranka connects to host within timeout_s, tried in a child process: libfranka's
    connect holds the interpreter until the peer answers its handshake, which a host that accepts TCP
    connections but is not a robot never does."""
    command = [sys.executable, "-c", f"import sys; from {__name__} import probe; sys.exit(probe({host!r}))"]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        raise FrankaError(
            f"{host}:{FCI_COMMAND_PORT} accepts connections but did not answer libfranka within {timeout_s:g} s"
        ) from None
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise FrankaError(f"libfranka could not connect to {host}: {last}")


def probe(host: str) -> int:
    """Connect to host with libfranka and disconnect: 0, or 1 with libfranka's error on stderr."""
    pf = import_pylibfranka()
    try:
        pf.Robot(host, pf.RealtimeConfig.kIgnore)
    except RuntimeError as error:
        print(error, file=sys.stderr)
        return 1
    return 0


def pose_matrix(column_major: Any) -> np.ndarray:
    """A 4x4 homogeneous transform from libfranka's 16 numbers in column-major order."""
    return np.asarray(column_major, dtype=np.float64).reshape(4, 4).T


def column_major(matrix: np.ndarray) -> list[float]:
    """libfranka's 16 numbers in column-major order from a 4x4 homogeneous transform."""
    return [float(x) for x in np.asarray(matrix, dtype=np.float64).T.reshape(16)]


def reported_errors(errors: Any) -> list[str]:
    """The names of the flags set in a libfranka `Errors` (e.g. ["cartesian_reflex"])."""
    return [name for name in dir(errors) if not name.startswith("_") and getattr(errors, name) is True]


class FrankaRobot:
    """A Franka arm over libfranka as a `Robot` of the loop.

    Args:
        host: the robot's (or the server's) address.
        spec: the arm (`iiwa_env.robots.ROBOTS["fr3"]`): its joint count and limits.
        pylibfranka: the module (default: imported; a `ImportError` names the `franka` extra).

    Raises `FrankaError` when the host is unreachable, libfranka refuses the connection, or the robot is not
    idle (a reflex or a user stop to recover first).
    """

    def __init__(self, host: str, *, spec: RobotSpec, pylibfranka: Any = None) -> None:
        if not isinstance(host, str) or not host:
            raise ValueError(f"host must be a robot's address, got {host!r}")
        self.pf = import_pylibfranka() if pylibfranka is None else pylibfranka
        self.spec, self.host = spec, host
        check_reachable(host)
        check_answers(host)
        try:
            self.robot = self.pf.Robot(host, self.pf.RealtimeConfig.kIgnore)
        except RuntimeError as error:
            raise FrankaError(f"libfranka could not connect to {host}: {error}") from None
        self._control: Any = None
        self.state = self.robot.read_once()
        mode = self.state.robot_mode
        if mode != self.pf.RobotMode.Idle:
            errors = ", ".join(reported_errors(self.state.last_motion_errors)) or "none reported"
            raise FrankaError(f"the robot at {host} is in {mode.name} mode, not Idle (last errors: {errors})")

    def ee_pose(self) -> np.ndarray:
        """The robot's own O_T_EE in the last sample: the end effector's pose in its base frame (4x4)."""
        return pose_matrix(self.state.O_T_EE)

    def align_end_effector(self, model: RobotModel) -> np.ndarray:
        """Set the robot's end-effector frame so that its O_T_EE is the model's flange at the measured q:
        NE_T_EE' = NE_T_EE O_T_EE^-1 T_model. Returns the position offset that was removed [m]; FrankaError when
        the robot still reports another point."""
        q = self.idle_sample().q_rad
        p_model, rotation_model = model.fk_pose(q)
        t_model = np.eye(4)
        t_model[:3, :3], t_model[:3, 3] = rotation_model, p_model
        t_reported = self.ee_pose()
        ne_t_ee = pose_matrix(self.state.NE_T_EE) @ np.linalg.inv(t_reported) @ t_model
        self.robot.set_EE(column_major(ne_t_ee))
        for _ in range(EE_ALIGN_READS):  # the new frame shows from the robot's next published states on
            self.state = self.robot.read_once()
            gap_m = float(np.linalg.norm(self.ee_pose()[:3, 3] - p_model))
            if gap_m <= EE_ALIGN_TOLERANCE_M:
                break
        else:
            raise FrankaError(f"after set_EE the robot's O_T_EE lies {1e3 * gap_m:.2f} mm from the model's flange")
        return t_reported[:3, 3] - p_model

    def move_to(self, q_target_rad: np.ndarray, speed_fraction: float = HOME_SPEED_FRACTION) -> float:
        """Move to q_target [rad] with the robot's own joint-position control along a cosine profile whose peak
        speed is speed_fraction of the farthest joint's limit, from the desired q of the motion's first state
        (q_d: the robot refuses a generator that does not start there); the duration [s]. For homing."""
        self._check_idle("move_to")
        target = np.asarray(q_target_rad, dtype=np.float64)
        control = self.robot.start_joint_position_control(self.pf.ControllerMode.JointImpedance)
        try:
            self.state, _ = control.readOnce()
            start = np.asarray(self.state.q_d, dtype=np.float64)  # a motion must start at the robot's desired q
            travel_s = float(np.max(np.abs(target - start) / (speed_fraction * self.spec.velocity_limits)))
            duration_s, elapsed_s = max(math.pi / 2 * travel_s, 0.1), 0.0
            while True:
                phase = min(elapsed_s / duration_s, 1.0)
                q_command = start + (target - start) * (1.0 - math.cos(math.pi * phase)) / 2.0
                command = self.pf.JointPositions(q_command.tolist())
                command.motion_finished = phase >= 1.0
                control.writeOnce(command)
                if phase >= 1.0:
                    return duration_s
                self.state, period = control.readOnce()
                elapsed_s += period.to_sec()
        except RuntimeError as error:
            raise self._error("move_to", error) from None

    def idle_sample(self) -> RobotSample:
        """A sample read before torque control starts (the loop plans from it), after `SETTLE_READS` readings."""
        self._check_idle("idle_sample")
        for _ in range(SETTLE_READS):
            self.state = self.robot.read_once()
        return self._sample()

    def read(self) -> RobotSample:
        """The next cycle's sample (torque control starts at the first read)."""
        try:
            if self._control is None:
                self._control = self.robot.start_torque_control()
            self.state, _ = self._control.readOnce()
        except RuntimeError as error:
            self._control = None  # the robot ended the motion: nothing more is read or written in it
            raise self._error("read", error) from None
        return self._sample()

    def _sample(self) -> RobotSample:
        s = self.state
        return RobotSample(
            t_s=s.time.to_sec(),
            q_rad=np.asarray(s.q, dtype=np.float64),
            dq_radps=np.asarray(s.dq, dtype=np.float64),
            tau_measured_nm=np.asarray(s.tau_J, dtype=np.float64),
        )

    def write(self, tau_nm: np.ndarray) -> None:
        """Command tau [N m] for this cycle, on top of the robot's gravity compensation."""
        if self._control is None:
            raise FrankaError("write before read: torque control starts at the first read")
        try:
            self._control.writeOnce(self.pf.Torques(np.asarray(tau_nm, dtype=np.float64).tolist()))
        except RuntimeError as error:
            self._control = None
            raise self._error("write", error) from None

    def stop(self) -> None:
        """End torque control with a last zero-torque command marked finished: the robot then holds the arm
        where it is. Quiet when the motion already ended (a reflex ends it on the robot's side)."""
        control, self._control = self._control, None
        if control is None:
            return
        try:
            self.state, _ = control.readOnce()
            command = self.pf.Torques([0.0] * self.spec.n_joints)
            command.motion_finished = True
            control.writeOnce(command)
        except RuntimeError:
            pass  # the robot ended the motion itself; its own error is what read/write raised

    def recover(self) -> None:
        """libfranka's automatic error recovery after a reflex (the robot back in Idle); FrankaError if it fails."""
        self._control = None
        try:
            self.robot.automatic_error_recovery()
            self.state = self.robot.read_once()
        except RuntimeError as error:
            raise FrankaError(f"the robot at {self.host} did not recover: {error}") from None

    def close(self) -> None:
        """Stop any motion and close the connection (the robot accepts one client at a time)."""
        self.stop()
        self.robot = None

    def control_success_rate(self) -> float:
        """libfranka's share of the last 100 commands the robot received in time (1.0: none lost)."""
        return float(self.state.control_command_success_rate)

    def _check_idle(self, what: str) -> None:
        if self._control is not None:
            raise FrankaError(f"{what} needs the robot idle, but torque control is running")

    def _error(self, what: str, error: Exception) -> FrankaError:
        try:
            errors = reported_errors(self.robot.read_once().last_motion_errors)
        except RuntimeError:
            errors = []
        detail = f" (the robot reports: {', '.join(errors)})" if errors else ""
        return FrankaError(f"libfranka stopped the motion at {what}: {error}{detail}")
