"""The laws' obstacle avoidance: the distance's rate Jacobian against finite differences, the clearance floor as
the linear complementarity problem it solves, and the laws kept clear of a scene they would otherwise touch."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import iiwa_env  # noqa: F401
from baselines import make_controller, make_policy
from baselines.control import laws
from baselines.control.avoidance import CLEARANCE_MARGIN_M, ObstacleAvoidance
from baselines.control.batched import BatchedController
from baselines.control.loop_design import LoopTiming
from iiwa_env.robots import ROBOTS, RobotModel
from iiwa_env.robots.collision import ArmCollision
from iiwa_env.scenes import Box, Cylinder, Scene, Sphere

SCENE = Scene(
    "test",
    (
        Box((0.6, 0.0, 0.3), (0.2, 0.2, 0.05)),
        Cylinder((0.0, 0.5, 0.4), 0.08, 0.3),
        Sphere((-0.4, -0.3, 0.9), 0.1),
    ),
)


def test_the_distance_rate_jacobian_matches_finite_differences() -> None:
    """d_dot = J_d dq for every link-obstacle pair at 20 random postures, against central differences of coal's
    distances over 1e-6 rad: within 1e-6 m/rad for a box or sphere apart from the arm, 1e-4 for a cylinder
    (coal's GJK on a curved support), 1e-2 for a penetration (EPA); the base's rows are zero."""
    model = RobotModel(ROBOTS["iiwa14"])
    collision = ArmCollision(model, SCENE)
    rng = np.random.default_rng(0)
    lower, upper = np.asarray(model.spec.position_limits)
    rows = penetrating = 0
    for _ in range(20):
        q = rng.uniform(lower, upper)
        pairs = collision.near_pairs(q, within_m=10.0)
        numeric = np.empty_like(pairs.jac_distance)
        for joint in range(7):
            step = np.zeros(7)
            step[joint] = 1e-6
            ahead = collision.near_pairs(q + step, within_m=10.0).distance_m
            behind = collision.near_pairs(q - step, within_m=10.0).distance_m
            numeric[:, joint] = (ahead - behind) / 2e-6
        apart = pairs.distance_m > 0.0
        np.testing.assert_allclose(pairs.jac_distance, numeric, atol=1e-2)
        np.testing.assert_allclose(pairs.jac_distance[apart], numeric[apart], atol=1e-4)
        exact = apart & (np.array(pairs.obstacles) != 1)
        np.testing.assert_allclose(pairs.jac_distance[exact], numeric[exact], atol=1e-6)
        penetrating += int((pairs.distance_m < 0.0).sum())
        base = [i for i, link in enumerate(pairs.links) if link.endswith("link_0")]
        assert not pairs.jac_distance[base].any()
        rows += len(pairs.distance_m)
    assert rows == 20 * 8 * 3 and penetrating > 0  # every pair of the 8 hulls and 3 obstacles; some overlap


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6))  # fewer rows than joints: f recovered from tau
def test_the_floor_lifts_each_row_to_its_floor_with_the_least_force(seed: int, k: int) -> None:
    """For random M, rows J, r_min, dq and a law's torque: after the floor every row's acceleration
    J M^-1 (tau - b) is at least w (r_min - J dq); each force f >= 0, and f_i > 0 only on a row left exactly at
    its floor (complementarity); a state with every row above its floor gets the law's own torque object back."""
    rng = np.random.default_rng(seed)
    n = 7
    mass, jac = _spd(rng, n), rng.normal(size=(k, n)) * 0.5
    rows = laws.FloorRows(jac, rng.uniform(-1.0, 0.2, k))
    dq, tau, bias = rng.normal(size=n), rng.normal(size=n) * 20.0, rng.normal(size=n)
    out = laws.rate_floor(tau, dq, rows=rows, mass=mass, bias_nm=bias, bandwidth_per_s=600.0, sweeps=200)
    minv_jt = np.linalg.solve(mass, jac.T)
    floor = 600.0 * (rows.rate_min - jac @ dq)
    before, after = (tau - bias) @ minv_jt, (out - bias) @ minv_jt
    scale = 1e-6 * (1.0 + np.abs(floor).max())
    if np.all(before >= floor):
        assert out is tau
        return
    force = np.linalg.lstsq(jac.T, out - tau, rcond=None)[0]
    assert np.all(after >= floor - scale)
    assert np.all(force >= -scale)
    assert np.all((force <= scale) | (np.abs(after - floor) <= scale))
    assert np.any(force > scale)  # a real case: some row was lifted


def test_the_detection_distance_bounds_every_point_speed() -> None:
    """No hull point moves faster than sum_j |dq_j| L_j: at 200 random states the largest |d_dot| of any pair
    is within the bound, and the bound is tight to a factor of 4 at the speed limits."""
    model = RobotModel(ROBOTS["iiwa14"])
    avoidance = ObstacleAvoidance(model, SCENE, LoopTiming(1e-3, 0.0))
    rng = np.random.default_rng(1)
    lower, upper = np.asarray(model.spec.position_limits)
    dq_max = np.asarray(model.spec.velocity_limits)
    worst_ratio = 0.0
    for _ in range(200):
        q, dq = rng.uniform(lower, upper), rng.choice([-1.0, 1.0], size=7) * dq_max
        pairs = avoidance.collision.near_pairs(q, within_m=10.0)
        bound = float(np.abs(dq) @ avoidance.lever_m)
        worst_ratio = max(worst_ratio, float(np.abs(pairs.jac_distance @ dq).max()) / bound)
    assert 0.25 < worst_ratio <= 1.0


def test_every_law_keeps_clear_of_a_shelf_the_law_as_written_touches() -> None:
    """The small bookshelf, seed 0: the impedance law as written touches the shelf (tests/test_scenes.py); each
    of the three laws with the floor ends its episode without a contact, every link at least half the margin clear,
    every joint within its speed limit."""
    env = gym.make("IiwaReach-v0", goal_sampling="random", scene="bookshelf_small")
    for name in ("joint_pd_ik", "resolved_rate", "impedance"):
        policy = make_policy(name, env)
        obs, info = env.reset(seed=0)
        policy.reset(obs, info)
        clearances, contacts, over_speed = [], 0, 0
        for _ in range(env.unwrapped.max_episode_steps):
            obs, _, terminated, truncated, step = env.step(policy(obs))
            clearances.append(step["min_clearance_m"])
            contacts += step["contact"] is not None
            over_speed += step["joints_over_speed_limit"].any()
            if terminated or truncated:
                break
        assert contacts == 0 and over_speed == 0, name
        assert min(clearances) > 0.5 * CLEARANCE_MARGIN_M, name
        assert policy.controller.avoidance.floor_steps > 100, name  # the floor acted


def test_an_env_free_controller_takes_a_scene_and_refuses_bad_ones() -> None:
    controller = make_controller("impedance", robot="iiwa14", scene=SCENE.to_dict())
    assert controller.avoidance is not None and len(controller.avoidance.scene.primitives) == 3
    controller.use_scene(None)
    assert controller.avoidance is None
    with pytest.raises(ValueError, match="radius"):
        make_controller("joint_pd_ik", scene=[{"type": "sphere", "centre_m": [0.5, 0.0, 0.5], "radius_m": -1.0}])
    with pytest.raises(ValueError, match="scene"):
        BatchedController("impedance", n_arms=2, robot="iiwa14", control_dt_s=1e-3, scene=SCENE)
    env = gym.make("IiwaReach-v0")
    with pytest.raises(ValueError, match="avoid_obstacles"):
        make_policy("impedance", env, avoid_obstacles="yes")


def test_a_contact_costs_its_weight_and_compute_reward_gives_the_step_reward_back() -> None:
    """With contact_weight, each step the engine reports a contact adds -contact_weight to the reward (and none
    otherwise); compute_reward on the step's goals and info returns the step reward to the bit; the weight is
    refused without a scene, negative, and on the vector env."""
    env = gym.make(
        "IiwaReach-v0", goal_sampling="random", scene="bookshelf_small", contact_weight=2.0, obs_mode="goal_dict"
    )
    policy = make_policy("impedance", env, avoid_obstacles=False)  # the law as written meets the shelf
    obs, info = env.reset(seed=0)
    policy.reset(obs, info)
    touching = free = 0
    for _ in range(env.unwrapped.max_episode_steps):
        goal = obs["desired_goal"]  # the goal this step is rewarded for
        obs, reward, terminated, truncated, step = env.step(policy(obs))
        expected = -2.0 if step["contact"] is not None else 0.0
        assert step["reward_contact"] == expected
        touching, free = touching + (expected != 0.0), free + (expected == 0.0)
        assert env.unwrapped.compute_reward(obs["achieved_goal"], goal, step) == reward
        if terminated or truncated:
            break
    assert touching > 0 and free > 0
    with pytest.raises(ValueError, match="contact_weight"):
        gym.make("IiwaReach-v0", contact_weight=1.0)
    with pytest.raises(ValueError, match="contact_weight"):
        gym.make("IiwaReach-v0", scene="table", contact_weight=-1.0)
    from iiwa_env.vector_env import IiwaReachVectorEnv

    with pytest.raises(ValueError, match="contact_weight"):
        IiwaReachVectorEnv(num_envs=2, contact_weight=1.0)
