"""Learning from demonstrations: DAgger into a Stable-Baselines3 actor (needs the `rl` extra).

The expert runs on the learner's own env (IiwaReachRL-v0: 100 Hz, background g(q) and damping, scaled
torque actions), so its labels are actions of the very action space the agent has. It is a Markov law of
`baselines.policies.experts` (`goal_impedance`: its action is a function of the observation, so the learner can
match it everywhere) or one of the scripted baselines (`make_policy(name, env)`; they follow a plan the
observation does not show, and clones of them failed). Round 0 rolls out the expert; every later round
rolls out a mixture that takes the expert's action with probability `beta` (halved each round) and the
learner's otherwise, and labels every visited state with the expert's action (DAgger, Ross et al. 2011):
the learner is taught what to do in the states its own mistakes lead to, which plain behaviour cloning
never shows it.

The learner is the actor of an SB3 `PPO` MlpPolicy, fitted by weighted least squares on its mean
action, with observations normalised by a `VecNormalize` whose statistics come from the expert's
round. `save_run` writes what `baselines.learning.agents.load_agent` reads (model.zip, vecnormalize.pkl,
config.json), so a clone is scored like any trained agent and `scripts/train.py --resume` can fine-tune
it with PPO.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines.evaluation.episode import run_episode
from baselines.learning.agents import deterministic_action, deterministic_actions, training_interface
from baselines.learning.feature_envs import FeatureObservation
from baselines.learning.run_folder import RunFolder
from baselines.learning.vector_rollout import ArmRollout, ArmsEnv, OneArm, VectorArms, VectorRollouts, rollouts_rows
from baselines.policies.experts import EXPERTS, RobustGoalImpedance
from baselines.policies.features import RobustTerms, check_feature_name, make_feature
from baselines.policies.scripted import make_policy

TRAIN_SEED_BASE = 10_000_000
"""Episode seeds of the demonstrations start here (per run seed, 1,000,000 apart), and those of the
in-training evaluations at twice it: far from the scoring seeds of scripts/evaluate.py."""


@dataclass(frozen=True)
class DaggerConfig:
    """One DAgger run. `rounds` x `episodes_per_round` episodes of the env; after each round the actor
    is refitted on everything gathered so far for `updates_per_round` Adam steps. After the last round,
    `final_updates` more steps on all the data with the learning rate annealed from `learning_rate` to 0
    along a half cosine: a constant rate leaves the fit at the noise floor of its minibatches."""

    expert: str = "goal_impedance"
    expert_gains: dict | None = None
    rounds: int = 8
    episodes_per_round: int = 60
    updates_per_round: int = 2000
    beta_decay: float = 0.5
    batch_size: int = 2048
    learning_rate: float = 1e-3
    net_arch: tuple[int, ...] = (256, 256)
    log_std_init: float = -2.0
    eval_episodes: int = 20
    seed: int = 0
    final_updates: int = 0
    obs_feature: str | None = None
    """A feature of `baselines.policies.features.FEATURES` appended to what the learner sees, or None."""
    num_envs: int = 1
    """Arms whose episodes are played at once on the vector env (`vector_rollout`); 1: the single env, one episode at
    a time. Round 0 gives the same data either way; later rounds' mixtures draw in another order."""

    def __post_init__(self) -> None:
        for name in ("rounds", "episodes_per_round", "updates_per_round", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.beta_decay <= 1.0:
            raise ValueError(f"beta_decay must be in [0, 1], got {self.beta_decay}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate}")
        if self.eval_episodes < 0 or self.seed < 0 or self.final_updates < 0:
            raise ValueError("eval_episodes, seed and final_updates must be >= 0")
        check_feature_name(self.obs_feature)
        if isinstance(self.num_envs, bool) or not isinstance(self.num_envs, int) or self.num_envs < 1:
            raise ValueError(f"num_envs must be a whole number of arms >= 1, got {self.num_envs!r}")
        if self.episodes_per_round % self.num_envs:
            raise ValueError(
                f"num_envs {self.num_envs} needs episodes_per_round a multiple of num_envs, got episodes_per_round "
                f"{self.episodes_per_round}"
            )


class Learner:
    """The PPO actor being fitted and the normaliser in front of it, as a policy for `score`; `feature`
    (or None) extends each env observation into what the actor sees (`seen`)."""

    def __init__(
        self, model: PPO, normalizer: VecNormalize, feature: Callable[[Any], np.ndarray] | None = None
    ) -> None:
        self.model = model
        self.normalizer = normalizer
        self.feature = feature

    def seen(self, obs: Any) -> np.ndarray:
        """The actor's input before normalisation: the observation, extended by the feature if there is one
        (a stateful feature takes each step's observation once)."""
        return obs if self.feature is None else self.feature(obs)

    def act(self, seen: np.ndarray) -> np.ndarray:
        """The action, in [-1, 1], for what the actor sees (`seen(obs)`)."""
        return np.clip(deterministic_action(self.model, self.normalizer.normalize_obs(seen)), -1.0, 1.0)

    def act_rows(self, seen_rows: np.ndarray) -> np.ndarray:
        """`act` of each row, in one call of the actor."""
        return np.clip(deterministic_actions(self.model, self.normalizer.normalize_obs(seen_rows)), -1.0, 1.0)

    def mean_action(self, obs_norm: torch.Tensor) -> torch.Tensor:
        """The actor's mean action for normalised observations (what `predict(deterministic=True)` gives
        before clipping)."""
        policy = self.model.policy
        latent = policy.mlp_extractor.forward_actor(policy.extract_features(obs_norm))
        return policy.action_net(latent)

    def reset(self, obs: Any, info: dict) -> None:
        """A new episode for a stateful feature."""
        if self.feature is not None:
            self.feature.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = self.act(self.seen(obs))
        if self.feature is not None:
            self.feature.applied(action)
        return action


def fit_actor(
    learner: Learner,
    obs: np.ndarray,
    actions: np.ndarray,
    config: DaggerConfig,
    rng,
    *,
    updates: int | None = None,
    anneal: bool = False,
) -> float:
    """`updates` (default `config.updates_per_round`) Adam steps of weighted least squares of the actor's
    mean on the expert's actions, on minibatches drawn from all data (each joint weighted by 1 / its action
    variance, so the wrist counts as much as the shoulder). `anneal`: the rate of step k of n is
    lr (1 + cos(pi k / n)) / 2 instead of lr. Returns the mean loss of the last 100 steps."""
    obs_norm = torch.as_tensor(learner.normalizer.normalize_obs(obs), dtype=torch.float32)
    target = torch.as_tensor(actions, dtype=torch.float32)
    weight = 1.0 / (target.var(dim=0) + 1e-4)
    optimizer = torch.optim.Adam(learner.model.policy.parameters(), lr=config.learning_rate)
    n_updates = config.updates_per_round if updates is None else updates
    schedule = None
    if anneal:
        schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda k: 0.5 * (1.0 + np.cos(np.pi * k / n_updates)))
    losses = []
    for _ in range(n_updates):
        batch = torch.as_tensor(rng.integers(0, len(obs_norm), size=config.batch_size))
        loss = ((learner.mean_action(obs_norm[batch]) - target[batch]) ** 2 * weight).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if schedule is not None:
            schedule.step()
        losses.append(loss.item())
    return float(np.mean(losses[-100:]))


