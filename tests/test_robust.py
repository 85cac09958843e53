"""Gains for a control rate and a loop delay, the momentum observer and payload estimate, the
Cartesian plan and the joint-limit band: each checked against an independent source (polynomial
roots, PyBullet's dynamics, Pinocchio's RNEA, the report's straight quintic)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from baselines import make_controller, make_policy
from baselines.control import laws
from baselines.control.gains import IIWA_VELOCITY_GAINS_NMS
from baselines.control.loop_design import LoopTiming, delay_stability_bound
from baselines.control.observer import MomentumObserver, PayloadEstimator
from baselines.control.state_filter import JointPositionFilter
from baselines.control.trajectory import WaypointPlan
from baselines.evaluation.episode import run_episode
from iiwa_env.robots import IIWA14, ROBOTS, RobotModel


def spectral_radius(a: float, n: int) -> float:
    """Largest root modulus of z^(n+1) - z^n + a, the loop v[k+1] = v[k] - a v[k-n]."""
    coefficients = np.zeros(n + 2)
    coefficients[0], coefficients[1] = 1.0, -1.0
    coefficients[-1] += a
    return float(np.max(np.abs(np.roots(coefficients))))


@given(st.integers(min_value=0, max_value=12))
def test_the_delay_bound_is_where_the_delayed_loop_loses_stability(n):
    bound = delay_stability_bound(n)
    assert spectral_radius(0.98 * bound, n) < 1.0 < spectral_radius(1.02 * bound, n)


def test_designed_bandwidths_follow_the_period_and_the_delay():
    nominal = LoopTiming(1e-3)
    assert nominal.velocity_bandwidth_per_s == pytest.approx(600.0)
    assert LoopTiming(1e-2).velocity_bandwidth_per_s == pytest.approx(60.0)
    delayed = LoopTiming(1e-3, 0.005)
    assert delayed.delay_steps == pytest.approx(5.0)
    assert delayed.velocity_bandwidth_per_s == pytest.approx(0.3 * 2 * np.sin(np.pi / 22) / 1e-3)
    for bad in (-0.001, float("nan"), 2.0, "0.004"):
        with pytest.raises(ValueError, match="loop_delay_s"):
            LoopTiming(1e-3, bad)


def test_the_report_gains_are_kept_only_where_they_are_stable():
    env = gym.make("IiwaReach-v0")
    assert not make_policy("joint_pd_ik", env).gains.inertia_weighted
    for kwargs, delay in (({"control_freq": 100}, 0.0), ({}, 0.005)):
        slow = gym.make("IiwaReach-v0", **kwargs)
        assert make_policy("joint_pd_ik", slow, loop_delay_s=delay).gains.inertia_weighted
        with pytest.raises(ValueError, match="unstable at control_freq"):
            make_policy("joint_pd_ik", slow, loop_delay_s=delay, kd=IIWA_VELOCITY_GAINS_NMS, inertia_weighted=False)
        slow.close()
    with pytest.raises(ValueError, match="position loop of only"):
        make_policy("impedance", gym.make("IiwaReach-v0", control_freq=100), loop_delay_s=0.008)
    with pytest.raises(ValueError, match="robust must be True or False"):
        make_policy("impedance", env, robust="yes")
    env.close()


@pytest.mark.parametrize("control_freq", [100, 200, 500])
def test_every_law_reaches_random_goals_at_slower_rates(control_freq):
    env = gym.make("IiwaReach-v0", control_freq=control_freq, goal_sampling="random")
    for name in ("joint_pd_ik", "resolved_rate", "impedance"):
        policy = make_policy(name, env)
        for seed in (1000, 1003):
            result = run_episode(env, policy, seed=seed)
            assert result.success and max(result.deadline_errors_m) < 2e-3, (name, seed, result.deadline_errors_m)
            assert max(result.peak_speed_fraction) < 1.0 and result.clipped_fraction < 0.01, (name, seed)
    env.close()


def test_the_observer_reads_zero_when_the_model_is_right_while_the_arm_swings(make_env):
    """PyBullet integrates the arm under arbitrary torques; the observer's own model (Pinocchio's M, C,
    g) must then explain the momentum change, leaving only integration error."""
    env = make_env()
    observer = MomentumObserver(env.model, env.dt, bandwidth_per_s=50.0)
    obs, _ = env.reset(seed=3)
    observer.reset()
    phases = np.random.default_rng(0).uniform(0.0, 2.0 * np.pi, 7)
    kp, kd = np.array([600.0, 1500.0, 200.0, 500.0, 30.0, 30.0, 3.0]), np.array(IIWA_VELOCITY_GAINS_NMS)
    worst, fastest = 0.0, 0.0
    for k in range(2000):
        q, dq = env.obs_layout.joint_state(obs)
        residual = observer.update(q, dq)
        if k > 200:
            worst = max(worst, float(np.max(np.abs(residual))))
        fastest = max(fastest, float(np.max(np.abs(dq))))
        q_target = 0.6 * np.sin(2.0 * np.pi * k / 1000.0 + phases)
        tau = laws.joint_pd(env.model.state(q, jacobian=False), dq, q_des=q_target, dq_des=np.zeros(7), kp=kp, kd=kd)
        action = env.actuation.action(tau, q, dq)
        observer.commanded(env.actuation.torque(action, q, dq))
        obs, *_ = env.step(action)
    assert fastest > 1.0, "the arm did not move: the test exercised nothing"
    assert worst < 0.5, worst  # N m, against joint torques of tens of N m


def test_the_observer_finds_an_unknown_payload_and_the_estimate_its_mass(make_env):
    """Held still at a bent posture with the nominal g(q), a 5 kg payload's weight appears in the
    residual as -(g_true - g_nominal), the torques Pinocchio's RNEA gives the heavier model."""
    env = make_env(payload_mass=5.0)
    model = RobotModel(IIWA14)
    observer = MomentumObserver(model, env.dt, bandwidth_per_s=100.0)
    estimator = PayloadEstimator(model, env.dt, observer_bandwidth_per_s=100.0, rate_per_s=5.0)
    obs, info = env.reset(seed=0)
    policy = make_policy("joint_pd_ik", env)
    policy.reset(obs, info)
    observer.reset()
    estimator.reset()
    for _ in range(6000):
        q, dq = env.obs_layout.joint_state(obs)
        observer.update(q, dq)
        estimator.update(q, dq, observer)
        action = policy(obs)
        observer.commanded(env.actuation.torque(action, q, dq))
        obs, *_ = env.step(action)
    assert model.payload_kg == pytest.approx(5.0, rel=0.01)


