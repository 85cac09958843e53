"""Episodes of N arms at once on the vector env, scored one by one as `run_episode` scores them.

`run_episodes_rows(vec_env, policy, seeds)` resets arm i with seeds[i] (the vector env seeds each arm's own
stream, so arm i plays the single env's episode of that seed to the bit), steps every arm with one call
of the policy on the rows of observations, and scores each arm's episode with `score_episode` when it
ends. The vector env must autoreset on the next step (its default): an arm that has ended is reset by
the step after, whose rows are not recorded.

What each arm's episode costs is the batch's share: the policy's time and the wall time of a step
divided by N (the tables' compute and wall columns; every other column is the single env's).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from baselines.evaluation.scoring import EpisodeRecord, EpisodeResult, as_policy, score_episode

INFO_KEYS = ("deadline_errors", "deadline_rotation_errors", "is_success", "time_s")
"""The ending step's info an episode's score reads, per arm."""


def run_episodes_rows(
    vec_env: Any, policy: Any, seeds: Sequence[int | None], name: str | None = None
) -> list[EpisodeResult]:
    """One episode per arm of `vec_env` (`iiwa_env.vector_env.IiwaReachVectorEnv`), arm i from seeds[i],
    driven by `policy` on the rows (a batched scripted policy, `PolicyRows`, or anything callable on rows)."""
    base = vec_env.unwrapped
    n_arms = base.num_envs
    if len(seeds) != n_arms:
        raise ValueError(f"seeds must have one seed per arm ({n_arms}), got {len(seeds)}")
    if base.autoreset_mode != AutoresetMode.NEXT_STEP:
        raise ValueError(f"the vector env must autoreset on the next step, got autoreset_mode={base.autoreset_mode}")
    act = as_policy(policy)
    label = name or getattr(policy, "name", type(policy).__name__)
    obs, info = vec_env.reset(seed=list(seeds))
    plan_time_s = None
    if hasattr(act, "reset"):
        start = time.perf_counter()
        act.reset(obs, info)
        plan_time_s = (time.perf_counter() - start) / n_arms  # each arm's share of the batch's plans
    records = _play_rows(vec_env, act, obs)
    for record in records:
        record.plan_time_s = plan_time_s
    arms = getattr(getattr(act, "controller", None), "arms", None) or getattr(act, "policies", None)
    return [
        score_episode(base, record, label=label, seed=seeds[arm], references=None if arms is None else arms[arm])
        for arm, record in enumerate(records)
    ]


ROW_KEYS = ("ee_pos", "tau", "torque_clipped", "joints_at_position_limit")
"""The step info's per-arm rows an episode's record keeps (as `p_world_ee`, `tau`, `clipped`, `at_limit`)."""


def _play_rows(vec_env: Any, act: Any, obs: Any) -> list[EpisodeRecord]:
    """Step every arm to the end of its episode; each arm's record holds its own steps only. Each step's rows are
    kept once for all arms: every arm starts at the batch's reset, so arm i's steps are the first n_i."""
    base = vec_env.unwrapped
    n_arms = base.num_envs
    kept: dict[str, list] = {key: [] for key in ("q", "dq", "time_s", "rotation_error", *ROW_KEYS)}
    compute_s: list[float] = []
    records = [EpisodeRecord() for _ in range(n_arms)]
    n_steps = np.zeros(n_arms, dtype=int)
    running = np.ones(n_arms, dtype=bool)
    wall_start = time.perf_counter()
    while running.any():
        t0 = time.perf_counter()
        action = act(obs)
        compute_s.append((time.perf_counter() - t0) / n_arms)
        obs, _, terminated, truncated, info = vec_env.step(action)
        kept["q"].append(base.qpos)
        kept["dq"].append(base.qvel)
        for key in ("time_s", "rotation_error", *ROW_KEYS):
            if key in info:
                kept[key].append(info[key])
        n_steps[running] += 1
        for arm in np.flatnonzero(running & (terminated | truncated)).tolist():
            running[arm] = False
            record = records[arm]
            record.info = {key: info[key][arm] for key in INFO_KEYS if key in info}
            record.terminated = bool(terminated[arm])
            record.wall_time_s = (time.perf_counter() - wall_start) / n_arms
    rows = {key: np.array(values) for key, values in kept.items() if values}
    for arm, (record, n) in enumerate(zip(records, n_steps.tolist(), strict=True)):
        record.compute_s = compute_s[:n]
        record.times = rows["time_s"][:n, arm].tolist()
        record.q, record.dq = rows["q"][:n, arm], rows["dq"][:n, arm]
        record.p_world_ee, record.tau = rows["ee_pos"][:n, arm], rows["tau"][:n, arm]
        record.clipped, record.at_limit = rows["torque_clipped"][:n, arm], rows["joints_at_position_limit"][:n, arm]
        if "rotation_error" in rows:
            record.rotation_error_rad = rows["rotation_error"][:n, arm].tolist()
    return records


def evaluate_rows(
    make_vec_env: Callable[..., Any],
    policies: dict[str, Callable[[Any], Any]],
    jobs: list[tuple[str, int | None]],
    *,
    num_envs: int,
    progress: Callable[[Iterable], Iterable] | None = None,
    env_overrides: dict[str, dict] | None = None,
    on_result: Callable[[EpisodeResult], None] | None = None,
) -> list[EpisodeResult]:
    """The (policy, seed) `jobs` of `evaluate`, num_envs seeds of one policy at a time on a vector env
    `make_vec_env(num_envs=k, **env_overrides[name])` (k = num_envs, or fewer for a policy's last seeds);
    results in the order of `jobs`."""
    env_overrides = env_overrides or {}
    batches = []
    for name in dict.fromkeys(job[0] for job in jobs):
        seeds = [seed for job_name, seed in jobs if job_name == name]
        batches += [(name, seeds[i : i + num_envs]) for i in range(0, len(seeds), num_envs)]
    envs: dict[tuple[str, int], tuple[Any, Any]] = {}
    results: dict[tuple[str, int | None], EpisodeResult] = {}
    try:
        for name, seeds in progress(batches) if progress else batches:
            key = (name, len(seeds))
            if key not in envs:
                vec_env = make_vec_env(num_envs=len(seeds), **env_overrides.get(name, {}))
                envs[key] = (vec_env, policies[name](vec_env))
            vec_env, policy = envs[key]
            for result in run_episodes_rows(vec_env, policy, seeds, name=name):
                results[(name, result.seed)] = result
                if on_result is not None:
                    on_result(result)
    finally:
        for vec_env, _ in envs.values():
            vec_env.close()
    return [results[job] for job in jobs]
