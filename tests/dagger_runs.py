"""A DAgger run small enough for a test: one round of two episodes into a 32x32 actor (needs the rl extra)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def tiny_dagger(expert: str, obs_feature: str, env_kwargs: dict, out: Path) -> tuple[Any, Any]:
    """(the DaggerConfig, the fitted Learner) of one round on IiwaReachRL-v0 with `env_kwargs`, written to `out`."""
    from baselines.learning.dagger import DaggerConfig, train_dagger

    config = DaggerConfig(
        expert=expert,
        rounds=1,
        episodes_per_round=2,
        updates_per_round=20,
        net_arch=(32, 32),
        eval_episodes=0,
        obs_feature=obs_feature,
    )
    return config, train_dagger("IiwaReachRL-v0", env_kwargs, config, out, log=lambda line: None)
