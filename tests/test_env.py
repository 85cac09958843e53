"""IiwaReach-v0 through Gymnasium: API checkers, seeding, spaces, reward, success, rendering, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import iiwa_env
from iiwa_env.actuation import Actuation
from iiwa_env.robots import IIWA14, REPORT_GOALS_M, RobotModel

OBS_MODES = ("flat", "goal_dict")


def obs_kwargs(obs_mode: str) -> dict:
    """IiwaReachRL-v0 appends error features, which only the flat mode has."""
    return {"obs_mode": obs_mode} if obs_mode == "flat" else {"obs_mode": obs_mode, "obs_error_scale_m": None}


@pytest.mark.parametrize("env_id", iiwa_env.ENV_IDS)
@pytest.mark.parametrize("obs_mode", OBS_MODES)
def test_gymnasium_check_env(env_id, obs_mode):
    env = gym.make(env_id, **obs_kwargs(obs_mode))
    # The render check would open every declared mode, "human" included, which needs a display;
    # rendering is tested below instead.
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", iiwa_env.ENV_IDS)
@pytest.mark.parametrize("obs_mode", OBS_MODES)
@pytest.mark.parametrize("reward_type", ["dense", "sparse"])
def test_sb3_check_env(env_id, obs_mode, reward_type):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id, **obs_kwargs(obs_mode), reward_type=reward_type, effort_weight=0.01)
    sb3_checker.check_env(env.unwrapped, warn=True)
    env.close()


def test_registered_defaults_are_the_report_task(make_env):
    env = make_env()
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(info["goals"], REPORT_GOALS_M)
    np.testing.assert_allclose(info["deadlines"], [5.0, 10.0])
    assert env.dt == 0.001 and env.max_episode_steps == 10_000
    assert gym.spec("IiwaReach-v0").max_episode_steps is None  # the env ends itself at its last deadline
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
    assert obs.shape == (25,) and obs.dtype == np.float32
    parts = env.obs_layout.unpack(obs)
    np.testing.assert_array_equal(np.concatenate([parts.q, parts.dq]), 0.0)
    np.testing.assert_allclose(parts.p_world_ee, [0.0, 0.0, 1.261], atol=1e-6)
    np.testing.assert_allclose(parts.p_world_goal, REPORT_GOALS_M[0], atol=1e-6)
    np.testing.assert_allclose(parts.e_world_goal, np.subtract(REPORT_GOALS_M[0], [0, 0, 1.261]), atol=1e-6)
    assert parts.time_left_s == pytest.approx(5.0) and parts.goal_index == 0 and parts.error_features is None


def run_actions(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    rewards = []
    for action in actions:
        obs, reward, *_ = env.step(action)
        trace.append(obs)
        rewards.append(reward)
    return np.array(trace), np.array(rewards)


def test_same_seed_same_actions_bit_identical(make_env):
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (300, 7)).astype(np.float32)
    kwargs = {"goal_sampling": "random", "init_qpos_noise": 0.1}
    obs_a, rew_a = run_actions(make_env(**kwargs), actions, seed=42)
    obs_b, rew_b = run_actions(make_env(**kwargs), actions, seed=42)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_c, _ = run_actions(make_env(**kwargs), actions, seed=43)
    assert not np.array_equal(obs_a, obs_c)


def test_random_goals_differ_by_seed_are_reproducible_and_reachable(make_env, model):
    env = make_env(goal_sampling="random")
    goals = [env.reset(seed=s)[1]["goals"] for s in range(20)]
    again = [env.reset(seed=s)[1]["goals"] for s in range(20)]
    np.testing.assert_array_equal(goals, again)
    assert len({g.tobytes() for g in goals}) == 20
    shoulder = env.task.sphere.p_world_centre
    for pair in goals:
        assert pair.shape == (2, 3)
        radius = np.linalg.norm(pair - shoulder, axis=1)
        assert np.all(radius <= env.task.sphere.radius_m)


def test_init_qpos_noise_bounds_start_state(make_env):
    env = make_env(init_qpos_noise=0.2)
    obs, _ = env.reset(seed=1)
    parts = env.obs_layout.unpack(obs)
    assert 0 < np.max(np.abs(parts.q)) <= 0.2
    np.testing.assert_array_equal(parts.dq, 0.0)


def test_random_goals_of_a_seed_do_not_depend_on_the_start_noise(make_env):
    """The start noise is drawn from the env's generator before the goals, also when it is 0: the goals
    of a seed stay those of every earlier release (a start without the draw shifted every random goal)."""
    quiet, noisy = make_env(goal_sampling="random"), make_env(goal_sampling="random", init_qpos_noise=1e-9)
    for seed in (0, 7, 1000):
        goals_quiet = quiet.reset(seed=seed)[1]["goals"]
        goals_noisy = noisy.reset(seed=seed)[1]["goals"]
        np.testing.assert_allclose(goals_quiet, goals_noisy, atol=1e-6)  # 1e-9 rad moves the first goal's cone only


def test_dense_reward_terms_sum_to_reward_and_match_distance(make_env):
    env = make_env(effort_weight=0.5, precision_weight=2.0, precision_scale_m=0.05)
    env.reset(seed=0)
    action = np.full(7, 0.3, dtype=np.float32)
    _, reward, terminated, truncated, info = env.step(action)
    assert not terminated and not truncated
    assert reward == info["reward_distance"] + info["reward_effort"] + info["reward_precision"]
    assert info["reward_distance"] == -info["distance"]
    assert info["reward_effort"] == pytest.approx(-0.5 * 0.09)
    assert info["reward_precision"] == pytest.approx(-2.0 * (1.0 - np.exp(-info["distance"] / 0.05)))
    np.testing.assert_allclose(info["distance"], np.linalg.norm(info["ee_pos"] - REPORT_GOALS_M[0]), atol=1e-6)
    np.testing.assert_allclose(info["tau"], 0.3 * iiwa_env.IIWA14.torque_limits)


def test_speed_term_penalises_each_joint_above_its_threshold(make_env):
    """reward_speed = -w * sum(max(0, |dq| / limit - threshold)), recomputed here from the env's
    joint speeds and the datasheet limits: zero while the arm is slow, negative once it is fast."""
    env = make_env(gravity_compensation=True, speed_weight=3.0, speed_threshold=0.5)
    env.reset(seed=0)
    limits = iiwa_env.IIWA14.velocity_limits
    action = np.array([0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)  # tip the shoulder
    terms_seen = []
    for _ in range(500):
        _, reward, _, _, info = env.step(action)
        expected = -3.0 * np.sum(np.maximum(np.abs(env.qvel) / limits - 0.5, 0.0))
        assert info["reward_speed"] == pytest.approx(expected, rel=1e-12, abs=0.0)
        terms = ("reward_distance", "reward_effort", "reward_precision", "reward_speed")
        assert reward == sum(info[term] for term in terms)
        terms_seen.append(info["reward_speed"])
    assert terms_seen[0] == 0.0  # 1 ms after rest the joint is far below half its limit
    assert min(terms_seen) < -0.5  # 32 N m on the shoulder passes 0.5 of its limit within 0.5 s
    default = make_env(gravity_compensation=True)  # weight 0 by default: the term is 0.0 even when fast
    default.reset(seed=0)
    for _ in range(500):
        _, _, _, _, info = default.step(action)
    assert info["reward_speed"] == 0.0 and abs(default.qvel[1]) > 0.5 * limits[1]


def test_limit_term_penalises_each_joint_within_its_margin_of_a_position_limit(make_env):
    """reward_limit = -w * sum(max(0, 1 - c / margin)), c each joint's distance to its nearer limit,
    recomputed from the env's joint positions and the datasheet ranges as joint 4 is driven into its stop."""
    env = make_env(gravity_compensation=True, limit_weight=2.0, limit_margin_rad=0.3)
    env.reset(seed=0)
    lower, upper = iiwa_env.IIWA14.position_limits
    action = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0], dtype=np.float32)
    seen = []
    for _ in range(3000):
        _, reward, _, _, info = env.step(action)
        clearance = np.minimum(env.qpos - lower, upper - env.qpos)
        expected = -2.0 * np.sum(np.maximum(1.0 - clearance / 0.3, 0.0))
        assert info["reward_limit"] == pytest.approx(expected, rel=1e-12, abs=1e-15)
        terms = ("reward_distance", "reward_effort", "reward_precision", "reward_speed", "reward_limit")
        assert reward == sum(info[term] for term in terms)
        seen.append(info["reward_limit"])
    assert seen[0] == 0.0  # q = 0 is far from every limit
    assert min(seen) < -1.5 and info["joints_at_position_limit"][3]  # joint 4 reached its stop
    default = make_env()  # weight 0 by default: no limit term at all, the reward as before
    default.reset(seed=0)
    assert "reward_limit" not in default.step(np.zeros(7, dtype=np.float32))[4]


