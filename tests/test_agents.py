"""SB3 agents: training CLI (sac, ppo, HER), saving, loading, and scoring through the evaluator.

Needs the `rl` extra (CI installs it); the core package and its other tests run without torch.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import iiwa_env
from baselines.evaluation.episode import run_episode
from baselines.learning.agents import load_agent

ROOT = Path(__file__).resolve().parents[1]
SHORT_TASK = {"deadlines": [0.2, 0.4]}  # 40 decisions per episode at 100 Hz

SMALL_HYPERPARAMS = """
IiwaReachRL-v0:
  n_timesteps: 300
  policy: 'MlpPolicy'
  normalize: true
  learning_starts: 100
  batch_size: 32
  buffer_size: 2000
  train_freq: 4
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[32, 32])"
"""

SMALL_PPO = """
IiwaReachRL-v0:
  n_timesteps: 256
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 128
  batch_size: 64
  n_epochs: 2
  policy_kwargs: "dict(net_arch=[32, 32])"
"""


def train(tmp_path: Path, algo: str, yml: str, *extra: str) -> subprocess.CompletedProcess:
    conf = tmp_path / f"{algo}.yml"
    conf.write_text(yml)
    out = tmp_path / "run"
    args = [
        sys.executable,
        str(ROOT / "scripts" / "train.py"),
        "--algo",
        algo,
        "--hyperparams",
        str(conf),
        "--out",
        str(out),
        "--env-kwargs",
        json.dumps(SHORT_TASK),
        "--eval-freq",
        "200",
        "--eval-episodes",
        "1",
        "--checkpoint-freq",
        "200",
        "--no-progress",
        *extra,
    ]
    return subprocess.run(args, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize(("algo", "yml"), [("sac", SMALL_HYPERPARAMS), ("ppo", SMALL_PPO)])
def test_train_save_load_and_score_on_the_report_env(tmp_path, algo, yml):
    done = train(tmp_path, algo, yml)
    assert done.returncode == 0, done.stderr
    out = tmp_path / "run"
    for name in ("model.zip", "vecnormalize.pkl", "config.json"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("rl_model_*_steps.zip"))
    evaluations = np.load(out / "eval" / "evaluations.npz")
    assert "successes" in evaluations.files  # EvalCallback saw is_success at the episode ends
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    log = (out / "eval" / "deadline_log.csv").read_text().splitlines()
    assert log[0] == "timesteps,wall_minutes,success_rate,goal1_error_m,goal2_error_m" and len(log) >= 2
    assert 0.0 < float(log[1].split(",")[1]) < 5.0  # minutes since training started
    for axis in ("timesteps", "wall_minutes"):
        figure = tmp_path / f"curve_{axis}.png"
        curve = subprocess.run(
            [sys.executable, str(ROOT / "scripts" / "learning_curve.py"), str(out), "--x", axis, "--out", str(figure)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert curve.returncode == 0, curve.stderr
        assert figure.stat().st_size > 5_000
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == algo and config["timesteps"] >= 256
    assert config["env_kwargs_resolved"]["control_freq"] == 100

    agent = load_agent(out)
    env = gym.make("IiwaReach-v0", **SHORT_TASK)  # 1 kHz, no gravity compensation, full-scale actions
    result = run_episode(env, agent.bind(env), seed=0)
    env.close()
    assert len(result.deadline_errors_m) == 2 and np.all(np.isfinite(result.deadline_errors_m))
    assert result.policy == f"{algo}:run"


def test_train_with_two_subprocess_workers(tmp_path):
    done = train(tmp_path, "sac", SMALL_HYPERPARAMS, "--n-envs", "2", "--timesteps", "200")
    assert done.returncode == 0, done.stderr
    assert len(list((tmp_path / "run" / "monitor").glob("*.monitor.csv"))) == 2


def test_train_with_a_feature_on_the_batched_vector_env_scores_with_it(tmp_path):
    """`--obs-feature` extends what the model sees in training (batched arms and the evaluation env alike),
    config.json names it, and the bound agent appends it again: its action on the scoring env is the
    model's own on the extended, normalised observation."""
    from baselines.policies.features import JacobianError

    extra = ("--obs-feature", "jacobian_error", "--vec-env", "batched", "--n-envs", "2")
    done = train(tmp_path, "ppo", SMALL_PPO, *extra)
    assert done.returncode == 0, done.stderr
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["obs_feature"] == "jacobian_error"
    agent = load_agent(tmp_path / "run")
    env = gym.make("IiwaReachRL-v0", **SHORT_TASK)
    feature = JacobianError(env)
    assert agent.model.observation_space.shape == (feature.size,) == (env.observation_space.shape[0] + 14,)
    policy = agent.bind(env)
    obs, info = env.reset(seed=3)
    policy.reset(obs, info)
    for _ in range(3):
        expected, _ = agent.model.predict(agent.vec_normalize.normalize_obs(feature(obs)), deterministic=True)
        action = policy(obs)
        np.testing.assert_allclose(action, np.clip(expected, -1.0, 1.0), atol=1e-6)
        obs, *_ = env.step(action)
    env.close()


