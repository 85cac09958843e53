"""Per law on random goals: the median cost of a policy call and of the `env.step` that follows it, each step
timing both in turn (so both see the same machine state); prints them as one JSON line.

    python baselines/benchmarks/policy_step_probe.py SEEDS_JSON STEPS

It uses only the env and `make_policy`, so it measures whichever tree is first on PYTHONPATH, this one or another
commit's checkout (`baselines.benchmarks.policies.against_figures`).
"""

from __future__ import annotations

import json
import sys
import time

import gymnasium as gym
import numpy as np

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import make_policy

LAWS = ("joint_pd_ik", "resolved_rate", "impedance")


def law_costs(name: str, env: gym.Env, seeds: list[int], steps: int) -> dict[str, float]:
    """The median policy call and env step [us] of law `name` over `steps` steps of each seed's episode."""
    policy = make_policy(name, env)
    policy_s, step_s = [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        policy.reset(obs, info)
        for _ in range(steps):
            t0 = time.perf_counter()
            action = policy(obs)
            t1 = time.perf_counter()
            obs = env.step(action)[0]
            policy_s.append(t1 - t0)
            step_s.append(time.perf_counter() - t1)
    return {"policy_us": 1e6 * float(np.median(policy_s)), "env_step_us": 1e6 * float(np.median(step_s))}


def main() -> int:
    seeds, steps = json.loads(sys.argv[1]), int(sys.argv[2])
    env = gym.make("IiwaReach-v0", goal_sampling="random")
    print(json.dumps({name: law_costs(name, env, seeds, steps) for name in LAWS}))
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