def test_the_reciprocal_limit_term_is_a_barrier_that_prices_a_stop_far_above_a_missed_goal(make_env):
    """limit_shape="reciprocal": -w * sum(max(0, margin / max(c, 1e-3) - 1)), recomputed from the joint
    positions and datasheet ranges as joint 4 is driven into its stop; at the stop it costs about 173 w per
    step where the linear term costs w."""
    env = make_env(gravity_compensation=True, limit_weight=0.2, limit_margin_rad=0.1745, limit_shape="reciprocal")
    env.reset(seed=0)
    lower, upper = iiwa_env.IIWA14.position_limits
    action = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0], dtype=np.float32)
    seen = []
    for _ in range(3000):
        *_, info = env.step(action)
        clearance = np.maximum(np.minimum(env.qpos - lower, upper - env.qpos), 1e-3)
        expected = -0.2 * np.sum(np.maximum(0.1745 / clearance - 1.0, 0.0))
        assert info["reward_limit"] == pytest.approx(expected, rel=1e-12, abs=1e-15)
        seen.append(info["reward_limit"])
    assert seen[0] == 0.0 and info["joints_at_position_limit"][3]
    assert min(seen) < -0.2 * 150  # at the stop: margin / 1e-3 - 1 = 173.5 per joint
    assert any(-0.2 < s < 0.0 for s in seen)  # and gently at the edge of the margin
    with pytest.raises(ValueError, match="limit_shape"):
        make_env(limit_weight=1.0, limit_shape="quadratic")


