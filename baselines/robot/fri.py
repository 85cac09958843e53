"""KUKA FRI: a `RobotLoop` inside lbr-stack's `pyfri` client callbacks (`pyfri` is optional: it is built from source
with KUKA's FRI client SDK, which the project does not ship; untried on hardware).

FRI drives the loop: its client application calls `onStateChange` at each change of FRI's state, `monitor` while
monitoring, `waitForCommand` while the robot waits for commands and `command` at every cycle while it takes them.
The adapter keeps FRI's rules:

- FRI's states (`ESessionState`) in their order (IDLE, MONITORING_WAIT, MONITORING_READY, COMMANDING_WAIT,
  COMMANDING_ACTIVE and back down); any other transition is refused;
- commands only in COMMANDING_ACTIVE at a connection quality of at least GOOD: a drop below GOOD stops the loop
  (the robot leaves COMMANDING_ACTIVE soon after), and once stopped the torque overlay ramps to zero at the
  loop's torque rate and stays there;
- every cycle echoes the interpolator's joint position (`getIpoJointPosition`), which FRI requires of a torque
  client, and sends float32 arrays only (pyfri accepts no other dtype);
- FRI reports q only: the loop estimates dq (`VelocityEstimate`).

The torque is an overlay on the robot's own gravity compensation (the controller is built with
`gravity_by_robot=True`); the Sunrise application's joint impedance acts around the echoed position, so a law
designed for pure torque control wants its stiffness at zero.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.robot.loop import RobotLoop, RobotSample, SafetyLimits, SafetyStopError

SESSION_ORDER = ("IDLE", "MONITORING_WAIT", "MONITORING_READY", "COMMANDING_WAIT", "COMMANDING_ACTIVE")
"""FRI's states (`ESessionState`) in order: the connection moves one step up or down at a time (or drops to IDLE)."""
MIN_CONNECTION_QUALITY = "GOOD"
QUALITY_ORDER = ("POOR", "FAIR", "GOOD", "EXCELLENT")


def import_pyfri() -> Any:
    """lbr-stack's pyfri, or ImportError saying how to get it (it is not on the package index)."""
    try:
        import pyfri

        return pyfri
    except ImportError:
        raise ImportError(
            "KUKA FRI needs lbr-stack's pyfri, built from source with KUKA's FRI client SDK "
            "(https://github.com/lbr-stack/pyfri); it is not on the package index"
        ) from None


