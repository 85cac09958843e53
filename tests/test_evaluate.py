"""The evaluator's metrics on a hand-made episode, the SB3 adapter, and the report's figures."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from baselines import make_policy
from baselines.evaluation.episode import as_policy, evaluate, markdown_table, run_episode, summarize
from baselines.evaluation.plots import plot_episode
from iiwa_env.robots import IIWA14

P_START = np.array([0.0, 0.0, 1.261])


def zero_policy(obs):
    return np.zeros(7, dtype=np.float32)


class PredictOnly:
    """Looks like an SB3 model: predict(obs, deterministic) -> (action, state)."""

    def predict(self, obs, deterministic=True):
        return np.zeros(7, dtype=np.float32), None


def held_still_env(offset_m: float = 0.004):
    """Gravity compensation on, zero action: the arm stays at q = 0 for 0.3 s."""
    goals = [P_START, P_START - [0.0, 0.0, offset_m]]
    return gym.make("IiwaReach-v0", goals=goals, deadlines=[0.1, 0.3], gravity_compensation=True)


@pytest.mark.parametrize("policy", [zero_policy, PredictOnly()])
def test_metrics_of_a_hand_made_episode(model, policy):
    env = held_still_env()
    result = run_episode(env, policy, seed=0)
    env.close()
    np.testing.assert_allclose(result.deadline_errors_m, [0.0, 0.004], atol=1e-6)
    assert result.success
    g = model.gravity(np.zeros(7))  # the torque the env applied at every step
    assert result.torque_sq_integral == pytest.approx(float(g @ g) * 0.3, rel=1e-6)
    np.testing.assert_allclose(result.peak_tau_fraction, np.abs(g) / IIWA14.torque_limits, atol=1e-9)
    assert result.clipped_fraction == 0.0
    assert max(result.peak_speed_fraction) < 1e-9
    assert np.isnan(result.rms_tracking_error_m)  # no reference
    assert result.sim_time_s == pytest.approx(0.3)
    assert result.median_compute_us > 0


def test_saturation_and_failure_are_counted():
    env = held_still_env(offset_m=0.05)
    saturating = lambda obs: np.full(7, 1.5, dtype=np.float32)  # noqa: E731
    result = run_episode(env, saturating, seed=0)
    env.close()
    assert result.clipped_fraction == 1.0
    assert not result.success
    assert max(result.peak_tau_fraction) == pytest.approx(1.0)


def test_as_policy_rejects_what_is_not_a_policy():
    with pytest.raises(TypeError, match="policy"):
        as_policy(42)


def test_tracking_error_of_a_scripted_policy_and_summary_table():
    results = evaluate(
        lambda: gym.make("IiwaReach-v0", deadlines=[2.0, 4.0]),
        {"impedance": lambda env: make_policy("impedance", env)},
        seeds=[0, 1],
    )
    assert len(results) == 2
    assert 0.0 < results[0].rms_tracking_error_m < 0.05
    rows = summarize(results)
    assert rows[0]["episodes"] == 2 and rows[0]["policy"] == "impedance"
    table = markdown_table(rows, title="t")
    assert "| impedance | 2 |" in table


def test_plots_are_written_and_non_empty(tmp_path):
    env = gym.make("IiwaReach-v0", deadlines=[0.2, 0.4])
    result = run_episode(env, make_policy("joint_pd_ik", env), seed=0, record=True)
    env.close()
    paths = plot_episode(result.trace, tmp_path, "joint_pd_ik")
    assert [p.name for p in paths] == [
        "joint_pd_ik_joint_positions.png",
        "joint_pd_ik_joint_velocities.png",
        "joint_pd_ik_ee_positions.png",
        "joint_pd_ik_ee_velocities.png",
    ]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


@pytest.mark.parametrize("n_goals", [1, 3])
def test_evaluator_and_table_for_one_and_three_goals(n_goals):
    """One error column pair per goal; each goal's errors are the episode's own deadline errors."""
    goals = [P_START - [0.0, 0.0, 0.002 * (i + 1)] for i in range(n_goals)]
    deadlines = [0.1 * (i + 1) for i in range(n_goals)]
    results = evaluate(
        lambda: gym.make("IiwaReach-v0", goals=goals, deadlines=deadlines, gravity_compensation=True),
        {"still": lambda env: zero_policy},
        seeds=[0, 1],
    )
    for result in results:
        np.testing.assert_allclose(result.deadline_errors_m, [0.002 * (i + 1) for i in range(n_goals)], atol=1e-6)
    rows = summarize(results)
    for i in range(n_goals):
        assert rows[0][f"goal{i + 1}_error_mm_mean"] == pytest.approx(2.0 * (i + 1), abs=1e-3)
    assert f"goal{n_goals + 1}_error_mm_mean" not in rows[0]
    table = markdown_table(rows).splitlines()
    header, rule, row = table
    assert header.count("error mm (mean / max)") == n_goals
    assert header.count("|") == rule.count("|") == row.count("|")
    assert f"{2.0 * n_goals:.3f} / {2.0 * n_goals:.3f}" in row


def test_the_table_warns_of_clipping_and_speed_excess_that_success_would_hide():
    """A policy slamming every joint at full torque clips all its steps and overruns the speed
    limits (as the report's joint_pd_ik did at 100 Hz before its gains were designed per rate): the
    row says so."""
    results = evaluate(
        lambda: gym.make("IiwaReach-v0", control_freq=100, deadlines=[0.5, 1.0]),
        {"slam": lambda env: lambda obs: np.ones(7, dtype=np.float32)},
        seeds=[0],
    )
    assert results[0].clipped_fraction > 0.01 and max(results[0].peak_speed_fraction) > 1.0
    rows = summarize(results)
    assert rows[0]["episodes_clipping"] == 1 and rows[0]["episodes_over_speed"] == 1
    table = markdown_table(rows)
    assert "1 clipping ⚠, 1 over speed ⚠" in table and "warnings: episodes that clipped" in table
    calm = summarize(evaluate(held_still_env, {"still": lambda env: zero_policy}, seeds=[0]))
    assert calm[0]["episodes_clipping"] == 0 and "⚠" not in markdown_table(calm)


def test_success_rate_is_never_rounded_to_a_whole_success_or_failure():
    from baselines.evaluation.episode import _percent

    assert [_percent(r) for r in (1.0, 0.0, 0.5, 0.998, 0.996, 0.004)] == [
        "100 %",
        "0 %",
        "50 %",
        "99.8 %",
        "99.6 %",
        "0.4 %",
    ]
