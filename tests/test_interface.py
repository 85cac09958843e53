"""ObsLayout and Actuation: round trips, the documented table, and that nobody else slices observations."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import iiwa_env
from iiwa_env.actuation import Actuation
from iiwa_env.observation import ObsLayout, saturated_error
from iiwa_env.robots import IIWA14, RobotModel

ROOT = Path(__file__).resolve().parents[1]


def random_state(rng: np.random.Generator, n: int) -> dict:
    return {
        "q": rng.uniform(-2, 2, n).tolist(),
        "dq": rng.uniform(-5, 5, n).tolist(),
        "p_world_ee": rng.uniform(-1, 1, 3).tolist(),
        "p_world_goal": rng.uniform(-1, 1, 3).tolist(),
        "time_left_s": float(rng.uniform(0, 5)),
    }


@pytest.mark.parametrize("n_joints", [6, 7])
@pytest.mark.parametrize("n_goals", [1, 2, 3])
@pytest.mark.parametrize("error_scale_m", [None, 0.01])
def test_unpack_inverts_pack_for_any_joint_and_goal_count(n_joints, n_goals, error_scale_m):
    layout = ObsLayout(n_joints, n_goals, horizon_s=5.0 * n_goals, error_scale_m=error_scale_m)
    rng = np.random.default_rng(n_joints * 10 + n_goals)
    for goal_index in range(n_goals):
        state = random_state(rng, n_joints)
        obs = layout.pack(**state, goal_index=goal_index)
        assert obs.shape == (layout.size,) == (2 * n_joints + 11 + (0 if error_scale_m is None else 3),)
        assert layout.space(100.0).contains(obs)
        parts = layout.unpack(obs)
        f32 = np.float32
        np.testing.assert_array_equal(parts.q, np.array(state["q"], f32))
        np.testing.assert_array_equal(parts.dq, np.array(state["dq"], f32))
        np.testing.assert_array_equal(parts.p_world_ee, np.array(state["p_world_ee"], f32))
        np.testing.assert_array_equal(parts.p_world_goal, np.array(state["p_world_goal"], f32))
        error = np.subtract(state["p_world_goal"], state["p_world_ee"])
        np.testing.assert_allclose(parts.e_world_goal, error, atol=1e-6)
        assert parts.time_left_s == pytest.approx(state["time_left_s"], rel=1e-6)
        assert parts.goal_index == goal_index
        assert layout.clock(obs) == (parts.time_left_s, goal_index)
        if error_scale_m is None:
            assert parts.error_features is None
        else:
            np.testing.assert_allclose(parts.error_features, error / (np.linalg.norm(error) + 0.01), rtol=1e-5)
        # The goal-dict form holds the same state.
        dict_layout = ObsLayout(n_joints, n_goals, 5.0 * n_goals, mode="goal_dict")
        plain = ObsLayout(n_joints, n_goals, 5.0 * n_goals).pack(**state, goal_index=goal_index)
        as_dict = dict_layout.to_goal_dict(plain)
        assert dict_layout.space(100.0).contains(as_dict)
        dict_parts = dict_layout.unpack(as_dict)
        for name in ("q", "dq", "p_world_ee", "p_world_goal", "time_left_s", "goal_index"):
            np.testing.assert_array_equal(getattr(dict_parts, name), getattr(parts, name))
        assert dict_layout.clock(as_dict) == (parts.time_left_s, goal_index)
        q, dq = dict_layout.joint_state(as_dict)
        np.testing.assert_array_equal(q, parts.q)
        np.testing.assert_array_equal(dq, parts.dq)


def test_the_layout_is_the_documented_table_for_the_iiwa():
    """The README's index table, checked here once (the only place outside the layout that may)."""
    layout = ObsLayout(7, 2, 10.0, error_scale_m=0.01)
    assert (layout.q, layout.dq, layout.p_world_ee) == (slice(0, 7), slice(7, 14), slice(14, 17))
    assert (layout.p_world_goal, layout.e_world_goal) == (slice(17, 20), slice(20, 23))
    assert (layout.time_left_s, layout.goal_index, layout.error_features) == (23, 24, slice(25, 28))
    assert layout.size == 28 and ObsLayout(7, 2, 10.0).size == 25


def test_with_error_features_equals_the_featured_layouts_pack():
    """Equal to float32 rounding: the appended features start from the observation's float32 goal
    error, the env's from the float64 one."""
    plain, featured = ObsLayout(7, 2, 10.0), ObsLayout(7, 2, 10.0, error_scale_m=0.02)
    state = random_state(np.random.default_rng(3), 7)
    appended = plain.with_error_features(plain.pack(**state, goal_index=1), 0.02)
    packed = featured.pack(**state, goal_index=1)
    np.testing.assert_array_equal(appended[: plain.size], packed[: plain.size])
    np.testing.assert_allclose(appended, packed, rtol=1e-6, atol=1e-7)
    with pytest.raises(ValueError, match="without error features"):
        featured.with_error_features(featured.pack(**state, goal_index=1), 0.02)


def test_saved_layout_round_trips():
    layout = ObsLayout(6, 3, 12.0, error_scale_m=0.01)
    assert ObsLayout.from_dict(layout.to_dict()) == layout


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_joints": 0}, "n_joints"),
        ({"n_goals": 1.5}, "n_goals"),
        ({"mode": "dict"}, "obs_mode"),
        ({"error_scale_m": -1.0}, "obs_error_scale_m"),
        ({"error_scale_m": 0.01, "mode": "goal_dict"}, "obs_mode='flat'"),
    ],
)
def test_invalid_layouts_are_value_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ObsLayout(**{"n_joints": 7, "n_goals": 2, "horizon_s": 10.0, **kwargs})


