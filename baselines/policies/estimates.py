"""What a policy learns about the arm along an episode: the robust laws' estimate of the torques its model lacks.

`CompensationEstimate` runs the robust variants' `Compensation` (a momentum observer of the unmodelled joint
torques and the payload estimate it writes into a model of its own, `baselines.control.observer`) on an
env's observations and the actions given to it, and holds

    tau_comp(q) = g_hat(q) - r  [N m],

the gravity torques of the model with the estimated payload minus the observer's residual (friction and
whatever else the model gets wrong): the torque that, added to a law written for the nominal arm without
gravity, holds the arm up under an unknown payload. It is state that no single observation holds.

Call order per control step: `update(obs)` with the observation, then `applied(action)` with the action
given to the env for it; `reset()` at each episode's start.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control.controllers import Compensation
from baselines.control.loop_design import LoopTiming
from baselines.policies.env_protocol import unwrapped
from iiwa_env.robots import RobotModel


class CompensationEstimate:
    """`tau_comp` of the module docstring along the episodes of one env.

    Args:
        env: the env (wrapped or not) whose observations and actions it reads; its actuation must add no
            background torques (g(q), damping), which a delay line would not delay and the observer would
            then misplace in time.
        loop_delay_s: the delay from observation to applied torque the observer designs for [s] (the
            largest the env may have: its torque is compared with the motion that many periods later).

    Raises `ValueError` naming `env` when its actuation adds background torques.
    """

    def __init__(self, env: Any, loop_delay_s: float) -> None:
        base = unwrapped(env)
        if base.actuation.has_background_torques:
            raise ValueError(
                "env must have no background torques (gravity_compensation=False, background_damping=0) "
                "for a compensation estimate: the observer must see every torque that acts, when it acts"
            )
        self.obs_layout = base.obs_layout
        self.actuation = base.actuation
        self.model = RobotModel(base.spec_robot)  # its own: the payload estimate changes it
        self.compensation = Compensation(self.model, LoopTiming(base.dt, loop_delay_s))
        self.torque_nm = np.zeros(self.model.n_joints)
        self._q = self._dq = self.torque_nm

    def reset(self) -> None:
        """Forget the episode: the nominal model, the observer at rest, zero torque in the delay line."""
        self.compensation.reset(np.zeros(self.model.n_joints))
        self.torque_nm = np.zeros(self.model.n_joints)

    def update(self, obs: Any) -> np.ndarray:
        """tau_comp [N m] at the observation `obs` (once per control step, before its action)."""
        q, dq = self.obs_layout.joint_state(obs)
        self._q, self._dq = np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64)
        _, residual_nm = self.compensation.update(self._q, self._dq)
        self.torque_nm = self.model.gravity(self._q) - residual_nm
        return self.torque_nm

    def applied(self, action: Any) -> None:
        """The action given to the env at the last update's observation (its torque, clipped, is what acts)."""
        self.compensation.applied(self.actuation.torque(np.asarray(action, dtype=np.float64), self._q, self._dq))

    @property
    def payload_kg(self) -> float:
        """The payload estimate [kg]."""
        return self.model.payload_kg
