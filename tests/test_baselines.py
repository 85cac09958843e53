"""Trajectories, IK, controllers and scripted policies, checked against independent references."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from baselines import make_controller, make_policy
from baselines.control import laws
from baselines.control.ik import solve_ik
from baselines.control.linalg import damped_least_squares, null_space_projector
from baselines.control.trajectory import QUINTIC_PEAK_RATE, WaypointPlan, cruise_blend, quintic
from iiwa_env import RL_KWARGS
from iiwa_env.robots import IIWA14, REPORT_NULL_POSTURE

REPORT_UNREACHABLE = [
    [0.38339707, -0.95646426, 1.01716708],
    [-0.15173455, 0.26826613, 1.31846463],
    [-0.79793568, 0.42569676, 1.29349058],
    [-0.48681569, -0.75169487, 0.7639032],
]


def test_quintic_boundary_conditions_and_velocity_against_finite_difference():
    x0, x1, duration = np.array([0.0, 1.0]), np.array([2.0, -1.0]), 5.0
    for t, (p_ref, v_ref, a_ref) in [(0.0, (x0, 0, 0)), (duration, (x1, 0, 0))]:
        p, v, a = quintic(t, duration, x0, x1)
        np.testing.assert_allclose(p, p_ref)
        np.testing.assert_allclose(v, v_ref, atol=1e-12)
        np.testing.assert_allclose(a, a_ref, atol=1e-12)
    np.testing.assert_allclose(quintic(duration / 2, duration, x0, x1)[0], (x0 + x1) / 2)
    eps = 1e-6
    for t in np.linspace(0.1, 4.9, 13):
        p_plus, v_plus, _ = quintic(t + eps, duration, x0, x1)
        p_minus, v_minus, _ = quintic(t - eps, duration, x0, x1)
        _, v, a = quintic(t, duration, x0, x1)
        np.testing.assert_allclose(v, (p_plus - p_minus) / (2 * eps), atol=1e-7)
        np.testing.assert_allclose(a, (v_plus - v_minus) / (2 * eps), atol=1e-6)


def test_cruise_blend_is_rest_to_rest_with_its_rate_and_acceleration_the_derivatives():
    """a(0) = 0, a(T) = 1 at rest, peak rate 1 / (T - tau) (below the quintic's 15 / 8T), and rate and
    acceleration equal to central differences, across the ramp, cruise and fall, for several ramps."""
    duration = 5.0
    for ramp in (0.5, 1.38, 2.5):
        for t, blend_ref in ((0.0, 0.0), (duration, 1.0)):
            blend, rate, accel = cruise_blend(t, duration, ramp)
            assert abs(blend - blend_ref) < 1e-12 and abs(rate) < 1e-12 and abs(accel) < 1e-12
        times = np.linspace(0.0, duration, 2001)
        rates = [cruise_blend(t, duration, ramp)[1] for t in times]
        np.testing.assert_allclose(max(rates), 1.0 / (duration - ramp), rtol=1e-12)
        eps = 1e-6
        for t in np.linspace(0.05, duration - 0.05, 41):
            _, rate, accel = cruise_blend(t, duration, ramp)
            plus, minus = cruise_blend(t + eps, duration, ramp), cruise_blend(t - eps, duration, ramp)
            assert abs(rate - (plus[0] - minus[0]) / (2 * eps)) < 1e-7
            assert abs(accel - (plus[1] - minus[1]) / (2 * eps)) < 1e-5
    assert 1.0 / (duration - 1.38) < QUINTIC_PEAK_RATE / duration
    plan = WaypointPlan(np.array([0.0, 5.0, 10.0]), np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]]), [1.0, 0.0])
    np.testing.assert_allclose(plan.sample(2.5)[0], [0.5, 1.0], atol=1e-12)  # symmetric: halfway at T / 2
    np.testing.assert_allclose(plan.sample(7.5)[0], quintic(2.5, 5.0, np.array([1.0, 2.0]), np.array([3.0, 0.0]))[0])
    with pytest.raises(ValueError, match="ramp_s must be in"):
        cruise_blend(1.0, 5.0, 3.0)
    with pytest.raises(ValueError, match="ramps_s must be one value"):
        WaypointPlan(np.array([0.0, 5.0]), np.zeros((2, 2)), [3.0])


def test_damped_least_squares_matches_pinv_and_projector_annihilates_j(model):
    q = np.array([0.3, 0.6, -0.4, -1.2, 0.5, 0.8, 0.2])
    jac = model.jacobian(q)
    v = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(damped_least_squares(jac, v, 0.0), np.linalg.pinv(jac) @ v, atol=1e-10)
    damped = damped_least_squares(jac, v, 0.01)
    np.testing.assert_allclose(damped, jac.T @ np.linalg.inv(jac @ jac.T + 0.01 * np.eye(3)) @ v, atol=1e-12)
    np.testing.assert_allclose(jac @ null_space_projector(jac), 0.0, atol=1e-12)


def test_damped_projector_matches_its_svd_form_and_is_continuous_through_a_singularity(model):
    """I - J^T (J J^T + l^2 I)^-1 J equals V diag(l^2 / (s^2 + l^2), 1...) V^T from J's SVD (an
    independent formula); next to the stretched elbow (q4 = 0, where J loses rank) it changes
    smoothly while the exact projector jumps by a rank-one block where rank_tol truncates (the
    resolved_rate chatter of iiwa14_cad seed 18)."""
    damping_sq = 1e-4
    rng = np.random.default_rng(3)
    for _ in range(20):
        jac = model.jacobian(rng.uniform(-2.0, 2.0, 7))
        _, sigma, vt = np.linalg.svd(jac)
        weights = np.ones(7)
        weights[:3] = damping_sq / (sigma**2 + damping_sq)
        np.testing.assert_allclose(null_space_projector(jac, damping_sq), vt.T @ np.diag(weights) @ vt, atol=1e-12)
    q = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # joint 2 pitched, the elbow stretched
    exact, damped = [], []
    for q4 in (1e-6, 1e-4):  # J's smallest singular value 2e-7 / 2e-5 m: truncated / kept by rank_tol
        q[3] = q4
        exact.append(null_space_projector(model.jacobian(q)))
        damped.append(null_space_projector(model.jacobian(q), damping_sq))
    assert np.abs(exact[1] - exact[0]).max() > 0.5  # a 1e-4 rad step of the elbow flips a direction in or out
    assert np.abs(damped[1] - damped[0]).max() < 1e-3
    with pytest.raises(ValueError, match="damping_sq"):
        null_space_projector(jac, -1.0)


def test_waypoint_plan_passes_through_points_at_times_and_holds_after():
    plan = WaypointPlan(np.array([0.0, 5.0, 10.0]), np.array([[0, 0, 0], [1, 2, 3], [3, 2, 1.0]]))
    for t, point in [(0.0, [0, 0, 0]), (5.0, [1, 2, 3]), (10.0, [3, 2, 1]), (12.0, [3, 2, 1])]:
        p, v, _ = plan.sample(t)
        np.testing.assert_allclose(p, point)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="increasing"):
        WaypointPlan(np.array([0.0, 5.0, 5.0]), np.zeros((3, 2)))


def test_ik_reaches_random_reachable_targets_within_limits(model):
    rng = np.random.default_rng(11)
    lower, upper = IIWA14.position_limits
    for _ in range(200):
        target = model.fk(rng.uniform(lower, upper))
        result = solve_ik(model, target)
        assert result.converged, result
        assert result.error <= 1e-6
        assert np.linalg.norm(model.fk(result.q) - target) <= 1e-6  # independent of the solver's own figure
        assert np.all(result.q >= lower) and np.all(result.q <= upper)


def test_ik_slides_along_a_limit_it_starts_pinned_on(model):
    """Targets whose solution has one joint on the 5 deg margin, from starts that push that joint past it
    (clipped onto the margin) with the others off by 0.1 rad, without restarts: the free joints make up
    for the pinned one (before the clamped step, an iterate on the bound stalled short of the target)."""
    rng = np.random.default_rng(21)
    lower, upper = IIWA14.position_limits
    margin = np.radians(5.0)
    converged = 0
    for _ in range(100):
        q_star = rng.uniform(lower + 0.2, upper - 0.2)
        joint, high = int(rng.integers(7)), bool(rng.integers(2))
        q_star[joint] = upper[joint] - margin if high else lower[joint] + margin
        q_init = q_star + rng.normal(0.0, 0.1, 7)
        q_init[joint] = q_star[joint] + (0.2 if high else -0.2)
        result = solve_ik(model, model.fk(q_star), q_init=q_init, limit_margin_rad=margin, max_restarts=0)
        converged += result.converged
        assert np.all(result.q >= lower + margin - 1e-12) and np.all(result.q <= upper - margin + 1e-12)
    assert converged >= 98, converged


def test_ik_null_space_posture_is_closer_and_as_exact(model):
    rng = np.random.default_rng(12)
    lower, upper = IIWA14.position_limits
    q_null = np.array(REPORT_NULL_POSTURE)
    plain, posture = [], []
    for _ in range(60):
        target = model.fk(rng.uniform(lower, upper))
        a, b = solve_ik(model, target), solve_ik(model, target, q_null=q_null)
        assert a.converged and b.converged
        assert np.linalg.norm(model.fk(b.q) - target) <= 1e-6
        plain.append(np.linalg.norm(a.q - q_null))
        posture.append(np.linalg.norm(b.q - q_null))
    assert np.mean(posture) < 0.9 * np.mean(plain)


@pytest.mark.parametrize("target", REPORT_UNREACHABLE)
def test_ik_reports_the_reports_unreachable_targets(model, target):
    result = solve_ik(model, np.array(target))
    sphere = model.reach_sphere
    beyond_m = np.linalg.norm(np.array(target) - sphere.p_world_centre) - sphere.radius_m
    assert not result.converged
    assert result.error > 0.05
    assert beyond_m - 1e-9 <= result.error <= beyond_m + 0.005  # the closest point, at the reach sphere
    np.testing.assert_allclose(result.error, np.linalg.norm(model.fk(result.q) - target), atol=1e-12)


def test_ik_bad_target_is_a_value_error(model):
    with pytest.raises(ValueError, match="p_target"):
        solve_ik(model, np.array([0.1, np.nan, 0.5]))
    with pytest.raises(ValueError, match="p_target"):
        solve_ik(model, np.zeros(2))


def test_each_controller_returns_gravity_at_zero_error_and_velocity(model):
    rng = np.random.default_rng(2)
    lower, upper = IIWA14.position_limits
    zero = np.zeros(7)
    for _ in range(10):
        q = rng.uniform(lower, upper)
        p = model.fk(q)
        g = model.gravity(q)
        kp, kd = np.full(7, 100.0), np.full(7, 10.0)
        state = model.state(q)
        np.testing.assert_allclose(laws.joint_pd(state, zero, q_des=q, dq_des=zero, kp=kp, kd=kd), g, atol=1e-12)
        np.testing.assert_allclose(
            laws.resolved_rate(
                state,
                zero,
                task_error=laws.task_error(state, p),
                xdot_des=np.zeros(3),
                task_gain=20.0,
                kd=kd,
                pinv_damping_m=0.01,
                dq_max=IIWA14.velocity_limits,
            ),
            g,
            atol=1e-9,
        )
        np.testing.assert_allclose(
            laws.cartesian_impedance(
                state,
                zero,
                task_error=laws.task_error(state, p),
                xdot_des=np.zeros(3),
                stiffness=np.full(3, 1e3),
                cartesian_damping=np.full(3, 50.0),
                joint_damping_gain=0.1,
            ),
            g,
            atol=1e-9,
        )


def test_impedance_force_maps_through_jacobian_transpose(model):
    q = np.array([0.3, 0.6, -0.4, -1.2, 0.5, 0.8, 0.2])
    jac = model.jacobian(q)
    offset = np.array([0.01, -0.02, 0.005])
    tau = laws.cartesian_impedance(
        model.state(q),
        np.zeros(7),
        task_error=offset,
        xdot_des=np.zeros(3),
        stiffness=np.full(3, 1000.0),
        cartesian_damping=np.zeros(3),
        joint_damping_gain=0.0,
    )
    np.testing.assert_allclose(tau - model.gravity(q), jac.T @ (1000.0 * offset), atol=1e-9)


def test_impedance_speed_brake_acts_only_above_its_threshold(model):
    q = np.array([0.3, 0.6, -0.4, -1.2, 0.5, 0.8, 0.2])
    terms = {
        "task_error": np.zeros(3),
        "xdot_des": np.zeros(3),
        "stiffness": np.full(3, 1e3),
        "cartesian_damping": np.zeros(3),
    }
    brake = laws.SpeedBrake(laws.VelocityBand.symmetric(np.full(7, 1.0)), np.full(7, 5.0))
    dq = np.array([0.5, -2.0, 0.0, 0.0, 1.5, 0.0, -0.9])
    state = model.state(q)
    plain = laws.cartesian_impedance(state, dq, joint_damping_gain=0.0, **terms)
    braked = laws.cartesian_impedance(state, dq, joint_damping_gain=0.0, brake=brake, **terms)
    np.testing.assert_allclose(braked - plain, [0.0, 5.0, 0.0, 0.0, -2.5, 0.0, 0.0], atol=1e-12)


def test_resolved_rate_speed_cap_keeps_direction(model):
    q = np.array([0.3, 0.6, -0.4, -1.2, 0.5, 0.8, 0.2])
    kd = np.ones(7)
    far = model.fk(q) + np.array([0.5, 0.0, 0.0])
    terms = {
        "task_error": far - model.fk(q),
        "xdot_des": np.zeros(3),
        "task_gain": 20.0,
        "kd": kd,
        "pinv_damping_m": 0.01,
    }
    state = model.state(q)
    uncapped = laws.resolved_rate(state, np.zeros(7), **terms) - model.gravity(q)
    capped = laws.resolved_rate(state, np.zeros(7), dq_max=np.full(7, 0.1), **terms) - model.gravity(q)
    assert np.max(np.abs(capped)) == pytest.approx(0.1)
    np.testing.assert_allclose(capped / np.linalg.norm(capped), uncapped / np.linalg.norm(uncapped), atol=1e-12)


def test_resolved_rate_speed_brake_acts_only_above_its_threshold(model):
    q = np.array([0.3, 0.6, -0.4, -1.2, 0.5, 0.8, 0.2])
    terms = {
        "task_error": np.zeros(3),
        "xdot_des": np.zeros(3),
        "task_gain": 20.0,
        "kd": np.ones(7),
        "pinv_damping_m": 0.01,
    }
    brake = laws.SpeedBrake(laws.VelocityBand.symmetric(np.full(7, 1.0)), np.full(7, 5.0))
    dq = np.array([0.5, -2.0, 0.0, 0.0, 1.5, 0.0, -0.9])
    state = model.state(q)
    plain = laws.resolved_rate(state, dq, **terms)
    braked = laws.resolved_rate(state, dq, brake=brake, **terms)
    np.testing.assert_allclose(braked - plain, [0.0, 5.0, 0.0, 0.0, -2.5, 0.0, 0.0], atol=1e-12)
    slow = np.full(7, 0.9)
    assert laws.speed_brake(slow, brake) is None


def test_limit_avoidance_pushes_only_joints_near_a_limit_and_away_from_it():
    lower, upper = IIWA14.position_limits
    zone = np.deg2rad(20.0)
    rng = np.random.default_rng(4)
    near = 0
    for _ in range(500):
        q = rng.uniform(lower, upper)
        v = laws.limit_avoidance_velocity(q, position_limits=IIWA14.position_limits, zone_rad=zone, gain_per_s=8.0)
        depth_low, depth_high = zone - (q - lower), zone - (upper - q)
        inside = (depth_low > 0) | (depth_high > 0)
        near += int(inside.sum())
        assert np.all(v[~inside] == 0.0)
        assert np.all(v[depth_low > 0] > 0.0) and np.all(v[depth_high > 0] < 0.0)
        np.testing.assert_allclose(np.abs(v[inside]), 8.0 * np.maximum(depth_low, depth_high)[inside], rtol=1e-12)
    assert near > 100  # the sample put joints into the zones, not only far from the limits


@pytest.mark.parametrize("seed", [1119, 1408])
def test_resolved_rate_reaches_its_former_misses_within_the_speed_limits(seed):
    """Seed 1119 was missed by 146 mm (joint 2 held at its velocity band short of the goal) before the
    null-space limit avoidance; seed 1408 ran joint 3 at 1.04x its speed limit before the brake."""
    from baselines.evaluation.episode import run_episode

    env = gym.make("IiwaReach-v0", goal_sampling="random")
    result = run_episode(env, make_policy("resolved_rate", env), seed=seed)
    env.close()
    assert result.success and max(result.deadline_errors_m) < 1e-3
    assert max(result.peak_speed_fraction) < 1.0 and result.at_limit_fraction == 0.0


@pytest.mark.parametrize("seed", [1194, 1376])
def test_impedance_keeps_off_the_stops_its_null_space_drifted_into(seed):
    """Without the posture term the report's impedance let its null space drift 150 deg from the plan:
    joint 3 on its 170 deg stop in both seeds, and joint 1 at 1.16x its speed limit in 1376."""
    from baselines.evaluation.episode import run_episode

    env = gym.make("IiwaReach-v0", goal_sampling="random")
    result = run_episode(env, make_policy("impedance", env), seed=seed)
    env.close()
    assert result.success and max(result.deadline_errors_m) < 1e-3
    assert max(result.peak_speed_fraction) < 1.0 and result.at_limit_fraction == 0.0
    assert result.limit_clearance_rad > np.deg2rad(1.0)


def test_posture_velocity_is_clipped_to_a_fraction_of_the_limits_or_to_a_faster_plan():
    """Within POSTURE_SPEED_FRACTION of the limits where the plan is slower; where the plan's dq_post is
    faster it passes whole (clipping it made the impedance's null space fall behind the plan), the
    correction may slow it but not speed it up; never past the speed limits."""
    from baselines.control.controllers import POSTURE_GAIN_PER_S, POSTURE_SPEED_FRACTION

    policy = make_controller("impedance")
    limit = POSTURE_SPEED_FRACTION * policy.dq_max
    q = np.zeros(7)
    near = 0.25 * limit / POSTURE_GAIN_PER_S
    slow = 0.5 * limit
    np.testing.assert_allclose(policy.posture_velocity(q, q + near, slow), 0.75 * limit)
    np.testing.assert_allclose(policy.posture_velocity(q, q + 1.0, slow), limit)
    np.testing.assert_allclose(policy.posture_velocity(q, q - 1.0, slow), -limit)
    fast = 0.9 * policy.dq_max  # faster than the fraction
    np.testing.assert_allclose(policy.posture_velocity(q, q, fast), fast)
    np.testing.assert_allclose(policy.posture_velocity(q, q + 1.0, fast), fast)
    np.testing.assert_allclose(policy.posture_velocity(q, q - near, fast), fast - 0.25 * limit)
    too_fast = 1.5 * policy.dq_max  # a plan past the speed limits is followed at the limits
    np.testing.assert_allclose(policy.posture_velocity(q, q, too_fast), policy.dq_max)
    np.testing.assert_allclose(policy.posture_velocity(q, q, -too_fast), -policy.dq_max)


def test_impedance_keeps_up_with_a_fast_joint_path_segment():
    """Seed 1208's second segment follows the joint path's image with joint 2 at up to 0.98 rad/s; with the
    posture velocity clipped whole to 0.44 rad/s the null space fell behind, joints 3 and 6 took the motion
    and joint 6 sat on its 120 deg stop from t = 8 s (5.7 mm at the deadline, 5 % of steps clipped)."""
    from baselines.control.controllers import LIMIT_MARGIN_RAD
    from baselines.evaluation.episode import run_episode

    env = gym.make("IiwaReach-v0", goal_sampling="random")
    result = run_episode(env, make_policy("impedance", env), seed=1208)
    env.close()
    assert result.success and max(result.deadline_errors_m) < 1e-3
    assert result.clipped_fraction == 0.0 and max(result.peak_speed_fraction) < 1.0
    assert result.limit_clearance_rad > LIMIT_MARGIN_RAD


@pytest.mark.parametrize("name", ["joint_pd_ik", "resolved_rate", "impedance"])
@pytest.mark.parametrize("env_id", ["IiwaReach-v0", "IiwaReachRL-v0"])
@pytest.mark.parametrize("obs_error_scale_m", [None, 0.01])
def test_each_policy_reaches_the_report_goals_within_1_mm(name, env_id, obs_error_scale_m):
    """On the report's env and on the RL env (100 Hz, background g(q) and damping, actions of a
    tenth of the torque range or less), with and without the error features: the policy reads the
    observation through the env's layout and acts through its actuation."""
    env = gym.make(env_id, obs_error_scale_m=obs_error_scale_m)
    policy = make_policy(name, env)
    obs, info = env.reset(seed=0)
    policy.reset(obs, info)
    done = False
    clipped = False
    peak_speed = np.zeros(7)
    while not done:
        action = policy(obs)
        assert action.shape == (7,) and np.all(np.abs(action) <= 1.0)
        obs, _, terminated, truncated, info = env.step(action)
        clipped |= bool(np.any(np.abs(info["tau"]) >= IIWA14.torque_limits))
        peak_speed = np.maximum(peak_speed, np.abs(env.unwrapped.qvel))
        done = terminated or truncated
    env.close()
    assert info["is_success"]
    assert np.all(info["deadline_errors"] <= 1e-3), info["deadline_errors"]
    assert not clipped
    assert np.all(peak_speed <= IIWA14.velocity_limits), peak_speed / IIWA14.velocity_limits


