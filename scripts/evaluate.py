"""Evaluate the analytic baselines on IiwaReach-v0: the report's goals, then seeded random goals.

    python scripts/evaluate.py                       # all three baselines, 50 random-goal episodes
    python scripts/evaluate.py --policies impedance --episodes 10 --out results/impedance
    python scripts/evaluate.py --model runs/sac --fixed-episodes 20 --env-kwargs '{"init_qpos_noise": 0.02}'
    python scripts/evaluate.py --robot all          # the same tables for every arm of iiwa_env.robots.ROBOTS
    python scripts/evaluate.py --num-envs 16        # 16 episodes at a time on the vector env: the same tables
    python scripts/evaluate.py --scene bookshelf_small   # in a scene: success needs no contact; contact columns
    python scripts/evaluate.py --scene box --avoidance both   # each law keeping clear and as written, side by side

Prints a Markdown table per goal set and writes results.json, results.csv and the report's figures
(desired vs actual joint and end-effector positions and velocities) to --out.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import gymnasium as gym
from cli_common import (
    add_resume_argument,
    add_scale_arguments,
    check_env_kwargs,
    check_scale_arguments,
    fail,
    interrupted,
    load_agent_or_fail,
    make_out_dir,
    parse_env_kwargs,
)
from tqdm import tqdm

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import POLICIES, make_policy
from baselines.control.registry import SCENE_CONTROLLERS
from baselines.evaluation.episode import EpisodeResult, evaluate, markdown_table, run_episode, summarize
from baselines.evaluation.journal import Journal, JournalMismatchError
from baselines.evaluation.plots import plot_episode
from baselines.evaluation.thresholds import THRESHOLDS_M, curves_by_policy, peer_success, plot_curves
from iiwa_env.robots import ROBOTS
from iiwa_env.scenes import FAMILIES

PROG = "evaluate.py"
DEFAULT_ENV_ID = "IiwaReach-v0"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--policies",
        nargs="*",
        default=list(POLICIES),
        help=f"any of {', '.join(POLICIES)}, or in a scene {', '.join(SCENE_CONTROLLERS)} (the OMPL planner, extra "
        "plan); none: score only the --model agents",
    )
    parser.add_argument("--episodes", type=int, default=50, help="random-goal episodes per policy (0: none)")
    parser.add_argument("--fixed-episodes", type=int, default=1, help="episodes on the report's goals per policy")
    parser.add_argument(
        "--robust",
        choices=("off", "on", "both"),
        default="off",
        help="score each law as the report's (off), its robust variant (on, rows '<law>+robust') or both",
    )
    parser.add_argument(
        "--loop-delay-s",
        type=float,
        default=0.0,
        help="expected loop delay the laws design their gains for [s] (the env's own delay is set with "
        "--env-kwargs '{\"action_delay\": steps}')",
    )
    parser.add_argument("--model", action="append", default=[], help="a trained agent (folder or .zip); repeatable")
    parser.add_argument(
        "--algo",
        action="append",
        default=[],
        help="algorithm of each --model, in order (default: read from the model's config.json)",
    )
    parser.add_argument("--seed", type=int, default=0, help="first seed of the random-goal episodes")
    parser.add_argument(
        "--env-id", default=DEFAULT_ENV_ID, help="default IiwaReach-v0; with --robot, ArmReach-v0 (the same task)"
    )
    parser.add_argument("--env-kwargs", default="{}", help="JSON dict of env keyword arguments")
    parser.add_argument(
        "--robot",
        default=None,
        help=f"an arm of iiwa_env.robots.ROBOTS ({', '.join(ROBOTS)}) or 'all' (one set of tables and one "
        "output subfolder per arm); default: the env's",
    )
    parser.add_argument("--out", default="results", help="output folder")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument(
        "--thresholds",
        action="store_true",
        help="also success against the tolerance (0.1 mm to 5 cm) on the random goals: thresholds.png and .json in "
        "--out, and each policy's success at the peers' 5 cm (and 0.2 rad for pose goals)",
    )
    add_scene_arguments(parser)
    parser.add_argument(
        "--num-envs",
        type=int,
        default=1,
        help="run this many episodes of a policy at once on the vector env of --env-id (one physics world, the "
        "laws batched over the arms); the tables are the one-arm run's but for the compute and wall columns",
    )
    add_resume_argument(parser)
    add_scale_arguments(parser)
    return parser.parse_args(argv)


def add_scene_arguments(parser: argparse.ArgumentParser) -> None:
    """--scene and --avoidance."""
    parser.add_argument(
        "--scene",
        default=None,
        help=f"obstacles around the arm: a family of iiwa_env.scenes ({', '.join(FAMILIES)}), drawn per episode",
    )
    parser.add_argument(
        "--avoidance",
        choices=("on", "off", "both"),
        default="on",
        help="in a scene, score each policy keeping clear of the obstacles (on), as written among them (off, rows "
        "'<policy>+as-written') or both",
    )


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    unknown = [p for p in args.policies if p not in POLICIES and p not in SCENE_CONTROLLERS]
    if unknown:
        fail(PROG, f"unknown policy {unknown[0]!r}; known policies: {', '.join([*POLICIES, *SCENE_CONTROLLERS])}")
    if args.episodes < 0 or args.fixed_episodes < 0 or args.episodes + args.fixed_episodes == 0:
        fail(PROG, "--episodes and --fixed-episodes must be >= 0, and not both 0")
    if not args.policies and not args.model:
        fail(PROG, "nothing to score: give --policies or --model")
    if len(args.algo) > len(args.model):
        fail(PROG, "more --algo than --model arguments")
    if args.seed < 0:
        fail(PROG, f"--seed must be >= 0, got {args.seed}")
    check_scale_arguments(args, PROG)
    if args.num_envs < 1:
        fail(PROG, f"--num-envs must be >= 1, got {args.num_envs}")
    if args.num_envs > 1 and (args.workers > 1 or args.ray_address):
        fail(PROG, "--num-envs runs the arms in this process: give it without --workers or --ray-address")
    env_kwargs = parse_env_kwargs(args.env_kwargs, PROG)
    if args.avoidance != "on" and args.scene is None:
        fail(PROG, "--avoidance off or both needs --scene (without obstacles every law is as written)")
    if args.scene is not None:
        if args.scene not in FAMILIES:
            fail(PROG, f"--scene must be one of {', '.join(FAMILIES)}, got {args.scene!r}")
        if "scene" in env_kwargs:
            fail(PROG, "give the scene with --scene or in --env-kwargs, not both")
        if args.num_envs > 1:
            fail(PROG, "--scene runs on a single env: give it without --num-envs")
        env_kwargs["scene"] = args.scene
    if args.robot is not None and args.robot != "all" and args.robot not in ROBOTS:
        fail(PROG, f"unknown robot {args.robot!r}; known: {', '.join(ROBOTS)}, or all")
    if args.robot is not None and "robot" in env_kwargs:
        fail(PROG, "give the arm with --robot or in --env-kwargs, not both")
    if not 0.0 <= args.loop_delay_s <= 1.0:
        fail(PROG, f"--loop-delay-s must be a delay in [0, 1] s, got {args.loop_delay_s}")
    robots = [None] if args.robot is None else list(ROBOTS) if args.robot == "all" else [args.robot]
    for robot in robots:  # before any episode: an arm whose extra is missing says so in one line
        try:
            ROBOTS[robot or "iiwa14"]
        except ImportError as error:
            fail(PROG, str(error))
    if args.robot is not None and args.env_id == DEFAULT_ENV_ID:
        args.env_id = "ArmReach-v0"  # the same task on any arm (IiwaReach-v0 is its iiwa 14 instance)
    out = make_out_dir(args.out, PROG)
    for robot in robots:
        arm_kwargs = env_kwargs if robot is None else {**env_kwargs, "robot": robot}
        arm_out = out if len(robots) == 1 else make_out_dir(str(out / robot), PROG)
        score_arm(args, arm_kwargs, arm_out, "" if robot is None else f"{robot}: ")
    return 0


def score_arm(args: argparse.Namespace, env_kwargs: dict, out, label: str) -> None:
    """Score the policies and agents of `args` on one arm's env; print its tables and write its outputs.
    Each finished episode is saved in `out/episodes.jsonl` as it finishes (`--resume` keeps them)."""
    check_env_kwargs(args.env_id, env_kwargs, PROG)
    factories, overrides = policy_factories(args, env_kwargs)
    header = {"env_id": args.env_id, "env_kwargs": env_kwargs, "loop_delay_s": args.loop_delay_s}
    header["models"] = [str(Path(m).resolve()) for m in args.model]
    try:
        journal = Journal(out / "episodes.jsonl", header, resume=args.resume)
    except JournalMismatchError as error:
        fail(PROG, str(error))
    try:
        report = score_goal_sets(args, env_kwargs, factories, overrides, journal)
    except KeyboardInterrupt:
        interrupted(PROG, f"{journal.count_saved()} episodes", journal.path)
    titles = {
        "report_goals": f"{label}{args.env_id}, "
        + ("the report's goals" if "robot" not in env_kwargs else "the arm's default goals")
        + f" ({args.fixed_episodes} seeded episodes)",
        "random_goals": f"{label}{args.env_id}, "
        f"{args.episodes} seeded random-goal episodes (seeds {args.seed}..{args.seed + args.episodes - 1})",
    }
    summaries = {key: summarize(results) for key, results in report.items()}
    for key, rows in summaries.items():
        print(markdown_table(rows, title=titles[key]))
        print()
    write_results(out, args.env_id, env_kwargs, report, summaries)
    if args.thresholds and report.get("random_goals"):
        write_thresholds(out, report["random_goals"], title=titles["random_goals"])
    if not args.no_plots:
        plot_report_episodes(args, env_kwargs, out)
    print(f"wrote {out / 'results.json'}, {out / 'results.csv'}" + ("" if args.no_plots else f", {out / 'figures'}/"))


def write_thresholds(out: Path, results: list[EpisodeResult], *, title: str) -> None:
    """Each policy's success against the threshold: the figure, the curves as JSON, the peers' criterion printed."""
    curves = curves_by_policy(results)
    pose = results[0].deadline_rotation_errors_rad is not None
    plot_curves(curves, out / "thresholds.png", title=title, pose=pose)
    peers = {name: peer_success([r for r in results if r.policy == name]) for name in curves}
    data = {"thresholds_m": THRESHOLDS_M.tolist(), "curves": {k: v.tolist() for k, v in curves.items()}, "peers": peers}
    (out / "thresholds.json").write_text(json.dumps(data, indent=1))
    criterion = "5 cm and 0.2 rad" if pose else "5 cm"
    for name, rate in peers.items():
        print(f"{name}: {100 * rate:.1f} % within {criterion} (the peers' criterion)")
    print(f"wrote {out / 'thresholds.png'}, {out / 'thresholds.json'}")


def plot_report_episodes(args: argparse.Namespace, env_kwargs: dict, out) -> None:
    """The report's figures of each scripted policy's first episode on the report's goals."""
    fixed_kwargs = {**env_kwargs, "goal_sampling": env_kwargs.get("goal_sampling", "fixed")}
    for name in args.policies:
        env = gym.make(args.env_id, **fixed_kwargs)
        result = run_episode(env, make_policy(name, env, loop_delay_s=args.loop_delay_s), seed=args.seed, record=True)
        env.close()
        plot_episode(result.trace, out / "figures", name)