def test_sparse_reward_is_minus_one_outside_tolerance(make_env):
    env = make_env(reward_type="sparse")
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(7, dtype=np.float32))
    assert reward == -1.0 and info["reward_sparse"] == -1.0


def test_goal_dict_compute_reward_is_batched_and_reproduces_step_reward(make_env):
    env = make_env(
        obs_mode="goal_dict",
        effort_weight=0.2,
        precision_weight=1.0,
        speed_weight=2.0,
        speed_threshold=0.01,
        limit_weight=1.0,
        limit_margin_rad=3.0,
    )
    obs, _ = env.reset(seed=0)
    achieved, desired, infos, rewards = [], [], [], []
    for _ in range(5):
        previous_goal = obs["desired_goal"]
        obs, reward, _, _, info = env.step(env.action_space.sample())
        achieved.append(obs["achieved_goal"])
        desired.append(previous_goal)
        infos.append(info)
        rewards.append(reward)
    batch = env.compute_reward(np.array(achieved), np.array(desired), infos)
    assert batch.shape == (5,)
    np.testing.assert_array_equal(batch, rewards)
    assert all(info["reward_speed"] < 0.0 for info in infos[1:])  # the speed term is in the sum
    assert all(info["reward_limit"] < 0.0 for info in infos)  # and the limit term (3 rad margin: always on)
    assert not hasattr(make_env(), "compute_reward")


def test_clipped_actions_are_flagged_and_saturate(make_env):
    env = make_env()
    env.reset(seed=0)
    action = np.array([2.0, -3.0, 0.5, 0.0, 0.0, 0.0, 1.0], dtype=np.float32)
    *_, info = env.step(action)
    np.testing.assert_array_equal(info["torque_clipped"], [True, True, False, False, False, False, False])
    np.testing.assert_allclose(info["tau"][:3], [320.0, -320.0, 88.0])