def test_wall_time_budget_stops_training_and_checkpoints_load(tmp_path):
    done = train(tmp_path, "sac", SMALL_HYPERPARAMS, "--timesteps", "100000", "--max-wall-minutes", "0.25")
    assert done.returncode == 0, done.stderr
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert 200 <= config["timesteps"] < 100_000 and config["wall_time_s"] < 60
    checkpoint = sorted((tmp_path / "run" / "checkpoints").glob("rl_model_*_steps.zip"))[0]
    agent = load_agent(checkpoint)
    assert agent.vec_normalize is not None and agent.name.startswith("sac:run@")
    assert agent.interface["control_freq"] == 100
    assert agent.interface["actuation"] == gym.make("IiwaReachRL-v0").unwrapped.actuation.to_dict()
    best = load_agent(tmp_path / "run" / "best" / "best_model.zip")  # saved with the statistics of its time
    assert best.vec_normalize is not None and best.name == "sac:run@best"
    (tmp_path / "run" / "best" / "vecnormalize.pkl").unlink()
    with pytest.raises(ValueError, match="no statistics"):
        load_agent(tmp_path / "run" / "best" / "best_model.zip")


def test_resume_from_a_checkpoint_continues_the_step_count(tmp_path):
    assert train(tmp_path, "sac", SMALL_HYPERPARAMS).returncode == 0
    checkpoint = sorted((tmp_path / "run" / "checkpoints").glob("rl_model_*_steps.zip"))[-1]
    other = train(tmp_path, "sac", SMALL_HYPERPARAMS, "--resume", str(checkpoint), "--obs-feature", "jacobian_error")
    assert other.returncode == 2 and "Traceback" not in other.stderr
    assert "was trained with --obs-feature None, not jacobian_error" in other.stderr
    done = train(tmp_path, "sac", SMALL_HYPERPARAMS, "--resume", str(checkpoint), "--timesteps", "200")
    assert done.returncode == 0, done.stderr
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["timesteps"] > 300


def test_her_with_goal_dict_observations(tmp_path):
    done = train(tmp_path, "sac", SMALL_HYPERPARAMS, "--her")
    assert done.returncode == 0, done.stderr
    agent = load_agent(tmp_path / "run")
    assert agent.obs_mode == "goal_dict"
    env = gym.make("IiwaReach-v0", obs_mode="goal_dict", **SHORT_TASK)
    result = run_episode(env, agent.bind(env), seed=0)
    env.close()
    assert np.all(np.isfinite(result.deadline_errors_m))
    flat_env = gym.make("IiwaReach-v0")
    with pytest.raises(ValueError, match="obs_mode"):
        agent.bind(flat_env)
    flat_env.close()