def score(env: Any, learner: Learner, seeds: list[int]) -> tuple[float, np.ndarray]:
    """Success rate and mean deadline errors [m] of the learner alone on `seeds` (the evaluator's episodes)."""
    results = [run_episode(env, learner, seed=seed) for seed in seeds]
    return float(np.mean([r.success for r in results])), np.mean([r.deadline_errors_m for r in results], axis=0)


def make_expert(name: str, env: Any, gains: dict | None = None, feature: Any = None) -> Any:
    """The expert by name on `env`: a Markov expert of `baselines.policies.experts.EXPERTS` (`gains`: fields of its
    gains class) or a scripted baseline (`gains`: `make_policy` keywords). `robust_goal_impedance` reads the
    learner's `robust_terms` feature's estimate (`feature`), which the rollout updates with the actions taken;
    ValueError naming `obs_feature` for any other feature."""
    if name not in EXPERTS:
        return make_policy(name, env, **(gains or {}))
    expert_cls = EXPERTS[name]
    gains_cls = expert_cls.gains_cls
    known = {f.name for f in fields(gains_cls)}
    unknown = set(gains or {}) - known
    if unknown:
        raise ValueError(f"{name}: unknown gains {sorted(unknown)}; known gains: {sorted(known)}")
    if expert_cls is not RobustGoalImpedance:
        return expert_cls(env, gains=gains_cls(**(gains or {})))
    if not isinstance(feature, RobustTerms):
        raise ValueError(
            f"obs_feature must be {RobustTerms.name!r} for the {name} expert: its action depends on the payload "
            "estimate, which the learner must see"
        )
    return expert_cls(env, gains=gains_cls(**(gains or {})), estimate=feature.estimate)


