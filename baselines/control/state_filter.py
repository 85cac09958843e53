"""A complementary filter of the observed joint positions: the robust laws' q without most of its noise.

The filter predicts q by integrating the observed velocity (trapezoidal rule) and corrects the
prediction toward the observed q with gain a = bandwidth * dt per period:

    q_pred[k] = q_hat[k-1] + dt (dq[k-1] + dq[k]) / 2,    q_hat[k] = q_pred[k] + a (q[k] - q_pred[k]).

When q and dq are consistent (no noise) the prediction is exact to O(dt^3) per period, so the filter adds
no lag to the true motion, unlike a low-pass on q; white noise of std s on q comes out with std
s sqrt(a / (2 - a)) (0.1 s at 20/s and 1 kHz), and the noise on dq enters only integrated. It sees only
what the env observes.
"""

from __future__ import annotations

import numpy as np


class JointPositionFilter:
    """Complementary filter of q [rad] from observed q and dq of one arm.

    Args:
        control_dt_s: period between updates [s].
        bandwidth_per_s: how fast the estimate is pulled toward the observed q [1/s], > 0; the gain
            bandwidth * dt is capped at 1 (no filtering) at a period longer than 1 / bandwidth.
    """

    def __init__(self, control_dt_s: float, bandwidth_per_s: float) -> None:
        if not (bandwidth_per_s > 0.0 and control_dt_s > 0.0):
            raise ValueError(
                f"bandwidth_per_s and control_dt_s must be > 0, got {bandwidth_per_s!r} and {control_dt_s!r}"
            )
        self.control_dt_s = control_dt_s
        self.gain = min(bandwidth_per_s * control_dt_s, 1.0)
        self._q_hat: np.ndarray | None = None
        self._dq_prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the episode: the next update starts from the q it observes."""
        self._q_hat = None
        self._dq_prev = None

    def update(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The estimate of q [rad] after observing (q [rad], dq [rad/s])."""
        q = np.asarray(q, dtype=np.float64)
        dq = np.asarray(dq, dtype=np.float64)
        if self._q_hat is None:
            self._q_hat = q.copy()
        else:
            q_pred = self._q_hat + 0.5 * self.control_dt_s * (self._dq_prev + dq)
            self._q_hat = q_pred + self.gain * (q - q_pred)
        self._dq_prev = dq.copy()
        return self._q_hat.copy()
