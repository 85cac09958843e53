"""Trained Stable-Baselines3 agents as policies for the evaluator, on any IiwaReach configuration.

An agent trained on IiwaReachRL-v0 (100 Hz, background gravity compensation and joint damping,
actions scaled to fractions of the torque limits) is scored on IiwaReach-v0 (1 kHz, no background
torques, full-scale actions) by `AgentPolicy.bind(env)`: it queries the agent every `hold` env
steps and holds its action in between (what the training env's zero-order hold did), turns it into
the torque the training env's `Actuation` would have applied at the current state, and asks the
scoring env's `Actuation` for the action that applies it. The dynamics the agent sees are then the
ones it was trained on, step for step. Error features the agent was trained with
(`obs_error_scale_m`) are appended through the scoring env's `ObsLayout` when that env does not
make them, and so is a feature of `baselines.policies.features` the agent's config names (`obs_feature`).

stable-baselines3 (and torch) are imported only when an agent is loaded.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from baselines.learning.actor import ActorLayers, ObsNormaliser
from baselines.learning.run_folder import BEST_MODEL_NAME, CHECKPOINT_PREFIX, RunFolder, resolve_run, stats_path_for
from baselines.policies.env_protocol import unwrapped
from baselines.policies.features import make_feature
from baselines.policies.rows import PolicyRows
from iiwa_env.actuation import Actuation
from iiwa_env.observation import ObsLayout
from iiwa_env.world import PHYSICS_HZ

INTERFACE_KEYS = ("control_freq", "actuation", "obs_layout")
"""What a run's config.json records of the env an agent was trained on, which `bind` rebuilds on the scoring env."""


def algorithm_classes() -> dict[str, type]:
    """SB3 algorithms by name: sac, td3, ppo, and tqc when sb3-contrib is installed."""
    from stable_baselines3 import PPO, SAC, TD3

    algos: dict[str, type] = {"sac": SAC, "td3": TD3, "ppo": PPO}
    try:
        from sb3_contrib import TQC

        algos["tqc"] = TQC
    except ImportError:
        pass
    return algos


def deterministic_action(model: Any, obs_norm: Any) -> np.ndarray:
    """`model.predict(obs_norm, deterministic=True)[0]` for one normalised observation: `deterministic_actions` of
    it as one row where the actor's layers give the action, else `predict` itself (a goal dict, say)."""
    if not _acts_by_its_layers(model):
        return model.predict(obs_norm, deterministic=True)[0]
    rows = deterministic_actions(model, np.asarray(obs_norm).reshape(1, -1))
    return rows.reshape(model.policy.action_space.shape)


def deterministic_actions(model: Any, obs_norm_rows: np.ndarray) -> np.ndarray:
    """`model.predict(obs_norm_rows, deterministic=True)[0]` for normalised flat observations, one per row. For an
    actor-critic policy with a Gaussian head and no squashing (PPO, A2C: the action is the actor's mean, clipped
    to the action space), the actor's layers alone: the same float32 operations without predict's per-call mode
    switch and distribution objects, which cost most of a step at 1 kHz (`scripts/benchmark.py --agent-only`). Any
    other policy goes through `predict`."""
    import torch

    if not _acts_by_its_layers(model):
        return model.predict(obs_norm_rows, deterministic=True)[0]
    policy = model.policy
    with torch.no_grad():
        obs = torch.as_tensor(np.asarray(obs_norm_rows)).float()
        latent = policy.mlp_extractor.forward_actor(policy.extract_features(obs, policy.pi_features_extractor))
        mean = policy.action_net(latent).numpy()
    return np.clip(mean, policy.action_space.low, policy.action_space.high)


def _acts_by_its_layers(model: Any) -> bool:
    """Whether the deterministic action is the actor's mean, clipped: a Gaussian head without squashing."""
    from stable_baselines3.common.distributions import DiagGaussianDistribution

    policy = model.policy
    gaussian = isinstance(getattr(policy, "action_dist", None), DiagGaussianDistribution)
    return gaussian and not policy.squash_output and hasattr(policy, "mlp_extractor")


def training_interface(env: Any) -> dict[str, Any]:
    """What scoring an agent needs of its training env, JSON-ready: control rate, actuation, layout
    (scripts/train.py writes it into config.json)."""
    base = unwrapped(env)
    return {
        "control_freq": PHYSICS_HZ // base.substeps,
        "actuation": base.actuation.to_dict(),
        "obs_layout": base.obs_layout.to_dict(),
    }


