"""Scripted policies: an env-free `Controller` bound to an env's observation layout and actuation.

A policy is a callable `policy(obs) -> action` with actions in [-1, 1]^n, plus `reset(obs, info)` to
plan. It reads q, dq and the clock from the observation through the env's `ObsLayout` (the time is the
active deadline minus the time left to it, so a policy holds no clock of its own and works under any
wrapper that keeps the observation) and turns the controller's torques into actions through the env's
`Actuation` (which takes out whatever background torques the env adds, so the gains see the bare arm).

On a vector env (`iiwa_env.vector_env.IiwaReachVectorEnv`) the policy drives every arm at once: its
controller is a `BatchedController`, and observations, infos and actions are (N, ...) rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control.batched import BatchedController
from baselines.control.controllers import Controller
from baselines.control.registry import CONTROLLERS, build_controller
from baselines.policies.env_protocol import unwrapped
from iiwa_env import validation
from iiwa_env.actuation import Actuation
from iiwa_env.observation import ObsLayout

POLICIES = CONTROLLERS
"""The scripted policies by name: one per law of `baselines.control.registry.CONTROLLERS`."""


class ScriptedPolicy:
    """`controller` as a policy of an env whose observations follow `obs_layout` and whose actions
    become torques through `actuation`."""

    def __init__(
        self,
        controller: Controller | BatchedController,
        obs_layout: ObsLayout,
        actuation: Actuation,
        avoid_obstacles: bool = True,
    ) -> None:
        self.controller = controller
        self.avoid_obstacles = avoid_obstacles
        self.name = controller.name
        self.obs_layout = obs_layout
        self.actuation = actuation

    @property
    def gains(self) -> Any:
        """The controller's gains."""
        return self.controller.gains

    @property
    def robust(self) -> bool:
        """Whether the controller compensates unmodelled torques."""
        return self.controller.robust

    def split(self, obs: Any) -> tuple[np.ndarray, np.ndarray, Any]:
        """(q [rad], dq [rad/s], t [s]) of an observation (or of each row of a batch); t = active deadline -
        time left."""
        deadlines_s = self.controller.deadlines_s
        if deadlines_s is None:
            raise RuntimeError(f"{self.name}: call reset(obs, info) before the first action")
        q, dq = self.obs_layout.joint_state(obs)
        time_left_s, goal_index = self.obs_layout.clock(obs)
        if deadlines_s.ndim == 2:  # N arms: each row's own deadline
            return q, dq, deadlines_s[np.arange(len(goal_index)), goal_index] - time_left_s
        return q, dq, float(deadlines_s[goal_index]) - time_left_s

    def reset(self, obs: Any, info: dict) -> None:
        """Plan the episode from the reset observation and info (`goals`, `deadlines`)."""
        q, dq = self.obs_layout.joint_state(obs)
        # An env with a delay line applies zero actions until the first command arrives.
        tau_before_nm = self.actuation.torque(np.zeros(q.shape), q, dq) if self.controller.robust else None
        if hasattr(self.controller, "use_scene"):  # one arm's controller keeps clear of this episode's obstacles
            self.controller.use_scene(info.get("scene"), floor=self.avoid_obstacles)
        self.controller.reset(q, info["goals"], info["deadlines"], tau_before_nm=tau_before_nm)

    def reference_ee(self, t_s: float) -> np.ndarray | None:
        """The controller's reference end-effector position [m] at t_s."""
        return self.controller.reference_ee(t_s)

    def reference_joints(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The controller's reference joint positions [rad] and velocities [rad/s] at t_s."""
        return self.controller.reference_joints(t_s)

    def __call__(self, obs: Any) -> np.ndarray:
        q, dq, t_s = self.split(obs)
        action = self.actuation.action(self.controller.command(t_s, q, dq), q, dq)
        if self.controller.robust:
            self.controller.applied(self.actuation.torque(action, q, dq))
        return action


def make_policy(
    name: str,
    env: Any,
    robust: bool = False,
    loop_delay_s: float = 0.0,
    avoid_obstacles: bool = True,
    **gains: Any,
) -> ScriptedPolicy:
    """A scripted policy by name ("joint_pd_ik", "resolved_rate", "impedance") for `env` (wrapped or not):
    the controller of `baselines.make_controller` on the env's arm at its control period and goal type
    (positions or poses), bound to its layout and actuation; on a vector env, one controller per arm
    driven as one (`BatchedController`).

    Args:
        robust: add the momentum-observer compensation of unmodelled torques and the filter of q.
        loop_delay_s: expected loop delay [s] the gains are designed for (with the env's control period).
        avoid_obstacles: on an env with a scene, the law keeps clear of each reset's obstacles
            (`baselines.control.avoidance`); False: the law as written among them.
        gains: fields of the law's gains class overriding the ones chosen for the timing
            (e.g. `kp=[...]`, `stiffness=[...]`); the result must still be stable there.
    """
    base = unwrapped(env)
    options = {"robust": robust, "loop_delay_s": loop_delay_s, "goal_type": base.task.goal_type, **gains}
    n_arms = getattr(base, "num_envs", None)
    if n_arms is None:
        controller = build_controller(name, robot=base.spec_robot, control_dt_s=base.dt, **options)
    else:
        controller = BatchedController(name, n_arms=n_arms, robot=base.spec_robot, control_dt_s=base.dt, **options)
    avoid_obstacles = validation.flag("avoid_obstacles", avoid_obstacles)
    return ScriptedPolicy(controller, base.obs_layout, base.actuation, avoid_obstacles)