@pytest.mark.parametrize("robot", ["iiwa14", "panda"])
def test_the_payload_derivatives_in_closed_form_are_the_heavier_models_difference(robot):
    """d p / d m and d (C^T dq - g) / d m from the payload point's Jacobian equal the full terms (crba,
    Pinocchio's Coriolis matrix and gravity) at one more kilogram minus those at the estimate."""
    model = RobotModel(ROBOTS[robot])
    estimator = PayloadEstimator(model, 0.001, observer_bandwidth_per_s=100.0, rate_per_s=5.0)
    rng = np.random.default_rng(0)
    lower, upper = model.spec.position_limits
    for payload_kg in (0.0, 3.5):
        model.set_payload_kg(payload_kg)
        for _ in range(10):
            q, dq = rng.uniform(lower, upper), rng.uniform(-2.0, 2.0, model.n_joints)
            terms = []
            for mass_kg in (payload_kg + 1.0, payload_kg):
                model.set_payload_kg(mass_kg)
                momentum = model.mass_matrix(q) @ dq
                terms.append((momentum, model.coriolis_matrix(q, dq).T @ dq - model.gravity(q)))
            dp, dbeta = estimator._derivatives(q, dq)
            np.testing.assert_allclose(dp, terms[0][0] - terms[1][0], atol=1e-10)
            np.testing.assert_allclose(dbeta, terms[0][1] - terms[1][1], atol=1e-10)
            assert np.abs(dbeta).max() > 0.1 and np.abs(dp).max() > 1e-3  # real, non-zero terms
        assert model.payload_kg == payload_kg


@pytest.mark.parametrize("name", ["joint_pd_ik", "resolved_rate", "impedance"])
def test_robust_variants_hold_the_rated_payload(name):
    env = gym.make("IiwaReach-v0", goal_sampling="random", payload_mass=14.0)
    nominal = run_episode(env, make_policy(name, env), seed=1002)
    robust_policy = make_policy(name, env, robust=True)
    robust = run_episode(env, robust_policy, seed=1002)
    env.close()
    assert not nominal.success  # 14 kg the model does not know: 4-60 cm off
    assert robust.success and max(robust.deadline_errors_m) < 2e-3, robust.deadline_errors_m
    assert max(robust.peak_speed_fraction) < 1.0 and robust.clipped_fraction < 0.01
    assert robust_policy.controller.model.payload_kg == pytest.approx(14.0, rel=0.01)


