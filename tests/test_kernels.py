"""The same figures under every BLAS kernel: OpenBLAS picks its kernels by CPU (OPENBLAS_CORETYPE forces
one), and they round differently in the last bits. Each law's episodes must not amplify those bits: run
in subprocesses under two kernels, every figure of every episode agrees to far below the precision the
tables print. The impedance episodes on random goals 25 and 33 are the ones whose start (straight up, a
singular configuration) once decided a different departure per kernel: a peak torque of 0.10 of the
joint-6 limit under one kernel and 0.27 under another, before the posture term's projector was damped."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def cpu_flags() -> set[str]:
    """The CPU's feature flags (/proc/cpuinfo), empty where the file or its flags line is missing."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    return set()


def kernel_pair(flags: set[str]) -> tuple[str, str]:
    """Two OpenBLAS kernels this CPU can run: Haswell (AVX2, FMA) against SkylakeX (AVX-512), the pair that
    differed most at the singular start, where AVX-512 exists; else against Prescott (SSE3, no FMA). A kernel
    past the CPU's instruction set dies of an illegal instruction."""
    return ("Haswell", "SkylakeX") if "avx512f" in flags else ("Haswell", "Prescott")


KERNELS = kernel_pair(cpu_flags())
EPISODES = [("impedance", 25), ("impedance", 33), ("resolved_rate", 25), ("joint_pd_ik", 25)]
SCRIPT = """
import json, sys
import gymnasium as gym
import iiwa_env
from baselines import make_policy
from baselines.evaluation.episode import run_episode
out = []
for name, seed in json.loads(sys.argv[1]):
    env = gym.make("IiwaReach-v0", goal_sampling="random")
    result = run_episode(env, make_policy(name, env), seed=seed, name=name).to_dict()
    env.close()
    out.append({k: v for k, v in result.items() if k not in ("wall_time_s", "median_compute_us", "plan_time_s")})
print(json.dumps(out))
"""
RELATIVE_TOLERANCE = 1e-4
"""Every figure within this fraction of its value (or ABSOLUTE_TOLERANCE): the tables print 2-3 digits."""
ABSOLUTE_TOLERANCE = {"deadline_errors_m": 1e-7, "rms_tracking_error_m": 1e-7}
"""[m]: 0.1 um, a hundredth of the last digit the tables print (1 um)."""


def run_under(kernel: str) -> list[dict]:
    environment = {**os.environ, "OPENBLAS_CORETYPE": kernel}
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(EPISODES)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=environment,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def results() -> dict[str, list[dict]]:
    return {kernel: run_under(kernel) for kernel in KERNELS}


def test_the_kernels_do_round_differently(results):
    """The comparison is not vacuous: the kernels give different last bits in these very episodes."""
    first, second = (results[k] for k in KERNELS)
    assert any(a != b for a, b in zip(first, second, strict=True))


@pytest.mark.parametrize("index", range(len(EPISODES)), ids=[f"{n}-{s}" for n, s in EPISODES])
def test_every_figure_agrees_across_kernels(results, index):
    first, second = (results[k][index] for k in KERNELS)
    assert first["success"] == second["success"] is True
    for field, value in first.items():
        if field in ("policy", "seed", "success"):
            continue
        if value is None:  # a pose figure of a position episode
            assert second[field] is None, field
            continue
        a, b = np.asarray(value, dtype=float), np.asarray(second[field], dtype=float)
        atol = ABSOLUTE_TOLERANCE.get(field, 0.0)
        assert np.allclose(a, b, rtol=RELATIVE_TOLERANCE, atol=atol), (field, value, second[field])
