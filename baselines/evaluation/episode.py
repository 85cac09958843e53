"""Run any policy on IiwaReach for episodes and score it: one evaluator for scripted and learned.

A policy is anything callable as `policy(obs) -> action`; if it has `reset(obs, info)` it is
called at each reset. Stable-Baselines3 models plug in through `SB3Policy` (or any object with
`predict`, which `as_policy` wraps).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from baselines.evaluation import tables
from baselines.evaluation.scoring import (  # noqa: F401  (SB3Policy and EpisodeTrace stay importable from here)
    EpisodeRecord,
    EpisodeResult,
    EpisodeTrace,
    SB3Policy,
    as_policy,
    score_episode,
)
from baselines.evaluation.vector import SingleSteps, play_rows

CLIPPING_WARNING_FRACTION = 0.01
"""An episode that clips a torque in more than this fraction of its steps is flagged in the tables."""


def run_episode(
    env: Any, policy: Any, seed: int | None = None, record: bool = False, name: str | None = None
) -> EpisodeResult:
    """Run one episode of `policy` on `env` (a Gymnasium IiwaReach env) and score it.

    Args:
        env: the env, wrapped or not; its `unwrapped` gives the robot's model and limits.
        policy: a callable policy, a scripted policy with `reset`, or an SB3 model.
        seed: reset seed.
        record: keep the time series in `result.trace` (for plots).
        name: name in the result (default: `policy.name` or the class name).
    """
    act = as_policy(policy)
    label = name or getattr(policy, "name", type(policy).__name__)
    obs, info = env.reset(seed=seed)
    plan_time_s = None
    if hasattr(act, "reset"):
        start = time.perf_counter()
        act.reset(obs, info)
        plan_time_s = time.perf_counter() - start
    (played,) = play_rows(SingleSteps(env), act, obs)
    played.plan_time_s = plan_time_s
    return score_episode(env.unwrapped, played, label=label, seed=seed, references=act, record=record)


def evaluate(
    make_env: Callable[..., Any],
    policies: dict[str, Callable[[Any], Any]],
    seeds: Iterable[int | None],
    progress: Callable[[Iterable], Iterable] | None = None,
    env_overrides: dict[str, dict] | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    done: Mapping[tuple[str, int | None], EpisodeResult] | None = None,
    on_result: Callable[[EpisodeResult], None] | None = None,
    num_envs: int = 1,
    make_vec_env: Callable[..., Any] | None = None,
) -> list[EpisodeResult]:
    """Run every policy for every seed; `policies` maps names to `factory(env) -> policy`.

    Serially (the default): one env is made per policy, as `make_env(**env_overrides.get(name, {}))`
    (e.g. a goal-dict env for an agent trained with HER), and closed at the end. With `workers` > 1 or
    a `ray_address`: one Ray task per episode, each with its own env (`baselines.evaluation.parallel`); the
    episodes are seeded, so the scores are the serial run's. `progress` wraps the loop (e.g. tqdm).
    `done` holds results of an earlier run by (policy, seed), which are not run again; `on_result` is
    called with each new result as it finishes (to save it). Results come in (policy, seed) order.

    With `num_envs` > 1: `num_envs` seeds of a policy at a time on one vector env,
    `make_vec_env(num_envs=k, **env_overrides.get(name, {}))`, in this process (`baselines.evaluation.vector`);
    every score but the compute and wall times is the one-arm run's.
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a whole number of arms >= 1, got {num_envs!r}")
    if num_envs > 1 and (make_vec_env is None or workers > 1 or ray_address):
        raise ValueError("num_envs > 1 needs make_vec_env and runs in this process (workers=1, no ray_address)")
    env_overrides = env_overrides or {}
    done = done or {}
    seeds = list(seeds)
    jobs = [(name, seed) for name in policies for seed in seeds]
    todo = [job for job in jobs if job not in done]
    if num_envs > 1:
        from baselines.evaluation.vector import evaluate_rows

        new = evaluate_rows(
            make_vec_env,
            policies,
            todo,
            num_envs=num_envs,
            progress=progress,
            env_overrides=env_overrides,
            on_result=on_result,
        )
    elif workers > 1 or ray_address:
        from baselines.evaluation.parallel import run_jobs

        tasks = [(make_env, policies[name], env_overrides.get(name, {}), name, seed) for name, seed in todo]
        report = None if on_result is None else lambda _index, result: on_result(result)
        new = run_jobs(episode_job, tasks, workers, ray_address, progress, on_result=report)
    else:
        new = _evaluate_serially(make_env, policies, todo, progress, env_overrides, on_result)
    fresh = dict(zip(todo, new, strict=True))
    return [done[job] if job in done else fresh[job] for job in jobs]


