"""Inverse kinematics: position IK from the start posture on every catalogue arm, and pose IK on TRAC-IK's
benchmark protocol beside its published figures."""

from __future__ import annotations

import time

import numpy as np

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines.control.ik import solve_ik
from baselines.evaluation.tables import markdown_table
from iiwa_env.robots import IIWA14, ROBOTS, RobotModel, RobotSpec

REPORT_UNREACHABLE = [0.38339707, -0.95646426, 1.01716708]


def ik_figures(n_targets: int, spec: RobotSpec = IIWA14) -> dict[str, float]:
    """IK from the arm's start posture on FK of uniform in-limit configurations, plain and with the arm's
    null-space posture, and one unreachable target (the report's on the iiwa, else one beyond the sphere)."""
    model = RobotModel(spec)
    rng = np.random.default_rng(0)
    lower, upper = spec.position_limits
    q_start = np.array(spec.q_start)
    out: dict[str, float] = {"targets": n_targets}
    targets = [model.fk(rng.uniform(lower, upper)) for _ in range(n_targets)]
    for label, q_null in (("", None), ("posture_", np.array(spec.q_null))):
        times, errors, ok = [], [], 0
        for target in targets:
            start = time.perf_counter()
            result = solve_ik(model, target, q_init=q_start, q_null=q_null)
            times.append(time.perf_counter() - start)
            errors.append(result.error)
            ok += bool(result.converged and np.all(result.q >= lower) and np.all(result.q <= upper))
        out[f"{label}success_rate"] = ok / n_targets
        out[f"{label}median_ms"] = 1e3 * float(np.median(times))
        out[f"{label}p99_ms"] = 1e3 * float(np.percentile(times, 99))
        out[f"{label}median_error_m"] = float(np.median(errors))
    sphere = model.reach_sphere
    beyond = sphere.p_world_centre + np.array([0.0, sphere.radius_m + 0.05, 0.0])
    unreachable_target = np.array(REPORT_UNREACHABLE) if spec is IIWA14 else beyond
    start = time.perf_counter()
    unreachable = solve_ik(model, unreachable_target, q_init=q_start)
    out["unreachable_ms"] = 1e3 * (time.perf_counter() - start)
    out["unreachable_converged"] = unreachable.converged
    return out


def ik_per_arm(n_targets: int) -> dict[str, dict[str, float]]:
    """`ik_figures` on every arm of the catalogue that can be built here (example-robot-data's need the
    `arms` extra)."""
    out = {}
    for name in ROBOTS:
        try:
            spec = ROBOTS[name]
        except ModuleNotFoundError:
            continue
        out[name] = ik_figures(n_targets, spec)
    return out


def ik_markdown(per_arm: dict[str, dict[str, float]]) -> list[str]:
    """One row per arm: IK success, times and the unreachable target's answer."""
    headers = [
        "IK from the start posture, per arm",
        "targets",
        "converged to 1e-6 m in limits",
        "median / p99 ms",
        "with the null-space posture: converged, median / p99 ms",
        "an unreachable target",
    ]
    rows = [
        [
            name,
            ik["targets"],
            f"{100 * ik['success_rate']:.2f} %",
            f"{ik['median_ms']:.2f} / {ik['p99_ms']:.2f}",
            f"{100 * ik['posture_success_rate']:.2f} %, {ik['posture_median_ms']:.2f} / {ik['posture_p99_ms']:.2f}",
            f"{ik['unreachable_ms']:.1f} ms (converged={ik['unreachable_converged']})",
        ]
        for name, ik in per_arm.items()
    ]
    return markdown_table(headers, rows)


TRAC_IK_PUBLISHED = {"iiwa14": (99.92, 0.28, 38.0), "panda": (99.88, 0.37, 62.0)}
"""TRAC-IK's README table: (TRAC-IK success %, its mean ms per solved pose, KDL's success %) on 10,000 poses."""


def pose_ik_figures(n_poses: int, spec: RobotSpec = IIWA14, tol: float = 1e-5) -> dict[str, float]:
    """Pose IK on TRAC-IK's benchmark protocol (trac_ik_examples/src/ik_tests.cpp): targets are the poses
    of uniform random in-limit configurations, every solve starts from the configuration midway between
    the limits, success is the position [m] and rotation [rad] errors within `tol`, in the limits."""
    model = RobotModel(spec)
    rng = np.random.default_rng(1)
    lower, upper = spec.position_limits
    nominal = 0.5 * (lower + upper)
    targets = [model.pose_and_jacobian(rng.uniform(lower, upper))[0] for _ in range(n_poses)]
    times, solved_times, failures = [], [], []
    timeout_s = 0.005  # TRAC-IK's benchmark gives each solve 5 ms
    for index, target in enumerate(targets):
        start = time.perf_counter()
        result = solve_ik(model, target, q_init=nominal, tol=tol, seed=index)
        elapsed = time.perf_counter() - start
        times.append(elapsed)
        if result.converged and np.all(result.q >= lower) and np.all(result.q <= upper):
            solved_times.append(elapsed)
        else:
            failures.append(index)
    return {
        "poses": n_poses,
        "success_rate": len(solved_times) / n_poses,
        "within_timeout_rate": sum(t <= timeout_s for t in solved_times) / n_poses,
        "mean_solved_ms": 1e3 * float(np.mean(solved_times)),
        "median_ms": 1e3 * float(np.median(times)),
        "p99_ms": 1e3 * float(np.percentile(times, 99)),
        "max_ms": 1e3 * float(np.max(times)),
        "failures": failures[:10],
    }


def pose_ik_markdown(per_arm: dict[str, dict[str, float]]) -> list[str]:
    """Pose IK beside TRAC-IK's and KDL's published figures."""
    headers = [
        "arm",
        "poses",
        "solved (tol 1e-5)",
        "solved within 5 ms",
        "mean ms per solved pose",
        "median / p99 / max ms",
        "failures (pose index)",
        "TRAC-IK (5 ms): solved, mean ms",
        "KDL: solved",
    ]
    rows = []
    for name, ik in per_arm.items():
        trac = TRAC_IK_PUBLISHED.get(name)
        published = [f"{trac[0]:.2f} %, {trac[1]:.2f}", f"{trac[2]:.0f} %"] if trac else ["-", "-"]
        rows.append(
            [
                name,
                f"{ik['poses']:,}",
                f"{100 * ik['success_rate']:.2f} %",
                f"{100 * ik['within_timeout_rate']:.2f} %",
                f"{ik['mean_solved_ms']:.3f}",
                f"{ik['median_ms']:.3f} / {ik['p99_ms']:.2f} / {ik['max_ms']:.1f}",
                ik["failures"] or "-",
                *published,
            ]
        )
    return markdown_table(headers, rows)
