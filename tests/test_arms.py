"""Every arm of the catalogue: its URDF in both engines, its limits, start, goals and reach, IK, the env
and the three baselines. Dynamics are checked per arm in tests/test_robot.py."""

from __future__ import annotations

import importlib.metadata
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pybullet
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common import env_checker as sb3_checker

from baselines import make_policy
from baselines.control.ik import solve_ik
from baselines.control.linalg import damped_least_squares
from baselines.evaluation.episode import run_episode
from iiwa_env.engines.bullet import BulletSim
from iiwa_env.goals import GoalRegion
from iiwa_env.robots import ROBOTS, RobotModel, arms
from iiwa_env.robots.urdf import UrdfEdits, resolved_urdf

NAMES = list(ROBOTS)
OTHER_ARMS = [name for name in NAMES if not ROBOTS[name].report_tuned]
LAWS = ("joint_pd_ik", "resolved_rate", "impedance")


def test_catalogue_names_and_unknown_robot_is_a_value_error_listing_them():
    assert {"iiwa14", "iiwa14_cad", "panda", "ur5", "ur10", "xarm7"} <= set(NAMES)
    assert {ROBOTS[name].n_joints for name in NAMES} == {6, 7}
    with pytest.raises(ValueError, match=r"robot must be .*'panda'.*'ur10'"):
        gym.make("ArmReach-v0", robot="unknown")


def test_missing_example_robot_data_names_the_arms_extra(monkeypatch):
    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(ModuleNotFoundError, match=r'pip install -e "\.\[arms\]"'):
        ROBOTS["panda"]
    assert ROBOTS["iiwa14"].n_joints == 7  # the iiwa needs nothing of it


@pytest.mark.parametrize("name", NAMES)
def test_spec_position_limits_are_the_ones_pybullet_enforces_and_the_start_is_inside(name):
    spec = ROBOTS[name]
    sim = BulletSim(spec)
    try:
        body = sim.arms[0]
        infos = [pybullet.getJointInfo(body.robot_id, j, physicsClientId=sim.client_id) for j in body.joint_indices]
    finally:
        sim.close()
    np.testing.assert_allclose([info[8] for info in infos], spec.position_limits[0], atol=2e-4)
    np.testing.assert_allclose([info[9] for info in infos], spec.position_limits[1], atol=2e-4)
    assert np.all(spec.q_start > spec.position_limits[0]) and np.all(spec.q_start < spec.position_limits[1])
    assert spec.rated_payload_kg > 0.0
    assert np.all(spec.torque_limits > 0.0) and np.all(spec.velocity_limits > 0.0)


def test_urdf_edits_lock_the_panda_fingers_and_give_xarm7s_bare_link_no_mass(tmp_path):
    panda = RobotModel(ROBOTS["panda"])
    assert panda.model.nq == 7 and "panda_finger_joint1" not in list(panda.model.names)
    assert panda.model.existFrame("panda_leftfinger")  # the fingers stay, fixed on the hand
    xarm = ROBOTS["xarm7"]
    sim = BulletSim(xarm)
    try:
        ee_mass_kg = pybullet.getDynamicsInfo(
            sim.arms[0].robot_id, sim.arms[0].ee_link_index, physicsClientId=sim.client_id
        )[0]
    finally:
        sim.close()
    assert ee_mass_kg == 0.0
    with pytest.raises(ValueError, match="'link7' must name a link of the URDF without an <inertial>"):
        UrdfEdits(massless_links=("link7",)).apply(Path(xarm.urdf_path).read_text())
    with pytest.raises(ValueError, match="joint 'nope' is not in the URDF"):
        UrdfEdits(fixed_joints=("nope",)).apply(Path(xarm.urdf_path).read_text())


def test_the_dynamics_check_would_catch_xarm7_without_its_edit():
    """Unedited, link_eef weighs 1 kg in PyBullet and 0 in Pinocchio: inverse dynamics disagree."""
    share = arms.example_robot_data_share()
    source = share / "example-robot-data" / "robots" / arms.ARMS["xarm7"].urdf
    plain = resolved_urdf(source, (str(share),))
    spec = ROBOTS["xarm7"]
    model = pin.buildModelFromUrdf(plain)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(
            plain, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
        )
        q = np.array(spec.q_start)
        zero = [0.0] * spec.n_joints
        pybullet_tau = pybullet.calculateInverseDynamics(body, q.tolist(), zero, zero, physicsClientId=client)
    finally:
        pybullet.disconnect(client)
    gap = np.max(np.abs(np.array(pybullet_tau) - pin.computeGeneralizedGravity(model, model.createData(), q)))
    assert gap > 0.1  # N m: 1 kg on the flange


