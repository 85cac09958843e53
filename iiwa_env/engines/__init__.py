"""The physics engines an env can run on, by name: PyBullet (the default) and MuJoCo (extra `mujoco`).

Each engine is a module of its own (`bullet`; `mujoco_sim` with its `mujoco_model`), none importing
another, and each implements `Simulator`: the env, its parts and every controller are the same on either,
and only `make_sim` knows which engine it builds. MuJoCo is imported only when asked for.
"""

from __future__ import annotations

from iiwa_env.actuation import BackgroundTorques
from iiwa_env.engines.simulator import Simulator
from iiwa_env.robots import RobotSpec
from iiwa_env.world import DEFAULT_WORLD, SimWorld

BACKENDS = ("pybullet", "mujoco")
"""Engine names of the `backend` keyword."""

__all__ = ["BACKENDS", "Simulator", "make_sim"]


def make_sim(
    backend: str,
    spec: RobotSpec,
    world: SimWorld = DEFAULT_WORLD,
    *,
    background: BackgroundTorques | None = None,
    threads: int = 0,
) -> Simulator:
    """The simulator of `backend` for `spec` in `world` (`bullet.BulletSim` or `mujoco_sim.MujocoSim`). `background`
    and `threads` are MuJoCo's (its actuators apply the background torques, its rollout steps the arms);
    ValueError when given for PyBullet, where the env applies the background torques itself."""
    if backend == "mujoco":
        from iiwa_env.engines.mujoco_sim import MujocoSim

        return MujocoSim(spec, world, background=background, threads=threads)
    if background is not None or threads:
        raise ValueError("background torques applied by the engine and physics_threads need backend='mujoco'")
    from iiwa_env.engines.bullet import BulletSim

    return BulletSim(spec, world)