@pytest.mark.parametrize(
    "action",
    [np.zeros(7), np.eye(7)[2], np.full(7, 0.9), -np.full(7, 1.0)],
    ids=["zero", "unit-norm", "in-range-norm-above-1", "all-at-limit"],
)
def test_in_range_actions_are_applied_unclipped_and_not_flagged(make_env, action):
    """In-range actions take the env's no-clip path (|a| <= 1) or the clip path (|a| > 1) alike."""
    env = make_env()
    env.reset(seed=0)
    *_, info = env.step(action.astype(np.float32))
    assert not info["torque_clipped"].any()
    np.testing.assert_allclose(info["tau"], action * iiwa_env.IIWA14.torque_limits)


def test_the_action_check_is_numpys_clip_or_a_value_error_on_any_floats():
    """`checked_action` against np.clip on drawn float64 actions: in range, beyond it, huge (whose sum
    overflows), NaN and inf. The clipped values and flags equal the reference's, non-finite actions are a
    ValueError, and each kind of input is drawn often (a run of one kind would prove little)."""
    actuation = Actuation(RobotModel(IIWA14))
    seen = {"in range": 0, "clipped": 0, "overflowing sum": 0, "not finite": 0}
    values = st.floats(-1.0, 1.0) | st.floats(-3.0, 3.0) | st.sampled_from([1e308, -1e308, np.nan, np.inf, -1.0, 1.0])

    @settings(max_examples=300, deadline=None)
    @given(action=arrays(np.float64, 7, elements=values))
    def check(action):
        if not np.all(np.isfinite(action)):
            seen["not finite"] += 1
            with pytest.raises(ValueError, match="NaN or inf"):
                actuation.checked_action(action)
            return
        clipped, flags = actuation.checked_action(action)
        reference = np.clip(action, -1.0, 1.0)
        assert clipped.dtype == np.float64 and np.array_equal(clipped, reference)
        assert np.array_equal(flags, reference != action)
        seen["clipped" if flags.any() else "in range"] += 1
        seen["overflowing sum"] += bool(not np.isfinite(sum(action.tolist())))

    check()
    assert min(seen.values()) >= 10, seen


def test_action_scale_scales_the_commanded_torque(make_env):
    env = make_env(action_scale=0.25)
    env.reset(seed=0)
    *_, info = env.step(np.full(7, 0.5, dtype=np.float32))
    np.testing.assert_allclose(info["tau"], 0.125 * iiwa_env.IIWA14.torque_limits)
    np.testing.assert_allclose(env.actuation.tau_per_action_nm, 0.25 * iiwa_env.IIWA14.torque_limits)


def test_gravity_compensation_option_holds_the_arm(make_env):
    env = make_env(gravity_compensation=True, init_qpos_noise=0.5)
    obs0, _ = env.reset(seed=3)
    for _ in range(2000):
        obs, *_ = env.step(np.zeros(7, dtype=np.float32))
    q0 = env.obs_layout.unpack(obs0).q
    np.testing.assert_allclose(env.obs_layout.unpack(obs).q, q0, atol=1e-6)
    fallen = make_env(init_qpos_noise=0.5)
    fallen.reset(seed=3)
    for _ in range(200):
        obs, *_ = fallen.step(np.zeros(7, dtype=np.float32))
    assert np.max(np.abs(fallen.obs_layout.unpack(obs).q - q0)) > 1e-2