def score_goal_sets(
    args: argparse.Namespace, env_kwargs: dict, factories: dict, overrides: dict, journal: Journal
) -> dict[str, list[EpisodeResult]]:
    """The episodes of each goal set ("report_goals", "random_goals"), those in `journal` read back, the
    rest run and saved there one by one."""
    fixed_kwargs = {**env_kwargs, "goal_sampling": env_kwargs.get("goal_sampling", "fixed")}
    random_kwargs = {**env_kwargs, "goal_sampling": "random"}
    report = {}
    for key, kwargs, n_episodes in (
        ("report_goals", fixed_kwargs, args.fixed_episodes),
        ("random_goals", random_kwargs, args.episodes),
    ):
        if not n_episodes:
            continue
        done = {}
        for saved_key, scores in journal.done.items():
            if saved_key.startswith(f"{key}/"):
                done[(scores["policy"], scores["seed"])] = EpisodeResult.from_dict(scores)
        report[key] = evaluate(
            lambda kwargs=kwargs, **extra: gym.make(args.env_id, **{**kwargs, **extra}),
            factories,
            seeds=range(args.seed, args.seed + n_episodes),
            progress=lambda jobs, key=key: tqdm(jobs, desc=key.replace("_", " "), file=sys.stderr),
            env_overrides=overrides,
            workers=args.workers,
            ray_address=args.ray_address,
            done=done,
            on_result=lambda r, key=key: journal.record(f"{key}/{r.policy}/{r.seed}", r.to_dict()),
            num_envs=args.num_envs,
            make_vec_env=lambda kwargs=kwargs, num_envs=1, **extra: gym.make_vec(
                args.env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **{**kwargs, **extra}
            ),
        )
    return report