def test_env_observations_unpack_to_its_true_state():
    env = gym.make("IiwaReachRL-v0").unwrapped
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
    parts = env.obs_layout.unpack(obs)
    np.testing.assert_allclose(parts.q, env.qpos, atol=1e-6)
    np.testing.assert_allclose(parts.dq, env.qvel, atol=1e-5)
    np.testing.assert_allclose(parts.p_world_ee, env.model.fk(env.qpos), atol=1e-6)
    dx, dy, dz = (env.task.goals[0] - env.model.fk(env.qpos)).tolist()
    np.testing.assert_allclose(parts.error_features, saturated_error(dx, dy, dz, 0.01), rtol=1e-5)
    env.close()


OBS_INDEXING = re.compile(r"(?<![\w.])(obs\w*|flat\w*|observation)\[\s*(-?\d|:|\w+\s*[-+*]|2 \* n)")
"""Indexing an observation-like name with a number, a slice or index arithmetic."""


def test_no_module_but_the_layout_slices_observations_by_index():
    allowed = {ROOT / "iiwa_env" / "observation.py", Path(__file__).resolve()}
    offenders = []
    for path in sorted(ROOT.glob("**/*.py")):
        if {".venv", "build"} & set(path.relative_to(ROOT).parts) or path in allowed:  # build/: a wheel's copy
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if OBS_INDEXING.search(line):
                offenders.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not offenders, "\n".join(offenders)
    # The check itself catches the forms it is for.
    for bad in ("q = obs[:7]", "x = flat[-1]", "e = obs[2 * n + 6 : 2 * n + 9]", "obs_flat[n + 1]"):
        assert OBS_INDEXING.search(bad), bad
    assert not OBS_INDEXING.search('obs["observation"]') and not OBS_INDEXING.search("m.flat[::8] += 1")


# ------------------------------------------------------------------------------------ Actuation
@pytest.fixture(scope="module")
def iiwa() -> RobotModel:
    return RobotModel(IIWA14)


def rl_actuation(model: RobotModel) -> Actuation:
    return Actuation(model, iiwa_env.RL_KWARGS["action_scale"], True, iiwa_env.RL_KWARGS["background_damping"])


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), background=st.booleans())
def test_action_inverts_torque_within_the_action_range(seed, background):
    model = RobotModel(IIWA14)
    actuation = rl_actuation(model) if background else Actuation(model, 0.5)
    rng = np.random.default_rng(seed)
    q, dq = rng.uniform(-1.5, 1.5, 7), rng.uniform(-1, 1, 7)
    action = rng.uniform(-1, 1, 7)
    tau = actuation.torque(action, q, dq)
    inside = np.all(np.abs(tau) < actuation.tau_max_nm)  # not clipped at the torque limits
    if inside:
        np.testing.assert_allclose(actuation.action(tau, q, dq), action, atol=1e-6)
    # Forward, checked against the formula written out here: clip(a s tau_max + g - D dq).
    g = model.gravity(q) if background else 0.0
    damping = np.asarray(iiwa_env.RL_KWARGS["background_damping"]) if background else 0.0
    expected = np.clip(action * actuation.tau_per_action_nm + g - damping * dq, -320, 320)
    np.testing.assert_allclose(tau, np.clip(expected, -actuation.tau_max_nm, actuation.tau_max_nm), atol=1e-9)


def test_action_is_clipped_to_the_range_and_torque_to_the_limits(iiwa):
    actuation = rl_actuation(iiwa)
    q = dq = np.zeros(7)
    action = actuation.action(np.full(7, 1e4), q, dq)
    assert action.dtype == np.float32 and np.all(action == 1.0)
    np.testing.assert_array_equal(actuation.torque(np.full(7, 50.0), q, dq), actuation.torque(np.ones(7), q, dq))
    assert np.all(np.abs(Actuation(iiwa).torque(np.ones(7), q, dq)) <= iiwa.spec.torque_limits)


def test_the_env_applies_what_its_actuation_computes(iiwa):
    env = gym.make("IiwaReachRL-v0", control_freq=1000).unwrapped
    env.reset(seed=0)
    q, dq = env.qpos, env.qvel
    action = np.full(7, 0.3, dtype=np.float32)
    *_, info = env.step(action)
    np.testing.assert_array_equal(info["tau"], env.actuation.torque(action, q, dq))
    env.close()


def test_saved_actuation_round_trips_and_refuses_another_arm(iiwa):
    actuation = rl_actuation(iiwa)
    again = Actuation.from_dict(actuation.to_dict(), iiwa)
    assert again == actuation and again != Actuation(iiwa)
    saved = {**actuation.to_dict(), "tau_max_nm": [100.0] * 7}
    with pytest.raises(ValueError, match="torque limits"):
        Actuation.from_dict(saved, iiwa)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"action_scale": 0.0}, "action_scale"),
        ({"action_scale": [0.5] * 3}, "action_scale"),
        ({"background_damping_nms": -1.0}, "background_damping"),
        ({"gravity_compensation": 1}, "gravity_compensation"),
    ],
)
def test_invalid_actuations_are_value_errors(iiwa, kwargs, message):
    with pytest.raises(ValueError, match=message):
        Actuation(iiwa, **kwargs)


def test_rl_kwargs_cannot_be_edited():
    with pytest.raises(TypeError):
        iiwa_env.RL_KWARGS["control_freq"] = 1000  # type: ignore[index]
    assert gym.make("IiwaReachRL-v0").unwrapped.dt == 0.01
