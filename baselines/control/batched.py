"""One controller object for N arms: each arm's own plan, kinematics and compensation, one law call.

    ctrl = make_batched_controller("impedance", n_arms=16, robot="iiwa14", control_freq=1000)
    ctrl.reset(q, goals, deadlines_s)        # q (N, n) [rad], goals (N, n_goals, 3 or 7), deadlines (N, n_goals) [s]
    tau_nm = ctrl.torque_rows(t_s, q, dq)   # (N, n) [N m]; row i is arm i's own controller's torque

Each arm keeps a `Controller` of its own (its IK plan, its Pinocchio data, its observer and payload
estimate): what must run per arm does (Pinocchio's kinematics, the plan's sample, the rotation error's
log3), and what is algebra runs once over the rows (`baselines.control.laws` takes stacked states).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control.controllers import Controller
from baselines.control.registry import build_controller
from iiwa_env import validation
from iiwa_env.robots import RobotSpec


class BatchedController:
    """N arms' controllers of one law, gains and timing, driven as one (see the module docstring).

    Args:
        name: a law of `baselines.control.registry.CONTROLLERS`.
        n_arms: the number of arms N (>= 1).
        robot: a `RobotSpec` or a name of `iiwa_env.robots.ROBOTS`.
        control_dt_s: the period between torque calls [s].
        options: `build_controller`'s keywords (`robust`, `loop_delay_s`, `gravity_by_robot`, `goal_type`)
            and gains fields, the same for every arm.
    """

    def __init__(self, name: str, *, n_arms: int, robot: RobotSpec | str, control_dt_s: float, **options: Any) -> None:
        n_arms = validation.integer("n_arms", n_arms, "a whole number of arms >= 1", lambda n: n >= 1)
        if options.get("scene") is not None:
            raise ValueError("scene: the batched laws run in free space; a scene's laws run one arm at a time")
        first = build_controller(name, robot=robot, control_dt_s=control_dt_s, **dict(options))
        others = [
            build_controller(name, robot=robot, control_dt_s=control_dt_s, **dict(options)) for _ in range(n_arms - 1)
        ]
        self.arms: list[Controller] = [first, *others]
        self.name = first.name
        self.n_arms, self.n_joints = n_arms, first.n_joints
        self.tau_max_nm = first.tau_max_nm
        self.deadlines_s: np.ndarray | None = None
        self._limit_margins_rad: np.ndarray | None = None  # every arm's margin, fixed by its plan at reset

    @property
    def robust(self) -> bool:
        """Whether the law compensates unmodelled torques."""
        return self.arms[0].robust

    @property
    def gains(self) -> Any:
        """The law's gains (every arm's)."""
        return self.arms[0].gains

    def reset(
        self, q: np.ndarray, goals: np.ndarray, deadlines_s: np.ndarray, tau_before_nm: np.ndarray | None = None
    ) -> None:
        """Plan every arm's episode: q (N, n) [rad], goals (N, n_goals, 3 or 7), deadlines_s (n_goals,) or
        (N, n_goals) [s], tau_before_nm (N, n) [N m] or None (`Controller.reset`, arm by arm)."""
        q = self._rows("q", q)
        goals = np.asarray(goals, dtype=np.float64)
        if goals.ndim != 3 or goals.shape[0] != self.n_arms:
            raise ValueError(
                f"{self.name}: goals must have shape (n_arms={self.n_arms}, n_goals, 3 or 7), got {goals.shape}"
            )
        deadlines_s = np.asarray(deadlines_s, dtype=np.float64)
        deadlines_s = (
            np.broadcast_to(deadlines_s, (self.n_arms, goals.shape[1])) if deadlines_s.ndim == 1 else deadlines_s
        )
        if deadlines_s.shape != goals.shape[:2]:
            raise ValueError(f"{self.name}: deadlines_s must have shape {goals.shape[:2]}, got {deadlines_s.shape}")
        before = None if tau_before_nm is None else self._rows("tau_before_nm", tau_before_nm)
        for arm, controller in enumerate(self.arms):
            controller.reset(q[arm], goals[arm], deadlines_s[arm], None if before is None else before[arm])
        self.deadlines_s = np.array(deadlines_s)
        margins = [controller.limit_margin_rad for controller in self.arms]
        self._limit_margins_rad = None if margins[0] is None else rows_of(margins)

    def command(self, t_s: float | np.ndarray, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The joint torques (N, n) [N m] at times t_s [s] (one for all, or (N,)) and states q, dq (N, n)."""
        if self.deadlines_s is None:
            raise RuntimeError(f"{self.name}: call reset(q, goals, deadlines) before the first torque")
        q, dq = self._rows("q", q), self._rows("dq", dq)
        times = np.broadcast_to(np.asarray(t_s, dtype=np.float64), (self.n_arms,)).tolist()
        parts = [arm.reference_at(times[i], q[i], dq[i]) for i, arm in enumerate(self.arms)]
        reference = stack_term([part[0] for part in parts])
        q_law = rows_of([part[1] for part in parts])
        disturbance_nm = None if parts[0][2] is None else rows_of([part[2] for part in parts])
        first = self.arms[0]
        terms = first.terms(reference, q_law, dq, limit_margin_rad=self._limit_margins_rad)
        return first.finish(first.law_function(reference.state, dq, **terms), reference.state, disturbance_nm)

    def applied(self, tau_nm: np.ndarray) -> None:
        """Tell each robust arm the torque (N, n) [N m] that acted for its last command (a no-op otherwise)."""
        if self.robust:
            tau_nm = self._rows("tau_nm", tau_nm)
            for arm, controller in enumerate(self.arms):
                controller.applied(tau_nm[arm])

    def torque_rows(self, t_s: float | np.ndarray, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """`command`, taking it as applied (within the torque limits): joint torques (N, n) [N m]."""
        tau_nm = self.command(t_s, q, dq)
        self.applied(np.clip(tau_nm, -self.tau_max_nm, self.tau_max_nm))
        return tau_nm

    def reference_ee(self, t_s: float) -> np.ndarray | None:
        """Every arm's reference end-effector position (N, 3) [m] at t_s, where the law has one."""
        rows = [arm.reference_ee(t_s) for arm in self.arms]
        return None if rows[0] is None else rows_of(rows)

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Every arm's reference joint positions (N, n) [rad] and velocities (N, n) [rad/s] at t_s, where
        the law has them."""
        rows = [arm.reference_joints(t_s) for arm in self.arms]
        return None if rows[0] is None else (rows_of([r[0] for r in rows]), rows_of([r[1] for r in rows]))

    def _rows(self, name: str, value: Any) -> np.ndarray:
        rows = np.asarray(value, dtype=np.float64)
        if rows.shape != (self.n_arms, self.n_joints):
            raise ValueError(f"{self.name}: {name} must have shape ({self.n_arms}, {self.n_joints}), got {rows.shape}")
        return rows


def stack_term(values: list[Any]) -> Any:
    """N arms' values of one quantity as one: a value every arm shares stays as it is, arrays stack into
    rows, tuples (a reference, its `KinematicState`) stack field by field (a field every arm leaves None
    stays None), and scalars every arm agrees on stay scalars."""
    first = values[0]
    if first is None or (len(values) > 1 and all(value is first for value in values)):
        return first
    if isinstance(first, tuple):
        return type(first)(*(stack_term(list(field)) for field in zip(*values, strict=True)))
    if np.ndim(values[0]) == 0:
        if any(value != values[0] for value in values):
            raise ValueError(f"the arms disagree on a scalar term: {sorted(set(values))}")
        return values[0]
    return rows_of(values)


def rows_of(arrays: list[np.ndarray]) -> np.ndarray:
    """Arrays of one shape as the rows of one array (N, ...): `np.stack`'s result, by `np.array`, which copies
    the same values at a third of `np.stack`'s overhead on 16 small arrays; ValueError on unequal shapes."""
    rows = np.array(arrays)
    if rows.dtype == object or rows.shape[1:] != np.shape(arrays[0]):
        raise ValueError(f"the arms' terms must have one shape, got {sorted({np.shape(a) for a in arrays})}")
    return rows


def make_batched_controller(
    name: str, *, n_arms: int, robot: RobotSpec | str = "iiwa14", control_freq: float = 1000, **options: Any
) -> BatchedController:
    """`make_controller` for N arms: the same law, keywords and gains on every arm, called at `control_freq` [Hz]."""
    control_freq = validation.real("control_freq", control_freq, "a rate > 0 Hz", lambda f: f > 0)
    return BatchedController(name, n_arms=n_arms, robot=robot, control_dt_s=1.0 / control_freq, **options)
