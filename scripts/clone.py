"""Train an agent by DAgger on an expert's actions (baselines.learning.dagger), in the run folder layout of
scripts/train.py, so that evaluate.py --model scores it and train.py --resume fine-tunes it.

    python scripts/clone.py --env-kwargs '{"goal_sampling": "random"}' --rounds 20 --out runs/dagger

The default expert is goal_impedance, whose action is a function of the observation alone; the scripted
baselines follow a plan the observation does not show, and clones of them do not learn (docs/agents.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from cli_common import fail, interrupted, make_out_dir, parse_env_kwargs

PROG = "clone.py"
ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--expert",
        default="goal_impedance",
        help="goal_impedance (baselines.policies.experts) or a scripted policy: joint_pd_ik, resolved_rate, impedance",
    )
    parser.add_argument(
        "--expert-gains",
        default="{}",
        help="JSON dict of the expert's gains (fields of its gains class, or make_policy keywords)",
    )
    parser.add_argument("--env-id", default="IiwaReachRL-v0")
    parser.add_argument("--env-kwargs", default="{}", help="JSON dict added to the registered kwargs")
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--episodes-per-round", type=int, default=60)
    parser.add_argument("--updates-per-round", type=int, default=2000, help="gradient steps after each round")
    parser.add_argument("--beta-decay", type=float, default=0.5, help="expert share: beta_decay ** round")
    parser.add_argument("--net-arch", default="256,256", help="hidden layer sizes of actor and critic")
    parser.add_argument(
        "--final-updates",
        type=int,
        default=0,
        help="annealed gradient steps on all the data after the last round (their time counts on top of the rounds')",
    )
    parser.add_argument(
        "--obs-feature",
        default=None,
        help="a feature of baselines.policies.features appended to what the learner sees "
        "(goal_posture, jacobian_error, impedance_terms)",
    )
    parser.add_argument("--eval-episodes", type=int, default=20, help="learner-only episodes after each round")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--num-envs",
        type=int,
        default=1,
        help="arms whose episodes are played at once on the vector env (a divisor of --episodes-per-round)",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--max-wall-minutes", type=float, default=None, help="stop after the round that passes it")
    parser.add_argument("--out", default=None, help="output folder (default runs/dagger)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its last finished round (its dagger_state.npz); --rounds may grow",
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        fail(PROG, 'stable-baselines3 is not installed: pip install torch==2.13.0 && pip install -e ".[rl]"')
    import gymnasium as gym
    import torch

    import iiwa_env  # noqa: F401
    from baselines.learning.dagger import DaggerConfig, make_expert, train_dagger
    from baselines.learning.run_folder import RunFolder
    from baselines.policies.experts import EXPERTS
    from baselines.policies.features import make_feature
    from baselines.policies.scripted import POLICIES

    known = [*EXPERTS, *POLICIES]
    if args.expert not in known:
        fail(PROG, f"unknown expert {args.expert!r}; known: {', '.join(known)}")
    if args.threads < 1:
        fail(PROG, f"--threads must be >= 1, got {args.threads}")
    if args.max_wall_minutes is not None and not args.max_wall_minutes > 0:
        fail(PROG, f"--max-wall-minutes must be > 0, got {args.max_wall_minutes}")
    try:
        net_arch = tuple(int(size) for size in args.net_arch.split(","))
    except ValueError:
        fail(PROG, f"--net-arch must be comma-separated integers, got {args.net_arch!r}")
    env_kwargs = parse_env_kwargs(args.env_kwargs, PROG)
    try:
        config = DaggerConfig(
            expert=args.expert,
            expert_gains=parse_env_kwargs(args.expert_gains, PROG),
            rounds=args.rounds,
            episodes_per_round=args.episodes_per_round,
            updates_per_round=args.updates_per_round,
            beta_decay=args.beta_decay,
            net_arch=net_arch,
            eval_episodes=args.eval_episodes,
            seed=args.seed,
            final_updates=args.final_updates,
            obs_feature=args.obs_feature,
            num_envs=args.num_envs,
        )
        probe = gym.make(args.env_id, **env_kwargs)
        try:
            make_expert(args.expert, probe, config.expert_gains, feature=make_feature(config.obs_feature, probe))
        finally:
            probe.close()
    except (ValueError, TypeError, RuntimeError, gym.error.Error) as error:
        fail(PROG, str(error))
    torch.set_num_threads(args.threads)
    out = make_out_dir(str(args.out or ROOT / "runs" / "dagger"), PROG)
    start = time.perf_counter()
    max_wall_s = None if args.max_wall_minutes is None else 60.0 * args.max_wall_minutes
    try:
        train_dagger(
            args.env_id,
            env_kwargs,
            config,
            out,
            max_wall_s=max_wall_s,
            resume=args.resume,
            log=lambda line: print(line, flush=True),
        )
    except ValueError as error:  # a --resume of a run made with other settings
        fail(PROG, str(error))
    except KeyboardInterrupt:
        interrupted(PROG, "the rounds finished", RunFolder(out).dagger_state_path)
    print(f"trained by DAgger on {args.expert} in {time.perf_counter() - start:.0f} s; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
