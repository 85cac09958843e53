"""DAgger's episodes on the vector env (baselines.learning.vector_rollout): each arm's data are the single env's
episode of its seed, and a run on N arms fits the same actor in round 0. Needs the `rl` extra (CI installs it)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import iiwa_env  # noqa: F401
from baselines.learning.dagger import DaggerConfig, make_expert, make_learner, rollout, train_dagger
from baselines.learning.vector_rollout import ArmRollout, rollouts_rows
from baselines.policies.features import make_feature

SHORT = {"goal_sampling": "random", "deadlines": [0.3, 0.6]}  # 60 decisions per episode at 100 Hz
ROBUST = {  # the robust expert's env: no background torques, a payload and friction drawn at each reset
    **SHORT,
    "control_freq": 1000,
    "gravity_compensation": False,
    "background_damping": 0.0,
    "action_scale": 1.0,
    "payload_mass": [0, 14],
    "joint_friction": [0, 1],
}
SEEDS = [21, 22, 23]


def _rows_and_singles(env_kwargs: dict, expert: str, feature: str | None, *, beta: float, driven: bool):
    """The same three episodes played on a vector env of three arms and one at a time on the single env."""
    config = DaggerConfig(expert=expert, obs_feature=feature, net_arch=(32, 32))
    learner = make_learner("IiwaReachRL-v0", env_kwargs, config)
    vec_env = gym.make_vec("IiwaReachRL-v0", num_envs=len(SEEDS), vectorization_mode="vector_entry_point", **env_kwargs)
    arms = []
    for _ in SEEDS:
        arm_feature = make_feature(feature, vec_env)
        arms.append(ArmRollout(make_expert(expert, vec_env, feature=arm_feature), arm_feature))
    act_rows = learner.act_rows if driven else None
    rows = rollouts_rows(vec_env, arms, act_rows, beta, np.random.default_rng(0), SEEDS)
    vec_env.close()
    env = gym.make("IiwaReachRL-v0", **env_kwargs)
    single_expert = make_expert(expert, env, feature=learner.feature)
    driver = learner.act if driven else None
    singles = [
        rollout(
            env, single_expert, driver, beta, np.random.default_rng(0), seed, seen=learner.seen, feature=learner.feature
        )
        for seed in SEEDS
    ]
    env.close()
    return rows, singles


@pytest.mark.parametrize(
    ("env_kwargs", "expert", "feature"),
    [
        (SHORT, "goal_impedance", None),
        (SHORT, "goal_posture_rate", "goal_posture"),
        (ROBUST, "robust_goal_impedance", "robust_terms"),  # a stateful feature sharing its estimate per arm
    ],
    ids=["goal_impedance", "goal_posture_rate", "robust_goal_impedance"],
)
def test_the_experts_episodes_on_the_vector_env_are_the_single_envs_to_the_bit(env_kwargs, expert, feature):
    rows, singles = _rows_and_singles(env_kwargs, expert, feature, beta=1.0, driven=False)
    for (seen, labels, info), (seen_one, labels_one, info_one) in zip(rows, singles, strict=True):
        assert seen.shape == seen_one.shape and len(seen) >= 60
        np.testing.assert_array_equal(seen, seen_one)
        np.testing.assert_array_equal(labels, labels_one)
        assert info["is_success"] == info_one["is_success"]
        np.testing.assert_array_equal(info["deadline_errors"], info_one["deadline_errors"])
    assert len({labels.tobytes() for _, labels, _ in rows}) == len(SEEDS)  # three different episodes


def test_the_learners_episodes_differ_only_by_the_batched_actors_rounding():
    """beta = 0: the learner drives every step. Its actions for the three arms come from one call of the actor,
    which may round a float32 sum differently from three calls of one row."""
    rows, singles = _rows_and_singles(SHORT, "goal_impedance", None, beta=0.0, driven=True)
    for (seen, labels, _), (seen_one, labels_one, _) in zip(rows, singles, strict=True):
        assert seen.shape == seen_one.shape
        np.testing.assert_allclose(seen, seen_one, atol=1e-5)
        np.testing.assert_allclose(labels, labels_one, atol=1e-5)
    driven_by_expert, _ = _rows_and_singles(SHORT, "goal_impedance", None, beta=1.0, driven=False)
    assert np.abs(rows[0][0] - driven_by_expert[0][0]).max() > 0.01  # the learner really drove


def test_a_dagger_round_on_two_arms_fits_the_actor_of_one_arm_at_a_time(tmp_path):
    """Round 0 is the expert's alone: the same data in the same order, so the same fit to the bit."""
    tiny = {"rounds": 1, "episodes_per_round": 4, "updates_per_round": 20, "net_arch": (32, 32), "eval_episodes": 1}
    train_dagger("IiwaReachRL-v0", SHORT, DaggerConfig(**tiny), tmp_path / "one", log=lambda line: None)
    train_dagger("IiwaReachRL-v0", SHORT, DaggerConfig(**tiny, num_envs=2), tmp_path / "two", log=lambda line: None)
    with np.load(tmp_path / "one" / "dagger_state.npz") as a, np.load(tmp_path / "two" / "dagger_state.npz") as b:
        assert len(a["obs"]) == 240
        for name in a.files:
            if name != "meta":
                assert np.array_equal(a[name], b[name]), name


def test_num_envs_is_refused_where_it_cannot_run():
    with pytest.raises(ValueError, match="num_envs must be a whole number of arms >= 1"):
        DaggerConfig(num_envs=0)
    with pytest.raises(ValueError, match="episodes_per_round a multiple of num_envs"):
        DaggerConfig(episodes_per_round=5, num_envs=2)
    with pytest.raises(ValueError, match="needs an expert of"):
        DaggerConfig(expert="joint_pd_ik", episodes_per_round=4, num_envs=2)