def float32_array(name: str, values: Any, n_joints: int) -> np.ndarray:
    """`values` as FRI takes them: a finite float32 array of n_joints; ValueError naming `name` otherwise."""
    array = np.asarray(values)
    if array.dtype != np.float32:
        raise ValueError(f"{name} must be a float32 array for FRI, got dtype {array.dtype}")
    if array.shape != (n_joints,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be {n_joints} finite numbers, got {array!r}")
    return array


class FRIRobot:
    """The `Robot` interface of one FRI client: `read` gives the sample of the current callback, `write` keeps
    the torque that `command` then sends (the last one kept, for the ramp down after `stop`); after `stop`
    the overlay goes to zero at the loop's torque rate and stays there until the connection ends."""

    def __init__(self, n_joints: int) -> None:
        self.n_joints = n_joints
        self.sample: RobotSample | None = None
        self.tau_nm = np.zeros(n_joints)
        self.stopped = False

    def read(self) -> RobotSample:
        if self.sample is None:
            raise RuntimeError("no FRI sample yet: the loop reads only inside FRI's callbacks")
        return self.sample

    def write(self, tau_nm: np.ndarray) -> None:
        self.tau_nm = np.array(tau_nm, dtype=np.float64)

    def stop(self) -> None:
        self.stopped = True


def lbr_client_class(fri: Any) -> type:
    """The client class over `fri` (pyfri, or a module with its interface): an `fri.LBRClient` whose callbacks run
    a `RobotLoop`. Made per module, since it must subclass that module's `LBRClient`."""

    class LoopLBRClient(fri.LBRClient):
        """An `LBRClient` running `controller` through a `RobotLoop` with `limits`, toward `goals` at `deadlines_s`
        [s] counted from the first command. `error` holds the `SafetyStopError` that stopped it, if any."""

        def __init__(self, controller: Any, limits: SafetyLimits, *, goals: Any, deadlines_s: Any) -> None:
            super().__init__()
            self.robot = FRIRobot(limits.spec.n_joints)
            self.controller, self.limits = controller, limits
            self.goals, self.deadlines_s = goals, deadlines_s
            self.loop: RobotLoop | None = None
            self.error: SafetyStopError | None = None
            self.commands = 0

        def onStateChange(self, old_state: Any, new_state: Any) -> None:  # noqa: N802  (FRI's name)
            old, new = _state_name(old_state), _state_name(new_state)
            step = SESSION_ORDER.index(new) - SESSION_ORDER.index(old)
            if abs(step) != 1 and new != "IDLE":
                raise ValueError(f"FRI's state went from {old} to {new}: states change one step at a time")
            if new == "MONITORING_READY" and old == "MONITORING_WAIT":
                self.loop = RobotLoop(
                    self.controller, self.robot, self.limits, period_s=float(self.robotState().getSampleTime())
                )

        def monitor(self) -> None:
            self.robot.sample = self._sample()

        def waitForCommand(self) -> None:  # noqa: N802  (FRI's name)
            self.robot.sample = self._sample()
            self._send(np.zeros(self.robot.n_joints))

        def command(self) -> None:
            self.robot.sample = self._sample()
            if self.loop is None:
                raise RuntimeError("FRI called command() before its state was MONITORING_READY")
            commanding = _state_name(self.robotState().getSessionState()) == "COMMANDING_ACTIVE"
            quality = _quality_name(self.robotState().getConnectionQuality())
            good = QUALITY_ORDER.index(quality) >= QUALITY_ORDER.index(MIN_CONNECTION_QUALITY)
            if commanding and not good and not self.robot.stopped:
                self.robot.stop()
                self.error = SafetyStopError(f"the FRI connection quality fell to {quality}, below GOOD")
            if self.robot.stopped or not commanding:
                self._send(self._ramped_down())
                return
            try:
                if self.commands == 0:
                    self.loop.start(self.goals, self.deadlines_s)
                tau_nm = self.loop.cycle()
            except SafetyStopError as error:
                self.error = error
                tau_nm = self._ramped_down()
            self.commands += 1
            self._send(tau_nm)

        def _ramped_down(self) -> np.ndarray:
            """The last torque one rate-limited step closer to zero (`SafetyLimits.limited_torque`): a stop
            never steps the overlay faster than the loop allows a command to change."""
            tau_nm = self.limits.limited_torque(np.zeros(self.robot.n_joints), self.robot.tau_nm, self.loop.period_s)
            self.robot.write(tau_nm)
            return tau_nm

        def _sample(self) -> RobotSample:
            state = self.robotState()
            t_s = float(state.getTimestampSec()) + 1e-9 * float(state.getTimestampNanoSec())
            q = np.asarray(state.getMeasuredJointPosition(), dtype=np.float64)
            return RobotSample(t_s=t_s, q_rad=q, tau_measured_nm=np.asarray(state.getMeasuredTorque(), dtype=float))

        def _send(self, tau_nm: np.ndarray) -> None:
            """The interpolator's position echoed and the torque overlay, both float32 (torque mode only)."""
            n = self.robot.n_joints
            ipo = np.asarray(self.robotState().getIpoJointPosition(), dtype=np.float64).astype(np.float32)
            self.robotCommand().setJointPosition(float32_array("joint position", ipo, n))
            if _name(self.robotState().getClientCommandMode()) == "TORQUE":
                self.robotCommand().setTorque(float32_array("torque", np.asarray(tau_nm).astype(np.float32), n))

    return LoopLBRClient


def _name(value: Any) -> str:
    """An FRI enum's name (pybind11 enums carry `.name`; a plain string is its own name)."""
    return str(getattr(value, "name", value)).split(".")[-1]


def _state_name(state: Any) -> str:
    name = _name(state)
    if name not in SESSION_ORDER:
        raise ValueError(f"unknown FRI state {state!r}; known: {', '.join(SESSION_ORDER)}")
    return name


def _quality_name(quality: Any) -> str:
    name = _name(quality)
    if name not in QUALITY_ORDER:
        raise ValueError(f"unknown FRI connection quality {quality!r}; known: {', '.join(QUALITY_ORDER)}")
    return name
