"""The peers' step rates: panda-gym's PandaReach-v3 and Gymnasium-Robotics' FetchReach-v4, where installed."""

from __future__ import annotations

import gymnasium as gym

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines.benchmarks.loops import control_dt_s, stepper
from baselines.benchmarks.timing import median_rate


def peer_rates(calls: int, repeats: int) -> dict[str, dict[str, float]]:
    """PandaReach-v3 and FetchReach-v4 with zero actions, when their packages are installed."""
    out = {}
    peers = [("PandaReach-v3", "panda_gym", None), ("FetchReach-v4", "gymnasium_robotics", "register_envs")]
    for env_id, module_name, register in peers:
        try:
            module = __import__(module_name)
            if register:
                gym.register_envs(module)
            env = gym.make(env_id)
        except Exception as error:  # a missing or broken peer is reported, not fatal
            out[env_id] = {"error": f"{type(error).__name__}: {error}"[:200]}
            continue
        env.reset(seed=0)
        dt = control_dt_s(env)
        steps = median_rate(stepper(env), max(calls // 20, 200), repeats)
        out[env_id] = {"steps_per_s": steps, "sim_s_per_s": steps * dt, "control_dt_s": dt}
        env.close()
    return out
