"""Independent jobs, run serially or as Ray tasks: on a local Ray instance or on an existing cluster.

Episodes, sweep points and training runs are independent and seeded, so the same list of jobs gives the
same results in any order on any number of machines; `run_jobs` returns them in the jobs' order. Serial
is the default and needs no Ray; Ray is the optional `scale` extra.

Faults. Ray re-executes a task whose worker process or node died when the task allows retries: at least
once, never exactly once, and the driver is not told how often. Here Ray's retry is off and the driver
resubmits such a task itself (`MAX_ATTEMPTS` runs in all) and prints how many it resubmitted. What makes
that safe is the project's side: a job is a pure function of its seeded arguments that writes nothing,
so a rerun returns the same result, and the driver takes one result per job (and journals it, in
`on_result`), so every episode is scored exactly once. An exception the job itself raises is a bug,
not a fault, and is raised, not retried.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

RAY_MISSING = 'Ray is not installed: pip install -e ".[scale]"'
MAX_ATTEMPTS = 4
"""Runs of one job at most when its worker or node dies (Ray's default for tasks: 1 + 3 retries)."""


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
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """`[fn(*job) for job in jobs]`, serially when `workers` is 1 and there is no `ray_address`, else as
    one Ray task per job (one CPU each): on a new local Ray instance of `workers` CPUs, or on the
    cluster at `ray_address` ("auto" or "host:port"), which brings its own CPUs. `progress` wraps an
    iterator that yields once per finished job (e.g. tqdm with total=len(jobs)); `on_result(index,
    result)` is called as each job finishes, in the driver (e.g. to save it: `journal.Journal`)."""
    validate_workers(workers, ray_address)
    if workers == 1 and not ray_address:
        results = []
        for job in progress(jobs) if progress else jobs:
            results.append(fn(*job))
            if on_result is not None:
                on_result(len(results) - 1, results[-1])
        return results
    ray = import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        if ray_address:
            ray.init(address=ray_address, log_to_driver=False)
        else:
            # "local": always a new instance of its own, never one another process on this machine started.
            ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        results: list[Any] = [None] * len(jobs)
        finished = _RayJobs(ray, fn, jobs, results, on_result)
        for _ in progress(finished) if progress else finished:
            pass
        print(f"ray: {len(jobs)} tasks, {finished.retried} retried after a worker or node failure", file=sys.stderr)
        return results
    finally:
        if started_here:
            ray.shutdown()


class _RayJobs:
    """Runs `jobs` as Ray tasks and yields each job's index as its task finishes (sized, so progress bars
    know the total), storing the results in `results` and calling `on_result(index, result)`. A task
    whose worker or node died is resubmitted and counted in `retried` (the module docstring)."""

    def __init__(self, ray: Any, fn: Callable[..., Any], jobs: Sequence[tuple], results: list[Any], on_result) -> None:
        self.ray, self.jobs, self.results, self.on_result = ray, jobs, results, on_result
        self.task = ray.remote(num_cpus=1, max_retries=0)(fn)
        self.failures = (
            ray.exceptions.WorkerCrashedError,
            ray.exceptions.NodeDiedError,
            ray.exceptions.ObjectLostError,
        )
        self.retried = 0

    def __len__(self) -> int:
        return len(self.jobs)

    def __iter__(self) -> Iterator[int]:
        pending = {self.task.remote(*job): index for index, job in enumerate(self.jobs)}
        attempts = [1] * len(self.jobs)
        while pending:
            done, _ = self.ray.wait(list(pending), num_returns=1)
            index = pending.pop(done[0])
            try:
                self.results[index] = self.ray.get(done[0])
            except self.failures:
                if attempts[index] >= MAX_ATTEMPTS:
                    raise
                attempts[index] += 1
                self.retried += 1
                pending[self.task.remote(*self.jobs[index])] = index
                continue
            if self.on_result is not None:
                self.on_result(index, self.results[index])
            yield index
