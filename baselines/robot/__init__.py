"""Controllers on a robot's own interface: the robot loop and its checks (`loop`), a simulated robot behind the
same interface (`simulated`). It knows the env-free controllers of `baselines.control`, never an env."""

from baselines.robot.loop import (
    LoopTiming,
    Robot,
    RobotLoop,
    RobotSample,
    SafetyLimits,
    SafetyStopError,
    VelocityEstimate,
)
from baselines.robot.simulated import SimulatedRobot

__all__ = [
    "LoopTiming",
    "Robot",
    "RobotLoop",
    "RobotSample",
    "SafetyLimits",
    "SafetyStopError",
    "SimulatedRobot",
    "VelocityEstimate",
]
