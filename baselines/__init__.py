"""Analytic baselines for the reach envs: env-free controllers (`baselines.control`), the same laws as
policies of an env (`baselines.policies`), their evaluation (`baselines.evaluation`) and learned agents
(`baselines.learning`, the `rl` extra)."""

from baselines.control.registry import CONTROLLERS, make_controller
from baselines.policies.scripted import POLICIES, make_policy

__all__ = ["CONTROLLERS", "POLICIES", "make_controller", "make_policy"]