class AgentPolicy:
    """A trained agent, its observation normaliser and the interface of its training env.

    Args:
        model: an SB3 model (anything with `predict(obs, deterministic=True)`).
        interface: `training_interface` of its training env (control_freq, actuation, obs_layout).
        vec_normalize: the training VecNormalize (its `normalize_obs` is applied), or None.
        name: name in the evaluator's tables.
        source: (path, algo) it was loaded from by `load_agent`; a pickled agent is that path, loaded
            again where it is unpickled (a Ray worker), since a loaded VecNormalize cannot be pickled.
    """

    def __init__(
        self,
        model: Any,
        interface: dict[str, Any],
        vec_normalize: Any = None,
        name: str = "agent",
        source: tuple[str, str | None] | None = None,
    ) -> None:
        self.model = model
        self.source = source
        self.interface = dict(interface)
        self.obs_layout = ObsLayout.from_dict(interface["obs_layout"])
        self.vec_normalize = vec_normalize
        self.name = name

    @functools.cached_property
    def actor(self) -> ActorLayers | None:
        """The actor's layers in numpy (`baselines.learning.actor`), or None where the policy acts through SB3."""
        return ActorLayers.of(self.model) if hasattr(self.model, "policy") else None

    @functools.cached_property
    def normalise(self) -> Any:
        """The training normaliser as a function of the observation: `ObsNormaliser` where it reproduces
        `vec_normalize.normalize_obs`, that call otherwise, the identity without a normaliser."""
        if self.vec_normalize is None:
            return lambda obs: obs
        return ObsNormaliser.of(self.vec_normalize) or self.vec_normalize.normalize_obs

    @property
    def obs_mode(self) -> str:
        """The observation mode the agent was trained on."""
        return self.obs_layout.mode

    def bind(self, env: Any) -> BoundAgent | PolicyRows:
        """A policy for `env` (an IiwaReachEnv, wrapped or not); on a vector env, one `BoundAgent` per arm
        on its row (`PolicyRows`: each keeps its own hold and feature state)."""
        n_arms = getattr(unwrapped(env), "num_envs", None)
        if n_arms is None:
            return BoundAgent(self, env)
        return PolicyRows([BoundAgent(self, env) for _ in range(n_arms)], name=self.name)

    def __reduce__(self) -> tuple:
        if self.source is None:
            raise TypeError(
                f"{self.name}: only an agent from load_agent can be pickled (it is reloaded from its files)"
            )
        return (load_agent, self.source)


class BoundAgent:
    """`AgentPolicy` adapted to one scoring env; see the module docstring.

    Raises ValueError when the scoring env's control period does not divide the training env's, when
    the observation modes or joint counts differ, or when the run was made on an arm with other
    torque limits.
    """

    def __init__(self, agent: AgentPolicy, env: Any) -> None:
        base = unwrapped(env)
        trained_hz = int(agent.interface["control_freq"])
        score_hz = PHYSICS_HZ // base.substeps
        if score_hz % trained_hz:
            raise ValueError(f"{agent.name}: trained at {trained_hz} Hz, cannot be held on a {score_hz} Hz env")
        trained_layout, layout = agent.obs_layout, base.obs_layout
        if layout.mode != trained_layout.mode or layout.n_joints != trained_layout.n_joints:
            raise ValueError(
                f"{agent.name}: trained with obs_mode={trained_layout.mode!r} on {trained_layout.n_joints} joints, "
                f"env has {layout.mode!r} on {layout.n_joints}"
            )
        if layout.goal_type != trained_layout.goal_type:
            raise ValueError(
                f"{agent.name}: trained on goal_type={trained_layout.goal_type!r} goals, env has {layout.goal_type!r}"
            )
        scale_m = trained_layout.error_scale_m
        if layout.error_scale_m is not None and layout.error_scale_m != scale_m:
            raise ValueError(f"{agent.name}: trained with obs_error_scale_m={scale_m}, env has {layout.error_scale_m}")
        self._feature_scale_m = scale_m if layout.error_scale_m is None else None  # features to add, if any
        self._feature = make_feature(agent.interface.get("obs_feature"), env)
        if self._feature is not None and self._feature.stateful and score_hz != trained_hz:
            raise ValueError(
                f"{agent.name}: its {self._feature.name} feature tracks every step, so it must be scored at the "
                f"{trained_hz} Hz it was trained at, env runs at {score_hz} Hz"
            )
        self.trained_actuation = Actuation.from_dict(agent.interface["actuation"], base.model)
        self.actuation = base.actuation
        self._same_actuation = self.trained_actuation == self.actuation
        self.obs_layout = layout
        self.agent = agent
        self.name = agent.name
        self.hold = score_hz // trained_hz
        self._calls = 0
        self._action = np.zeros(layout.n_joints)

    def reset(self, obs: Any, info: dict) -> None:
        """Start of an episode: the next call queries the agent (and a stateful feature starts again)."""
        self._calls = 0
        if self._feature is not None:
            self._feature.reset()

    def __call__(self, obs: Any) -> np.ndarray:
        if self._calls % self.hold == 0:
            seen = (
                obs
                if self._feature_scale_m is None
                else self.obs_layout.with_error_features(obs, self._feature_scale_m)
            )
            if self._feature is not None:  # computed from the scoring env's own observation
                seen = np.concatenate([np.asarray(seen, dtype=np.float32), self._feature.extra(obs)])
            normed = self.agent.normalise(seen)
            actor = self.agent.actor
            action = actor(normed) if actor is not None else deterministic_action(self.agent.model, normed)
            self._action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self._calls += 1
        if self._same_actuation:
            action = self._action.astype(np.float32)
        else:
            q, dq = self.obs_layout.joint_state(obs)
            action = self.actuation.action(self.trained_actuation.torque(self._action, q, dq), q, dq)
        if self._feature is not None:
            self._feature.applied(action)  # in the scoring env's actions, as the feature was made on it
        return action