def make_learner(env_id: str, env_kwargs: dict, config: DaggerConfig) -> Learner:
    """A fresh PPO model (its actor is what DAgger fits) and an unfitted observation normaliser, both on
    the observation extended by `config.obs_feature` when there is one."""
    env = gym.make(env_id, **env_kwargs)
    feature = make_feature(config.obs_feature, env)
    if feature is not None:
        env = FeatureObservation(env, feature)
    vec = VecNormalize(DummyVecEnv([lambda: env]), norm_reward=False, training=False)
    arch = list(config.net_arch)
    model = PPO(
        "MlpPolicy",
        vec,
        seed=config.seed,
        device="cpu",
        policy_kwargs={"net_arch": {"pi": arch, "vf": arch}, "log_std_init": config.log_std_init},
    )
    return Learner(model, vec, feature)


@dataclass
class DaggerProgress:
    """Where a run stands after its last finished round: all that resuming it needs (`save_progress`)."""

    next_round: int = 0
    env_steps: int = 0
    train_seed: int = 0
    wall_s: float = 0.0
    obs: np.ndarray | None = None
    act: np.ndarray | None = None


def train_dagger(
    env_id: str,
    env_kwargs: dict,
    config: DaggerConfig,
    out: Path,
    *,
    max_wall_s: float | None = None,
    resume: bool = False,
    log: Callable[[str], None] = print,
) -> Learner:
    """Run DAgger (see the module docstring) and write the run to `out` after every round, with one row
    per round in `out/eval/deadline_log.csv` (env steps, wall minutes, the learner's success and mean
    deadline errors on `config.eval_episodes` seeded episodes). Stops early once `max_wall_s` has passed
    (counting the wall time of the rounds a resumed run kept). `resume`: continue from the last round
    `out` finished (`load_progress`); the rounds that follow are those of an uninterrupted run, to the bit."""
    start = time.perf_counter()
    env = gym.make(env_id, **env_kwargs)
    learner = make_learner(env_id, env_kwargs, config)
    vector = make_vector_rollouts(env, env_id=env_id, env_kwargs=env_kwargs, config=config)
    run = RunFolder(out)
    rng = np.random.default_rng(config.seed)
    if resume and run.dagger_state_path.is_file():
        progress = resumed_progress(run, learner, config, rng, env=(env_id, env_kwargs))
        log(f"resumed after round {progress.next_round - 1} ({progress.env_steps} env steps)")
    else:
        progress = DaggerProgress(train_seed=TRAIN_SEED_BASE + config.seed * 1_000_000)
        run.deadline_log_path.unlink(missing_ok=True)
    eval_seeds = [2 * TRAIN_SEED_BASE + config.seed * 1_000_000 + i for i in range(config.eval_episodes)]
    interface = {**training_interface(env), "obs_feature": config.obs_feature}
    save = {"env_id": env_id, "env_kwargs": env_kwargs, "interface": interface}  # what save_run writes
    try:
        for round_index in range(progress.next_round, config.rounds):
            line = dagger_round(vector, learner, progress, round_index, config=config, rng=rng)
            success, errors = score(env, learner, eval_seeds) if eval_seeds else (float("nan"), None)
            if errors is None:
                errors = np.full(env.unwrapped.task.n_goals, np.nan)
            progress.wall_s += time.perf_counter() - start
            start = time.perf_counter()
            run.append_evaluation(
                env_steps=progress.env_steps,
                wall_minutes=progress.wall_s / 60.0,
                success_rate=success,
                deadline_errors_m=errors,
            )
            save_run(learner, run, config=config, progress=progress, **save)
            save_progress(run, learner, config, progress, rng)
            log(
                f"{line}, learner {success:.0%} of {len(eval_seeds)}, errors {np.round(1e3 * errors, 1)} mm, "
                f"{progress.wall_s / 60.0:.1f} min"
            )
            if max_wall_s is not None and progress.wall_s > max_wall_s:
                log(f"stopped after round {round_index}: wall time limit")
                break
        if config.final_updates:
            final_fit(
                learner,
                run,
                progress,
                config=config,
                log=log,
                save=save,
            )
    finally:
        vector.arms_env.close()
        env.close()
    return learner