def test_bound_agent_on_the_1khz_env_reproduces_its_training_env(tmp_path):
    """Held actions + added g(q), damping and error features on IiwaReach-v0 give the IiwaReachRL-v0
    trajectory (to float32 rounding of the q the gravity term reads), so agents are scored on the
    dynamics and observations they learnt."""
    assert train(tmp_path, "sac", SMALL_HYPERPARAMS).returncode == 0
    agent = load_agent(tmp_path / "run")
    rl_env = gym.make("IiwaReachRL-v0", **SHORT_TASK)
    rl_layout = rl_env.unwrapped.obs_layout
    obs, _ = rl_env.reset(seed=3)
    q_rl = []
    for _ in range(20):
        action, _ = agent.model.predict(agent.vec_normalize.normalize_obs(obs), deterministic=True)
        obs, *_ = rl_env.step(action)
        q_rl.append(rl_layout.unpack(obs).q)
    kwargs = {
        **iiwa_env.RL_KWARGS,
        "control_freq": 1000,
        "gravity_compensation": False,
        "background_damping": 0.0,
        "action_scale": 1.0,
        "obs_error_scale_m": None,
    }
    fast_env = gym.make("IiwaReach-v0", **{**kwargs, **SHORT_TASK})
    policy = agent.bind(fast_env)
    fast_layout = fast_env.unwrapped.obs_layout
    obs, info = fast_env.reset(seed=3)
    policy.reset(obs, info)
    q_fast = []
    for step in range(200):
        obs, *_ = fast_env.step(policy(obs))
        if step % 10 == 9:
            q_fast.append(fast_layout.unpack(obs).q)
    np.testing.assert_allclose(q_fast, q_rl, atol=1e-4)
    assert np.max(np.abs(np.array(q_rl[-1]) - q_rl[0])) > 1e-3  # the arm moved
    assert policy._feature_scale_m == 0.01 and fast_layout.error_features is None
    rl_env.close()
    fast_env.close()


def test_a_run_saved_without_its_interface_is_refused_naming_what_is_missing(tmp_path):
    """A config.json without the actuation, layout and rate the agent was trained on is refused with a clear
    ValueError naming the missing keys, rather than guessed from today's registered env; the same run with them
    loads and scores."""
    assert train(tmp_path, "sac", SMALL_HYPERPARAMS).returncode == 0
    config_path = tmp_path / "run" / "config.json"
    config = json.loads(config_path.read_text())
    env = gym.make("IiwaReach-v0", **SHORT_TASK)
    assert np.all(np.isfinite(run_episode(env, load_agent(tmp_path / "run").bind(env), seed=0).deadline_errors_m))
    env.close()
    for key in ("control_freq", "actuation", "obs_layout"):
        config.pop(key)
    config_path.write_text(json.dumps(config))
    with pytest.raises(ValueError, match=r"has no control_freq, actuation, obs_layout in its config\.json"):
        load_agent(tmp_path / "run")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--algo", "a2c"], "unknown algorithm"),
        (["--env-kwargs", "{oops"], "not valid JSON"),
        (["--resume", "/no/such/checkpoint.zip"], "no checkpoint"),
        (["--algo", "ppo", "--her"], "off-policy"),
        (["--obs-feature", "ik"], "--obs-feature: obs_feature must be None or one of"),
        (["--algo", "sac", "--her", "--obs-feature", "jacobian_error"], "--her trains on goal dicts"),
    ],
)
def test_train_bad_arguments_are_one_clear_line(args, message):
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "train.py"), *args, "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert message in done.stderr and "Traceback" not in done.stderr


def test_evaluate_missing_model_is_one_clear_line():
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "evaluate.py"), "--model", "/no/such/run"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "no model file" in done.stderr and "Traceback" not in done.stderr


def test_rl_zoo3_trains_from_the_projects_hyperparameter_file(tmp_path):
    pytest.importorskip("rl_zoo3")
    args = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "sac",
        "--env",
        "IiwaReachRL-v0",
        "--gym-packages",
        "iiwa_env",
        "-conf",
        str(ROOT / "hyperparams" / "sac.yml"),
        "-n",
        "300",
        "--log-folder",
        str(tmp_path),
        "--eval-freq",
        "-1",
        "-params",
        "learning_starts:100",
        "batch_size:32",
        "--env-kwargs",
        "deadlines:[0.2,0.4]",
    ]
    done = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert list(tmp_path.rglob("IiwaReachRL-v0.zip"))


SHIPPED = ROOT / "models" / "iiwa14-reach-random"
PURE_RL = ROOT / "models" / "iiwa14-reach-random-ppo"
PRECISE = ROOT / "models" / "iiwa14-reach-precise"
WITHIN_LIMITS = ROOT / "models" / "iiwa14-reach-rl"


