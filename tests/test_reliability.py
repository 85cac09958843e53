"""Copies and pickles, the background damping's stability bound, argument checks over every
constructor argument, time limits, and compute_reward's bits near the goal."""

from __future__ import annotations

import copy
import json
import pickle
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import iiwa_env
from baselines import make_policy
from baselines.evaluation.episode import run_episode

ROOT = Path(__file__).resolve().parents[1]
P_START = np.array([0.0, 0.0, 1.261])


def random_actions(seed: int, steps: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.2, 0.2, (steps, 7)).astype(np.float32)


def rollout(env, actions) -> np.ndarray:
    return np.array([env.step(action)[0] for action in actions])


COPY_CASES = [
    {},
    {"goal_sampling": "random", "obs_noise_std": 0.01, "action_delay": 2, "payload_mass": (0.0, 2.0)},
    dict(iiwa_env.RL_KWARGS),
]


@pytest.mark.parametrize("kwargs", COPY_CASES)
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copy_continues_the_episode_on_its_own_physics_server(kwargs, how):
    env = gym.make("IiwaReach-v0", **kwargs)
    env.reset(seed=1)
    rollout(env, random_actions(0, 30))
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert twin.unwrapped.sim.client_id != env.unwrapped.sim.client_id
    actions = random_actions(1, 60)
    ahead = rollout(twin, actions)  # stepping the copy first must not move the original
    np.testing.assert_array_equal(rollout(env, actions), ahead)
    twin.close()  # closing the copy leaves the original running
    assert np.all(np.isfinite(env.step(actions[0])[0]))
    env.close()