def load_agent(path: str | Path, algo: str | None = None) -> AgentPolicy:
    """Load an agent written by scripts/train.py or scripts/clone.py: `path` is its folder, its model .zip,
    one of its checkpoints (checkpoints/rl_model_<n>_steps.zip), or the name of a shipped agent
    (`load_agent("iiwa14-reach-random")`, from the installed package; `run_folder.shipped_agents()` lists them).

    The algorithm comes from `algo` or the run's config.json; the matching VecNormalize statistics
    are loaded when present. Raises FileNotFoundError or ValueError with a clear message.
    """
    path = resolve_run(path)
    folder = path if path.is_dir() else path.parent
    model_path = RunFolder(folder).model_path if path.is_dir() else path
    if not model_path.is_file():
        raise FileNotFoundError(f"no model file at {model_path}")
    # A checkpoint (checkpoints/rl_model_<n>_steps.zip) takes the run's config.json from the folder above.
    config = RunFolder.of_model(model_path).read_config()
    algo = algo or config.get("algo")
    algos = algorithm_classes()
    if algo not in algos:
        raise ValueError(f"unknown or missing algorithm {algo!r} for {model_path}; give one of {', '.join(algos)}")
    env = None
    if config.get("her"):
        # SB3 needs an env to rebuild a HerReplayBuffer at load time (it takes compute_reward from it).
        import gymnasium as gym
        from stable_baselines3.common.vec_env import DummyVecEnv

        env = DummyVecEnv([lambda: gym.make(config["env_id"], **config.get("env_kwargs", {}))])
    model = algos[algo].load(str(model_path), env=env, device="cpu")
    vec_normalize = None
    stats_path = stats_path_for(model_path)
    if config.get("normalize") and not stats_path.is_file():
        raise ValueError(
            f"{model_path} was trained with VecNormalize but there are no statistics at {stats_path}; "
            "use model.zip or a checkpoint (rl_model_<n>_steps.zip), which have theirs"
        )
    if stats_path.is_file():
        import pickle

        with stats_path.open("rb") as handle:
            vec_normalize = pickle.load(handle)  # our own training output, not untrusted input
        vec_normalize.training = False
        vec_normalize.norm_reward = False
    missing = [key for key in INTERFACE_KEYS if key not in config]
    if missing:
        raise ValueError(
            f"{model_path}'s run has no {', '.join(missing)} in its config.json: it was not written by "
            "scripts/train.py or scripts/clone.py, which record the interface the agent was trained on"
        )
    interface = {key: config[key] for key in INTERFACE_KEYS}
    if config.get("obs_feature") is not None:
        interface["obs_feature"] = config["obs_feature"]
    if model_path.name.startswith(CHECKPOINT_PREFIX):  # checkpoints/rl_model_<n>_steps.zip
        name = f"{algo}:{folder.parent.name}@{model_path.stem.split('_')[2]}"
    elif model_path.name == BEST_MODEL_NAME:  # best/best_model.zip, SB3's EvalCallback naming
        name = f"{algo}:{folder.parent.name}@best"
    else:
        name = f"{algo}:{folder.name}"
    return AgentPolicy(model, interface, vec_normalize, name=name, source=(str(path), algo))
