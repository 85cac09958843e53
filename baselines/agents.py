"""Trained Stable-Baselines3 agents as policies for the evaluator, on any IiwaReach configuration.

An agent trained on IiwaReachRL-v0 (100 Hz, background gravity compensation and joint damping,
actions scaled to fractions of the torque limits) is scored on IiwaReach-v0 (1 kHz, no background
torques, full-scale actions) by `AgentPolicy.bind(env)`: it queries the agent every `hold` env
steps and holds its torque in between (what the training env's zero-order hold did), adds g(q)
and -D dq where the training env did and the scoring env does not, and converts torques to the
scoring env's action scale. The dynamics the agent sees are then the ones it was trained on,
step for step. Error features (`obs_error_scale_m`) the agent was trained with are appended to
the scoring env's observation when that env does not make them.

stable-baselines3 (and torch) are imported only when an agent is loaded.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from iiwa_env.env import PHYSICS_HZ, saturated_error

CONFIG_NAME = "config.json"
VECNORMALIZE_NAME = "vecnormalize.pkl"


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


class AgentPolicy:
    """A trained agent, its observation normaliser and the env kwargs it was trained with.

    Args:
        model: an SB3 model (anything with `predict(obs, deterministic=True)`).
        trained_env_kwargs: the IiwaReachEnv kwargs of its training env (control_freq,
            gravity_compensation, background_damping, action_scale, obs_mode).
        vec_normalize: the training VecNormalize (its `normalize_obs` is applied), or None.
        name: name in the evaluator's tables.
    """

    def __init__(self, model: Any, trained_env_kwargs: dict, vec_normalize: Any = None, name: str = "agent") -> None:
        self.model = model
        self.trained_env_kwargs = dict(trained_env_kwargs)
        self.vec_normalize = vec_normalize
        self.name = name

    @property
    def obs_mode(self) -> str:
        """The observation mode the agent was trained on."""
        return self.trained_env_kwargs.get("obs_mode", "flat")

    def bind(self, env: Any) -> BoundAgent:
        """A policy for `env` (an IiwaReachEnv, wrapped or not)."""
        return BoundAgent(self, env)


class BoundAgent:
    """`AgentPolicy` adapted to one scoring env; see the module docstring.

    Raises ValueError when the scoring env's control period does not divide the training env's, or
    when the observation modes differ.
    """

    def __init__(self, agent: AgentPolicy, env: Any) -> None:
        base = env.unwrapped
        trained = agent.trained_env_kwargs
        trained_hz = int(trained.get("control_freq", PHYSICS_HZ))
        score_hz = PHYSICS_HZ // base.substeps
        if score_hz % trained_hz:
            raise ValueError(f"{agent.name}: trained at {trained_hz} Hz, cannot be held on a {score_hz} Hz env")
        if base.obs_mode != agent.obs_mode:
            raise ValueError(f"{agent.name}: trained with obs_mode={agent.obs_mode!r}, env has {base.obs_mode!r}")
        # Error features the agent saw in training and the scoring env does not append are added here.
        self.obs_error_scale_m = trained.get("obs_error_scale_m")
        if base.obs_error_scale_m is not None and base.obs_error_scale_m != self.obs_error_scale_m:
            raise ValueError(
                f"{agent.name}: trained with obs_error_scale_m={self.obs_error_scale_m}, "
                f"env has {base.obs_error_scale_m}"
            )
        self._adds_error_features = self.obs_error_scale_m is not None and base.obs_error_scale_m is None
        self.agent = agent
        self.name = agent.name
        self.hold = score_hz // trained_hz
        self.model = base.model
        self.n_joints = base.model.n_joints
        trained_scale = np.asarray(trained.get("action_scale", 1.0), dtype=np.float64)
        self.trained_tau_per_action_nm = trained_scale * np.asarray(base.spec_robot.torque_limits)
        self.tau_per_action_nm = base.torque_per_action_nm
        self.gravity_sign = float(trained.get("gravity_compensation", False)) - float(base.gravity_compensation)
        trained_damping = np.broadcast_to(
            np.asarray(trained.get("background_damping", 0.0), dtype=np.float64), (self.n_joints,)
        )
        self.damping_to_add_nms = trained_damping - base.background_damping
        self._adds_damping = bool(np.any(self.damping_to_add_nms != 0))
        self._calls = 0
        self._tau_agent_nm = np.zeros(self.n_joints)

    def reset(self, obs: Any, info: dict) -> None:
        """Start of an episode: the next call queries the agent."""
        self._calls = 0

    def __call__(self, obs: Any) -> np.ndarray:
        if self._calls % self.hold == 0:
            seen = obs
            if self._adds_error_features:
                n = self.n_joints
                dx, dy, dz = obs[2 * n + 6 : 2 * n + 9].tolist()  # the goal error, indices 20-22
                features = saturated_error(dx, dy, dz, self.obs_error_scale_m)
                seen = np.concatenate([obs, np.asarray(features, dtype=np.float32)])
            normed = self.agent.vec_normalize.normalize_obs(seen) if self.agent.vec_normalize is not None else seen
            action, _ = self.agent.model.predict(normed, deterministic=True)
            self._tau_agent_nm = (
                np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) * self.trained_tau_per_action_nm
            )
        self._calls += 1
        tau_nm = self._tau_agent_nm
        flat = obs["observation"] if isinstance(obs, dict) else obs
        n = self.n_joints
        if self.gravity_sign:
            tau_nm = tau_nm + self.gravity_sign * self.model.gravity(np.asarray(flat[:n], dtype=np.float64))
        if self._adds_damping:
            tau_nm = tau_nm - self.damping_to_add_nms * np.asarray(flat[n : 2 * n], dtype=np.float64)
        return np.clip(tau_nm / self.tau_per_action_nm, -1.0, 1.0).astype(np.float32)


CHECKPOINT_PREFIX = "rl_model_"  # SB3 CheckpointCallback's naming: rl_model_<n>_steps.zip
BEST_MODEL_NAME = "best_model.zip"  # what SB3's EvalCallback saves in best_model_save_path


def stats_path_for(model_path: str | Path) -> Path:
    """Where scripts/train.py keeps the VecNormalize statistics of a model file: a checkpoint's
    rl_model_vecnormalize_<n>_steps.pkl beside it, or vecnormalize.pkl in the model's folder."""
    model_path = Path(model_path)
    if model_path.name.startswith(CHECKPOINT_PREFIX):
        stats_name = model_path.name.replace(CHECKPOINT_PREFIX, CHECKPOINT_PREFIX + "vecnormalize_", 1)
        return model_path.with_name(stats_name).with_suffix(".pkl")
    return model_path.parent / VECNORMALIZE_NAME


