"""scripts/robustness.py's quick sweep serially and as Ray tasks on two local workers (the `scale` extra)."""

from __future__ import annotations

import time

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import POLICIES
from baselines.evaluation.tables import markdown_table


def ray_figures(episodes: int) -> dict[str, float]:
    """scripts/robustness.py's quick sweep (every point, `episodes` episodes each) serially and as Ray
    tasks on 2 local workers, in the same run: episodes per second of each, the Ray figure with and
    without starting the Ray instance."""
    import ray

    from baselines.evaluation.robustness import QUICK_SWEEPS, run_sweeps

    start = time.perf_counter()
    rows = run_sweeps(QUICK_SWEEPS, episodes, list(POLICIES))
    serial_s = time.perf_counter() - start
    n = sum(r["episodes"] for r in rows)
    start = time.perf_counter()
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    started_s = time.perf_counter() - start
    parallel = run_sweeps(QUICK_SWEEPS, episodes, list(POLICIES), workers=2)
    parallel_s = time.perf_counter() - start
    ray.shutdown()
    if parallel != rows:
        raise RuntimeError("the Ray sweep's results differ from the serial sweep's")
    return {
        "episodes": n,
        "serial_episodes_per_s": n / serial_s,
        "ray2_episodes_per_s": n / parallel_s,
        "ray2_episodes_per_s_after_start": n / (parallel_s - started_s),
        "ray_start_s": started_s,
    }


def ray_markdown(fig: dict[str, float]) -> list[str]:
    """Episodes per second of the quick sweep, serially and on Ray (with and without Ray's start)."""
    serial = fig["serial_episodes_per_s"]
    rows = [
        ["serial", f"{serial:.2f}", "1.00"],
        [
            f"Ray, 2 local workers (incl. {fig['ray_start_s']:.1f} s to start Ray)",
            f"{fig['ray2_episodes_per_s']:.2f}",
            f"{fig['ray2_episodes_per_s'] / serial:.2f}",
        ],
        [
            "Ray, 2 local workers, Ray already running",
            f"{fig['ray2_episodes_per_s_after_start']:.2f}",
            f"{fig['ray2_episodes_per_s_after_start'] / serial:.2f}",
        ],
    ]
    return [
        "",
        *markdown_table([f"robustness.py quick sweep, {fig['episodes']} episodes", "episodes/s", "vs serial"], rows),
    ]