@pytest.mark.parametrize(
    "background", [{"gravity_compensation": True}, {"background_damping": RL_KWARGS["background_damping"]}]
)
def test_policy_cancels_the_envs_background_torques(background):
    """With the env adding g(q) or -D dq, the policy takes it back out: the applied torques are the same."""
    torques = {}
    for name, kwargs in (("plain", {}), ("background", background)):
        env = gym.make("IiwaReach-v0", **kwargs)
        policy = make_policy("joint_pd_ik", env)
        obs, info = env.reset(seed=0)
        policy.reset(obs, info)
        for _ in range(300):
            obs, *_, info = env.step(policy(obs))
        torques[name] = info["tau"]
        assert np.max(np.abs(env.unwrapped.qvel)) > 0.01  # moving, so the damping matters
        env.close()
    np.testing.assert_allclose(torques["background"], torques["plain"], atol=1e-3)


def test_unknown_policy_and_gain_and_unreachable_goal_are_clear_errors():
    env = gym.make("IiwaReach-v0")
    with pytest.raises(ValueError, match="known policies: joint_pd_ik, resolved_rate, impedance"):
        make_policy("lqr", env)
    with pytest.raises(ValueError, match="unknown gains"):
        make_policy("impedance", env, kp=[1.0] * 7)
    env.close()
    # Inside the reach sphere's bound but not reachable: the shoulder itself, which the folded arm cannot come
    # closer to than 0.33 m. (The base origin, used before, is reachable within the joint limits by folding,
    # joints 2 and 3 on their stops: the IK found it once it stopped stalling on pinned joints.)
    env = gym.make("IiwaReach-v0", goals=[[0.0, 0.0, 0.36], [0.3, 0.5, 0.9]])
    policy = make_policy("joint_pd_ik", env)
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"goal 0 .* unreachable"):
        policy.reset(obs, info)
    env.close()