def resumed_progress(
    run: RunFolder, learner: Learner, config: DaggerConfig, rng: np.random.Generator, *, env: tuple[str, dict]
) -> DaggerProgress:
    """`load_progress` of a run trained on `env` (its id and keyword arguments); ValueError naming the env the
    run was trained on when it is another."""
    saved = run.read_config()
    env_id, env_kwargs = env
    if (saved.get("env_id"), saved.get("env_kwargs")) != (env_id, json.loads(json.dumps(env_kwargs))):
        raise ValueError(f"cannot resume {run.path}: it was trained on {saved.get('env_id')} {saved.get('env_kwargs')}")
    return load_progress(run, learner, config, rng)


def final_fit(
    learner: Learner,
    run: RunFolder,
    progress: DaggerProgress,
    *,
    config: DaggerConfig,
    log: Callable[[str], None],
    save: dict[str, Any],
) -> None:
    """`config.final_updates` annealed steps on all the data (`fit_actor`), written to the run's model
    files only: its saved round state keeps the actor before them, so a resumed run with more rounds goes
    on as an uninterrupted one would, and refits at its end (`save`: `save_run`'s env_id, env_kwargs and
    interface). The minibatches come from a generator of their own, seeded by the run's seed and round
    count, so refitting the same state gives the same actor."""
    start = time.perf_counter()
    rng = np.random.default_rng([config.seed, progress.next_round])
    loss = fit_actor(learner, progress.obs, progress.act, config, rng, updates=config.final_updates, anneal=True)
    progress.wall_s += time.perf_counter() - start
    save_run(learner, run, config=config, progress=progress, **save)
    log(f"final fit: {config.final_updates} annealed updates, loss {loss:.4f}, {progress.wall_s / 60.0:.1f} min")


def round_episodes(
    vector: VectorRollouts,
    learner: Learner,
    *,
    driven: bool,
    beta: float,
    rng: np.random.Generator,
    seeds: list[int],
) -> list[tuple[np.ndarray, np.ndarray, dict]]:
    """The round's episodes, one per seed in order, on `vector`'s arms a batch at a time (`rollouts_rows`).
    `driven`: the learner drives with probability 1 - beta (else the expert always does)."""
    n_arms = len(vector.arms)
    act_rows = learner.act_rows if driven else None
    return [
        episode
        for start in range(0, len(seeds), n_arms)
        for episode in rollouts_rows(vector.arms_env, vector.arms, act_rows, beta, rng, seeds[start : start + n_arms])
    ]