@pytest.mark.parametrize(
    ("folder", "method", "seeds"),
    [
        # DAgger on the Markov expert (the shipped agent): 100 of seeds 1000-1099, all within the speed limits.
        (SHIPPED, "dagger", (1000, 1001, 1002)),
        # PPO from reward alone with the Jacobian terms: 478 of 1000-1499, these three within the speed limits.
        (PURE_RL, None, (1000, 1001, 1002)),
        # DAgger on the stiffer expert with its torque's factors: 500 of seeds 1000-1499, all within the speed limits.
        (PRECISE, "dagger", (1000, 1001, 1002)),
        # PPO from reward alone with the limit barrier, its learning rate annealed: 486 of 1000-1499, none at a limit.
        (WITHIN_LIMITS, None, (1000, 1001, 1002)),
    ],
)
def test_the_shipped_agents_load_and_reach_random_goals_on_the_report_env(folder, method, seeds):
    """The agents in the repository (no training): loaded, bound to IiwaReach-v0 at 1 kHz, and scored on
    seeded random-goal episodes they reached when they were evaluated."""
    assert sum(f.stat().st_size for f in folder.iterdir()) < 10e6
    agent = load_agent(folder)
    assert agent.name == f"ppo:{folder.name}" and agent.vec_normalize is not None
    assert json.loads((folder / "config.json").read_text()).get("method") == method
    env = gym.make("IiwaReach-v0", goal_sampling="random")
    policy = agent.bind(env)
    for seed in seeds:
        result = run_episode(env, policy, seed=seed)
        assert result.success, (seed, result.deadline_errors_m)
        assert max(result.peak_speed_fraction) < 1.0 and result.clipped_fraction == 0.0
    env.close()


def test_the_actor_layers_give_predicts_actions_to_the_bit():
    """`deterministic_action` is `predict(deterministic=True)` for PPO agents, to the bit, inside the action range
    and where the mean is clipped to it, and `predict` itself for a SAC agent."""
    from baselines.learning.agents import deterministic_action

    rng = np.random.default_rng(0)
    clipped = 0
    for folder in (PRECISE, ROOT / "models" / "iiwa14-pose-reach-random"):
        model = load_agent(folder).model
        for scale in (1.0, 30.0):
            for obs in rng.normal(0.0, scale, size=(100, model.observation_space.shape[0])).astype(np.float32):
                action = deterministic_action(model, obs)
                np.testing.assert_array_equal(action, model.predict(obs, deterministic=True)[0])
                clipped += int(np.sum(np.abs(action) == 1.0))
    assert clipped > 100  # the clipped branch was compared too
    from stable_baselines3 import SAC

    sac = SAC("MlpPolicy", gym.make("IiwaReachRL-v0"), seed=0, device="cpu")
    obs = np.zeros(sac.observation_space.shape, dtype=np.float32)
    np.testing.assert_array_equal(deterministic_action(sac, obs), sac.predict(obs, deterministic=True)[0])


def test_the_numpy_actor_gives_predicts_actions_one_at_a_time_and_batched():
    """`ActorLayers` (numpy float32) against SB3's `predict(deterministic=True)` (torch float32) on three shipped
    agents: within 5e-6 of the [-1, 1] range (float32 rounding of differently ordered sums), clipped alike; a
    batch's rows within 5e-6 of the single calls (BLAS sums a matrix product in another order). A SAC policy
    (squashed) has no numpy actor."""
    from stable_baselines3 import SAC

    from baselines.learning.actor import ActorLayers

    rng = np.random.default_rng(1)
    clipped = 0
    for name in ("iiwa14-reach-precise", "iiwa14-pose-reach-random", "iiwa14-reach-robust"):
        agent = load_agent(name)
        actor = agent.actor
        assert isinstance(actor, ActorLayers)
        batch = rng.normal(0.0, 10.0, size=(200, agent.model.observation_space.shape[0])).astype(np.float32)
        rows = actor(batch)
        for obs, row in zip(batch, rows, strict=True):
            expected = agent.model.predict(obs, deterministic=True)[0]
            np.testing.assert_allclose(actor(obs), expected, atol=5e-6, rtol=0)
            np.testing.assert_allclose(actor(obs), row, atol=5e-6, rtol=0)
            clipped += int(np.sum(np.abs(expected) == 1.0))
    assert clipped > 100  # the clipped branch was compared too
    assert ActorLayers.of(SAC("MlpPolicy", gym.make("IiwaReachRL-v0"), seed=0, device="cpu")) is None


