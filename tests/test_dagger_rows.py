"""DAgger's episodes on the vector env (baselines.learning.vector_rollout): each arm's data are the single env's
episode of its seed, a run on N arms fits the same actor in round 0, and a run on one arm is a plain episode loop's.
Needs the `rl` extra (CI installs it)."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import iiwa_env  # noqa: F401
from baselines.learning.dagger import DaggerConfig, make_expert, make_learner, make_vector_rollouts, train_dagger
from baselines.learning.vector_rollout import ArmRollout, OneArm, VectorArms, rollouts_rows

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
    config = DaggerConfig(
        expert=expert, obs_feature=feature, net_arch=(32, 32), num_envs=len(SEEDS), episodes_per_round=len(SEEDS)
    )
    learner = make_learner("IiwaReachRL-v0", env_kwargs, config)
    act_rows = learner.act_rows if driven else None
    env = gym.make("IiwaReachRL-v0", **env_kwargs)
    vector = make_vector_rollouts(env, env_id="IiwaReachRL-v0", env_kwargs=env_kwargs, config=config)
    assert isinstance(vector.arms_env, VectorArms)
    rows = rollouts_rows(vector.arms_env, vector.arms, act_rows, beta, np.random.default_rng(0), SEEDS)
    vector.arms_env.close()
    one = make_vector_rollouts(env, env_id="IiwaReachRL-v0", env_kwargs=env_kwargs, config=replace(config, num_envs=1))
    assert isinstance(one.arms_env, OneArm)
    singles = [rollouts_rows(one.arms_env, one.arms, act_rows, beta, np.random.default_rng(0), [s])[0] for s in SEEDS]
    env.close()
    return rows, singles


def _plain_episode(env, expert, learner, beta: float, rng, seed: int):
    """DAgger's episode written as a plain loop on the single env, the reference of the rows on one arm."""
    obs, info = env.reset(seed=seed)
    expert.reset(obs, info)
    seen, labels = [], []
    done = False
    while not done:
        seen.append(obs)
        labels.append(expert(obs))
        action = labels[-1] if rng.random() < beta else learner.act(obs)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return np.asarray(seen, dtype=np.float32), np.asarray(labels, dtype=np.float32), info


def test_the_rows_on_one_arm_are_a_plain_episode_loop_to_the_bit():
    """beta = 0.5: the learner and the expert share the driving, drawn in the loop's order from one generator."""
    learner = make_learner("IiwaReachRL-v0", SHORT, DaggerConfig(net_arch=(32, 32)))
    env = gym.make("IiwaReachRL-v0", **SHORT)
    expert = make_expert("goal_impedance", env)
    (seen, labels, info), *_ = rollouts_rows(
        OneArm(env), [ArmRollout(expert)], learner.act_rows, 0.5, np.random.default_rng(7), [SEEDS[0]]
    )
    seen_plain, labels_plain, info_plain = _plain_episode(env, expert, learner, 0.5, np.random.default_rng(7), SEEDS[0])
    env.close()
    assert len(seen) >= 60
    np.testing.assert_array_equal(seen, seen_plain)
    np.testing.assert_array_equal(labels, labels_plain)
    np.testing.assert_array_equal(info["deadline_errors"], info_plain["deadline_errors"])
    env = gym.make("IiwaReachRL-v0", **SHORT)
    driven_by_expert, _, _ = _plain_episode(env, expert, learner, 1.0, np.random.default_rng(7), SEEDS[0])
    env.close()
    assert np.abs(seen - driven_by_expert).max() > 0.01  # the learner really drove some steps


@pytest.mark.parametrize(
    ("env_kwargs", "expert", "feature"),
    [
        (SHORT, "goal_impedance", None),
        (SHORT, "goal_posture_rate", "goal_posture"),
        (ROBUST, "robust_goal_impedance", "robust_terms"),  # a stateful feature sharing its estimate per arm
        (SHORT, "impedance", None),  # a scripted baseline: one controller per arm, planned at each arm's reset
    ],
    ids=["goal_impedance", "goal_posture_rate", "robust_goal_impedance", "impedance"],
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


def test_one_arm_runs_a_scene_env_and_gives_its_expert_the_scene():
    """The native vector env refuses scenes; DAgger on one arm plays the single env itself, whose reset info
    carries the scene to a scripted expert, which then keeps clear of it."""
    scene_kwargs = {**SHORT, "scene": "box"}
    config = DaggerConfig(expert="impedance", net_arch=(32, 32))
    env = gym.make("IiwaReachRL-v0", **scene_kwargs)
    vector = make_vector_rollouts(env, env_id="IiwaReachRL-v0", env_kwargs=scene_kwargs, config=config)
    ((seen, labels, _),) = rollouts_rows(vector.arms_env, vector.arms, None, 1.0, np.random.default_rng(0), [3])
    env.close()
    assert len(seen) == len(labels) >= 60
    assert vector.arms[0].expert.controller.avoidance is not None  # the law keeps clear of the episode's box
