"""A trained agent's deterministic action in numpy: the actor's layers copied out of a frozen SB3 policy.

For an actor-critic policy with a Gaussian head and no squashing (PPO, A2C), the deterministic action is the
actor's mean, clipped to the action space:

    a = clip(W_L act(... act(W_1 x + b_1) ...) + b_L, low, high),

x the normalised flat observation (`ObsNormaliser`), act the policy's activation (tanh or ReLU). `ActorLayers`
holds the W_k and b_k as float32 arrays (the network's own precision) and evaluates them for one observation (n,)
or a batch (N, n) at once: numpy's matrix-vector products cost a fraction of torch's per-call dispatch at these
sizes (256-wide layers), and their time varies less (`scripts/benchmark.py agent`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

ACTIVATIONS = {"Tanh": np.tanh, "ReLU": lambda h: np.maximum(h, 0.0)}
"""The activations `ActorLayers` evaluates, by the name of their torch module."""


class ActorLayers:
    """The actor of a frozen policy as numpy layers; `ActorLayers.of(model)` returns None for a policy it
    cannot copy exactly (another head, squashing, a features extractor other than flattening, or another
    activation), which then acts through SB3."""

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray] | str], low: np.ndarray, high: np.ndarray) -> None:
        self.layers, self.low, self.high = layers, low, high

    @classmethod
    def of(cls, model: Any) -> ActorLayers | None:
        """The layers of `model.policy`, copied (later training of the model does not change them)."""
        import torch
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.torch_layers import FlattenExtractor

        policy = model.policy
        if not (
            isinstance(getattr(policy, "action_dist", None), DiagGaussianDistribution)
            and not policy.squash_output
            and hasattr(policy, "mlp_extractor")
            and isinstance(policy.pi_features_extractor, FlattenExtractor)
        ):
            return None
        layers: list[tuple[np.ndarray, np.ndarray] | str] = []
        for module in [*policy.mlp_extractor.policy_net, policy.action_net]:
            if isinstance(module, torch.nn.Linear):
                weight = module.weight.detach().cpu().numpy().astype(np.float32)
                layers.append((weight.T.copy(), module.bias.detach().cpu().numpy().astype(np.float32)))
            elif type(module).__name__ in ACTIVATIONS:
                layers.append(type(module).__name__)
            else:
                return None
        space = policy.action_space
        return cls(layers, np.asarray(space.low, dtype=np.float32), np.asarray(space.high, dtype=np.float32))

    def __call__(self, obs_norm: np.ndarray) -> np.ndarray:
        """The clipped mean action of one normalised observation (n,) or of each row of (N, n), float32."""
        h = np.asarray(obs_norm, dtype=np.float32)
        for layer in self.layers:
            h = ACTIVATIONS[layer](h) if isinstance(layer, str) else h @ layer[0] + layer[1]
        return np.clip(h, self.low, self.high)


class ObsNormaliser:
    """A frozen VecNormalize's `normalize_obs` of flat observations, x = clip((o - mean) / sqrt(var + eps), -c, c)
    as float32: SB3's operations and bits, with the square root taken once and no deep copy of each observation
    (SB3's call costs several microseconds a step at 1 kHz). `ObsNormaliser.of(vec_normalize)` returns None where
    SB3's call must stay: dict observations, or observations it does not normalise."""

    def __init__(self, mean: np.ndarray, std: np.ndarray, clip: float) -> None:
        self.mean, self.std, self.clip = mean, std, clip

    @classmethod
    def of(cls, vec_normalize: Any) -> ObsNormaliser | None:
        """The statistics of `vec_normalize` (a loaded VecNormalize, not training), copied."""
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        rms = vec_normalize.obs_rms
        if not vec_normalize.norm_obs or not isinstance(rms, RunningMeanStd):
            return None
        return cls(rms.mean.copy(), np.sqrt(rms.var + vec_normalize.epsilon), vec_normalize.clip_obs)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The normalised observation (n,) or rows (N, n), float32."""
        return np.clip((obs - self.mean) / self.std, -self.clip, self.clip).astype(np.float32)