def policy_factories(args: argparse.Namespace, env_kwargs: dict) -> tuple[dict, dict[str, dict]]:
    """name -> factory(env) of every scripted policy (and robust variant) and agent of `args`, and the env
    keywords each agent needs (its observation mode); a policy that cannot run on the env fails here."""
    robust_choices = {"off": (False,), "on": (True,), "both": (False, True)}
    avoid_choices = {"on": (True,), "off": (False,), "both": (True, False)}
    factories = {
        name + ("+robust" if robust else "") + ("" if avoid else "+as-written"): (
            lambda env, name=name, robust=robust, avoid=avoid: make_policy(
                name, env, robust=robust, loop_delay_s=args.loop_delay_s, avoid_obstacles=avoid
            )
        )
        for name in args.policies
        for robust in robust_choices[args.robust]
        for avoid in avoid_choices[args.avoidance]
    }
    if any(name in SCENE_CONTROLLERS for name in args.policies):
        from baselines.control.planning import import_ompl

        try:
            import_ompl()
        except ImportError as error:
            fail(PROG, str(error))
    if args.policies:
        probe = gym.make(args.env_id, **env_kwargs)
        try:
            for name in args.policies:
                make_policy(name, probe, loop_delay_s=args.loop_delay_s)
        except ValueError as error:
            fail(PROG, str(error))
        finally:
            probe.close()
    overrides: dict[str, dict] = {}
    for i, model_path in enumerate(args.model):
        agent = load_agent_or_fail(model_path, PROG, args.algo[i] if i < len(args.algo) else None)
        factories[agent.name] = agent.bind
        overrides[agent.name] = {"obs_mode": agent.obs_mode}
    return factories, overrides


def write_results(out, env_id: str, env_kwargs: dict, report: dict, summaries: dict) -> None:
    """results.json (summary and every episode) and results.csv (the summary rows) in `out`."""
    (out / "results.json").write_text(
        json.dumps(
            {
                "env_id": env_id,
                "env_kwargs": env_kwargs,
                "summary": summaries,
                "episodes": {key: [r.to_dict() for r in results] for key, results in report.items()},
            },
            indent=1,
        )
    )
    with (out / "results.csv").open("w", newline="") as handle:
        fields = ["goals", *next(iter(summaries.values()))[0].keys()]
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        for key, rows in summaries.items():
            for row in rows:
                writer.writerow({"goals": key, **row})


if __name__ == "__main__":
    sys.exit(main())