def test_an_env_pickled_here_resets_and_steps_in_another_process(tmp_path):
    env = gym.make("IiwaReach-v0", goal_sampling="random")
    env.reset(seed=7)
    rollout(env, random_actions(0, 20))
    (tmp_path / "env.pkl").write_bytes(pickle.dumps(env))
    actions = random_actions(2, 40)
    np.save(tmp_path / "actions.npy", actions)
    expected = rollout(env, actions)
    _, info = env.reset(seed=11)
    env.close()
    script = (
        "import pickle, sys, numpy as np; import iiwa_env\n"
        "folder = sys.argv[1]\n"
        "env = pickle.load(open(folder + '/env.pkl', 'rb'))\n"
        "obs = [env.step(a)[0] for a in np.load(folder + '/actions.npy')]\n"
        "np.save(folder + '/obs.npy', np.array(obs))\n"
        "np.save(folder + '/goals.npy', env.reset(seed=11)[1]['goals'])\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    np.testing.assert_array_equal(np.load(tmp_path / "obs.npy"), expected)
    np.testing.assert_array_equal(np.load(tmp_path / "goals.npy"), info["goals"])


def test_a_copy_of_a_closed_or_unreset_env_is_closed_or_unreset():
    env = gym.make("IiwaReach-v0").unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        copy.deepcopy(env).step(np.zeros(7, dtype=np.float32))
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        copy.deepcopy(env).step(np.zeros(7, dtype=np.float32))


def test_background_damping_beyond_its_stability_bound_is_refused():
    """D = 1000 on every joint: dt max eig(M^-1 D) is about 1100, and the explicit damping would make
    the arm faster; RL_KWARGS' damping (0.79) is accepted."""
    with pytest.raises(ValueError, match=r"stability bound: dt max eig\(M\^-1 D\) = .* below 2"):
        iiwa_env.IiwaReachEnv(background_damping=1000.0)
    with pytest.raises(ValueError, match="background_damping"):
        iiwa_env.IiwaReachEnv(background_damping=[0.0] * 6 + [2.5])  # joint 7: 1109 / (kg m^2) x 2.5 ms
    iiwa_env.IiwaReachEnv(background_damping=iiwa_env.RL_KWARGS["background_damping"]).close()
    # PyBullet's own joint damping (the model-mismatch option) is explicit too, with the same bound:
    # 1e4 N m s/rad drove the joints to PyBullet's 100 rad/s clamp.
    with pytest.raises(ValueError, match=r"joint_damping .* stability bound"):
        iiwa_env.IiwaReachEnv(joint_damping=1e4)
    with pytest.raises(ValueError, match="joint_damping"):
        iiwa_env.IiwaReachEnv(joint_damping=(0.0, 1e4))  # the range's top is what counts
    iiwa_env.IiwaReachEnv(joint_damping=1.0).close()


# Values of every type and range a user might pass; for each argument some must build an env.
ANY_VALUE = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=4),
    st.sampled_from(["480", "2", "fixed", "random", "dense", "sparse", "flat", "goal_dict", "rgb_array", "iiwa14"]),
    st.integers(-5, 5000),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(0.0, 1.0),
    st.complex_numbers(max_magnitude=2.0),
    st.lists(st.floats(0.0, 1.0), min_size=0, max_size=8),
    st.lists(st.text(max_size=2), min_size=7, max_size=7),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
)
ARGUMENTS = [
    "goals",
    "deadlines",
    "goal_sampling",
    "control_freq",
    "gravity_compensation",
    "background_damping",
    "action_scale",
    "obs_mode",
    "obs_error_scale_m",
    "success_tolerance",
    "init_qpos_noise",
    "render_mode",
    "render_width",
    "render_height",
    "terminate_on_violation",
    "payload_mass",
    "joint_damping",
    "joint_friction",
    "obs_noise_std",
    "action_delay",
    "robot",
    "reward_type",
    "effort_weight",
    "precision_weight",
    "precision_scale_m",
    "speed_weight",
    "speed_threshold",
    "limit_weight",
    "limit_margin_rad",
]
VALID_EXAMPLES = {  # one valid value each, mixed in so every argument also builds envs
    "goals": [[0.5, 0.2, 0.8]],
    "deadlines": [0.02, 0.05],
    "goal_sampling": "random",
    "control_freq": 500,
    "gravity_compensation": True,
    "background_damping": 1.0,
    "action_scale": 0.5,
    "obs_mode": "goal_dict",
    "obs_error_scale_m": 0.02,
    "success_tolerance": 0.02,
    "init_qpos_noise": 0.1,
    "render_mode": "rgb_array",
    "render_width": 64,
    "render_height": 48,
    "terminate_on_violation": True,
    "payload_mass": (0.0, 2.0),
    "joint_damping": [0.1] * 7,
    "joint_friction": 0.5,
    "obs_noise_std": 0.001,
    "action_delay": (0, 2),
    "robot": "iiwa14",
    "reward_type": "sparse",
    "effort_weight": 0.1,
    "precision_weight": 1.0,
    "precision_scale_m": 0.02,
    "speed_weight": 2.0,
    "speed_threshold": 0.5,
    "limit_weight": 1.0,
    "limit_margin_rad": 0.2,
}
SHORT = {"goals": [[0.5, 0.2, 0.8], [0.3, 0.5, 0.9]], "deadlines": [0.02, 0.04]}


@pytest.mark.parametrize("name", ARGUMENTS)
def test_every_constructor_argument_works_or_is_a_value_error_naming_it(name):
    outcomes = {"built": 0, "rejected": 0}

    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(value=ANY_VALUE)
    @example(value=VALID_EXAMPLES[name])
    def check(value):
        kwargs = {**SHORT, name: value}
        if name == "goals" and isinstance(value, list) and len(value) == 1:
            kwargs["deadlines"] = [0.02]
        try:
            env = iiwa_env.IiwaReachEnv(**kwargs)
        except ValueError as error:
            assert name in str(error) or name.split("_")[0] in str(error), (name, value, str(error))
            outcomes["rejected"] += 1
            return
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        for _ in range(3):
            obs, reward, *_ = env.step(np.zeros(7, dtype=np.float32))
        assert np.isfinite(reward) and np.all(np.isfinite(gym.spaces.flatten(env.observation_space, obs)))
        if env.render_mode == "rgb_array":
            assert env.render().shape == (env.render_height, env.render_width, 3)
        env.close()
        outcomes["built"] += 1

    check()
    assert outcomes["built"] >= 1 and outcomes["rejected"] >= 5, outcomes


@pytest.mark.parametrize(
    "action",
    [
        np.full(7, 0.1 + 0.1j),
        ["0.1"] * 7,
        [True] * 7,
        [[0.1] * 7],
        "0.1",
        None,
    ],
)
def test_actions_that_are_not_real_numbers_are_value_errors_and_change_nothing(action):
    env = gym.make("IiwaReach-v0").unwrapped
    env.reset(seed=0)
    q = env.qpos
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    np.testing.assert_array_equal(env.qpos, q)
    env.close()


