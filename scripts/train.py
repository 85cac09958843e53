"""Train a Stable-Baselines3 agent on IiwaReach with torque actions.

    python scripts/train.py --algo sac --timesteps 300000 --out runs/sac
    python scripts/train.py --algo sac --her --timesteps 300000 --out runs/sac_her
    python scripts/train.py --algo sac --resume runs/sac/checkpoints/rl_model_100000_steps.zip --out runs/sac

Hyperparameters come from hyperparams/<algo>.yml (rl-zoo3 format, the entry of --env-id). Writes to
--out: model.zip, vecnormalize.pkl (when normalising), config.json, checkpoints/, eval/evaluations.npz
(with is_success per evaluation episode), eval/deadline_log.csv (success rate and deadline errors per
evaluation, for scripts/learning_curve.py), tb/ (TensorBoard), and monitor logs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from cli_common import fail, make_out_dir, parse_env_kwargs

ROOT = Path(__file__).resolve().parents[1]


PROG = "train.py"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--algo", default="sac", help="sac, td3, ppo (tqc with sb3-contrib)")
    parser.add_argument("--timesteps", type=int, default=None, help="default: n_timesteps of the hyperparameter file")
    parser.add_argument("--n-envs", type=int, default=1)
    parser.add_argument(
        "--vec-env",
        choices=("subproc", "dummy", "batched"),
        default="subproc",
        help="with --n-envs above 1: one process per env (subproc), all in this process (dummy, "
        "cheaper when a step costs less than a pipe round trip, as at 100 Hz), or all arms in one "
        "physics world stepped as one batch (batched: iiwa_env's vector env)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env-id", default="IiwaReachRL-v0")
    parser.add_argument("--env-kwargs", default="{}", help="JSON dict added to the registered kwargs")
    parser.add_argument("--her", action="store_true", help="goal-dict observations and HerReplayBuffer")
    parser.add_argument(
        "--obs-feature",
        default=None,
        help="a feature of baselines.policies.features appended to each observation "
        "(goal_posture, jacobian_error, impedance_terms)",
    )
    parser.add_argument("--hyperparams", default=None, help="YAML file (default hyperparams/<algo>.yml)")
    parser.add_argument("--out", default=None, help="output folder (default runs/<algo>)")
    parser.add_argument("--resume", default=None, help="checkpoint .zip to continue from")
    parser.add_argument("--eval-freq", type=int, default=20_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--checkpoint-freq", type=int, default=50_000)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--max-wall-minutes", type=float, default=None, help="stop training after this wall time")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def load_hyperparams(path: Path, env_id: str) -> dict:
    """The env's entry of an rl-zoo3 YAML file, with policy_kwargs evaluated like rl-zoo3 does."""
    import yaml

    if not path.is_file():
        fail(PROG, f"no hyperparameter file {path}")
    entries = yaml.safe_load(path.read_text())
    if env_id not in entries:
        fail(PROG, f"{path} has no entry for {env_id} (it has {', '.join(entries)})")
    params = dict(entries[env_id])
    if isinstance(params.get("policy_kwargs"), str):
        import torch

        # rl-zoo3 writes policy_kwargs as a Python expression; the file is the project's own.
        params["policy_kwargs"] = eval(params["policy_kwargs"], {"dict": dict, "nn": torch.nn})
    for key in ("learning_rate", "clip_range"):
        if isinstance(params.get(key), str):
            params[key] = linear_schedule(params[key], key=key, path=path)
    return params


def linear_schedule(text: str, *, key: str, path: Path):
    """rl-zoo3's `lin_<x>`: x falling linearly to 0 at n_timesteps (SB3's LinearSchedule, a picklable class,
    over the progress 1 - progress_remaining)."""
    from stable_baselines3.common.utils import LinearSchedule

    try:
        if not text.startswith("lin_"):
            raise ValueError
        initial = float(text[len("lin_") :])
    except ValueError:
        fail(PROG, f"{path}: {key} must be a number or lin_<number>, got {text!r}")
    return LinearSchedule(start=initial, end=0.0, end_fraction=1.0)