def _evaluate_serially(
    make_env: Callable[..., Any],
    policies: dict[str, Callable[[Any], Any]],
    jobs: list[tuple[str, int | None]],
    progress: Callable[[Iterable], Iterable] | None,
    env_overrides: dict[str, dict],
    on_result: Callable[[EpisodeResult], None] | None,
) -> list[EpisodeResult]:
    """The serial loop of `evaluate`: one env and policy per name, reused across its seeds."""
    envs: dict[str, Any] = {}
    built: dict[str, Any] = {}
    results = []
    try:
        for name, seed in progress(jobs) if progress else jobs:
            if name not in envs:
                envs[name] = make_env(**env_overrides.get(name, {}))
                built[name] = policies[name](envs[name])
            results.append(run_episode(envs[name], built[name], seed=seed, name=name))
            if on_result is not None:
                on_result(results[-1])
    finally:
        for env in envs.values():
            env.close()
    return results


def episode_job(
    make_env: Callable[..., Any], factory: Callable[[Any], Any], overrides: dict, name: str, seed: int | None
) -> EpisodeResult:
    """One episode on a fresh env: the unit of work of a parallel evaluation."""
    env = make_env(**overrides)
    try:
        return run_episode(env, factory(env), seed=seed, name=name)
    finally:
        env.close()


def summarize(results: list[EpisodeResult]) -> list[dict[str, Any]]:
    """One row per policy: mean and max deadline errors [mm] (and for pose goals the deadline angles
    [mrad] and the medians of both), success rate, integral of tau^2, saturation, peak speed fraction,
    compute time, real-time factor. The worst seed has the largest deadline error (for pose goals, the
    largest of error / 1 cm and angle / 0.05 rad, the default tolerances)."""
    rows = []
    for name in dict.fromkeys(r.policy for r in results):
        mine = [r for r in results if r.policy == name]
        errors_mm = np.array([r.deadline_errors_m for r in mine]) * 1e3
        rotation = _rotation_columns(mine)
        badness = errors_mm.max(axis=1) / 10.0
        if rotation:
            badness = np.maximum(badness, np.array([r.deadline_rotation_errors_rad for r in mine]).max(axis=1) / 0.05)
        rows.append(
            {
                "policy": name,
                "episodes": len(mine),
                "success_rate": float(np.mean([r.success for r in mine])),
                **{f"goal{i + 1}_error_mm_mean": float(errors_mm[:, i].mean()) for i in range(errors_mm.shape[1])},
                **{f"goal{i + 1}_error_mm_max": float(errors_mm[:, i].max()) for i in range(errors_mm.shape[1])},
                "rms_tracking_mm": float(np.mean([r.rms_tracking_error_m for r in mine]) * 1e3),
                "torque_sq_integral": float(np.mean([r.torque_sq_integral for r in mine])),
                "clipped_fraction": float(np.mean([r.clipped_fraction for r in mine])),
                "peak_tau_fraction": float(np.max([r.peak_tau_fraction for r in mine])),
                "peak_speed_fraction": float(np.max([r.peak_speed_fraction for r in mine])),
                "compute_us": float(np.median([r.median_compute_us for r in mine])),
                "real_time_factor": float(sum(r.sim_time_s for r in mine) / sum(r.wall_time_s for r in mine)),
                "episodes_clipping": sum(r.clipped_fraction > CLIPPING_WARNING_FRACTION for r in mine),
                "episodes_over_speed": sum(max(r.peak_speed_fraction) > 1.0 for r in mine),
                "episodes_at_limit": sum(r.at_limit_fraction > 0.0 for r in mine),
                "limit_clearance_deg": float(np.rad2deg(min(r.limit_clearance_rad for r in mine))),
                "worst_seed": mine[int(np.argmax(badness))].seed,
                **rotation,
                **_scene_columns(mine),
            }
        )
    return rows


def _scene_columns(results: list[EpisodeResult]) -> dict[str, float]:
    """In a scene: the median and 95th percentile of the policy's plan time [ms], the episodes with a contact,
    and the median and worst of the episodes' smallest clearance [mm]; empty without a scene."""
    if any(r.min_clearance_m is None for r in results):
        return {}
    clearance_mm = np.array([r.min_clearance_m for r in results]) * 1e3
    plans_ms = [1e3 * r.plan_time_s for r in results if r.plan_time_s is not None]
    return {
        "plan_ms_median": float(np.median(plans_ms)) if plans_ms else float("nan"),
        "plan_ms_p95": float(np.percentile(plans_ms, 95)) if plans_ms else float("nan"),
        "contact_episodes": sum(r.contact_fraction > 0.0 for r in results),
        "min_clearance_mm_median": float(np.median(clearance_mm)),
        "min_clearance_mm_worst": float(clearance_mm.min()),
        "worst_clearance_seed": results[int(np.argmin(clearance_mm))].seed,
    }