def make_vector_rollouts(env: Any, *, env_id: str, env_kwargs: dict, config: DaggerConfig) -> VectorRollouts:
    """Where a round's episodes are played: `env` itself for one arm (`OneArm`; a scene, which the native vector
    env refuses, runs there too), else `config.num_envs` arms of `env_id`'s vector env with `env_kwargs`. Each arm
    has its own expert and feature, bound to `env`'s observation layout and actuation, which every arm shares."""
    if config.num_envs == 1:
        arms_env: ArmsEnv = OneArm(env)
    else:
        vec_env = gym.make_vec(env_id, num_envs=config.num_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        arms_env = VectorArms(vec_env)
    features = [make_feature(config.obs_feature, env) for _ in range(config.num_envs)]
    arms = [ArmRollout(make_expert(config.expert, env, config.expert_gains, feature=f), f) for f in features]
    return VectorRollouts(arms_env, arms)


def dagger_round(
    vector: VectorRollouts,
    learner: Learner,
    progress: DaggerProgress,
    round_index: int,
    *,
    config: DaggerConfig,
    rng: np.random.Generator,
) -> str:
    """One round: `config.episodes_per_round` episodes on `vector`'s arms, driven by the expert
    (round 0) or the beta mixture, their states labelled by the expert and added to `progress`, then the actor
    refitted on all of it. Returns the round's log line."""
    beta = config.beta_decay**round_index
    seeds = list(range(progress.train_seed, progress.train_seed + config.episodes_per_round))
    episodes = round_episodes(vector, learner, driven=round_index > 0, beta=beta, rng=rng, seeds=seeds)
    new_obs, new_act, driver_success = [], [], []
    for obs, act, info in episodes:
        progress.train_seed += 1
        progress.env_steps += len(obs)
        new_obs.append(obs)
        new_act.append(act)
        driver_success.append(bool(info["is_success"]))
    progress.obs = np.concatenate([a for a in (progress.obs, *new_obs) if a is not None])
    progress.act = np.concatenate([a for a in (progress.act, *new_act) if a is not None])
    progress.next_round = round_index + 1
    if round_index == 0:  # the normaliser's statistics: the expert's own states
        learner.normalizer.obs_rms.mean = progress.obs.mean(axis=0).astype(np.float64)
        learner.normalizer.obs_rms.var = progress.obs.var(axis=0).astype(np.float64)
        learner.normalizer.obs_rms.count = float(len(progress.obs))
    loss = fit_actor(learner, progress.obs, progress.act, config, rng)
    return (
        f"round {round_index}: beta {beta:.3f}, {len(progress.obs)} samples, driver success "
        f"{np.mean(driver_success):.0%}, loss {loss:.4f}"
    )


def save_progress(
    run: RunFolder, learner: Learner, config: DaggerConfig, progress: DaggerProgress, rng: np.random.Generator
) -> None:
    """The run's state after a round in one file, `run.dagger_state_path` (an .npz written to a temporary
    name and renamed, so a kill leaves the last round's state whole): the data, the actor's parameters,
    the normaliser, the random generator's state, the counters and the config."""
    meta = {
        "config": asdict(config),
        **{k: getattr(progress, k) for k in ("next_round", "env_steps", "train_seed", "wall_s")},
        "rng_state": rng.bit_generator.state,
        "log_rows": progress.next_round,
    }
    arrays = {f"param/{k}": v.detach().numpy() for k, v in learner.model.policy.state_dict().items()}
    rms = learner.normalizer.obs_rms
    temporary = run.dagger_state_path.with_name("tmp_" + run.dagger_state_path.name)
    with temporary.open("wb") as handle:
        np.savez(
            handle,
            obs=progress.obs,
            act=progress.act,
            obs_mean=rms.mean,
            obs_var=rms.var,
            obs_count=np.float64(rms.count),
            meta=np.array(json.dumps(meta)),
            **arrays,
        )
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, run.dagger_state_path)


def load_progress(run: RunFolder, learner: Learner, config: DaggerConfig, rng: np.random.Generator) -> DaggerProgress:
    """Restore what `save_progress` wrote into `learner` and `rng`; ValueError when the saved run's config
    differs from `config` in anything but `rounds` (more rounds may be asked of a resumed run)."""
    with np.load(run.dagger_state_path) as saved:
        meta = json.loads(str(saved["meta"]))
        wanted = json.loads(json.dumps(asdict(config)))
        defaults = json.loads(json.dumps(asdict(DaggerConfig())))
        after_rounds = ("rounds", "final_updates")  # settings that change nothing a finished round did
        changed = sorted(k for k in wanted if k not in after_rounds and meta["config"].get(k, defaults[k]) != wanted[k])
        if changed:
            raise ValueError(f"cannot resume {run.path}: it was trained with other settings ({', '.join(changed)})")
        state = {k.removeprefix("param/"): torch.as_tensor(saved[k]) for k in saved.files if k.startswith("param/")}
        learner.model.policy.load_state_dict(state)
        rms = learner.normalizer.obs_rms
        rms.mean, rms.var, rms.count = saved["obs_mean"], saved["obs_var"], float(saved["obs_count"])
        progress = DaggerProgress(
            **{k: meta[k] for k in ("next_round", "env_steps", "train_seed", "wall_s")},
            obs=saved["obs"],
            act=saved["act"],
        )
    rng.bit_generator.state = meta["rng_state"]
    run.keep_evaluations(meta["log_rows"])
    return progress


def save_run(
    learner: Learner,
    run: RunFolder,
    *,
    env_id: str,
    env_kwargs: dict,
    interface: dict[str, Any],
    config: DaggerConfig,
    progress: DaggerProgress,
) -> None:
    """model.zip, vecnormalize.pkl and config.json in the layout of scripts/train.py (`interface`: the
    training env's `training_interface`)."""
    learner.model.save(str(run.model_path))
    learner.normalizer.save(str(run.stats_path))
    config_json = {
        "algo": "ppo",
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "env_kwargs_resolved": {**gym.spec(env_id).kwargs, **env_kwargs},
        **interface,
        "her": False,
        "timesteps": int(progress.env_steps),
        "seed": config.seed,
        "n_envs": 1,
        "wall_time_s": progress.wall_s,
        "normalize": True,
        "method": "dagger",
        "dagger": asdict(config),
    }
    run.write_config(config_json)
