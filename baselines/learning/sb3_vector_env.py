"""SB3VectorEnv: Stable-Baselines3's `VecEnv` interface on `IiwaReachVectorEnv` (needs the `rl` extra).

SB3 resets an env in the step that ends its episode and hands the last observation over in
`info["terminal_observation"]`: the vector env's SAME_STEP autoreset does exactly that, so this
adapter only converts the batch of infos into SB3's list of dicts. For the same seeds it gives
the observations, rewards and dones `DummyVecEnv` gives over single envs (tests/test_vector_env.py).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn

import iiwa_env  # noqa: F401  (registers the env ids)
from iiwa_env.vector_env import IiwaReachVectorEnv


class SB3VectorEnv(VecEnv):
    """An `IiwaReachVectorEnv` (made with autoreset_mode SAME_STEP) as an SB3 `VecEnv`.

    Per-step infos hold what SB3's algorithms and callbacks read: on the step an arm's episode
    ends, `terminal_observation`, `TimeLimit.truncated` and `is_success`; with goal-dict observations,
    every step, the reward terms that `compute_reward` needs for hindsight relabelling. Nothing else:
    the vector env's own infos, as (N, ...) arrays, hold every key of the single env's info.
    """

    def __init__(self, venv: IiwaReachVectorEnv) -> None:
        if not isinstance(venv, IiwaReachVectorEnv):
            raise ValueError(f"venv must be an IiwaReachVectorEnv, got {type(venv).__name__}")
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"venv must use autoreset_mode=SAME_STEP (SB3 resets in the ending step), got {venv.autoreset_mode}"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        # Goal-dict envs: the goal-independent reward terms that compute_reward reads from infos.
        reward = venv.task.reward
        relabel = ["reward_effort", "reward_speed"] + (["reward_limit"] if reward.limit_weight else [])
        goal_env = venv.obs_layout.mode == "goal_dict" and reward.reward_type == "dense"
        self._relabel_keys = relabel if goal_env else []

    @classmethod
    def make(cls, env_id: str, n_envs: int, **env_kwargs: Any) -> SB3VectorEnv:
        """`gym.make_vec(env_id, n_envs, vectorization_mode="vector_entry_point")` with SAME_STEP autoreset."""
        venv = gym.make_vec(
            env_id,
            num_envs=n_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP,
            **env_kwargs,
        )
        return cls(venv)

    def reset(self) -> VecEnvObs:
        """Reset every arm with the seeds given by `seed()` (used once, as SB3's own VecEnvs do)."""
        options = [o for o in self._options if o]
        if options:
            raise ValueError("SB3VectorEnv takes no reset options (set_options): the arms share one reset call")
        obs, _ = self.venv.reset(seed=list(self._seeds))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if self._relabel_keys:
            # Hindsight relabelling recomputes rewards from these (compute_reward): the ending step's
            # values for the arms reset in this step, as DummyVecEnv's infos hold them.
            source = info.get("final_info", {})
            for key in self._relabel_keys:
                values = info[key].copy()
                if source:
                    ended = info["_final_info"]
                    values[ended] = source[key][ended]
                for arm, value in enumerate(values.tolist()):
                    infos[arm][key] = value
        if dones.any():
            final_obs = info["final_obs"]
            for arm in np.flatnonzero(dones).tolist():
                last = {k: v[arm] for k, v in final_obs.items()} if isinstance(final_obs, dict) else final_obs[arm]
                infos[arm].update(
                    {
                        "terminal_observation": last,
                        "TimeLimit.truncated": bool(truncated[arm] and not terminated[arm]),
                        "is_success": bool(info["final_info"]["is_success"][arm]),
                    }
                )
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices: int | Iterable[int] | None) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices: int | Iterable[int] | None = None) -> list[Any]:
        """The vector env's attribute, once per index (the arms share their settings)."""
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: int | Iterable[int] | None = None) -> None:
        """Set an attribute of the vector env (every arm's: the arms share their settings)."""
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: int | Iterable[int] | None = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call the vector env's method once per index (e.g. HER's batched `compute_reward`)."""
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: int | Iterable[int] | None = None
    ) -> list[bool]:
        """No arm is wrapped (the arms are rows of one env, not gym.Env objects)."""
        return [False for _ in self._indices(indices)]
