"""N arms as one: the batched controller against each arm's own controller, and the evaluator on the
vector env against one arm at a time."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401  (registers the ids)
from baselines import make_controller, make_policy
from baselines.control.batched import BatchedController, make_batched_controller
from baselines.evaluation.episode import evaluate
from baselines.policies.rows import PolicyRows

N_ARMS = 6
TIMED_FIELDS = ("wall_time_s", "median_compute_us", "plan_time_s")


def _episode_starts(env_id: str, n_arms: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q (N, n), goals (N, n_goals, 3 or 7), deadlines (n_goals,)) of the first N random-goal episodes."""
    env = gym.make(env_id, goal_sampling="random")
    q, goals = [], []
    for seed in range(n_arms):
        _, info = env.reset(seed=seed)
        q.append(env.unwrapped.qpos)
        goals.append(info["goals"])
    env.close()
    return np.array(q), np.array(goals), info["deadlines"]


@pytest.mark.parametrize(("env_id", "goal_type"), [("IiwaReach-v0", "position"), ("IiwaPoseReach-v0", "pose")])
@pytest.mark.parametrize("name", ["joint_pd_ik", "resolved_rate", "impedance"])
@pytest.mark.parametrize("robust", [False, True])
def test_each_row_is_its_arms_own_controller(env_id: str, goal_type: str, name: str, robust: bool) -> None:
    q0, goals, deadlines = _episode_starts(env_id, N_ARMS)
    batched = make_batched_controller(name, n_arms=N_ARMS, robust=robust, goal_type=goal_type)
    singles = [make_controller(name, robust=robust, goal_type=goal_type) for _ in range(N_ARMS)]
    batched.reset(q0, goals, deadlines)
    for arm, controller in enumerate(singles):
        controller.reset(q0[arm], goals[arm], deadlines)
    rng = np.random.default_rng(7)
    lower, upper = np.asarray(singles[0].position_limits)
    near_limit_steps = 0
    for step in range(120):
        t_s = 0.05 * step
        # States around the plan's start, and anywhere within the limits (near them, where the bands act), fast.
        around = np.clip(q0 + rng.normal(0.0, 0.6, q0.shape), lower + 1e-3, upper - 1e-3)
        q = around if step % 2 else rng.uniform(lower, upper, q0.shape)
        dq = rng.normal(0.0, 1.5, q0.shape)
        near_limit_steps += bool((np.minimum(q - lower, upper - q) < np.deg2rad(20.0)).any())
        rows = batched.torque_rows(t_s, q, dq)
        expected = np.array([c.torque(t_s, q[arm], dq[arm]) for arm, c in enumerate(singles)])
        np.testing.assert_allclose(rows, expected, rtol=0.0, atol=1e-9)
        assert np.ptp(rows, axis=0).max() > 1e-3  # the arms' torques differ: every row is its own
    assert near_limit_steps > 60  # most steps put some arm inside a limit zone


def test_arms_at_different_times_and_bad_shapes() -> None:
    q0, goals, deadlines = _episode_starts("IiwaReach-v0", 3)
    batched = make_batched_controller("resolved_rate", n_arms=3)
    singles = [make_controller("resolved_rate") for _ in range(3)]
    batched.reset(q0, goals, np.tile(deadlines, (3, 1)))
    for arm, controller in enumerate(singles):
        controller.reset(q0[arm], goals[arm], deadlines)
    times = np.array([0.1, 1.7, 3.2])
    rows = batched.torque_rows(times, q0, np.zeros_like(q0))
    expected = [c.torque(float(times[arm]), q0[arm], np.zeros(7)) for arm, c in enumerate(singles)]
    np.testing.assert_allclose(rows, expected, rtol=0.0, atol=1e-9)
    with pytest.raises(ValueError, match=r"q must have shape \(3, 7\)"):
        batched.torque_rows(0.0, q0[:2], np.zeros((2, 7)))
    with pytest.raises(ValueError, match="goals must have shape"):
        batched.reset(q0, goals[:2], deadlines)
    with pytest.raises(ValueError, match="n_arms must be a whole number"):
        BatchedController("impedance", n_arms=0, robot="iiwa14", control_dt_s=1e-3)
    fresh = make_batched_controller("impedance", n_arms=2)
    with pytest.raises(RuntimeError, match="call reset"):
        fresh.torque_rows(0.0, q0[:2], np.zeros((2, 7)))


def _vector_env_maker(env_id: str, kwargs: dict):
    def make_vec_env(num_envs: int, **extra):
        return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **{**kwargs, **extra})

    return make_vec_env


def _scores(results) -> str:
    """Every score but the timed ones, as JSON (so a NaN equals a NaN)."""
    return json.dumps([{k: v for k, v in r.to_dict().items() if k not in TIMED_FIELDS} for r in results])


def _one_arm_and_rows(kwargs: dict, policies: dict, seeds, *, num_envs: int) -> tuple[list, list]:
    """The same episodes evaluated one arm at a time and num_envs at a time on the vector env."""
    make_env = lambda **extra: gym.make("IiwaReach-v0", **{**kwargs, **extra})  # noqa: E731
    one = evaluate(make_env, policies, seeds)
    rows = evaluate(
        make_env, policies, seeds, num_envs=num_envs, make_vec_env=_vector_env_maker("IiwaReach-v0", kwargs)
    )
    return one, rows


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
def test_evaluate_on_the_vector_env_scores_as_one_arm_at_a_time(backend: str) -> None:
    kwargs = {"goal_sampling": "random", "backend": backend}
    policies = {
        "impedance": lambda env: make_policy("impedance", env),
        "joint_pd_ik+robust": lambda env: make_policy("joint_pd_ik", env, robust=True),
    }
    seeds = range(40, 43)  # two batches of 2: a full one and a last one of 1
    one, rows = _one_arm_and_rows(kwargs, policies, seeds, num_envs=2)
    assert _scores(rows) == _scores(one)
    assert [r.seed for r in rows] == [*seeds, *seeds]
    assert all(r.median_compute_us > 0.0 for r in rows)


def test_agents_on_the_vector_env_run_one_bound_agent_per_row() -> None:
    pytest.importorskip("stable_baselines3")
    from baselines.learning.agents import load_agent

    agent = load_agent("iiwa14-reach-robust")  # a stateful feature: each row keeps its own
    kwargs = {"goal_sampling": "random"}
    vec_env = _vector_env_maker("IiwaReach-v0", kwargs)(num_envs=2)
    assert isinstance(agent.bind(vec_env), PolicyRows)
    vec_env.close()
    policies = {agent.name: agent.bind}
    one, rows = _one_arm_and_rows(kwargs, policies, [3, 4], num_envs=2)
    assert _scores(rows) == _scores(one)


def test_evaluate_refuses_num_envs_it_cannot_run() -> None:
    make_env = lambda **extra: gym.make("IiwaReach-v0", **extra)  # noqa: E731
    with pytest.raises(ValueError, match="num_envs must be a whole number"):
        evaluate(make_env, {}, [0], num_envs=0)
    with pytest.raises(ValueError, match="needs make_vec_env"):
        evaluate(make_env, {}, [0], num_envs=2)