def test_the_frozen_normaliser_gives_sb3s_normalised_observations_to_the_bit():
    """`ObsNormaliser` against the loaded VecNormalize's `normalize_obs` on the shipped agents' statistics, one
    observation and rows, float32 and float64 inputs, far enough out that the clip acts; a dict normaliser has
    none (SB3's call stays)."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    from baselines.learning.actor import ObsNormaliser

    rng = np.random.default_rng(4)
    clipped = 0
    for name in ("iiwa14-reach-random", "iiwa14-reach-robust", "iiwa14-reach-rl"):
        agent = load_agent(name)
        vec_normalize = agent.vec_normalize
        normaliser = ObsNormaliser.of(vec_normalize)
        assert isinstance(normaliser, ObsNormaliser) and isinstance(agent.normalise, ObsNormaliser)
        size = vec_normalize.obs_rms.mean.shape[0]
        for dtype in (np.float32, np.float64):
            rows = (vec_normalize.obs_rms.mean + rng.normal(0.0, 40.0, size=(100, size))).astype(dtype)
            normed = normaliser(rows)
            assert normed.dtype == np.float32 and np.array_equal(normed, vec_normalize.normalize_obs(rows))
            assert all(np.array_equal(normaliser(row), vec_normalize.normalize_obs(row)) for row in rows)
            clipped += int(np.sum(np.abs(normed) == vec_normalize.clip_obs))
    assert clipped > 100  # the clip was compared too
    flat, by_key = RunningMeanStd(shape=(3,)), {"observation": RunningMeanStd(shape=(3,))}
    for norm_obs, obs_rms in ((True, by_key), (False, flat)):
        stand_in = SimpleNamespace(norm_obs=norm_obs, obs_rms=obs_rms, epsilon=1e-8, clip_obs=10.0)
        assert ObsNormaliser.of(stand_in) is None


def test_the_precise_agent_ends_within_half_a_millimetre_where_the_first_agent_does_not():
    """On seeds 1000-1002 the stiffer expert's agent ends within 0.5 mm at both deadlines (measured 0.06-0.12
    mm), and the first agent's median of 0.89 mm puts it outside that on at least one of them: the test tells
    the two models apart, so it fails if the precise model's files were the other's."""
    env = gym.make("IiwaReach-v0", goal_sampling="random")
    worst_mm = {}
    for folder in (PRECISE, SHIPPED):
        policy = load_agent(folder).bind(env)
        worst_mm[folder.name] = [
            1e3 * max(run_episode(env, policy, seed=s).deadline_errors_m) for s in (1000, 1001, 1002)
        ]
    env.close()
    assert max(worst_mm[PRECISE.name]) < 0.5 < max(worst_mm[SHIPPED.name]), worst_mm


def test_the_robustness_study_scores_an_agent_after_the_laws_on_the_same_episodes():
    """An agent row of `run_sweeps` is the bound agent's own episodes on the point's env: its errors equal
    `run_episode` on an env made with the point's keywords, and it follows the laws' rows at each point."""
    from baselines.evaluation.robustness import run_sweeps

    agent = load_agent(SHIPPED)
    sweeps = {"payload_mass": ("payload", [0.0, 5.0])}
    rows = run_sweeps(sweeps, 1, ["joint_pd_ik"], first_seed=1000, agents={agent.name: agent.bind})
    assert [(r["value"], r["policy"]) for r in rows] == [
        (0.0, "joint_pd_ik"),
        (0.0, agent.name),
        (5.0, "joint_pd_ik"),
        (5.0, agent.name),
    ]
    for row in rows[1::2]:
        env = gym.make("IiwaReach-v0", goal_sampling="random", payload_mass=row["value"])
        result = run_episode(env, agent.bind(env), seed=1000)
        env.close()
        assert row["max_error_mm"] == pytest.approx(1e3 * max(result.deadline_errors_m), rel=1e-12)
    assert rows[1]["success_rate"] == 1.0 and rows[3]["max_error_mm"] > 10.0  # 5 kg, unknown to it, pulls it off


def test_the_robustness_script_takes_agents_without_laws(tmp_path):
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "robustness.py"), "--policies", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2 and "nothing to score: give --policies or --model" in done.stderr
    assert "Traceback" not in done.stderr


ROBUST = ROOT / "models" / "iiwa14-reach-robust"
ROBUST_SEEDS = (1000, 1001, 1002)
"""Seeds of the robustness study's combined draw it reached when scored on 500 (seeds 1000-1499)."""


