"""The evaluator's episode loop over rows: N arms at once on the vector env, or one env as one arm.

`play_rows(steps, act, obs)` plays every arm to the end of its episode and records each arm's own steps
(`VectorSteps`: the vector env's arms; `SingleSteps`: one env, which `run_episode` plays).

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
from typing import Any, NamedTuple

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
    records = play_rows(VectorSteps(vec_env), act, obs)
    for record in records:
        record.plan_time_s = plan_time_s
    arms = getattr(getattr(act, "controller", None), "arms", None) or getattr(act, "policies", None)
    return [
        score_episode(base, record, label=label, seed=seeds[arm], references=None if arms is None else arms[arm])
        for arm, record in enumerate(records)
    ]


ROW_KEYS = (
    "time_s",
    "ee_pos",
    "tau",
    "torque_clipped",
    "joints_at_position_limit",
    "rotation_error",
    "min_clearance_m",
)
"""The step info's per-arm entries an episode's record keeps where the info has them, beside q and dq
(`rotation_error`: pose goals; `min_clearance_m`: a scene's, on a single env)."""


class Step(NamedTuple):
    """One step of every arm, as `play_rows` reads it: the observation for the next action (rows, or one arm's
    own), which arms' episodes ended and which of those terminated (one bool per arm), the kept series' values
    at this step (in the order of the steps' `keys`), and an ending arm's `INFO_KEYS` by arm."""

    obs: Any
    ended: list[bool]
    terminated: list[bool]
    values: tuple
    arm_info: Callable[[int], dict]


class VectorSteps:
    """The vector env's arms for `play_rows`: its info's per-arm entries are rows (N, ...) already."""

    def __init__(self, vec_env: Any) -> None:
        self.vec_env, self.base = vec_env, vec_env.unwrapped
        self.n_arms = self.base.num_envs
        self.keys: tuple[str, ...] = ()  # the series kept, known from the first step's info

    def step(self, action: Any) -> Step:
        obs, _, terminated, truncated, info = self.vec_env.step(action)
        if not self.keys:
            self.keys = ("q", "dq", *(key for key in ROW_KEYS if key in info))
        values = (self.base.qpos, self.base.qvel, *(info[key] for key in self.keys[2:]))
        ended, terminated = (terminated | truncated).tolist(), terminated.tolist()
        return Step(obs, ended, terminated, values, lambda arm: {k: info[k][arm] for k in INFO_KEYS if k in info})

    @staticmethod
    def arm_series(stacked: np.ndarray, arm: int, n_steps: int) -> np.ndarray:
        """Arm `arm`'s first n_steps values of a series stacked over steps (steps, N, ...)."""
        return stacked[:n_steps, arm]


class SingleSteps:
    """One env (wrapped or not) as one arm for `play_rows`; its policy acts on its own observation. In a scene,
    also whether the engine reported a contact (`touching`)."""

    n_arms = 1

    def __init__(self, env: Any) -> None:
        self.env, self.base = env, env.unwrapped
        self.keys: tuple[str, ...] = ()
        self._info_keys: tuple[str, ...] = ()
        self._scene = False

    def step(self, action: Any) -> Step:
        obs, _, terminated, truncated, info = self.env.step(action)
        if not self.keys:
            self._info_keys, self._scene = tuple(key for key in ROW_KEYS if key in info), "contact" in info
            self.keys = ("q", "dq", *self._info_keys, *(("touching",) if self._scene else ()))
        values = (self.base.qpos, self.base.qvel, *(info[key] for key in self._info_keys))
        if self._scene:
            values = (*values, info["contact"] is not None)
        ended = [terminated or truncated]
        return Step(obs, ended, [bool(terminated)], values, lambda arm: {k: info[k] for k in INFO_KEYS if k in info})

    @staticmethod
    def arm_series(stacked: np.ndarray, arm: int, n_steps: int) -> np.ndarray:
        """The first n_steps values of a series stacked over steps (steps, ...)."""
        return stacked[:n_steps]


def play_rows(steps: VectorSteps | SingleSteps, act: Any, obs: Any) -> list[EpisodeRecord]:
    """Step every arm to the end of its episode; each arm's record holds its own steps only. Each step's values
    are kept once for all arms: every arm starts at the batch's reset, so arm i's steps are the first n_i. The
    records' compute and wall times are each arm's share of the batch's."""
    n_arms = steps.n_arms
    kept: list[list] = []  # one list per series: no container per step for the garbage collector to scan
    compute_s: list[float] = []
    records = [EpisodeRecord() for _ in range(n_arms)]
    n_steps = [0] * n_arms
    running = list(range(n_arms))
    wall_start = time.perf_counter()
    while running:
        t0 = time.perf_counter()
        action = act(obs)
        compute_s.append((time.perf_counter() - t0) / n_arms)
        obs, ended, terminated, values, arm_info = steps.step(action)
        kept = kept or [[] for _ in values]
        for series, value in zip(kept, values, strict=True):
            series.append(value)
        for arm in [arm for arm in running if ended[arm]]:
            running.remove(arm)
            n_steps[arm] = len(compute_s)
            records[arm].info, records[arm].terminated = arm_info(arm), terminated[arm]
            records[arm].wall_time_s = (time.perf_counter() - wall_start) / n_arms
    stacked = {key: np.array(series) for key, series in zip(steps.keys, kept, strict=True)}
    for arm, n in enumerate(n_steps):
        series = {key: steps.arm_series(values, arm, n) for key, values in stacked.items()}
        _fill_record(records[arm], series, compute_s[:n])
    return records


def _fill_record(record: EpisodeRecord, rows: dict[str, np.ndarray], compute_s: list[float]) -> None:
    """One arm's series from its rows of the kept steps."""
    record.compute_s = compute_s
    record.times = rows["time_s"].tolist()
    record.q, record.dq, record.p_world_ee, record.tau = rows["q"], rows["dq"], rows["ee_pos"], rows["tau"]
    record.clipped, record.at_limit = rows["torque_clipped"], rows["joints_at_position_limit"]
    if "rotation_error" in rows:
        record.rotation_error_rad = rows["rotation_error"].tolist()
    if "touching" in rows:
        record.clearance_m, record.contact = rows["min_clearance_m"].tolist(), rows["touching"].tolist()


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