@pytest.mark.parametrize(("width", "height"), [(100_000, 100_000), (0, 10), (1.5, 10), ("480", 360)])
def test_frame_sizes_beyond_the_bounds_are_value_errors(width, height):
    with pytest.raises(ValueError, match=r"render_width|render_height"):
        iiwa_env.IiwaReachEnv(render_mode="rgb_array", render_width=width, render_height=height)


def test_robot_names_come_from_the_catalogue():
    with pytest.raises(ValueError, match=r"robot must be .*'iiwa14'"):
        iiwa_env.IiwaReachEnv(robot="iiwa")
    iiwa_env.IiwaReachEnv(robot="iiwa14").close()


def test_long_deadlines_run_to_the_last_one_and_a_short_time_limit_is_refused():
    env = gym.make("IiwaReach-v0", deadlines=[0.5, 12.0], control_freq=100)
    env.reset(seed=0)
    steps, truncated, info = 0, False, {}
    while not truncated:
        *_, truncated, info = env.step(np.zeros(7, dtype=np.float32))
        steps += 1
    assert steps == 1200 and info["time_s"] == pytest.approx(12.0) and "is_success" in info
    env.close()
    cut = gym.make("IiwaReach-v0", deadlines=[0.5, 12.0], control_freq=100, max_episode_steps=1000)
    with pytest.raises(ValueError, match=r"truncated at t = 10\.000 s, before its last deadline 12 s"):
        run_episode(cut, make_policy("joint_pd_ik", cut), seed=0)
    cut.close()


def test_compute_reward_gives_back_the_step_reward_to_the_bit_near_the_goal():
    """With the precision term active (distance within a few scales of the goal) at most steps. The
    deadlines leave the arm time to follow its plan (at 0.3 / 0.6 s every law missed by 17-28 mm and how many
    steps came within 3 cm depended on how the controller failed: 311 of 600, then 253 after a posture change)."""
    goals = [P_START + np.array([0.03, 0.0, -0.02]), P_START + np.array([0.0, 0.03, -0.03])]
    env = gym.make(
        "IiwaReach-v0",
        goals=goals,
        deadlines=[1.0, 2.0],
        obs_mode="goal_dict",
        precision_weight=1.0,
        precision_scale_m=0.01,
        effort_weight=0.01,
        speed_weight=1.0,
        speed_threshold=0.01,
    )
    policy = make_policy("impedance", env)
    obs, info = env.reset(seed=0)
    policy.reset(obs, info)
    near, done = 0, False
    while not done:
        desired = obs["desired_goal"]  # the goal of this step, as HER pairs it with the next achieved goal
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
        again = env.unwrapped.compute_reward(obs["achieved_goal"], desired, info)
        assert again == reward, (again, reward)
        near += info["distance"] < 0.03
    assert near >= 1000  # most of the 2000 steps within 3 cm, where exp(-d / 1 cm) matters


def run_cli(script: str, home: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / script), *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={"PATH": "/usr/bin:/bin", "HOME": str(home)},  # no DISPLAY; caches (matplotlib) go to home
    )


@pytest.mark.parametrize(
    ("script", "args", "message"),
    [
        ("evaluate.py", ["--env-kwargs", json.dumps({"render_mode": "human"})], "display"),
        ("evaluate.py", ["--seed", "-1"], "--seed"),
        ("evaluate.py", ["--out", "/proc/no/such/folder", "--episodes", "1"], "cannot create the output folder"),
        ("train.py", ["--env-kwargs", json.dumps({"render_mode": "human"})], "display"),
        ("train.py", ["--n-envs", "0"], "--n-envs"),
        ("train.py", ["--threads", "0"], "--threads"),
        ("train.py", ["--timesteps", "-5"], "--timesteps"),
    ],
)
def test_command_lines_answer_bad_input_with_one_line(script, args, message, tmp_path):
    done = run_cli(script, tmp_path, *args)
    assert done.returncode == 2, done.stderr
    # pybullet prints its build-time banner to stderr when imported; every other line is ours.
    lines = [line for line in done.stderr.strip().splitlines() if not line.startswith("pybullet build time")]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in done.stderr, done.stderr
