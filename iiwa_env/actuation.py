"""Actuation: how an action becomes the joint torques the simulator applies, and back.

At every physics step the applied torque is

    tau = clip(action * tau_per_action_nm + g(q) [if gravity_compensation] - D dq, -tau_max, tau_max)

with `tau_per_action_nm = action_scale * tau_max_nm`, g(q) Pinocchio's gravity torques and D the
background damping [N m s/rad]. The env applies it through `torque`; a scripted policy or an agent
that wants a torque asks `action` for the action that gives it. No other module writes this formula.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from iiwa_env import validation
from iiwa_env.robots import RobotModel
from iiwa_env.world import DAMPING_STABILITY_BOUND, damping_stability_margin

if TYPE_CHECKING:
    from iiwa_env.engines.simulator import Simulator


@dataclass(frozen=True)
class BackgroundTorques:
    """The background part of `Actuation`'s formula, for an engine that applies it itself at every physics
    step: tau = clip(tau_policy + g(q) [if gravity_compensation] - D dq, -tau_max_nm, tau_max_nm), where
    g(q) is the arm's gravity torques without any payload (the controllers' model does not know one)."""

    gravity_compensation: bool
    damping_nms: np.ndarray
    tau_max_nm: np.ndarray


@dataclass(frozen=True)
class Actuation:
    """The action-to-torque map of one env (see the module docstring). The torque methods take one
    arm's (n,) arrays or a batch of arms' (batch, n) rows.

    Args:
        model: the arm's Pinocchio model (its spec gives the torque limits; g(q) comes from it).
        action_scale: fraction of the torque limits an action of +1 commands, in (0, 1], scalar or
            per joint.
        gravity_compensation: add g(q) at every physics step.
        background_damping_nms: D [N m s/rad], scalar or per joint, >= 0: add -D dq at every physics step.
    """

    model: RobotModel = field(repr=False, compare=False)
    action_scale: Any = 1.0
    gravity_compensation: bool = False
    background_damping_nms: Any = 0.0
    tau_max_nm: np.ndarray = field(init=False, repr=False)
    tau_per_action_nm: np.ndarray = field(init=False, repr=False)
    has_background_torques: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = self.model.n_joints
        scale = validation.per_joint("action_scale", self.action_scale, n, "in (0, 1]", lambda x: (x > 0) & (x <= 1))
        damping = validation.per_joint(
            "background_damping", self.background_damping_nms, n, ">= 0 N m s/rad", lambda x: x >= 0
        )
        validation.flag("gravity_compensation", self.gravity_compensation)
        if np.any(damping > 0):
            margin = damping_stability_margin(self.model, damping)
            if margin >= DAMPING_STABILITY_BOUND:
                raise ValueError(
                    f"background_damping {damping.tolist()} N m s/rad is beyond the explicit damping's stability "
                    f"bound: dt max eig(M^-1 D) = {margin:.2f} at dt = 1 ms, it must stay below "
                    f"{DAMPING_STABILITY_BOUND:g} (more damping would make the arm faster)"
                )
        tau_max = np.array(self.model.spec.torque_limits, dtype=np.float64)
        tau_max.setflags(write=False)
        tau_per_action = scale * tau_max
        tau_per_action.setflags(write=False)
        values = {
            "action_scale": scale,
            "gravity_compensation": bool(self.gravity_compensation),
            "background_damping_nms": damping,
            "tau_max_nm": tau_max,
            "tau_per_action_nm": tau_per_action,
            "has_background_torques": bool(self.gravity_compensation) or bool(np.any(damping > 0)),
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_has_damping", bool(np.any(damping > 0)))
        object.__setattr__(self, "_action_shape", (n,))
        object.__setattr__(self, "_tau_min_nm", -tau_max)
        normalised = bool(np.all(scale == 1.0)) and not values["has_background_torques"]
        object.__setattr__(self, "_action_is_normalised_torque", normalised)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Actuation):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]  # mutable-array fields: compare, do not hash

    # ------------------------------------------------------------------------------ actions
    def checked_action(self, action: Any, n_arms: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """An action (n,) (or with `n_arms`, actions (n_arms, n)) as float64 clipped to [-1, 1], and
        which joints were clipped. ValueError on a wrong shape, non-numbers, NaN or inf, before any
        state changes."""
        name, shape = ("action", self._action_shape) if n_arms is None else ("actions", (n_arms, *self._action_shape))
        try:
            raw = action if type(action) is np.ndarray else np.asarray(action)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{name} must be an array of shape {shape} of real numbers: {error}") from None
        if raw.dtype.kind not in "fiu":  # strings, booleans, complex numbers, objects
            raise ValueError(f"{name} must be an array of shape {shape} of real numbers, got dtype {raw.dtype}")
        a = raw.astype(np.float64)
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        if n_arms is None:  # on Python floats: for 7 numbers, cheaper than numpy's calls
            values = a.tolist()
            total = sum(values)  # not finite if any entry is NaN or inf (or, rarely, on overflow)
            if math.isfinite(total) and min(values) >= -1.0 and max(values) <= 1.0:
                return a, np.zeros(shape, dtype=bool)  # new arrays: infos share no objects
            finite = math.isfinite(total) or bool(np.all(np.isfinite(a)))
        else:
            if np.abs(a).max() <= 1.0:
                return a, np.zeros(shape, dtype=bool)
            finite = bool(np.isfinite(a).all())
        if not finite:
            bad = (np.flatnonzero if n_arms is None else np.argwhere)(~np.isfinite(a)).tolist()
            where = "joints" if n_arms is None else "(arm, joint)"
            raise ValueError(f"{name} holds NaN or inf at {where} {bad}; the simulation was not stepped")
        a_clipped = np.minimum(np.maximum(a, -1.0), 1.0)
        return a_clipped, a != a_clipped

    def normalised_torque(self, action: np.ndarray, tau_nm: np.ndarray) -> np.ndarray:
        """tau / tau_max (the effort term's input): the action itself where the action is that already
        (action_scale 1, no background torques), so the reward keeps the action's bits."""
        return action if self._action_is_normalised_torque else tau_nm / self.tau_max_nm

    # ------------------------------------------------------------------------------ torques
    def _with_background(self, tau_nm: np.ndarray | float, q: np.ndarray, dq: np.ndarray) -> np.ndarray | float:
        """tau_nm - D dq + g(q) [N m]: the one place the background torques are written, in the
        order of operations the env has always used (so trajectories keep their bits)."""
        if self._has_damping:
            tau_nm = tau_nm - self.background_damping_nms * dq
        if self.gravity_compensation:
            tau_nm = tau_nm + (self.model.gravity(q) if q.ndim == 1 else self.model.gravity_rows(q))
        return tau_nm

    def background(self) -> BackgroundTorques | None:
        """This actuation's background torques as an engine would apply them natively (None if none)."""
        if not self.has_background_torques:
            return None
        return BackgroundTorques(self.gravity_compensation, self.background_damping_nms, self.tau_max_nm)

    def background_torque(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray | float:
        """What the env adds to the policy's torque at state (q, dq): g(q) and -D dq [N m] (0.0 if nothing)."""
        return self._with_background(0.0, q, dq)

    def policy_torque(self, action: np.ndarray) -> np.ndarray:
        """The torque [N m] of the policy's part of an action in [-1, 1]: action * tau_per_action_nm."""
        return action * self.tau_per_action_nm

    def applied_torque(self, tau_policy_nm: np.ndarray, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The torque applied at one physics step [N m] for the policy's torque `tau_policy_nm` at
        state (q, dq), clipped to the limits, and which joints were clipped."""
        tau_total = self._with_background(tau_policy_nm, q, dq)
        tau_nm = np.minimum(np.maximum(tau_total, self._tau_min_nm), self.tau_max_nm)
        return tau_nm, tau_nm != tau_total

    def hold(
        self, sim: Simulator, tau_policy_nm: np.ndarray, torque_clipped: np.ndarray, *, state: np.ndarray, substeps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step `sim` through one control period of `substeps` physics steps with the policy's torque held:
        in one simulator call when there are no background torques or the engine adds them itself, else
        with `applied_torque` at the state of each physics step (`state` (2 n,) the first one's). Takes one
        arm's (n,) torque (arm 0) or every arm's (N, n) rows; returns the torques applied at the last step
        and the clip flags of all of them (`torque_clipped` or-ed in place)."""
        single = tau_policy_nm.ndim == 1
        if not self.has_background_torques:
            sim.step(tau_policy_nm) if single else sim.step_rows(tau_policy_nm)
            return tau_policy_nm, torque_clipped
        if sim.applies_background:
            tau_rows, clipped_rows = sim.step_background_rows(tau_policy_nm[None] if single else tau_policy_nm)
            return (
                (tau_rows[0], torque_clipped | clipped_rows[0]) if single else (tau_rows, torque_clipped | clipped_rows)
            )
        n, tau_nm = self.model.n_joints, tau_policy_nm
        for substep in range(substeps):
            if substep > 0:
                state = _joint_state(sim) if single else sim.joint_states_rows()
            tau_nm, clipped = self.applied_torque(tau_policy_nm, state[..., :n], state[..., n:])
            torque_clipped |= clipped
            sim.step(tau_nm) if single else sim.step_rows(tau_nm)
        return tau_nm, torque_clipped

    def torque(self, action: np.ndarray, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The torque [N m] applied at state (q, dq) for an action (clipped to [-1, 1] first)."""
        a = np.minimum(np.maximum(np.asarray(action, dtype=np.float64), -1.0), 1.0)
        return self.applied_torque(self.policy_torque(a), q, dq)[0]

    def action(self, tau_nm: np.ndarray, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The action (float32, in [-1, 1]) whose applied torque at (q, dq) is `tau_nm` [N m], as
        close as the action range allows: the background torques taken back out, then scaled."""
        tau_policy = tau_nm - self.background_torque(q, dq) if self.has_background_torques else tau_nm
        return self.policy_action(tau_policy)

    def policy_action(self, tau_policy_nm: np.ndarray) -> np.ndarray:
        """The action (float32, in [-1, 1]) whose policy part is `tau_policy_nm` [N m] (the background
        torques not included): the inverse of `policy_torque`, clipped to the action range."""
        return np.minimum(np.maximum(tau_policy_nm / self.tau_per_action_nm, -1.0), 1.0).astype(np.float32)

    # ------------------------------------------------------------------------------ saved runs
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings (for a saved run's config.json); the model is not included."""
        return {
            "action_scale": self.action_scale.tolist(),
            "gravity_compensation": self.gravity_compensation,
            "background_damping_nms": self.background_damping_nms.tolist(),
            "tau_max_nm": self.tau_max_nm.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], model: RobotModel) -> Actuation:
        """The actuation `to_dict` described, on `model`; ValueError when the saved torque limits
        are not `model`'s (the run was made on another arm)."""
        actuation = cls(model, data["action_scale"], data["gravity_compensation"], data["background_damping_nms"])
        saved_limits = np.asarray(data.get("tau_max_nm", actuation.tau_max_nm), dtype=np.float64)
        if saved_limits.shape != actuation.tau_max_nm.shape or not np.allclose(saved_limits, actuation.tau_max_nm):
            raise ValueError(
                f"saved actuation has torque limits {saved_limits.tolist()} N m, "
                f"the model's are {actuation.tau_max_nm.tolist()}"
            )
        return actuation


def _joint_state(sim: Simulator) -> np.ndarray:
    """Arm 0's (q [rad], dq [rad/s]) as one (2 n,) array."""
    q, dq = sim.joint_state_lists()
    return np.array([*q, *dq])
