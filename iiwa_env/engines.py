"""The physics engines an env can run on, by name: PyBullet (the default) and MuJoCo (extra `mujoco`).

Both simulate the same URDF with the same interface (`BulletSim`'s methods), so the env, its parts and
every controller are the same on either; only `make_sim` knows which engine it builds.
"""

from __future__ import annotations

from typing import Any

from iiwa_env.actuation import BackgroundTorques
from iiwa_env.robots import RobotSpec
from iiwa_env.sim import BulletSim

BACKENDS = ("pybullet", "mujoco")
"""Engine names of the `backend` keyword."""


def make_sim(
    backend: str,
    spec: RobotSpec,
    *,
    time_step_s: float,
    gui: bool = False,
    steps_per_call: int = 1,
    n_arms: int = 1,
    background: BackgroundTorques | None = None,
    threads: int = 0,
) -> Any:
    """The simulator of `backend` for `spec` (`BulletSim` or `mujoco_sim.MujocoSim`). `background` and
    `threads` are MuJoCo's (its actuators apply the background torques, its rollout steps the arms);
    ValueError when given for PyBullet, where the env applies the background torques itself."""
    if backend == "mujoco":
        from iiwa_env.mujoco_sim import MujocoSim

        return MujocoSim(
            spec,
            time_step_s=time_step_s,
            gui=gui,
            steps_per_call=steps_per_call,
            n_arms=n_arms,
            background=background,
            threads=threads,
        )
    if background is not None or threads:
        raise ValueError("background torques applied by the engine and physics_threads need backend='mujoco'")
    return BulletSim(spec, time_step_s=time_step_s, gui=gui, steps_per_call=steps_per_call, n_arms=n_arms)
