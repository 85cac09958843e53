"""IiwaReachVectorEnv: N arms in one PyBullet world equal N single envs, step for step, to the bit.

The reference is Gymnasium's own SyncVectorEnv over N `gym.make` envs with the same seeds (arm i
seeded s + i by both) and the same actions; every observation, reward, termination and info entry
is compared with `np.array_equal`. Configurations cover autoresets, the RL id's background torques,
perturbation ranges drawn per arm, observation noise, action delays, goal-dict observations and arms
whose episodes end at different steps.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import iiwa_env  # noqa: F401
from iiwa_env.engines.bullet import BulletSim
from iiwa_env.robots import IIWA14
from iiwa_env.vector_env import IiwaReachVectorEnv
from iiwa_env.world import SimWorld

ROOT = Path(__file__).resolve().parents[1]
N_ARMS = 3
STEP_INFO_KEYS = (
    "distance",
    "goal_index",
    "ee_pos",
    "tau",
    "torque_clipped",
    "time_s",
    "joints_over_speed_limit",
    "joints_at_position_limit",
    "reward_distance",
    "reward_effort",
    "reward_precision",
    "reward_speed",
    "reward_limit",
    "reward_sparse",
    "is_success",
    "goals",
)

CONFIGS = {
    "random goals, autoresets": ("IiwaReach-v0", {"goal_sampling": "random", "deadlines": (0.15, 0.3)}, 700),
    "RL id: background torques, limit term": (
        "IiwaReachRL-v0",
        {"goal_sampling": "random", "deadlines": (0.5, 1.0), "limit_weight": 1.0},
        250,
    ),
    "perturbation ranges per arm": (
        "IiwaReach-v0",
        {
            "deadlines": (0.1, 0.2),
            "payload_mass": (0.0, 3.0),
            "joint_damping": (0.0, 0.5),
            "joint_friction": (0.0, 0.3),
            "obs_noise_std": (0.0, 0.01),
            "action_delay": (0, 3),
            "effort_weight": 0.01,
            "precision_weight": 1.0,
            "speed_weight": 5.0,
        },
        700,
    ),
    "goal dict, episodes ending apart": (
        "IiwaReach-v0",
        {
            "deadlines": (0.3, 0.6),
            "obs_mode": "goal_dict",
            "terminate_on_violation": True,
            "gravity_compensation": True,
            "control_freq": 100,
            "init_qpos_noise": 0.5,
        },
        300,
    ),
    "CAD-inertia arm, gravity compensation": (
        "IiwaReach-v0",
        {"robot": "iiwa14_cad", "deadlines": (0.2, 0.4), "gravity_compensation": True},
        500,
    ),
    "6-joint UR5, random goals, start noise": (
        "ArmReach-v0",
        {"robot": "ur5", "goal_sampling": "random", "deadlines": (0.15, 0.3), "init_qpos_noise": 0.1},
        400,
    ),
    "sparse reward at 500 Hz": (
        "IiwaReach-v0",
        {"reward_type": "sparse", "deadlines": (0.05, 0.1), "control_freq": 500},
        300,
    ),
}


def assert_same(ours, theirs, what: str) -> None:
    if isinstance(theirs, dict):
        assert set(ours) >= set(theirs), what
        for key in theirs:
            assert_same(ours[key], theirs[key], f"{what}.{key}")
        return
    assert np.array_equal(np.asarray(ours), np.asarray(theirs), equal_nan=True), what


def assert_same_step(result: tuple, expected: tuple, step: int) -> tuple[dict, dict]:
    """One step's results equal: observations, rewards, terminations, truncations, and every step info
    key with its mask (where the reference has it); returns both infos."""
    for k, part in enumerate(("obs", "reward", "terminated", "truncated")):
        assert_same(result[k], expected[k], f"step {step} {part}")
    info, ref_info = result[4], expected[4]
    for key in STEP_INFO_KEYS:
        if key in ref_info:
            valid = ref_info["_" + key]
            assert_same(info["_" + key], valid, f"step {step} mask of {key}")
            assert_same(np.asarray(info[key])[valid], np.asarray(ref_info[key])[valid], f"step {step} {key}")
    return info, ref_info


def actions_at(rng: np.random.Generator, step: int, n_joints: int = 7) -> np.ndarray:
    """Random torques, gentle and saturating in turns (joints reach their limits and speeds), and
    gentler on arm 0 than on the others (so a speed-limit termination ends their episodes apart)."""
    scale = (0.3 if step % 200 < 100 else 1.2) * np.array([0.05, 0.6, 1.0])[:, None]
    return (scale * rng.uniform(-1.0, 1.0, (N_ARMS, n_joints))).astype(np.float32)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_each_arm_equals_a_single_env_bit_for_bit(name):
    env_id, kwargs, steps = CONFIGS[name]
    ours = gym.make_vec(env_id, num_envs=N_ARMS, vectorization_mode="vector_entry_point", **kwargs)
    ref = gym.make_vec(env_id, num_envs=N_ARMS, vectorization_mode="sync", **kwargs)
    assert isinstance(ours, IiwaReachVectorEnv)
    obs, info = ours.reset(seed=11)
    ref_obs, ref_info = ref.reset(seed=11)
    assert_same(obs, ref_obs, "reset obs")
    assert_same(info["goals"], ref_info["goals"], "reset goals")
    assert_same(info["dynamics"], ref_info["dynamics"], "reset dynamics")
    rng = np.random.default_rng(0)
    ends = resets = partial_resets = 0
    for step in range(steps):
        actions = actions_at(rng, step, ours.single_action_space.shape[0])
        result, expected = ours.step(actions), ref.step(actions)
        info, ref_info = assert_same_step(result, expected, step)
        if "dynamics" in ref_info:
            reset_arms = ref_info["_dynamics"]
            for key, value in ref_info["dynamics"].items():
                if not key.startswith("_"):
                    assert_same(info["dynamics"][key][reset_arms], value[reset_arms], f"step {step} dynamics {key}")
        if "deadline_errors" in ref_info and ref_info["deadline_errors"].ndim == 2:
            passed = ref_info["deadline_errors"].shape[1]
            stepped = ref_info["_deadline_errors"]
            assert_same(info["deadline_errors"][stepped, :passed], ref_info["deadline_errors"][stepped], "errors")
            assert np.isnan(info["deadline_errors"][stepped, passed:]).all()
        ends += int(result[2].sum() + result[3].sum())
        reset_arms = ref_info.get("_goals", np.zeros(N_ARMS, dtype=bool))
        resets += int(reset_arms.sum())
        partial_resets += bool(reset_arms.any() and not reset_arms.all())
    # The run exercised what it is for: episodes ended and arms were reset (while others stepped,
    # where the episodes end apart).
    assert ends >= N_ARMS and resets >= N_ARMS, (ends, resets)
    if kwargs.get("terminate_on_violation"):
        assert partial_resets > 0
    ours.close()
    ref.close()


@pytest.mark.parametrize("name", ["random goals, autoresets", "goal dict, episodes ending apart"])
def test_same_step_autoreset_equals_sync_vector_env_in_that_mode(name):
    env_id, kwargs, steps = CONFIGS[name]
    mode = AutoresetMode.SAME_STEP
    ours = gym.make_vec(env_id, num_envs=N_ARMS, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs)
    ref = gym.make_vec(
        env_id, num_envs=N_ARMS, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kwargs
    )
    assert_same(ours.reset(seed=2)[0], ref.reset(seed=2)[0], "reset obs")
    rng = np.random.default_rng(5)
    finals = 0
    for step in range(steps):
        actions = actions_at(rng, step)
        result, expected = ours.step(actions), ref.step(actions)
        info, ref_info = assert_same_step(result, expected, step)
        if "final_obs" in ref_info:
            assert_same(info["_final_obs"], ref_info["_final_obs"], f"step {step} mask of final_obs")
            for arm in np.flatnonzero(ref_info["_final_obs"]):
                theirs, batch = ref_info["final_obs"][arm], info["final_obs"]  # SyncVectorEnv: one object per arm
                mine = {k: v[arm] for k, v in batch.items()} if isinstance(batch, dict) else batch[arm]
                assert_same(mine, theirs, f"step {step} final obs of arm {arm}")
        if "final_info" in ref_info:
            finals += int(ref_info["_final_info"].sum())
            ended = ref_info["_final_info"]
            for key in STEP_INFO_KEYS:
                if key in ref_info["final_info"]:
                    ours_final, ref_final = info["final_info"], ref_info["final_info"]
                    assert_same(ours_final[key][ended], ref_final[key][ended], f"step {step} final {key}")
    assert finals >= N_ARMS
    ours.close()
    ref.close()


def test_arms_in_one_world_move_as_they_would_alone():
    """The physics itself: arms in a shared world, driven into their joint limits, follow the
    trajectories of the same torques in worlds of their own, to the bit."""
    rng = np.random.default_rng(3)
    tau_max = np.asarray(IIWA14.torque_limits)
    torques = rng.uniform(-0.5, 0.5, (600, 4, 7)) * tau_max
    world = BulletSim(IIWA14, SimWorld(n_arms=4))
    alone = [BulletSim(IIWA14) for _ in range(4)]
    hit_limit = False
    for tau in torques:
        world.step_rows(tau)
        rows = world.joint_states_rows()
        for arm, sim in enumerate(alone):
            sim.step(tau[arm])
            q, dq = sim.joint_state()
            assert np.array_equal(rows[arm], np.concatenate([q, dq]))
        hit_limit |= bool(np.any(np.abs(rows[:, :7]) >= np.asarray(IIWA14.position_limits[1]) - 1e-3))
    assert hit_limit  # the joint-limit constraints were active
    assert world.count_bodies() == 4
    for sim in (world, *alone):
        sim.close()


def test_same_step_autoreset_returns_the_final_observation():
    env = IiwaReachVectorEnv(2, autoreset_mode="SameStep", deadlines=(0.01, 0.02))
    ref = gym.make_vec("IiwaReach-v0", num_envs=2, vectorization_mode="sync", deadlines=(0.01, 0.02))
    obs, _ = env.reset(seed=4)
    ref.reset(seed=4)
    zero = np.zeros((2, 7))
    for _ in range(19):
        env.step(zero)
        ref.step(zero)
    obs, _, _, truncated, info = env.step(zero)
    last, *_ = ref.step(zero)
    assert truncated.all() and info["_final_obs"].all()
    assert np.array_equal(info["final_obs"], last)
    assert info["final_info"]["_is_success"].all() and "is_success" not in info
    fresh, _ = ref.reset(seed=None)  # SAME_STEP resets in the ending step, with the arm's own generator
    assert np.array_equal(obs, fresh)
    env.close()
    ref.close()


def test_reset_mask_resets_only_the_chosen_arms_and_disabled_mode_insists():
    env = IiwaReachVectorEnv(3, autoreset_mode=AutoresetMode.DISABLED, deadlines=(0.005, 0.01), goal_sampling="random")
    rows_before, _ = env.reset(seed=1)
    for _ in range(10):
        rows_before, *_ = env.step(np.full((3, 7), 0.2))
    with pytest.raises(RuntimeError, match="reset_mask"):
        env.step(np.zeros((3, 7)))
    goals_before = env.goals
    mask = np.array([True, False, True])
    rows_after, info = env.reset(options={"reset_mask": mask})
    assert np.array_equal(info["_goals"], mask)
    assert np.array_equal(rows_after[1], rows_before[1])  # the arm not reset keeps its observation
    assert not np.array_equal(env.goals[0], goals_before[0]) and np.array_equal(env.goals[1], goals_before[1])
    with pytest.raises(RuntimeError, match="reset_mask"):
        env.step(np.zeros((3, 7)))  # arm 1 still has to be reset
    env.reset(options={"reset_mask": ~mask})
    env.step(np.zeros((3, 7)))
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2.5}, "num_envs"),
        ({"num_envs": 2, "autoreset_mode": "later"}, "autoreset_mode"),
        ({"num_envs": 2, "render_mode": "rgb_array"}, "render_mode"),
        ({"num_envs": 2, "control_freq": 7}, "control_freq"),
        ({"num_envs": 2, "payload_mass": -1.0}, "payload_mass"),
    ],
)
def test_bad_constructor_arguments_are_value_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        IiwaReachVectorEnv(**kwargs)


def test_bad_actions_seeds_and_masks_leave_the_state_untouched():
    env = IiwaReachVectorEnv(2)
    env.reset(seed=0)
    env.step(np.full((2, 7), 0.5))
    state = env.sim.joint_states_rows()
    bad_calls = [
        (lambda: env.step(np.zeros((3, 7))), "shape"),
        (lambda: env.step(np.array([[np.nan] * 7] * 2)), "NaN"),
        (lambda: env.step([["a"] * 7] * 2), "real numbers"),
        (lambda: env.reset(seed=[1]), "seed"),
        (lambda: env.reset(seed=-1), "seed"),
        (lambda: env.reset(options={"reset_mask": [True]}), "reset_mask"),
    ]
    for call, message in bad_calls:
        with pytest.raises(ValueError, match=message):
            call()
        assert np.array_equal(env.sim.joint_states_rows(), state)
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros((2, 7)))


def test_sb3_adapter_matches_dummy_vec_env_and_trains_ppo_to_the_same_weights():
    """The SB3 adapter's observations, rewards, dones and terminal observations equal DummyVecEnv's
    over single envs; so a PPO run on either ends with the same weights, to the bit."""
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.learning.sb3_vector_env import SB3VectorEnv

    kwargs = {"goal_sampling": "random", "deadlines": (0.3, 0.6)}
    ours = SB3VectorEnv.make("IiwaReachRL-v0", 4, **kwargs)
    ref = make_vec_env("IiwaReachRL-v0", n_envs=4, seed=5, env_kwargs=kwargs, vec_env_cls=DummyVecEnv)
    ours.seed(5)
    assert np.array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(1)
    dones_seen = 0
    for _ in range(130):
        actions = rng.uniform(-1, 1, (4, 7)).astype(np.float32)
        obs, reward, done, infos = ours.step(actions)
        ref_obs, ref_reward, ref_done, ref_infos = ref.step(actions)
        assert np.array_equal(obs, ref_obs) and np.array_equal(reward, ref_reward) and np.array_equal(done, ref_done)
        for arm in np.flatnonzero(done):
            dones_seen += 1
            for key in ("terminal_observation", "TimeLimit.truncated", "is_success"):
                assert np.array_equal(infos[arm][key], ref_infos[arm][key]), key
    assert dones_seen == 8

    torch.set_num_threads(1)

    def trained_weights(env) -> object:
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=128, n_epochs=2, seed=3, device="cpu")
        model.learn(512)
        return torch.cat([p.detach().flatten() for p in model.policy.parameters()])

    ours = SB3VectorEnv.make("IiwaReachRL-v0", 4, **kwargs)
    ours.seed(5)
    ref = make_vec_env("IiwaReachRL-v0", n_envs=4, seed=5, env_kwargs=kwargs, vec_env_cls=DummyVecEnv)
    assert torch.equal(trained_weights(ours), trained_weights(ref))


def test_sb3_adapter_refuses_other_autoreset_modes():
    pytest.importorskip("stable_baselines3")
    from baselines.learning.sb3_vector_env import SB3VectorEnv

    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VectorEnv(IiwaReachVectorEnv(2))


@pytest.mark.parametrize(
    ("algo", "hyperparams", "extra", "backend"),
    [
        ("ppo", "ppo", (), "pybullet"),
        ("sac", "sac", (), "pybullet"),
        ("sac", "sac", ("--her",), "pybullet"),
        ("ppo", "ppo", (), "mujoco"),
    ],
)
def test_train_py_runs_on_the_batched_vector_env(tmp_path, algo, hyperparams, extra, backend):
    """scripts/train.py --vec-env batched --n-envs 16 trains end to end (a few thousand steps), on either
    engine (its evaluation env comes from SB3's make_vec_env, which asks for rgb_array unless told not to)."""
    pytest.importorskip("stable_baselines3")
    import subprocess
    import sys

    small = {
        "ppo": "IiwaReachRL-v0:\n  policy: 'MlpPolicy'\n  normalize: true\n  n_steps: 128\n  batch_size: 512\n"
        '  n_epochs: 2\n  policy_kwargs: "dict(net_arch=[32, 32])"\n',
        "sac": "IiwaReachRL-v0:\n  policy: 'MlpPolicy'\n  learning_starts: 700\n  batch_size: 64\n"
        '  buffer_size: 5000\n  train_freq: 1\n  gradient_steps: 1\n  policy_kwargs: "dict(net_arch=[32, 32])"\n',
    }[hyperparams]
    conf = tmp_path / "hp.yml"
    conf.write_text(small)
    out = tmp_path / "run"
    timesteps = "4096" if algo == "ppo" else "1024"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "train.py"),
            *("--algo", algo, "--hyperparams", str(conf), "--out", str(out), "--n-envs", "16"),
            *("--vec-env", "batched", "--timesteps", timesteps, "--eval-freq", "1024", "--eval-episodes", "1"),
            "--no-progress",
            *("--env-kwargs", json.dumps({"goal_sampling": "random", "deadlines": [0.2, 0.4], "backend": backend})),
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    config = json.loads((out / "config.json").read_text())
    assert config["vec_env"] == "batched" and config["timesteps"] >= int(timesteps)
    assert len((out / "eval" / "deadline_log.csv").read_text().splitlines()) >= 2  # evaluated while training
    monitor = (out / "monitor" / "batched.monitor.csv").read_text().splitlines()
    assert len(monitor) - 2 >= 16 * (int(timesteps) // 16 // 40)  # every arm's episodes of 40 steps


def test_sb3_adapter_gives_her_the_reward_terms_dummy_vec_env_gives():
    """With goal-dict observations, each step's infos carry the goal-independent reward terms, as
    DummyVecEnv's do, so hindsight relabelling through env_method("compute_reward") agrees."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.learning.sb3_vector_env import SB3VectorEnv

    kwargs = {"obs_mode": "goal_dict", "obs_error_scale_m": None, "deadlines": (0.1, 0.2)}
    ours = SB3VectorEnv.make("IiwaReachRL-v0", 2, **kwargs)
    ref = make_vec_env("IiwaReachRL-v0", n_envs=2, seed=9, env_kwargs=kwargs, vec_env_cls=DummyVecEnv)
    ours.seed(9)
    ours.reset()
    ref.reset()
    rng = np.random.default_rng(2)
    ended_steps = 0
    for _ in range(45):  # past the end of the 20-step episodes, to check the ending steps too
        actions = rng.uniform(-1, 1, (2, 7)).astype(np.float32)
        obs, reward, done, infos = ours.step(actions)
        _, ref_reward, ref_done, ref_infos = ref.step(actions)
        assert np.array_equal(reward, ref_reward) and np.array_equal(done, ref_done)
        for arm in range(2):
            for key in ("reward_effort", "reward_speed"):
                assert infos[arm][key] == ref_infos[arm][key], key
        relabelled = ours.env_method("compute_reward", obs["achieved_goal"], obs["desired_goal"], infos, indices=[0])
        expected = ref.env_method("compute_reward", obs["achieved_goal"], obs["desired_goal"], ref_infos, indices=[0])
        assert np.array_equal(relabelled[0], expected[0])
        ended_steps += int(done.sum())
    assert ended_steps == 4


def test_batched_goal_distance_has_the_scalar_forms_bits():
    """The vector env's rewards rest on this: goal_distance over rows equals goal_distance_scalar of each
    row (float32 positions as the observation holds them, as Python floats), to the bit."""
    from iiwa_env.reward import goal_distance, goal_distance_scalar

    rng = np.random.default_rng(8)
    achieved = rng.uniform(-1.5, 1.5, (20_000, 3)).astype(np.float32).astype(np.float64)
    desired = rng.uniform(-1.5, 1.5, (20_000, 3)).astype(np.float32).astype(np.float64)
    desired[:100] = achieved[:100]  # zero distances too
    batch = goal_distance(achieved, desired)
    scalar = [goal_distance_scalar(a, d) for a, d in zip(achieved.tolist(), desired.tolist(), strict=True)]
    assert np.array_equal(batch, np.array(scalar))
    assert goal_distance(achieved[5], desired[5]) == scalar[5]


def test_goal_rows_fill_one_arm_at_a_time_as_a_single_task_would():
    """A task over 3 arms: resetting arm 1 writes row 1 (the goals a one-arm task draws from the same generator,
    their float32 values, quaternions and rotations) and leaves rows 0 and 2 as they were; a row of the wrong
    shape is refused and changes nothing."""
    single = gym.make("IiwaPoseReach-v0", goal_sampling="random").unwrapped.task
    batch = single.for_arms(3)
    before = {
        name: getattr(batch.rows, name).copy() for name in ("goals", "p_goals_f32", "quat_goals", "rotation_goals")
    }
    p_start = IIWA14.default_goals_m[0]
    drawn = single.reset(np.random.default_rng(7), np.asarray(p_start)).copy()
    batch.reset(np.random.default_rng(7), np.asarray(p_start), arm=1)
    assert not np.array_equal(drawn, before["goals"][1])  # a new draw, not the fixed goals
    assert np.array_equal(batch.rows.goals[1], drawn)
    assert np.array_equal(batch.rows.p_goals_f32[1], single.p_goals.astype(np.float32))
    assert np.array_equal(batch.rows.quat_goals[1], single.rows.quat_goals[0])
    assert np.array_equal(batch.rows.rotation_goals[1], single.rows.rotation_goals[0])
    for name, rows in before.items():
        assert np.array_equal(getattr(batch.rows, name)[[0, 2]], rows[[0, 2]])
    with pytest.raises(ValueError, match="goals must have shape"):
        batch.set_goals(drawn[:, :3], arm=2)
    assert np.array_equal(batch.rows.goals[2], before["goals"][2])
