"""Success against the tolerance: curves counted by hand on known errors, the pose pairing, the peers' criterion,
and evaluate.py --thresholds writing the figure and the curves."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401
from baselines import make_policy
from baselines.evaluation.episode import run_episode
from baselines.evaluation.thresholds import RAD_PER_M, THRESHOLDS_M, curves_by_policy, peer_success, success_curve

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def template():
    env = gym.make("IiwaReach-v0", deadlines=[0.1, 0.2], goals=[[0.5, 0.0, 0.9], [0.5, 0.1, 0.9]])
    result = run_episode(env, make_policy("impedance", env), seed=0)
    env.close()
    return result


def test_a_curve_counts_the_episodes_whose_worst_deadline_is_within_each_threshold(template):
    rng = np.random.default_rng(0)
    errors = 10 ** rng.uniform(-5, -1, size=(200, 2))  # 10 um to 10 cm per deadline
    results = [dataclasses.replace(template, deadline_errors_m=list(e), policy="p") for e in errors]
    curve = success_curve(results)
    by_hand = np.array([np.mean(errors.max(axis=1) <= t) for t in THRESHOLDS_M])
    np.testing.assert_array_equal(curve, by_hand)
    assert np.all(np.diff(curve) >= 0) and 0.0 < curve[0] < curve[-1] < 1.0  # real cases on both sides
    assert peer_success(results) == np.mean(errors.max(axis=1) <= 0.05)
    assert THRESHOLDS_M[0] == pytest.approx(1e-4) and THRESHOLDS_M[-1] == pytest.approx(0.05)


def test_a_pose_episode_needs_its_angle_within_the_paired_threshold(template):
    near = dataclasses.replace(template, deadline_errors_m=[0.001, 0.001], deadline_rotation_errors_rad=[0.3, 0.0])
    far = dataclasses.replace(near, deadline_rotation_errors_rad=[0.001, 0.001])
    assert peer_success([near]) == 0.0 and peer_success([far]) == 1.0  # 0.3 rad is past the peers' 0.2
    curve = success_curve([near, far])
    threshold_of_angle = 0.3 / RAD_PER_M  # 7.5 cm: beyond the curve's 5 cm
    assert threshold_of_angle > THRESHOLDS_M[-1] and curve[-1] == 0.5
    assert list(curves_by_policy([far, near])) == [template.policy]


def test_evaluate_writes_the_threshold_figure_and_the_peers_criterion(tmp_path):
    command = [sys.executable, str(ROOT / "scripts" / "evaluate.py"), "--policies", "joint_pd_ik", "--fixed-episodes"]
    command += ["0", "--episodes", "2", "--seed", "1000", "--no-plots", "--thresholds", "--out", str(tmp_path)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "joint_pd_ik: 100.0 % within 5 cm (the peers' criterion)" in done.stdout
    data = json.loads((tmp_path / "thresholds.json").read_text())
    assert data["peers"] == {"joint_pd_ik": 1.0} and len(data["curves"]["joint_pd_ik"]) == len(THRESHOLDS_M)
    assert (tmp_path / "thresholds.png").stat().st_size > 10_000
