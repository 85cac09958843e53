"""Model-mismatch options: what the simulated arm has that the controllers' model does not know.

Each option is a constant or a range `(low, high)` drawn uniformly at every reset from the env's
generator. Defaults keep the nominal, model-consistent task.

| option | unit | meaning |
|---|---|---|
| `payload_mass` | kg | point mass at the flange link's centre of mass (inertia about it unchanged) |
| `joint_damping` | N m s/rad | viscous joint damping, scalar or per joint |
| `joint_friction` | N m | Coulomb joint friction (PyBullet velocity motor with that force), scalar or per joint |
| `obs_noise_std` | rad, rad/s | standard deviation of Gaussian noise on the observed q and dq |
| `action_delay` | control steps | the action applied is the one given this many steps earlier (zeros at first) |
| `link_mass_scale` | 1 | each joint's child link's mass and inertia times this, scalar or per joint (1: the URDF's) |
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from iiwa_env import validation
from iiwa_env.robots import RobotModel
from iiwa_env.world import DAMPING_STABILITY_BOUND, damping_stability_margin


def _spec(name: str, value: Any, n_joints: int | None) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) arrays of a constant, per-joint array or (low, high) range; validated >= 0."""
    shape = () if n_joints is None else (n_joints,)
    form = f"a number{'' if n_joints is None else f' or {n_joints} numbers'}, or a (low, high) range of them"
    if isinstance(value, (tuple, list)) and len(value) == 2 and (n_joints is None or n_joints != 2):
        low, high = (validation.real_array(name, v, form) for v in value)
    else:
        low = high = validation.real_array(name, value, form)
    try:
        low, high = np.broadcast_to(low, shape).copy(), np.broadcast_to(high, shape).copy()
    except ValueError:
        raise ValueError(f"{name} must be {form}, got {value!r}") from None
    if not (np.all(low >= 0) and np.all(high >= low)):
        raise ValueError(f"{name} must be >= 0, with low <= high; got {value!r}")
    return low, high


MAX_OBS_NOISE_STD = 1.0
"""Largest sensor noise accepted [rad, rad/s]: beyond it the observation says nothing of the state."""
MAX_PAYLOAD_KG = 1000.0
"""Largest payload accepted [kg] (the iiwa 14 is rated for 14 kg)."""
MAX_FRICTION_NM = 1e4
"""Largest Coulomb friction accepted [N m] (beyond any joint's torque limit here)."""
LINK_MASS_SCALE_RANGE = (0.1, 10.0)
"""Factors of the links' masses and inertias accepted: a tenth to ten times the URDF's."""


@dataclass(frozen=True)
class Dynamics:
    """One episode's drawn perturbations."""

    payload_mass: float
    joint_damping: np.ndarray
    joint_friction: np.ndarray
    obs_noise_std: float
    action_delay: int
    link_mass_scale: np.ndarray | None = None
    """Each joint's child link's mass and inertia factor, (n,); None: the URDF's (all 1)."""

    def to_info(self) -> dict[str, Any]:
        n = self.joint_damping.shape[0]
        return {
            "payload_mass": self.payload_mass,
            "joint_damping": self.joint_damping.copy(),
            "joint_friction": self.joint_friction.copy(),
            "obs_noise_std": self.obs_noise_std,
            "action_delay": self.action_delay,
            "link_mass_scale": np.ones(n) if self.link_mass_scale is None else self.link_mass_scale.copy(),
        }