@given(st.lists(st.floats(min_value=-1.0, max_value=1.0), min_size=7, max_size=7))
def test_the_velocity_band_keeps_joints_off_their_limits(fractions):
    lower, upper = IIWA14.position_limits
    q = 0.5 * (lower + upper) + 0.5 * (upper - lower) * np.array(fractions)
    low, high = laws.velocity_band(
        q,
        position_limits=IIWA14.position_limits,
        dq_soft_limit=IIWA14.velocity_limits,
        limit_gain_per_s=2.0,
        margin_rad=0.1,
    )
    assert np.all(low <= high)
    inside = (q > lower + 0.1) & (q < upper - 0.1)
    assert np.all((low[inside] <= 0.0) & (high[inside] >= 0.0))
    assert np.all(high[q >= upper - 0.1] <= 0.0) and np.all(low[q <= lower + 0.1] >= 0.0)
    assert np.any(~inside) or np.all(inside)


def test_a_clear_segment_is_the_report_line_and_a_blocked_one_the_joint_path(make_env):
    env = make_env(goal_sampling="random")
    policy = make_policy("resolved_rate", env)
    kinds = set()
    for seed in range(1000, 1030):
        obs, info = env.reset(seed=seed)
        policy.reset(obs, info)
        plan = policy.controller.ee_plan
        line = WaypointPlan(plan.times_s, plan.points)
        for k, straight in enumerate(verdict == "straight" for verdict in plan.line_verdicts):
            kinds.add(straight)
            t = 0.5 * (plan.times_s[k] + plan.times_s[k + 1])
            p_des, pdot_des, q_post, _ = plan.sample(t)
            if straight:
                reference = line.sample(t)
                assert np.array_equal(p_des, reference[0]) and np.array_equal(pdot_des, reference[1])
            else:
                np.testing.assert_allclose(p_des, env.model.fk(q_post), atol=1e-12)
    assert kinds == {True, False}, "30 episodes should exercise both kinds of segment"


def test_the_position_filter_has_no_lag_on_consistent_motion_and_cuts_white_noise():
    """Against the analytic motion q = sin(3 t) (dq its derivative): the estimate follows it within the
    trapezoidal rule's error over the filter's memory, dt^3 max|d3q/dt3| / (12 a) = 1.1e-7 rad, where a
    first-order low-pass of the same bandwidth lags by ~0.1 rad; on a still arm with 0.01 rad of
    white noise the estimate's std is sqrt(a / (2 - a)) of it (a = bandwidth dt), the first-order filter's."""
    dt, bandwidth = 1e-3, 20.0
    t = np.arange(0.0, 3.0, dt)
    q, dq = np.sin(3.0 * t)[:, None], (3.0 * np.cos(3.0 * t))[:, None]
    q_filter = JointPositionFilter(dt, bandwidth)
    estimate = np.array([q_filter.update(qk, dqk) for qk, dqk in zip(q, dq, strict=True)])
    trapezoid_bound = dt**3 * 27.0 / (12.0 * bandwidth * dt)
    assert np.max(np.abs(estimate - q)) < 1.05 * trapezoid_bound
    low_pass, lagging = q[0].copy(), []
    for qk in q:
        low_pass = low_pass + bandwidth * dt * (qk - low_pass)
        lagging.append(low_pass.copy())
    assert np.max(np.abs(np.array(lagging) - q)) > 0.05

    rng = np.random.default_rng(0)
    noisy = rng.normal(0.0, 0.01, (40_000, 7))
    q_filter.reset()
    still = np.array([q_filter.update(qk, np.zeros(7)) for qk in noisy])[1000:]
    gain = bandwidth * dt
    assert np.std(still) == pytest.approx(0.01 * np.sqrt(gain / (2.0 - gain)), rel=0.05)
    with pytest.raises(ValueError, match="bandwidth_per_s and control_dt_s must be > 0"):
        JointPositionFilter(dt, 0.0)


