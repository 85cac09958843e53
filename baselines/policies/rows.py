"""N single-arm policies on the rows of a vector env: row i's observation goes to policy i.

For the policies that are not written over rows (an agent with a feature of its own state, any callable
of one observation): each keeps its own state per arm, and the rows are stacked into one action batch.
The scripted laws drive N arms natively (`make_policy` on a vector env)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class PolicyRows:
    """`policies[i]` acts on row i of every observation batch; `reset` hands each its row of the reset."""

    def __init__(self, policies: Sequence[Any], name: str | None = None) -> None:
        if not policies:
            raise ValueError("policies must hold one policy per arm, got none")
        self.policies = list(policies)
        self.name = name or getattr(self.policies[0], "name", type(self.policies[0]).__name__)

    def reset(self, obs: Any, info: dict) -> None:
        """Each policy's reset with its row of the observations and of the reset info."""
        for arm, policy in enumerate(self.policies):
            if hasattr(policy, "reset"):
                policy.reset(_row(obs, arm), _info_row(info, arm))

    def __call__(self, obs: Any) -> np.ndarray:
        return np.stack([policy(_row(obs, arm)) for arm, policy in enumerate(self.policies)])


def _row(batch: Any, arm: int) -> Any:
    """Row `arm` of an observation batch (an array, or a dict of arrays for goal-dict observations)."""
    if isinstance(batch, dict):
        return {key: value[arm] for key, value in batch.items()}
    return batch[arm]


def _info_row(info: dict, arm: int) -> dict:
    """Arm `arm`'s values of a vector env's info (its `_key` masks left out)."""
    return {
        key: _info_row(value, arm) if isinstance(value, dict) else value[arm]
        for key, value in info.items()
        if not key.startswith("_")
    }
