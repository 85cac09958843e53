"""Independent jobs, run serially or as Ray tasks: on a local Ray instance or on an existing cluster.

Episodes, sweep points and training runs are independent and seeded, so the same list of jobs gives the
same results in any order on any number of machines; `run_jobs` returns them in the jobs' order. Serial
is the default and needs no Ray; Ray is the optional `scale` extra.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

RAY_MISSING = 'Ray is not installed: pip install -e ".[scale]"'


def import_ray() -> Any:
    """The ray module, or an ImportError naming the extra that installs it."""
    try:
        import ray
    except ImportError:
        raise ImportError(RAY_MISSING) from None
    return ray


def validate_workers(workers: int, ray_address: str | None) -> None:
    """ValueError unless `workers` >= 1; with an address, Ray must be installed (checked early)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    if workers > 1 or ray_address:
        import_ray()


def run_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[tuple],
    workers: int = 1,
    ray_address: str | None = None,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> list[Any]:
    """`[fn(*job) for job in jobs]`, serially when `workers` is 1 and there is no `ray_address`, else as
    one Ray task per job (one CPU each): on a new local Ray instance of `workers` CPUs, or on the
    cluster at `ray_address` ("auto" or "host:port"), which brings its own CPUs. `progress` wraps an
    iterator that yields once per finished job (e.g. tqdm with total=len(jobs))."""
    validate_workers(workers, ray_address)
    if workers == 1 and not ray_address:
        iterator = progress(jobs) if progress else jobs
        return [fn(*job) for job in iterator]
    ray = import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        if ray_address:
            ray.init(address=ray_address, log_to_driver=False)
        else:
            # "local": always a new instance of its own, never one another process on this machine started.
            ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(fn)
        pending = [task.remote(*job) for job in jobs]
        order = {ref: i for i, ref in enumerate(pending)}
        results: list[Any] = [None] * len(pending)

        class Finished:
            """Yields each job's index as its task finishes; sized, so progress bars know the total."""

            def __len__(self) -> int:
                return len(pending)

            def __iter__(self) -> Iterator[int]:
                remaining = list(pending)
                while remaining:
                    done, remaining = ray.wait(remaining, num_returns=1)
                    results[order[done[0]]] = ray.get(done[0])
                    yield order[done[0]]

        for _ in progress(Finished()) if progress else Finished():
            pass
        return results
    finally:
        if started_here:
            ray.shutdown()