def test_the_robust_agent_holds_the_drawn_payload_where_the_nominal_agents_fall():
    """The shipped robust agent (DAgger on robust_goal_impedance, seeing its compensation estimate), bound to
    IiwaReach-v0 under the robustness study's combined draw (payload 0-14 kg, friction 0-1 N m, noise, delay
    0-3 ms): seeded episodes it reached when evaluated, within the speed limits; the precise agent, trained on
    the nominal arm, misses the first of them."""
    from baselines.evaluation.robustness import COMBINED_KWARGS

    assert sum(f.stat().st_size for f in ROBUST.iterdir()) < 10e6
    agent = load_agent(ROBUST)
    assert agent.interface["obs_feature"] == "robust_terms" and agent.interface["control_freq"] == 1000
    env = gym.make("IiwaReach-v0", goal_sampling="random", **COMBINED_KWARGS)
    policy = agent.bind(env)
    for seed in ROBUST_SEEDS:
        result = run_episode(env, policy, seed=seed)
        assert result.success, (seed, result.deadline_errors_m)
        assert max(result.peak_speed_fraction) < 1.0 and result.clipped_fraction == 0.0
    fallen = run_episode(env, load_agent(PRECISE).bind(env), seed=ROBUST_SEEDS[0])
    assert not fallen.success
    env.close()


POSE = ROOT / "models" / "iiwa14-pose-reach-random"
POSE_SEEDS = (1000, 1001, 1253)
"""Seeds it reached when scored on 500 (seeds 1000-1499: 499 reached, all within the speed limits); 1253's second
leg was longer than the deadline for the expert whose goal postures were all solved from the start posture."""


def test_the_pose_agent_reaches_random_pose_goals_on_the_report_env():
    """The shipped pose agent (DAgger on goal_posture_rate, seeing the goal-posture offset), loaded with no
    training and bound to IiwaPoseReach-v0 at 1 kHz: seeded random pose goals it reached when it was
    evaluated, within 1 cm and 0.05 rad, within the speed limits and with no torque clipped."""
    assert sum(f.stat().st_size for f in POSE.iterdir()) < 10e6
    agent = load_agent(POSE)
    assert agent.interface["obs_feature"] == "chained_goal_posture" and agent.obs_layout.goal_type == "pose"
    env = gym.make("IiwaPoseReach-v0", goal_sampling="random")
    policy = agent.bind(env)
    for seed in POSE_SEEDS:
        result = run_episode(env, policy, seed=seed)
        assert result.success, (seed, result.deadline_errors_m, result.deadline_rotation_errors_rad)
        assert max(result.peak_speed_fraction) < 1.0 and result.clipped_fraction == 0.0
    env.close()


def test_the_agent_benchmark_times_every_path_and_the_bound_agent_beside_its_env_step():
    from baselines.benchmarks.policies import agent_action_figures, bound_agent_figures

    action = agent_action_figures(20)
    assert all(
        action[f"{key}_us"] > 0.0 and action[f"{key}_p99_us"] >= action[f"{key}_us"]
        for key in ("predict", "layers", "numpy")
    )
    assert action["ratio"] == pytest.approx(action["predict_us"] / action["layers_us"])
    bound = bound_agent_figures(50)
    assert bound["action_us"] > 0.0 and bound["step_us"] > 0.0
    assert bound["ratio"] == pytest.approx(bound["action_us"] / bound["step_us"])