def test_background_damping_and_gravity_one_step_match_pinocchio_aba(make_env):
    """From a moving state, one 1 kHz step gives dq1 = dq0 + dt * aba(q0, dq0, tau + g(q0) - D dq0)."""
    damping_nms = np.array(iiwa_env.RL_KWARGS["background_damping"])
    env = make_env(gravity_compensation=True, background_damping=damping_nms, init_qpos_noise=0.3)
    env.reset(seed=1)
    action = np.array([0.05, -0.04, 0.03, 0.05, -0.02, 0.02, 0.01], dtype=np.float32)
    for _ in range(20):
        env.step(action)
    q0, dq0 = env.qpos, env.qvel
    assert np.max(np.abs(dq0)) > 0.05  # moving, so the damping term matters
    _, _, _, _, info = env.step(action)
    tau_nm = action.astype(np.float64) * iiwa_env.IIWA14.torque_limits + env.model.gravity(q0) - damping_nms * dq0
    np.testing.assert_allclose(info["tau"], tau_nm, atol=1e-9)
    np.testing.assert_allclose((env.qvel - dq0) / 1e-3, env.model.aba(q0, dq0, tau_nm), atol=1e-6)
    np.testing.assert_allclose(env.actuation.background_damping_nms, damping_nms)


def test_background_damping_settles_a_held_torque_to_tau_over_d(make_env):
    damping_nms = iiwa_env.RL_KWARGS["background_damping"]
    env = make_env(gravity_compensation=True, background_damping=damping_nms)
    env.reset(seed=0)
    action = np.zeros(7, dtype=np.float32)
    action[3] = 0.02  # 3.52 N m on joint 4 (the elbow): settles near 3.52 N m / D_4
    for _ in range(100):
        env.step(action)
    assert env.qvel[3] == pytest.approx(3.52 / damping_nms[3], rel=0.1)


def test_control_freq_100hz_equals_ten_1khz_steps_with_the_same_action(make_env):
    actions = np.random.default_rng(9).uniform(-0.2, 0.2, (30, 7)).astype(np.float32)
    slow, fast = make_env(control_freq=100), make_env()
    slow.reset(seed=0)
    fast.reset(seed=0)
    for action in actions:
        obs_slow, *_ = slow.step(action)
        for _ in range(10):
            obs_fast, *_ = fast.step(action)
        parts_slow, parts_fast = slow.obs_layout.unpack(obs_slow), fast.obs_layout.unpack(obs_fast)
        for part in ("q", "dq", "p_world_ee"):  # the clock parts differ: other deadlines in steps
            np.testing.assert_array_equal(getattr(parts_slow, part), getattr(parts_fast, part))


def test_control_freq_holds_action_over_substeps(make_env):
    env = make_env(control_freq=100, deadlines=[0.5, 1.0])
    assert env.dt == 0.01 and env.max_episode_steps == 100
    obs, _ = env.reset(seed=0)
    assert env.obs_layout.unpack(obs).time_left_s == pytest.approx(0.5)
    _, _, _, _, info = env.step(np.zeros(7, dtype=np.float32))
    assert info["time_s"] == pytest.approx(0.01)


def hold_still_episode(env):
    """Gravity compensation and zero action: the arm stays at q = 0, a hand-made trajectory."""
    env.reset(seed=0)
    truncated, steps = False, 0
    while not truncated:
        _, _, terminated, truncated, info = env.step(np.zeros(7, dtype=np.float32))
        assert not terminated
        steps += 1
        if not truncated:
            assert "is_success" not in info
    return steps, info


def test_is_success_on_hand_made_trajectories(make_env):
    p_start = np.array([0.0, 0.0, 1.261])
    reached = make_env(goals=[p_start, p_start - [0, 0, 0.005]], deadlines=[0.2, 0.4], gravity_compensation=True)
    steps, info = hold_still_episode(reached)
    assert steps == 400
    np.testing.assert_allclose(info["deadline_errors"], [0.0, 0.005], atol=1e-6)
    assert info["is_success"] is True
    missed = make_env(goals=[p_start, p_start - [0, 0, 0.02]], deadlines=[0.2, 0.4], gravity_compensation=True)
    _, info = hold_still_episode(missed)
    np.testing.assert_allclose(info["deadline_errors"], [0.0, 0.02], atol=1e-6)
    assert info["is_success"] is False