def test_policy_before_reset_is_a_clear_error():
    env = gym.make("IiwaReach-v0")
    policy = make_policy("impedance", env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        policy(obs)
    env.close()


def test_cartesian_plan_posture_velocity_is_continuous_and_the_derivative_of_its_position():
    """The posture through the IK samples of a straight segment: dq_post is d q_post / dt (central
    differences) and has no jump at the samples (piecewise linear, it jumped, and the designed velocity
    loop turned a jump into a clipped torque)."""
    from baselines.control.cartesian_plan import LINE_SAMPLES, CartesianPlan

    env = gym.make("ArmReach-v0", robot="panda", goal_sampling="random")
    policy = make_policy("resolved_rate", env)
    obs, info = env.reset(seed=0)
    policy.reset(obs, info)
    plan: CartesianPlan = policy.controller.ee_plan
    env.close()
    assert plan.line_verdicts[0] == "straight"
    deadline = float(info["deadlines"][0])
    times = np.linspace(0.01, deadline - 0.01, 4001)
    samples = [plan.sample(t) for t in times]
    q_post = np.array([s[2] for s in samples])
    dq_post = np.array([s[3] for s in samples])
    step = times[1] - times[0]
    # central differences err by about step / 2 times the acceleration jump at a sample
    np.testing.assert_allclose(dq_post[1:-1], (q_post[2:] - q_post[:-2]) / (2 * step), atol=5e-4)
    largest_jump = np.max(np.abs(np.diff(dq_post, axis=0)))
    assert largest_jump < 1e-2  # rad/s between samples 2.5 ms apart (piecewise linear: jumps of 0.1-0.2)
    # the curve passes through the IK samples (at the quintic's blend b = i / (LINE_SAMPLES - 1))
    postures = plan.line_postures[0]
    assert postures.shape[0] == LINE_SAMPLES
    np.testing.assert_allclose(plan.sample(deadline - 1e-9)[2], postures[-1], atol=1e-6)
