"""A generalised-momentum disturbance observer: the torques the model does not know, without ddq.

With p = M(q) dq the arm's generalised momentum, the dynamics M ddq + C dq + g = tau + tau_d give
p_dot = tau + tau_d + C^T dq - g (using M_dot = C + C^T). The observer integrates the model's part
and compares with the measured momentum:

    r[k] = K_O (p[k] - p[0] - sum_j dt (tau[j] + C^T dq[j] - g(q[j]) + r[j])),

so that r follows tau_d through a first-order filter of bandwidth K_O (De Luca and Mattone, 2005).
It sees only what the env observes (q, dq, noise included) and the torques the policy commanded,
delayed by the loop delay the policy was designed for.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from iiwa_env.robots import RobotModel


class MomentumObserver:
    """Estimate of the unmodelled joint torques tau_d [N m] of one arm.

    Args:
        model: the arm's Pinocchio model (the nominal one: what the policy believes).
        control_dt_s: period between updates [s].
        bandwidth_per_s: K_O [1/s], the observer's first-order bandwidth.
        delay_steps: whole control periods between a command and its action on the arm.
    """

    def __init__(self, model: RobotModel, control_dt_s: float, bandwidth_per_s: float, delay_steps: int = 0) -> None:
        self.model = model
        self.control_dt_s = control_dt_s
        self.bandwidth_per_s = bandwidth_per_s
        self.delay_steps = delay_steps
        n = model.n_joints
        self._zero = np.zeros(n)
        self._integral = self._zero.copy()
        self._p0 = self._zero.copy()
        self._model_rate = self._zero.copy()
        self._beta = self._zero.copy()
        self.estimate_nm = self._zero.copy()
        self.momentum = self._zero.copy()
        self._commands: deque[np.ndarray] = deque()
        self._started = False

    def reset(self, tau_before_nm: np.ndarray | None = None) -> None:
        """Forget the episode; `tau_before_nm` is what acts while the first commands are in flight
        (zero torque in an env whose delay line starts with zero actions)."""
        self._started = False
        self.estimate_nm = self._zero.copy()
        before = self._zero if tau_before_nm is None else np.asarray(tau_before_nm, dtype=np.float64)
        self._commands = deque([before.copy() for _ in range(self.delay_steps)])

    def update(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The estimate at the state (q, dq) just observed (the previous period's torque is known)."""
        p = self.model.mass_matrix(q) @ dq
        self.momentum = p
        if not self._started:
            self._p0 = p
            self._integral = self._zero.copy()
            self._started = True
        else:
            self._integral += self.control_dt_s * (self._model_rate + self.estimate_nm)
            self.estimate_nm = self.bandwidth_per_s * (p - self._p0 - self._integral)
        self._beta = self.model.coriolis_matrix(q, dq).T @ dq - self.model.gravity(q)
        return self.estimate_nm

    @property
    def beta(self) -> np.ndarray:
        """C(q, dq)^T dq - g(q) [N m] at the last update's state, with the model as it was then."""
        return self._beta

    def commanded(self, tau_nm: np.ndarray) -> None:
        """Record the torque commanded at the last update's state; it acts `delay_steps` later."""
        self._commands.append(np.asarray(tau_nm, dtype=np.float64).copy())
        acting = self._commands.popleft()
        self._model_rate = acting + self._beta


class PayloadEstimator:
    """An unknown end-effector payload [kg], estimated from the observer's residual and written into
    the policy's own model (its g(q), M(q), C(q, dq) and the observer then include it).

    Every term of p_dot = tau + C^T dq - g is linear in a point mass at the end-effector link's centre
    of mass, so the observer's residual with the model at m_hat is r = -(m - m_hat) w, where w is the
    same observer filter run on the model's derivative with respect to the payload (d p / d m and
    d (C^T dq - g) / d m, without torque): the inertia of the payload shows in w while the arm moves,
    its weight wherever gravity acts through the joints, so the estimate converges even from the
    straight-up start where the weight alone is invisible. The estimate follows the normalised
    gradient m_dot = -rate (w . r) / (|w|^2 + floor^2) and stays >= 0 (a negative payload would make
    M(q) indefinite, and the law diverges).

    Args:
        model: the policy's own `RobotModel` (its payload is changed).
        control_dt_s: period between updates [s]; observer_bandwidth_per_s: the observer's K_O [1/s];
        rate_per_s: the estimate's bandwidth [1/s]; floor_nm_per_kg: |w| below which it waits [N m/kg].
    """

    def __init__(
        self,
        model: RobotModel,
        control_dt_s: float,
        observer_bandwidth_per_s: float,
        rate_per_s: float,
        floor_nm_per_kg: float = 1.0,
    ) -> None:
        self.model = model
        self.control_dt_s = control_dt_s
        self.observer_bandwidth_per_s = observer_bandwidth_per_s
        self.rate_per_s = rate_per_s
        self.floor_sq = floor_nm_per_kg * floor_nm_per_kg
        self._gravity_world_mps2 = np.array(model.model.gravity.linear)
        self._zero = np.zeros(model.n_joints)
        self._regressor = self._zero.copy()
        self._integral = self._zero.copy()
        self._p0 = self._zero.copy()
        self._beta = self._zero.copy()
        self._started = False

    def reset(self) -> None:
        """Start the episode from the nominal model (no payload)."""
        self.model.set_payload_kg(0.0)
        self._regressor = self._zero.copy()
        self._started = False

    def _derivatives(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d p / d m, d (C^T dq - g) / d m) at (q, dq) for a point mass at the payload's point, in closed form
        from its Jacobian J_c and dJ_c/dt: p = m J_c^T J_c dq; C^T dq = m dJ_c^T J_c dq (Pinocchio's C has
        M_dot = C + C^T, and a point mass's C dq is m J_c^T dJ_c dq); g = -m J_c^T g_world. Exact, the model
        being linear in m, and the same as the difference of the full terms at one more kilogram."""
        jac, djac = self.model.payload_jacobians(q, dq)
        v_world_payload = jac @ dq
        return jac.T @ v_world_payload, djac.T @ v_world_payload + jac.T @ self._gravity_world_mps2

    def update(self, q: np.ndarray, dq: np.ndarray, observer: MomentumObserver) -> float:
        """The payload estimate [kg] after one period, from the observer just updated at (q, dq)."""
        residual_nm = observer.estimate_nm
        dp, dbeta = self._derivatives(q, dq)
        if not self._started:
            self._p0, self._integral, self._started = dp, self._zero.copy(), True
        else:
            self._integral += self.control_dt_s * (self._beta + self._regressor)
            self._regressor = self.observer_bandwidth_per_s * (dp - self._p0 - self._integral)
        self._beta = dbeta
        w = self._regressor
        step = -float(w @ residual_nm) / (float(w @ w) + self.floor_sq)
        payload_kg = max(self.model.payload_kg + self.rate_per_s * self.control_dt_s * step, 0.0)
        self.model.set_payload_kg(payload_kg)
        return payload_kg