def check_args(args: argparse.Namespace) -> None:
    """One line and exit 2 for an argument out of range, or when stable-baselines3 is not installed."""
    for option, value in (("--n-envs", args.n_envs), ("--threads", args.threads)):
        if value < 1:
            fail(PROG, f"{option} must be >= 1, got {value}")
    if args.timesteps is not None and args.timesteps < 1:
        fail(PROG, f"--timesteps must be >= 1, got {args.timesteps}")
    if args.max_wall_minutes is not None and not args.max_wall_minutes > 0:
        fail(PROG, f"--max-wall-minutes must be > 0, got {args.max_wall_minutes}")
    if args.seed < 0:
        fail(PROG, f"--seed must be >= 0, got {args.seed}")
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        fail(PROG, 'stable-baselines3 is not installed: pip install torch==2.13.0 && pip install -e ".[rl]"')
    if args.resume:
        check_resume(args)
    from baselines.policies.features import check_feature_name

    try:
        check_feature_name(args.obs_feature)
    except ValueError as error:
        fail(PROG, f"--obs-feature: {error}")
    if args.obs_feature is not None and args.her:
        fail(PROG, "--obs-feature extends flat observations; --her trains on goal dicts")


def check_resume(args: argparse.Namespace) -> None:
    """One line and exit 2 when --resume names no file, or a checkpoint whose run (its config.json) was
    trained with another algorithm, env, --her or --obs-feature: its network takes only that run's
    observations and actions."""
    from baselines.learning.run_folder import RunFolder

    if not Path(args.resume).is_file():
        fail(PROG, f"no checkpoint at {args.resume}")
    saved = RunFolder.of_model(args.resume).read_config()
    if saved:
        saved.setdefault("obs_feature", None)  # a run without a feature saves none
    given = {"algo": args.algo, "env_id": args.env_id, "her": args.her, "obs_feature": args.obs_feature}
    for key, value in given.items():
        if key in saved and saved[key] != value:
            option = "--" + key.replace("_", "-")
            fail(PROG, f"--resume {args.resume} was trained with {option} {saved.get(key)}, not {value}")


def probe_env(args: argparse.Namespace, env_kwargs: dict) -> tuple[dict, dict, int, Any]:
    """(the registered keywords with `env_kwargs` over them, the env's training interface, its goals per
    episode, the `--obs-feature` on it or None), from one env made and closed; one line and exit 2 when the
    env cannot be made."""
    import gymnasium as gym

    import iiwa_env  # noqa: F401  (registers the env ids)
    from baselines.learning.agents import training_interface
    from baselines.policies.features import make_feature

    try:
        probe = gym.make(args.env_id, **env_kwargs)
    except (ValueError, TypeError, RuntimeError, gym.error.Error) as error:
        fail(PROG, f"cannot make {args.env_id} with {env_kwargs}: {error}")
    resolved = {**gym.spec(args.env_id).kwargs, **env_kwargs}
    interface, n_goals = training_interface(probe), probe.unwrapped.task.n_goals
    try:
        feature = make_feature(args.obs_feature, probe)  # it keeps the model and layout, not the env
    except ValueError as error:
        fail(PROG, f"--obs-feature {args.obs_feature} on {args.env_id} with {env_kwargs}: {error}")
    probe.close()
    if feature is not None:
        interface["obs_feature"] = feature.name
    return resolved, interface, n_goals, feature


