"""A test double of lbr-stack's pyfri: its client classes and enums with the semantics the adapter relies on, the
robot side simulated on one of the project's engines.

- `ClientApplication.step()` walks a scripted run of FRI's states (`Phase`s): it calls `onStateChange` at each change of
  state, then `monitor`, `waitForCommand` or `command` once per sample as the state asks;
- `LBRState` reports q only (measured position, measured torque, the interpolator's position, time stamps);
- `LBRCommand`'s setters take float32 arrays of 7 only (a TypeError otherwise, as pyfri refuses other dtypes);
- in COMMANDING_ACTIVE with torque client mode, the torque set is held for one sample on top of the robot's own
  gravity compensation (the arm's Pinocchio g(q), at each physics step).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from iiwa_env.engines import make_sim
from iiwa_env.robots import IIWA14, RobotModel
from iiwa_env.world import PHYSICS_DT_S


class ESessionState(enum.Enum):
    IDLE = 0
    MONITORING_WAIT = 1
    MONITORING_READY = 2
    COMMANDING_WAIT = 3
    COMMANDING_ACTIVE = 4


class EConnectionQuality(enum.Enum):
    POOR = 0
    FAIR = 1
    GOOD = 2
    EXCELLENT = 3


class EClientCommandMode(enum.Enum):
    NO_COMMAND_MODE = 0
    POSITION = 1
    WRENCH = 2
    TORQUE = 3


class LBRState:
    NUMBER_OF_JOINTS = 7

    def __init__(self, robot: SimulatedFRIRobot) -> None:
        self._robot = robot

    def getSampleTime(self) -> float:  # noqa: N802
        return self._robot.sample_time_s

    def getSessionState(self) -> ESessionState:  # noqa: N802
        return self._robot.session_state

    def getConnectionQuality(self) -> EConnectionQuality:  # noqa: N802
        return self._robot.quality

    def getClientCommandMode(self) -> EClientCommandMode:  # noqa: N802
        return EClientCommandMode.TORQUE

    def getMeasuredJointPosition(self) -> np.ndarray:  # noqa: N802
        return self._robot.sim.joint_state()[0]

    def getIpoJointPosition(self) -> np.ndarray:  # noqa: N802
        return self._robot.ipo_q.copy()

    def getMeasuredTorque(self) -> np.ndarray:  # noqa: N802
        return self._robot.tau_applied.copy()

    def getTimestampSec(self) -> int:  # noqa: N802
        return int(self._robot.clock_ns // 1_000_000_000)

    def getTimestampNanoSec(self) -> int:  # noqa: N802
        return int(self._robot.clock_ns % 1_000_000_000)


class LBRCommand:
    def __init__(self) -> None:
        self.joint_position: np.ndarray | None = None
        self.torque: np.ndarray | None = None

    @staticmethod
    def _checked(values: np.ndarray) -> np.ndarray:
        if not isinstance(values, np.ndarray) or values.dtype != np.float32 or values.shape != (7,):
            raise TypeError("incompatible function arguments: a float32 array of 7 is required")
        return values.copy()

    def setJointPosition(self, values: np.ndarray) -> None:  # noqa: N802
        self.joint_position = self._checked(values)

    def setTorque(self, values: np.ndarray) -> None:  # noqa: N802
        self.torque = self._checked(values)


class LBRClient:
    def __init__(self) -> None:
        self._state: LBRState | None = None
        self._command = LBRCommand()

    def robotState(self) -> LBRState:  # noqa: N802
        return self._state

    def robotCommand(self) -> LBRCommand:  # noqa: N802
        return self._command

    def onStateChange(self, old_state: ESessionState, new_state: ESessionState) -> None:  # noqa: N802
        pass

    def monitor(self) -> None:
        pass

    def waitForCommand(self) -> None:  # noqa: N802
        pass

    def command(self) -> None:
        pass


@dataclass(frozen=True)
class Phase:
    """`samples` samples in `state` at connection `quality`; `late_ms` delays the first sample's time stamp."""

    state: ESessionState
    samples: int
    quality: EConnectionQuality = EConnectionQuality.EXCELLENT
    late_ms: float = 0.0


class SimulatedFRIRobot:
    """The robot side: an iiwa 14 on an engine, with its own gravity compensation."""

    def __init__(self, backend: str, sample_time_s: float = 1e-3) -> None:
        self.sim = make_sim(backend, IIWA14)
        self.sim.reset_state(np.zeros(7), np.zeros(7))
        self.model = RobotModel(IIWA14)
        self.sample_time_s = sample_time_s
        self.substeps = round(sample_time_s / PHYSICS_DT_S)
        self.session_state = ESessionState.IDLE
        self.quality = EConnectionQuality.EXCELLENT
        self.ipo_q = np.zeros(7)
        self.tau_applied = np.zeros(7)
        self.clock_ns = 1_000_000_000
        self.torques_sent: list[np.ndarray] = []

    def advance(self, tau_overlay_nm: np.ndarray) -> None:
        """One sample: the overlay held with the robot's g(q) at each physics step; the clock moves one sample."""
        for _ in range(self.substeps):
            q, _ = self.sim.joint_state()
            self.tau_applied = tau_overlay_nm + self.model.gravity(q)
            self.sim.step(self.tau_applied)
        self.clock_ns += round(self.sample_time_s * 1e9)


class ClientApplication:
    """Runs `client` through `phases` (see the module docstring), one sample per `step()`."""

    def __init__(self, client: LBRClient, phases: list[Phase], backend: str = "pybullet") -> None:
        self.client = client
        self.robot = SimulatedFRIRobot(backend)
        client._state = LBRState(self.robot)
        self._samples = [(phase, i) for phase in phases for i in range(phase.samples)]
        self.connected = False

    def connect(self, port: int, hostname: str | None = None) -> bool:
        self.connected = True
        return True

    def step(self) -> bool:
        if not self._samples:
            return False
        phase, index = self._samples.pop(0)
        robot, client = self.robot, self.client
        if index == 0:
            robot.clock_ns += round(phase.late_ms * 1e6)
            if phase.state != robot.session_state:
                old, robot.session_state = robot.session_state, phase.state
                client.onStateChange(old, phase.state)
        robot.quality = phase.quality
        if phase.state in (ESessionState.MONITORING_WAIT, ESessionState.MONITORING_READY):
            client.monitor()
            robot.advance(np.zeros(7))
            return True
        if phase.state == ESessionState.COMMANDING_WAIT:
            client.waitForCommand()
        elif phase.state == ESessionState.COMMANDING_ACTIVE:
            client.command()
        command = client.robotCommand()
        robot.ipo_q = command.joint_position.astype(np.float64) if command.joint_position is not None else robot.ipo_q
        overlay = np.zeros(7) if command.torque is None else command.torque.astype(np.float64)
        robot.torques_sent.append(overlay)
        robot.advance(overlay if phase.state == ESessionState.COMMANDING_ACTIVE else np.zeros(7))
        return True

    def disconnect(self) -> None:
        self.connected = False