def test_active_goal_switches_after_first_deadline(make_env):
    env = make_env(deadlines=[0.003, 0.006])
    env.reset(seed=0)
    indices, obs_goal = [], []
    for _ in range(6):
        obs, _, _, _, info = env.step(np.zeros(7, dtype=np.float32))
        indices.append(info["goal_index"])
        obs_goal.append(env.obs_layout.unpack(obs).goal_index)
    assert indices == [0, 0, 0, 1, 1, 1]
    assert obs_goal == [0, 0, 1, 1, 1, 1]
    assert len(info["deadline_errors"]) == 2
    # Infos keep the deadline errors the success is judged on: a user cannot change them.
    with pytest.raises(ValueError, match="read-only"):
        info["deadline_errors"][0] = 0.0


def test_rgb_render_is_a_non_blank_frame_with_goals(make_env):
    env = make_env(render_mode="rgb_array", render_width=160, render_height=120)
    env.reset(seed=0)
    env_render_passive_checker(env)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 10
    red, green, blue = (frame[..., c].astype(int) for c in range(3))
    pink = (red > 1.5 * green) & (blue > 1.3 * green) & (red > blue)  # goal 1's marker, shaded
    yellow = (red > 2 * blue + 50) & (green > 2 * blue + 50)  # goal 2's marker
    assert pink.sum() > 5 and yellow.sum() > 3
    assert env.sim.count_bodies() == 3
    env.reset(seed=1)
    assert env.sim.count_bodies() == 3  # markers are reused, not re-created


def test_human_render_without_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="display"):
        gym.make("IiwaReach-v0", render_mode="human")


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros(6), "shape"),
        (np.zeros((7, 1)), "shape"),
        (np.array([0, 0, np.nan, 0, 0, 0, 0]), "NaN or inf"),
        (np.array([0, 0, 0, np.inf, 0, 0, 0]), "NaN or inf"),
        ("not an action", "array"),
    ],
)
def test_bad_action_is_a_value_error_and_leaves_state_untouched(make_env, action, message):
    env = make_env()
    env.reset(seed=0)
    env.step(np.full(7, 0.2, dtype=np.float32))
    q_before, dq_before = env.sim.joint_state()
    with pytest.raises(ValueError, match=message):
        env.step(action)
    q_after, dq_after = env.sim.joint_state()
    np.testing.assert_array_equal(q_before, q_after)
    np.testing.assert_array_equal(dq_before, dq_after)
    obs, *_ = env.step(np.zeros(7, dtype=np.float32))  # still usable
    assert np.all(np.isfinite(obs))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"goals": [[2.0, 0.0, 0.5], [0.3, 0.5, 0.9]]}, "out of reach"),
        ({"control_freq": 300}, "divisor"),
        ({"control_freq": 0}, "divisor"),
        ({"control_freq": 100.5}, "integer"),
        ({"deadlines": [5.0, 5.0]}, "strictly increasing"),
        ({"deadlines": [5.0]}, "one entry per goal"),
        ({"goals": [[0.5, 0.0]]}, "shape"),
        ({"obs_mode": "pixels"}, "obs_mode"),
        ({"reward_type": "shaped"}, "reward_type"),
        ({"goal_sampling": "grid"}, "goal_sampling"),
        ({"success_tolerance": -1.0}, "success_tolerance"),
        ({"init_qpos_noise": float("nan")}, "init_qpos_noise"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"action_scale": 0.0}, "action_scale"),
        ({"action_scale": 1.5}, "action_scale"),
        ({"background_damping": -1.0}, "background_damping"),
        ({"background_damping": [1.0, 2.0]}, "background_damping"),
        ({"precision_weight": float("nan")}, "precision_weight"),
        ({"precision_scale_m": 0.0}, "precision_scale_m"),
        ({"speed_weight": -1.0}, "speed_weight"),
        ({"speed_threshold": 0.0}, "speed_threshold"),
        ({"speed_threshold": float("nan")}, "speed_threshold"),
        ({"obs_error_scale_m": 0.0}, "obs_error_scale_m"),
        ({"obs_error_scale_m": float("inf")}, "obs_error_scale_m"),
        ({"obs_error_scale_m": True}, "obs_error_scale_m"),
        ({"obs_error_scale_m": 0.01, "obs_mode": "goal_dict"}, "needs obs_mode='flat'"),
    ],
)
def test_invalid_kwargs_are_value_errors_at_construction(kwargs, message):
    with pytest.raises(ValueError, match=message):
        iiwa_env.IiwaReachEnv(**kwargs)


