"""Run any policy on IiwaReach for episodes and score it: one evaluator for scripted and learned.

A policy is anything callable as `policy(obs) -> action`; if it has `reset(obs, info)` it is
called at each reset. Stable-Baselines3 models plug in through `SB3Policy` (or any object with
`predict`, which `as_policy` wraps).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from baselines.evaluation import tables

CLIPPING_WARNING_FRACTION = 0.01
"""An episode that clips a torque in more than this fraction of its steps is flagged in the tables."""


class SB3Policy:
    """Adapter from an object with `predict(obs, deterministic=True)` (an SB3 model) to a policy."""

    def __init__(self, model: Any, deterministic: bool = True, name: str | None = None) -> None:
        self.model = model
        self.deterministic = deterministic
        self.name = name or type(model).__name__.lower()

    def __call__(self, obs: Any) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return action


def as_policy(policy: Any) -> Callable[[Any], np.ndarray]:
    """`policy` itself if callable, `SB3Policy(policy)` if it only has `predict`."""
    if callable(policy) and not hasattr(policy, "predict"):
        return policy
    if hasattr(policy, "predict"):
        return SB3Policy(policy)
    raise TypeError(f"a policy must be callable as policy(obs) or have predict(); got {type(policy).__name__}")


@dataclass
class EpisodeTrace:
    """Time series of one episode, for plots: times [s] and per-step arrays after each step."""

    t_s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    p_world_ee: np.ndarray
    v_world_ee: np.ndarray
    q_des: np.ndarray | None
    dq_des: np.ndarray | None
    p_des: np.ndarray | None
    v_des: np.ndarray | None
    deadlines_s: np.ndarray
    goals: np.ndarray
    rotation_error_rad: np.ndarray | None = None
    """Pose goals: the angle to the active goal's orientation after each step [rad]."""