class Perturbations:
    """Validated model-mismatch options of one env; `sample(rng)` draws an episode's `Dynamics`."""

    def __init__(
        self,
        model: RobotModel,
        payload_mass: Any = 0.0,
        joint_damping: Any = 0.0,
        joint_friction: Any = 0.0,
        obs_noise_std: Any = 0.0,
        action_delay: Any = 0,
        link_mass_scale: Any = 1.0,
    ) -> None:
        self.n_joints = n_joints = model.n_joints
        self._scale = _spec("link_mass_scale", link_mass_scale, n_joints)
        low_scale, high_scale = LINK_MASS_SCALE_RANGE
        if np.any(self._scale[0] < low_scale) or np.any(self._scale[1] > high_scale):
            raise ValueError(
                f"link_mass_scale must lie in [{low_scale:g}, {high_scale:g}] (a factor of the URDF's masses and "
                f"inertias, scalar, per joint's child link or a (low, high) range), got {link_mass_scale!r}"
            )
        self._payload = _spec("payload_mass", payload_mass, None)
        self._damping = _spec("joint_damping", joint_damping, n_joints)
        self._friction = _spec("joint_friction", joint_friction, n_joints)
        self._noise = _spec("obs_noise_std", obs_noise_std, None)
        for name, given, (_, high), bound, unit in (
            ("payload_mass", payload_mass, self._payload, MAX_PAYLOAD_KG, "kg"),
            ("joint_friction", joint_friction, self._friction, MAX_FRICTION_NM, "N m"),
            ("obs_noise_std", obs_noise_std, self._noise, MAX_OBS_NOISE_STD, "rad (rad/s)"),
        ):
            if np.any(high > bound):
                raise ValueError(f"{name} must be at most {bound:g} {unit}, got {given!r}")
        # PyBullet applies joint damping explicitly too: past the same bound as the env's background
        # damping, more damping makes the joints faster (1e4 N m s/rad drove them to the 100 rad/s clamp).
        if np.any(self._damping[1] > 0):
            margin = damping_stability_margin(model, self._damping[1])
            if margin >= DAMPING_STABILITY_BOUND:
                raise ValueError(
                    f"joint_damping {joint_damping!r} N m s/rad is beyond PyBullet's explicit damping's "
                    f"stability bound: dt max eig(M^-1 D) = {margin:.3g} at dt = 1 ms, it must stay below "
                    f"{DAMPING_STABILITY_BOUND:g}"
                )
        delays = action_delay if isinstance(action_delay, (tuple, list)) and len(action_delay) == 2 else [action_delay]
        for delay in delays:
            validation.integer("action_delay", delay, "a whole number of control steps >= 0, or a (low, high) range")
        delay_low, delay_high = _spec("action_delay", action_delay, None)
        self._delay = (int(delay_low), int(delay_high))

    @property
    def noisy_observations(self) -> bool:
        """True when the observed q and dq can carry sensor noise."""
        return bool(np.any(self._noise[1] > 0))

    @property
    def nominal(self) -> bool:
        """True when every option is zero: the simulated arm is the model."""
        specs = (self._payload, self._damping, self._friction, self._noise)
        unscaled = bool(np.all(self._scale[0] == 1.0) and np.all(self._scale[1] == 1.0))
        return all(not np.any(high) for _, high in specs) and self._delay[1] == 0 and unscaled

    @property
    def scales_links(self) -> bool:
        """True when a link's mass or inertia can differ from the URDF's."""
        return not bool(np.all(self._scale[0] == 1.0) and np.all(self._scale[1] == 1.0))

    def sample(self, rng: np.random.Generator) -> Dynamics:
        """Draw one episode's values (constants are returned as they are, without using rng)."""

        def draw(spec: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
            low, high = spec
            return low.copy() if np.array_equal(low, high) else rng.uniform(low, high)

        low_delay, high_delay = self._delay
        return Dynamics(
            payload_mass=float(draw(self._payload)),
            joint_damping=draw(self._damping),
            joint_friction=draw(self._friction),
            obs_noise_std=float(draw(self._noise)),
            action_delay=low_delay if low_delay == high_delay else int(rng.integers(low_delay, high_delay + 1)),
            link_mass_scale=draw(self._scale) if self.scales_links else None,
        )


class DelayLine:
    """The action delay of one arm: `push(a)` returns the action given `steps` control steps earlier
    (zeros for the first `steps` steps); with no delay, `a` itself."""

    def __init__(self, n_joints: int, steps: int = 0) -> None:
        self.n_joints = n_joints
        self._queue: deque[np.ndarray] = deque()
        self.reset(steps)

    def reset(self, steps: int) -> None:
        """Start an episode with a delay of `steps` control steps."""
        self._queue = deque([np.zeros(self.n_joints)] * steps)

    def push(self, action: np.ndarray) -> np.ndarray:
        """The action to apply now, given `action` now."""
        if not self._queue:
            return action
        self._queue.append(action.copy())
        return self._queue.popleft()

    def pending(self) -> list[np.ndarray]:
        """The actions in flight, oldest first (copies: for a saved state)."""
        return [a.copy() for a in self._queue]

    def restore(self, pending: list[np.ndarray]) -> None:
        """Continue with the actions `pending` returned in flight."""
        self._queue = deque(a.copy() for a in pending)