def _farthest_point_m(model: RobotModel, centre: np.ndarray, starts: int, seed: int) -> float:
    """Largest distance of the end effector from `centre` found by pushing outward from random starts."""
    lower, upper = model.spec.position_limits
    rng = np.random.default_rng(seed)
    farthest = 0.0
    for _ in range(starts):
        q = rng.uniform(lower, upper)
        for _ in range(80):
            p, jac = model.fk_and_jacobian(q)
            radial = (p - centre) / np.linalg.norm(p - centre)
            q = np.clip(q + damped_least_squares(jac, 0.05 * radial, 1e-4), lower, upper)
        farthest = max(farthest, float(np.linalg.norm(model.fk(q) - centre)))
    return farthest


@pytest.mark.parametrize("name", NAMES)
def test_reach_bound_holds_and_is_tight(name):
    model = RobotModel(ROBOTS[name])
    sphere = model.reach_sphere
    farthest = _farthest_point_m(model, sphere.p_world_centre, starts=25, seed=3)
    assert farthest <= sphere.radius_m + 1e-9
    assert farthest >= sphere.radius_m - 0.005


@pytest.mark.parametrize("name", OTHER_ARMS)
def test_start_is_away_from_singularities_and_default_goals_are_reachable(name):
    spec = ROBOTS[name]
    model = RobotModel(spec)
    sphere = model.reach_sphere
    region = GoalRegion.of(sphere)
    assert np.linalg.svd(model.jacobian(np.array(spec.q_start)), compute_uv=False)[-1] > 0.1  # m/rad
    q = np.array(spec.q_start)
    for goal in spec.default_goals_m:
        assert region.radius_m[0] <= np.linalg.norm(goal - sphere.p_world_centre) <= region.radius_m[1]
        result = solve_ik(model, goal, q_init=q, q_null=spec.q_null)
        assert result.converged
        assert np.linalg.svd(model.jacobian(result.q), compute_uv=False)[-1] > 0.1
        q = result.q


@pytest.mark.parametrize("name", NAMES)
def test_ik_reaches_reachable_targets_and_reports_unreachable_ones_close_to_the_reach_sphere(name):
    spec = ROBOTS[name]
    model = RobotModel(spec)
    sphere = model.reach_sphere
    lower, upper = spec.position_limits
    rng = np.random.default_rng(11)
    reached = 0
    n_targets = 1000
    for i in range(n_targets):
        target = model.fk(rng.uniform(lower, upper))
        start = np.array(spec.q_start) if i % 2 else rng.uniform(lower, upper)
        result = solve_ik(model, target, q_init=start, seed=i)
        within_limits = np.all(result.q >= lower) and np.all(result.q <= upper)
        reached += bool(result.converged and result.error <= 1e-6 and within_limits)
    assert reached >= 0.999 * n_targets
    above, below = 0, 0
    for i in range(60):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        beyond_m = rng.uniform(0.01, 0.5)
        target = sphere.p_world_centre + (sphere.radius_m + beyond_m) * direction
        start = np.array(spec.q_start) if i % 2 else rng.uniform(lower, upper)
        result = solve_ik(model, target, q_init=start, seed=i)
        assert not result.converged and result.error >= beyond_m - 1e-9
        if direction[2] >= -0.3:  # the arm can point there: its closest point is near the sphere
            # (within 1-2 cm on the UR arms, whose shoulder circles the base axis 0.14-0.18 m off it)
            assert result.error <= beyond_m + 0.03
            above += 1
        else:  # straight below the shoulder the joint ranges keep the arm off the sphere
            below += 1
    assert above >= 30 and below >= 5


def test_ik_from_the_singular_straight_up_iiwa_restarts_toward_an_unreachable_target():
    """The issue's case: along y from q = 0, where the singular Jacobian cannot move toward it."""
    model = RobotModel(ROBOTS["iiwa14"])
    sphere = model.reach_sphere
    target = sphere.p_world_centre + np.array([0.0, sphere.radius_m + 0.05, 0.0])
    result = solve_ik(model, target, q_init=np.zeros(7))
    assert not result.converged and result.restarts >= 1
    assert 0.05 - 1e-9 <= result.error <= 0.06


