"""DAgger on the scripted baselines (baselines.learning.dagger, scripts/clone.py): labels, fit, and the run's files
scored as an agent. Needs the `rl` extra (CI installs it)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import iiwa_env  # noqa: F401
from baselines.evaluation.episode import run_episode
from baselines.learning.agents import load_agent
from baselines.learning.dagger import DaggerConfig, fit_actor, make_learner, train_dagger
from baselines.learning.vector_rollout import ArmRollout, OneArm, rollouts_rows
from baselines.policies.scripted import make_policy

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"goal_sampling": "random", "deadlines": [0.3, 0.6]}  # 60 decisions per episode at 100 Hz


def _episode(env, expert, act_rows, beta, rng, seed):
    """One DAgger episode on the single env: (what the learner saw, the expert's labels, the last info)."""
    (episode,) = rollouts_rows(OneArm(env), [ArmRollout(expert)], act_rows, beta, rng, [seed])
    return episode


def test_rollout_labels_every_visited_state_with_the_experts_action():
    env = gym.make("IiwaReachRL-v0", **SHORT)
    expert = make_policy("joint_pd_ik", env)
    rng = np.random.default_rng(0)
    wrong = lambda rows: -np.ones((len(rows), 7), dtype=np.float32)  # noqa: E731  (a learner that drives elsewhere)
    visited, labels, _ = _episode(env, expert, wrong, 0.0, rng, seed=5)
    visited_by_expert, labels_expert, _ = _episode(env, expert, None, 1.0, rng, seed=5)
    assert len(visited) == len(labels) == 60
    assert np.abs(visited - visited_by_expert).max() > 0.01  # the learner really drove
    # the labels are the expert's answers at the learner's states (its plan is fixed at reset)
    _, info = env.reset(seed=5)
    expert.reset(visited[0], info)
    np.testing.assert_array_equal(np.array([expert(o) for o in visited]), labels)
    assert np.abs(labels).max() > 0.05 and not np.allclose(labels, labels_expert)
    env.close()


def test_fit_brings_the_actor_to_the_experts_actions():
    env = gym.make("IiwaReachRL-v0", **SHORT)
    expert = make_policy("joint_pd_ik", env)
    rng = np.random.default_rng(1)
    batches = [_episode(env, expert, None, 1.0, rng, seed) for seed in range(4)]
    env.close()
    obs, act = np.concatenate([b[0] for b in batches]), np.concatenate([b[1] for b in batches])
    config = DaggerConfig(updates_per_round=300, batch_size=64, net_arch=(64, 64))
    learner = make_learner("IiwaReachRL-v0", SHORT, config)
    learner.normalizer.obs_rms.mean, learner.normalizer.obs_rms.var = obs.mean(0), obs.var(0)
    before = np.mean((np.array([learner(o) for o in obs]) - act) ** 2)
    fit_actor(learner, obs, act, config, rng)
    after = np.mean((np.array([learner(o) for o in obs]) - act) ** 2)
    assert after < 0.1 * before, (before, after)


def test_a_dagger_run_is_loaded_and_scored_like_a_trained_agent(tmp_path):
    config = DaggerConfig(rounds=2, episodes_per_round=2, updates_per_round=20, net_arch=(32, 32), eval_episodes=2)
    lines: list[str] = []
    train_dagger("IiwaReachRL-v0", SHORT, config, tmp_path, log=lines.append)
    assert len(lines) == 2 and lines[1].startswith("round 1: beta 0.500, 240 samples")
    with (tmp_path / "eval" / "deadline_log.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["timesteps"]) for r in rows] == [120, 240] and float(rows[1]["wall_minutes"]) > 0
    agent = load_agent(tmp_path)
    assert agent.name == f"ppo:{tmp_path.name}" and agent.vec_normalize is not None
    env = gym.make("IiwaReach-v0", **SHORT)
    result = run_episode(env, agent.bind(env), seed=3)
    env.close()
    assert len(result.deadline_errors_m) == 2 and np.isfinite(result.deadline_errors_m).all()


def test_a_resumed_dagger_run_is_the_uninterrupted_run_to_the_bit(tmp_path):
    """A run stopped after round 0 (its last saved state) and resumed to 3 rounds equals a 3-round run:
    the actor's parameters, the normaliser, the data and the evaluation log (but its wall minutes)."""
    tiny = {"episodes_per_round": 2, "updates_per_round": 20, "net_arch": (32, 32), "eval_episodes": 2}
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    train_dagger("IiwaReachRL-v0", SHORT, DaggerConfig(rounds=3, **tiny), whole, log=lambda line: None)
    train_dagger("IiwaReachRL-v0", SHORT, DaggerConfig(rounds=1, **tiny), cut, log=lambda line: None)
    lines: list[str] = []
    train_dagger("IiwaReachRL-v0", SHORT, DaggerConfig(rounds=3, **tiny), cut, resume=True, log=lines.append)
    assert lines[0] == "resumed after round 0 (120 env steps)" and len(lines) == 3
    with np.load(whole / "dagger_state.npz") as a, np.load(cut / "dagger_state.npz") as b:
        assert sorted(a.files) == sorted(b.files) and len(a.files) > 8
        for name in a.files:
            if name != "meta":
                assert np.array_equal(a[name], b[name]), name
    logs = [list(csv.DictReader((run / "eval" / "deadline_log.csv").open())) for run in (whole, cut)]
    assert len(logs[0]) == 3 and [{k: v for k, v in row.items() if k != "wall_minutes"} for row in logs[0]] == [
        {k: v for k, v in row.items() if k != "wall_minutes"} for row in logs[1]
    ]
    with pytest.raises(ValueError, match="other settings \\(updates_per_round\\)"):
        train_dagger(
            "IiwaReachRL-v0", SHORT, DaggerConfig(rounds=3, **{**tiny, "updates_per_round": 21}), cut, resume=True
        )


def _actor_parameters(run: Path) -> dict[str, np.ndarray]:
    return {k: v.detach().numpy().copy() for k, v in load_agent(run).model.policy.state_dict().items()}


def test_the_final_fit_lowers_the_loss_and_a_resumed_run_refits_to_the_same_actor(tmp_path):
    """`final_updates` annealed steps after the last round: the loss falls, the delivered actor differs from
    the round state's, a resumed run of the finished rounds refits from that state to the same bits, and the
    round state stays what the rounds left."""
    tiny = {"episodes_per_round": 3, "updates_per_round": 30, "net_arch": (32, 32), "eval_episodes": 0}
    plain, fitted = tmp_path / "plain", tmp_path / "fitted"
    train_dagger("IiwaReachRL-v0", SHORT, DaggerConfig(rounds=2, **tiny), plain, log=lambda line: None)
    lines: list[str] = []
    config = DaggerConfig(rounds=2, final_updates=300, **tiny)
    train_dagger("IiwaReachRL-v0", SHORT, config, fitted, log=lines.append)
    round_loss = float(lines[1].split("loss ")[1].split(",")[0])
    final_loss = float(lines[2].split("loss ")[1].split(",")[0])
    assert lines[2].startswith("final fit: 300 annealed updates") and final_loss < 0.8 * round_loss, lines
    with np.load(plain / "dagger_state.npz") as a, np.load(fitted / "dagger_state.npz") as b:
        assert all(np.array_equal(a[k], b[k]) for k in a.files if k.startswith("param/"))
    delivered, unfitted = _actor_parameters(fitted), _actor_parameters(plain)
    assert any(not np.array_equal(v, unfitted[k]) for k, v in delivered.items())
    lines.clear()
    train_dagger("IiwaReachRL-v0", SHORT, config, fitted, resume=True, log=lines.append)
    assert lines[0] == "resumed after round 1 (360 env steps)" and lines[1].startswith("final fit")
    refitted = _actor_parameters(fitted)
    assert all(np.array_equal(v, refitted[k]) for k, v in delivered.items())
    with pytest.raises(ValueError, match="final_updates must be >= 0"):
        DaggerConfig(final_updates=-1)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--expert", "lqr"], "unknown expert 'lqr'"),
        (["--rounds", "0"], "rounds must be an integer >= 1"),
        (["--net-arch", "a,b"], "--net-arch must be comma-separated integers"),
        (["--num-envs", "0"], "num_envs must be a whole number of arms >= 1"),
        (["--num-envs", "7"], "episodes_per_round a multiple of num_envs"),
        (["--expert", "joint_pd_ik", "--expert-gains", '{"kd": 1e9}'], "unstable"),
        (
            ["--expert", "goal_impedance", "--expert-gains", '{"stiffness_npm": -1}'],
            "stiffness_npm must be a number > 0",
        ),
        (["--expert", "goal_impedance", "--expert-gains", '{"kp": 1}'], "goal_impedance: unknown gains ['kp']"),
        (
            ["--obs-feature", "ik"],
            "obs_feature must be None or one of ['chained_goal_posture', 'goal_posture', 'impedance_terms', "
            "'jacobian_error', 'jacobian_limits', 'robust_terms'], got 'ik'",
        ),
    ],
)
def test_clone_script_bad_arguments_are_one_clear_line(args, message):
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "clone.py"), *args], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 2
    assert message in done.stderr and "Traceback" not in done.stderr