def test_error_features_saturate_the_goal_error_at_their_scale():
    """The error features are e / (|e| + s) of the stored goal error, computed here with numpy; the
    rest is the plain observation, unchanged."""
    plain = gym.make("IiwaReach-v0", init_qpos_noise=0.3)
    featured = gym.make("IiwaReach-v0", init_qpos_noise=0.3, obs_error_scale_m=0.05)
    assert featured.observation_space.shape == (28,)
    obs_plain, _ = plain.reset(seed=4)
    obs, _ = featured.reset(seed=4)
    for _ in range(3):
        env = featured.unwrapped
        parts, parts_plain = env.obs_layout.unpack(obs), plain.unwrapped.obs_layout.unpack(obs_plain)
        for name in parts._fields:
            if name != "error_features":
                np.testing.assert_array_equal(getattr(parts, name), getattr(parts_plain, name))
        error = env.task.goals[0] - env.model.fk(env.qpos)
        np.testing.assert_allclose(parts.error_features, error / (np.linalg.norm(error) + 0.05), rtol=1e-6)
        assert featured.observation_space.contains(obs)
        action = np.full(7, 0.3, dtype=np.float32)
        obs, *_ = featured.step(action)
        obs_plain, *_ = plain.step(action)
    plain.close()
    featured.close()


def test_step_before_reset_and_after_close_are_clear_errors():
    env = gym.make("IiwaReach-v0", disable_env_checker=True).unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7, dtype=np.float32))
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(7, dtype=np.float32))
    with pytest.raises(RuntimeError, match="closed"):
        env.reset()
    env.close()  # twice: no error


def test_full_episode_truncates_never_terminates(make_env):
    env = make_env(control_freq=100)
    env.reset(seed=0)
    for step in range(1, 1001):
        _, _, terminated, truncated, info = env.step(np.zeros(7, dtype=np.float32))
        assert not terminated
        assert truncated == (step == 1000)
    assert info["is_success"] is False
    assert len(info["deadline_errors"]) == 2


def test_sixteen_envs_in_one_process_do_not_disturb_each_other(make_env):
    actions = np.random.default_rng(5).uniform(-0.2, 0.2, (100, 7)).astype(np.float32)
    envs = [make_env() for _ in range(16)]
    for env in envs:
        env.reset(seed=7)
    for action in actions:
        for k, env in enumerate(envs):
            env.step(action if k % 2 == 0 else -action)
    reference, _ = run_actions(make_env(), actions, seed=7)
    np.testing.assert_array_equal(envs[0]._observation(), reference[-1])
    np.testing.assert_array_equal(envs[2]._observation(), reference[-1])
    assert not np.array_equal(envs[1]._observation(), reference[-1])


def test_reward_settings_come_as_one_config_or_as_keywords():
    from iiwa_env.reward import RewardConfig

    by_keywords = iiwa_env.IiwaReachEnv(effort_weight=0.5, precision_weight=2.0)
    by_config = iiwa_env.IiwaReachEnv(reward=RewardConfig(effort_weight=0.5, precision_weight=2.0))
    assert by_keywords.task.reward == by_config.task.reward == RewardConfig(effort_weight=0.5, precision_weight=2.0)
    rewards = []
    for env in (by_keywords, by_config):
        env.reset(seed=0)
        rewards.append(env.step(np.full(7, 0.2, dtype=np.float32))[1])
        env.close()
    assert rewards[0] == rewards[1]
    with pytest.raises(ValueError, match="not both"):
        iiwa_env.IiwaReachEnv(reward=RewardConfig(), effort_weight=0.1)
    with pytest.raises(TypeError, match="unexpected keyword"):
        iiwa_env.IiwaReachEnv(effort_wieght=0.1)
