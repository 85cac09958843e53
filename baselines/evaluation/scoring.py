"""What one episode is scored on: the per-step record, the result and its time series, and the scoring.

`score_episode` turns an `EpisodeRecord` (the steps one arm played, from a single env or one row of the
vector env) into an `EpisodeResult`; `baselines.evaluation.episode` plays single envs,
`baselines.evaluation.vector` plays the rows of a vector env.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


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
        contact_fraction: in a scene, the fraction of steps with an arm-obstacle contact (None: no scene).
        min_clearance_m: in a scene, the smallest arm-obstacle distance of the episode [m] (None: no scene).
        plan_time_s: the policy's `reset` [s]: a law's IK and plan, the planner's search (None: not timed).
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
    contact_fraction: float | None = None
    min_clearance_m: float | None = None
    plan_time_s: float | None = None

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
class EpisodeRecord:
    """What the episode loop keeps at each step; every score is computed after the loop. The per-joint series are a
    list of one row per step (the single env's loop) or the array of those rows (the vector env's)."""

    times: list[float] = field(default_factory=list)
    q: list[np.ndarray] | np.ndarray = field(default_factory=list)
    dq: list[np.ndarray] | np.ndarray = field(default_factory=list)
    p_world_ee: list[np.ndarray] | np.ndarray = field(default_factory=list)
    tau: list[np.ndarray] | np.ndarray = field(default_factory=list)
    clipped: list[np.ndarray] | np.ndarray = field(default_factory=list)
    at_limit: list[np.ndarray] | np.ndarray = field(default_factory=list)
    compute_s: list[float] = field(default_factory=list)
    rotation_error_rad: list[float] = field(default_factory=list)
    clearance_m: list[float] = field(default_factory=list)
    contact: list[bool] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    plan_time_s: float | None = None
    terminated: bool = False
    wall_time_s: float = 0.0


def _trace(base: Any, act: Any, record: EpisodeRecord, p_des: np.ndarray | None) -> EpisodeTrace:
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


def score_episode(
    base: Any, played: EpisodeRecord, *, label: str, seed: int | None, references: Any, record: bool = False
) -> EpisodeResult:
    """The scores of one played episode on the unwrapped env `base` (its spec, task and period);
    `references` is what may have `reference_ee(t_s)` and `reference_joints(t_s)` (the policy, or one
    arm's controller of a batched one); `record` keeps the time series (a single env's only)."""
    spec = base.spec_robot
    tau_max, dq_max = np.asarray(spec.torque_limits), np.asarray(spec.velocity_limits)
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
    reference_ee = getattr(references, "reference_ee", None)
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
        trace=_trace(base, references, played, p_des) if record else None,
        deadline_rotation_errors_rad=[float(e) for e in info["deadline_rotation_errors"]]
        if "deadline_rotation_errors" in info
        else None,
        contact_fraction=float(np.mean(played.contact)) if played.contact else None,
        min_clearance_m=float(min(played.clearance_m)) if played.clearance_m else None,
        plan_time_s=played.plan_time_s,
    )