def load_agent(path: str | Path, algo: str | None = None) -> AgentPolicy:
    """Load an agent written by scripts/train.py: `path` is its folder, its model .zip, or one of
    its checkpoints (checkpoints/rl_model_<n>_steps.zip).

    The algorithm comes from `algo` or the run's config.json; the matching VecNormalize statistics
    are loaded when present. Raises FileNotFoundError or ValueError with a clear message.
    """
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    model_path = folder / "model.zip" if path.is_dir() else path
    if not model_path.is_file():
        raise FileNotFoundError(f"no model file at {model_path}")
    # A checkpoint (checkpoints/rl_model_<n>_steps.zip) takes the run's config.json from the folder above.
    config_path = next((f / CONFIG_NAME for f in (folder, folder.parent) if (f / CONFIG_NAME).is_file()), None)
    config = json.loads(config_path.read_text()) if config_path else {}
    algo = algo or config.get("algo")
    algos = algorithm_classes()
    if algo not in algos:
        raise ValueError(f"unknown or missing algorithm {algo!r} for {model_path}; give one of {', '.join(algos)}")
    env = None
    if config.get("her"):
        # SB3 needs an env to rebuild a HerReplayBuffer at load time (it takes compute_reward from it).
        import gymnasium as gym
        from stable_baselines3.common.vec_env import DummyVecEnv

        import iiwa_env  # noqa: F401  (registers the ids)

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
    trained_env_kwargs = config.get("env_kwargs_resolved", {})
    if model_path.name.startswith(CHECKPOINT_PREFIX):  # checkpoints/rl_model_<n>_steps.zip
        name = f"{algo}:{folder.parent.name}@{model_path.stem.split('_')[2]}"
    elif model_path.name == BEST_MODEL_NAME:  # best/best_model.zip, SB3's EvalCallback naming
        name = f"{algo}:{folder.parent.name}@best"
    else:
        name = f"{algo}:{folder.name}"
    return AgentPolicy(model, trained_env_kwargs, vec_normalize, name=name)