def training_envs(args: argparse.Namespace, env_kwargs: dict, out: Path, feature: Any = None) -> tuple:
    """(the training VecEnv, the evaluation VecEnv), seeded: arm or worker i gets seed + i; both with
    `feature` appended to their observations when it is not None."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from baselines.learning.sb3_vector_env import SB3VectorEnv

    # SB3's make_vec_env asks for render_mode="rgb_array" unless told otherwise; training renders nothing, and
    # the MuJoCo backend does not render at all.
    sb3_env_kwargs = {"render_mode": None, **env_kwargs}
    if args.vec_env == "batched":
        (out / "monitor").mkdir(exist_ok=True)  # one monitor file for all arms
        env = VecMonitor(
            SB3VectorEnv.make(args.env_id, args.n_envs, **env_kwargs),
            filename=str(out / "monitor" / "batched"),
            info_keywords=("is_success",),
        )
        env.seed(args.seed)
    else:
        vec_cls = SubprocVecEnv if args.n_envs > 1 and args.vec_env == "subproc" else DummyVecEnv
        # "iiwa_env:<id>" makes gym.make import iiwa_env first, which SubprocVecEnv's fresh worker
        # processes need to find the registered ids.
        worker_env_id = args.env_id if ":" in args.env_id else f"iiwa_env:{args.env_id}"
        env = make_vec_env(
            worker_env_id,
            n_envs=args.n_envs,
            seed=args.seed,
            env_kwargs=sb3_env_kwargs,
            vec_env_cls=vec_cls,
            monitor_dir=str(out / "monitor"),
            monitor_kwargs={"info_keywords": ("is_success",)},
        )
    eval_env = make_vec_env(args.env_id, n_envs=1, seed=args.seed + 10_000, env_kwargs=sb3_env_kwargs)
    if args.vec_env == "batched":
        eval_env = VecMonitor(eval_env)  # SB3 syncs VecNormalize statistics through equal wrapper chains
    if feature is not None:
        from baselines.learning.feature_envs import FeatureVecEnv

        env, eval_env = FeatureVecEnv(env, feature), FeatureVecEnv(eval_env, feature)
    return env, eval_env


def normalised(args: argparse.Namespace, env, eval_env, gamma: float) -> tuple:
    """Both envs behind VecNormalize (observations only), the training one resumed from a checkpoint's
    statistics where they exist."""
    from stable_baselines3.common.vec_env import VecNormalize

    from baselines.learning.run_folder import stats_path_for

    norm_kwargs = {"gamma": gamma, "norm_reward": False}
    if args.her:
        norm_kwargs["norm_obs_keys"] = ["observation", "achieved_goal", "desired_goal"]
    resume_stats = stats_path_for(args.resume) if args.resume else None
    if resume_stats is not None and resume_stats.is_file():
        env = VecNormalize.load(str(resume_stats), env)
    else:
        env = VecNormalize(env, **norm_kwargs)
    return env, VecNormalize(eval_env, training=False, **norm_kwargs)


def hyperparams(args: argparse.Namespace) -> tuple[dict, str, int, bool]:
    """(the algorithm's keyword arguments, its policy, the timesteps, whether to normalise) from the
    hyperparameter file, with HER's replay buffer for --her."""
    params = load_hyperparams(Path(args.hyperparams or ROOT / "hyperparams" / f"{args.algo}.yml"), args.env_id)
    timesteps = int(args.timesteps or params.pop("n_timesteps", 100_000))
    params.pop("n_timesteps", None)
    params.pop("n_envs", None)
    normalize = bool(params.pop("normalize", False))
    policy = params.pop("policy", "MlpPolicy")
    if args.her:
        from stable_baselines3 import HerReplayBuffer

        policy = "MultiInputPolicy"
        params["replay_buffer_class"] = HerReplayBuffer
        params["replay_buffer_kwargs"] = {"n_sampled_goal": 4, "goal_selection_strategy": "future"}
    return params, policy, timesteps, normalize


def callbacks(args: argparse.Namespace, eval_env, out: Path, *, n_goals: int, normalize: bool):
    """The wall-time budget, checkpoints and the deadline evaluations of a run."""
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    from baselines.learning.callbacks import DeadlineEvalCallback, WallTimeLimit
    from baselines.learning.run_folder import RunFolder

    budget = [WallTimeLimit(args.max_wall_minutes * 60.0)] if args.max_wall_minutes else []
    checkpoints = CheckpointCallback(
        max(args.checkpoint_freq // args.n_envs, 1), str(out / "checkpoints"), save_vecnormalize=normalize
    )
    evaluations = DeadlineEvalCallback(
        eval_env,
        run=RunFolder(out),
        n_goals=n_goals,
        n_eval_episodes=args.eval_episodes,
        eval_freq=max(args.eval_freq // args.n_envs, 1),
        log_path=str(out / "eval"),
        best_model_save_path=str(out / "best"),
        deterministic=True,
    )
    return CallbackList([*budget, checkpoints, evaluations])


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    check_args(args)
    import numpy as np
    import torch
    from stable_baselines3.common.noise import NormalActionNoise

    from baselines.learning.agents import algorithm_classes
    from baselines.learning.run_folder import RunFolder

    algos = algorithm_classes()
    if args.algo not in algos:
        fail(PROG, f"unknown algorithm {args.algo!r}; known: {', '.join(algos)}")
    env_kwargs = parse_env_kwargs(args.env_kwargs, PROG)
    if args.her:
        if args.algo == "ppo":
            fail(PROG, "--her needs an off-policy algorithm (sac, td3, tqc)")
        env_kwargs["obs_mode"] = "goal_dict"
        env_kwargs.setdefault("obs_error_scale_m", None)  # goal-dependent features would go stale
    resolved, interface, n_goals, feature = probe_env(args, env_kwargs)
    params, policy, timesteps, normalize = hyperparams(args)
    noise_type, noise_std = params.pop("noise_type", None), params.pop("noise_std", 0.1)
    torch.set_num_threads(args.threads)
    out = make_out_dir(str(args.out or ROOT / "runs" / args.algo), PROG)
    env, eval_env = training_envs(args, env_kwargs, out, feature)
    if normalize:
        env, eval_env = normalised(args, env, eval_env, params.get("gamma", 0.99))
    if noise_type == "normal":
        n_actions = env.action_space.shape[0]
        params["action_noise"] = NormalActionNoise(np.zeros(n_actions), noise_std * np.ones(n_actions))
    algo_cls = algos[args.algo]
    if args.resume:
        model = algo_cls.load(args.resume, env=env, device="cpu", tensorboard_log=str(out / "tb"))
    else:
        model = algo_cls(
            policy, env, seed=args.seed, verbose=0, device="cpu", tensorboard_log=str(out / "tb"), **params
        )
    config = {
        "algo": args.algo,
        "env_id": args.env_id,
        "env_kwargs": env_kwargs,
        "env_kwargs_resolved": resolved,
        **interface,
        "her": args.her,
        "timesteps": None,
        "seed": args.seed,
        "n_envs": args.n_envs,
        "vec_env": args.vec_env,
        "wall_time_s": None,
        "hyperparams": {k: repr(v) for k, v in params.items()},
        "normalize": normalize,
    }
    run = RunFolder(out)
    run.write_config(config)  # before training too, so checkpoints of an interrupted run can be evaluated
    start = time.perf_counter()
    model.learn(
        total_timesteps=timesteps,
        callback=callbacks(args, eval_env, out, n_goals=n_goals, normalize=normalize),
        progress_bar=not args.no_progress,
        reset_num_timesteps=not args.resume,
        tb_log_name=args.algo,
    )
    wall_s = time.perf_counter() - start
    model.save(str(run.model_path))
    if normalize:
        env.save(str(run.stats_path))
    config["timesteps"], config["wall_time_s"] = int(model.num_timesteps), wall_s
    run.write_config(config)
    env.close()
    eval_env.close()
    print(f"trained {args.algo} for {model.num_timesteps} steps in {wall_s:.0f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