def _rotation_columns(results: list[EpisodeResult]) -> dict[str, float]:
    """Pose goals: mean and max deadline angle per goal [mrad], and the medians over every deadline of the
    position error [mm] and the angle [mrad]; empty for position goals."""
    if any(r.deadline_rotation_errors_rad is None for r in results):
        return {}
    angles_mrad = np.array([r.deadline_rotation_errors_rad for r in results]) * 1e3
    errors_mm = np.array([r.deadline_errors_m for r in results]) * 1e3
    columns = {f"goal{i + 1}_rotation_mrad_mean": float(angles_mrad[:, i].mean()) for i in range(angles_mrad.shape[1])}
    columns |= {f"goal{i + 1}_rotation_mrad_max": float(angles_mrad[:, i].max()) for i in range(angles_mrad.shape[1])}
    columns["median_error_mm"] = float(np.median(errors_mm))
    columns["median_rotation_mrad"] = float(np.median(angles_mrad))
    return columns


def markdown_table(rows: list[dict[str, Any]], title: str = "") -> str:
    """The summary rows as a Markdown table, with one error column per goal."""
    n_goals = max((sum(1 for key in r if key.endswith("_error_mm_mean")) for r in rows), default=0)
    goal_headers = [f"goal {i} error mm (mean / max)" for i in range(1, n_goals + 1)]
    pose = any("median_rotation_mrad" in r for r in rows)
    if pose:
        goal_headers += [f"goal {i} angle mrad (mean / max)" for i in range(1, n_goals + 1)]
        goal_headers.append("median mm / mrad")
    if any("contact_episodes" in r for r in rows):
        goal_headers += ["contact episodes", "min clearance mm (median / worst, its seed)", "plan ms (median / p95)"]
    headers = [
        "policy",
        "episodes",
        "success",
        *goal_headers,
        "RMS tracking mm",
        "∫τ² dt N²m²s",
        "clipped steps",
        "peak tau / limit",
        "peak speed / limit",
        "limit clearance deg",
        "worst seed",
        "compute us/step",
        "real-time factor",
        "warnings",
    ]
    lines = [f"**{title}**", ""] if title else []
    lines += tables.markdown_table(headers, [_summary_cells(r, n_goals, pose) for r in rows])
    if any(_warnings(r) for r in rows):
        lines += [
            "",
            f"warnings: episodes that clipped a torque in more than {100 * CLIPPING_WARNING_FRACTION:g} % of their "
            "steps, ran a joint past its speed limit (a safety stop on the real arm) or into its position limit",
        ]
    return "\n".join(lines)


def _summary_cells(r: dict[str, Any], n_goals: int, pose: bool) -> list[str]:
    """One summary row's cells, in the summary table's column order."""
    nan = float("nan")
    goal_cells = [
        f"{r.get(f'goal{i}_error_mm_mean', nan):.3f} / {r.get(f'goal{i}_error_mm_max', nan):.3f}"
        for i in range(1, n_goals + 1)
    ]
    if pose:
        goal_cells += _rotation_cells(r, n_goals)
    if "contact_episodes" in r:
        goal_cells += [
            str(r["contact_episodes"]),
            f"{r['min_clearance_mm_median']:.1f} / {r['min_clearance_mm_worst']:.1f}, {r['worst_clearance_seed']}",
            f"{r['plan_ms_median']:.0f} / {r['plan_ms_p95']:.0f}",
        ]
    return [
        r["policy"],
        str(r["episodes"]),
        _percent(r["success_rate"]),
        *goal_cells,
        f"{r['rms_tracking_mm']:.2f}",
        f"{r['torque_sq_integral']:.0f}",
        f"{100 * r['clipped_fraction']:.2f} %",
        f"{r['peak_tau_fraction']:.2f}",
        f"{r['peak_speed_fraction']:.2f}",
        f"{r.get('limit_clearance_deg', nan):.1f}",
        str(r.get("worst_seed")),
        f"{r['compute_us']:.0f}",
        f"{r['real_time_factor']:.1f}",
        _warnings(r),
    ]


def _rotation_cells(row: dict[str, Any], n_goals: int) -> list[str]:
    """A pose row's angle cells per goal and its medians ("-" in a row without them)."""
    if "median_rotation_mrad" not in row:
        return ["-"] * (n_goals + 1)
    cells = [
        f"{row[f'goal{i}_rotation_mrad_mean']:.3f} / {row[f'goal{i}_rotation_mrad_max']:.3f}"
        for i in range(1, n_goals + 1)
    ]
    return [*cells, f"{row['median_error_mm']:.3f} / {row['median_rotation_mrad']:.3f}"]


def _percent(rate: float) -> str:
    """A success rate as the table shows it: whole percents, one decimal where rounding would hide a
    failure or invent a success (499 of 500 is 99.8 %, not 100 %)."""
    whole = f"{100 * rate:.0f} %"
    return whole if rate in (0.0, 1.0) or whole not in ("0 %", "100 %") else f"{100 * rate:.1f} %"


def _warnings(row: dict[str, Any]) -> str:
    parts = []
    if row.get("episodes_clipping"):
        parts.append(f"{row['episodes_clipping']} clipping ⚠")
    if row.get("episodes_over_speed"):
        parts.append(f"{row['episodes_over_speed']} over speed ⚠")
    if row.get("episodes_at_limit"):
        parts.append(f"{row['episodes_at_limit']} at a position limit ⚠")
    return ", ".join(parts)