@dataclass
class EpisodeResult:
    """Scores of one episode.

    Attributes:
        policy: policy name; seed: the reset seed.
        deadline_errors_m: end-effector error at each deadline [m].
        success: every deadline error <= the env's success tolerance.
        rms_tracking_error_m: RMS distance between end effector and the policy's reference
            (NaN for policies without one).
        peak_tau_fraction: max |tau| / tau_max per joint.
        torque_sq_integral: integral of |tau|^2 dt [N^2 m^2 s] (not the reward's effort term).
        clipped_fraction: fraction of steps with a torque at or beyond its limit.
        peak_speed_fraction: max |dq| / dq_max per joint.
        limit_clearance_rad: the smallest distance of any joint to its position limits [rad].
        at_limit_fraction: fraction of steps with a joint at its position limit (within 1e-3 rad).
        wall_time_s: wall time of the episode [s]; sim_time_s: simulated time [s].
        median_compute_us: median policy time per step [us].
        deadline_rotation_errors_rad: pose goals: the geodesic angle to each goal's orientation at its
            deadline [rad]; None for position goals.
    """

    policy: str
    seed: int | None
    deadline_errors_m: list[float]
    success: bool
    rms_tracking_error_m: float
    peak_tau_fraction: list[float]
    torque_sq_integral: float
    clipped_fraction: float
    peak_speed_fraction: list[float]
    limit_clearance_rad: float
    at_limit_fraction: float
    wall_time_s: float
    sim_time_s: float
    median_compute_us: float
    trace: EpisodeTrace | None = field(default=None, repr=False)
    deadline_rotation_errors_rad: list[float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready scores (without the trace)."""
        out = asdict(self)
        out.pop("trace")
        return out

    @classmethod
    def from_dict(cls, scores: Mapping[str, Any]) -> EpisodeResult:
        """The result whose `to_dict` is `scores` (e.g. read back from a journal)."""
        return cls(**scores)


@dataclass
class _Record:
    """What the episode loop keeps at each step; every score is computed after the loop."""

    times: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    dq: list[np.ndarray] = field(default_factory=list)
    p_world_ee: list[np.ndarray] = field(default_factory=list)
    tau: list[np.ndarray] = field(default_factory=list)
    clipped: list[np.ndarray] = field(default_factory=list)
    at_limit: list[np.ndarray] = field(default_factory=list)
    compute_s: list[float] = field(default_factory=list)
    rotation_error_rad: list[float] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    terminated: bool = False
    wall_time_s: float = 0.0


def _play(env: Any, act: Callable[[Any], Any], obs: Any) -> _Record:
    """Step `act` from `obs` to the episode's end; the loop only records, so wall_time_s is the episode's
    own cost (policy + env), not the evaluator's."""
    base = env.unwrapped
    record = _Record()
    wall_start = time.perf_counter()
    done = False
    while not done:
        t0 = time.perf_counter()
        action = act(obs)
        record.compute_s.append(time.perf_counter() - t0)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        record.times.append(info["time_s"])
        record.q.append(base.qpos)
        record.dq.append(base.qvel)
        record.p_world_ee.append(info["ee_pos"])
        record.tau.append(info["tau"])
        record.clipped.append(info["torque_clipped"])
        record.at_limit.append(info["joints_at_position_limit"])
        if "rotation_error" in info:
            record.rotation_error_rad.append(info["rotation_error"])
    record.wall_time_s = time.perf_counter() - wall_start
    record.info, record.terminated = info, terminated
    return record


def _trace(base: Any, act: Any, record: _Record, p_des: np.ndarray | None) -> EpisodeTrace:
    """The time series of a played episode, with the policy's references where it has them."""
    q, dq = np.array(record.q), np.array(record.dq)
    reference_joints = getattr(act, "reference_joints", None)
    joint_refs = [reference_joints(t) for t in record.times] if reference_joints is not None else [None]
    if joint_refs[0] is None:  # the policy has no joint-space reference
        joint_refs = None
    return EpisodeTrace(
        t_s=np.array(record.times),
        q=q,
        dq=dq,
        p_world_ee=np.array(record.p_world_ee),
        v_world_ee=np.array([base.model.jacobian(qk) @ dqk for qk, dqk in zip(q, dq, strict=True)]),
        q_des=np.array([r[0] for r in joint_refs]) if joint_refs else None,
        dq_des=np.array([r[1] for r in joint_refs]) if joint_refs else None,
        p_des=p_des,
        v_des=np.gradient(p_des, base.dt, axis=0) if p_des is not None else None,
        deadlines_s=base.task.deadlines.copy(),
        goals=base.task.goals.copy(),
        rotation_error_rad=np.array(record.rotation_error_rad) if record.rotation_error_rad else None,
    )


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
    base = env.unwrapped
    spec = base.spec_robot
    tau_max, dq_max = np.asarray(spec.torque_limits), np.asarray(spec.velocity_limits)
    label = name or getattr(policy, "name", type(policy).__name__)
    obs, info = env.reset(seed=seed)
    if hasattr(act, "reset"):
        act.reset(obs, info)
    played = _play(env, act, obs)
    info = played.info
    last_deadline_s = float(base.task.deadlines[-1])
    if not played.terminated and info["time_s"] < last_deadline_s - 1e-9:
        raise ValueError(
            f"{label}: the episode was truncated at t = {info['time_s']:.3f} s, before its last deadline "
            f"{last_deadline_s:g} s (a TimeLimit wrapper shorter than the task?); it cannot be scored"
        )
    dt = base.dt
    taus, dqs, p = np.array(played.tau), np.array(played.dq), np.array(played.p_world_ee)
    saturated = np.any(np.array(played.clipped), axis=1) | np.any(np.abs(taus) >= tau_max * (1 - 1e-9), axis=1)
    reference_ee = getattr(act, "reference_ee", None)
    p_des = np.array([reference_ee(t) for t in played.times]) if reference_ee is not None else None
    rms = float(np.sqrt(np.mean(np.sum((p - p_des) ** 2, axis=1)))) if p_des is not None else float("nan")
    return EpisodeResult(
        policy=label,
        seed=seed,
        deadline_errors_m=[float(e) for e in info["deadline_errors"]],
        success=bool(info.get("is_success", False)),
        rms_tracking_error_m=rms,
        peak_tau_fraction=(np.max(np.abs(taus), axis=0) / tau_max).tolist(),
        torque_sq_integral=float(np.sum(taus**2) * dt),
        clipped_fraction=float(np.mean(saturated)),
        peak_speed_fraction=(np.max(np.abs(dqs), axis=0) / dq_max).tolist(),
        limit_clearance_rad=float(np.min(spec.limit_clearance_rad(np.array(played.q)))),
        at_limit_fraction=float(np.mean(np.any(np.array(played.at_limit), axis=1))),
        wall_time_s=played.wall_time_s,
        sim_time_s=float(len(taus) * dt),
        median_compute_us=float(np.median(played.compute_s) * 1e6),
        trace=_trace(base, act, played, p_des) if record else None,
        deadline_rotation_errors_rad=[float(e) for e in info["deadline_rotation_errors"]]
        if "deadline_rotation_errors" in info
        else None,
    )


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
) -> list[EpisodeResult]:
    """Run every policy for every seed; `policies` maps names to `factory(env) -> policy`.

    Serially (the default): one env is made per policy, as `make_env(**env_overrides.get(name, {}))`
    (e.g. a goal-dict env for an agent trained with HER), and closed at the end. With `workers` > 1 or
    a `ray_address`: one Ray task per episode, each with its own env (`baselines.evaluation.parallel`); the
    episodes are seeded, so the scores are the serial run's. `progress` wraps the loop (e.g. tqdm).
    `done` holds results of an earlier run by (policy, seed), which are not run again; `on_result` is
    called with each new result as it finishes (to save it). Results come in (policy, seed) order.
    """
    env_overrides = env_overrides or {}
    done = done or {}
    seeds = list(seeds)
    jobs = [(name, seed) for name in policies for seed in seeds]
    todo = [job for job in jobs if job not in done]
    if workers > 1 or ray_address:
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
            }
        )
    return rows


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