@pytest.mark.parametrize("name", ["resolved_rate", "impedance"])
def test_robust_cartesian_laws_stay_under_the_speed_limits_with_sensor_noise(name):
    """0.01 rad (rad/s) of sensor noise at the near-singular straight-up start went through J^+ into the
    Cartesian laws' velocity command: joint 4 at 1.10x its limit in seed 1005 (resolved_rate), 1.14x in the
    study's impedance+robust. The robust laws see q through the complementary filter."""
    env = gym.make("IiwaReach-v0", goal_sampling="random", obs_noise_std=0.01)
    result = run_episode(env, make_policy(name, env, robust=True), seed=1005)
    env.close()
    assert result.success and max(result.deadline_errors_m) < 2e-3
    assert max(result.peak_speed_fraction) < 0.9 and result.clipped_fraction == 0.0


def _observer_loop_growth(*, law_gain: float, observer_gain: float, inertia_ratio: float, steps: int = 4000) -> float:
    """|v| after `steps` periods from v = 1 of one joint on a pure inertia `inertia_ratio` times lighter than the
    model: the law damps -a v, the momentum observer's estimate c (v - J) is subtracted, and its integral J
    advances by what it believes acted (MomentumObserver.update, normalised by the model's inertia and dt)."""
    v, integral = 1.0, 0.0
    for _ in range(steps):
        estimate = observer_gain * (v - integral)
        u = -law_gain * v - estimate
        v, integral = v + inertia_ratio * u, integral + u + estimate
    return abs(v)


@given(st.floats(0.1, 0.6), st.floats(0.05, 0.4))
def test_the_observer_on_a_lighter_link_is_stable_where_jurys_test_says(law_gain, observer_gain):
    """The bound IMPEDANCE_OBSERVER_FRACTION is chosen by: rho (2 (a + c) - a c) < 4."""
    bound = 4.0 / (2.0 * (law_gain + observer_gain) - law_gain * observer_gain)
    assert _observer_loop_growth(law_gain=law_gain, observer_gain=observer_gain, inertia_ratio=0.97 * bound) < 1e-3
    assert _observer_loop_growth(law_gain=law_gain, observer_gain=observer_gain, inertia_ratio=1.03 * bound) > 1e3


def test_impedances_observer_keeps_the_cad_wrist_stable_where_the_others_fraction_would_not():
    """a of joint 7 finite-differenced from the law itself, rho from both models' M_77 (Pinocchio)."""
    from baselines.control.controllers import OBSERVER_TO_VELOCITY_BANDWIDTH, Impedance

    controller = make_controller("impedance", robot="iiwa14", control_freq=1000)  # the law alone
    q = np.array(IIWA14.q_start)
    controller.reset(q, np.array([[0.5, 0.2, 0.6], [0.4, -0.3, 0.7]]), [3.0, 6.0])
    step_radps = 1e-4
    d_77 = (
        controller.torque(0.5, q, np.zeros(7))[6] - controller.torque(0.5, q, step_radps * np.eye(7)[6])[6]
    ) / step_radps
    dt_s, m_77 = 1e-3, RobotModel(IIWA14).mass_matrix(q)[6, 6]
    law_gain = dt_s * d_77 / m_77
    rho = m_77 / RobotModel(ROBOTS["iiwa14_cad"]).mass_matrix(q)[6, 6]
    timing = LoopTiming(dt_s)

    def jury(fraction: float) -> float:
        c = fraction * timing.velocity_bandwidth_per_s * dt_s
        return rho * (2.0 * (law_gain + c) - law_gain * c)

    assert 0.3 < law_gain < 0.45 and 3.0 < rho < 3.5
    assert jury(Impedance.observer_fraction) < 0.95 * 4.0 < 4.0 < jury(OBSERVER_TO_VELOCITY_BANDWIDTH)


def test_robust_impedance_is_clean_on_the_cad_plant(monkeypatch):
    """Seed 1000 of the plant study: at the others' observer fraction the wrist chatters at its torque limit."""
    from baselines.control.controllers import OBSERVER_TO_VELOCITY_BANDWIDTH, Impedance

    env = gym.make("IiwaReach-v0", goal_sampling="random", plant="iiwa14_cad")
    clean = run_episode(env, make_policy("impedance", env, robust=True), seed=1000)
    monkeypatch.setattr(Impedance, "observer_fraction", OBSERVER_TO_VELOCITY_BANDWIDTH)
    chatter = run_episode(env, make_policy("impedance", env, robust=True), seed=1000)
    env.close()
    assert clean.success and clean.clipped_fraction == 0.0 and clean.at_limit_fraction == 0.0
    assert max(clean.peak_speed_fraction) < 0.5
    assert chatter.clipped_fraction > 0.1 and max(chatter.peak_speed_fraction) > 10.0
