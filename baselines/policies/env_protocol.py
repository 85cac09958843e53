"""What the baselines need from an env: its layout, actuation, model, spec and task, nothing private."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from iiwa_env.actuation import Actuation
from iiwa_env.observation import ObsLayout
from iiwa_env.robots import RobotModel, RobotSpec
from iiwa_env.task import ReachTask


@runtime_checkable
class ReachEnv(Protocol):
    """The unwrapped reach env as the policies, agents and evaluator see it."""

    obs_layout: ObsLayout
    actuation: Actuation
    model: RobotModel
    spec_robot: RobotSpec
    task: ReachTask
    substeps: int

    @property
    def dt(self) -> float: ...

    @property
    def qpos(self) -> Any: ...

    @property
    def qvel(self) -> Any: ...


def unwrapped(env: Any) -> ReachEnv:
    """`env.unwrapped` (a Gymnasium env, wrapped or not), checked to be a reach env."""
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, ReachEnv):
        raise TypeError(
            f"expected an IiwaReach env (with obs_layout, actuation, model, ...), got {type(base).__name__}"
        )
    return base
