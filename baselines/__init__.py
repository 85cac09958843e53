"""Analytic baselines for IiwaReach: IK, trajectories, controllers, scripted policies, evaluation."""

from baselines.policies.scripted import POLICIES, make_policy

__all__ = ["POLICIES", "make_policy"]