@pytest.mark.parametrize("name", OTHER_ARMS)
def test_arm_reach_env_passes_gymnasium_and_sb3_checks_and_starts_at_q_start(name):
    env = gym.make("ArmReach-v0", robot=name)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        sb3_checker.check_env(env.unwrapped, warn=True)
        obs, info = env.reset(seed=0)
        q, _ = env.unwrapped.obs_layout.joint_state(obs)
        np.testing.assert_allclose(q, ROBOTS[name].q_start, atol=1e-6)
        np.testing.assert_allclose(info["goals"], ROBOTS[name].default_goals_m)
        assert env.action_space.shape == (ROBOTS[name].n_joints,)
    finally:
        env.close()


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("name", OTHER_ARMS)
def test_baselines_reach_on_every_arm_without_clipping_or_overspeed(name, law):
    """The default goals and one random-goal episode per arm and law (50 per arm: scripts/evaluate.py
    --robot all, quoted in the README). Gains come from each arm's model, nothing tuned per arm."""
    for kwargs, seed in (({}, 0), ({"goal_sampling": "random"}, 1000 + NAMES.index(name))):
        env = gym.make("ArmReach-v0", robot=name, **kwargs)
        try:
            result = run_episode(env, make_policy(law, env), seed=seed)
        finally:
            env.close()
        assert result.success, (name, law, kwargs, result.deadline_errors_m)
        assert max(result.deadline_errors_m) <= 1e-3
        assert result.clipped_fraction == 0.0
        assert max(result.peak_speed_fraction) <= 1.0
        assert math.isfinite(result.torque_sq_integral)


@pytest.mark.parametrize("name", ["ur5", "ur10"])
def test_cartesian_posture_is_continuous_at_the_deadlines_and_within_the_line_speed_bound(name):
    """The designed laws' plan: each segment's posture starts where the previous one ended (it
    jumped 3.6 rad at the first deadline on UR5 seed 39 when the next line started from the goal's other
    IK branch), and a straight segment is kept only where its posture stays within LINE_SPEED_FRACTION of
    the speed limits (measured here by finite differences of the sampled plan, not by the plan's check)."""
    from baselines.control.controllers import LINE_SPEED_FRACTION

    env = gym.make("ArmReach-v0", robot=name, goal_sampling="random")
    policy = make_policy("resolved_rate", env)
    dq_max = np.asarray(ROBOTS[name].velocity_limits)
    too_fast, straight = 0, 0
    for seed in range(25):
        obs, info = env.reset(seed=seed)
        policy.reset(obs, info)
        plan = policy.controller.ee_plan
        for k, (t0, t1) in enumerate(zip(plan.times_s[:-1], plan.times_s[1:], strict=True)):
            if k > 0:
                np.testing.assert_allclose(plan.sample(t0 - 1e-9)[2], plan.sample(t0 + 1e-9)[2], atol=1e-6)
            too_fast += plan.line_verdicts[k] == "too fast"
            if plan.line_verdicts[k] != "straight":
                continue
            straight += 1
            times = np.linspace(t0, t1, 2001)
            q_post = np.array([plan.sample(t)[2] for t in times])
            speed = np.abs(np.diff(q_post, axis=0)) / (times[1] - times[0])
            assert np.all(speed <= LINE_SPEED_FRACTION * dq_max * 1.01), (seed, k, speed.max(axis=0) / dq_max)
    env.close()
    assert too_fast >= 1 and straight >= 10  # both kinds of segment were exercised


@pytest.mark.parametrize("law", ["resolved_rate", "impedance"])
def test_cartesian_laws_on_ur5_seed_39_no_longer_clip_or_overspeed(law):
    """UR5 seed 39 of the README's 50: the first line needed joint 1 at 2.3x its limit and the second
    started from another IK branch; resolved_rate clipped 14 steps, impedance 1208 and ran joint 5 at 7.4x."""
    env = gym.make("ArmReach-v0", robot="ur5", goal_sampling="random")
    try:
        result = run_episode(env, make_policy(law, env), seed=39)
    finally:
        env.close()
    assert result.success and max(result.deadline_errors_m) <= 1e-3
    assert result.clipped_fraction == 0.0
    assert max(result.peak_speed_fraction) <= 1.0


def test_resolved_rate_on_iiwa14_cad_seed_18_does_not_chatter_at_the_stretched_elbow():
    """iiwa14_cad seed 18 of the README's 50: for 1 s the elbow sat within 7e-4 rad of q4 = 0, where the
    exact null-space projector switched rank step to step; joint 2's torque alternated by up to 604 N m
    per step and clipped at 320 N m. The damped projector is smooth there."""
    env = gym.make("ArmReach-v0", robot="iiwa14_cad", goal_sampling="random")
    try:
        policy = make_policy("resolved_rate", env)
        obs, info = env.reset(seed=18)
        policy.reset(obs, info)
        torques, done = [], False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            torques.append(info["tau"])
            done = terminated or truncated
        tau_max_nm = env.unwrapped.actuation.tau_max_nm
    finally:
        env.close()
    step_change = np.abs(np.diff(np.array(torques), axis=0)).max(axis=0)
    assert len(torques) == 10_000
    assert np.all(step_change <= 0.02 * tau_max_nm), step_change
    assert np.all(np.abs(np.array(torques)).max(axis=0) < 0.5 * tau_max_nm)
