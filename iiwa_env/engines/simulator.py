"""`Simulator`: what an env asks of a physics engine, whichever it is.

`BulletSim` (PyBullet) and `MujocoSim` (MuJoCo) implement it; the env and the vector env hold a `Simulator`
and never ask which engine it is. Arm 0 is the arm of the single-arm methods; the `*_rows` methods and the
`arm=` arguments address every arm of a world of several.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from iiwa_env.perturbations import Dynamics
from iiwa_env.scenes import Scene


@runtime_checkable
class Simulator(Protocol):
    """The interface of an engine's world of `n_arms` torque-controlled arms (see the module docstring)."""

    @property
    def n_arms(self) -> int:
        """Arms in this world."""
        ...

    @property
    def is_open(self) -> bool:
        """False once `close` has run."""
        ...

    @property
    def applies_background(self) -> bool:
        """True when the engine adds the background torques (g(q), -D dq) itself: step with
        `step_background_rows`; False when the env's `Actuation` adds them at each physics step."""
        ...

    def check_open(self) -> None:
        """RuntimeError once `close` has run."""
        ...

    def apply_dynamics(self, dynamics: Dynamics, arm: int = 0) -> None:
        """Give an episode's drawn payload, joint damping and joint friction to arm `arm`."""
        ...

    def reset_state(self, q: np.ndarray, dq: np.ndarray, arm: int = 0) -> None:
        """Set `arm`'s joint positions [rad] and velocities [rad/s] directly (no dynamics)."""
        ...

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques tau [N m] to arm 0 for the world's physics steps per call."""
        ...

    def step_rows(self, tau_nm: np.ndarray) -> None:
        """Apply torques (n_arms, n) [N m], row i to arm i, and advance every arm."""
        ...

    def step_background_rows(self, tau_policy_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance every arm with the policy's torques (n_arms, n) [N m] and the background torques added
        at each physics step; the torques applied at the last step and each joint's clip flag."""
        ...

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Arm 0's q [rad] and dq [rad/s], (n,) each."""
        ...

    def joint_state_lists(self) -> tuple[list[float] | tuple[float, ...], list[float] | tuple[float, ...]]:
        """`joint_state` as sequences of Python floats."""
        ...

    def joint_states_rows(self) -> np.ndarray:
        """Every arm's joint state as rows (n_arms, 2 n): q [rad] then dq [rad/s]."""
        ...

    def load_scene(self, scene: Scene | None) -> None:
        """Replace the world's obstacles with `scene`'s (static, colliding with arm 0); None removes them."""
        ...

    def obstacle_contact(self) -> tuple[str, int] | None:
        """(arm 0's link name, the obstacle's index in the scene) of a contact after the last step, or None."""
        ...

    def show_goals(self, goals: np.ndarray, radius_m: float = 0.03) -> None:
        """Draw the goals as markers (nothing on an engine without a window or renderer)."""
        ...

    def render_rgb(self, width: int, height: int) -> np.ndarray:
        """An RGB frame (height, width, 3) uint8; ValueError on an engine that does not render."""
        ...

    def close(self) -> None:
        """Release the engine's resources (idempotent)."""
        ...
